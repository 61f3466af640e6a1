"""Tune any controller's parameters on the nonlinear plant: ``edmsim tune SPEC.toml``.

The optimiser is SciPy's ``differential_evolution``: derivative-free and global (the cost
of a switched plant is not smooth in the gains: a gain that makes the shaft stick or the
electrode touch changes it by a step), already a core dependency, reproducible from one
seed, and it hands a whole generation to one vectorised call, which the batch kernel runs
in parallel over the cores (or a Dask cluster runs in chunks). The start point is put in
the first generation, so the result is never worse than the start.

Cost of a candidate: a weighted sum of metrics, each divided by its value at the start
point (so that the start costs the sum of the weights), for example ``itae = 1``,
``settling_time = 0.5``. A candidate is infeasible, and costs a fixed penalty above any
feasible one, if a run fails, touches the workpiece (a short circuit), ends in a limit
cycle, still swings over the last quarter of the run by more than ``max_tail_swing_m``
(default 1 µm, a twentieth of the 21 µm reference gap: the limit-cycle flag needs at least
four sustained turning points of 2 % of the experiment's scale, and a slower hunt has fewer
in the last quarter), or commands more than the amplifier's input range (its rail
``saturation.voltage_limit_v`` plus the dead band; this binds on the linear model, which has
neither, so its limit is the rail; on the nonlinear plant the controller's own limit keeps
every command within it).
Robust tuning evaluates each candidate on ``robust_samples`` plants whose parameters in
``[spread]`` are scattered uniformly by the given relative amount (the same plants for
every candidate), and takes the mean or the worst cost.

Validation on a longer horizon (``validation_duration_s``): a run of 0.5 s can look settled
while the loop still hunts later (in the EDM loop the eroding workpiece opens the gap of a
stuck electrode by about 1.7 µm/s until the controller breaks the stiction, a stick-slip
sawtooth with a period of about a second). After the optimisation, the
``validation_candidates`` best distinct feasible candidates (by cost) run again over
``validation_duration_s`` on the same plants, and the tuned set is the best of them that
still meets every constraint there; if none does, the result is the start and not feasible.
Each candidate's verdict is in :attr:`TuneResult.validation` and ``tune.json``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from edmsim.components.amplifier import input_range_v
from edmsim.components.controllers import controller_label
from edmsim.config.blocks import SystemParams, block_fields
from edmsim.config.spec_tables import spec_base, spec_integer, spec_model_and_base, spec_number, spec_table
from edmsim.config.toml import read_toml, to_toml
from edmsim.errors import ParameterError
from edmsim.io.files import write_atomic, write_json
from edmsim.io.provenance import check_folder
from edmsim.simulation.batch import simulate_batch
from edmsim.simulation.experiments import experiment_spec, simulate
from edmsim.simulation.result import SimulationResult
from edmsim.studies.cluster import connect_scheduler
from edmsim.studies.search import Bound, evolve, generation_size, parameter_value, parse_bound
from edmsim.studies.sweep import MAX_CHUNK_SIZE, check_run_count

__all__ = ["OBJECTIVES", "PENALTY", "TuneSpec", "TuneResult", "violations", "parse_tune_spec",
           "load_tune_spec", "tune", "run_tune"]

OBJECTIVES: dict[str, tuple[str, float]] = {
    "itae": ("itae_{u}_s2", 1e-15),
    "iae": ("iae_{u}_s", 1e-12),
    "settling_time": ("settling_time_s", 1e-4),
    "overshoot": ("overshoot_pct", 0.1),
    "steady_state_error": ("steady_state_error_{u}", 1e-8),
}
"""Objective name -> (metric, floor of its normaliser: a start value of 0 is read as this)."""

PENALTY = 1e3
"""An infeasible candidate costs this times the sum of the objective's weights (above any feasible cost)."""


@dataclass(frozen=True, kw_only=True)
class TuneSpec:
    """What ``tune`` optimises, how long, and on which plants."""

    experiment: str = "edm"
    model: Literal["linear", "nonlinear"] = "nonlinear"
    base: SystemParams
    parameters: tuple[Bound, ...]
    objective: dict[str, float]
    generations: int = 20
    population: int = 8
    seed: int = 0
    robust_samples: int = 0
    robust: Literal["mean", "worst"] = "mean"
    spread: dict[str, float] = field(default_factory=dict)
    max_tail_swing_m: float = 1e-6
    validation_duration_s: float | None = None
    validation_candidates: int = 8

    def __post_init__(self) -> None:
        if self.validation_duration_s is not None:
            check_validation_duration(self.base, self.experiment, self.validation_duration_s)
        plants = max(self.robust_samples, 1)
        generation = generation_size(self.population, len(self.parameters)) * plants
        fix = "lower tune.generations, tune.population or tune.robust_samples, or tune fewer parameters"
        check_run_count(generation, "a generation of the tune", fix, limit=MAX_CHUNK_SIZE,
                        unit="runs built in memory at once")
        validation = self.validation_candidates * plants if self.validation_duration_s is not None else 0
        check_run_count((self.generations + 1) * generation + validation, "the tune", fix)
        try:
            start = self.candidate(self.start())
        except ParameterError as err:
            raise ParameterError(
                f"the start point (the base values, clipped into the [parameters] ranges) is refused: {err}"
            ) from None
        for k, plant in enumerate(self.plants()):
            try:
                start.with_values(plant)
            except ParameterError as err:
                raise ParameterError(
                    f"[spread] puts plant {k + 1} of {self.robust_samples} outside the parameter rules at the start "
                    f"point (narrow it): {err}"
                ) from None

    def start(self) -> np.ndarray:
        """The start point in search coordinates: the base values, clipped into the ranges."""
        values = [parameter_value(self.base, b.path) for b in self.parameters]
        return np.array([b.to_search(min(max(v, b.low), b.high)) for b, v in zip(self.parameters, values, strict=True)])

    def candidate(self, x: Sequence[float] | np.ndarray) -> SystemParams:
        """The parameter set of search point ``x``."""
        return self.base.with_values({b.path: b.from_search(v) for b, v in zip(self.parameters, x, strict=True)})

    def plants(self) -> list[dict[str, float]]:
        """The robust plant scatter: one dict of changed plant values per sample (none: [{}])."""
        if not self.robust_samples:
            return [{}]
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(1,)))
        base = {path: parameter_value(self.base, path) for path in self.spread}
        return [
            {path: base[path] * (1.0 + rel * rng.uniform(-1.0, 1.0)) for path, rel in self.spread.items()}
            for _ in range(self.robust_samples)
        ]


def duration_path(experiment: str) -> str:
    """The parameter that sets the run length of the closed loop ``experiment``."""
    return f"experiment.{experiment}_duration_s"


def check_validation_duration(base: SystemParams, experiment: str, duration_s: float) -> None:
    """Refuse a validation horizon that is not longer than the tuning run, or not a whole
    multiple of the output interval (1 to 10 million rows)."""
    run_s = experiment_spec(experiment).duration_s(base)
    interval = base.solver.output_interval_s
    rows = duration_s / interval
    if not (math.isfinite(rows) and duration_s > run_s and abs(rows - round(rows)) <= 1e-6 * rows and rows <= 1e7):
        raise ParameterError(
            f"tune.validation_duration_s = {duration_s!r:.80} is not allowed: it must be longer than "
            f"{duration_path(experiment)} = {run_s!r} and a whole multiple of solver.output_interval_s = {interval!r} "
            "(at most 10 million rows)."
        )


def violations(
    row: pd.Series[Any] | Mapping[str, Any], *, max_tail_swing_m: float, voltage_limit_v: float
) -> list[str]:
    """The constraints a run (a batch row) breaks, each as a phrase; none: it is feasible.

    It must succeed, never touch the workpiece, end without a limit cycle, swing over the
    last quarter by at most ``max_tail_swing_m`` and command at most ``voltage_limit_v``.
    """
    if row["status"] != "success":
        return [f"the run failed ({row['status']})"]
    found = []
    if row["short_circuit_time_s"] > 0.0:
        found.append(f"a {row['short_circuit_time_s'] * 1e3:.3g} ms short circuit")
    if bool(row["limit_cycle"]):
        found.append(f"a limit cycle of {row['limit_cycle_peak_to_peak_m'] * 1e6:.3g} µm with a "
                     f"{row['limit_cycle_period_s'] * 1e3:.3g} ms period")
    if row["tail_peak_to_peak_m"] > max_tail_swing_m:
        found.append(f"an end swing of {row['tail_peak_to_peak_m'] * 1e6:.3g} µm "
                     f"(limit {max_tail_swing_m * 1e6:.3g} µm)")
    if row["peak_voltage_cmd_v"] > voltage_limit_v * (1.0 + 1e-12):
        found.append(f"a {row['peak_voltage_cmd_v']:.3g} V command beyond the {voltage_limit_v:.3g} V input range")
    return found


@dataclass(frozen=True)
class TuneResult:
    """The tuned parameters, their cost against the start's, and every evaluation.
    ``feasible``: whether they meet the constraints, on the validation horizon too (if no
    candidate did, ``best`` is the start). ``validation``: the candidates run again on the
    validation horizon, best first (``history_row``, cost, values, ``validated``,
    ``violations``, the worst end swing and short circuit over the plants, ``limit_cycle``,
    ``chosen``); ``None`` without a validation horizon."""

    spec: TuneSpec
    best: SystemParams
    best_values: dict[str, float]
    best_cost: float
    start_cost: float
    history: pd.DataFrame
    feasible: bool
    validation: pd.DataFrame | None = None


def _metric(spec: TuneSpec, name: str) -> str:
    return OBJECTIVES[name][0].format(u=experiment_spec(spec.experiment).tracked_unit)


class _Evaluator:
    """Cost of many candidates at once, through the batch kernel (or Dask)."""

    def __init__(self, spec: TuneSpec, run: Callable[[list[SystemParams]], pd.DataFrame]) -> None:
        self.spec, self.run, self.plants = spec, run, spec.plants()
        self.voltage_limit_v = input_range_v(spec.base.model(spec.model))
        self.rows: list[dict[str, Any]] = []
        self.generation = 0
        start_metrics = self._metrics(spec.start()[None, :])
        self.norm = {
            name: max(abs(float(start_metrics[_metric(spec, name)].mean())), OBJECTIVES[name][1])
            for name in spec.objective
        }

    def violations(self, row: pd.Series[Any] | Mapping[str, Any]) -> list[str]:
        """The constraints of the spec that a run breaks (:func:`violations`)."""
        return violations(row, max_tail_swing_m=self.spec.max_tail_swing_m, voltage_limit_v=self.voltage_limit_v)

    def _metrics(self, x: np.ndarray) -> pd.DataFrame:
        return run_allowed([(self.spec.candidate, xi, plant) for xi in x for plant in self.plants], self.run)

    def __call__(self, x_columns: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x_columns).T)  # differential_evolution gives (n_params, n_candidates)
        table = self._metrics(x)
        n_plants = len(self.plants)
        costs = np.empty(len(x))
        for k, xi in enumerate(x):
            rows = table.iloc[k * n_plants : (k + 1) * n_plants]
            per_plant, feasible = [], True
            for _, row in rows.iterrows():
                ok = not self.violations(row)
                feasible = feasible and ok
                per_plant.append(sum(w * abs(float(row[_metric(self.spec, n)])) / self.norm[n]
                                     for n, w in self.spec.objective.items()) if ok else math.nan)
            robust_cost = float(np.max(per_plant)) if self.spec.robust == "worst" else float(np.mean(per_plant))
            cost = robust_cost if feasible else PENALTY * sum(self.spec.objective.values())
            if not math.isfinite(cost):
                cost, feasible = PENALTY * sum(self.spec.objective.values()), False
            costs[k] = cost
            self.rows.append({
                "generation": self.generation, "cost": cost, "feasible": feasible,
                **{b.path: b.from_search(v) for b, v in zip(self.spec.parameters, xi, strict=True)},
                **{f"mean_{c}": float(rows[c].mean()) if c in rows else math.nan
                   for c in (_metric(self.spec, n) for n in self.spec.objective)},
            })
        self.generation += 1
        return costs


def run_allowed(
    variants: Sequence[tuple[Callable[[np.ndarray], SystemParams], np.ndarray, dict[str, float]]],
    run: Callable[[list[SystemParams]], pd.DataFrame],
) -> pd.DataFrame:
    """One row per variant ``(candidate, x, plant)``: the run of ``candidate(x)`` changed by
    ``plant``, all in one call of ``run``; a variant the parameter rules refuse (a breakaway
    below the Coulomb torque ...) is not run: its row has the status ``refused (why)``."""
    allowed: dict[int, SystemParams] = {}
    refused: dict[int, str] = {}
    for k, (candidate, x, plant) in enumerate(variants):
        try:
            allowed[k] = candidate(x).with_values(plant)
        except ParameterError as err:
            refused[k] = f"refused ({err})"
    if not refused:
        return run(list(allowed.values()))
    table = run(list(allowed.values())) if allowed else pd.DataFrame({"status": pd.Series(dtype=object)})
    table = table.set_axis(list(allowed)).reindex(range(len(variants)))
    table["status"] = table["status"].astype(object)
    table.loc[list(refused), "status"] = list(refused.values())
    return table


def _local_runner(spec: TuneSpec) -> Callable[[list[SystemParams]], pd.DataFrame]:
    return lambda variants: simulate_batch(variants, spec.experiment, spec.model)


def _dask_runner(spec: TuneSpec, client: Any) -> Callable[[list[SystemParams]], pd.DataFrame]:
    workers = max(1, len(client.scheduler_info().get("workers", {})))

    def run(variants: list[SystemParams]) -> pd.DataFrame:
        size = math.ceil(len(variants) / workers)
        chunks = [variants[i : i + size] for i in range(0, len(variants), size)]
        futures = client.map(simulate_batch, chunks, experiment=spec.experiment, model=spec.model, pure=False)
        return pd.concat(client.gather(futures), ignore_index=True)

    return run


def tune(spec: TuneSpec, *, scheduler: str | None = None, progress: bool = False) -> TuneResult:
    """Run the optimisation of ``spec`` (here, or on the Dask ``scheduler``), then, with a
    ``validation_duration_s``, the validation of its best candidates on that horizon."""
    client = None if scheduler is None else connect_scheduler(scheduler)
    try:
        evaluate = _Evaluator(spec, _local_runner(spec) if client is None else _dask_runner(spec, client))
        start = spec.start()
        start_cost = float(evaluate(start[:, None])[0])
        evolve(evaluate, spec.parameters, start, generations=spec.generations, population=spec.population,
               seed=spec.seed, progress="tune" if progress else None)
        history = pd.DataFrame(evaluate.rows)
        ranked = history.sort_values("cost", kind="stable")  # the start (row 0) first among equals
        validation = None
        if spec.validation_duration_s is None:
            chosen = ranked.index[0]
        else:
            validation = _validate(spec, evaluate, ranked)
            passed = validation.loc[validation["validated"].astype(bool), "history_row"]
            chosen = passed.iloc[0] if len(passed) else history.index[0]  # none passed: the start, not feasible
            validation["chosen"] = (validation["history_row"] == chosen) & (len(passed) > 0)
    finally:
        if client is not None:
            client.close()
    row = history.loc[chosen]
    best_values = {b.path: float(row[b.path]) for b in spec.parameters}
    feasible = bool(row["feasible"]) and (validation is None or bool(validation["chosen"].any()))
    return TuneResult(spec, spec.base.with_values(best_values), best_values, float(row["cost"]), start_cost, history,
                      feasible=feasible, validation=validation)


def _validate(spec: TuneSpec, evaluate: _Evaluator, ranked: pd.DataFrame) -> pd.DataFrame:
    """Run the ``validation_candidates`` best distinct feasible candidates of the history
    over ``validation_duration_s`` on the spec's plants: one row per candidate, best first."""
    paths = [b.path for b in spec.parameters]
    picked = ranked[ranked["feasible"]].drop_duplicates(subset=paths).head(spec.validation_candidates)
    columns = ["history_row", "generation", "cost", *paths, "validated", "violations", "tail_peak_to_peak_m",
               "short_circuit_time_s", "limit_cycle"]
    if picked.empty:
        return pd.DataFrame(columns=columns)
    longer = {duration_path(spec.experiment): spec.validation_duration_s}
    variants = [spec.base.with_values({**{p: float(row[p]) for p in paths}, **longer}).with_values(plant)
                for _, row in picked.iterrows() for plant in evaluate.plants]
    table = evaluate.run(variants)
    n_plants = len(evaluate.plants)
    records = []
    for k, (index, row) in enumerate(picked.iterrows()):
        runs = table.iloc[k * n_plants : (k + 1) * n_plants]
        broken = [evaluate.violations(run) for _, run in runs.iterrows()]
        ok = [run for run in runs.to_dict("records") if run["status"] == "success"]
        records.append({
            "history_row": index, "generation": row["generation"], "cost": row["cost"],
            **{p: float(row[p]) for p in paths},
            "validated": not any(broken), "violations": "; ".join(next((b for b in broken if b), [])),
            "tail_peak_to_peak_m": max((float(r["tail_peak_to_peak_m"]) for r in ok), default=math.nan),
            "short_circuit_time_s": max((float(r["short_circuit_time_s"]) for r in ok), default=math.nan),
            "limit_cycle": any(bool(r["limit_cycle"]) for r in ok),
        })
    return pd.DataFrame(records, columns=columns)


# --- the spec file ------------------------------------------------------------------------------------
def parse_tune_spec(doc: dict[str, Any], source: str = "tune spec", root: Path | str = ".") -> TuneSpec:
    """A :class:`TuneSpec` from a parsed TOML document: ``[tune]``, ``[objective]``,
    ``[parameters]``, optional ``[base]`` and ``[spread]``; every error is one sentence."""
    try:
        unknown = set(doc) - {"tune", "objective", "parameters", "base", "spread"}
        if unknown:
            raise ParameterError(
                f"unknown table {sorted(unknown)[0]!r:.80}; allowed: tune, objective, parameters, base, spread."
            )
        t = spec_table(doc, "tune", ("experiment", "model", "preset", "config", "controller", "generations",
                                     "population", "seed", "robust_samples", "robust", "max_tail_swing_m",
                                     "validation_duration_s", "validation_candidates"))
        experiment = t.get("experiment", "edm")
        if experiment not in ("servo", "edm"):
            raise ParameterError(
                f"tune.experiment = {experiment!r:.80} is not allowed: choose 'servo' or 'edm' (a closed loop)."
            )
        model, base = spec_model_and_base("tune", t, root)
        if "controller" in t:
            base = base.with_values({"controller.kind": t["controller"]})
        base = spec_base(base, doc)
        parameters = tuple(parse_bound(path, entry, base) for path, entry in spec_table(doc, "parameters").items())
        if not parameters:
            raise ParameterError(
                "[parameters] is empty: name at least one parameter to tune, "
                'e.g. "controller.kp_v_per_m" = { low = 5e4, high = 1e6, scale = "log" }.'
            )
        objective = spec_table(doc, "objective") if "objective" in doc else {"itae": 1.0}
        if not objective:
            raise ParameterError(
                f"[objective] is empty: give at least one weight > 0 of {', '.join(OBJECTIVES)}, e.g. itae = 1."
            )
        for name, weight in objective.items():
            if name not in OBJECTIVES:
                raise ParameterError(f"objective.{name} is unknown: choose from {', '.join(OBJECTIVES)}.")
            spec_number(f"objective.{name}", weight, positive=True)
        spread = {}
        for path, rel in spec_table(doc, "spread").items():
            section, _, key = path.partition(".")
            plant = section in ("motor", "friction", "dead_zone", "backlash", "drivetrain")
            if not plant or key not in block_fields(section):
                raise ParameterError(
                    f"spread.{path} is not allowed: "
                    "scatter a plant parameter (motor, friction, dead_zone, backlash, drivetrain)."
                )
            spread[path] = spec_number(f"spread.{path}", rel, positive=True)
            if spread[path] >= 1.0:
                raise ParameterError(f"spread.{path} = {rel!r:.80} is not allowed: a relative spread must be < 1.")
        robust = t.get("robust", "mean")
        if robust not in ("mean", "worst"):
            raise ParameterError(f"tune.robust = {robust!r:.80} is not allowed: choose 'mean' or 'worst'.")
        samples = spec_integer("tune.robust_samples", t.get("robust_samples", 8 if spread else 0), 0, 1000)
        if spread and not samples:
            raise ParameterError("tune.robust_samples = 0 is not allowed with a [spread]: give at least 1 sample.")
        validation = t.get("validation_duration_s")
        if validation is not None:
            validation = spec_number("tune.validation_duration_s", validation, positive=True)
        elif "validation_candidates" in t:
            raise ParameterError(
                "tune.validation_candidates needs tune.validation_duration_s: the horizon they are validated on."
            )
        return TuneSpec(
            experiment=experiment, model=model, base=base, parameters=parameters,
            objective={k: float(v) for k, v in objective.items()},
            generations=spec_integer("tune.generations", t.get("generations", 20), 1, 10_000),
            population=spec_integer("tune.population", t.get("population", 8), 2, 1000),
            seed=spec_integer("tune.seed", t.get("seed", 0), 0, 2**63 - 1),
            robust_samples=samples, robust=robust, spread=spread,
            max_tail_swing_m=spec_number("tune.max_tail_swing_m", t.get("max_tail_swing_m", 1e-6), positive=True),
            validation_duration_s=validation,
            validation_candidates=spec_integer("tune.validation_candidates", t.get("validation_candidates", 8),
                                               1, 1000),
        )
    except ParameterError as err:
        raise ParameterError(f"{source}: {err}") from None


def load_tune_spec(path: str | Path) -> TuneSpec:
    """Read a tune spec file (``config`` paths are relative to it)."""
    path = Path(path)
    return parse_tune_spec(read_toml(path)[1], str(path), path.parent)


# --- outputs ------------------------------------------------------------------------------------------
def run_tune(
    spec_path: str | Path, out_dir: str | Path, *, scheduler: str | None = None, progress: bool = True
) -> TuneResult:
    """``edmsim tune``: optimise, then write ``best.toml``, ``history.parquet``,
    ``convergence.png``, ``before_after.png`` and ``tune.json`` into ``out_dir`` (refused if
    it holds results of other parameters, :func:`~edmsim.io.provenance.check_folder`)."""
    from edmsim.reporting.plotting import save_figure

    spec = load_tune_spec(spec_path)
    out = Path(out_dir)
    check_folder(out, spec.base)  # before the run: a folder of other parameters' results is refused
    result = tune(spec, scheduler=scheduler, progress=progress)
    write_atomic(out / "best.toml", lambda tmp: tmp.write_text(to_toml(result.best), encoding="utf-8"))
    write_atomic(out / "history.parquet", lambda tmp: result.history.to_parquet(tmp, index=False))
    save_figure(plot_convergence(result), out / "convergence.png")
    before = simulate(spec.base, spec.experiment, spec.model)
    after = simulate(result.best, spec.experiment, spec.model)
    save_figure(plot_before_after(before, after), out / "before_after.png")
    write_json(out / "tune.json", {
        "experiment": spec.experiment, "model": spec.model, "controller": spec.base.controller.kind,
        "seed": spec.seed, "generations": spec.generations, "population": spec.population,
        "objective": spec.objective, "robust_samples": spec.robust_samples, "robust": spec.robust,
        "spread": spec.spread, "max_tail_swing_m": spec.max_tail_swing_m,
        "start_cost": result.start_cost, "best_cost": result.best_cost,
        "start_values": {b.path: b.from_search(v) for b, v in zip(spec.parameters, spec.start(), strict=True)},
        "best_values": result.best_values, "evaluations": len(result.history), "feasible": result.feasible,
        "metrics_before": before.metrics, "metrics_after": after.metrics,
        "validation_duration_s": spec.validation_duration_s, "validation_candidates": spec.validation_candidates,
        "validation": None if result.validation is None else result.validation.to_dict("records"),
    })
    return result


def plot_convergence(result: TuneResult) -> Any:
    """Best cost so far and each generation's best, against the generation."""
    from edmsim.reporting.plotting import _pyplot

    plt = _pyplot()
    _, ax = plt.subplots(figsize=(7.0, 4.2), layout="constrained")
    feasible = result.history[result.history["feasible"]]
    per_generation = feasible.groupby("generation")["cost"].min()
    if per_generation.empty:
        ax.text(0.5, 0.5, "no candidate met the constraints", transform=ax.transAxes, ha="center")
    ax.plot(per_generation.index, per_generation.values, "o", ms=3, color="0.6", label="generation best")
    ax.plot(per_generation.index, per_generation.cummin().values, lw=1.8, label="best so far")
    ax.axhline(result.start_cost, color="0.4", ls=":", lw=0.9, label="start")
    ax.set_xlabel("generation (0: the start point)")
    ax.set_ylabel("cost (start = sum of the weights)")
    spec = result.spec
    title = f"edmsim tune: {spec.base.controller.kind} on the {spec.model} {spec.experiment} loop"
    if spec.robust_samples:
        title += f"\n(robust {spec.robust} over {spec.robust_samples} plants)"
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return ax


def plot_before_after(before: SimulationResult, after: SimulationResult) -> Any:
    """The tracked signal with the start and the tuned parameters."""
    from edmsim.reporting.plotting import plot_signal

    spec = before.experiment
    ax = plot_signal([before, after], spec.tracked, reference=spec.reference(before.params), labels=["start", "tuned"])
    label = controller_label(before.params.controller.kind)
    ax.set_title(f"{spec.title(before.params)}\n{label} before and after tuning ({before.model} plant)")
    return ax
