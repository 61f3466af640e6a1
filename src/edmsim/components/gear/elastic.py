"""The elastic gear contact law (the default): Kelvin-Voigt contact at the flanks of the play
``2 b`` (Fig. 6b), ``T_c = max(0, k (|phi| - b) + c dphi/dt)`` while a flank is overlapped,
pushing only. Inside the gap motor and screw are decoupled and each keeps its inertia; the
modes (gap, contact +-, unloaded +-) and their guards are the servo drive's.
"""

from __future__ import annotations

from dataclasses import dataclass

from edmsim.components.gear.common import ENABLED, HALF_WIDTH, law_kind
from edmsim.parameters.block import GearLawParams, number, switch

__all__ = ["KIND", "BacklashParams", "Params", "body_contact"]

KIND = "elastic"
"""The law's name, the value of ``backlash.kind``."""


@dataclass(frozen=True, kw_only=True)
class BacklashParams(GearLawParams):
    """Gear backlash of total width ``2 b`` at the screw side (Fig. 6b), elastic contact
    (``kind = "elastic"``, the default law).

    Inside the gap motor and screw are decoupled and each keeps its inertia. In contact the
    gear transmits ``max(0, k (|phi| - b) + c dphi/dt)`` (pushing only). Defaults: the
    ``lee2016`` preset's (its docstring says where they come from), so that a new ``kind =
    "elastic"`` block starts there.
    """

    kind: str = law_kind(KIND)
    enabled: bool = switch(default=True, meaning=ENABLED)
    half_width_rad: float = number(ge=0, default=1.75e-3, **HALF_WIDTH)
    contact_stiffness_nm_per_rad: float = number(
        gt=0, default=1.0e3, unit="N·m/rad", typical=(1e2, 1e6),
        meaning="Torsional stiffness k of the gear mesh in contact",
        source="gearhead catalogues: torsional stiffness of about 0.03-300 N·m/arcmin for small to mid-size gearheads",
    )
    contact_damping_nm_s_per_rad: float = number(
        ge=0, default=0.4, unit="N·m·s/rad", typical=(1e-4, 10.0),
        meaning="Damping c of the gear mesh in contact (the contact pushes only)",
        source="chosen: damping ratios 0.01-2 of the mesh mode, c = 2 ζ √(k J), over the stiffness and inertia ranges",
    )


Params = BacklashParams


def body_contact(block: BacklashParams) -> tuple[float, float, float, float, float]:
    """The drive's gear slots: ``(backlash on, b, k, c, rigid contact)``, an elastic contact."""
    return (float(block.enabled), block.half_width_rad, block.contact_stiffness_nm_per_rad,
            block.contact_damping_nm_s_per_rad, 0.0)
