"""Servo motions of real EDM machines, between the gap sensor and the controller: a periodic
**jump** (retract by a height and approach again, so that the gap is flushed) and a
**retract on short circuit**.

During a motion the controller follows a position reference instead of the gap error: the
reference leaves the electrode's position at the motion's start, rises at ``jump_speed_m_s``
by the motion's height, and comes back down at the same speed (a trapezoid without plateau,
:func:`motion_reference_m`); then gap control resumes. The controller's error is then
``e = z - z_ref`` (metres, like the gap error ``Kc (Vg - Vref)``, so the same gains serve).
A retract starts when the last pulse window spent at least ``short_retract_fraction`` of its
time in short circuit, or when the electrode is on the workpiece; the motions are checked at
every pulse window.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

from edmsim.compiler.jit import inline, jit
from edmsim.components import gap_sensor
from edmsim.components.base import Component, Input, Signal, slots

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SystemParams

GAP_CONTROL, UP, DOWN = 0, 1, 2

PARAMS = ("jump_on", "jump_height_m", "jump_period_s", "speed_m_s", "retract_on", "retract_height_m",
          "retract_fraction", "check_period_s")
JUMP_ON, JUMP_H, JUMP_T, SPEED, RETRACT_ON, RETRACT_H, RETRACT_FRACTION, CHECK = slots(PARAMS, *PARAMS)
MEMORY = ("next_event_s", "phase", "motion_start_s", "base_position_m", "height_m", "next_jump_s", "jumps",
          "retracts")
C_NEXT, C_PHASE, C_START, C_BASE, C_HEIGHT, C_NEXT_JUMP, C_JUMPS, C_RETRACTS = slots(MEMORY, *MEMORY)
SIGNALS = (
    Signal("motion_phase", "0 gap control, 1 retracting, 2 approaching"),
    Signal("motion_reference_m", "electrode position reference of a motion (NaN under gap control)"),
    Signal("jumps", "jumps started so far"),
    Signal("short_retracts", "retracts on short circuit started so far"),
)


def pack(params: SystemParams) -> dict[str, float]:
    """The motion slots; the motions are checked once per pulse window."""
    mo = params.motions
    return {
        "jump_on": float(mo.jump_enabled), "jump_height_m": mo.jump_height_m, "jump_period_s": mo.jump_period_s,
        "speed_m_s": mo.jump_speed_m_s, "retract_on": float(mo.short_retract_enabled),
        "retract_height_m": mo.short_retract_height_m, "retract_fraction": mo.short_retract_fraction,
        "check_period_s": params.pulse.window_s,
    }


SENSOR_COMPONENT = dataclasses.replace(gap_sensor.COMPONENT, outputs=("sensor_error_m",))
"""The gap sensor whose error feeds the motions instead of the controller."""

COMPONENT = Component(
    name="servo_motions",
    module=__name__,
    params=PARAMS,
    pack=pack,
    memory=MEMORY,
    time_event=True,
    inputs=(Input("sensor_error_m"), Input("electrode_position_m"), Input("on_workpiece"),
            Input("short_circuit_fraction", default=0.0)),
    feedthrough=("sensor_error_m", "electrode_position_m"),
    outputs=("control_error_m",),
    signals=SIGNALS,
)


@jit
def motion_reference_m(t, c, p):
    """The electrode reference of the motion in progress: up from the base at the motion
    speed to base + height, then down to the base at the same speed."""
    rise_s = c[C_HEIGHT] / p[SPEED]
    elapsed = t - c[C_START]
    if c[C_PHASE] == UP:
        return c[C_BASE] + p[SPEED] * min(elapsed, rise_s)
    return c[C_BASE] + c[C_HEIGHT] - p[SPEED] * min(max(elapsed - rise_s, 0.0), rise_s)


@jit
def outputs(t, x, m, c, p, e, z):
    """The gap error, or during a motion the position error ``z - z_ref``."""
    if c[C_PHASE] == GAP_CONTROL:
        return (e,)
    return (z - motion_reference_m(t, c, p),)


@jit
def _begin(t, c, z, height):
    c[C_PHASE] = UP
    c[C_START] = t
    c[C_BASE] = z
    c[C_HEIGHT] = height


@jit
def sample(t, x, m, c, p, e, z, on_workpiece, short_fraction):
    """Start a jump when it is due, a retract on a short circuit; end a motion's phases."""
    if c[C_PHASE] == GAP_CONTROL:
        if p[JUMP_ON] > 0.5 and t >= c[C_NEXT_JUMP] * (1.0 - 1e-13):
            _begin(t, c, z, p[JUMP_H])
            c[C_JUMPS] += 1.0
            c[C_NEXT_JUMP] += p[JUMP_T]
        elif p[RETRACT_ON] > 0.5 and (on_workpiece > 0.5 or short_fraction >= p[RETRACT_FRACTION]):
            _begin(t, c, z, p[RETRACT_H])
            c[C_RETRACTS] += 1.0
    else:
        rise_s = c[C_HEIGHT] / p[SPEED]
        if c[C_PHASE] == UP and t >= (c[C_START] + rise_s) * (1.0 - 1e-13):
            c[C_PHASE] = DOWN
        elif c[C_PHASE] == DOWN and t >= (c[C_START] + 2.0 * rise_s) * (1.0 - 1e-13):
            c[C_PHASE] = GAP_CONTROL
    _schedule(t, c, p)


@jit
def _schedule(t, c, p):
    """The next event: the end of the motion's phase, or the next jump and the next check."""
    if c[C_PHASE] != GAP_CONTROL:
        rise_s = c[C_HEIGHT] / p[SPEED]
        c[C_NEXT] = c[C_START] + (rise_s if c[C_PHASE] == UP else 2.0 * rise_s)
        return
    nxt = c[C_NEXT_JUMP] if p[JUMP_ON] > 0.5 else math.inf
    if p[RETRACT_ON] > 0.5:
        nxt = min(nxt, t + p[CHECK])
    c[C_NEXT] = nxt


@jit
def initialise(t, x, m, c, p, e, z, on_workpiece, short_fraction):
    """Gap control; the first jump one period after the start."""
    for k in range(c.shape[0]):
        c[k] = 0.0
    c[C_NEXT_JUMP] = t + p[JUMP_T]
    _schedule(t, c, p)


@inline
def record(t, x, m, c, p, e, z, on_workpiece, short_fraction, row):
    row[0] = c[C_PHASE]
    row[1] = math.nan if c[C_PHASE] == GAP_CONTROL else motion_reference_m(t, c, p)
    row[2] = c[C_JUMPS]
    row[3] = c[C_RETRACTS]
