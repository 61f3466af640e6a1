"""What every spec file (``sweep``, ``tune``, ``fit``) checks alike: that each table is a
table with known keys, and the parameter set it starts from (``preset`` or ``config``,
never both, then the ``[base]`` changes). Each error is one sentence naming the field, its
value (at most 80 characters of it) and what is allowed."""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from edmsim.config.blocks import SystemParams
from edmsim.config.presets import get_preset
from edmsim.config.toml import load_config
from edmsim.errors import ParameterError

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.simulation.experiments import Model

__all__ = ["spec_table", "spec_entry", "spec_start", "spec_base", "spec_number", "spec_integer", "spec_model_and_base"]


def spec_table(doc: Mapping[str, Any], name: str, allowed: Collection[str] | None = None) -> dict[str, Any]:
    """The spec's ``[name]`` table (empty if absent), refused if it is not a table or holds a
    key outside ``allowed`` (any key without ``allowed``)."""
    table = doc.get(name, {})
    if not isinstance(table, dict):
        raise ParameterError(f"{name} = {table!r:.80} has the wrong type: expected a table [{name}].")
    for key in table:
        if allowed is not None and key not in allowed:
            raise ParameterError(f"unknown key '{name}.{key}': allowed keys in [{name}] are {', '.join(allowed)}.")
    return table


def spec_entry(name: str, entry: Any, required: str, optional: Collection[str]) -> dict[str, Any]:
    """One ``[[...]]`` entry ``name`` (``data[0]``): a table with the key ``required`` and
    any of ``optional``, else one sentence."""
    if not isinstance(entry, dict):
        raise ParameterError(f"{name} = {entry!r:.80} has the wrong type: expected a table with {required!r}.")
    for key in entry:
        if key != required and key not in optional:
            raise ParameterError(
                f"unknown key '{name}.{key}': allowed keys in {name} are {', '.join((required, *optional))}."
            )
    if required not in entry:
        raise ParameterError(f"{name} needs {required!r}.")
    return entry


def spec_start(name: str, table: Mapping[str, Any], root: Path) -> SystemParams:
    """The parameters the ``[name]`` table starts from: its ``preset`` (default ``lee2016``) or
    its ``config`` file (relative to ``root``), never both."""
    if "preset" in table and "config" in table:
        raise ParameterError(
            f"{name}.preset and {name}.config exclude each other: the config file names its own preset."
        )
    if "config" in table:
        if not isinstance(table["config"], str):
            raise ParameterError(
                f"{name}.config = {table['config']!r:.80} has the wrong type: expected a path to a TOML parameter file."
            )
        return load_config(root / table["config"])
    preset = table.get("preset", "lee2016")
    if not isinstance(preset, str):
        raise ParameterError(
            f"{name}.preset = {preset!r:.80} has the wrong type: expected a preset name such as 'lee2016'."
        )
    try:
        return get_preset(preset)
    except ParameterError as err:
        raise ParameterError(f"{name}.{err}") from None


def spec_base(start: SystemParams, doc: Mapping[str, Any]) -> SystemParams:
    """``start`` changed by the spec's ``[base]`` table of ``"section.field" = value``."""
    overrides = doc.get("base", {})
    if not isinstance(overrides, dict):
        raise ParameterError(
            f'base = {overrides!r:.80} has the wrong type: expected a table of "section.field" = value.'
        )
    try:
        return start.with_values(overrides)
    except ParameterError as err:
        raise ParameterError(f"[base]: {err}") from None


def spec_number(name: str, value: Any, *, positive: bool = False) -> float:
    """``value`` of spec field ``name`` as a finite number (> 0 if ``positive``), or a one-sentence refusal."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ParameterError(f"{name} = {value!r:.80} has the wrong type: expected a finite number.")
    if positive and value <= 0:
        raise ParameterError(f"{name} = {value!r:.80} is not allowed: it must be > 0.")
    return float(value)


def spec_integer(name: str, value: Any, minimum: int, maximum: int) -> int:
    """``value`` of spec field ``name`` as a whole number in ``[minimum, maximum]``, or a one-sentence refusal."""
    if isinstance(value, bool) or not isinstance(value, int) or not minimum <= value <= maximum:
        raise ParameterError(
            f"{name} = {value!r:.80} is not allowed: it must be a whole number from {minimum} to {maximum}."
        )
    return value


def spec_model_and_base(name: str, table: dict[str, Any], root: Path | str) -> tuple[Model, SystemParams]:
    """The ``model`` of a ``[tune]`` or ``[fit]`` table and the parameters it starts from: its
    ``preset`` or its ``config`` file (relative to ``root``), never both."""
    model = table.get("model", "nonlinear")
    if model not in ("linear", "nonlinear"):
        raise ParameterError(f"{name}.model = {model!r:.80} is not allowed: choose 'linear' or 'nonlinear'.")
    return model, spec_start(name, table, Path(root))
