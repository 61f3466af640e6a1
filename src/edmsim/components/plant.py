"""The plant's parts, in one place: every composition of edmsim (the experiments, the
stepping API and through them machining, the FMU, the linearisation, the warm-up) takes
them from :func:`with_plant`, so adding a plant part is one line here.
"""

from __future__ import annotations

from collections.abc import Sequence

from edmsim.components import amplifier, servo_drive
from edmsim.components.base import Component
from edmsim.components.friction import friction_components

__all__ = ["with_plant"]


def with_plant(parts: Sequence[Component], friction: str = "karnopp") -> tuple[Component, ...]:
    """The components of a composition: the plant (the servo drive, its amplifier) before
    ``parts`` (what drives it: a source, a controller, the process ...), and the plant laws'
    own components (the friction law ``friction``'s, if it has one) after them, so that the
    states keep their layout (the drive's first, a law's last)."""
    return (servo_drive.COMPONENT, amplifier.COMPONENT, *parts, *friction_components(friction))
