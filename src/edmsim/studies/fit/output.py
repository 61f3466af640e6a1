"""What ``edmsim fit SPEC --out DIR`` writes and prints.

Traces: ``fitted.toml`` (the fitted parameter set, accepted by ``simulate --config``),
``fit.json`` (every figure of the fit), ``fit.md`` (the same for reading), ``fit.png``
(per signal the data with the fitted run, and the residuals in units of the noise) and,
when a parameter is not identifiable, ``suggested_command.csv`` and
``suggested_data.toml`` (an experiment to record next, :mod:`edmsim.studies.fit.design`).
Targets: ``fitted.toml`` (the best candidate), ``fit.json``, ``fit.md`` and
``history.parquet`` (every candidate).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from edmsim.config.toml import to_toml
from edmsim.io.files import write_atomic, write_json
from edmsim.io.provenance import check_folder
from edmsim.parameters.units import display
from edmsim.studies.fit.spec import load_fit_spec
from edmsim.studies.fit.targets import TargetFit, _markdown, fit_targets, target_report
from edmsim.studies.fit.traces import JACOBIAN_STEP, TraceFit, fit_traces

__all__ = ["plot_trace_fit", "trace_report", "summary", "run_fit"]

SUGGESTED_COMMAND = "suggested_command.csv"
SUGGESTED_DATA = "suggested_data.toml"


def plot_trace_fit(fit: TraceFit) -> Any:
    """Per fitted signal: the data (points) with the fitted model (line) in display units,
    and below it the residual (data minus model) divided by the signal's noise level."""
    from edmsim.reporting.plotting import _pyplot

    plt = _pyplot()
    panels = [(k, d, s) for k, d in enumerate(fit.spec.data) for s in d.signals]
    fig = plt.figure(layout="constrained", figsize=(7.5, 1.0 + 3.2 * len(panels)))
    grid = fig.add_gridspec(2 * len(panels), 1, height_ratios=[3.0, 1.2] * len(panels))
    first = None
    for i, (k, d, s) in enumerate(panels):
        ax = fig.add_subplot(grid[2 * i])
        below = fig.add_subplot(grid[2 * i + 1], sharex=ax)
        first = first or ax
        model = fit.predictions[k][s]
        time = display("time_s", d.time_s)
        shown = display(s, np.concatenate([d.signals[s], model]))
        t = d.time_s * time.scale
        ax.plot(t, d.signals[s] * shown.scale, ".", ms=2.5, color="0.45", label=f"data ({Path(d.source).name})")
        ax.plot(t, model * shown.scale, lw=1.5, color="C3", label=f"fit ({fit.spec.model} model)")
        ax.set_xlim(0.0, t[-1])
        ax.set_ylabel(shown.axis_label)
        ax.set_title(f"data[{k}] {d.experiment}: {shown.label}", fontsize="medium")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
        ax.tick_params(labelbottom=False)
        below.plot(t, (d.signals[s] - model) / fit.noise[k][s], ".", ms=2.0, color="C0")
        below.axhline(0.0, color="0.2", lw=0.8)
        below.set_ylabel("residual / sigma")
        below.set_xlabel(time.axis_label)
        below.grid(True, alpha=0.3)
    fig.suptitle(f"edmsim fit: χ²/dof = {fit.goodness.reduced_chi2:.4g}")
    return first


def _scale_and_unit(fit: TraceFit, path: str) -> tuple[float, str]:
    """Display scale and unit of a free parameter (a ``times`` factor: 1 and "× other")."""
    if path in fit.spec.times:
        return 1.0, f" × {fit.spec.times[path]}"
    shown = display(path)
    return shown.scale, f" {shown.unit}" if shown.unit else ""


def _value_text(fit: TraceFit, path: str, value: float) -> str:
    scale, unit = _scale_and_unit(fit, path)
    return f"{value * scale:.6g}{unit}"


def _interval_text(fit: TraceFit, path: str) -> str:
    """``[low, high] unit``, and which ends are open (there: the range's bound)."""
    interval = fit.intervals[path]
    if interval is None:
        return "not computed"
    scale, unit = _scale_and_unit(fit, path)
    closed = fit.interval_closed[path]
    note = {(True, True): "", (False, True): " (open below)", (True, False): " (open above)"}.get(
        closed, " (open at both ends)")
    return f"[{interval[0] * scale:.6g}, {interval[1] * scale:.6g}]{unit}{note}"


def _identifiable_text(fit: TraceFit, path: str) -> str:
    """``yes``, ``no``, or why it is not known: a parameter with no profile interval has no
    verdict (the evaluation budget ran out before its profile)."""
    if fit.intervals[path] is None:
        return "not known: no profile (budget)"
    return "yes" if fit.identifiable[path] else "no"


def _parameters_table(fit: TraceFit) -> pd.DataFrame:
    rows = []
    for path, value in fit.values.items():
        scale = 1.0 if path in fit.spec.times else display(path).scale
        rows.append({
            "parameter": path,
            "value": _value_text(fit, path, value),
            f"{fit.level:.0%} profile interval": _interval_text(fit, path),
            "linearised SE (its unit)": fit.standard_errors[path] * scale,
            "identifiable": _identifiable_text(fit, path),
            "at a bound": fit.at_bound[path],
            "Jacobian change at h/2": fit.step_disagreement[path],
        })
    return pd.DataFrame(rows, index=pd.RangeIndex(1, len(rows) + 1, name="#"))


def trace_report(fit: TraceFit) -> str:
    """``fit.md`` of a trace fit: goodness of fit and warnings, the estimates with their
    intervals, the global stage, the information each data set carries, and the suggestion."""
    g, spec = fit.goodness, fit.spec
    lines = [
        "# edmsim fit: traces",
        "",
        f"{len(spec.data)} data set(s), {len(spec.parameters)} free parameter(s), {fit.evaluations} model evaluations "
        f"of at most {spec.max_evaluations} (each simulates every data set once).",
        "",
        "## Goodness of fit",
        "",
        f"χ² = {g.chi2:.6g} on {g.dof} degrees of freedom. {g.note} AIC {g.aic:.6g}, BIC {g.bic:.6g}.",
        "",
        *([f"**Warning.** {w}" for w in fit.warnings] or ["No warnings."]),
        "",
        "## Estimates",
        "",
        f"Profile-likelihood intervals at {fit.level:.0%} (the ranges' bound where a side stays open); identifiable: "
        "closed inside the range and narrow (see edmsim.studies.fit.traces). The linearised standard errors come "
        "from the local curvature and are shown for comparison only.",
        "",
        _markdown(_parameters_table(fit)),
        "",
        "## Global stage",
        "",
        f"{spec.starts} Latin-hypercube starts evaluated; least squares refined {len(fit.starts)}. "
        f"{fit.starts_agreeing} of {len(fit.starts)} reached the best χ² within Δχ² = {fit.agreement_tolerance:.3g}"
        + (f"; the profiles found a lower χ² and restarted least squares {fit.profile_restarts} time(s)."
           if fit.profile_restarts else "."),
        "",
        _markdown(pd.DataFrame(
            [{"start": s.label, "χ²": s.chi2, "agrees": s.agrees, **{p: f"{v:.4g}" for p, v in s.end.items()}}
             for s in fit.starts],
            index=pd.RangeIndex(1, len(fit.starts) + 1, name="#"),
        )) if fit.starts else "",
        "",
        "## Information per data set",
        "",
        "Each data set's share of each parameter's Fisher information (JᵀJ of its weighted residuals), and in "
        "brackets the linearised standard error it alone would give.",
        "",
        _markdown(_information_table(fit)),
        "",
    ]
    if fit.suggestion is not None:
        lines += [
            "## Suggested experiment",
            "",
            fit.suggestion.description,
            "",
            f"`{SUGGESTED_COMMAND}` holds the command and `{SUGGESTED_DATA}` the `[[data]]` table to add:",
            "",
            "```toml",
            fit.suggestion.spec_snippet(SUGGESTED_COMMAND, "measured_command.csv").rstrip(),
            "```",
            "",
        ]
    return "\n".join(lines) + "\n"


def _information_table(fit: TraceFit) -> pd.DataFrame:
    rows = {}
    for k, (d, info) in enumerate(zip(fit.spec.data, fit.information, strict=True)):
        row = {}
        for path, cell in info.items():
            scale = 1.0 if path in fit.spec.times else display(path).scale
            se = cell["standard_error_alone"] * scale
            row[path] = f"{cell['share']:.0%} ({se:.3g})" if math.isfinite(se) else f"{cell['share']:.0%} (unseen)"
        rows[f"data[{k}] {d.experiment}"] = row
    return pd.DataFrame.from_dict(rows, orient="index").rename_axis("data set")


def _trace_document(fit: TraceFit) -> dict[str, Any]:
    spec, g = fit.spec, fit.goodness
    names = list(fit.values)
    return {
        "data": [
            {"file": d.source, "experiment": d.experiment, "signals": list(d.signals), "samples": int(d.time_s.size),
             "set": d.changes, "noise": fit.noise[k], "noise_given": {s: d.sigma[s] is not None for s in d.signals}}
            for k, d in enumerate(spec.data)
        ],
        "interval_level": fit.level,
        "parameters": {
            p: {
                "value": fit.values[p],
                "times": spec.times.get(p),
                "interval": _listed(fit.intervals[p]),
                "interval_closed": list(fit.interval_closed[p]),
                "interval_level": fit.level,
                "identifiable": fit.identifiable[p] if fit.intervals[p] is not None else None,  # null: no profile
                "at_bound": fit.at_bound[p],
                "standard_error_linearised": fit.standard_errors[p],
                "jacobian_step_disagreement": fit.step_disagreement[p],
            }
            for p in names
        },
        "goodness": {
            "chi2": g.chi2, "dof": g.dof, "reduced_chi2": g.reduced_chi2, "sigma_known": fit.sigma_known,
            "expected_reduced_chi2": list(g.expected) if g.expected is not None else None,
            "noise_scale": g.noise_scale, "aic": g.aic, "bic": g.bic, "chi2_per_sample": g.per_signal,
            "note": g.note,
        },
        "warning": g.warning,
        "warnings": fit.warnings,
        "starts": {
            "evaluated": spec.starts,
            "refined": [
                {"label": s.label, "begin": s.begin, "end": s.end, "chi2": s.chi2, "agrees": s.agrees}
                for s in fit.starts
            ],
            "agreeing": fit.starts_agreeing,
            "tolerance_chi2": fit.agreement_tolerance,
            "profile_restarts": fit.profile_restarts,
        },
        "jacobian": {
            "step": JACOBIAN_STEP, "check_step": JACOBIAN_STEP / 2.0, "coordinates": "unit cube of the ranges",
        },
        "correlation": {"names": names, "matrix": fit.correlation.tolist()},
        "singular_values": fit.singular_values.tolist(),
        "information": [
            {"file": d.source, "experiment": d.experiment, "parameters": info}
            for d, info in zip(spec.data, fit.information, strict=True)
        ],
        "evaluations": fit.evaluations,
        "max_evaluations": spec.max_evaluations,
        "budget_exhausted": fit.budget_exhausted,
        "suggestion": None if fit.suggestion is None else {
            "parameters": list(fit.suggestion.parameters),
            "description": fit.suggestion.description,
            "command_file": SUGGESTED_COMMAND,
            "spec_file": SUGGESTED_DATA,
            "signals": list(fit.suggestion.signals),
            "sigma_assumed": fit.suggestion.sigma,
            "standard_errors_now": fit.suggestion.standard_errors_now,
            "standard_errors_with": fit.suggestion.standard_errors_with,
        },
    }


def _listed(pair: tuple[float, float] | None) -> list[float] | None:
    return None if pair is None else [pair[0], pair[1]]


def run_fit(spec_path: str | Path, out_dir: str | Path, *, progress: bool = True) -> TraceFit | TargetFit:
    """``edmsim fit``: estimate, then write the files of the module docstring into ``out_dir``
    (refused if it holds results of other parameters, :func:`~edmsim.io.provenance.check_folder`)."""
    from edmsim.reporting.plotting import save_figure

    spec = load_fit_spec(spec_path)
    out = Path(out_dir)
    check_folder(out, spec.base)  # before the fit: a folder of other parameters' results is refused
    doc: dict[str, Any] = {
        "mode": spec.mode,
        "model": spec.model,
        "fixed": spec.fixed,
        "ranges": {b.path: {"low": b.low, "high": b.high, "log": b.log} for b in spec.parameters},
    }
    result: TraceFit | TargetFit
    if spec.mode == "traces":
        result = fit_traces(spec)
        doc |= _trace_document(result)
        text = trace_report(result)
        save_figure(plot_trace_fit(result), out / "fit.png")
        suggestion = result.suggestion
        if suggestion is not None:
            table = pd.DataFrame({"time_s": suggestion.time_s, "voltage_cmd_v": suggestion.command_v})
            write_atomic(out / SUGGESTED_COMMAND, lambda tmp: table.to_csv(tmp, index=False))
            snippet = suggestion.spec_snippet(SUGGESTED_COMMAND, "measured_command.csv")
            write_atomic(out / SUGGESTED_DATA, lambda tmp: tmp.write_text(snippet, encoding="utf-8"))
    else:
        result = fit_targets(spec, progress=progress)
        write_atomic(out / "history.parquet", lambda tmp: result.history.to_parquet(tmp, index=False))
        text = target_report(result)
        best = result.target_values()
        doc |= {
            "generations": spec.generations,
            "population": spec.population,
            "seed": spec.seed,
            "evaluations": len(result.history),
            "max_evaluations": spec.max_evaluations,
            "budget_exhausted": result.budget_exhausted,
            "feasible": result.feasible,
            "best_values": result.best_values,
            "best_cost": result.best_cost,
            "targets": [
                {
                    "claim": t.claim,
                    "value": t.value,
                    "low": t.low,
                    "high": t.high,
                    "near": t.near,
                    "value_at_best": best[k],
                    "holds_at_best": t.holds(best[k]),
                }
                for k, t in enumerate(spec.targets)
            ],
        }
    write_atomic(out / "fit.md", lambda tmp: tmp.write_text(text, encoding="utf-8"))
    write_atomic(out / "fitted.toml", lambda tmp: tmp.write_text(to_toml(result.best), encoding="utf-8"))
    write_json(out / "fit.json", doc)
    return result


def summary(result: TraceFit | TargetFit, out: Path) -> str:
    """What the CLI prints after a fit: the estimates and every warning."""
    if isinstance(result, TargetFit):
        lines = [f"{len(result.history)} candidates; "
                 + ("a set meets every target." if result.feasible else "no candidate meets every target.")]
        for target, value in zip(result.spec.targets, result.target_values(), strict=True):
            lines.append(f"  {'holds' if target.holds(value) else 'fails':<6} {target.claim}: {value:.4g}")
        if result.budget_exhausted:
            lines.append(f"Stopped at the evaluation budget (fit.max_evaluations = {result.spec.max_evaluations}).")
        lines.append(f"Wrote fitted.toml (the best candidate), fit.json, fit.md and history.parquet to {out}.")
        return "\n".join(lines)
    fit = result
    lines = [
        f"Least squares on {len(fit.spec.data)} data set(s), {fit.evaluations} model evaluations; "
        f"{fit.starts_agreeing} of {len(fit.starts)} refined starts reached the best χ². {fit.goodness.note}",
        f"Estimates with {fit.level:.0%} profile-likelihood intervals:",
    ]
    for path, value in fit.values.items():
        verdict = _identifiable_text(fit, path)
        flags = {"yes": "", "no": "  (not identifiable from these data)"}.get(verdict, f"  (identifiable: {verdict})")
        flags += "  (at a bound)" if fit.at_bound[path] else ""
        lines.append(f"  {path} = {_value_text(fit, path, value)}, interval {_interval_text(fit, path)}{flags}")
    lines += [f"Warning: {w}" for w in fit.warnings]
    files = ["fitted.toml", "fit.json", "fit.md", "fit.png"]
    if fit.suggestion is not None:
        lines.append(f"Suggested experiment for {', '.join(fit.suggestion.parameters)}: {fit.suggestion.description}")
        files += [SUGGESTED_COMMAND, SUGGESTED_DATA]
    lines.append(f"Wrote {', '.join(files[:-1])} and {files[-1]} to {out}.")
    return "\n".join(lines)
