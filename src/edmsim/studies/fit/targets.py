"""Target mode of ``edmsim fit``: parameters that make target metrics and inequalities hold.

SciPy's ``differential_evolution`` with every generation run through the batch kernel
(``tune``'s :func:`~edmsim.studies.tune.evolve`); the cost is the sum over targets of
``weight * (violation**2 + 0.01 * nearness**2)``, both in decades (``log10`` of the value
over its violated bound or over ``near``), so that the bounds come first and ``near`` only
ranks candidates that meet them. Every candidate is kept: the feasibility table says how
often each target, and each pair of targets, held; the sensitivity table gives the Spearman
rank correlation of each target with each parameter over all candidates. ``max_evaluations``
counts candidates: the search stops before a generation that would exceed it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from edmsim.config.blocks import SystemParams
from edmsim.errors import ParameterError
from edmsim.reporting.markdown import markdown_table
from edmsim.simulation.batch import simulate_batch
from edmsim.simulation.experiments import Model
from edmsim.studies.fit.spec import NEAR_WEIGHT, FitSpec, Target
from edmsim.studies.search import evolve

__all__ = ["TargetFit", "fit_targets", "target_report"]


class _BudgetExhausted(Exception):
    """The next generation would exceed ``max_evaluations``."""


@dataclass(frozen=True)
class TargetFit:
    """The best candidate for the targets, and every candidate evaluated (``history``:
    parameter values, each target's value and whether it held, cost, generation)."""

    spec: FitSpec
    best: SystemParams
    best_values: dict[str, float]
    best_cost: float
    history: pd.DataFrame
    feasible: bool
    budget_exhausted: bool = False
    """Whether the search stopped early, before a generation that would exceed ``max_evaluations``."""

    def target_values(self, row: int | None = None) -> list[float]:
        """Each target's value for candidate ``row`` of the history (default: the best)."""
        k_row = int(np.argmin(self.history["cost"].to_numpy())) if row is None else row
        return [float(self.history[f"value_{k}"].to_numpy()[k_row]) for k in range(len(self.spec.targets))]

    def feasibility(self) -> pd.DataFrame:
        """Per target: how often it held over all candidates, whether it holds at the best,
        its value there, and with how many candidates it held together with each other target."""
        held = self.history[[f"holds_{k}" for k in range(len(self.spec.targets))]].to_numpy(dtype=bool)
        best = self.target_values()
        rows = []
        for k, t in enumerate(self.spec.targets):
            row: dict[str, Any] = {
                "target": t.claim,
                "held (% of candidates)": 100.0 * float(held[:, k].mean()),
                "value at best": best[k],
                "bounds": _bounds_text(t),
                "holds at best": t.holds(best[k]),
            }
            for j in range(len(self.spec.targets)):
                row[f"with {j + 1}"] = int(np.sum(held[:, k] & held[:, j]))
            rows.append(row)
        return pd.DataFrame(rows, index=pd.RangeIndex(1, len(rows) + 1, name="#"))

    def held(self) -> pd.DataFrame:
        """Per candidate (rows) and group (columns): whether every target of the group held."""
        groups: dict[str, list[str]] = {}
        for k, t in enumerate(self.spec.targets):
            for g in t.groups:
                groups.setdefault(g, []).append(f"holds_{k}")
        return pd.DataFrame({g: self.history[cols].all(axis=1) for g, cols in groups.items()})

    def admissible(self) -> np.ndarray:
        """Which candidates meet every ``constraint`` target."""
        cols = [f"holds_{k}" for k, t in enumerate(self.spec.targets) if t.constraint]
        return self.history[cols].all(axis=1).to_numpy(dtype=bool) if cols else np.ones(len(self.history), dtype=bool)

    def groups(self) -> pd.DataFrame:
        """Per group that is not a constraint: the share of candidates for which it held,
        the share among the admissible ones, and the groups it never held together with there."""
        held, ok = self.held(), self.admissible()
        names = [str(g) for g in held if not any(t.constraint for t in self.spec.targets if g in t.groups)]
        rows = []
        for g in names:
            never = [h for h in names if h != g and not (held[g].to_numpy()[ok] & held[h].to_numpy()[ok]).any()]
            rows.append(
                {
                    "group": g,
                    "held (% of candidates)": 100.0 * float(held[g].mean()),
                    "held (% of admissible)": 100.0 * float(held[g].to_numpy()[ok].mean()) if ok.any() else math.nan,
                    "never together with (admissible)": ", ".join(never) or "—",
                }
            )
        return pd.DataFrame(rows, index=pd.RangeIndex(1, len(rows) + 1, name="#"))

    def sensitivity(self) -> pd.DataFrame:
        """Spearman rank correlation of each target's value (rows) with each parameter
        (columns) over every candidate whose value is finite."""
        from scipy.stats import spearmanr

        rows = {}
        for k, t in enumerate(self.spec.targets):
            values = self.history[f"value_{k}"].to_numpy(dtype=float)
            ok = np.isfinite(values)
            row = {}
            for b in self.spec.parameters:
                x = self.history[b.path].to_numpy(dtype=float)[ok]
                row[b.path] = (
                    float(spearmanr(x, values[ok]).statistic) if ok.sum() > 2 and np.ptp(values[ok]) > 0 else math.nan
                )
            rows[t.claim] = row
        return pd.DataFrame.from_dict(rows, orient="index")


def _bounds_text(t: Target) -> str:
    parts = [
        f">= {t.low:.4g}" if t.low is not None else "",
        f"<= {t.high:.4g}" if t.high is not None else "",
        f"near {t.near:.4g}" if t.near is not None else "",
    ]
    return ", ".join(p for p in parts if p)


class _TargetEvaluator:
    """Cost of a generation: each needed (experiment, model) run through the batch kernel."""

    def __init__(self, spec: FitSpec) -> None:
        self.spec = spec
        self.runs = sorted({(e, m) for t in spec.targets for _, e, m, _ in t.terms})
        self.rows: list[dict[str, Any]] = []
        self.generation = 0

    def metrics(self, variants: list[SystemParams]) -> dict[tuple[str, Model], pd.DataFrame]:
        """Every needed run's metrics, one batch per (experiment, model)."""
        return {(experiment, model): simulate_batch(variants, experiment, model) for experiment, model in self.runs}

    def __call__(self, x_columns: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x_columns).T)  # differential_evolution gives (n_params, n_candidates)
        if len(self.rows) + len(x) > self.spec.max_evaluations:
            raise _BudgetExhausted
        variants, valid, problems = [], [], {}
        for i, xi in enumerate(x):
            try:
                variants.append(self.spec.candidate(xi))
                valid.append(i)
            except ParameterError as err:  # a combination the parameter rules refuse (breakaway below Coulomb ...)
                problems[i] = str(err)
        metrics = self.metrics(variants) if variants else {}
        row_of = {i: k for k, i in enumerate(valid)}
        costs = np.empty(len(x))
        for i, xi in enumerate(x):
            if i in problems:
                values = [math.nan] * len(self.spec.targets)
            else:
                values = [t.evaluate(metrics, row_of[i]) for t in self.spec.targets]
            costs[i] = sum(
                t.weight * (t.violation(v) ** 2 + NEAR_WEIGHT * t.nearness(v) ** 2)
                for t, v in zip(self.spec.targets, values, strict=True)
            )
            self.rows.append(
                {
                    "generation": self.generation,
                    "cost": costs[i],
                    "problem": problems.get(i, ""),
                    **{b.path: b.from_search(v) for b, v in zip(self.spec.parameters, xi, strict=True)},
                    **{f"value_{k}": v for k, v in enumerate(values)},
                    **{
                        f"holds_{k}": t.holds(v) for k, (t, v) in enumerate(zip(self.spec.targets, values, strict=True))
                    },
                }
            )
        self.generation += 1
        return costs


def fit_targets(spec: FitSpec, *, progress: bool = False) -> TargetFit:
    """Differential evolution of ``spec.parameters`` on ``spec.targets`` (see the module docstring)."""
    evaluate = _TargetEvaluator(spec)
    start = spec.start()
    exhausted = False
    try:
        evaluate(start[:, None])
        evolve(
            evaluate,
            spec.parameters,
            start,
            generations=spec.generations,
            population=spec.population,
            seed=spec.seed,
            progress="fit" if progress else None,
        )
    except _BudgetExhausted:
        exhausted = True
    history = pd.DataFrame(evaluate.rows)
    best = int(np.argmin(history["cost"].to_numpy()))
    best_values = spec.values([b.to_search(float(history[b.path].to_numpy()[best])) for b in spec.parameters])
    holds = history[[f"holds_{k}" for k in range(len(spec.targets))]].to_numpy(dtype=bool)
    return TargetFit(
        spec,
        spec.base.with_values(best_values),
        best_values,
        float(history["cost"].to_numpy()[best]),
        history,
        feasible=bool(holds.all(axis=1).any()),
        budget_exhausted=exhausted,
    )


def _markdown(frame: pd.DataFrame) -> str:
    def cell(v: Any) -> str:
        if isinstance(v, (bool, np.bool_)):
            return "yes" if v else "no"
        if isinstance(v, (float, np.floating)):
            return "—" if math.isnan(v) else f"{v:.3g}"
        return str(v)

    header = [str(frame.index.name or ""), *map(str, frame.columns)]
    rows = zip(frame.index, frame.to_numpy(), strict=True)
    return "\n".join(markdown_table(header, [[str(i), *(cell(v) for v in row)] for i, row in rows]))


def _group_section(fit: TargetFit) -> list[str]:
    """The groups table and how many groups held at once, if the spec groups or constrains."""
    if all(t.groups == (t.claim,) and not t.constraint for t in fit.spec.targets):
        return []
    ok = fit.admissible()
    names = list(fit.groups()["group"])
    counts = fit.held()[names].to_numpy()[ok].sum(axis=1)
    at_once = ", ".join(f"{k} by {int(np.sum(counts == k))}" for k in range(int(counts.max()) + 1)) if ok.any() else "—"
    return [
        "## Groups",
        "",
        f"{int(ok.sum())} of {len(ok)} candidates meet every constraint (admissible). A group holds when all its "
        "targets hold.",
        "",
        _markdown(fit.groups()),
        "",
        f"Groups held at once by the admissible candidates: {at_once}.",
        "",
    ]


def target_report(fit: TargetFit) -> str:
    """``fit.md``: the best candidate, then the feasibility and sensitivity tables."""
    spec, n = fit.spec, len(fit.history)
    all_held = fit.history[[f"holds_{k}" for k in range(len(spec.targets))]].to_numpy(dtype=bool)
    most = int(all_held.sum(axis=1).max())
    lines = [
        "# edmsim fit: targets",
        "",
        f"{n} candidates ({spec.generations} generations, population {spec.population} per parameter, "
        f"seed {spec.seed}) "
        f"over {len(spec.parameters)} parameter ranges"
        + (f"; stopped at the evaluation budget (fit.max_evaluations = {spec.max_evaluations})." if
           fit.budget_exhausted else "."),
        "",
        (
            f"{int(all_held.all(axis=1).sum())} candidates meet every target."
            if fit.feasible
            else f"No candidate meets every target; the most held together is {most} of {len(spec.targets)}."
        ),
        "",
        "## Best candidate",
        "",
        *[f"- `{p}` = {v:.6g}" for p, v in fit.best_values.items()],
        "",
        "## Feasibility",
        "",
        "Per target: the share of candidates for which it held, its value at the best candidate, and in the columns "
        '"with j" the number of candidates for which it held together with target j.',
        "",
        _markdown(fit.feasibility()),
        "",
        *_group_section(fit),
        "## Sensitivity",
        "",
        "Spearman rank correlation of each target's value with each parameter over all candidates (+1: rises with it).",
        "",
        _markdown(fit.sensitivity().rename_axis("target")),
    ]
    return "\n".join(lines) + "\n"


