"""The ideal gear contact law: the massless play of Fig. 6b with rigid contact.

In the gap ``|phi| < b`` (``phi = theta_m / n - theta_s``) motor and screw move apart, each
with its own inertia. At a flank the impact is perfectly inelastic: the contact impulse ``P``
changes the motor's speed by ``-P / (n J_m)`` and the screw's by ``P / J_L``, so the angular
momentum reflected to the motor, ``J_m omega_m + (J_L / n) omega_s``, is conserved and both
leave at the common speed

.. math:: \\omega_m^+ = \\frac{J_m \\omega_m + (J_L / n) \\omega_s}{J_m + J_L / n^2},
    \\qquad \\omega_s^+ = \\omega_m^+ / n,

the kinetic energy lost going to ``impact_loss_j``. In contact the two move as one body of
inertia ``J_m + J_L / n^2`` (as the rigid gear, at ``phi = +-b``) while the constraint
torque the flank transmits to the screw, ``T_c = J_L domega_s/dt + B_s omega_s - T_g``
(with the guideway's and the ram weight's torques ``T_g``), pushes; once it would pull, the
bodies part into the gap again. With no play (``b = 0``) the flank that stops pushing hands
over to the other one, and the law is the rigid gear.

The law's modes (gap, contact +, contact -) are the servo drive's ``backlash`` modes and
its guards the drive's flank and contact-force guards, since an impact resets both speeds
and a contact holds them equal: only the mechanical body changes its own states.
"""

from __future__ import annotations

from dataclasses import dataclass

from edmsim.components.gear.common import ENABLED, HALF_WIDTH, law_kind
from edmsim.parameters.block import GearLawParams, number, switch

__all__ = ["KIND", "IdealBacklashParams", "Params", "body_contact"]

KIND = "ideal"
"""The law's name, the value of ``backlash.kind``."""


@dataclass(frozen=True, kw_only=True)
class IdealBacklashParams(GearLawParams):
    """Gear backlash of total width ``2 b`` at the screw side with rigid contact and perfectly
    inelastic impacts (``kind = "ideal"``, Fig. 6b's massless play). Default: the ``lee2016``
    preset's half width."""

    kind: str = law_kind(KIND)
    enabled: bool = switch(default=True, meaning=ENABLED)
    half_width_rad: float = number(ge=0, default=1.75e-3, **HALF_WIDTH)


Params = IdealBacklashParams


def body_contact(block: IdealBacklashParams) -> tuple[float, float, float, float, float]:
    """The drive's gear slots: ``(backlash on, b, k, c, rigid contact)``, a rigid contact (no
    stiffness or damping)."""
    return float(block.enabled), block.half_width_rad, 0.0, 0.0, 1.0
