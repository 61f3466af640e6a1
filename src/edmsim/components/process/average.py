"""The averaged EDM process, eqs. (5)-(7) of Lee et al. 2016: the workpiece surface recedes
at the mean removal rate, and the gap voltage is the pulse-averaged eq. (7). Contact is a
short circuit: the gap voltage drops to the short-circuit voltage and nothing is removed.

Electrode wear: the electrode loses ``wear_ratio`` times the workpiece volume removed, over
the same area, so its worn length grows at ``wear_ratio`` times the surface's recession,

.. math:: \\frac{d\\ell}{dt} = \\gamma\\, \\frac{\\dot V}{A}

and the gap is measured from the worn tip: ``delta = z + ell - w``. The servo drive's end
stop is ``w - ell`` (the electrode position at which the tip touches the workpiece)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from edmsim.compiler.jit import inline, jit
from edmsim.components.base import Component, Input, Signal, State, slots
from edmsim.components.process.equations import (
    GENERATOR_PARAMS,
    gap_voltage_v,
    generator_slots,
    ignition_delay_s,
    removal_rate_m3_s,
    sparking_frequency_hz,
)

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SystemParams

KIND = "average"
"""The process model's ``process.model``: its name in the registry and in parameter files."""

PARAMS = (*GENERATOR_PARAMS, "fixed_sparking_frequency", "wear_ratio")
VMAX, VARC, VSHORT, IGAP, TON, TOFF, CREM, ALPHA, AREA, BDC, BDE, FS_FIXED, WEAR = slots(PARAMS, *PARAMS)
STATES = (
    State("workpiece_position_m", "workpiece surface position w", scale=1e-6),
    State("electrode_wear_m", "electrode length worn off the tip", scale=1e-6),
)
W, ELL = slots(STATES, "workpiece_position_m", "electrode_wear_m")
SIGNALS = (
    Signal("workpiece_position_m", "workpiece surface position w", state="workpiece_position_m"),
    Signal("gap_m", "gap between the worn electrode tip and the workpiece, z + wear - w"),
    Signal("ignition_delay_s", "ignition delay t_d"),
    Signal("gap_voltage_v", "average gap voltage V_g"),
    Signal("electrode_wear_m", "electrode length worn off the tip", state="electrode_wear_m"),
)
S_W, S_GAP, S_TD, S_VG, S_WEAR = slots(SIGNALS, *(s.name for s in SIGNALS))


def pack(params: SystemParams) -> dict[str, float]:
    pr = params.process
    return {
        **generator_slots(pr),
        "fixed_sparking_frequency": float(pr.sparking_frequency == "fixed"),
        "wear_ratio": pr.wear_ratio,
    }


COMPONENT = Component(
    name="average_process",
    module=__name__,
    params=PARAMS,
    pack=pack,
    states=STATES,
    # its own ignition-delay wire feeds its derivatives, so eq. (6) is evaluated once per instant
    inputs=(Input("electrode_position_m"), Input("on_workpiece"), Input("ignition_delay_s")),
    feedthrough=("electrode_position_m", "on_workpiece"),
    outputs=("stop_position_m", "ignition_delay_s", "gap_voltage_v"),
    signals=SIGNALS,
)


@jit
def process_state(x, p, z, on_workpiece):
    """Gap (from the worn tip), ignition delay (eq. 6) and average gap voltage (eq. 7);
    contact is a short circuit."""
    gap = z + x[ELL] - x[W]
    if on_workpiece > 0.5 or gap <= 0.0:
        return gap, 0.0, p[VSHORT]
    td = ignition_delay_s(gap, p[BDC], p[BDE])
    return gap, td, gap_voltage_v(td, p[VMAX], p[VARC], p[TON], p[TOFF])


@jit
def outputs(t, x, m, c, p, z, on_workpiece):
    """The end stop (the surface less the worn length), the ignition delay (eq. 6) and the
    average gap voltage (eq. 7)."""
    _, td, vg = process_state(x, p, z, on_workpiece)
    return x[W] - x[ELL], td, vg


@jit
def derivatives(t, x, m, c, p, z, on_workpiece, td, dx):
    """Eq. (5) over the electrode area: the surface recedes (w decreases) while sparking, and
    the electrode wears ``wear_ratio`` times as fast."""
    dx[W] = 0.0
    if z + x[ELL] - x[W] > 0.0 and on_workpiece < 0.5:
        fs = sparking_frequency_hz(td, p[TON], p[TOFF], p[FS_FIXED] > 0.5)
        dx[W] = -removal_rate_m3_s(p[CREM], p[ALPHA], p[VARC], p[IGAP], fs, p[TON]) / p[AREA]
    dx[ELL] = -p[WEAR] * dx[W]


@inline
def record(t, x, m, c, p, z, on_workpiece, td, row):
    """The process signals; eq. (6) comes from the component's own wire (no second power)."""
    gap = z + x[ELL] - x[W]
    vg = p[VSHORT] if on_workpiece > 0.5 or gap <= 0.0 else gap_voltage_v(td, p[VMAX], p[VARC], p[TON], p[TOFF])
    row[S_W] = x[W]
    row[S_GAP] = 0.0 if on_workpiece > 0.5 else gap  # on the workpiece (the interpolant can be off by an ulp)
    row[S_TD] = td
    row[S_VG] = vg
    row[S_WEAR] = x[ELL]


@inline
def state_signal(k, v, p):
    """Signal ``k`` of :data:`SIGNALS`, one that declares its ``state`` (the surface, the
    wear), from the value ``v`` of that state: the state itself, as :func:`record` writes it."""
    return v
