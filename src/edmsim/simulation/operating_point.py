"""The EDM loop's operating point: the reference gap and the slopes of eqs. (5)-(7) there."""

from __future__ import annotations

from dataclasses import dataclass

from edmsim.components.process.equations import (
    gap_voltage_slope_v_per_m,
    reference_gap_m,
    removal_rate_m3_s,
    sparking_frequency_hz,
)
from edmsim.config.blocks import SystemParams, checked_params

__all__ = ["OperatingPoint"]


@dataclass(frozen=True)
class OperatingPoint:
    """The EDM loop's operating point at the reference gap and the slopes of eqs. (5)-(7) there.

    ``gap_voltage_slope_v_per_m``: ``S = dV_g/d delta = (dV_g/dt_d)(dt_d/d delta)``, eq. (7)
    through eq. (6). ``recession_speed_m_s``: the workpiece surface's speed, eq. (5) over the
    electrode area; ``recession_slope_per_s`` its derivative with respect to the gap (through
    the sparking frequency ``1/(t_d + t_on + t_off)``; zero for a fixed frequency).
    """

    reference_gap_m: float
    gap_voltage_slope_v_per_m: float
    recession_speed_m_s: float
    recession_slope_per_s: float

    @classmethod
    def of(cls, params: SystemParams) -> OperatingPoint:
        """The operating point of ``params`` (see the class docstring)."""
        pr = checked_params(params).process
        gap, td = reference_gap_m(params), pr.reference_ignition_delay_s
        ton, toff, fixed = pr.pulse_on_time_s, pr.pulse_off_time_s, pr.sparking_frequency == "fixed"
        dtd_dgap = pr.breakdown_exponent * td / gap  # eq. (6)
        slope_v_per_m = gap_voltage_slope_v_per_m(td, pr.breakdown_coefficient, pr.breakdown_exponent,
                                                  pr.open_circuit_voltage_v, pr.arc_voltage_v, ton, toff)
        fs = sparking_frequency_hz(td, ton, toff, fixed)
        speed = removal_rate_m3_s(pr.removal_constant, pr.material_factor_m3_per_j, pr.arc_voltage_v, pr.gap_current_a,
                                  fs, ton) / pr.electrode_area_m2
        slope = 0.0 if fixed else -speed * dtd_dgap / (td + ton + toff)
        return cls(gap, slope_v_per_m, speed, slope)
