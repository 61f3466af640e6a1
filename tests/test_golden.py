"""Golden results of the paper's experiments: the metrics and verdicts of ``edmsim reproduce``
with the ``lee2016`` preset must stay those of ``tests/golden/lee2016.json``, each number
within the tolerance stored beside it (ten times its change at 100x tighter rtol, at least
1e-6 of its size; see ``scripts/regenerate_golden.py``), so that no verdict of the report
changes silently. The file is only written by that script, on purpose."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import pytest

import edmsim
from edmsim.reporting.report import MODELS, findings

GOLDEN = Path(__file__).resolve().parent / "golden" / "lee2016.json"
REGENERATE = "if the change is meant, run scripts/regenerate_golden.py and say why in the commit"


@pytest.fixture(scope="module")
def golden() -> dict[str, Any]:
    return json.loads(GOLDEN.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def results() -> dict[str, dict[str, edmsim.SimulationResult]]:
    params = edmsim.lee2016()
    return {e: {m: edmsim.simulate(params, e, m) for m in MODELS} for e in edmsim.EXPERIMENTS}


def test_the_golden_file_is_of_these_parameters(golden: dict[str, Any]) -> None:
    """Its parameters are the preset's (the [solver] block aside: a solver change is checked)."""
    blocks = {name: values for name, values in edmsim.lee2016().to_dict().items() if name != "solver"}
    digest = hashlib.sha256(json.dumps(blocks, sort_keys=True).encode()).hexdigest()
    assert golden["params_sha256_without_solver"] == digest, f"the lee2016 preset changed: {REGENERATE}"


@pytest.mark.parametrize("experiment", list(edmsim.EXPERIMENTS))
def test_metrics_stay_within_their_golden_tolerances(
    golden: dict[str, Any], results: dict[str, dict[str, edmsim.SimulationResult]], experiment: str
) -> None:
    moved = []
    for model in MODELS:
        measured = results[experiment][model].metrics
        expected = golden["metrics"][experiment][model]
        assert set(measured) == set(expected), f"{experiment} ({model}): other metrics than the golden file's"
        for name, entry in expected.items():
            value, now = entry["value"], measured[name]
            # a number within its tolerance; a flag, or null for "never", exactly
            ok = isinstance(now, float) and abs(now - value) <= entry["tol"] if "tol" in entry else now == value
            if not ok:
                moved.append(f"{model} {name} = {now!r}, golden {value!r} ± {entry.get('tol', 0)}")
    assert not moved, f"{experiment}: " + "; ".join(moved) + f" ({REGENERATE})"


def test_verdicts_are_the_golden_ones(
    golden: dict[str, Any], results: dict[str, dict[str, edmsim.SimulationResult]]
) -> None:
    verdicts = {f.claim: f.verdict for f in findings(results)}
    assert verdicts == golden["verdicts"], REGENERATE
