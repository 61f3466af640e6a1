"""TOML configuration: the full parameter set as a file, and back.

A file has one table per block (``[motor]``, ``[friction]``, ...), with the field names of
:mod:`edmsim.config.blocks`. An optional top-level ``preset = "lee2016"`` names the base; keys that
the file leaves out keep the preset's value. Unknown keys, wrong types, NaN, infinities and
out-of-range values are refused with one sentence naming the field.
"""

from __future__ import annotations

import dataclasses
import inspect
import os
import re
import stat
import textwrap
import tomllib
from pathlib import Path
from typing import Any, BinaryIO

import tomli_w

from edmsim.config.blocks import BLOCKS, SystemParams, kinds, matched_control_gain_m_per_v
from edmsim.config.presets import get_preset
from edmsim.errors import ParameterError
from edmsim.parameters.info import block_info, closest_path, format_value

__all__ = ["load_config", "open_regular", "parse_config", "read_toml", "to_toml"]

MAX_TOML_BYTES = 16 * 2**20
"""The largest parameter or sweep file read (16 MiB); a longer one is refused, not read."""

_HEADER = (
    "# edmsim parameter set: SI units, the unit is in each name. Edit and run with\n"
    "# edmsim simulate --config FILE.toml --experiment edm --model nonlinear --out DIR\n"
    "# Above each key: its meaning [SI unit], its typical range in display units and the range's source\n"
    "# (edmsim params --explain NAME). A value outside its typical range warns; the run goes on.\n"
)


def _comment(text: str) -> list[str]:
    """``text`` as comment lines; a number keeps its unit on its line."""
    kept = re.sub(r"(\d) (?=[^\s\d(])", "\\1\u00a0", text)
    lines = textwrap.wrap(kept, width=98, initial_indent="# ", subsequent_indent="#   ", break_on_hyphens=False)
    return [line.replace("\u00a0", " ") for line in lines]


def _field_comment(params: SystemParams, path: str) -> list[str]:
    section = path.partition(".")[0]
    lines = _comment(block_info(section, type(getattr(params, section)))[path].describe())
    if path == "process.control_gain_m_per_v":
        matched = matched_control_gain_m_per_v(params)
        lines += _comment(
            f"Matched to these process values: {format_value(path, matched)} "
            "(edmsim.matched_control_gain_m_per_v); set that to keep the position loop's gain near the reference."
        )
    return lines


def to_toml(params: SystemParams, preset: str | None = None, comments: bool = True) -> str:
    """The full parameter set as TOML text (``preset`` is written as the base if given); with
    ``comments``, each block and key stands under its meaning, unit, typical range and source."""
    if not comments:
        return tomli_w.dumps({**({"preset": preset} if preset else {}), **params.to_dict()})
    lines = [(_HEADER + (tomli_w.dumps({"preset": preset}) if preset else "")).rstrip("\n")]
    for section, values in params.to_dict().items():
        summary = inspect.cleandoc(type(getattr(params, section)).__doc__ or "").split("\n\n")[0]
        lines += ["", *_comment(" ".join(summary.split()))]
        for line in tomli_w.dumps({section: values}).splitlines():
            key = line.partition(" = ")[0]
            if key in values:
                lines += _field_comment(params, f"{section}.{key}")
            lines.append(line)
    return "\n".join(lines) + "\n"


def parse_config(doc: dict[str, Any], source: str = "config") -> SystemParams:
    """Build a :class:`SystemParams` from a parsed TOML document (see the module docstring)."""
    doc = dict(doc)
    preset = doc.pop("preset", "lee2016")
    if not isinstance(preset, str):
        raise ParameterError(
            f"{source}: preset = {preset!r} has the wrong type: expected a preset name such as 'lee2016'."
        )
    try:
        base = get_preset(preset)
    except ParameterError as err:
        raise ParameterError(f"{source}: {err}") from None
    blocks: dict[str, Any] = {}
    for section, values in doc.items():
        if section not in BLOCKS:
            allowed = ", ".join(["preset", *BLOCKS])
            raise ParameterError(
                f"{source}: unknown key {section!r}{_did_you_mean(section, list(BLOCKS))}; "
                f"allowed top-level keys are {allowed}."
            )
        if not isinstance(values, dict):
            raise ParameterError(f"{source}: {section} = {values!r} has the wrong type: expected a table [{section}].")
        try:
            names = {f.name for f in dataclasses.fields(base.block_class(section, values.get("kind")))}
        except ParameterError as err:
            raise ParameterError(f"{source}: {err}") from None
        for key in values:
            if key not in names:
                kind = values.get("kind") if kinds(section) else None
                which = f" with kind = {kind!r}" if kind is not None else ""
                hint = " (a new kind starts from its own defaults: remove the other kind's keys)" if which else ""
                owners = [k for k, module in kinds(section).items()
                          if key in {f.name for f in dataclasses.fields(module.Params)}]
                hint += f" ('{key}' belongs to kind = {owners[0]!r})" if owners else ""
                raise ParameterError(
                    f"{source}: unknown key '{section}.{key}'{_did_you_mean(key, sorted(names))}; allowed keys in "
                    f"[{section}]{which} are {', '.join(sorted(names))}{hint}."
                )
        try:
            blocks[section] = base.replace_block(section, values)
        except ParameterError as err:
            raise ParameterError(f"{source}: {err}") from None
    try:
        return dataclasses.replace(base, **blocks)
    except ParameterError as err:
        raise ParameterError(f"{source}: {err}") from None


def _did_you_mean(name: str, candidates: list[str]) -> str:
    match = closest_path(name, candidates)
    return f" (did you mean {match!r}?)" if match else ""


def open_regular(path: Path, kind: str) -> BinaryIO:
    """``path`` open for binary reading; one sentence naming ``kind`` ("TOML file") if it
    cannot be opened or is not a regular file (a FIFO is refused, not waited for)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))  # a FIFO must not block the open
    except OSError as err:
        raise ParameterError(f"{path}: cannot read the {kind} ({err.strerror}).") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        what = "a folder" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode) else "a device or special file"
        raise ParameterError(f"{path}: cannot read the {kind}: it is {what}, not a regular file.")
    return os.fdopen(fd, "rb")


def read_toml(path: Path) -> tuple[str, dict[str, Any]]:
    """The text and parsed document of a TOML file; every error is one sentence."""
    with open_regular(path, "TOML file") as file:
        size = os.fstat(file.fileno()).st_size
        if size > MAX_TOML_BYTES:
            raise ParameterError(
                f"{path}: the file has {size} bytes, which is not allowed: "
                f"a TOML file may have at most {MAX_TOML_BYTES} bytes."
            )
        try:
            data = file.read(MAX_TOML_BYTES + 1)
        except OSError as err:
            raise ParameterError(f"{path}: cannot read the file ({err.strerror}).") from None
    try:
        text = data.decode("utf-8").removeprefix("\ufeff")  # a UTF-8 byte order mark is accepted
    except UnicodeDecodeError as err:
        raise ParameterError(f"{path}: not valid TOML (TOML files are UTF-8; byte {err.start} is not).") from None
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ParameterError(f"{path}: not valid TOML ({err}).") from None


def load_config(path: str | Path) -> SystemParams:
    """Read a TOML parameter file; every error is one :class:`ParameterError` sentence."""
    path = Path(path)
    return parse_config(read_toml(path)[1], str(path))
