"""The gap-voltage sensor of the EDM loop: eq. (7) seen through a first-order averaging
filter (time constant ``voltage_filter_time_s``, 0: none), as a real sensor averages over
pulses, and the controller's error ``e = Kc (V_g,measured - V_ref)`` in metres."""

from __future__ import annotations

from typing import TYPE_CHECKING

from edmsim.compiler.jit import inline, jit
from edmsim.components.base import Component, Input, Signal, State, slots
from edmsim.components.process.equations import reference_voltage_v

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SystemParams

PARAMS = ("voltage_filter_time_s", "control_gain_m_per_v", "reference_voltage_v")
TVG, KC, VREF = slots(PARAMS, *PARAMS)
SIGNALS = (
    Signal("measured_gap_voltage_v", "gap voltage seen by the controller (averaging filter)"),
    Signal("control_error_m", "controller input error Kc (Vg - Vref)"),
)


def pack(params: SystemParams) -> dict[str, float]:
    pr = params.process
    return {
        "voltage_filter_time_s": pr.voltage_filter_time_s, "control_gain_m_per_v": pr.control_gain_m_per_v,
        "reference_voltage_v": reference_voltage_v(params),
    }


COMPONENT = Component(
    name="gap_sensor",
    module=__name__,
    params=PARAMS,
    pack=pack,
    states=(State("measured_gap_voltage_v", "filtered gap voltage"),),
    inputs=(Input("gap_voltage_v"),),
    feedthrough=("gap_voltage_v",),
    outputs=("control_error_m",),
    signals=SIGNALS,
)


@jit
def measured(x, p, vg):
    """The filter's output, or eq. (7) itself without a filter."""
    return x[0] if p[TVG] > 0.0 else vg


@jit
def outputs(t, x, m, c, p, vg):
    return (p[KC] * (measured(x, p, vg) - p[VREF]),)


@jit
def derivatives(t, x, m, c, p, vg, dx):
    dx[0] = (vg - x[0]) / p[TVG] if p[TVG] > 0.0 else 0.0


@jit
def start(x, p, vg):
    """The filter starts settled on the initial gap voltage."""
    x[0] = vg


@inline
def record(t, x, m, c, p, vg, row):
    row[0] = measured(x, p, vg)
    row[1] = p[KC] * (row[0] - p[VREF])
