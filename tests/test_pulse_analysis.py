"""Gap-state classification on synthetic waveforms, the replayed pulse log against the run's
own counters, per-window and per-run metrics, and Monte Carlo over seeds."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from edmsim import SystemParams, simulate
from edmsim.errors import ParameterError
from edmsim.studies.pulse_analysis import (
    classify_pulse,
    confidence_interval,
    monte_carlo,
    pulse_log,
    run_metrics,
    window_table,
)


def _waveform(delay_s: float, discharge_v: float, current_a: float, params: SystemParams, *, ignites: bool = True,
              noise_v: float = 0.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A sampled pulse at 10 ns: open-circuit voltage for the delay, then the discharge for t_on."""
    pr = params.process
    t = np.arange(0.0, delay_s + pr.pulse_on_time_s, 1e-8)
    burning = (t >= delay_s) & ignites
    v = np.where(burning, discharge_v, pr.open_circuit_voltage_v)
    v = v + np.random.default_rng(seed).normal(0.0, noise_v, t.size)
    i = np.where(burning, current_a, 0.0)
    return t, v, i


@pytest.mark.parametrize(
    ("delay_s", "discharge_v", "current_a", "ignites", "expected"),
    [
        (2e-6, 25.0, 10.0, True, "normal"),
        (0.0, 25.0, 10.0, True, "arc"),
        (3e-8, 24.0, 10.0, True, "arc"),  # ignites within the 50 ns arc threshold
        (0.0, 2.0, 10.0, True, "short"),
        (1e-6, 5.0, 10.0, True, "short"),  # a late short: the voltage, not the delay, decides
        (5e-6, 25.0, 10.0, False, "open"),
        (2e-6, 25.0, 0.3, True, "open"),  # below the open-circuit current threshold
    ],
)
def test_classifier_on_synthetic_waveforms(preset: SystemParams, delay_s: float, discharge_v: float,
                                           current_a: float, ignites: bool, expected: str) -> None:
    t, v, i = _waveform(delay_s, discharge_v, current_a, preset, ignites=ignites, noise_v=0.5)
    assert classify_pulse(t, v, i, preset) == expected


def test_classifier_thresholds_are_configurable(preset: SystemParams) -> None:
    t, v, i = _waveform(3e-7, 25.0, 10.0, preset)
    assert classify_pulse(t, v, i, preset) == "normal"
    assert classify_pulse(t, v, i, preset.with_values({"pulse.arc_delay_threshold_s": 5e-7})) == "arc"
    with pytest.raises(ParameterError, match="1-D arrays of one length"):
        classify_pulse(t, v[:-1], i, preset)


@pytest.fixture(scope="module")
def run(preset: SystemParams):
    params = preset.with_values({"process.model": "pulse", "experiment.edm_duration_s": 0.06, "pulse.seed": 4})
    return simulate(params, "edm")


def test_replayed_pulse_log_equals_the_runs_counters(run) -> None:
    log = pulse_log(run)
    counts = log["state"].value_counts()
    for state in ("open", "normal", "arc", "short"):
        assert counts.get(state, 0) == run[f"pulses_{state}"][-1], state
    assert log["crater_m3"].sum() == pytest.approx(run["removed_volume_m3"][-1], rel=1e-12)
    assert np.all(np.diff(log["start_s"].to_numpy()) > 0.0)  # one pulse after the other
    assert np.allclose(log["start_s"].to_numpy()[1:], log["end_s"].to_numpy()[:-1], rtol=0, atol=1e-15)


def test_window_table_adds_up_to_the_run(run) -> None:
    table = window_table(run, 1e-3)
    metrics = run_metrics(run)
    assert len(table) == 60
    total = table[["n_open", "n_normal", "n_arc", "n_short"]].to_numpy().sum()
    assert total == metrics["pulses"]
    ratios = table[["open_ratio", "normal_ratio", "arc_ratio", "short_ratio"]].to_numpy()
    busy = np.isfinite(ratios).all(axis=1)
    assert np.allclose(ratios[busy].sum(axis=1), 1.0)
    duration = run.time_s[-1]
    assert (table["mrr_mm3_per_min"] * 1e-3).sum() / duration == pytest.approx(metrics["mrr_mm3_per_min"], rel=1e-9)
    assert table["depth_m"].iloc[-1] == pytest.approx(metrics["depth_m"], rel=1e-12)
    assert np.all(np.diff(table["depth_m"]) >= 0.0)  # the surface only recedes
    assert table["electrode_travel_m"].sum() == pytest.approx(metrics["electrode_travel_m"], rel=1e-9)
    assert metrics["seed"] == 4
    with pytest.raises(ParameterError, match=r"whole multiple of pulse\.window_s"):
        window_table(run, 1.5e-4)


def test_confidence_interval_is_student_t() -> None:
    mean, low, high = confidence_interval([1.0, 2.0, 3.0], 0.95)
    assert mean == 2.0
    assert high - mean == pytest.approx(4.302652729911275 / np.sqrt(3.0), rel=1e-9)  # t(0.975, 2) s / sqrt(n)
    assert mean - low == pytest.approx(high - mean)


def test_monte_carlo_over_seeds_gives_intervals_that_hold_each_run(preset: SystemParams) -> None:
    params = preset.with_values({"process.model": "pulse", "experiment.edm_duration_s": 0.04})
    runs, summary = monte_carlo(params, range(5))
    assert list(runs.index) == [0, 1, 2, 3, 4]
    assert runs["mrr_mm3_per_min"].nunique() == 5  # independent streams
    row = summary.loc["mrr_mm3_per_min"]
    assert row["ci_low"] < row["mean"] < row["ci_high"]
    assert row["ci_low"] > 0.0
    with pytest.raises(ParameterError, match="at least 2 different seeds"):
        monte_carlo(params, [1, 1])


def test_seed_sweep_writes_confidence_intervals(tmp_path, preset: SystemParams) -> None:
    from edmsim.studies.sweep import run_sweep

    spec = tmp_path / "seeds.toml"
    spec.write_text(
        '[sweep]\nexperiment = "edm"\nmethod = "grid"\n[base]\n"process.model" = "pulse"\n'
        '"experiment.edm_duration_s" = 0.04\n[parameters]\n"pulse.seed" = { start = 0, stop = 3, num = 4 }\n',
        encoding="utf-8",
    )
    run_sweep(spec, tmp_path / "out", progress=False)
    table = pd.read_parquet(tmp_path / "out" / "metrics.parquet")
    assert table["steady_state_error_m"].nunique() == 4
    intervals = pd.read_csv(tmp_path / "out" / "monte_carlo.csv", index_col="metric")
    row = intervals.loc["steady_state_error_m"]
    assert row["seeds"] == 4
    assert row["ci_low"] <= table["steady_state_error_m"].mean() <= row["ci_high"]
    single = simulate(preset.with_values({"process.model": "pulse", "experiment.edm_duration_s": 0.04,
                                          "pulse.seed": 2}), "edm")
    assert table.loc[table["pulse.seed"] == 2, "steady_state_error_m"].item() == single.metrics["steady_state_error_m"]


def test_seed_axis_must_be_whole_numbers_on_a_grid(tmp_path) -> None:
    from edmsim.studies.sweep import load_sweep_spec

    spec = tmp_path / "bad.toml"
    spec.write_text('[sweep]\nexperiment = "edm"\nmethod = "grid"\n[parameters]\n'
                    '"pulse.seed" = { values = [0, 1.5] }\n', encoding="utf-8")
    with pytest.raises(ParameterError, match="sweep it as a grid of whole numbers"):
        load_sweep_spec(spec)
