"""The steady-state friction curve every friction law reaches at constant speed."""

from __future__ import annotations

import math
from typing import NamedTuple

from edmsim.compiler.jit import jit

__all__ = ["StribeckMap", "stribeck_torque_nm"]


class StribeckMap(NamedTuple):
    """The Stribeck curve ``T_C + (T_S - T_C) exp(-(omega / omega_s)^2)`` of a law, without its
    viscous part (``omega_s`` infinite: the level ``T_S`` at every speed)."""

    coulomb_torque_nm: float
    breakaway_torque_nm: float
    stribeck_velocity_rad_s: float


@jit
def stribeck_torque_nm(
    speed_rad_s: float, coulomb_nm: float, breakaway_nm: float, stribeck_speed_rad_s: float
) -> float:
    """The Stribeck curve's magnitude (Armstrong-Hélouvry, Dupont & Canudas de Wit 1994, eq. 3 of
    Lee et al. 2016): ``g(omega) = T_C + (T_S - T_C) exp(-(omega / omega_s)^2)``.

    >>> stribeck_torque_nm(0.0, 2e-3, 3e-3, 5.0)
    0.003
    """
    r = speed_rad_s / stribeck_speed_rad_s
    return coulomb_nm + (breakaway_nm - coulomb_nm) * math.exp(-r * r)
