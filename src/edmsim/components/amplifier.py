"""The servo amplifier: the controller's voltage command in, the motor terminal voltage out,
through the drive dead band of Fig. 5 on its input and then the supply rail, ``v = sat(dz(u))``.

A real amplifier's rail limits the voltage at its *terminals*, so the dead band acts on the
input and the rail comes last: the motor can get the whole supply. The controllers
therefore limit their command at the input range :func:`input_range_v` (rail plus dead
band), the largest input that still changes ``v``.

Every kink of the law (the command entering or leaving the dead band or the rail) is a
change of the mode ``amplifier``, so that no step straddles one (a kink there cost the
pulse-level runs a third of their steps in rejections): inside a region the output is
smooth in the command, and the guard ``amplifier`` is the command's distance to the
region's edges. The amplifier has no state: its output is a direct feedthrough of the
command, which the servo drive reads as its input ``motor_voltage_v``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from edmsim.compiler.jit import jit
from edmsim.components.base import Component, Guard, Input, Mode, Signal, slots
from edmsim.components.nonlinearities import dead_zone, saturation

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SystemParams

__all__ = ["COMPONENT", "input_range_v", "motor_voltage"]

PARAMS = ("dead_zone_on", "dead_zone_half_width_v", "saturation_on", "voltage_limit_v")
DZ_ON, DZ, SAT_ON, VLIM = slots(PARAMS, *PARAMS)

MODES = (Mode("amplifier", ("linear", "dead band", "linear +", "linear -", "rail +", "rail -")),)
M_AMP = 0
AMP_LINEAR, AMP_DEAD, AMP_POS, AMP_NEG, AMP_RAIL_POS, AMP_RAIL_NEG = 0, 1, 2, 3, 4, 5

GUARDS = (
    Guard("amplifier", "distance of the command to the edges of its amplifier region (dead band, rail)",
          same_surface=True, kink=True),
)
G_AMP = 0

SIGNALS = (
    Signal("voltage_cmd_v", "controller voltage command"),
    Signal("motor_voltage_v", "voltage at the motor terminals"),
    Signal("amplifier_mode", "0 linear, 1 dead band, 2 linear +, 3 linear -, 4 rail +, 5 rail -"),
)
S_UCMD, S_UMOT, S_AMODE = slots(SIGNALS, *(s.name for s in SIGNALS))


def input_range_v(params: SystemParams) -> float:
    """The amplifier's input range, at which the controllers limit their command: the rail
    plus the dead band (the largest input that still changes the terminal voltage)."""
    dz = params.dead_zone
    return params.saturation.voltage_limit_v + (dz.half_width_v if dz.enabled else 0.0)


def pack(params: SystemParams) -> dict[str, float]:
    """Parameter slots of the ``[dead_zone]`` and ``[saturation]`` blocks (a block that is off packed as off)."""
    dz, sat = params.dead_zone, params.saturation
    return {
        "dead_zone_on": float(dz.enabled),
        "dead_zone_half_width_v": dz.half_width_v,
        "saturation_on": float(sat.enabled),
        "voltage_limit_v": sat.voltage_limit_v,
    }


COMPONENT = Component(
    name="amplifier",
    module=__name__,
    params=PARAMS,
    pack=pack,
    modes=MODES,
    guards=GUARDS,
    inputs=(Input("voltage_cmd_v"),),
    feedthrough=("voltage_cmd_v",),
    outputs=("motor_voltage_v",),
    signals=SIGNALS,
)
"""The amplifier component, between the controller and the servo drive: command in, terminal voltage out."""


# --- physics ---------------------------------------------------------------------------------
@jit
def motor_voltage(u_cmd, p):
    """The static law: the drive dead band (Fig. 5) on the input, then the supply rail at the
    terminals, ``v = sat(dz(u))``."""
    v = dead_zone(u_cmd, p[DZ]) if p[DZ_ON] > 0.5 else u_cmd
    return saturation(v, p[VLIM]) if p[SAT_ON] > 0.5 else v


@jit
def amplifier_bounds(region, p):
    """The command interval ``(low, high)`` of an amplifier region of :func:`motor_voltage`:
    the dead band ``|u| <= dz``, the linear flanks up to the rail at ``dz + V_lim``, the rails
    beyond (a block that is off has no edge there: infinite bounds)."""
    dz = p[DZ] if p[DZ_ON] > 0.5 else 0.0
    top = dz + p[VLIM] if p[SAT_ON] > 0.5 else math.inf
    if region == AMP_DEAD:
        return -dz, dz
    if region == AMP_POS:
        return dz, top
    if region == AMP_NEG:
        return -top, -dz
    if region == AMP_RAIL_POS:
        return top, math.inf
    if region == AMP_RAIL_NEG:
        return -math.inf, -top
    return -top, top


@jit
def amplifier_region(u_cmd, p):
    """The region of :func:`motor_voltage` that holds the command ``u_cmd`` (a command on an
    edge belongs to the inner region)."""
    dz = p[DZ] if p[DZ_ON] > 0.5 else 0.0
    top = dz + p[VLIM] if p[SAT_ON] > 0.5 else math.inf
    if u_cmd > top:
        return AMP_RAIL_POS
    if u_cmd < -top:
        return AMP_RAIL_NEG
    if p[DZ_ON] < 0.5:
        return AMP_LINEAR
    if u_cmd > dz:
        return AMP_POS
    if u_cmd < -dz:
        return AMP_NEG
    return AMP_DEAD


@jit
def amplifier_across(region, u_cmd, p):
    """The region the command ``u_cmd`` has left ``region`` for: the one that holds it, or, if
    it sits a rounding error short of the edge it is crossing (at a located instant), the one
    beyond the edge of ``region`` nearer to it."""
    holding = amplifier_region(u_cmd, p)
    if holding != region:
        return holding
    low, high = amplifier_bounds(region, p)
    up = high - u_cmd < u_cmd - low
    flank = p[DZ_ON] > 0.5
    if region == AMP_RAIL_NEG:
        return AMP_NEG if flank else AMP_LINEAR
    if region == AMP_RAIL_POS:
        return AMP_POS if flank else AMP_LINEAR
    if region == AMP_POS:
        return AMP_RAIL_POS if up else AMP_DEAD
    if region == AMP_NEG:
        return AMP_DEAD if up else AMP_RAIL_NEG
    if region == AMP_DEAD:
        return AMP_POS if up else AMP_NEG
    return AMP_RAIL_POS if up else AMP_RAIL_NEG


@jit
def amplifier_voltage(u_cmd, m, p):
    """:func:`motor_voltage` with the region of the amplifier mode held, so that its kinks
    (the dead band's and the rail's edges) are mode changes and no step straddles one."""
    region = m[M_AMP]
    if region == AMP_DEAD:
        return 0.0
    if region == AMP_POS:
        return u_cmd - p[DZ]
    if region == AMP_NEG:
        return u_cmd + p[DZ]
    if region == AMP_RAIL_POS:
        return p[VLIM]
    if region == AMP_RAIL_NEG:
        return -p[VLIM]
    return u_cmd


# --- component functions ---------------------------------------------------------------------
@jit
def outputs(t, x, m, c, p, u_cmd):
    """The motor terminal voltage, in the held region."""
    return (amplifier_voltage(u_cmd, m, p),)


@jit
def guards(t, x, m, c, p, u_cmd, g):
    """The command's distance to the edges of its region (none where both are infinite)."""
    g[G_AMP] = 1.0
    low, high = amplifier_bounds(m[M_AMP], p)
    if not (math.isinf(low) and math.isinf(high)):
        g[G_AMP] = min(u_cmd - low, high - u_cmd)


@jit
def transition(k, t, x, m, c, p, u_cmd):
    """The command has left its region: the one it entered."""
    m[M_AMP] = amplifier_across(m[M_AMP], u_cmd, p)


@jit
def initialise(t, x, m, c, p, u_cmd):
    """The region of the command at the start."""
    m[M_AMP] = amplifier_region(u_cmd, p)


@jit
def record(t, x, m, c, p, u_cmd, row):
    """The signals of :data:`SIGNALS`."""
    row[S_UCMD] = u_cmd
    row[S_UMOT] = amplifier_voltage(u_cmd, m, p)
    row[S_AMODE] = m[M_AMP]
