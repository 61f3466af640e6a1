"""The comparison's report: ``compare.md`` (the verdict, written from the runs, and the
ranking, seed and metrics tables), ``compare.json`` (every number), a figure per loop and the
representative tuned sets; :func:`run_compare` runs :func:`~edmsim.studies.compare.study.compare_controllers`
on each loop and writes them."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from edmsim.config.blocks import SystemParams
from edmsim.io.files import write_atomic, write_json
from edmsim.io.provenance import check_folder
from edmsim.reporting.markdown import markdown_table
from edmsim.simulation.experiments import EXPERIMENTS
from edmsim.studies.compare.study import (
    ALPHA,
    CONTENDERS,
    MAX_TAIL_SWING_M,
    OBJECTIVE,
    OUTPUT_INTERVAL_S,
    VALIDATION_CANDIDATES,
    Entry,
    Ranking,
    compare_controllers,
)
from edmsim.studies.plants import PLANT_SCATTER
from edmsim.studies.tune import PENALTY

__all__ = ["run_compare"]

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


def _costs_shown(runs: pd.DataFrame) -> np.ndarray:
    """The runs' costs with an infeasible run's as infinity (for min / median / max)."""
    return np.where(runs["feasible"], runs["cost"], math.inf)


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
