"""Where a result came from: every output folder holds the exact parameters
(``params.toml``) and ``provenance.json`` (edmsim, Python, NumPy, SciPy and numba versions,
the command line, the parameters' hash and the time), and a folder made with other
parameters is refused instead of mixing results."""

from __future__ import annotations

import datetime as _dt
import hashlib
import platform
import shlex
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from edmsim.config.blocks import SystemParams
from edmsim.config.toml import parse_config, read_toml, to_toml
from edmsim.errors import ParameterError
from edmsim.io.files import write_atomic, write_json

__all__ = ["check_folder", "provenance", "write_provenance"]


def _version(package: str) -> str:
    try:
        return version(package)
    except PackageNotFoundError:  # pragma: no cover - every one is a dependency
        return "not installed"


def provenance(params: SystemParams) -> dict[str, Any]:
    """Versions, command line, time and the SHA-256 of the parameters' TOML (without its comments)."""
    return {
        "edmsim": _version("edmsim"),
        "python": platform.python_version(),
        "numpy": _version("numpy"),
        "scipy": _version("scipy"),
        "numba": _version("numba"),
        "command": shlex.join(["edmsim", *sys.argv[1:]] if Path(sys.argv[0]).name == "edmsim" else sys.argv),
        "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "params_sha256": hashlib.sha256(to_toml(params, comments=False).encode()).hexdigest(),
    }


def check_folder(out: Path, params: SystemParams) -> None:
    """Refuse ``out`` if it holds results of other parameters (its ``params.toml`` holds
    other values, or cannot be read; its comments do not count)."""
    existing = out / "params.toml"
    if not existing.is_file():
        return
    try:
        same = parse_config(read_toml(existing)[1], str(existing)) == params
    except ParameterError:
        same = False
    if not same:
        raise ParameterError(
            f"{out} holds results of other parameters (its params.toml differs): use another --out, or delete it."
        )


def write_provenance(out: Path, params: SystemParams) -> None:
    """Write ``params.toml`` and ``provenance.json`` into ``out``."""
    text = to_toml(params)
    write_atomic(out / "params.toml", lambda tmp: tmp.write_text(text, encoding="utf-8"))
    write_json(out / "provenance.json", provenance(params))
