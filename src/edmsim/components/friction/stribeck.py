"""The steady-state friction curve every friction law reaches at constant speed."""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from edmsim.compiler.jit import jit
from edmsim.errors import ParameterError
from edmsim.parameters.block import NumberDoc, choice

__all__ = ["BREAKAWAY_TORQUE", "COULOMB_TORQUE", "ENABLED", "STRIBECK_VELOCITY", "StribeckMap", "check_breakaway",
           "law_kind", "stribeck_torque_nm"]

_SERVO_MOTORS = "small PMDC servo motor catalogues (10 W to 1 kW, 12-48 V)"

ENABLED = "Nonlinear shaft friction (Coulomb, stiction, Stribeck) on"
"""The meaning of every law's ``enabled`` switch (off in the linear model)."""
COULOMB_TORQUE: NumberDoc = {
    "unit": "N·m", "typical": (1e-5, 0.05),
    "meaning": "Coulomb friction torque T_C at the motor shaft, eq. (3)",
    "source": f"{_SERVO_MOTORS}: friction torque (no-load current times K_t), 0.1-5 % of stall torque",
}
"""The documentation of every law's ``coulomb_torque_nm``."""
BREAKAWAY_TORQUE: NumberDoc = {
    "unit": "N·m", "typical": (1e-5, 0.08),
    "meaning": "Breakaway (static) friction torque T_S at the motor shaft, >= Coulomb",
    "source": "friction literature (Armstrong-Hélouvry, Dupont & Canudas de Wit, Automatica 1994): static friction "
              "1-2 times Coulomb, on the Coulomb range",
}
"""The documentation of every law's ``breakaway_torque_nm``."""
STRIBECK_VELOCITY: NumberDoc = {
    "unit": "rad/s", "typical": (0.01, 30.0),
    "meaning": "Stribeck velocity ω_s of exp(-(ω/ω_s)²) at the motor shaft",
    "source": "friction literature (Armstrong-Hélouvry et al. 1994): Stribeck velocities of 1e-4 to 1e-1 m/s at the "
              "contact, over contact radii of 3 mm to 10 mm",
}
"""The documentation of every law's ``stribeck_velocity_rad_s``."""


def law_kind(kind: str) -> Any:
    """The ``kind`` field of friction law ``kind``'s block: the only value it takes is its own."""
    return choice(choices=(kind,), default=kind, meaning="Shaft friction law, each with its own block of fields: "
                  "'karnopp' (eq. 3 with a stuck state, the default) or 'lugre' (Canudas de Wit et al. 1995, a "
                  "bristle state)")


def check_breakaway(section: str, coulomb_torque_nm: float, breakaway_torque_nm: float) -> None:
    """Refuse in one sentence a breakaway torque below the Coulomb torque of block ``section``:
    the static friction is at least the kinetic (Armstrong-Hélouvry et al. 1994)."""
    if breakaway_torque_nm < coulomb_torque_nm:
        raise ParameterError(
            f"{section}.breakaway_torque_nm = {breakaway_torque_nm!r} is not allowed: "
            f"it must be >= {section}.coulomb_torque_nm ({coulomb_torque_nm!r})."
        )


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
