"""Published parameter sets, each in its own module with a citation for every value."""

from __future__ import annotations

from collections.abc import Callable

from edmsim.config.blocks import SystemParams
from edmsim.config.presets.lee2016 import lee2016
from edmsim.errors import ParameterError

__all__ = ["PRESETS", "get_preset", "lee2016"]

PRESETS: dict[str, Callable[[], SystemParams]] = {"lee2016": lee2016}
"""The published parameter sets by name; each is a function that returns a fresh :class:`SystemParams`."""


def get_preset(name: str) -> SystemParams:
    """The preset called ``name``."""
    try:
        return PRESETS[name]()
    except KeyError:
        raise ParameterError(f"preset = {name!r} is unknown: choose one of {', '.join(map(repr, PRESETS))}.") from None
