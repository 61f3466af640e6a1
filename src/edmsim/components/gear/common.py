"""What every gear contact law's block shares: its ``kind`` field and the play's documentation."""

from __future__ import annotations

from typing import Any

from edmsim.parameters.block import NumberDoc, choice

__all__ = ["ENABLED", "HALF_WIDTH", "law_kind"]

ENABLED = "Gear backlash on (Fig. 6b); off: the rigid gear, as in the linear model"
"""The meaning of every law's ``enabled`` switch."""
HALF_WIDTH: NumberDoc = {
    "unit": "rad", "typical": (1e-4, 1e-2),
    "meaning": "Backlash half width b at the screw side (total play 2 b)",
    "source": "gearhead catalogues: total backlash of 1-3 arcmin (precision planetary) to 10-60 arcmin (spur gear "
              "pairs)",
}
"""The documentation of every law's ``half_width_rad``."""


def law_kind(kind: str) -> Any:
    """The ``kind`` field of gear law ``kind``'s block: the only value it takes is its own."""
    return choice(choices=(kind,), default=kind, meaning="Gear contact law, each with its own block of fields: "
                  "'elastic' (Kelvin-Voigt contact, the default) or 'ideal' (rigid contact, inelastic impacts, "
                  "Fig. 6b); backlash.enabled = false is the rigid gear")
