"""Plotting any signal and comparing runs in Python (``SimulationResult.plot``,
``edmsim.compare``): stacked axes in display units, a time window, the reference and the
settling band where they apply, a metrics table, and clear errors."""

from __future__ import annotations

import math

import matplotlib
import pytest

import edmsim
from edmsim import ParameterError, SystemParams

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def edm_run(preset: SystemParams) -> edmsim.SimulationResult:
    return edmsim.simulate(preset, "edm")


def test_plot_stacks_any_signals_in_their_display_units(edm_run: edmsim.SimulationResult) -> None:
    figure = edm_run.plot("current_a", "motor_voltage_v", "gap_m", window_ms=(10.0, 40.0))
    axes = figure.axes  # one figure for any number of signals: figure.savefig(...) saves them all
    assert [ax.get_ylabel() for ax in axes] == ["current (A)", "motor voltage (V)", "gap (µm)"]
    assert axes[-1].get_xlabel() == "time (ms)" and axes[0].get_xlim() == pytest.approx((10.0, 40.0))
    legend = [t.get_text() for t in axes[2].get_legend().get_texts()]
    assert "reference" in legend and any(t.startswith("settling band") for t in legend)  # only on the tracked signal
    assert "reference" not in [t.get_text() for t in axes[0].get_legend().get_texts()]


def test_plot_of_an_unknown_signal_lists_the_available_ones(edm_run: edmsim.SimulationResult) -> None:
    with pytest.raises(KeyError, match="no signal 'torque_nm'; available: time_s"):
        edm_run.plot("torque_nm")


def test_compare_runs_every_entry_and_tabulates_its_metrics(preset: SystemParams) -> None:
    runs = edmsim.compare({"linear": (preset, "linear"), "nonlinear": preset}, "servo")
    table = runs.metrics
    assert list(table.index) == ["linear", "nonlinear"]
    direct = edmsim.simulate(preset, "servo").metrics["steady_state_error_m"]
    assert table.loc["nonlinear", "steady_state_error_m"] == direct
    axes = runs.plot().axes
    assert [t.get_text() for t in axes[0].get_legend().get_texts()][:2] == ["linear", "nonlinear"]
    shown = runs.display_metrics  # the same table in display units, as the report shows it
    assert shown.loc["nonlinear", "steady state error (µm)"] == pytest.approx(1e6 * direct, rel=1e-12)
    settling = table.loc["nonlinear", "settling_time_s"]
    assert shown.loc["nonlinear", "settling time (ms)"] == pytest.approx(1e3 * settling, rel=1e-12)
    never = table.loc["nonlinear", "time_to_reference_s"] is None  # the stuck servo never reaches its target
    assert never and math.isnan(shown.loc["nonlinear", "time to reference (ms)"])
    assert shown["limit cycle"].dtype == bool
    past = 100 * table.loc["nonlinear", "past_reference_m"] / (280e-6 - preset.experiment.servo_target_position_m)
    assert table.loc["nonlinear", "overshoot_past_reference_pct"] == pytest.approx(past, rel=1e-12)


@pytest.mark.parametrize("bad", ["lee2016", {"a": "lee2016"}, {}])
def test_compare_refuses_what_is_not_parameter_sets(bad: object) -> None:
    with pytest.raises(ParameterError, match="runs"):
        edmsim.compare(bad)  # type: ignore[arg-type]
