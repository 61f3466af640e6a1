"""What the commands share: where the parameters come from (``--config`` or ``--preset``),
the output folder option, and writing into it."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from edmsim.config.blocks import SystemParams
from edmsim.config.presets import PRESETS, get_preset
from edmsim.config.toml import load_config
from edmsim.io.files import remove_stale_temp_files, write_atomic

__all__ = ["clean", "load_params", "out_option", "source_options", "write_text"]


def source_options(command: Callable[..., Any]) -> Callable[..., Any]:
    """``--config FILE`` or ``--preset NAME`` (default: the lee2016 preset)."""
    command = click.option(
        "--preset", type=click.Choice(sorted(PRESETS)), help="Parameter preset to use  [default: lee2016]."
    )(command)
    return click.option(
        "--config", type=click.Path(dir_okay=False, path_type=Path),
        help="TOML parameter file (see `edmsim params`); it names its own base preset.",
    )(command)


def out_option(default: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """``--out FOLDER``, by default ``default``."""

    def add(command: Callable[..., Any]) -> Callable[..., Any]:
        return click.option(
            "--out", type=click.Path(file_okay=False, path_type=Path), default=Path(default), show_default=True,
            help="Output directory (it gets params.toml and provenance.json).",
        )(command)

    return add


def load_params(config: Path | None, preset: str | None) -> tuple[SystemParams, str]:
    """The parameters and a phrase saying where they came from."""
    if config is not None and preset is not None:
        raise click.UsageError("--config and --preset exclude each other: the config file names its own preset.")
    if config is not None:
        return load_config(config), f"the config file `{config}`"
    name = preset or "lee2016"
    return get_preset(name), f"the `{name}` preset"


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (never a half-written file)."""
    write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def clean(out: Path) -> None:
    """Remove edmsim's own temporary files that a killed run left in ``out`` (and its traces)."""
    for folder in (out, out / "traces"):
        remove_stale_temp_files(folder)
