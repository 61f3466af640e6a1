"""The tools around the model: ``params`` (the parameter file and its explanations),
``app`` (the browser playground), ``export-fmu`` and ``cache`` (the compile cache)."""

from __future__ import annotations

from pathlib import Path

import click

from edmsim.cli.common import load_params, source_options, write_text
from edmsim.components.controllers import CONTROLLERS
from edmsim.config.explain import explain
from edmsim.config.presets import PRESETS, get_preset
from edmsim.config.toml import to_toml
from edmsim.io.files import output_target, remove_stale_temp_files
from edmsim.simulation.experiments import EXPERIMENTS

__all__ = ["app", "cache", "export_fmu", "params"]


@click.command()
@click.option("--preset", type=click.Choice(sorted(PRESETS)), default="lee2016", show_default=True,
              help="Parameter preset.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path),
              help="Write the TOML to this file instead of stdout.")
@click.option(
    "--explain", "name", metavar="NAME",
    help="Instead, explain one field (motor.armature_resistance_ohm) or a whole block (motor): meaning, unit, "
    "typical range, its source and the preset's value.",
)
@click.option("--kind", type=click.Choice(sorted(CONTROLLERS)),
              help="With this controller kind and its default block (e.g. sliding_mode).")
def params(preset: str, out: Path | None, name: str | None, kind: str | None) -> None:
    """Print the full parameter set as TOML, a starting point for --config; each key has a
    comment with its meaning, unit, typical range and source."""
    chosen = get_preset(preset)
    if kind is not None and kind != chosen.controller.kind:
        chosen = chosen.with_values({"controller.kind": kind})
    text = to_toml(chosen, preset=preset) if name is None else explain(name, chosen, preset)
    if out is None:
        click.echo(text, nl=False)
    else:
        target = output_target(out)
        remove_stale_temp_files(target.parent, target.name)
        write_text(out, text)
        click.echo(f"Wrote {out}.")


@click.command()
@source_options
@click.option("--host", default="127.0.0.1", show_default=True, help="Address to serve on (loopback: this machine).")
@click.option("--port", type=click.IntRange(1, 65535), default=5006, show_default=True, help="Port to serve on.")
@click.option("--show", is_flag=True, help="Open the page in the default browser.")
def app(config: Path | None, preset: str | None, host: str, port: int, show: bool) -> None:
    """Serve the browser playground: sliders, live linear-vs-nonlinear plots, metrics, TOML download."""
    try:
        import bokeh  # noqa: F401 - checked before anything is compiled or served
        import panel  # noqa: F401

        from edmsim.app import is_loopback, serve, warm
    except ImportError as err:
        hint = 'pip install -e ".[app]"'
        raise click.ClickException(f"edmsim app needs Panel and Bokeh ({err.name} is missing): {hint}.") from None
    if not is_loopback(host):
        click.echo(f"Warning: --host {host} serves the playground beyond this machine: anyone who can reach it can run "
                   f"simulations here (a request must name {host} or a loopback address as its Host, else 403).",
                   err=True)
    system, source = load_params(config, preset)
    click.echo(f"Preparing the kernels for {source} (a first run compiles them: minutes) ...")
    warm(system)
    click.echo(f"Serving the edmsim playground on http://{host}:{port}/ (Ctrl+C stops it).")
    try:
        serve(host, port, base=system, show=show)
    except OSError as err:
        raise click.ClickException(f"cannot serve on {host}:{port}: {err.strerror or err}.") from None


@click.command("export-fmu")
@source_options
@click.option("--experiment", type=click.Choice(list(EXPERIMENTS)), default="edm", show_default=True,
              help="The system the FMU runs.")
@click.option("--fmi", type=click.Choice(["2", "3"]), default="2", show_default=True,
              help="FMI version: 2 (pythonfmu) or 3 (pythonfmu3).")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="The FMU file, NAME.fmu.")
def export_fmu(config: Path | None, preset: str | None, experiment: str, fmi: str, out: Path) -> None:
    """Write a co-simulation FMU of one experiment (every parameter an FMU parameter; docs/fmu.md)."""
    from edmsim.fmu import export_fmu as write_fmu

    system, source = load_params(config, preset)
    write_fmu(system, experiment, out, fmi=int(fmi))
    click.echo(f"Wrote {out}: FMI {fmi}.0 co-simulation FMU of the {experiment} experiment on {source}.")


@click.group()
def cache() -> None:
    """The compile cache of kernels ($EDMSIM_CACHE_DIR, else ~/.cache/edmsim): what it holds, and clearing it."""


@cache.command("info")
def cache_info() -> None:
    """The cache folder, its current and stale entries (kernels of other sources) and their size."""
    from edmsim.compiler.kernel_cache import cache_info as info

    click.echo(info().describe())


@cache.command("clear")
@click.option("--stale", is_flag=True, help="Remove only the stale entries (of other sources: edits, other versions).")
def cache_clear(stale: bool) -> None:
    """Remove the cache's entries (the next run compiles again: minutes)."""
    from edmsim.compiler.cache_folder import cache_folder
    from edmsim.compiler.kernel_cache import clear_cache

    removed = clear_cache(stale_only=stale)
    click.echo(f"Removed {removed} {'stale ' if stale else ''}entries from {cache_folder().path}.")
