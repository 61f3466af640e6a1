"""Analysis of the pulse-level process (``process.model = "pulse"``): gap states, ignition
delays, removal and servo activity, per window and per run, and Monte Carlo over seeds.

* :func:`pulse_train` simulates the pulse train alone at a fixed gap (the process's own
  compiled window function), pulse by pulse;
* :func:`pulse_log` replays every window of a run from its recorded rows and gives the
  run's pulses (the counts equal the run's recorded counters);
* :func:`classify_pulse` classifies a sampled voltage and current waveform with the same
  rule (:func:`~edmsim.components.process.pulse.classify_levels`) as the simulation;
* :func:`window_table` and :func:`run_metrics`: state ratios, ignition-delay mean, MRR in
  mm³/min, depth against time, short-circuit time and servo activity;
* :func:`monte_carlo`: a run per seed, with Student-t confidence intervals on the metrics;
  :class:`SeedSummary` (with :class:`DelayHistogram` and :class:`DepthBand`) keeps of many
  seeds' runs, as they come, only what ``edmsim pulse`` shows, in memory that does not grow
  with the number of runs;
* :func:`check_replay_interval` and :func:`check_window_interval`: whether an output
  interval suits the replay or the window analysis, to ask before a run.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from edmsim.components.process import pulse
from edmsim.config.blocks import SystemParams
from edmsim.errors import ParameterError

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.simulation.result import SimulationResult

__all__ = [
    "STATE_NAMES",
    "DelayHistogram",
    "DepthBand",
    "SeedSummary",
    "check_replay_interval",
    "check_window_interval",
    "classify_pulse",
    "confidence_interval",
    "delay_law",
    "depth_trace",
    "monte_carlo",
    "pulse_log",
    "pulse_train",
    "run_metrics",
    "window_table",
]

STATE_NAMES = pulse.STATE_NAMES
"""The gap states, in the order of their codes: open, normal, arc, short."""
_COUNTERS = ("pulses_open", "pulses_normal", "pulses_arc", "pulses_short")
_M3_PER_S_TO_MM3_PER_MIN = 1e9 * 60.0


def _packed(params: SystemParams) -> np.ndarray:
    return np.array(pulse.COMPONENT.packed(params), dtype=float)


def _max_pulses(params: SystemParams, span_s: float) -> int:
    """An upper bound on the pulses that end within ``span_s`` (plus the one carried in)."""
    pr = params.process
    return int(span_s / (pr.pulse_on_time_s + pr.pulse_off_time_s)) + 2


def _frame(log: np.ndarray, n: int) -> pd.DataFrame:
    table = pd.DataFrame(log[: n * len(pulse.LOG_FIELDS)].reshape(n, len(pulse.LOG_FIELDS)), columns=pulse.LOG_FIELDS)
    names = np.array(STATE_NAMES)[table["state"].to_numpy().astype(int)]
    table["state"] = pd.Categorical(names, categories=list(STATE_NAMES))
    return table


def pulse_train(params: SystemParams, gap_m: float, duration_s: float, *, on_workpiece: bool = False) -> pd.DataFrame:
    """The pulses of ``duration_s`` at the fixed gap ``gap_m`` (debris evolving), simulated by
    the process's compiled window function in windows of ``pulse.window_s``: one row per
    finished pulse (:data:`~edmsim.components.process.pulse.LOG_FIELDS`)."""
    if not (isinstance(gap_m, (int, float)) and math.isfinite(gap_m)):
        raise ParameterError(f"gap_m = {gap_m!r} is not allowed: it must be a finite number (metres).")
    if not (isinstance(duration_s, (int, float)) and duration_s > 0.0 and math.isfinite(duration_s)):
        raise ParameterError(f"duration_s = {duration_s!r} is not allowed: it must be a finite number > 0.")
    p = _packed(params)
    c = np.zeros(len(pulse.MEMORY))
    c[pulse.C_PKIND] = pulse.PENDING
    window = params.pulse.window_s
    n_windows = max(1, round(duration_s / window))
    per_window = _max_pulses(params, window)
    log = np.empty(per_window * len(pulse.LOG_FIELDS))
    parts, total = [], 0
    for k in range(n_windows):
        n = pulse.run_window(k * window, (k + 1.0) * window, float(gap_m), float(on_workpiece), c, p, log)
        parts.append(log[: n * len(pulse.LOG_FIELDS)].copy())
        total += n
    return _frame(np.concatenate(parts) if parts else log[:0], total)


def check_replay_interval(params: SystemParams, output_interval_s: float) -> int:
    """The output rows per pulse window of a run of ``params`` recorded every
    ``output_interval_s``, or a one-sentence refusal if :func:`pulse_log` could not replay
    it (``pulse.window_s`` must be a whole multiple of the interval). Ask before the run."""
    window, dt = params.pulse.window_s, output_interval_s
    if not _whole_multiple(window, dt):
        raise ParameterError(
            f"pulse.window_s = {window!r} is not allowed for a replay with solver.output_interval_s = {dt!r}: "
            "the window must be a whole multiple of the output interval."
        )
    return round(window / dt)


def check_window_interval(params: SystemParams, output_interval_s: float) -> float:
    """The shortest analysis window of :func:`window_table` for a run of ``params``
    recorded every ``output_interval_s`` (the longer of the two), or a one-sentence refusal
    if no window fits (one of ``pulse.window_s`` and the interval must be a whole multiple
    of the other). Ask before the run."""
    window, dt = params.pulse.window_s, output_interval_s
    unit = max(window, dt)
    if not (_whole_multiple(unit, window) and _whole_multiple(unit, dt)):
        raise ParameterError(
            f"solver.output_interval_s = {dt!r} is not allowed with pulse.window_s = {window!r} for the window "
            "analysis: one must be a whole multiple of the other."
        )
    return unit


def _rows_per_window(result: SimulationResult) -> int:
    if result.params.process.model != "pulse":
        raise ParameterError("pulse analysis needs a run with process.model = 'pulse'.")
    return check_replay_interval(result.params, result.solver.output_interval_s)


def pulse_log(result: SimulationResult) -> pd.DataFrame:
    """Every pulse of a pulse-model run, replayed window by window from its recorded rows
    (the memory at each window start, and the gap); needs ``pulse.window_s`` to be a
    whole multiple of ``solver.output_interval_s``."""
    step = _rows_per_window(result)
    params = result.params
    p = _packed(params)
    sig = result.signals
    n_rows = len(sig["time_s"])
    window = params.pulse.window_s
    per_window = _max_pulses(params, window)
    log = np.empty(per_window * len(pulse.LOG_FIELDS))
    c = np.zeros(len(pulse.MEMORY))
    c[pulse.C_PKIND] = pulse.PENDING
    gap = params.experiment.initial_electrode_position_m  # window 0: z(0) over the untouched surface
    parts, total = [], 0
    for k, row in enumerate(range(0, n_rows - 1, step)):
        if row > 0:
            for name in pulse.REPLAYED:
                c[pulse.MEMORY.index(name)] = sig[name][row]
            c[pulse.C_W] = sig["workpiece_position_m"][row]
            gap = float(sig["gap_m"][row])
        n = pulse.run_window(k * window, (k + 1.0) * window, gap, float(gap <= 0.0), c, p, log)
        parts.append(log[: n * len(pulse.LOG_FIELDS)].copy())
        total += n
    return _frame(np.concatenate(parts) if parts else log[:0], total)


def classify_pulse(time_s: np.ndarray, voltage_v: np.ndarray, current_a: np.ndarray, params: SystemParams) -> str:
    """The state of one sampled pulse (from its start to the end of its on-time): its
    ignition delay is the time until the current first exceeds the open-circuit threshold,
    its discharge voltage the mean voltage while current flows; then the rule of
    :func:`~edmsim.components.process.pulse.classify_levels` with ``params.pulse``'s thresholds."""
    t, v, i = (np.asarray(a, dtype=float) for a in (time_s, voltage_v, current_a))
    if not (t.ndim == v.ndim == i.ndim == 1 and t.size == v.size == i.size and t.size >= 2):
        raise ParameterError("time_s, voltage_v and current_a must be 1-D arrays of one length, at least 2 samples.")
    pu = params.pulse
    on = i >= pu.open_current_threshold_a
    if not on.any():
        return STATE_NAMES[pulse.OPEN]
    first = int(np.argmax(on))
    delay = float(t[first] - t[0])
    state = pulse.classify_levels(delay, float(v[on].mean()), float(i[on].mean()), pu.open_current_threshold_a,
                                  pu.short_voltage_threshold_v, pu.arc_delay_threshold_s)
    return STATE_NAMES[state]


def _whole_multiple(value: float, of: float) -> bool:
    ratio = value / of
    return round(ratio) >= 1 and abs(ratio - round(ratio)) <= 1e-9 * ratio


def window_table(result: SimulationResult, window_s: float | None = None) -> pd.DataFrame:
    """Per analysis window (default ``pulse.window_s``; a whole multiple of it and of the
    output interval): counts and ratios of each gap state, mean ignition delay, MRR in
    mm³/min, depth (the surface's recession), short-circuit time and the electrode's
    travel (servo activity)."""
    if result.params.process.model != "pulse":
        raise ParameterError("pulse analysis needs a run with process.model = 'pulse'.")
    pulse_window, dt = result.params.pulse.window_s, result.solver.output_interval_s
    window = max(pulse_window, dt) if window_s is None else window_s
    if not (_whole_multiple(window, pulse_window) and _whole_multiple(window, dt)):
        raise ParameterError(
            f"window_s = {window!r} is not allowed: it must be a whole multiple of pulse.window_s "
            f"({pulse_window!r}) and of solver.output_interval_s ({dt!r})."
        )
    step = round(window / dt)
    sig = result.signals
    rows = np.arange(0, len(sig["time_s"]), step)
    if len(rows) < 2:
        raise ParameterError(f"window_s = {window!r} is not allowed: the run holds less than one such window.")

    def per_window(name: str) -> np.ndarray:
        """The window's share of a cumulative counter (the row at a window's end holds the
        counter after it; row 0 already holds the first pulse window)."""
        return np.diff(sig[name][rows[1:]], prepend=0.0)

    counts = {state: per_window(name) for name, state in zip(_COUNTERS, STATE_NAMES, strict=True)}
    total = sum(counts.values())
    ignited = counts["normal"] + counts["arc"]
    travel = np.add.reduceat(np.abs(np.diff(sig["electrode_position_m"]))[: rows[-1]], rows[:-1])
    table = pd.DataFrame({"start_s": sig["time_s"][rows[:-1]], "end_s": sig["time_s"][rows[1:]]})
    with np.errstate(invalid="ignore", divide="ignore"):
        for state in STATE_NAMES:
            table[f"n_{state}"] = counts[state]
        for state in STATE_NAMES:
            table[f"{state}_ratio"] = counts[state] / total
        table["ignition_delay_mean_s"] = per_window("ignition_delay_sum_s") / ignited
    table["mrr_mm3_per_min"] = per_window("removed_volume_m3") / window * _M3_PER_S_TO_MM3_PER_MIN
    table["depth_m"] = -sig["workpiece_position_m"][rows[1:]]
    table["short_circuit_time_s"] = per_window("short_circuit_pulse_time_s")
    table["electrode_travel_m"] = travel
    return table


RUN_SIGNALS = (*_COUNTERS, "ignition_delay_sum_s", "removed_volume_m3", "short_circuit_pulse_time_s",
               "electrode_velocity_m_s", "electrode_position_m", "workpiece_position_m")
"""The signals :func:`run_metrics` reads (besides ``time_s``)."""


def run_metrics(result: SimulationResult) -> dict[str, float]:
    """The run's pulse metrics: pulses, the ratio of each gap state, the mean ignition
    delay of the discharges, MRR in mm³/min, depth, short-circuit time, the electrode's
    total travel and its reversals (servo activity), and the seed."""
    if result.params.process.model != "pulse":
        raise ParameterError("pulse analysis needs a run with process.model = 'pulse'.")
    sig = result.signals
    end = {name: float(sig[name][-1]) for name in (*_COUNTERS, "ignition_delay_sum_s", "removed_volume_m3",
                                                   "short_circuit_pulse_time_s")}
    total = sum(end[name] for name in _COUNTERS)
    duration = float(sig["time_s"][-1])
    velocity = sig["electrode_velocity_m_s"]
    moving = velocity[np.abs(velocity) > 1e-9]
    metrics: dict[str, float] = {"pulses": total}
    for name, state in zip(_COUNTERS, STATE_NAMES, strict=True):
        metrics[f"{state}_ratio"] = end[name] / total if total else math.nan
    ignited = end["pulses_normal"] + end["pulses_arc"]
    metrics["ignition_delay_mean_s"] = end["ignition_delay_sum_s"] / ignited if ignited else math.nan
    metrics["mrr_mm3_per_min"] = end["removed_volume_m3"] / duration * _M3_PER_S_TO_MM3_PER_MIN
    metrics["depth_m"] = -float(sig["workpiece_position_m"][-1])
    metrics["short_circuit_time_s"] = end["short_circuit_pulse_time_s"]
    metrics["electrode_travel_m"] = float(np.abs(np.diff(sig["electrode_position_m"])).sum())
    metrics["direction_reversals"] = float(np.count_nonzero(np.diff(np.sign(moving)) != 0))
    metrics["seed"] = float(result.params.pulse.seed)
    return metrics


def depth_trace(result: SimulationResult) -> tuple[np.ndarray, np.ndarray]:
    """A run's time and machined depth (the surface's recession), ``(time_s, depth_m)``:
    arrays of their own, since a view of a signal keeps the run's whole output block alive."""
    return result.time_s.copy(), -result["workpiece_position_m"]


def delay_law(params: SystemParams) -> tuple[Any | None, str]:
    """The ignition-delay law of ``params.pulse`` scaled to mean 1 (a frozen SciPy
    distribution) and its name: Weibull of shape ``k``, or the exponential (Weibull's k = 1,
    also SPARC's constant hazard). The Weibull mixture has no one such law, since its shape
    over its mean changes with the gap: it gives ``None``."""
    from scipy import stats

    pu = params.pulse
    if pu.delay_law == "weibull_mixture":
        return None, "Weibull mixture"
    weibull = pu.delay_law == "weibull"
    k = pu.weibull_shape if weibull else 1.0
    law = stats.weibull_min(k, scale=pulse.weibull_scale_per_mean(k))
    name = f"Weibull, k = {k:g}" if weibull else ("SPARC, exponential" if pu.delay_law == "sparc" else "exponential")
    return law, name


class DelayHistogram:
    """The drawn ignition delays over their law's mean (the gap and debris differ from pulse
    to pulse), counted in ``bins`` equal bins from 0 to the law's 99.5 % quantile and summed
    over the logs :meth:`add` gets; open pulses, whose delay the generator cut at its
    timeout, are left out. Its memory does not grow with the logs."""

    def __init__(self, params: SystemParams, bins: int = 60) -> None:
        self.law, self.law_name = delay_law(params)
        top = self.law.ppf(0.995) if self.law is not None else -np.log(0.005)  # the exponential's
        self.edges = np.linspace(0.0, float(top), bins + 1)
        self.counts = np.zeros(bins, dtype=np.int64)
        self.total = 0
        """Every delay added, those beyond the last bin too."""

    def add(self, log: pd.DataFrame) -> None:
        """Count the discharges of one pulse log (:func:`pulse_log`)."""
        drawn = log[(log["law_mean_delay_s"] > 0.0) & (log["state"] != "open")]
        ratio = (drawn["ignition_delay_s"] / drawn["law_mean_delay_s"]).to_numpy()
        self.counts += np.histogram(ratio, self.edges)[0]
        self.total += ratio.size

    @property
    def density(self) -> np.ndarray:
        """Counts per bin over all delays and the bin width: comparable to the law's density."""
        return self.counts / (max(self.total, 1) * np.diff(self.edges))


class DepthBand:
    """Depth against time over many runs on one time grid: the mean, the lowest and the
    highest at each time, updated by :meth:`add` (memory independent of the runs)."""

    def __init__(self, time_s: np.ndarray) -> None:
        self.time_s = np.asarray(time_s, dtype=float).copy()
        self.low_m = np.full(self.time_s.size, np.inf)
        self.high_m = np.full(self.time_s.size, -np.inf)
        self._sum_m = np.zeros(self.time_s.size)
        self.runs = 0

    def add(self, time_s: np.ndarray, depth_m: np.ndarray) -> None:
        """Add one run's depth (on the band's time grid)."""
        if not np.array_equal(time_s, self.time_s):
            raise ParameterError("a run added to a depth band must have the band's time grid (same duration and rows).")
        np.minimum(self.low_m, depth_m, out=self.low_m)
        np.maximum(self.high_m, depth_m, out=self.high_m)
        self._sum_m += depth_m
        self.runs += 1

    @property
    def mean_m(self) -> np.ndarray:
        """The mean depth of the runs at each time."""
        return self._sum_m / max(self.runs, 1)


@dataclass
class SeedSummary:
    """What ``edmsim pulse`` keeps of its runs, one seed after another: the first run and
    its pulse log, every run's :func:`run_metrics`, all delays in a :class:`DelayHistogram`,
    the depth of the first ``lines`` runs as traces and, past them, of all in a
    :class:`DepthBand`. Each run can go once :meth:`add` has read it."""

    histogram: DelayHistogram
    lines: int = 8
    metrics: list[dict[str, float]] = field(default_factory=list)
    traces: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    band: DepthBand | None = None
    first: SimulationResult | None = None
    first_log: pd.DataFrame | None = None

    def add(self, run: SimulationResult, total: int) -> None:
        """Take in one run of ``total`` (the band is kept when there are more than ``lines``)."""
        log = pulse_log(run)
        self.histogram.add(log)
        self.metrics.append(run_metrics(run))
        trace = depth_trace(run)
        if len(self.traces) < self.lines:
            self.traces.append(trace)
        if total > self.lines:
            self.band = self.band or DepthBand(trace[0])
            self.band.add(*trace)
        if self.first is None:
            self.first, self.first_log = run, log


def confidence_interval(values: Iterable[float], confidence: float = 0.95) -> tuple[float, float, float]:
    """Mean and Student-t confidence interval ``(mean, low, high)`` of independent samples."""
    from scipy import stats

    x = np.asarray(list(values), dtype=float)
    if x.size < 2:
        raise ParameterError(f"a confidence interval needs at least 2 samples, got {x.size}.")
    mean = float(x.mean())
    half = float(stats.t.ppf(0.5 + confidence / 2.0, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return mean, mean - half, mean + half


def monte_carlo(params: SystemParams, seeds: Iterable[int], experiment: str = "edm", *,
                confidence: float = 0.95) -> tuple[pd.DataFrame, pd.DataFrame]:
    """One run per seed (``pulse.seed``; independent streams), and the metrics' means with
    Student-t confidence intervals: ``(runs, summary)``, one row per seed and one per metric."""
    from edmsim.simulation.experiments import simulate

    seeds = [int(s) for s in seeds]
    if len(seeds) < 2 or len(set(seeds)) != len(seeds):
        raise ParameterError(f"seeds = {seeds!r} is not allowed: give at least 2 different seeds.")
    rows = []
    for seed in seeds:
        result = simulate(params.with_values({"pulse.seed": seed}), experiment)
        servo = {f"servo_{k}": math.nan if v is None else float(v) for k, v in result.metrics.items()}
        rows.append({**run_metrics(result), **servo})
    runs = pd.DataFrame(rows).set_index("seed")
    summary = pd.DataFrame(
        [(name, *confidence_interval(runs[name].to_numpy(), confidence)) for name in runs.columns
         if np.isfinite(runs[name].to_numpy()).all()],
        columns=["metric", "mean", "ci_low", "ci_high"],
    ).set_index("metric")
    return runs, summary
