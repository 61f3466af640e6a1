"""The Karnopp friction law of eq. (3) (Karnopp, *J. Dyn. Sys. Meas. Control* 107, 1985):
Coulomb friction, stiction and a Stribeck curve, with a true stuck state, the default law.

Its kinetic torque is :func:`~edmsim.components.nonlinearities.kinetic_friction_nm`; its
modes (sliding +, sliding -, stuck) and their guards (the slip speed, the breakaway margin)
stay in :mod:`edmsim.components.servo_drive`, so the law declares no component of its own.
They cannot move out: a stuck shaft sets the motor's acceleration to zero and its speed to
zero at the located instant (a reset of the mechanical body's state), and the breakaway
guard compares the friction with the torque the body applies to the shaft (``K_t i`` less
the gear contact torque, plus the ram's weight and the guideway on a rigid drive), which
only the body knows; a component sees and changes only its own states.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from edmsim.components.friction.stribeck import (
    BREAKAWAY_TORQUE,
    COULOMB_TORQUE,
    ENABLED,
    STRIBECK_VELOCITY,
    StribeckMap,
    check_breakaway,
    law_kind,
)
from edmsim.parameters.block import FrictionLawParams, number, switch

__all__ = ["COMPONENT", "KIND", "FrictionParams", "Params", "body_friction", "steady_state"]

KIND = "karnopp"
"""The law's name, the value of ``friction.kind``."""


@dataclass(frozen=True, kw_only=True)
class FrictionParams(FrictionLawParams):
    """Nonlinear motor-shaft friction, eq. (3): Coulomb, stiction and a Stribeck curve
    (``kind = "karnopp"``, the default law).

    With stiction the shaft has a true stuck state: at rest it stays exactly at rest while
    the driving torque is below ``breakaway_torque_nm``. Without it, breakaway equals
    Coulomb. The Stribeck curve blends breakaway into Coulomb with
    ``exp(-(omega / stribeck_velocity_rad_s)**2)``. Defaults: the ``lee2016`` preset's (its
    docstring says where they come from), so that a new ``kind = "karnopp"`` block starts there.
    """

    kind: str = law_kind(KIND)
    enabled: bool = switch(default=True, meaning=ENABLED)
    coulomb_torque_nm: float = number(ge=0, default=2.0e-3, **COULOMB_TORQUE)
    stiction_enabled: bool = switch(
        default=True,
        meaning="Stiction on: a shaft at rest stays stuck while the driving torque is below the breakaway torque",
    )
    breakaway_torque_nm: float = number(ge=0, default=3.0e-3, **BREAKAWAY_TORQUE)
    stribeck_enabled: bool = switch(
        default=True,
        meaning="Stribeck curve from breakaway to Coulomb on (else a step at zero speed)",
    )
    stribeck_velocity_rad_s: float = number(gt=0, default=5.0, **STRIBECK_VELOCITY)

    def _check(self) -> None:
        if self.stiction_enabled:  # without it the breakaway torque is not used (breakaway = Coulomb)
            check_breakaway(self.section, self.coulomb_torque_nm, self.breakaway_torque_nm)


Params = FrictionParams

COMPONENT = None
"""No component of its own: the servo drive's friction modes are the law's."""


def body_friction(block: FrictionParams) -> tuple[float, float, float, float]:
    """The dry friction the drive's stick-slip modes hold: ``(T_C, T_S, Stribeck on, omega_s)``
    (switched-off friction packed as none; breakaway = Coulomb without stiction)."""
    coulomb = block.coulomb_torque_nm if block.enabled else 0.0
    breakaway = block.breakaway_torque_nm if block.stiction_enabled else block.coulomb_torque_nm
    breakaway = breakaway if block.enabled else 0.0
    return coulomb, breakaway, float(block.stiction_enabled and block.stribeck_enabled), block.stribeck_velocity_rad_s


def steady_state(block: FrictionParams) -> StribeckMap:
    """The curve a model-based compensation assumes: breakaway = Coulomb without stiction, and
    without the Stribeck curve the level ``T_S`` at every speed."""
    breakaway = block.breakaway_torque_nm if block.stiction_enabled else block.coulomb_torque_nm
    speed = block.stribeck_velocity_rad_s if block.stiction_enabled and block.stribeck_enabled else math.inf
    return StribeckMap(block.coulomb_torque_nm, breakaway, speed)
