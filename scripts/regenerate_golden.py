"""Regenerate ``tests/golden/lee2016.json``: the metrics and the verdicts of the paper's
experiments (``edmsim reproduce`` with the ``lee2016`` preset), each number with its tolerance.

The tests only read this file (``tests/test_golden.py``); run this script on purpose, after a
change that is meant to move the results, and say why in the commit::

    PYTHONPATH=src python scripts/regenerate_golden.py

Tolerance of each number: ten times how far it moves when the solver's rtol is made 100x
tighter (an estimate of the solver's own error in that metric: an equally accurate solver,
such as another integrator at the same rtol, may differ from this one by about twice that),
and at least 1e-6 of the larger of the two models' values of that metric (100 times the
preset's rtol, for metrics the tighter run does not move). Flags, "never" (null) and the
verdicts must match exactly. The parameters' hash leaves out the ``[solver]`` block, so a
solver change is checked against these values rather than waved through.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

import edmsim
from edmsim.reporting.report import MODELS, findings

GOLDEN = Path(__file__).resolve().parents[1] / "tests" / "golden" / "lee2016.json"
SAFETY = 10.0
RELATIVE_FLOOR = 1e-6
TIGHTER = 100.0


def params_digest(params: edmsim.SystemParams) -> str:
    """SHA-256 of the parameters without the ``[solver]`` block (sorted JSON)."""
    blocks = {name: values for name, values in params.to_dict().items() if name != "solver"}
    return hashlib.sha256(json.dumps(blocks, sort_keys=True).encode()).hexdigest()


def run_all(params: edmsim.SystemParams) -> dict[str, dict[str, edmsim.SimulationResult]]:
    """Every experiment on both models, as ``reproduce`` runs them."""
    return {e: {m: edmsim.simulate(params, e, m) for m in MODELS} for e in edmsim.EXPERIMENTS}


def golden() -> dict[str, Any]:
    """The golden document (see the module docstring)."""
    params = edmsim.lee2016()
    tight = params.with_solver(params.solver.replace(rtol=params.solver.rtol / TIGHTER))
    results, tighter = run_all(params), run_all(tight)
    metrics: dict[str, Any] = {}
    for experiment, by_model in results.items():
        names = by_model["linear"].metrics
        metrics[experiment] = {m: {} for m in MODELS}
        for name in names:
            sizes = [abs(v) for v in (by_model[m].metrics[name] for m in MODELS) if isinstance(v, float)]
            floor = RELATIVE_FLOOR * max(sizes, default=0.0)
            for model in MODELS:
                value, other = by_model[model].metrics[name], tighter[experiment][model].metrics[name]
                if isinstance(value, float) and isinstance(other, float):
                    tol = max(SAFETY * abs(value - other), floor)
                    metrics[experiment][model][name] = {"value": value, "tol": float(f"{tol:.2g}")}
                else:
                    metrics[experiment][model][name] = {"value": value}
    verdicts = {f.claim: f.verdict for f in findings(results)}
    tolerances = [v["tol"] for by in metrics.values() for m in by.values() for v in m.values() if "tol" in v]
    assert all(math.isfinite(tol) for tol in tolerances)
    return {
        "about": "Metrics and verdicts of the paper's experiments with the lee2016 preset; written only by "
        "scripts/regenerate_golden.py, read by tests/test_golden.py. tol: ten times the change at 100x tighter rtol, "
        "at least 1e-6 of the metric's size.",
        "params_sha256_without_solver": params_digest(params),
        "solver": params.to_dict()["solver"],
        "metrics": metrics,
        "verdicts": verdicts,
    }


def main() -> None:
    doc = golden()
    GOLDEN.parent.mkdir(parents=True, exist_ok=True)
    GOLDEN.write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    counts = {v: list(doc["verdicts"].values()).count(v) for v in set(doc["verdicts"].values())}
    print(f"Wrote {GOLDEN} ({GOLDEN.stat().st_size} bytes); verdicts {counts}.")


if __name__ == "__main__":
    main()
