"""Recording only some signals (``simulate(..., signals=[...])``, ``edmsim simulate
--signals``): the same run to the bit, stored column-major and handed out as views."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

import edmsim
from edmsim.cli import main


@pytest.fixture(scope="module")
def short_servo() -> edmsim.SystemParams:
    """The preset's servo for 20 ms, a row every 0.1 ms."""
    return edmsim.lee2016().with_values({"experiment.servo_duration_s": 0.02, "solver.output_interval_s": 1e-4})


# signals that each read one state alone (a row then interpolates only those states and skips the
# recording of the whole row), and a choice with one that needs the whole row
CHOICES = [
    ("servo", ["motor_speed_rad_s", "electrode_position_m"]),
    ("servo", ["electrode_velocity_m_s", "current_a", "magnetic_energy_j", "potential_energy_j", "impact_loss_j"]),
    ("servo", ["electrode_position_m", "kinetic_energy_j"]),
    ("edm", ["electrode_position_m", "workpiece_position_m", "electrode_wear_m"]),
    ("edm", ["gap_m", "electrode_wear_m"]),
]


@pytest.mark.parametrize(("experiment", "signals"), CHOICES)
def test_a_chosen_signal_is_recorded_to_the_bit_as_in_a_run_that_records_everything(
    experiment: str, signals: list[str],
) -> None:
    """Over runs that stick, slide, hit the backlash flanks and the workpiece (the preset's
    servo and 20 ms of machining), with rows inside steps that end at a located switch."""
    params = edmsim.lee2016().with_values({"experiment.edm_duration_s": 0.02})
    everything = edmsim.simulate(params, experiment)
    chosen = edmsim.simulate(params, experiment, signals=signals)
    assert list(chosen.signals) == ["time_s", *signals]
    for name in chosen.signals:
        assert chosen[name].tobytes() == everything[name].tobytes(), name
    assert chosen.stats == everything.stats
    assert chosen.stats["events"] > 0


def test_the_signals_are_contiguous_views_of_one_column_major_array(short_servo: edmsim.SystemParams) -> None:
    result = edmsim.simulate(short_servo, "servo")
    position, speed = result["electrode_position_m"], result["motor_speed_rad_s"]
    assert position.flags.c_contiguous and speed.flags.c_contiguous
    assert position.base is not None and position.base is speed.base  # views, not copies
    assert len(position) == round(0.02 / 1e-4) + 1


def test_the_metrics_of_a_run_that_records_what_they_read_are_the_full_runs(
    short_servo: edmsim.SystemParams,
) -> None:
    spec = edmsim.EXPERIMENTS["servo"]
    chosen = edmsim.simulate(short_servo, "servo", signals=list(spec.metric_signals))
    assert chosen.metrics == edmsim.simulate(short_servo, "servo").metrics


@pytest.mark.parametrize("signals", [["no_such_signal_m"], "gap_m"])
def test_a_signal_that_is_not_the_experiments_or_a_bare_string_is_refused_in_one_sentence(
    short_servo: edmsim.SystemParams, signals: object
) -> None:
    with pytest.raises(edmsim.ParameterError) as err:
        edmsim.simulate(short_servo, "servo", signals=signals)  # type: ignore[arg-type]  # deliberately wrong
    message = str(err.value)
    assert message.count(". ") == 0 and message.endswith(".")
    assert "signals" in message


def test_cli_signals_writes_only_those_columns_and_the_same_metrics(tmp_path: Path) -> None:
    config = tmp_path / "params.toml"
    short = edmsim.lee2016().with_values({"experiment.servo_duration_s": 0.02, "solver.output_interval_s": 1e-4})
    config.write_text(edmsim.to_toml(short), encoding="utf-8")
    runner = CliRunner()
    full = runner.invoke(main, ["simulate", "--config", str(config), "--experiment", "servo", "--out",
                                str(tmp_path / "full")])
    some = runner.invoke(main, ["simulate", "--config", str(config), "--experiment", "servo", "--out",
                                str(tmp_path / "some"), "--signals", "current_a, motor_speed_rad_s"])
    assert full.exit_code == 0, full.output
    assert some.exit_code == 0, some.output
    trace = pd.read_csv(tmp_path / "some" / "traces" / "servo_nonlinear.csv")
    assert list(trace.columns) == ["time_s", "current_a", "motor_speed_rad_s"]
    reference = pd.read_csv(tmp_path / "full" / "traces" / "servo_nonlinear.csv")
    assert trace["current_a"].equals(reference["current_a"])
    assert (tmp_path / "some" / "metrics.json").read_text() == (tmp_path / "full" / "metrics.json").read_text()
    bad = runner.invoke(main, ["simulate", "--config", str(config), "--experiment", "servo", "--out",
                               str(tmp_path / "bad"), "--signals", "gap_m"])
    assert bad.exit_code != 0 and "--signals 'gap_m'" in bad.output and "Traceback" not in bad.output
