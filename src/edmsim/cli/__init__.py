"""The ``edmsim`` command line: ``params``, ``simulate``, ``reproduce``, ``sweep``, ``tune``,
``fit``, ``compare``, ``benchmark``, ``app``, ``export-fmu``, ``pulse``, ``machine`` and ``cache``.

Every bad input (unknown preset, bad config file, unknown experiment or model) ends in one
sentence on stderr, ``Error: ...``, and a non-zero exit status, never a traceback.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click
import numpy as np

from edmsim.compiler.cache_folder import CacheWarning
from edmsim.components.controllers import CONTROLLERS, controller_label
from edmsim.config.blocks import SolverParams, SystemParams
from edmsim.config.explain import explain
from edmsim.config.presets import PRESETS, get_preset
from edmsim.config.toml import load_config, to_toml
from edmsim.errors import ParameterError, PlausibilityWarning, SimulationError
from edmsim.io.files import output_target, remove_stale_temp_files, write_atomic, write_json
from edmsim.io.provenance import check_folder, write_provenance
from edmsim.parameters.units import display
from edmsim.reporting.plotting import note_beyond_supply, plot_signal, save_figure
from edmsim.reporting.report import MODELS, build_report, findings, format_metric
from edmsim.simulation.experiments import EXPERIMENTS, Model, check_solver, recorded_signals
from edmsim.simulation.experiments import simulate as run_experiment
from edmsim.simulation.result import SimulationResult
from edmsim.simulation.warm import warm_kernels

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

__all__ = ["main"]


@dataclass(frozen=True)
class _Figure:
    """One of the paper's figures: which signal of which experiment, titled how."""

    filename: str
    experiment: str
    signal: str
    label: str
    title: Callable[[SystemParams], str]
    reference: bool = False
    zoom_start: bool = False


_FIGURES = (
    _Figure(
        "fig09_open_loop_speed.png", "open-loop", "motor_speed_rad_s", "motor speed",
        lambda p: f"Fig. 9: open-loop motor speed after a {p.experiment.open_loop_voltage_v:g} V step",
    ),
    _Figure(
        "fig10_servo_velocity.png", "servo", "electrode_velocity_m_s", "electrode velocity",
        lambda p: f"Fig. 10: {controller_label(p.controller.kind)} servo, electrode velocity (negative = towards the "
        "workpiece)",
        zoom_start=True,
    ),
    _Figure(
        "fig11_servo_position.png", "servo", "electrode_position_m", "electrode position",
        lambda p: (
            f"Fig. 11: {controller_label(p.controller.kind)} servo, electrode position to the "
            f"{p.experiment.servo_target_position_m * 1e6:.4g} µm target"
        ),
        reference=True,
    ),
    _Figure(
        "fig12_edm_gap.png", "edm", "gap_m", "gap electrode − workpiece",
        lambda p: f"Fig. 12: complete EDM system, gap from {p.experiment.initial_electrode_position_m * 1e6:.4g} µm "
        f"to the {EXPERIMENTS['edm'].reference(p) * 1e6:.4g} µm reference gap",
        reference=True,
    ),
)


_ZOOM_FROM = 0.4
"""The zoom panel of a figure with a reference shows the run from this fraction on."""
_ZOOM_START = 0.3
"""The zoom panel of a ``zoom_start`` figure shows the run up to this fraction."""


class _Group(click.Group):
    """Turns every error into one sentence on stderr at the boundary (no usage block, no traceback)."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            with warnings.catch_warnings():  # restores showwarning when the command ends
                warnings.showwarning = _show_warning
                return super().invoke(ctx)
        except click.UsageError as err:
            err.ctx = None  # print only "Error: ...", keep the usage exit status 2
            raise
        except (ParameterError, SimulationError) as err:
            raise click.ClickException(str(err)) from None
        except (FileExistsError, NotADirectoryError) as err:
            raise click.ClickException(f"cannot write into {err.filename}: it exists and is not a folder.") from None
        except OSError as err:
            raise click.ClickException(f"cannot write {err.filename or 'the output'}: {err.strerror}.") from None


def _show_warning(
    message: Warning | str, category: type[Warning], filename: str, lineno: int, file: Any = None, line: Any = None
) -> None:
    """A :class:`PlausibilityWarning` or :class:`CacheWarning` as one line ``Warning: ...`` on
    stderr; others as Python shows them."""
    from edmsim.fmu import FmuWarning

    if issubclass(category, (PlausibilityWarning, CacheWarning, FmuWarning)):
        click.echo(f"Warning: {message}", err=True)
    else:
        click.echo(warnings.formatwarning(message, category, filename, lineno, line), err=True, nl=False)


def _source_options(command: Callable[..., Any]) -> Callable[..., Any]:
    """``--config FILE`` or ``--preset NAME`` (default: the lee2016 preset)."""
    command = click.option(
        "--preset", type=click.Choice(sorted(PRESETS)), help="Parameter preset to use  [default: lee2016]."
    )(command)
    return click.option(
        "--config", type=click.Path(dir_okay=False, path_type=Path),
        help="TOML parameter file (see `edmsim params`); it names its own base preset.",
    )(command)


def _out_option(default: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    def add(command: Callable[..., Any]) -> Callable[..., Any]:
        return click.option(
            "--out", type=click.Path(file_okay=False, path_type=Path), default=Path(default), show_default=True,
            help="Output directory (it gets params.toml and provenance.json).",
        )(command)

    return add


def _load(config: Path | None, preset: str | None) -> tuple[SystemParams, str]:
    """The parameters and a phrase saying where they came from."""
    if config is not None and preset is not None:
        raise click.UsageError("--config and --preset exclude each other: the config file names its own preset.")
    if config is not None:
        return load_config(config), f"the config file `{config}`"
    name = preset or "lee2016"
    return get_preset(name), f"the `{name}` preset"


def _read_metrics(path: Path) -> dict[str, Any]:
    """An existing metrics.json (experiment -> model -> metrics), or an empty one."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


def _write_text(path: Path, text: str) -> None:
    write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def _summary(result: SimulationResult) -> str:
    """Metrics of one run, one per line, in display units."""
    lines = [f"{result.experiment.name}, {result.model} model ({result.experiment.title(result.params)}):"]
    for name, value in result.reported_metrics.items():
        lines.append(f"  {display(name).label:<26} {format_metric(name, value)}")
    return "\n".join(lines)


def _figure_title(fig: _Figure, system: SystemParams) -> str:
    """The figure's title: the paper's figure number only for the paper's preset."""
    title = fig.title(system)
    if system == get_preset("lee2016"):
        return title
    number, text = title.split(": ", 1)
    return f"{text[0].upper()}{text[1:]} (edited parameters, not the lee2016 preset of the paper's {number})"


def _plot_figure(fig: _Figure, by_model: dict[str, SimulationResult], system: SystemParams) -> Axes:
    """One paper figure; with a reference, a second panel zooms on the approach to it, and
    with ``zoom_start`` on the start of the run."""
    from matplotlib.figure import Figure

    runs = list(by_model.values())
    if not fig.reference and not fig.zoom_start:
        ax = plot_signal(runs, fig.signal, label=fig.label)
        ax.set_title(_figure_title(fig, system))
        note_beyond_supply(ax, runs)
        return ax
    reference = EXPERIMENTS[fig.experiment].reference(system) if fig.reference else None
    figure = Figure(figsize=(11.0, 4.4), layout="constrained")
    ax, zoom = figure.subplots(1, 2, width_ratios=(3, 2))
    plot_signal(runs, fig.signal, ax, reference=reference, label=fig.label)
    plot_signal(runs, fig.signal, zoom, reference=reference, label=fig.label)
    end_s = runs[0].time_s[-1]
    start_s, stop_s = (0.0, _ZOOM_START * end_s) if fig.zoom_start else (_ZOOM_FROM * end_s, end_s)
    window = [r[fig.signal][(r.time_s >= start_s) & (r.time_s <= stop_s)] for r in runs]
    low, high = min(w.min() for w in window), max(w.max() for w in window)
    if reference is not None:
        low, high = min(low, reference), max(high, reference)
    # the units plot_signal chose, from the same values
    time = display("time_s", np.concatenate([r.time_s for r in runs]))
    shown = display(fig.signal, np.concatenate([r[fig.signal] for r in runs]))
    pad = 0.15 * (high - low)
    zoom.set_xlim(start_s * time.scale, stop_s * time.scale)
    zoom.set_ylim((low - pad) * shown.scale, (high + pad) * shown.scale)
    zoom.get_legend().remove()
    part = f"first {100 * _ZOOM_START:.0f} %" if fig.zoom_start else f"last {100 * (1 - _ZOOM_FROM):.0f} %"
    zoom.set_title(f"zoom: {part} of the run", fontsize="medium")
    note_beyond_supply(ax, runs)
    figure.suptitle(_figure_title(fig, system))
    return ax


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="edmsim")
def main() -> None:
    """EDM servo gap control simulator after Lee et al. 2016."""


@main.command()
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
        _write_text(out, text)
        click.echo(f"Wrote {out}.")


def _clean(out: Path) -> None:
    """Remove edmsim's own temporary files that a killed run left in ``out`` (and its traces)."""
    for folder in (out, out / "traces"):
        remove_stale_temp_files(folder)


def _pulse_signals() -> tuple[str, ...]:
    """The signals the pulse metrics read."""
    from edmsim.studies.pulse_analysis import RUN_SIGNALS

    return RUN_SIGNALS


def _run(system: SystemParams, experiment: str, model: Model, solver: SolverParams | None = None,
         signals: list[str] | None = None) -> SimulationResult:
    """One run (recording ``signals``, default all); a run whose metrics are not finite is a failure, never a
    result."""
    result = run_experiment(system, experiment, model, solver=solver, signals=signals, progress=True)
    bad = [f"{k} = {v}" for k, v in result.metrics.items() if isinstance(v, float) and math.isinf(v)]
    if bad:
        raise SimulationError(
            f"{experiment} ({model}) ended with a non-finite result ({', '.join(bad)}): check the parameters."
        )
    return result


@main.command()
@_source_options
@click.option("--experiment", type=click.Choice(list(EXPERIMENTS)), default="edm", show_default=True,
              help="Experiment.")
@click.option("--model", type=click.Choice(MODELS), default="nonlinear", show_default=True, help="Servo model.")
@_out_option("simulation")
@click.option(
    "--output-interval", type=float, metavar="SECONDS",
    help="Trace row spacing (solver.output_interval_s); the duration must be a whole multiple of it.",
)
@click.option(
    "--trace-format", type=click.Choice(["csv", "parquet"]), default="csv", show_default=True,
    help="File format of the trace.",
)
@click.option("--no-trace", is_flag=True, help="Write no trace file (metrics.json and the PNG only).")
@click.option(
    "--signals", metavar="NAME,...",
    help="Record only these signals (comma-separated) and write them to the trace, with time_s; the metrics "
    "and the figure record their own as well. Saves time and memory on long runs  [default: the experiment's "
    "trace columns].",
)
def simulate(
    config: Path | None, preset: str | None, experiment: str, model: Model, out: Path,
    output_interval: float | None, trace_format: str, no_trace: bool, signals: str | None,
) -> None:
    """Run one experiment on one model: trace CSV, metrics.json (merged) and a PNG in --out."""
    system, _ = _load(config, preset)
    wanted = None if signals is None else [name.strip() for name in signals.split(",") if name.strip()]
    if wanted is not None and not wanted:
        raise click.UsageError(f"--signals {signals!r}: give at least one signal name.")
    solver = None
    if output_interval is not None:
        try:
            solver = system.solver.replace(output_interval_s=output_interval)
            check_solver(system, experiment, solver)
        except ParameterError as err:
            raise click.UsageError(f"--output-interval {output_interval!r}: {err}") from None
    _clean(out)
    check_folder(out, system)  # the parameter file's values; an --output-interval is in provenance.json's command
    recorded = None
    if wanted is not None:
        try:
            recorded_signals(system.model(model), experiment, wanted)
        except ParameterError as err:
            raise click.UsageError(f"--signals {signals!r}: {err}") from None
        pulse = system.process.model == "pulse" and experiment == "edm"
        supply_note = ("motor_voltage_v",)  # the figure notes a motor voltage beyond the supply
        recorded = [*wanted, *EXPERIMENTS[experiment].metric_signals, *supply_note,
                    *(_pulse_signals() if pulse else ())]
    result = _run(system, experiment, model, solver, recorded)
    write_provenance(out, system)
    stem = f"{experiment}_{model}"
    trace = None
    if not no_trace:
        path = out / "traces" / f"{stem}.{trace_format}"
        trace = result.to_parquet(path, wanted) if trace_format == "parquet" else result.to_csv(path, wanted)
    metrics_path = out / "metrics.json"
    doc = _read_metrics(metrics_path)
    by_model = doc.get(experiment)
    metrics: dict[str, Any] = dict(result.reported_metrics)
    if result.params.process.model == "pulse" and experiment == "edm":
        from edmsim.studies.pulse_analysis import run_metrics

        metrics["pulse"] = run_metrics(result)  # the gap states, MRR and the seed that made them
    doc[experiment] = {**(by_model if isinstance(by_model, dict) else {}), model: metrics}
    write_json(metrics_path, doc)
    figure = save_figure(result.plot(), out / f"{stem}.png")
    click.echo(_summary(result))
    click.echo(
        f"Wrote {trace}, {metrics_path} and {figure}." if trace else f"Wrote {metrics_path} and {figure} (no trace)."
    )


@main.command()
@_source_options
@_out_option("results")
def reproduce(config: Path | None, preset: str | None, out: Path) -> None:
    """Run every experiment on both models: the paper's figures, traces, metrics.json and report.md."""
    system, source = _load(config, preset)
    _clean(out)
    check_folder(out, system)
    results: dict[str, dict[str, SimulationResult]] = {}
    warm_kernels(system, [(e, m) for e in EXPERIMENTS for m in MODELS], progress=True)
    for experiment in EXPERIMENTS:
        results[experiment] = {}
        for model in MODELS:
            click.echo(f"Running {experiment} ({model}) ...")
            result = _run(system, experiment, model)
            result.to_csv(out / "traces" / f"{experiment}_{model}.csv")
            results[experiment][model] = result
    captions = {}
    for fig in _FIGURES:
        save_figure(_plot_figure(fig, results[fig.experiment], system), out / fig.filename)
        captions[_figure_title(fig, system)] = fig.filename
    write_json(out / "metrics.json", {e: {m: r.reported_metrics for m, r in by.items()} for e, by in results.items()})
    _write_text(out / "report.md", build_report(results, source, captions))
    write_provenance(out, system)
    for finding in findings(results):
        click.echo(f"{finding.verdict:<15} {finding.claim}")
    traces = sum(map(len, results.values()))
    click.echo(f"Wrote {len(_FIGURES)} figures, {traces} traces, metrics.json and report.md to {out}.")


@main.command()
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


@main.command()
@click.argument("spec", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output directory.")
@click.option("--scheduler", metavar="tcp://HOST:PORT",
              help="Evaluate the candidates on this Dask scheduler  [default: here].")
@click.option("--progress/--no-progress", default=True, help="Progress bar on stderr  [default: on].")
def tune(spec: Path, out: Path, scheduler: str | None, progress: bool) -> None:
    """Tune a controller's parameters on the nonlinear plant from a TOML spec."""
    from edmsim.studies.tune import run_tune

    _clean(out)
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


@main.command()
@click.argument("spec", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output directory.")
@click.option("--progress/--no-progress", default=True, help="Progress bar on stderr (targets)  [default: on].")
def fit(spec: Path, out: Path, progress: bool) -> None:
    """Estimate parameters from measured traces ([[data]]) or target metrics ([[target]]) in a TOML spec."""
    from edmsim.studies.fit import run_fit, summary

    _clean(out)
    result = run_fit(spec, out, progress=progress)  # it refuses a folder of other parameters
    write_provenance(out, result.spec.base)
    click.echo(summary(result, out))


@main.command()
@_source_options
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output directory.")
@click.option("--generations", type=click.IntRange(1, 1000), default=15, show_default=True,
              help="Tuning generations per controller.")
@click.option("--population", type=click.IntRange(2, 100), default=6, show_default=True,
              help="Candidates per tuned parameter and generation.")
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

    system, source = _load(config, preset)
    _clean(out)
    run_compare(system, out, source, generations=generations, population=population, seeds=seeds, plants=plants,
                seed=seed)
    write_provenance(out, system)
    click.echo(f"Wrote compare.md, compare.json, compare_servo.png, compare_edm.png and tuned/*.toml to {out}.")


@main.command()
@_source_options
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("benchmark"), show_default=True,
              help="Output directory.")
@click.option("--seeds", type=click.IntRange(3, 10000), default=40, show_default=True,
              help="Units every controller machines: pulse seeds SEED .. SEED+N-1, each on its own perturbed plant.")
@click.option("--duration", type=click.FloatRange(0.0, min_open=True), default=2.0, show_default=True,
              metavar="SECONDS", help="Machining measured in each unit's run (after a 0.2 s approach).")
@click.option("--generations", type=click.IntRange(1, 1000), default=8, show_default=True,
              help="Tuning generations per controller.")
@click.option("--population", type=click.IntRange(2, 100), default=5, show_default=True,
              help="Candidates per tuned parameter and generation.")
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

    system, source = _load(config, preset)
    _clean(out)
    check_folder(out, system)
    bench = run_benchmark(system, out, source, workers=workers, scheduler=scheduler, seeds=seeds, seed=seed,
                          duration_s=duration, generations=generations, population=population,
                          tuning_seeds=tuning_seeds, tuning_duration_s=tuning_duration)
    write_provenance(out, system)
    click.echo(f"{len(bench.units)} units x {len(bench.runs)} controllers, {duration:g} s of machining each.")
    click.echo(f"Wrote benchmark.md, benchmark.json, benchmark_runs.csv, benchmark.png and tuned/*.toml to {out}.")


@main.command()
@_source_options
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
    system, source = _load(config, preset)
    click.echo(f"Preparing the kernels for {source} (a first run compiles them: minutes) ...")
    warm(system)
    click.echo(f"Serving the edmsim playground on http://{host}:{port}/ (Ctrl+C stops it).")
    try:
        serve(host, port, base=system, show=show)
    except OSError as err:
        raise click.ClickException(f"cannot serve on {host}:{port}: {err.strerror or err}.") from None


@main.command("export-fmu")
@_source_options
@click.option("--experiment", type=click.Choice(list(EXPERIMENTS)), default="edm", show_default=True,
              help="The system the FMU runs.")
@click.option("--fmi", type=click.Choice(["2", "3"]), default="2", show_default=True,
              help="FMI version: 2 (pythonfmu) or 3 (pythonfmu3).")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="The FMU file, NAME.fmu.")
def export_fmu(config: Path | None, preset: str | None, experiment: str, fmi: str, out: Path) -> None:
    """Write a co-simulation FMU of one experiment (every parameter an FMU parameter; docs/fmu.md)."""
    from edmsim.fmu import export_fmu as write_fmu

    system, source = _load(config, preset)
    write_fmu(system, experiment, out, fmi=int(fmi))
    click.echo(f"Wrote {out}: FMI {fmi}.0 co-simulation FMU of the {experiment} experiment on {source}.")


@main.group()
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


def _pulse_params(system: SystemParams, process: str) -> SystemParams:
    return system if system.process.model == process else system.with_values({"process.model": process})


@main.command()
@_source_options
@click.option("--depth", type=float, required=True, metavar="METRES", help="Target depth below the starting surface.")
@click.option("--process", type=click.Choice(["pulse", "average"]), default="pulse", show_default=True,
              help="EDM process model (process.model).")
@click.option("--max-time", type=float, default=3600.0, show_default=True, metavar="SECONDS",
              help="Longest simulated time before the run gives up.")
@click.option("--output-interval", type=float, default=1e-3, show_default=True, metavar="SECONDS",
              help="Trace row spacing (a whole multiple of pulse.window_s keeps the window analysis).")
@click.option("--wear-ratio", type=float, default=None, metavar="RATIO",
              help="Electrode volume lost per workpiece volume removed (process.wear_ratio; default: the file's).")
@_out_option("machining")
def machine(config: Path | None, preset: str | None, depth: float, process: str, max_time: float,
            output_interval: float, wear_ratio: float | None, out: Path) -> None:
    """Sink to a target depth over minutes of simulated time (progress in depth) and stop there."""
    from edmsim.reporting.pulse_plots import plot_depth
    from edmsim.simulation.machining import machine as run_machine
    from edmsim.studies.pulse_analysis import check_window_interval, depth_trace, run_metrics, window_table

    system = _pulse_params(_load(config, preset)[0], process)
    if wear_ratio is not None:
        system = system.with_values({"process.wear_ratio": wear_ratio})
    unit = check_window_interval(system, output_interval) if process == "pulse" else output_interval  # before the run
    _clean(out)
    check_folder(out, system)
    run = run_machine(system, depth, max_duration_s=max_time, output_interval_s=output_interval)
    write_provenance(out, system)
    result = run.result
    doc: dict[str, Any] = {"target_depth_m": depth, "reached": run.reached, "depth_m": run.depth_m,
                           "time_s": float(result.time_s[-1]), "wall_s": run.wall_s,
                           "wear_ratio": system.process.wear_ratio, "electrode_wear_m": run.electrode_wear_m,
                           "solver": result.stats}
    if process == "pulse":
        doc["pulses_per_wall_s"] = run.pulses_per_wall_s
        doc["pulse"] = run_metrics(result)
        window = unit * max(1, round(0.1 / unit)) if result.time_s[-1] >= 0.2 else unit
        if result.time_s[-1] >= window * (1 - 1e-9):  # a run shorter than one window has no window table
            windows = window_table(result, window)
            write_atomic(out / "windows.csv", lambda tmp: windows.to_csv(tmp, index=False))
    write_json(out / "metrics.json", doc)
    figure = save_figure(plot_depth([depth_trace(result)]), out / "depth.png")
    verdict = "reached" if run.reached else "did NOT reach"
    click.echo(f"{verdict} {display('depth_m', [depth]).scale * run.depth_m:.4g} {display('depth_m', [depth]).unit} "
               f"of {display('depth_m', [depth]).scale * depth:.4g} after {result.time_s[-1]:.4g} s simulated "
               f"({run.wall_s:.3g} s wall); electrode wear {1e6 * run.electrode_wear_m:.4g} µm "
               f"(wear ratio {system.process.wear_ratio:g})")
    if process == "pulse":
        m = doc["pulse"]
        click.echo(f"  MRR {m['mrr_mm3_per_min']:.3g} mm³/min; normal {100 * m['normal_ratio']:.1f} %, arcs "
                   f"{100 * m['arc_ratio']:.1f} %, shorts {100 * m['short_ratio']:.1f} %, open "
                   f"{100 * m['open_ratio']:.2f} %; {run.pulses_per_wall_s:.3g} pulses per wall second")
    click.echo(f"Wrote {out / 'metrics.json'} and {figure}.")
    if not run.reached:
        raise click.ClickException(f"the depth was not reached within --max-time {max_time:g} s of simulated time.")


@main.command()
@_source_options
@click.option("--seeds", type=click.IntRange(1, 10000), default=1, show_default=True,
              help="Runs with the seeds 0 .. N-1 (N >= 2 adds a Monte Carlo summary).")
@click.option("--zoom-ms", type=float, default=2.0, show_default=True, help="Length of the waveform zoom.")
@_out_option("pulse")
def pulse(config: Path | None, preset: str | None, seeds: int, zoom_ms: float, out: Path) -> None:
    """The EDM experiment with the pulse-level process: waveform, state ratios, depth and delay figures."""
    from edmsim.reporting.pulse_plots import plot_delay_histogram, plot_depth, plot_state_ratios, plot_waveform
    from edmsim.studies.pulse_analysis import (
        DelayHistogram,
        SeedSummary,
        check_replay_interval,
        confidence_interval,
        window_table,
    )

    base = _pulse_params(_load(config, preset)[0], "pulse")
    if not zoom_ms > 0:
        raise click.UsageError(f"--zoom-ms {zoom_ms!r} is not allowed: it must be > 0.")
    check_replay_interval(base, base.solver.output_interval_s)  # before the runs, not after them
    _clean(out)
    check_folder(out, base)
    summary = SeedSummary(DelayHistogram(base))  # one run at a time: memory does not grow with --seeds
    for seed in range(seeds):
        summary.add(_run(base.with_values({"pulse.seed": seed}), "edm", "nonlinear"), seeds)
    write_provenance(out, base)
    first, log, per_seed = summary.first, summary.first_log, summary.metrics
    assert first is not None and log is not None
    end = float(first.time_s[-1])
    start = min(max(0.6 * end, 0.0), max(end - zoom_ms * 1e-3, 0.0))
    figures = [
        save_figure(plot_waveform(log, base, start, min(end, start + zoom_ms * 1e-3)), out / "waveform.png"),
        save_figure(plot_state_ratios(window_table(first, _ratio_window(first))), out / "state_ratios.png"),
        save_figure(plot_depth(summary.traces, labels=[f"seed {s}" for s in range(seeds)] if seeds <= summary.lines
                               else None, band=summary.band), out / "depth.png"),
        save_figure(plot_delay_histogram(summary.histogram), out / "delay_histogram.png"),
    ]
    doc: dict[str, Any] = {"runs": per_seed}
    if seeds >= 2:
        doc["confidence_95"] = {
            name: dict(zip(("mean", "ci_low", "ci_high"), confidence_interval([m[name] for m in per_seed]),
                           strict=True))
            for name in per_seed[0] if name != "seed" and all(math.isfinite(m[name]) for m in per_seed)
        }
    write_json(out / "metrics.json", doc)
    click.echo(_pulse_summary(per_seed[0], doc.get("confidence_95"), seeds))
    click.echo(f"Wrote {out / 'metrics.json'} and {', '.join(f.name for f in figures)} to {out}.")


_PULSE_SHOWN = (("mrr_mm3_per_min", "MRR", 1.0, "mm³/min"), ("normal_ratio", "normal", 100.0, "%"),
                ("arc_ratio", "arcs", 100.0, "%"), ("short_ratio", "shorts", 100.0, "%"),
                ("ignition_delay_mean_s", "mean ignition delay", 1e6, "µs"))
"""The pulse metrics ``edmsim pulse`` prints: key, label, scale from the stored value, unit."""


def _pulse_summary(first: dict[str, Any], intervals: dict[str, dict[str, float]] | None, seeds: int) -> str:
    """The printed summary: seed 0's values for one seed; for several, each value's mean over
    the seeds with its 95 % Student-t interval (a metric that was not finite in every run is
    left out, as in ``metrics.json``)."""
    if intervals is None:
        return "seed 0: " + ", ".join(f"{label} {scale * first[key]:.3g} {unit}"
                                      for key, label, scale, unit in _PULSE_SHOWN)
    shown = [f"  {label:<20} {scale * ci['mean']:.3g} {unit}  [{scale * ci['ci_low']:.3g}, {scale * ci['ci_high']:.3g}]"
             for key, label, scale, unit in _PULSE_SHOWN if (ci := intervals.get(key)) is not None]
    return "\n".join([f"Over {seeds} seeds (0 to {seeds - 1}): mean [95 % Student-t interval]", *shown])


def _ratio_window(result: SimulationResult) -> float:
    """About 100 analysis windows over the run, each a whole number of pulse windows and rows."""
    unit = max(result.params.pulse.window_s, result.solver.output_interval_s)
    return unit * max(1, round(result.time_s[-1] / unit / 100))

