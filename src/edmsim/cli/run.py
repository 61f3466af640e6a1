"""The commands that run the model: ``simulate`` (one experiment), ``reproduce`` (the
paper's figures and report), ``machine`` (sinking to a depth) and ``pulse`` (the pulse-level
process over seeds)."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click
import numpy as np

from edmsim.cli.common import clean, load_params, out_option, source_options, write_text
from edmsim.components.controllers import controller_label
from edmsim.components.process import PROCESS_MODELS
from edmsim.config.blocks import SolverParams, SystemParams
from edmsim.config.presets import get_preset
from edmsim.errors import ParameterError, SimulationError
from edmsim.io.files import write_atomic, write_json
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

__all__ = ["machine", "pulse", "reproduce", "simulate"]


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


def _read_metrics(path: Path) -> dict[str, Any]:
    """An existing metrics.json (experiment -> model -> metrics), or an empty one."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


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


@click.command()
@source_options
@click.option("--experiment", type=click.Choice(list(EXPERIMENTS)), default="edm", show_default=True,
              help="Experiment.")
@click.option("--model", type=click.Choice(MODELS), default="nonlinear", show_default=True, help="Servo model.")
@out_option("simulation")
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
    system, _ = load_params(config, preset)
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
    clean(out)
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


@click.command()
@source_options
@out_option("results")
def reproduce(config: Path | None, preset: str | None, out: Path) -> None:
    """Run every experiment on both models: the paper's figures, traces, metrics.json and report.md."""
    system, source = load_params(config, preset)
    clean(out)
    check_folder(out, system)
    warm_kernels(system, [(e, m) for e in EXPERIMENTS for m in MODELS], progress=True)
    results: dict[str, dict[str, SimulationResult]] = {}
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
    write_text(out / "report.md", build_report(results, source, captions))
    write_provenance(out, system)
    for finding in findings(results):
        click.echo(f"{finding.verdict:<15} {finding.claim}")
    traces = sum(map(len, results.values()))
    click.echo(f"Wrote {len(_FIGURES)} figures, {traces} traces, metrics.json and report.md to {out}.")


def _pulse_params(system: SystemParams, process: str) -> SystemParams:
    return system if system.process.model == process else system.with_values({"process.model": process})


@click.command()
@source_options
@click.option("--depth", type=float, required=True, metavar="METRES", help="Target depth below the starting surface.")
@click.option("--process", type=click.Choice(list(PROCESS_MODELS)), default="pulse", show_default=True,
              help="EDM process model (process.model).")
@click.option("--max-time", type=float, default=3600.0, show_default=True, metavar="SECONDS",
              help="Longest simulated time before the run gives up.")
@click.option("--output-interval", type=float, default=1e-3, show_default=True, metavar="SECONDS",
              help="Trace row spacing (a whole multiple of pulse.window_s keeps the window analysis).")
@click.option("--wear-ratio", type=float, default=None, metavar="RATIO",
              help="Electrode volume lost per workpiece volume removed (process.wear_ratio; default: the file's).")
@out_option("machining")
def machine(config: Path | None, preset: str | None, depth: float, process: str, max_time: float,
            output_interval: float, wear_ratio: float | None, out: Path) -> None:
    """Sink to a target depth over minutes of simulated time (progress in depth) and stop there."""
    from edmsim.reporting.pulse_plots import plot_depth
    from edmsim.simulation.machining import machine as run_machine
    from edmsim.studies.pulse_analysis import check_window_interval, depth_trace, run_metrics, window_table

    system = _pulse_params(load_params(config, preset)[0], process)
    if wear_ratio is not None:
        system = system.with_values({"process.wear_ratio": wear_ratio})
    unit = check_window_interval(system, output_interval) if process == "pulse" else output_interval  # before the run
    clean(out)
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


@click.command()
@source_options
@click.option("--seeds", type=click.IntRange(1, 10000), default=1, show_default=True,
              help="Runs with the seeds 0 .. N-1 (N >= 2 adds a Monte Carlo summary).")
@click.option("--zoom-ms", type=float, default=2.0, show_default=True, help="Length of the waveform zoom.")
@out_option("pulse")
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

    base = _pulse_params(load_params(config, preset)[0], "pulse")
    if not zoom_ms > 0:
        raise click.UsageError(f"--zoom-ms {zoom_ms!r} is not allowed: it must be > 0.")
    check_replay_interval(base, base.solver.output_interval_s)  # before the runs, not after them
    clean(out)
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
