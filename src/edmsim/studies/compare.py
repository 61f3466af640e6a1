"""The comparison the paper asks for: ``edmsim compare``.

Lee et al. conclude that a PID tuned on the linear model is not good enough for the
nonlinear servo, and that control "needs to be improved". This tunes five controllers
with :func:`~edmsim.studies.tune.tune`, with one objective and budget, and judges them on
the servo and the EDM loop of the **nonlinear** plant only:

* ``linear-tuned PID``: the PID's gains tuned on the *linear* model (the paper's situation);
* ``PID re-tuned``: the same gains tuned on the nonlinear plant;
* ``compensated PID``: friction feed-forward and dead-zone inverse; its gains and the
  command band of the friction direction tuned;
* ``fuzzy``: the fuzzy PD's scales tuned;
* ``sliding mode``: surface slope, switching gain and boundary layer tuned.

How the winner is found, and how sure the comparison is:

1. **Seeds.** Each contender is tuned from ``seeds`` independent seeds (``seed``,
   ``seed + 1``, ...) on the usual run of its experiment (0.5 s in ``lee2016``), and each
   tuning is validated on the long horizon (below): its tuned set is the best of its
   feasible candidates (:data:`VALIDATION_CANDIDATES`) that still meets the constraints
   there, or its start (not feasible) if none does.
2. **Runs judged.** Every tuned set runs on the nonlinear plant over the long horizon: the
   nominal plant and ``plants`` perturbed ones (:data:`PLANT_SCATTER`, drawn from ``seed``,
   the same for every contender), through the batch kernel, parallel over the cores.
3. **Feasible run**: :func:`~edmsim.studies.tune.violations` finds nothing: the run
   succeeds, never touches the workpiece, ends without a limit cycle and swings over its
   last quarter by at most 1 µm.
4. **Cost of a run**: ITAE + 0.5 × settling time, each relative to the reference run (the
   base parameter set on the *linear* model over the same horizon, so that the same
   yardstick serves every contender); an infeasible run costs
   :data:`~edmsim.studies.tune.PENALTY` × 1.5, above any feasible cost.
5. **Admissible**: every seed's tuned set is feasible on the nominal nonlinear plant. Only
   an admissible contender can win; if none is, the verdict says so and names no winner.
6. **Robust score**: the mean over the perturbed plants of the contender's cost on each
   plant (its mean over the seeds). An infeasible run weighs a penalty, so the score first
   counts infeasible runs, then the cost. The winner: the admissible contender with the
   lowest robust score.
7. **Significance**: each other contender against the winner, by the Wilcoxon
   signed-rank test of the per-plant costs, paired by plant, two-sided, with Holm's
   correction over the comparisons (:data:`ALPHA` = 5 %).

Why that test. The plants are shared, so the costs are paired, and pairing takes out what
a plant does to every controller alike (more friction costs them all). The costs are far
from normal: infeasible runs put a penalty mass at the top, and ratios of ITAE have a long
right tail, which rules out a paired *t*-test; the signed-rank test uses only the signs
and the ranks of the differences, so the penalty's size does not matter beyond being the
largest, and it is exact for up to 50 plants without ties. It keeps the sizes' order,
which the sign test throws away (more power on the same plants). Each plant's cost is
averaged over the seeds first: the plants are independent draws, so the pairs are
independent, and the tuning's scatter enters every pair. Holm's step-down bounds the
family-wise error of the comparisons without assuming them independent and rejects at
least what Bonferroni does. The winner is picked from the same data, so a significant
result reads "this one is worse than the winner on these plants"; "no significant
difference" means that the ranking of the two is not established.

The horizons (:data:`HORIZON_S`): 5 s for the EDM loop, where the eroding workpiece opens
the gap of a stuck electrode by about 1.7 µm/s until the controller breaks the stiction,
a stick-slip sawtooth with a period of about a second; 5 s hold several periods and the
last quarter at least one (the preset PID still drifts at 5 s and cycles with a 1.16 s
period at 10 s). 2 s for the position servo, whose motion ends by then: the preset PID's
error stays at +0.394 µm from 2 s to 60 s, the compensated PID's moves by 0.02 µm.

Besides the step metrics, two costs of each law: the voltage effort (RMS command over the
run) and the chattering (total variation of the command over the last half of the run, per
second: a relay that flips at 1 kHz between +-24 V scores 48 kV/s).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from edmsim.components.amplifier import input_range_v
from edmsim.config.blocks import SystemParams
from edmsim.errors import ParameterError
from edmsim.io.files import write_atomic, write_json
from edmsim.io.provenance import check_folder
from edmsim.reporting.markdown import markdown_table
from edmsim.simulation.batch import simulate_batch
from edmsim.simulation.experiments import EXPERIMENTS, Model, simulate
from edmsim.simulation.result import SimulationResult
from edmsim.studies.search import Bound
from edmsim.studies.tune import OBJECTIVES, PENALTY, TuneSpec, duration_path, tune, violations

__all__ = [
    "ALPHA", "CONTENDERS", "DRIVE_SCATTER", "HORIZON_S", "OUTPUT_INTERVAL_S", "PLANT_SCATTER",
    "VALIDATION_CANDIDATES", "Contender",
    "Entry", "PairedTest", "Ranking", "Scatter", "Tuned", "compare_controllers", "control_costs", "evaluate",
    "paired_tests", "perturbed_plants", "rank", "reference_metrics", "run_compare", "signed_rank_holm",
    "tune_contender",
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
HORIZON_S = {"servo": 2.0, "edm": 5.0}
"""The long horizon of each loop: validation, the nominal and the perturbed runs (module docstring)."""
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
class Scatter:
    """A perturbed plant parameter: its value is the base's times a factor uniform in ``[low, high]``."""

    path: str
    low: float
    high: float


DRIVE_SCATTER: tuple[Scatter, ...] = (
    Scatter("friction.coulomb_torque_nm", 0.7, 1.3),
    Scatter("friction.breakaway_torque_nm", 0.7, 1.3),  # then raised to the Coulomb torque if below it
    Scatter("motor.viscous_friction_nm_s_per_rad", 0.7, 1.3),
    Scatter("drivetrain.screw_viscous_friction_nm_s_per_rad", 0.7, 1.3),
    Scatter("backlash.half_width_rad", 1.0, 3.0),
)
"""The drive's friction ±30 % (Coulomb, breakaway, the motor's and the screw's viscous) and
its backlash 1-3 times: what the machining benchmark scatters."""

PLANT_SCATTER: tuple[Scatter, ...] = (
    *DRIVE_SCATTER,
    Scatter("dead_zone.half_width_v", 0.7, 1.3),
    Scatter("saturation.voltage_limit_v", 0.8, 1.2),
)
"""The perturbed plants: friction ±30 % (Coulomb, breakaway, the motor's and the screw's
viscous), backlash 1-3 times, the dead band ±30 %, the supply rail ±20 % (a 24 V supply's
tolerance and the amplifier's drop; the controllers' command limit follows it, as a drive
configured for its amplifier would). Each factor independent and uniform."""


def perturbed_plants(
    base: SystemParams, count: int, seed: int, scatter: Sequence[Scatter] = PLANT_SCATTER
) -> list[dict[str, float]]:
    """``count`` perturbed plants (changed plant values, ``scatter``: by default
    :data:`PLANT_SCATTER`), the same for a given ``seed``; the breakaway torque is kept at or
    above the Coulomb torque."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,)))
    values = {s.path: float(getattr(getattr(base, s.path.split(".")[0]), s.path.split(".")[1])) for s in scatter}
    plants = []
    for _ in range(count):
        plant = {s.path: values[s.path] * rng.uniform(s.low, s.high) for s in scatter}
        if "friction.breakaway_torque_nm" in plant and "friction.coulomb_torque_nm" in plant:
            plant["friction.breakaway_torque_nm"] = max(plant["friction.breakaway_torque_nm"],
                                                        plant["friction.coulomb_torque_nm"])
        plants.append(plant)
    return plants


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


def _costs_shown(runs: pd.DataFrame) -> np.ndarray:
    """The runs' costs with an infeasible run's as infinity (for min / median / max)."""
    return np.where(runs["feasible"], runs["cost"], math.inf)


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


def signed_rank_holm(differences: Sequence[np.ndarray], *, alpha: float = ALPHA) -> list[tuple[float, float, bool]]:
    """For each array of paired differences: the two-sided Wilcoxon signed-rank p-value
    (zero differences dropped; all zero: p = 1), its Holm-corrected value over all the arrays
    (``statsmodels``' ``multipletests``) and whether it is significant at ``alpha``."""
    from scipy.stats import wilcoxon
    from statsmodels.stats.multitest import multipletests  # type: ignore[import-untyped]

    if not differences:
        return []
    raw = [1.0 if not np.any(d) else float(wilcoxon(d).pvalue) for d in differences]
    reject, holm, _, _ = multipletests(raw, alpha=alpha, method="holm")
    return [(p, float(q), bool(r)) for p, q, r in zip(raw, holm, reject, strict=True)]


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


# --- the report ---------------------------------------------------------------------------------------
_COLUMNS = (
    ("itae_m_s2", "ITAE (m s²)", 1.0, ".3g"),
    ("settling_time_s", "settling (ms)", 1e3, ".1f"),
    ("overshoot_pct", "stepinfo overshoot (%)", 1.0, ".2f"),
    ("steady_state_error_m", "steady error (µm)", 1e6, "+.2f"),
    ("tail_peak_to_peak_m", "end swing (µm)", 1e6, ".3f"),
    ("short_circuit_time_s", "short circuit (ms)", 1e3, ".1f"),
)


def _cell(value: Any, scale: float, fmt: str) -> str:
    return "never" if value is None else format(value * scale, fmt)


def _spread(runs: pd.DataFrame) -> str:
    """min / median / max of the runs' costs (an infeasible run's shown as "inf.")."""
    costs = _costs_shown(runs)
    return " / ".join("inf." if math.isinf(v) else f"{v:.3g}" for v in (costs.min(), np.median(costs), costs.max()))


def _worst(entry: Entry) -> str:
    """The perturbed run with the highest cost: what it breaks, or its cost and end swing."""
    row = entry.perturbed.sort_values("cost", kind="stable").iloc[-1]
    where = f"seed {int(row['seed'])}, plant {int(row['plant'])}"
    if not row["feasible"]:
        return f"{row['violations']} ({where})"
    return f"cost {row['cost']:.3g}, end swing {row['tail_peak_to_peak_m'] * 1e6:.2f} µm ({where})"


def _share(entry: Entry) -> str:
    runs = entry.perturbed["feasible"]
    return f"{int(runs.sum())}/{len(runs)} ({100 * runs.mean():.0f} %)"


def _nominal_failures(entry: Entry) -> str:
    """What each seed's failing nominal run breaks, seeds with the same words together."""
    failed = entry.nominal[~entry.nominal["feasible"]]
    groups = failed.groupby("violations", sort=False)["seed"].apply(list)
    return "; ".join(f"seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}: {text}"
                     for text, seeds in groups.items())


_LEVEL = f"{ALPHA * 100:g} %"
_LOOPS = {"servo": "servo", "edm": "EDM"}


def _p(value: float) -> str:
    return f"{value:.2g}"


def _listing(items: Sequence[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _verdict(comparison: Ranking) -> list[str]:
    """The verdict, every sentence generated from the runs on the nonlinear plant."""
    entries, winner, loop = comparison.entries, comparison.winner, _LOOPS[comparison.experiment]
    failing = [e for e in entries if not e.admissible]
    seeds = len(entries[0].tuned)
    if winner is None:
        return [
            f"**No controller is admissible** on the nonlinear {loop} loop: each one fails the constraints on the "
            f"nominal plant with at least one of its {seeds} seeds' tuned sets, so this comparison names no winner.",
            *(f"* {e.label}: {_nominal_failures(e)}." for e in entries),
        ]
    admissible = sorted((e for e in entries if e.admissible), key=lambda e: e.score)
    lines = []
    if len(admissible) == 1:
        lines.append(f"**{winner.label}** is the only admissible controller on the nonlinear {loop} loop "
                     f"(robust score {winner.score:.3g}).")
    else:
        runner_up = admissible[1]
        lines.append(f"**{winner.label}** has the lowest robust score of the {len(admissible)} admissible controllers "
                     f"on the nonlinear {loop} loop: {winner.score:.3g}, next {runner_up.label} with "
                     f"{runner_up.score:.3g}.")
    runs = winner.perturbed["feasible"]
    lines.append(f"It stays feasible in {int(runs.sum())} of its {len(runs)} runs on perturbed plants (its "
                 f"{seeds} seeds' sets on {len(comparison.plants)} plants); its worst: {_worst(winner)}. Over its "
                 f"{seeds} seeds its nominal cost is {_spread(winner.nominal)} (min / median / max).")
    if failing:
        lines.append("Not admissible (a nominal run breaks a constraint): "
                     + "; ".join(f"{e.label} ({_nominal_failures(e)})" for e in failing) + ".")
    lines += _significance(comparison)
    costs = winner.costs
    lines.append(f"Its representative set (seed {winner.representative.seed}) commands "
                 f"{costs['voltage_effort_v_rms']:.2f} V rms and chatters at {costs['chattering_v_per_s']:.3g} V/s "
                 f"over the {comparison.horizon_s:g} s run.")
    return lines


def _significance(comparison: Ranking) -> list[str]:
    """The tests against the winner as sentences."""
    winner, tests = comparison.winner, comparison.tests
    if winner is None or not tests:
        return []
    n = len(comparison.plants)
    head = (f"Against the others on the {n} perturbed plants (Wilcoxon signed-rank of the per-plant costs, "
            f"Holm-corrected over {len(tests)} comparisons, {_LEVEL} level):")
    better = [f"{label} (on {t.lower} of {t.plants} plants, p = {_p(t.p_holm)})"
              for label, t in tests.items() if t.significant and t.lower > t.higher]
    other = [f"{label}, which is cheaper on {t.higher} of {t.plants} plants but has the higher mean "
             f"(p = {_p(t.p_holm)})" for label, t in tests.items() if t.significant and t.lower <= t.higher]
    same = [f"{label} (p = {_p(t.p_holm)})" for label, t in tests.items() if not t.significant]
    parts = []
    if better:
        parts.append(f"{winner.label} costs significantly less than {_listing(better)}")
    if other:
        parts.append(f"it differs significantly from {_listing(other)}")
    if same:
        parts.append(f"there is no significant difference from {_listing(same)}, so the ranking of {winner.label} "
                     f"against {'it' if len(same) == 1 else 'them'} is not established")
    lines = [head + " " + "; ".join(parts) + "."]
    smallest = len(tests) * 2.0 ** (1 - n)  # the smallest Holm p an exact test on n plants can give
    if smallest > ALPHA:
        lines.append(f"With {n} plants and {len(tests)} comparisons no difference can reach the {_LEVEL} level "
                     f"(the smallest possible corrected p is {min(smallest, 1.0):.2g}): raise --plants.")
    return lines


def _ranking_table(comparison: Ranking) -> list[str]:
    head = ["controller", "admissible", "nominal cost over seeds (min / median / max)", "robust score",
            "feasible perturbed runs", "worst perturbed run", "p against the winner (raw / Holm)"]
    rows: list[list[str]] = []
    for e in sorted(comparison.entries, key=lambda e: (not e.admissible, e.score)):
        test = comparison.tests.get(e.label)
        p = "winner" if e is comparison.winner else ("" if test is None else f"{_p(test.p_value)} / {_p(test.p_holm)}")
        cells = [e.label, "yes" if e.admissible else "no", _spread(e.nominal), f"{e.score:.3g}",
                 _share(e), _worst(e), p]
        rows.append(cells)
    return markdown_table(head, rows)


def _seed_table(comparison: Ranking) -> list[str]:
    head = ["controller", "seed", "tuning cost", "rejected on the long horizon", "nominal cost", "nominal run",
            "feasible perturbed plants"]
    rows: list[list[str]] = []
    for e in comparison.entries:
        for t in e.tuned:
            runs = e.runs[e.runs["seed"] == t.seed]
            nominal = runs[runs["plant"] == 0].iloc[0]
            perturbed = runs[runs["plant"] > 0]["feasible"]
            tuning = f"{t.cost:.3g}" if t.feasible else (
                f"none of {t.rejected} held: its start" if t.rejected else "no feasible candidate: its start")
            cells = [e.label, str(t.seed), tuning, str(t.rejected),
                     "inf." if not nominal["feasible"] else f"{nominal['cost']:.3g}",
                     nominal["violations"] or "feasible", f"{int(perturbed.sum())}/{len(perturbed)}"]
            rows.append(cells)
    return markdown_table(head, rows)


def _metrics_table(comparison: Ranking) -> list[str]:
    head = ["controller", "seed", *(c[1] for c in _COLUMNS), "effort (V rms)", "chattering (V/s)"]
    rows: list[list[str]] = []
    for e in comparison.entries:
        m = e.result.metrics
        cells = [e.label, str(e.representative.seed), *(_cell(m[k], s, f) for k, _, s, f in _COLUMNS),
                 f"{e.costs['voltage_effort_v_rms']:.2f}", f"{e.costs['chattering_v_per_s']:.3g}"]
        rows.append(cells)
    return markdown_table(head, rows)


def _figure(comparison: Ranking) -> Any:
    from matplotlib.figure import Figure

    from edmsim.parameters.units import display
    from edmsim.reporting.plotting import plot_signal

    spec = EXPERIMENTS[comparison.experiment]
    runs = [e.result for e in comparison.entries]
    labels = [f"{e.label} (seed {e.representative.seed})" for e in comparison.entries]
    reference = spec.reference(runs[0].params)
    figure = Figure(figsize=(11.0, 4.4), layout="constrained")
    ax, zoom = figure.subplots(1, 2, width_ratios=(3, 2))
    plot_signal(runs, spec.tracked, ax, reference=reference, labels=labels)
    plot_signal(runs, spec.tracked, zoom, reference=reference, labels=labels)
    time = display("time_s", np.concatenate([r.time_s for r in runs]))
    shown = display(spec.tracked, np.concatenate([r[spec.tracked] for r in runs]))
    end = runs[0].time_s[-1]
    tail = [r[spec.tracked][r.time_s >= 0.3 * end] for r in runs]
    low, high = min(min(w.min() for w in tail), reference), max(max(w.max() for w in tail), reference)
    pad = 0.15 * (high - low) or 1e-7
    zoom.set_xlim(0.3 * end * time.scale, end * time.scale)
    zoom.set_ylim((low - pad) * shown.scale, (high + pad) * shown.scale)
    zoom.get_legend().remove()
    zoom.set_title("zoom: the last 70 % of the run", fontsize="medium")
    figure.suptitle(f"{spec.title()}: tuned controllers on the nonlinear plant")
    return ax


def _json(comparison: Ranking) -> dict[str, Any]:
    """Every number of one loop's comparison."""
    summary = ["cost", "feasible", "violations", "status", "itae_m_s2", "settling_time_s", "steady_state_error_m",
               "tail_peak_to_peak_m", "short_circuit_time_s", "limit_cycle", "limit_cycle_period_s",
               "peak_voltage_cmd_v"]
    contenders = {}
    for e in comparison.entries:
        test = comparison.tests.get(e.label)
        contenders[e.label] = {
            "kind": e.contender.kind, "tuned_on": e.contender.tuned_on, "admissible": e.admissible,
            "robust_score": e.score, "plant_costs": e.plant_costs.tolist(),
            "feasible_perturbed_runs": int(e.perturbed["feasible"].sum()), "perturbed_runs": len(e.perturbed),
            "nominal_cost": dict(zip(("min", "median", "max"), (float(e.nominal["cost"].min()),
                                                                float(e.nominal["cost"].median()),
                                                                float(e.nominal["cost"].max())), strict=True)),
            "worst_perturbed_run": _worst(e),
            "test_against_winner": None if test is None else {
                "p_value": test.p_value, "p_holm": test.p_holm, "significant": test.significant,
                "winner_lower_on": test.lower, "winner_higher_on": test.higher, "plants": test.plants},
            "representative_seed": e.representative.seed, "metrics": e.result.metrics, **e.costs,
            "seeds": [{
                "seed": t.seed, "values": t.values, "tuning_cost": t.cost, "tuning_feasible": t.feasible,
                "evaluations": t.evaluations, "rejected_on_long_horizon": t.rejected,
                "runs": [{"plant": int(r["plant"]), **{k: r[k] for k in summary}}
                         for r in e.runs[e.runs["seed"] == t.seed].to_dict("records")],
            } for t in e.tuned],
        }
    return {
        "horizon_s": comparison.horizon_s, "reference_metrics": comparison.reference, "plants": comparison.plants,
        "winner": None if comparison.winner is None else comparison.winner.label, "contenders": contenders,
    }


def run_compare(
    base: SystemParams, out_dir: str | Path, source: str, *, generations: int = 15, population: int = 6, seeds: int = 3,
    plants: int = 16, seed: int = 0, experiments: Sequence[str] = ("servo", "edm"),
    horizons_s: Mapping[str, float] | None = None, progress: bool = True,
) -> dict[str, Ranking]:
    """``edmsim compare``: :func:`compare_controllers` on each experiment; write
    ``compare.md``, ``compare.json``, ``compare_<experiment>.png`` and each contender's
    representative tuned set as ``tuned/<experiment>_<kind>[_linear].toml``. ``horizons_s``
    overrides :data:`HORIZON_S` (short runs for tests). A folder that holds results of other
    parameters is refused (:func:`~edmsim.io.provenance.check_folder`)."""
    from edmsim.config.toml import to_toml
    from edmsim.reporting.plotting import save_figure

    out = Path(out_dir)
    check_folder(out, base)  # before the tuning: a folder of other parameters' results is refused
    results: dict[str, Ranking] = {}
    for experiment in experiments:
        if progress:
            print(f"Tuning {len(CONTENDERS)} controllers on the {experiment} loop ...", flush=True)
        comparison = compare_controllers(
            base, experiment, generations=generations, population=population, seeds=seeds, plants=plants, seed=seed,
            horizon_s=None if horizons_s is None else horizons_s.get(experiment), progress=progress,
        )
        results[experiment] = comparison
        save_figure(_figure(comparison), out / f"compare_{experiment}.png")
        for e in comparison.entries:
            name = f"{experiment}_{e.contender.kind}{'_linear' if e.contender.tuned_on == 'linear' else ''}.toml"
            text = to_toml(e.result.params)
            write_atomic(out / "tuned" / name, lambda tmp, text=text: tmp.write_text(text, encoding="utf-8"))
    seed_text = f"seed {seed}" if seeds == 1 else f"seeds {seed} to {seed + seeds - 1}"
    scatter = ", ".join(f"`{s.path}` × {s.low:g}-{s.high:g}" for s in PLANT_SCATTER)
    horizons = ", ".join(f"{c.experiment} {c.horizon_s:g} s" for c in results.values())
    lines = [
        "# Controllers for the nonlinear plant",
        "",
        f"Parameters: {source}. Every controller is tuned by `edmsim tune` from {seeds} independent "
        f"seed{'s' if seeds > 1 else ''} ({seed_text}), with the same objective "
        "(ITAE + 0.5 × settling time, each relative to its start) and budget "
        f"({generations} generation{'s' if generations > 1 else ''} of {population} candidates per tuned parameter), "
        "on the usual run of each loop, "
        "with the constraints no short circuit, no limit cycle, at most 1 µm of swing over the last quarter, no "
        "command beyond the amplifier's input range. The linear-tuned PID is tuned on the linear model, as in the "
        f"paper. Each tuning is validated on the long horizon ({horizons}): its tuned set is the best of its feasible "
        "candidates that still meets the constraints there (none: its start, not feasible).",
        "",
        "Then every tuned set runs on the **nonlinear** plant only, over the long horizon, with rows "
        f"{OUTPUT_INTERVAL_S * 1e3:g} ms apart: the nominal plant and {plants} perturbed plants ({scatter}; uniform, "
        f"drawn from seed {seed}, the same for every controller). A run's cost is ITAE + 0.5 × settling time, each "
        "relative to the base parameter set on the linear model over the same horizon; a run that breaks a constraint "
        f"costs {PENALTY * sum(OBJECTIVE.values()):g} (shown as inf.). A controller is *admissible* if every seed's "
        "set is feasible on the nominal plant. The *robust score* is the mean over the perturbed plants of its "
        "per-plant cost (the mean over the seeds); the winner is the admissible controller with the lowest. The "
        "others are tested against it with the Wilcoxon signed-rank test of the per-plant costs, Holm-corrected.",
        "",
    ]
    for experiment, comparison in results.items():
        heading = EXPERIMENTS[experiment].title()
        lines += [f"## {heading}", "", *_verdict(comparison), "", *_ranking_table(comparison), "",
                  "Every seed:", "", *_seed_table(comparison), "",
                  f"The representative runs (each controller's seed of lowest nominal cost) on the nominal plant, "
                  f"{comparison.horizon_s:g} s:", "", *_metrics_table(comparison), "",
                  f"![{experiment}](compare_{experiment}.png)", "", "Tuned values of the representative sets:", ""]
        lines += [f"* {e.label} (seed {e.representative.seed}): "
                  + ", ".join(f"`{k.split('.')[1]}` = {v:.4g}" for k, v in e.representative.values.items())
                  for e in comparison.entries]
        lines.append("")
    text = "\n".join(lines)
    write_atomic(out / "compare.md", lambda tmp: tmp.write_text(text, encoding="utf-8"))
    write_json(out / "compare.json", {
        "settings": {
            "generations": generations, "population": population, "seeds": list(range(seed, seed + seeds)),
            "plants": plants, "plant_seed": seed, "output_interval_s": OUTPUT_INTERVAL_S,
            "validation_candidates": VALIDATION_CANDIDATES, "max_tail_swing_m": MAX_TAIL_SWING_M,
            "objective": OBJECTIVE, "infeasible_cost": PENALTY * sum(OBJECTIVE.values()), "alpha": ALPHA,
            "test": "two-sided Wilcoxon signed-rank of the per-plant costs against the winner, Holm-corrected",
            "scatter": {s.path: [s.low, s.high] for s in PLANT_SCATTER},
        },
        **{experiment: _json(comparison) for experiment, comparison in results.items()},
    })
    return results
