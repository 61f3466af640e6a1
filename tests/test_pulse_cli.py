"""``edmsim machine`` stops at the target depth; ``edmsim pulse`` writes its four figures
and a Monte Carlo summary into --out; ``simulate`` records the seed with the pulse metrics."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from edmsim import SystemParams
from edmsim.cli import main
from edmsim.config.toml import to_toml
from edmsim.errors import ParameterError
from edmsim.simulation.machining import machine


@pytest.fixture
def short_config(tmp_path: Path, preset: SystemParams) -> Path:
    path = tmp_path / "short.toml"
    params = preset.with_values({"process.model": "pulse", "experiment.edm_duration_s": 0.05, "pulse.seed": 9})
    path.write_text(to_toml(params), encoding="utf-8")
    return path


def test_machine_stops_at_the_first_row_past_the_depth(preset: SystemParams) -> None:
    params = preset.with_values({"process.model": "pulse"})
    run = machine(params, 1e-6, output_interval_s=1e-3, progress=False)
    depth = -run.result["workpiece_position_m"]
    assert run.reached
    assert depth[-1] >= 1e-6 > depth[-2]
    assert run.result.params.experiment.edm_duration_s == pytest.approx(run.result.time_s[-1])
    assert run.pulses_per_wall_s > 0
    assert np.all(np.diff(depth) >= 0.0)
    # the same run as simulate: the pieces take the steps of one call
    from edmsim import simulate

    same = simulate(run.result.params, "edm")
    assert np.array_equal(same["gap_m"], run.result["gap_m"])


def test_machine_that_cannot_reach_the_depth_says_so(preset: SystemParams) -> None:
    run = machine(preset.with_values({"process.model": "pulse"}), 1e-3, max_duration_s=0.02, output_interval_s=1e-3,
                  progress=False)
    assert not run.reached
    assert run.result.time_s[-1] == pytest.approx(0.02)
    with pytest.raises(ParameterError, match="depth_m = -1"):
        machine(preset, -1e-6)
    with pytest.raises(ParameterError, match=r"open_loop_duration_s = 0\.1 is not allowed"):
        machine(preset, 1e-6, output_interval_s=0.3)  # refused before the run, not after it


def test_cli_machine_writes_metrics_and_depth_figure(tmp_path: Path) -> None:
    out = tmp_path / "machining"
    result = CliRunner().invoke(main, ["machine", "--depth", "5e-7", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "reached" in result.output and "pulses per wall second" in result.output
    doc = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert doc["reached"] and doc["depth_m"] >= 5e-7
    assert doc["pulse"]["seed"] == 0
    assert (out / "depth.png").stat().st_size > 0 and (out / "params.toml").exists()
    bad = CliRunner().invoke(main, ["machine", "--depth", "2e-4", "--max-time", "0.01", "--out", str(tmp_path / "b")])
    assert bad.exit_code == 1 and "was not reached" in bad.output


def test_cli_pulse_writes_four_figures_and_intervals(tmp_path: Path, short_config: Path) -> None:
    out = tmp_path / "figures"
    result = CliRunner().invoke(main, ["pulse", "--config", str(short_config), "--seeds", "3", "--out", str(out)])
    assert result.exit_code == 0, result.output
    for name in ("waveform.png", "state_ratios.png", "depth.png", "delay_histogram.png"):
        assert (out / name).stat().st_size > 10_000, name
    doc = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert [run["seed"] for run in doc["runs"]] == [0, 1, 2]
    interval = doc["confidence_95"]["mrr_mm3_per_min"]
    assert interval["ci_low"] < interval["mean"] < interval["ci_high"]
    # the printout is the Monte Carlo summary over every seed, not seed 0 alone
    assert "Over 3 seeds (0 to 2): mean [95 % Student-t interval]" in result.output and "seed 0:" not in result.output
    mrr = next(line for line in result.output.splitlines() if line.strip().startswith("MRR"))
    assert mrr.split()[1:] == [f"{interval['mean']:.3g}", "mm³/min", f"[{interval['ci_low']:.3g},",
                               f"{interval['ci_high']:.3g}]"]


def test_cli_simulate_records_the_seed_and_pulse_metrics(tmp_path: Path, short_config: Path) -> None:
    out = tmp_path / "run"
    result = CliRunner().invoke(main, ["simulate", "--config", str(short_config), "--out", str(out), "--no-trace"])
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert doc["edm"]["nonlinear"]["pulse"]["seed"] == 9
    assert "seed = 9" in (out / "params.toml").read_text(encoding="utf-8")


def test_machine_result_may_hold_more_rows_than_the_preset_output_allows(preset: SystemParams) -> None:
    """A minutes-long run at 1 ms rows is valid even where the preset's 20 us rows would
    exceed the 10-million-row limit of a parameter file: the result carries its own solver."""
    import warnings

    from edmsim.errors import PlausibilityWarning

    with warnings.catch_warnings():  # finer rows than usual, on purpose
        warnings.simplefilter("ignore", PlausibilityWarning)
        params = preset.with_values({"process.model": "pulse", "solver.output_interval_s": 5e-8})
    run = machine(params, 1e-6, max_duration_s=2.0, output_interval_s=1e-3, progress=False)
    assert run.reached and run.result.time_s[-1] / 5e-8 > 1e7
    assert run.result.solver.output_interval_s == 1e-3
