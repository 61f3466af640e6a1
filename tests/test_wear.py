"""Electrode wear (``process.wear_ratio``): the electrode loses the wear ratio times the
workpiece volume removed, the gap is measured from its worn tip, so a worn electrode feeds
its worn length further to reach a depth in workpiece coordinates; no wear by default."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from edmsim import SystemParams, simulate
from edmsim.cli import main
from edmsim.errors import ParameterError
from edmsim.simulation.machining import machine

WEAR_RATIO = 0.3
DEPTH_M = 3e-6
ROUNDING_M = 1e-18  # the stiff method's linear solve mixes rounding of the other states into a zero derivative


@pytest.fixture(scope="module")
def worn_and_unworn(preset: SystemParams) -> dict[float, object]:
    """Average-process runs to the same depth, with and without wear."""
    return {ratio: machine(preset.with_values({"process.wear_ratio": ratio}), DEPTH_M, output_interval_s=1e-3,
                           progress=False) for ratio in (0.0, WEAR_RATIO)}


def test_worn_length_is_the_wear_ratio_times_the_removed_volume_over_the_area(worn_and_unworn: dict) -> None:
    run = worn_and_unworn[WEAR_RATIO]
    assert run.reached
    removed_volume_m3 = run.depth_m * run.result.params.process.electrode_area_m2  # the surface's recession times A
    expected = WEAR_RATIO * removed_volume_m3 / run.result.params.process.electrode_area_m2
    assert run.electrode_wear_m == pytest.approx(expected, rel=1e-9)
    wear = run.result["electrode_wear_m"]
    assert np.all(np.diff(wear) >= 0.0)  # an electrode never grows back
    np.testing.assert_allclose(wear, -WEAR_RATIO * run.result["workpiece_position_m"], rtol=1e-9, atol=1e-18)


def test_a_worn_electrode_feeds_its_worn_length_further_to_the_same_depth(preset: SystemParams) -> None:
    """On the linear drive (no friction: the servo holds the same gap to the same erosion rate,
    worn or not) the worn electrode travels further by its worn length."""
    runs = {ratio: machine(preset.linear().with_values({"process.wear_ratio": ratio}), DEPTH_M, output_interval_s=1e-3,
                           progress=False) for ratio in (0.0, WEAR_RATIO)}
    assert all(r.reached for r in runs.values()) and abs(runs[0.0].electrode_wear_m) < ROUNDING_M
    travel = {k: float(r.result["electrode_position_m"][0] - r.result["electrode_position_m"][-1])
              for k, r in runs.items()}
    for r in runs.values():  # the tip ends one gap above the surface the depth below the start
        z_end = float(r.result["electrode_position_m"][-1])
        assert z_end + r.electrode_wear_m - float(r.result["gap_m"][-1]) == pytest.approx(-r.depth_m, abs=1e-12)
    worn = runs[WEAR_RATIO].electrode_wear_m
    assert worn == pytest.approx(WEAR_RATIO * runs[WEAR_RATIO].depth_m, rel=1e-9)
    assert travel[WEAR_RATIO] - travel[0.0] == pytest.approx(worn, rel=0.02)


def test_pulse_process_wears_each_crater_times_the_ratio(preset: SystemParams) -> None:
    params = preset.with_values({"process.model": "pulse", "process.wear_ratio": WEAR_RATIO,
                                 "experiment.edm_duration_s": 0.3, "solver.output_interval_s": 1e-4})
    result = simulate(params, "edm")
    area = params.process.electrode_area_m2
    removed = result["removed_volume_m3"]
    assert removed[-1] > 0.0
    np.testing.assert_allclose(result["electrode_wear_m"], WEAR_RATIO * removed / area, rtol=1e-12, atol=1e-20)
    np.testing.assert_allclose(-result["workpiece_position_m"], removed / area, rtol=1e-9, atol=1e-20)
    z, w, gap = (result[n] for n in ("electrode_position_m", "workpiece_position_m", "gap_m"))
    touching = result["stop_mode"] == 2
    np.testing.assert_allclose(gap[~touching], (z + result["electrode_wear_m"] - w)[~touching], rtol=0, atol=1e-15)


def test_no_wear_by_default(preset: SystemParams) -> None:
    assert preset.process.wear_ratio == 0.0
    result = simulate(preset.with_values({"experiment.edm_duration_s": 0.05}), "edm")
    assert np.all(np.abs(result["electrode_wear_m"]) < ROUNDING_M)


@pytest.mark.parametrize("bad", [-0.1, 11.0, float("nan")])
def test_a_wear_ratio_outside_zero_to_ten_is_refused(preset: SystemParams, bad: float) -> None:
    with pytest.raises(ParameterError, match=r"process\.wear_ratio = .* is not allowed"):
        preset.with_values({"process.wear_ratio": bad})


def test_cli_machine_reports_the_wear(tmp_path: Path) -> None:
    out = tmp_path / "worn"
    result = CliRunner().invoke(main, ["machine", "--depth", "2e-6", "--process", "average", "--wear-ratio", "0.25",
                                       "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "electrode wear" in result.output
    doc = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert doc["reached"] and doc["wear_ratio"] == 0.25
    assert doc["electrode_wear_m"] == pytest.approx(0.25 * doc["depth_m"], rel=1e-9)
