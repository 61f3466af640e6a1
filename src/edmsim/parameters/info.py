"""What a parameter field means, read from the field itself: its meaning, SI unit, typical
range and the range's source.

Every field of every parameter block declares its documentation next to its rule
(:func:`edmsim.parameters.block.number`, ``switch``, ``choice``); :func:`field_info` reads it
from the field's metadata, keyed by the dotted path (``"motor.armature_resistance_ohm"``). It
feeds ``help()`` on each block (:func:`block_doc`), the plausibility check
(:class:`PlausibilityWarning`) and, through :func:`edmsim.config.blocks.parameter_info`, the
comments of ``edmsim params``, ``edmsim params --explain NAME`` and the documentation pages.

The unit is the one the name's suffix names (:func:`edmsim.parameters.units.si_unit`) wherever
the suffix names one. The typical range is in SI; ``None`` marks switches and choices. A
source is a kind of reference (datasheet kinds, the friction literature, EDM handbooks, the
paper) or ``"chosen: why"`` where no reference gives a range.

>>> info = field_info("process.pulse_on_time_s", {"unit": "s", "meaning": "Pulse on time t_on",
...                   "typical": (1e-6, 1e-3), "source": "EDM literature on generators"})
>>> print(info.describe())
Pulse on time t_on [s]. Typical 1 µs to 1 ms; source: EDM literature on generators.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from edmsim.errors import PlausibilityWarning
from edmsim.parameters.units import display

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.errors import ParameterError

__all__ = [
    "ParameterInfo",
    "block_doc",
    "block_info",
    "check_plausible",
    "closest_path",
    "did_you_mean",
    "field_info",
    "format_range",
    "format_value",
    "unknown_path",
]


@dataclass(frozen=True)
class ParameterInfo:
    """What one parameter field means, its SI unit, its typical range (SI) and where that range comes from."""

    path: str
    meaning: str
    unit: str
    typical: tuple[float, float] | None
    source: str

    def describe(self, unit: bool = True) -> str:
        """Meaning (with the unit unless ``unit`` is false), typical range in display units and its source.

        >>> print(ParameterInfo("saturation.enabled", "Amplifier output voltage limit on", "", None,
        ...                     "a switch, on or off").describe())
        Amplifier output voltage limit on: a switch, on or off.
        """
        shown = f" [{self.unit}]" if unit and self.unit else ""
        if self.typical is None:
            return f"{self.meaning.rstrip('.')}{shown}: {self.source}."
        source = self.source if self.source.startswith(("chosen", "as ")) else f"source: {self.source}"
        return f"{self.meaning.rstrip('.')}{shown}. Typical {format_range(self.path, self.typical)}; {source}."


def field_info(path: str, metadata: Mapping[str, Any]) -> ParameterInfo | None:
    """The documentation a field declares in its metadata (:func:`edmsim.parameters.block.number`,
    ``switch``, ``choice``), or None for a field that declares none."""
    if "meaning" not in metadata:
        return None
    return ParameterInfo(path, metadata["meaning"], metadata["unit"], metadata["typical"], metadata["source"])


def block_info(section: str, block: type) -> dict[str, ParameterInfo]:
    """The documentation of every field of the dataclass ``block`` that declares one, keyed by path."""
    found = {}
    for f in dataclasses.fields(block):
        info = field_info(f"{section}.{f.name}", f.metadata)
        if info is not None:
            found[info.path] = info
    return found


def closest_path(name: str, candidates: Sequence[str]) -> str | None:
    """The candidate closest to ``name``, or None if none is close.

    >>> paths = ["motor.armature_resistance_ohm", "drivetrain.lead_m", "controller.kp_v_per_m"]
    >>> closest_path("motor.armature_resistnce_ohm", paths)
    'motor.armature_resistance_ohm'
    >>> closest_path("motor.lead_m", paths)  # the field sits in another block
    'drivetrain.lead_m'
    >>> closest_path("controller.kp", paths)  # the unit left out of the name
    'controller.kp_v_per_m'
    """
    import difflib

    matches = [p for p in candidates if p.startswith(f"{name}_")][:1]
    matches = matches or difflib.get_close_matches(name, candidates, n=1, cutoff=0.6)
    if not matches:  # the field's name under another section, or without one
        field = name.rpartition(".")[2]
        matches = [p for p in candidates if p.rpartition(".")[2] == field][:1]
    return matches[0] if matches else None


def did_you_mean(name: str, candidates: Sequence[str], every_path: Sequence[str] = ()) -> str:
    """The hint of an unknown name: the closest of ``candidates``, or of ``every_path`` when
    none of them is close."""
    match = closest_path(name, candidates) or closest_path(name, every_path)
    return f"did you mean {match!r}?" if match else "see `edmsim params --explain BLOCK` for the valid names."


def unknown_path(path: str, valid: Sequence[str], every_path: Sequence[str] = ()) -> ParameterError:
    """The one-sentence error for an unknown parameter path: it names the closest of
    ``valid``, or of ``every_path`` when none of ``valid`` is close."""
    from edmsim.errors import ParameterError

    return ParameterError(f"parameter path {path!r} is unknown: {did_you_mean(path, valid, every_path)}")


def format_value(path: str, value: float) -> str:
    """``value`` (SI) in the display unit that reads best, 3 significant digits.

    >>> format_value("experiment.initial_electrode_position_m", 280e-6)
    '280 µm'
    """
    shown = display(path, [value])
    return f"{value * shown.scale:.3g} {shown.unit}".rstrip()


def format_range(path: str, typical: tuple[float, float]) -> str:
    """A typical range in display units, ``"1 µs to 1 ms"``."""
    return f"{format_value(path, typical[0])} to {format_value(path, typical[1])}"


_WARNED: set[str] = set()
"""Paths that have warned in this process (each warns once)."""


def check_plausible(info: ParameterInfo, value: object) -> None:
    """Warn (:class:`PlausibilityWarning`, once per field per process) if ``value`` lies
    outside the typical range of the field ``info`` documents. Exactly zero, where a field
    allows it, means "none" (no friction, no filter, continuous control) and never warns."""
    path = info.path
    if info.typical is None or path in _WARNED or isinstance(value, bool):
        return
    if not isinstance(value, (int, float)) or value == 0 or not math.isfinite(value):
        return
    low, high = info.typical
    if low <= value <= high:
        return
    _WARNED.add(path)
    warnings.warn(
        f"{path} = {format_value(path, value)} is outside its typical range of {format_range(path, info.typical)}; "
        "the run goes on.",
        PlausibilityWarning,
        stacklevel=_outside_edmsim(),
    )


def _outside_edmsim() -> int:
    """The stack level of the first caller outside edmsim and dataclasses (where the value came from)."""
    level, frame = 2, sys._getframe(2)
    inside = ("edmsim", "dataclasses")
    while frame.f_back is not None and frame.f_globals.get("__name__", "").partition(".")[0] in inside:
        level, frame = level + 1, frame.f_back
    return level


def block_doc(section: str, fields: Mapping[str, tuple[str, Mapping[str, Any]]]) -> str:
    """A numpydoc ``Parameters`` section for the fields (name -> (type, metadata)) of block
    ``section`` that declare their documentation; nothing if none does."""
    lines = []
    for name, (kind, metadata) in fields.items():
        info = field_info(f"{section}.{name}", metadata)
        if info is not None:
            lines.append(f"{name} : {kind}, {info.unit}" if info.unit else f"{name} : {kind}")
            lines.append(f"    {info.describe(unit=False)}")
    return "\n".join(["", "", "Parameters", "----------", *lines]) + "\n" if lines else ""
