"""The studies: ``sweep``, ``tune``, ``fit``, ``compare`` and ``benchmark``; each reads
its spec or options here and runs in :mod:`edmsim.studies` (imported when it runs)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from edmsim.cli.common import clean, load_params, source_options
from edmsim.io.provenance import check_folder, write_provenance

__all__ = ["benchmark", "compare", "fit", "sweep", "tune"]


def _tuning_budget(generations: int, population: int) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """``--generations`` and ``--population``: the tuning budget of every controller, by
    default ``generations`` generations of ``population`` candidates per tuned parameter."""

    def add(command: Callable[..., Any]) -> Callable[..., Any]:
        command = click.option("--population", type=click.IntRange(2, 100), default=population, show_default=True,
                               help="Candidates per tuned parameter and generation.")(command)
        return click.option("--generations", type=click.IntRange(1, 1000), default=generations, show_default=True,
                            help="Tuning generations per controller.")(command)

    return add


@click.command()
@click.argument("spec", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out", type=click.Path(file_okay=False, path_type=Path), required=True,
    help="Output directory; a sweep already there with the same spec resumes.",
)
@click.option("--scheduler", metavar="tcp://HOST:PORT", help="Run the chunks on this Dask scheduler  [default: here].")
@click.option(
    "--connect-timeout", type=click.FloatRange(min=0, max=3600, min_open=True), default=10.0, show_default=True,
    metavar="SECONDS", help="With --scheduler: the longest wait to connect, and for a first worker.",
)
@click.option("--progress/--no-progress", default=True, help="Progress bar on stderr  [default: on].")
def sweep(spec: Path, out: Path, scheduler: str | None, connect_timeout: float, progress: bool) -> None:
    """Run a parameter sweep from a TOML spec: chunked, resumable, local or on Dask."""
    from edmsim.studies.sweep import figure_path, load_sweep_spec, run_sweep

    run_sweep(spec, out, scheduler=scheduler, progress=progress, connect_timeout=connect_timeout)
    write_provenance(out, load_sweep_spec(spec).base)
    figure = figure_path(out)
    click.echo(f"Wrote metrics.parquet, metrics.nc{f' and {figure.name}' if figure else ''} to {out}.")


@click.command()
@click.argument("spec", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output directory.")
@click.option("--scheduler", metavar="tcp://HOST:PORT",
              help="Evaluate the candidates on this Dask scheduler  [default: here].")
@click.option("--progress/--no-progress", default=True, help="Progress bar on stderr  [default: on].")
def tune(spec: Path, out: Path, scheduler: str | None, progress: bool) -> None:
    """Tune a controller's parameters on the nonlinear plant from a TOML spec."""
    from edmsim.studies.tune import run_tune

    clean(out)
    result = run_tune(spec, out, scheduler=scheduler, progress=progress)  # it refuses a folder of other parameters
    write_provenance(out, result.spec.base)
    validation = result.validation
    if validation is not None:
        passed = int(validation["validated"].sum())
        click.echo(f"Validated on the {result.spec.validation_duration_s:g} s horizon: {passed} of the "
                   f"{len(validation)} best candidates still meet the constraints there.")
    if not result.feasible:
        click.echo(f"No candidate of {len(result.history)} met the constraints (no short circuit, no limit cycle, "
                   "no hunting, the voltage limit"
                   + (", on the validation horizon too" if validation is not None else "")
                   + "): best.toml holds the start. Widen the ranges or raise the budget.")
    click.echo(f"Cost {result.start_cost:.4g} at the start, {result.best_cost:.4g} tuned "
               f"({len(result.history)} evaluations):")
    for path, value in result.best_values.items():
        click.echo(f"  {path} = {value:.6g}")
    click.echo(f"Wrote best.toml, history.parquet, convergence.png, before_after.png and tune.json to {out}.")


@click.command()
@click.argument("spec", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output directory.")
@click.option("--progress/--no-progress", default=True, help="Progress bar on stderr (targets)  [default: on].")
def fit(spec: Path, out: Path, progress: bool) -> None:
    """Estimate parameters from measured traces ([[data]]) or target metrics ([[target]]) in a TOML spec."""
    from edmsim.studies.fit import run_fit, summary

    clean(out)
    result = run_fit(spec, out, progress=progress)  # it refuses a folder of other parameters
    write_provenance(out, result.spec.base)
    click.echo(summary(result, out))


@click.command()
@source_options
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output directory.")
@_tuning_budget(generations=15, population=6)
@click.option("--seeds", type=click.IntRange(1, 100), default=3, show_default=True,
              help="Independent tuning runs per controller (seeds SEED, SEED+1, ...).")
@click.option("--plants", type=click.IntRange(1, 1000), default=16, show_default=True,
              help="Perturbed plants every tuned controller is judged on.")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True,
              help="Base seed: of the first tuning run and of the perturbed plants.")
def compare(
    config: Path | None, preset: str | None, out: Path, generations: int, population: int, seeds: int, plants: int,
    seed: int,
) -> None:
    """Tune five controllers from several seeds with one budget and rank them on the nonlinear servo and EDM
    loops, perturbed plants included, with a test of significance."""
    from edmsim.studies.compare import run_compare

    system, source = load_params(config, preset)
    clean(out)
    run_compare(system, out, source, generations=generations, population=population, seeds=seeds, plants=plants,
                seed=seed)
    write_provenance(out, system)
    click.echo(f"Wrote compare.md, compare.json, compare_servo.png, compare_edm.png and tuned/*.toml to {out}.")


@click.command()
@source_options
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("benchmark"), show_default=True,
              help="Output directory.")
@click.option("--seeds", type=click.IntRange(3, 10000), default=40, show_default=True,
              help="Units every controller machines: pulse seeds SEED .. SEED+N-1, each on its own perturbed plant.")
@click.option("--duration", type=click.FloatRange(0.0, min_open=True), default=2.0, show_default=True,
              metavar="SECONDS", help="Machining measured in each unit's run (after a 0.2 s approach).")
@_tuning_budget(generations=8, population=5)
@click.option("--tuning-seeds", type=click.IntRange(1, 100), default=2, show_default=True,
              help="Tuning units every candidate machines: pulse seeds after the units', each its own plant.")
@click.option("--tuning-duration", type=click.FloatRange(0.0, min_open=True), default=2.0, show_default=True,
              metavar="SECONDS", help="Machining measured in each tuning run.")
@click.option("--seed", type=click.IntRange(0), default=0, show_default=True,
              help="First pulse seed, and the seed of the plants and of the tuning.")
@click.option("--workers", type=click.IntRange(1, 1024), default=None,
              help="Processes to spread the runs over  [default: the cores this process may use].")
@click.option("--scheduler", default=None, metavar="ADDRESS", help="Run on the Dask cluster at this scheduler.")
def benchmark(
    config: Path | None, preset: str | None, out: Path, seeds: int, duration: float, generations: int,
    population: int, tuning_seeds: int, tuning_duration: float, seed: int, workers: int | None,
    scheduler: str | None,
) -> None:
    """Tune every controller kind for MRR on the pulse-level process with one budget, machine with each over many
    seeds and perturbed plants, and test every machining measure against the PID."""
    from edmsim.studies.benchmark import run_benchmark

    system, source = load_params(config, preset)
    clean(out)
    check_folder(out, system)
    bench = run_benchmark(system, out, source, workers=workers, scheduler=scheduler, seeds=seeds, seed=seed,
                          duration_s=duration, generations=generations, population=population,
                          tuning_seeds=tuning_seeds, tuning_duration_s=tuning_duration)
    write_provenance(out, system)
    click.echo(f"{len(bench.units)} units x {len(bench.runs)} controllers, {duration:g} s of machining each.")
    click.echo(f"Wrote benchmark.md, benchmark.json, benchmark_runs.csv, benchmark.png and tuned/*.toml to {out}.")
