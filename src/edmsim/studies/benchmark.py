"""A machining benchmark of the controllers on the pulse-level process: ``edmsim benchmark``.

Where ``edmsim compare`` judges step responses of the averaged process (ITAE, settling,
no touch), this asks what an EDM process engineer asks of a gap controller: how much metal
it removes, and at what cost in short circuits, arcs and wear on the drive.

1. **Baseline.** The preset's PID, untuned, machines the ``tuning_seeds`` tuning units (a
   pulse seed and a perturbed plant each, as below, the plants drawn from ``seed + 1``); the
   mean of its short-circuit ratio is the bound.
2. **Tuning.** Every controller kind of :data:`CONTENDERS` is tuned with the same budget
   (``generations`` of ``population`` candidates per tuned parameter, SciPy's differential
   evolution through :func:`~edmsim.studies.tune.evolve`, its preset start in the first
   generation) on the same tuning units (common random numbers: two candidates differ by
   their gains, not by their luck), over ``tuning_duration_s`` (by default the evaluation's
   2 s: a slow controller's gap still drifts after 0.5 s, and its shorts with it). Objective:
   the largest mean MRR with a mean short-circuit ratio no higher than the baseline's; the
   cost of a candidate is minus its MRR over the baseline's (the preset PID costs -1), and
   one that shorts more or whose run fails costs :data:`~edmsim.studies.tune.PENALTY`,
   above any feasible one.
3. **Evaluation.** The preset PID and every tuned set machine ``seeds`` units; unit ``k`` has
   its own pulse seed (``seed + k``; the tuning seeds follow them, so the two never meet) and
   its own plant (:data:`MACHINING_SCATTER`: friction ±30 %, backlash 1-3 times, drawn from
   ``seed``), the same for every controller. A run approaches from the preset's start
   position for :data:`LEAD_IN_S` and then machines for ``duration_s``; only that second
   part is measured (:func:`machining_measures`). One plant per seed, not every seed on every
   plant: then the paired differences of the units are independent draws, as the tests
   below need (a seed-by-plant grid would correlate the pairs that share a plant).
4. **Statistics.** Each measure's mean with its 95 % Student-t interval over the units
   (:func:`~edmsim.studies.pulse_analysis.confidence_interval`); each controller against the tuned
   PID, paired by unit: the mean difference with its 95 % Student-t interval, and the
   two-sided Wilcoxon signed-rank test, Holm-corrected over every controller and every
   measure at once (:func:`~edmsim.studies.statistics.signed_rank_holm`), so that the verdict,
   which names only the significant differences, holds with a family-wise error of
   :data:`ALPHA`. The signed-rank test, as in ``compare``: a run's shorts come in bursts
   and the measures' distributions are skewed, so the test uses the ranks, not normality.
5. **Figure.** MRR against the short-circuit ratio: each controller's units, their mean and
   its 95 % confidence ellipse (Hotelling's T², from the covariance of the mean).

The runs are single simulations (the MRR needs the pulse counters of the trace, which the
batch kernel does not keep), spread over the cores by a process pool, or over a Dask
cluster, with a progress bar.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from edmsim.components.controllers import controller_label
from edmsim.config.blocks import SystemParams
from edmsim.errors import ParameterError, SimulationError
from edmsim.io.files import write_atomic, write_json
from edmsim.reporting.markdown import markdown_table
from edmsim.simulation.experiments import simulate
from edmsim.simulation.result import SimulationResult
from edmsim.studies.cluster import connect_scheduler
from edmsim.studies.compare import Contender
from edmsim.studies.plants import DRIVE_SCATTER, Scatter, perturbed_plants
from edmsim.studies.pulse_analysis import STATE_NAMES, confidence_interval
from edmsim.studies.search import Bound, evolve, parameter_value
from edmsim.studies.statistics import signed_rank_holm
from edmsim.studies.tune import PENALTY

__all__ = [
    "ALPHA", "BASELINE", "CONTENDERS", "DURATION_S", "LEAD_IN_S", "MACHINING_SCATTER", "MEASURES", "REFERENCE",
    "Benchmark", "Difference", "Measure", "Runner", "TunedKind", "benchmark",
    "confidence_ellipse", "machining_measures", "plot_benchmark", "run_benchmark", "runner", "tune_kind", "verdict",
]

DURATION_S = 2.0
"""The machining each run is measured over (after the lead-in)."""
LEAD_IN_S = 0.2
"""The approach before the measurement: the preset PID's first discharge comes at 28 ms from
the 280 µm start, so every controller that approaches at all is machining well before this."""
ALPHA = 0.05
"""The family-wise significance level of the tests against the PID."""
BASELINE = "PID (lee2016 preset, untuned)"
"""The untuned preset PID: its short-circuit ratio bounds the tuning."""
REFERENCE = "PID"
"""The tuned PID: every other controller is tested against it."""

_PID_GAINS = (
    Bound("controller.kp_v_per_m", 2e4, 2e6, log=True),
    Bound("controller.ki_v_per_m_s", 2e2, 1e6, log=True),
    Bound("controller.kd_v_s_per_m", 1e2, 2e4, log=True),
)
CONTENDERS: tuple[Contender, ...] = (
    Contender(REFERENCE, "pid", _PID_GAINS),
    Contender(controller_label("compensated_pid"), "compensated_pid",
              (*_PID_GAINS, Bound("controller.friction_command_band_v", 0.01, 1.0, log=True))),
    Contender(controller_label("fuzzy"), "fuzzy", (
        Bound("controller.error_scale_m", 1e-5, 1e-3, log=True),
        Bound("controller.rate_scale_m_per_s", 5e-4, 5e-2, log=True),
        Bound("controller.output_scale_v", 2.4, 24.0),
    )),
    Contender(controller_label("sliding_mode"), "sliding_mode", (
        Bound("controller.surface_slope_per_s", 5.0, 500.0, log=True),
        Bound("controller.switching_gain_v", 2.4, 24.0),
        Bound("controller.boundary_layer_m_per_s", 5e-4, 5e-2, log=True),
    )),
    Contender(controller_label("self_tuning"), "self_tuning", (
        Bound("controller.closed_loop_frequency_rad_s", 10.0, 300.0, log=True),
        Bound("controller.observer_frequency_rad_s", 200.0, 5000.0, log=True),
        Bound("controller.sample_period_s", 2.5e-4, 2e-3, log=True),
    )),
)
"""Every controller kind and what of it is tuned: ``compare``'s ranges, kept within each
parameter's typical range (:mod:`edmsim.parameters.info`), with the PID's integral gain up to
1e6 V/(m s) (the MRR-tuned PID of ``benchmarks/bench_adaptive_mrr.py`` has 2e5). Every
preset value lies inside its range, so each tuning starts from its preset."""

MACHINING_SCATTER: tuple[Scatter, ...] = DRIVE_SCATTER
"""The evaluation plants: every friction of the drive ±30 % (Coulomb, breakaway, the motor's
and the screw's viscous) and the backlash 1-3 times, each factor independent and uniform."""

_M3_PER_S_TO_MM3_PER_MIN = 1e9 * 60.0


@dataclass(frozen=True)
class Measure:
    """A machining measure: its key in :func:`machining_measures`, its heading, the factor
    to its display unit, its format, and whether more of it is better (``None``: neither)."""

    key: str
    heading: str
    scale: float
    fmt: str
    higher_is_better: bool | None


MEASURES: tuple[Measure, ...] = (
    Measure("mrr_mm3_per_min", "MRR (mm³/min)", 1.0, ".3f", True),
    Measure("depth_rate_mm_per_min", "depth rate (µm/min)", 1e3, ".2f", True),
    Measure("short_ratio", "short-circuit ratio (%)", 100.0, ".3f", False),
    Measure("arc_ratio", "arc ratio (%)", 100.0, ".2f", False),
    Measure("gap_mean_m", "gap mean (µm)", 1e6, ".3f", None),
    Measure("gap_std_m", "gap std (µm)", 1e6, ".3f", False),
    Measure("electrode_travel_mm_per_min", "electrode travel (mm/min)", 1.0, ".2f", False),
    Measure("reversals_per_s", "reversals (1/s)", 1.0, ".1f", False),
)
"""What the benchmark reports of each run, in the order of its tables."""


def machining_measures(result: SimulationResult, start_s: float) -> dict[str, float]:
    """The machining of a pulse-process run from ``start_s`` to its end: MRR (removed
    volume over time, mm³/min), depth rate (the surface's recession over time, mm/min; with
    no electrode wear, MRR = depth rate × electrode area), the short-circuit and arc ratios
    (of the pulses in that span), the gap's mean and standard deviation over the rows, the
    electrode's travel (the sum of its moves between rows, mm/min) and its reversals per
    second (sign changes of its velocity where it moves faster than 1 nm/s, as
    :func:`~edmsim.studies.pulse_analysis.run_metrics` counts them)."""
    if result.params.process.model != "pulse":
        raise ParameterError("machining measures need a run with process.model = 'pulse'.")
    sig, time_s = result.signals, result.time_s
    first = int(np.searchsorted(time_s, start_s - 1e-9 * max(start_s, 1.0)))
    if first >= len(time_s) - 1:
        raise ParameterError(f"start_s = {start_s!r} is not allowed: the run ends at {time_s[-1]:.6g} s.")
    span_s = float(time_s[-1] - time_s[first])

    def gained(name: str) -> float:
        """What a cumulative counter gained over the span."""
        return float(sig[name][-1] - sig[name][first])

    pulses = {state: gained(f"pulses_{state}") for state in STATE_NAMES}
    total = sum(pulses.values())
    position = sig["electrode_position_m"][first:]
    velocity = sig["electrode_velocity_m_s"][first:]
    moving = velocity[np.abs(velocity) > 1e-9]
    gap = sig["gap_m"][first:]
    return {
        "mrr_mm3_per_min": gained("removed_volume_m3") / span_s * _M3_PER_S_TO_MM3_PER_MIN,
        "depth_rate_mm_per_min": -gained("workpiece_position_m") / span_s * 1e3 * 60.0,
        "short_ratio": pulses["short"] / total if total else math.nan,
        "arc_ratio": pulses["arc"] / total if total else math.nan,
        "gap_mean_m": float(np.mean(gap)),
        "gap_std_m": float(np.std(gap, ddof=1)),
        "electrode_travel_mm_per_min": float(np.abs(np.diff(position)).sum()) / span_s * 1e3 * 60.0,
        "reversals_per_s": float(np.count_nonzero(np.diff(np.sign(moving)) != 0)) / span_s,
    }


def _machining_run(params: SystemParams, start_s: float) -> dict[str, Any]:
    """One run's measures and ``status`` ("success" or what stopped the solver)."""
    try:
        result = simulate(params, "edm")
    except SimulationError as err:
        return {"status": str(err), **{m.key: math.nan for m in MEASURES}}
    return {"status": "success", **machining_measures(result, start_s)}


class Runner:
    """Runs many machining runs over the cores (a process pool of ``workers``; 1: here, in
    this process) or over a Dask ``executor`` (``Client.get_executor()``), with a progress bar."""

    def __init__(self, executor: Executor | None = None, *, progress: bool = True) -> None:
        self.executor, self.progress = executor, progress

    def __call__(self, variants: Sequence[SystemParams], start_s: float, desc: str) -> list[dict[str, Any]]:
        """Every variant's :func:`machining_measures` (and ``status``), in order."""
        from tqdm import tqdm

        with tqdm(total=len(variants), desc=desc, unit="run", disable=not self.progress, leave=False) as bar:
            if self.executor is None:
                rows = []
                for v in variants:
                    rows.append(_machining_run(v, start_s))
                    bar.update(1)
                return rows
            futures = {self.executor.submit(_machining_run, v, start_s): k for k, v in enumerate(variants)}
            done: dict[int, dict[str, Any]] = {}
            for future in as_completed(futures):
                done[futures[future]] = future.result()
                bar.update(1)
            return [done[k] for k in range(len(variants))]


@contextmanager
def runner(workers: int | None = None, scheduler: str | None = None, *, progress: bool = True) -> Iterator[Runner]:
    """A :class:`Runner` over ``workers`` processes (default: the cores this process may use;
    1: in this process), or over the Dask cluster at ``scheduler``."""
    if scheduler is not None:
        client = connect_scheduler(scheduler)
        try:
            yield Runner(client.get_executor(pure=False), progress=progress)
        finally:
            client.close()
        return
    count = len(os.sched_getaffinity(0)) if workers is None else workers
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ParameterError(f"workers = {workers!r} is not allowed: it must be a whole number of at least 1.")
    if count == 1:
        yield Runner(progress=progress)
        return
    import multiprocessing

    with ProcessPoolExecutor(count, mp_context=multiprocessing.get_context("spawn")) as pool:
        yield Runner(pool, progress=progress)


# --- tuning -------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TunedKind:
    """A controller kind tuned for machining: its set, its values, its tuning cost (minus
    its mean MRR over the baseline's on the tuning units), its mean MRR and short ratio
    there, the evaluations it took, and whether the tuned set meets the bound (a start that
    shorts more than the baseline, with no better candidate, does not)."""

    contender: Contender
    params: SystemParams
    values: dict[str, float]
    cost: float
    mrr_mm3_per_min: float
    short_ratio: float
    evaluations: int
    feasible: bool


def _with_kind(base: SystemParams, kind: str) -> SystemParams:
    return base if base.controller.kind == kind else base.with_values({"controller.kind": kind})


def _horizon(base: SystemParams, duration_s: float, lead_in_s: float) -> SystemParams:
    """``base`` run for the lead-in and ``duration_s``, rows one pulse window apart."""
    interval = base.pulse.window_s
    total = round((lead_in_s + duration_s) / interval) * interval
    return base.with_values({"solver.output_interval_s": interval, "experiment.edm_duration_s": total})


def _mean_over_seeds(rows: Sequence[Mapping[str, Any]]) -> tuple[float, float, bool]:
    """Mean MRR and short ratio of one candidate's tuning runs, and whether all succeeded."""
    ok = all(r["status"] == "success" for r in rows)
    if not ok:
        return math.nan, math.nan, False
    return (float(np.mean([r["mrr_mm3_per_min"] for r in rows])), float(np.mean([r["short_ratio"] for r in rows])),
            True)


def tune_kind(
    contender: Contender, base: SystemParams, run: Runner, *, units: Sequence[Mapping[str, float]],
    bound_short_ratio: float, baseline_mrr_mm3_per_min: float, start_s: float, generations: int, population: int,
    seed: int,
) -> TunedKind:
    """Tune ``contender`` on ``base`` (the tuning horizon): the largest mean MRR over the
    tuning ``units`` (each a pulse seed and plant values) with a mean short ratio at most
    ``bound_short_ratio``."""
    bounds = contender.bounds
    kind_base = _with_kind(base, contender.kind)
    start_values = {b.path: min(max(parameter_value(kind_base, b.path), b.low), b.high) for b in bounds}
    start_params = kind_base.with_values(start_values)
    start = np.array([b.to_search(start_values[b.path]) for b in bounds])
    history: list[dict[str, Any]] = []

    def candidate(x: np.ndarray) -> dict[str, float]:
        """The values of search point ``x``; the start's exactly (a round trip through the
        log axis would move a gain by an ulp, and the pulse process is chaotic)."""
        if np.array_equal(x, start):
            return start_values
        return {b.path: b.from_search(v) for b, v in zip(bounds, x, strict=True)}

    def evaluate(x_columns: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x_columns).T)
        values = [candidate(xi) for xi in x]
        variants = [start_params.with_values({**v, **unit}) for v in values for unit in units]
        rows = run(variants, start_s, f"tune {contender.label}")
        costs = np.empty(len(x))
        for k, v in enumerate(values):
            mrr, short, ok = _mean_over_seeds(rows[k * len(units) : (k + 1) * len(units)])
            feasible = ok and short <= bound_short_ratio
            costs[k] = -mrr / baseline_mrr_mm3_per_min if feasible else PENALTY
            history.append({"cost": float(costs[k]), "feasible": feasible, "mrr_mm3_per_min": mrr,
                            "short_ratio": short, **v})
        return costs

    evaluate(start[:, None])
    evolve(evaluate, bounds, start, generations=generations, population=population, seed=seed)
    table = pd.DataFrame(history)
    best = table.iloc[int(np.argmin(table["cost"].to_numpy()))]  # the first among equals: the start
    values = {b.path: float(best[b.path]) for b in bounds}
    return TunedKind(contender, start_params.with_values(values), values, float(best["cost"]),
                     float(best["mrr_mm3_per_min"]), float(best["short_ratio"]), len(table), bool(best["feasible"]))


# --- statistics ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Difference:
    """A controller against the tuned PID in one measure, paired by unit: the mean
    difference (controller - PID) with its 95 % Student-t interval, the Wilcoxon
    signed-rank p-value, raw and Holm-corrected over the whole family, and the verdict."""

    mean: float
    ci_low: float
    ci_high: float
    p_value: float
    p_holm: float
    significant: bool


def confidence_ellipse(
    x: np.ndarray, y: np.ndarray, confidence: float = 0.95, points: int = 100
) -> tuple[np.ndarray, np.ndarray]:
    """The mean of paired samples ``(x, y)`` and the boundary of its ``confidence``
    region (``points`` × 2): Hotelling's T², ``n (m - mu)^T S^-1 (m - mu) <= 2 (n - 1) / (n - 2)
    F(2, n - 2)``, ``S`` the sample covariance (``S / n`` the covariance of the mean)."""
    from scipy import stats

    data = np.column_stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)])
    n = len(data)
    if n < 3:
        raise ParameterError(f"a confidence ellipse needs at least 3 samples, got {n}.")
    mean = data.mean(axis=0)
    covariance = np.cov(data, rowvar=False)
    t2 = 2.0 * (n - 1) / (n - 2) * float(stats.f.ppf(confidence, 2, n - 2))
    values, vectors = np.linalg.eigh(covariance / n)  # eigh: a degenerate (flat) sample still has an ellipse
    angle = np.linspace(0.0, 2.0 * np.pi, points)
    circle = np.column_stack([np.cos(angle), np.sin(angle)])
    return mean, mean + math.sqrt(t2) * circle * np.sqrt(np.clip(values, 0.0, None)) @ vectors.T


@dataclass(frozen=True)
class Benchmark:
    """The benchmark: its settings, the baseline's tuning bound, each controller (the
    baseline first, then :data:`CONTENDERS`) with its tuning (``None`` for the baseline) and
    its runs (one row per unit: ``seed``, ``plant``, ``status`` and the measures), the units
    every controller machined (the statistics use those), each controller's intervals and
    its differences from the tuned PID."""

    settings: dict[str, Any]
    plants: list[dict[str, float]]
    bound_short_ratio: float
    baseline_mrr_mm3_per_min: float
    tuned: dict[str, TunedKind | None]
    runs: dict[str, pd.DataFrame]
    units: np.ndarray
    intervals: dict[str, dict[str, tuple[float, float, float]]]
    differences: dict[str, dict[str, Difference]]

    def sample(self, label: str, key: str) -> np.ndarray:
        """One measure of a controller over the units every controller machined."""
        return self.runs[label][key].to_numpy()[self.units]


def _statistics(
    runs: Mapping[str, pd.DataFrame], units: np.ndarray, alpha: float
) -> tuple[dict[str, dict[str, tuple[float, float, float]]], dict[str, dict[str, Difference]]]:
    intervals = {label: {m.key: confidence_interval(table[m.key].to_numpy()[units]) for m in MEASURES}
                 for label, table in runs.items()}
    reference = {m.key: runs[REFERENCE][m.key].to_numpy()[units] for m in MEASURES}
    family = [(label, m.key, table[m.key].to_numpy()[units] - reference[m.key])
              for label, table in runs.items() if label != REFERENCE for m in MEASURES]
    tests = signed_rank_holm([d for _, _, d in family], alpha=alpha)
    differences: dict[str, dict[str, Difference]] = {}
    for (label, key, d), (p, q, significant) in zip(family, tests, strict=True):
        mean, low, high = confidence_interval(d) if np.any(d) else (0.0, 0.0, 0.0)
        differences.setdefault(label, {})[key] = Difference(mean, low, high, p, q, significant)
    return intervals, differences


def benchmark(
    base: SystemParams, run: Runner, *, seeds: int = 40, seed: int = 0, duration_s: float = DURATION_S,
    tuning_seeds: int = 2, tuning_duration_s: float = DURATION_S, generations: int = 8, population: int = 5,
    lead_in_s: float = LEAD_IN_S, contenders: Sequence[Contender] = CONTENDERS, alpha: float = ALPHA,
) -> Benchmark:
    """Tune every contender for machining, then machine ``seeds`` units (a pulse seed and a
    perturbed plant each) with the preset PID and every tuned set (module docstring)."""
    for name, value, low in (("seeds", seeds, 3), ("tuning_seeds", tuning_seeds, 1), ("generations", generations, 1),
                             ("population", population, 2)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ParameterError(f"{name} = {value!r} is not allowed: it must be a whole number of at least {low}.")
    for name, number in (("duration_s", duration_s), ("tuning_duration_s", tuning_duration_s),
                         ("lead_in_s", lead_in_s)):
        if isinstance(number, bool) or not isinstance(number, (int, float)) or not (math.isfinite(number)
                                                                                    and number > 0):
            raise ParameterError(f"{name} = {number!r} is not allowed: it must be a finite number of seconds > 0.")
    if not any(c.label == REFERENCE and c.kind == "pid" for c in contenders):
        raise ParameterError(f"contenders must hold the PID labelled {REFERENCE!r}: every test is against it.")
    pulse = base if base.process.model == "pulse" else base.with_values({"process.model": "pulse"})
    pulse = pulse.with_solver(pulse.solver.replace(max_steps=10**9))  # a 2 s run takes millions of steps
    preset_pid = _with_kind(pulse, "pid") if pulse.controller.kind != "pid" else pulse
    eval_seeds = list(range(seed, seed + seeds))
    tune_seeds = list(range(seed + seeds, seed + seeds + tuning_seeds))
    tuning_plants = perturbed_plants(pulse, tuning_seeds, seed + 1, MACHINING_SCATTER)
    tuning_units = [{"pulse.seed": s, **plant} for s, plant in zip(tune_seeds, tuning_plants, strict=True)]
    tuning = _horizon(preset_pid, tuning_duration_s, lead_in_s)
    baseline_rows = run([tuning.with_values(unit) for unit in tuning_units], lead_in_s, "baseline")
    baseline_mrr, bound, ok = _mean_over_seeds(baseline_rows)
    if not ok:
        raise SimulationError(f"the baseline (the preset PID) failed to machine: {baseline_rows[0]['status']}.")
    tuned: dict[str, TunedKind | None] = {BASELINE: None}
    for k, c in enumerate(contenders):
        tuned[c.label] = tune_kind(
            c, _horizon(_with_kind(pulse, c.kind), tuning_duration_s, lead_in_s), run, units=tuning_units,
            bound_short_ratio=bound, baseline_mrr_mm3_per_min=baseline_mrr, start_s=lead_in_s,
            generations=generations, population=population, seed=seed + k,
        )
    plants = perturbed_plants(pulse, seeds, seed, MACHINING_SCATTER)
    sets = {BASELINE: preset_pid, **{label: t.params for label, t in tuned.items() if t is not None}}
    runs: dict[str, pd.DataFrame] = {}
    for label, params in sets.items():
        long = _horizon(params, duration_s, lead_in_s)
        variants = [long.with_values({"pulse.seed": s, **plant}) for s, plant in zip(eval_seeds, plants, strict=True)]
        table = pd.DataFrame(run(variants, lead_in_s, f"machine {label}"))
        table.insert(0, "plant", range(seeds))
        table.insert(0, "seed", eval_seeds)
        runs[label] = table
    succeeded = np.logical_and.reduce([t["status"].to_numpy() == "success" for t in runs.values()])
    units = np.flatnonzero(succeeded)
    if len(units) < 3:
        raise SimulationError(f"only {len(units)} of the {seeds} units machined with every controller: too few for "
                              "intervals (each run's status is in the runs).")
    intervals, differences = _statistics(runs, units, alpha)
    settings = {
        "seeds": eval_seeds, "plant_seed": seed, "tuning_seeds": tune_seeds, "tuning_plant_seed": seed + 1,
        "tuning_plants": tuning_plants, "duration_s": duration_s,
        "lead_in_s": lead_in_s, "tuning_duration_s": tuning_duration_s, "generations": generations,
        "population": population, "alpha": alpha, "output_interval_s": pulse.pulse.window_s,
        "tuning_de_seeds": {c.label: seed + k for k, c in enumerate(contenders)},
        "scatter": {s.path: [s.low, s.high] for s in MACHINING_SCATTER},
    }
    return Benchmark(settings, plants, bound, baseline_mrr, tuned, runs, units, intervals, differences)


# --- the report ---------------------------------------------------------------------------------------
def _interval(values: tuple[float, float, float], measure: Measure, signed: bool = False) -> str:
    fmt = ("+" if signed else "") + measure.fmt
    mean, low, high = (v * measure.scale for v in values)
    return f"{mean:{fmt}} [{low:{fmt}}, {high:{fmt}}]"


def _p(value: float) -> str:
    return f"{value:.2g}"


def _listing(items: Sequence[str]) -> str:
    return items[0] if len(items) == 1 else "; ".join(items[:-1]) + "; and " + items[-1]


def _plural(count: int, word: str) -> str:
    return f"{count} {word}{'' if count == 1 else 's'}"


def _seed_range(values: Sequence[int]) -> str:
    return f"{values[0]}" if len(values) == 1 else f"{values[0]}-{values[-1]}"


def verdict(bench: Benchmark) -> list[str]:
    """The verdict: every significant difference from the tuned PID, and only those."""
    n = len(bench.units)
    others = [label for label in bench.runs if label != REFERENCE]
    family = len(others) * len(MEASURES)
    lines = [f"Against the MRR-tuned {REFERENCE}, paired over the {n} units (Wilcoxon signed-rank, two-sided, "
             f"Holm-corrected over all {family} controller × measure tests, {bench.settings['alpha'] * 100:g} % "
             "family-wise level; differences are controller - PID with 95 % intervals):", ""]
    for label in others:
        found = [f"{m.heading.split(' (')[0]} {_interval(_triple(d), m, signed=True)} {_unit(m)}{_judgement(m, d)}, "
                 f"p = {_p(d.p_holm)}" for m in MEASURES if (d := bench.differences[label][m.key]).significant]
        if found:
            lines.append(f"* **{label}** differs significantly in {len(found)} of {len(MEASURES)} measures: "
                         f"{_listing(found)}.")
        else:
            lines.append(f"* **{label}**: no significant difference from the {REFERENCE} in any measure.")
    smallest = family * 2.0 ** (1 - n)  # the smallest Holm p an exact test on n pairs can give
    if smallest > bench.settings["alpha"]:
        lines += ["", f"With {n} units and {family} tests no difference can reach the level (the smallest possible "
                  f"corrected p is {min(smallest, 1.0):.2g}): raise --seeds."]
    return lines


def _judgement(measure: Measure, d: Difference) -> str:
    """" (better)" or " (worse)" for a measure with a good direction, else nothing."""
    if measure.higher_is_better is None:
        return ""
    return " (better)" if (d.mean > 0) == measure.higher_is_better else " (worse)"


def _triple(d: Difference) -> tuple[float, float, float]:
    return d.mean, d.ci_low, d.ci_high


def _unit(measure: Measure) -> str:
    unit = measure.heading.rsplit("(", 1)[1].rstrip(")")
    return "points" if unit == "%" else unit


def _summary_table(bench: Benchmark) -> list[str]:
    head = ["controller", *(m.heading for m in MEASURES)]
    rows: list[list[str]] = []
    for label in bench.runs:
        cells = [label, *(_interval(bench.intervals[label][m.key], m) for m in MEASURES)]
        rows.append(cells)
    return markdown_table(head, rows)


def _difference_table(bench: Benchmark) -> list[str]:
    head = ["controller - PID", *(m.heading for m in MEASURES)]
    rows: list[list[str]] = []
    for label, tests in bench.differences.items():
        cells = [label]
        for m in MEASURES:
            d = tests[m.key]
            text = f"{_interval(_triple(d), m, signed=True)}, p {_p(d.p_value)} / {_p(d.p_holm)}"
            cells.append(f"**{text}**" if d.significant else text)
        rows.append(cells)
    return markdown_table(head, rows)


def _tuning_lines(bench: Benchmark) -> list[str]:
    lines = []
    for label, t in bench.tuned.items():
        if t is None:
            continue
        values = ", ".join(f"`{k.split('.')[1]}` = {v:.4g}" for k, v in t.values.items())
        state = ("meets the bound" if t.feasible else "**no candidate met the bound: its preset, which shorts "
                 "more than the baseline**")
        lines.append(f"* {label}: {values}; on the tuning units {t.mrr_mm3_per_min:.3f} mm³/min at "
                     f"{100 * t.short_ratio:.3f} % shorts ({t.evaluations} candidates; {state}).")
    return lines


def plot_benchmark(bench: Benchmark) -> Any:
    """MRR against the short-circuit ratio: each controller's units, their mean and its 95 %
    confidence ellipse; the tuning bound (the preset PID's short ratio) dotted."""
    from edmsim.reporting.plotting import _pyplot

    plt = _pyplot()
    _, ax = plt.subplots(figsize=(8.0, 5.6), layout="constrained")
    for k, label in enumerate(bench.runs):
        colour = f"C{k}"
        short, mrr = 100.0 * bench.sample(label, "short_ratio"), bench.sample(label, "mrr_mm3_per_min")
        mean, boundary = confidence_ellipse(short, mrr)
        ax.plot(short, mrr, ".", color=colour, alpha=0.25, ms=4)
        ax.plot(boundary[:, 0], boundary[:, 1], color=colour, lw=1.4)
        ax.plot(*mean, "o", color=colour, ms=6, label=label)
    ax.axvline(100.0 * bench.bound_short_ratio, color="0.4", ls=":", lw=1.0,
               label="tuning bound (preset PID, tuning units)")
    s = bench.settings
    ax.set_xlabel("short-circuit ratio (% of pulses)")
    ax.set_ylabel("MRR (mm³/min)")
    ax.set_title(f"Machining benchmark: {len(bench.units)} units of {s['duration_s']:g} s (pulse seeds "
                 f"{_seed_range(s['seeds'])}, plants drawn from seed {s['plant_seed']})\n"
                 "dots: units; circles: means; lines: 95 % confidence ellipses of the means", fontsize="medium")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    return ax


def _json(bench: Benchmark) -> dict[str, Any]:
    """Every number of the benchmark, with the seeds and the plants that made them."""
    controllers = {}
    for label, table in bench.runs.items():
        t = bench.tuned[label]
        controllers[label] = {
            "kind": "pid" if t is None else t.contender.kind,
            "tuned": None if t is None else {
                "values": t.values, "cost": t.cost, "mrr_mm3_per_min": t.mrr_mm3_per_min,
                "short_ratio": t.short_ratio, "evaluations": t.evaluations, "meets_bound": t.feasible,
                "bounds": {b.path: [b.low, b.high] for b in t.contender.bounds}},
            "confidence_95": {k: dict(zip(("mean", "ci_low", "ci_high"), v, strict=True))
                              for k, v in bench.intervals[label].items()},
            "against_pid": None if label == REFERENCE else {
                k: {"mean": d.mean, "ci_low": d.ci_low, "ci_high": d.ci_high, "p_value": d.p_value,
                    "p_holm": d.p_holm, "significant": d.significant}
                for k, d in bench.differences[label].items()},
            "runs": table.to_dict("records"),
        }
    return {
        "settings": {**bench.settings, "test": "two-sided Wilcoxon signed-rank against the MRR-tuned PID, paired by "
                     "unit, Holm-corrected over every controller and measure"},
        "bound_short_ratio": bench.bound_short_ratio, "baseline_mrr_mm3_per_min": bench.baseline_mrr_mm3_per_min,
        "units": [{"unit": k, "seed": bench.settings["seeds"][k], **plant} for k, plant in enumerate(bench.plants)],
        "units_used": bench.units.tolist(), "controllers": controllers,
    }


def run_benchmark(
    base: SystemParams, out_dir: str | Path, source: str, *, workers: int | None = None, scheduler: str | None = None,
    progress: bool = True, **settings: Any,
) -> Benchmark:
    """``edmsim benchmark``: :func:`benchmark` (``settings`` are its keywords) over the cores
    or a Dask cluster; write ``benchmark.md``, ``benchmark.json``, ``benchmark_runs.csv``,
    ``benchmark.png`` and each tuned set as ``tuned/<kind>.toml``."""
    from edmsim.config.toml import to_toml
    from edmsim.reporting.plotting import save_figure

    with runner(workers, scheduler, progress=progress) as run:
        bench = benchmark(base, run, **settings)
    out = Path(out_dir)
    save_figure(plot_benchmark(bench), out / "benchmark.png")
    for t in bench.tuned.values():
        if t is not None:
            text = to_toml(t.params)
            write_atomic(out / "tuned" / f"{t.contender.kind}.toml",
                         lambda tmp, text=text: tmp.write_text(text, encoding="utf-8"))
    table = pd.concat([t.assign(controller=label) for label, t in bench.runs.items()], ignore_index=True)
    write_atomic(out / "benchmark_runs.csv", lambda tmp: table.to_csv(tmp, index=False))
    s = bench.settings
    scatter = ", ".join(f"`{p}` × {low:g}-{high:g}" for p, (low, high) in s["scatter"].items())
    lines = [
        "# Machining benchmark of the controllers (pulse-level process)",
        "",
        f"Parameters: {source}, `process.model = \"pulse\"`. Every controller kind is tuned with the same budget "
        f"({_plural(s['generations'], 'generation')} of {s['population']} candidates per tuned parameter, differential "
        f"evolution from its preset) on {len(s['tuning_seeds'])} tuning units (pulse seeds "
        f"{_seed_range(s['tuning_seeds'])}, plants drawn as below from seed {s['tuning_plant_seed']}) with "
        f"{s['tuning_duration_s']:g} s of machining after a {s['lead_in_s']:g} s approach: the largest mean MRR with "
        f"a mean short-circuit ratio no higher than the untuned preset PID's there "
        f"({100 * bench.bound_short_ratio:.3f} %, at {bench.baseline_mrr_mm3_per_min:.3f} mm³/min).",
        "",
        f"Then the preset PID and every tuned set machine {len(s['seeds'])} units, each with its own pulse seed "
        f"({_seed_range(s['seeds'])}) and its own plant ({scatter}; uniform, drawn from seed {s['plant_seed']}, "
        f"the same for every controller), {s['lead_in_s']:g} s of approach and then {s['duration_s']:g} s of "
        f"machining, which alone is measured (rows {s['output_interval_s'] * 1e3:g} ms apart). "
        f"{len(bench.units)} of the {len(s['seeds'])} units machined with every controller and enter the "
        "statistics. Every interval is a 95 % Student-t interval over the units.",
        "",
        "## Verdict",
        "",
        *verdict(bench),
        "",
        "## Means with 95 % confidence intervals",
        "",
        *_summary_table(bench),
        "",
        "## Differences from the MRR-tuned PID",
        "",
        "Mean paired difference [95 % interval], then the signed-rank p, raw / Holm; bold: significant.",
        "",
        *_difference_table(bench),
        "",
        "![MRR against the short-circuit ratio](benchmark.png)",
        "",
        "## Tuned sets",
        "",
        *_tuning_lines(bench),
        "",
    ]
    text = "\n".join(lines)
    write_atomic(out / "benchmark.md", lambda tmp: tmp.write_text(text, encoding="utf-8"))
    write_json(out / "benchmark.json", _json(bench))
    return bench
