"""The comparison's study: the contenders (:data:`CONTENDERS`), each one's tuning from one
seed (:func:`tune_contender`), its runs on the nominal and the perturbed nonlinear plants
(:func:`evaluate`), and the winner with the paired tests of the others against it
(:func:`rank`); :func:`compare_controllers` does all of it on one loop. The method and why:
the docstring of :mod:`edmsim.studies.compare`."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from edmsim.components.amplifier import input_range_v
from edmsim.config.blocks import SystemParams
from edmsim.errors import ParameterError
from edmsim.simulation.batch import simulate_batch
from edmsim.simulation.experiments import EXPERIMENTS, Model, simulate
from edmsim.simulation.result import SimulationResult
from edmsim.studies.plants import perturbed_plants
from edmsim.studies.search import Bound
from edmsim.studies.statistics import signed_rank_holm
from edmsim.studies.tune import OBJECTIVES, PENALTY, TuneSpec, duration_path, tune, violations

__all__ = [
    "ALPHA", "CONTENDERS", "HORIZON_S", "MAX_TAIL_SWING_M", "OBJECTIVE", "OUTPUT_INTERVAL_S", "VALIDATION_CANDIDATES",
    "Contender", "Entry", "PairedTest", "Ranking", "Tuned", "compare_controllers", "control_costs", "evaluate",
    "paired_tests", "rank", "reference_metrics", "tune_contender",
]

_GAINS = (
    Bound("controller.kp_v_per_m", 2e4, 2e6, log=True),
    Bound("controller.ki_v_per_m_s", 1e2, 1e5, log=True),
    Bound("controller.kd_v_s_per_m", 1e2, 2e4, log=True),
)


@dataclass(frozen=True)
class Contender:
    """A controller in the comparison: its kind, what is tuned, and on which model."""

    label: str
    kind: str
    bounds: tuple[Bound, ...]
    tuned_on: Model = "nonlinear"


CONTENDERS: tuple[Contender, ...] = (
    Contender("linear-tuned PID", "pid", _GAINS, tuned_on="linear"),
    Contender("PID re-tuned", "pid", _GAINS),
    Contender("compensated PID", "compensated_pid",
              (*_GAINS, Bound("controller.friction_command_band_v", 0.01, 5.0, log=True))),
    Contender("fuzzy", "fuzzy", (
        Bound("controller.error_scale_m", 1e-5, 1e-3, log=True),
        Bound("controller.rate_scale_m_per_s", 5e-4, 5e-2, log=True),
        Bound("controller.output_scale_v", 2.4, 24.0),
    )),
    Contender("sliding mode", "sliding_mode", (
        Bound("controller.surface_slope_per_s", 5.0, 500.0, log=True),
        Bound("controller.switching_gain_v", 2.4, 24.0),
        Bound("controller.boundary_layer_m_per_s", 5e-4, 5e-2, log=True),
    )),
)
"""The five controllers ``edmsim compare`` tunes and runs, in the order of its tables."""

OBJECTIVE = {"itae": 1.0, "settling_time": 0.5}
"""The weights of the tunings' objective and of a judged run's cost: ITAE + 0.5 × settling time,
each relative to its yardstick (a tuning's start; the reference run)."""
HORIZON_S = {"servo": 2.0, "edm": 5.0}
"""The long horizon of each loop: validation, the nominal and the perturbed runs (the docstring of
:mod:`edmsim.studies.compare`)."""
OUTPUT_INTERVAL_S = 1e-4
"""Every run of the comparison writes rows 0.1 ms apart (a 5 s run: 50 000 rows)."""
VALIDATION_CANDIDATES = 1000
"""Each tuning validates up to this many distinct feasible candidates on the long horizon,
best first: every one a default budget finds (289-385 evaluations). In the EDM loop few of
those that look best over 0.5 s still hold over 5 s, and a long run costs about 0.1 s."""
ALPHA = 0.05
"""The family-wise significance level of the comparisons with the winner."""
MAX_TAIL_SWING_M = 1e-6
"""The end swing a feasible run may have: tune's default (a twentieth of the 21 µm gap)."""


@dataclass(frozen=True)
class Tuned:
    """One contender tuned from one seed: the tuned set, its tuning cost (relative to its
    start, on the model it was tuned on), whether tuning found it feasible (on the long
    horizon too), and how many better candidates the long-horizon validation rejected."""

    seed: int
    params: SystemParams
    values: dict[str, float]
    cost: float
    evaluations: int
    feasible: bool
    rejected: int


@dataclass(frozen=True)
class Entry:
    """One contender on one loop: its tuned sets (one per seed), their runs on the nonlinear
    plant (``runs``: one row per seed and plant, plant 0 the nominal one, with ``cost``,
    ``feasible``, ``violations`` and the metrics), and the trace of its representative set
    (the seed with the lowest nominal cost) with that trace's control costs."""

    contender: Contender
    tuned: tuple[Tuned, ...]
    runs: pd.DataFrame
    result: SimulationResult
    costs: dict[str, float]

    @property
    def label(self) -> str:
        """The contender's label."""
        return self.contender.label

    @property
    def nominal(self) -> pd.DataFrame:
        """The runs on the nominal plant, one per seed."""
        return self.runs[self.runs["plant"] == 0]

    @property
    def perturbed(self) -> pd.DataFrame:
        """The runs on the perturbed plants."""
        return self.runs[self.runs["plant"] > 0]

    @property
    def admissible(self) -> bool:
        """Whether every seed's set is feasible on the nominal nonlinear plant."""
        return bool(self.nominal["feasible"].all())

    @property
    def plant_costs(self) -> np.ndarray:
        """The cost on each perturbed plant, the mean over the seeds (the paired samples)."""
        return self.perturbed.groupby("plant")["cost"].mean().to_numpy()

    @property
    def score(self) -> float:
        """The robust score: the mean of :attr:`plant_costs`."""
        return float(np.mean(self.plant_costs))

    @property
    def representative(self) -> Tuned:
        """The seed's set with the lowest nominal cost (the first seed among equals)."""
        return self.tuned[_lowest_nominal(self.runs)]


def _lowest_nominal(runs: pd.DataFrame) -> int:
    """The position, among the seeds, of the one whose nominal run costs least (the first among equals)."""
    return int(np.argmin(runs.loc[runs["plant"] == 0, "cost"].to_numpy()))


@dataclass(frozen=True)
class PairedTest:
    """A contender against the winner over the perturbed plants: the Wilcoxon signed-rank
    p-value, raw and Holm-corrected, whether it is significant, and on how many plants
    the winner's cost is lower and higher."""

    p_value: float
    p_holm: float
    significant: bool
    lower: int
    higher: int
    plants: int


@dataclass(frozen=True)
class Ranking:
    """The comparison on one loop: its long horizon, the perturbed plants, the reference
    run's metrics (the cost's yardstick), every contender, the winner (``None``: no
    contender is admissible) and the tests of the others against it."""

    experiment: str
    horizon_s: float
    plants: list[dict[str, float]]
    reference: dict[str, float]
    entries: list[Entry]
    winner: Entry | None
    tests: dict[str, PairedTest]


def control_costs(result: SimulationResult) -> dict[str, float]:
    """Voltage effort (RMS command, V) and chattering (total variation of the command over
    the last half of the run per second, V/s)."""
    t, u = result.time_s, result["voltage_cmd_v"]
    effort = math.sqrt(float(np.trapezoid(u * u, t)) / float(t[-1]))
    tail = t >= 0.5 * t[-1]
    chatter = float(np.sum(np.abs(np.diff(u[tail])))) / float(t[tail][-1] - t[tail][0])
    return {"voltage_effort_v_rms": effort, "chattering_v_per_s": chatter}


def _metric(name: str) -> str:
    return OBJECTIVES[name][0].format(u="m")  # servo and EDM track metres


def reference_metrics(base: SystemParams, experiment: str) -> dict[str, float]:
    """The yardstick of every cost: each objective metric of ``base`` on the linear model
    over the run length ``base`` has (floored as tune floors a start value)."""
    row = simulate_batch([base], experiment, "linear").iloc[0]
    if row["status"] != "success":
        raise ParameterError(f"the reference run ({experiment}, linear model) failed: {row['status']}.")
    return {_metric(n): max(abs(float(row[_metric(n)])), OBJECTIVES[n][1]) for n in OBJECTIVE}


def _judge(table: pd.DataFrame, variants: Sequence[SystemParams], reference: Mapping[str, float]) -> pd.DataFrame:
    """``table`` (batch rows of ``variants`` on the nonlinear plant) with ``feasible``,
    ``violations`` and ``cost`` (:data:`PENALTY` × the weights for an infeasible run)."""
    broken = [
        violations(row, max_tail_swing_m=MAX_TAIL_SWING_M, voltage_limit_v=input_range_v(v.model("nonlinear")))
        for (_, row), v in zip(table.iterrows(), variants, strict=True)
    ]
    table = table.assign(feasible=[not b for b in broken], violations=["; ".join(b) for b in broken])
    cost = sum(w * table[_metric(n)].abs() / reference[_metric(n)] for n, w in OBJECTIVE.items())
    return table.assign(cost=np.where(table["feasible"], cost, PENALTY * sum(OBJECTIVE.values())))


def tune_contender(
    contender: Contender, base: SystemParams, experiment: str, seed: int, *, generations: int, population: int,
    horizon_s: float,
) -> Tuned:
    """Tune ``contender`` from ``seed`` on ``base``'s run of ``experiment``, validated on
    ``horizon_s`` (when it is longer than that run)."""
    start = base.with_values({"controller.kind": contender.kind}) if base.controller.kind != contender.kind else base
    longer = horizon_s > EXPERIMENTS[experiment].duration_s(base)
    spec = TuneSpec(
        experiment=experiment, model=contender.tuned_on, base=start, parameters=contender.bounds, objective=OBJECTIVE,
        generations=generations, population=population, seed=seed, max_tail_swing_m=MAX_TAIL_SWING_M,
        validation_duration_s=horizon_s if longer else None, validation_candidates=VALIDATION_CANDIDATES,
    )
    result = tune(spec)
    checked = result.validation
    rejected = 0
    if checked is not None:
        rejected = int((~checked["validated"].astype(bool) & (checked["cost"] < result.best_cost)).sum())
    return Tuned(seed, result.best, result.best_values, result.best_cost, len(result.history), result.feasible,
                 rejected)


def evaluate(
    contender: Contender, tuned: Sequence[Tuned], experiment: str, plants: Sequence[Mapping[str, float]],
    reference: Mapping[str, float], horizon_s: float,
) -> Entry:
    """Run every tuned set of ``contender`` on the nominal and the perturbed nonlinear
    plants over ``horizon_s`` (one batch), judge each run, and trace its representative."""
    longer = {duration_path(experiment): horizon_s}
    cases = [(s, k, plant) for s in tuned for k, plant in enumerate(({}, *plants))]
    variants = [s.params.with_values({**longer, **plant}) for s, _, plant in cases]
    table = _judge(simulate_batch(variants, experiment, "nonlinear"), variants, reference)
    table.insert(0, "plant", [k for _, k, _ in cases])
    table.insert(0, "seed", [s.seed for s, _, _ in cases])
    trace = simulate(tuned[_lowest_nominal(table)].params.with_values(longer), experiment, "nonlinear")
    return Entry(contender, tuple(tuned), table, trace, control_costs(trace))


def paired_tests(costs: Mapping[str, np.ndarray], best: str, *, alpha: float = ALPHA) -> dict[str, PairedTest]:
    """Each label's per-plant ``costs`` against ``best``'s: the two-sided Wilcoxon
    signed-rank test (zero differences dropped; all zero: p = 1), Holm-corrected over the
    labels (``statsmodels``' ``multipletests``)."""
    others = [label for label in costs if label != best]
    if not others:
        return {}
    differences = [np.asarray(costs[label], dtype=float) - np.asarray(costs[best], dtype=float) for label in others]
    return {
        label: PairedTest(p, q, r, int(np.sum(d > 0)), int(np.sum(d < 0)), len(d))
        for label, d, (p, q, r) in zip(others, differences, signed_rank_holm(differences, alpha=alpha), strict=True)
    }


def compare_controllers(
    base: SystemParams, experiment: str, *, generations: int = 15, population: int = 6, seeds: int = 3,
    plants: int = 16, seed: int = 0, contenders: Sequence[Contender] = CONTENDERS, horizon_s: float | None = None,
    progress: bool = False,
) -> Ranking:
    """Tune every contender from ``seeds`` seeds, run every tuned set on the nominal and
    ``plants`` perturbed nonlinear plants over the long horizon (:data:`HORIZON_S`, or
    ``horizon_s``), rank the admissible contenders and test the others against the winner."""
    if experiment not in HORIZON_S:
        raise ParameterError(f"experiment = {experiment!r} is not allowed: choose 'servo' or 'edm' (a closed loop).")
    for name, value in (("seeds", seeds), ("plants", plants)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ParameterError(f"{name} = {value!r} is not allowed: it must be a whole number of at least 1.")
    base = base.with_values({"solver.output_interval_s": OUTPUT_INTERVAL_S})
    horizon = max(HORIZON_S[experiment] if horizon_s is None else horizon_s, EXPERIMENTS[experiment].duration_s(base))
    long_base = base.with_values({duration_path(experiment): horizon})
    scattered = perturbed_plants(base, plants, seed)
    reference = reference_metrics(long_base, experiment)
    entries = []
    for c in contenders:
        if progress:
            print(f"  {c.label}: tuning from {seeds} seeds, then {seeds * (plants + 1)} runs of {horizon:g} s",
                  flush=True)
        tuned = [tune_contender(c, base, experiment, seed + k, generations=generations, population=population,
                                horizon_s=horizon) for k in range(seeds)]
        entries.append(evaluate(c, tuned, experiment, scattered, reference, horizon))
    return rank(experiment, horizon, scattered, reference, entries)


def rank(
    experiment: str, horizon_s: float, plants: Sequence[Mapping[str, float]], reference: Mapping[str, float],
    entries: Sequence[Entry],
) -> Ranking:
    """The winner among the admissible ``entries`` (the lowest robust score; none if no entry
    is admissible) and the tests of every other entry against it."""
    admissible = [e for e in entries if e.admissible]
    winner = min(admissible, key=lambda e: e.score) if admissible else None
    tests = {} if winner is None else paired_tests({e.label: e.plant_costs for e in entries}, winner.label)
    return Ranking(experiment, horizon_s, [dict(p) for p in plants], dict(reference), list(entries), winner, tests)

