"""EDM process equations (5)-(7) of Lee et al. 2016, as scalar compiled functions.

The same functions run inside the compiled solver and from Python (on floats).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from edmsim.compiler.jit import jit
from edmsim.components.base import fields_of

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import ProcessParams, SystemParams

__all__ = [
    "GENERATOR_PARAMS",
    "gap_for_ignition_delay_m",
    "gap_voltage_slope_v_per_m",
    "gap_voltage_v",
    "generator_slots",
    "ignition_delay_s",
    "reference_gap_m",
    "reference_voltage_v",
    "removal_rate_m3_s",
    "sparking_frequency_hz",
]


@jit
def ignition_delay_s(gap_m: float, coefficient: float, exponent: float) -> float:
    """Breakdown model, eq. (6): ignition delay from the gap width.

    .. math:: t_d = 1.04 \\times 10^{25}\\, \\delta^{6.57}

    with ``delta`` in metres and ``t_d`` in seconds (21.13 um gives 2.0 us). A closed gap
    (``delta <= 0``) breaks down at once: 0 s.
    """
    if gap_m <= 0.0:
        return 0.0
    return coefficient * gap_m**exponent


@jit
def gap_for_ignition_delay_m(delay_s: float, coefficient: float, exponent: float) -> float:
    """Inverse of eq. (6): the gap whose ignition delay is ``delay_s``."""
    return (delay_s / coefficient) ** (1.0 / exponent)


@jit
def gap_voltage_v(
    delay_s: float, open_circuit_v: float, arc_v: float, on_time_s: float, off_time_s: float
) -> float:
    """Average gap voltage, eq. (7).

    .. math:: V_g = \\frac{V_{max} t_d + V_{arc} t_{on}}{t_{on} + t_{off} + t_d}

    It tends to ``V_max`` as ``t_d`` grows (open gap). Contact (the short circuit) is not
    this formula; the solver substitutes the short-circuit voltage there.
    """
    if math.isinf(delay_s):
        return open_circuit_v
    return (open_circuit_v * delay_s + arc_v * on_time_s) / (on_time_s + off_time_s + delay_s)


def gap_voltage_slope_v_per_m(
    delay_s: float, coefficient: float, exponent: float, open_circuit_v: float, arc_v: float, on_time_s: float,
    off_time_s: float,
) -> float:
    """Slope of the average gap voltage over the gap, eqs. (6)-(7), at the gap whose ignition
    delay is ``delay_s`` (Python only, for matching the EDM loop gain).

    .. math:: \\frac{dV_g}{d\\delta} = \\frac{V_{max}(t_{on} + t_{off}) - V_{arc} t_{on}}{(t_{on} + t_{off} + t_d)^2}
              \\, \\frac{b\\, t_d}{\\delta}

    from eq. (7) differentiated in ``t_d`` and eq. (6), ``dt_d/d delta = b t_d / delta``.
    """
    gap_m = (delay_s / coefficient) ** (1.0 / exponent)
    period_s = on_time_s + off_time_s
    dvg_dtd = (open_circuit_v * period_s - arc_v * on_time_s) / (period_s + delay_s) ** 2
    return dvg_dtd * exponent * delay_s / gap_m


@jit
def sparking_frequency_hz(delay_s: float, on_time_s: float, off_time_s: float, fixed: bool) -> float:
    """Sparking frequency ``F_s`` of eq. (5).

    ``fixed``: the generator frequency ``1 / (t_on + t_off)``; otherwise one pulse per
    ``t_d + t_on + t_off``, so an open gap (long ignition delay) sparks rarely.
    """
    if fixed:
        return 1.0 / (on_time_s + off_time_s)
    return 1.0 / (delay_s + on_time_s + off_time_s)


@jit
def removal_rate_m3_s(
    removal_constant: float,
    material_factor_m3_per_j: float,
    arc_v: float,
    gap_current_a: float,
    sparking_frequency: float,
    on_time_s: float,
) -> float:
    """Material removal rate, eq. (5).

    .. math:: \\dot V = C\\, \\alpha\\, V_{arc}\\, I_{gap}\\, F_s\\, t_{on}
    """
    return removal_constant * material_factor_m3_per_j * arc_v * gap_current_a * sparking_frequency * on_time_s


GENERATOR_PARAMS = (
    "open_circuit_voltage_v", "arc_voltage_v", "short_circuit_voltage_v", "gap_current_a", "pulse_on_time_s",
    "pulse_off_time_s", "removal_constant", "material_factor_m3_per_j", "electrode_area_m2", "breakdown_coefficient",
    "breakdown_exponent",
)
"""The slots of the generator and the breakdown law of ``[process]`` that both process models
read first, each the block's field of the same name."""


def generator_slots(pr: ProcessParams) -> dict[str, float]:
    """The values of :data:`GENERATOR_PARAMS` in block ``pr``."""
    return fields_of(pr, GENERATOR_PARAMS)


def reference_gap_m(params: SystemParams) -> float:
    """The reference gap: eq. (6) inverted at ``t_d,ref`` (2 us gives 21.13 um)."""
    pr = params.process
    return gap_for_ignition_delay_m(pr.reference_ignition_delay_s, pr.breakdown_coefficient, pr.breakdown_exponent)


def reference_voltage_v(params: SystemParams) -> float:
    """``Vref``: eq. (7) at the reference ignition delay."""
    pr = params.process
    return gap_voltage_v(
        pr.reference_ignition_delay_s, pr.open_circuit_voltage_v, pr.arc_voltage_v,
        pr.pulse_on_time_s, pr.pulse_off_time_s,
    )
