"""Hard to break, round 2 (issue 21, part B): the spec files and data of ``tune``, ``fit``
and ``compare``. Each case ends in the right behaviour or in one sentence that names the
field, the value and what is allowed; ``pytest -m robustness`` runs these with the others."""

from __future__ import annotations

import math
import os
import threading
import tracemalloc
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import tomli_w
from click.testing import Result
from test_robustness_round2 import assert_one_sentence_error, invoke

from edmsim import ParameterError, SystemParams, simulate
from edmsim.components.amplifier import input_range_v
from edmsim.config.toml import to_toml
from edmsim.errors import PlausibilityWarning
from edmsim.studies.fit.spec import PLAUSIBLE_REACH, drive_reach, parse_fit_spec
from edmsim.studies.tune import PENALTY, parse_tune_spec, tune

pytestmark = pytest.mark.robustness

TUNE: dict[str, Any] = {
    "tune": {"experiment": "servo", "model": "linear", "generations": 2, "population": 3},
    # a 10 kV amplifier: the linear model's command never reaches it (as in tests/test_tune.py)
    "base": {"solver.output_interval_s": 1e-4, "experiment.servo_duration_s": 0.3, "saturation.voltage_limit_v": 1e4},
    "parameters": {"controller.kd_v_s_per_m": {"low": 1e2, "high": 2e4, "scale": "log"}},
}
FIT: dict[str, Any] = {
    "parameters": {"friction.coulomb_torque_nm": {"low": 1e-4, "high": 1e-2, "scale": "log"}},
    "data": [{"file": "servo.csv", "experiment": "servo", "signals": ["electrode_position_m"]}],
}


def _servo_table(position_scale: float = 1.0) -> pd.DataFrame:
    """A recorded servo step in SI units (× ``position_scale``): the electrode from its
    280 µm start towards the 21 µm target over 5 ms."""
    time_s = np.arange(51) * 1e-4
    position_m = 2.1e-5 + (2.8e-4 - 2.1e-5) * np.exp(-time_s / 1e-3)
    return pd.DataFrame({"time_s": time_s, "electrode_position_m": position_m * position_scale})


def _write(folder: Path, name: str, doc: dict[str, Any]) -> Path:
    path = folder / name
    path.write_text(tomli_w.dumps(doc), encoding="utf-8")
    return path


def _fit_folder(tmp_path: Path, doc: dict[str, Any] = FIT, table: pd.DataFrame | None = None) -> Path:
    (table if table is not None else _servo_table()).to_csv(tmp_path / "servo.csv", index=False)
    return _write(tmp_path, "fit.toml", doc)


def _run(command: str, spec: Path) -> Result:
    return invoke(command, str(spec), "--out", str(spec.parent / "out"), "--no-progress")


# ------------------------------------------------------------------ 6. wrong-typed tables and keys


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"objective": "itae"}, ("objective = 'itae'", "expected a table")),
        ({"spread": [1]}, ("spread = [1]", "expected a table")),
        ({"parameters": 5}, ("parameters = 5", "expected a table")),
        ({"tune": 3}, ("tune = 3", "expected a table")),
        ({"base": 5}, ("base = 5", "expected a table")),
        ({"tune": {"config": 5}}, ("tune.config = 5", "expected a path")),
        ({"tune": {"preset": ["lee2016"] * 40}}, ("tune.preset = ['lee2016'", "expected a preset name")),
        ({"tune": {"bogus": 1}}, ("'tune.bogus'", "allowed keys in [tune]")),
        ({"objective": {}}, ("[objective] is empty", "itae = 1")),
    ],
)
def test_a_wrong_typed_tune_spec_is_one_sentence(tmp_path: Path, change: dict[str, Any], words: tuple[str]) -> None:
    result = _run("tune", _write(tmp_path, "tune.toml", {**TUNE, **change}))
    assert_one_sentence_error(result, "tune.toml", *words)
    assert len(result.stderr) < 400  # a 40-item list is quoted by its first 80 characters
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"fit": 3}, ("fit = 3", "expected a table")),
        ({"parameters": 5}, ("parameters = 5", "expected a table")),
        ({"fit": {"config": 5}}, ("fit.config = 5", "expected a path")),
        ({"fit": {"preset": [1, 2]}}, ("fit.preset = [1, 2]", "expected a preset name")),
        ({"parameters": {"friction.breakaway_torque_nm": {"low": 1.0, "high": 2.0, "times": "process.model"}}},
         ("times = 'process.model'", "numeric parameter")),
        ({"parameters": {"friction.breakaway_torque_nm": {"low": 1.0, "high": 2.0, "times": "friction.enabled"}}},
         ("times = 'friction.enabled'", "numeric parameter")),
        ({"data": [{"file": "servo.csv", "signals": ["time_s"]}]}, ("data[0].signals", "'time_s'", "time axis")),
        ({"data": [{"file": "servo.csv", "signals": ["electrode_position_m"] * 2}]},
         ("data[0].signals", "each once")),
        ({"data": [{"file": "servo.csv", "signals": ["electrode_position_m"], "time_column": 5}]},
         ("data[0].time_column = 5", "column name")),
        ({"data": 5}, ("data = 5", "[[data]] tables")),
        ({"data": [5]}, ("data[0] = 5", "expected a table with 'file'")),
        ({"data": [{"file": "servo.csv", "signal": ["electrode_position_m"]}]},
         ("unknown key 'data[0].signal'", "signals")),
    ],
)
def test_a_wrong_typed_fit_spec_is_one_sentence(tmp_path: Path, change: dict[str, Any], words: tuple[str]) -> None:
    result = _run("fit", _fit_folder(tmp_path, {**FIT, **change}))
    assert_one_sentence_error(result, "fit.toml", *words)
    assert not (tmp_path / "out").exists()


def test_times_accepts_a_real_valued_parameter(tmp_path: Path) -> None:
    """The rule that refuses ``times = "friction.enabled"`` keeps the documented use."""
    _fit_folder(tmp_path)
    doc = {**FIT, "parameters": {**FIT["parameters"], "friction.breakaway_torque_nm": {
        "low": 1.0, "high": 2.0, "times": "friction.coulomb_torque_nm"}}}
    spec = parse_fit_spec(doc, "fit.toml", tmp_path)
    assert spec.times == {"friction.breakaway_torque_nm": "friction.coulomb_torque_nm"}
    assert spec.candidate([math.log10(2e-3), 1.5]).friction.breakaway_torque_nm == pytest.approx(3e-3)


# ------------------------------------------------------------------ 8. a budget no machine can run


@pytest.mark.parametrize(
    ("tune_table", "words"),
    [
        # the 3e10 runs: 3 parameters x 1000 per parameter x 1000 plants in every generation
        ({"generations": 10_000, "population": 1000, "robust_samples": 1000}, ("3000000 runs built in memory",)),
        # each generation fits in memory (100 x 1000 plants), the whole does not: 10001 x 1e5 runs
        ({"generations": 10_000, "population": 100, "robust_samples": 1000}, ("1000100000 runs", "at most 1e+09")),
    ],
)
def test_a_tune_budget_beyond_the_sweeps_limits_is_refused_before_anything_is_built(
    tune_table: dict[str, Any], words: tuple[str, ...]
) -> None:
    doc = {**TUNE, "tune": {**TUNE["tune"], **tune_table}, "spread": {"friction.coulomb_torque_nm": 0.2},
           "parameters": {"controller.kd_v_s_per_m": {"low": 1e2, "high": 2e4},
                          **({"controller.kp_v_per_m": {"low": 1e4, "high": 1e6},
                              "controller.ki_v_per_m_s": {"low": 1e4, "high": 1e6}}
                             if tune_table["population"] == 1000 else {})}}
    tracemalloc.start()
    try:
        with pytest.raises(ParameterError) as err:
            parse_tune_spec(doc, "tune.toml")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    text = str(err.value)
    assert "\n" not in text and "not allowed" in text and "tune.robust_samples" in text, text
    for word in words:
        assert word in text, text
    assert peak < 20 * 2**20  # no plant scatter, no candidate was built


# ------------------------------------------------------------------ 9. candidates the parameter rules refuse


def test_tune_counts_a_candidate_that_breaks_a_cross_field_rule_as_infeasible() -> None:
    """The breakaway torque is searched over 1 to 5 mN m against a Coulomb torque of
    2 mN m: the candidates below it are refused by the parameter rules, cost the penalty and
    never win; the others run (the linear model has no friction: they are all feasible)."""
    doc = {**TUNE, "parameters": {"friction.breakaway_torque_nm": {"low": 1e-3, "high": 5e-3}}}
    spec = parse_tune_spec(doc)
    assert spec.base.friction.coulomb_torque_nm == 2e-3
    result = tune(spec)
    breakaway = result.history["friction.breakaway_torque_nm"]
    below = breakaway < spec.base.friction.coulomb_torque_nm
    assert below.any() and (~below).any()
    assert (~result.history.loc[below, "feasible"]).all()
    assert (result.history.loc[below, "cost"] == PENALTY).all()
    assert result.history.loc[~below, "feasible"].all()
    assert (result.history.loc[~below, "cost"] == result.start_cost).all()  # friction is not in the linear model
    assert result.feasible and result.best_values["friction.breakaway_torque_nm"] >= 2e-3


def test_a_tune_start_that_breaks_a_cross_field_rule_is_one_sentence(tmp_path: Path) -> None:
    doc = {**TUNE, "parameters": {"friction.breakaway_torque_nm": {"low": 1e-4, "high": 1e-3}}}
    result = _run("tune", _write(tmp_path, "tune.toml", doc))
    assert_one_sentence_error(result, "the start point", "friction.breakaway_torque_nm", "coulomb")


def test_a_spread_that_scatters_plants_outside_the_rules_is_one_sentence(tmp_path: Path) -> None:
    """Coulomb ±90 % around 2 mN m reaches above the 3 mN m breakaway: such a plant would make
    every candidate infeasible, so the spec is refused, not run."""
    doc = {**TUNE, "spread": {"friction.coulomb_torque_nm": 0.9}}
    result = _run("tune", _write(tmp_path, "tune.toml", doc))
    assert_one_sentence_error(result, "[spread]", "friction.breakaway_torque_nm", "coulomb_torque_nm")


# ------------------------------------------------------------------ 10. data files


def test_a_fifo_as_a_data_file_is_refused_without_waiting(tmp_path: Path) -> None:
    spec = _fit_folder(tmp_path)
    fifo = tmp_path / "servo.csv"
    fifo.unlink()
    os.mkfifo(fifo)
    outcome: list[Result] = []
    worker = threading.Thread(target=lambda: outcome.append(_run("fit", spec)), daemon=True)
    worker.start()
    worker.join(30)
    if worker.is_alive():  # unblock the reader so the test ends, then fail
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        worker.join(10)
        pytest.fail("reading a FIFO as a data file blocked")
    assert_one_sentence_error(outcome[0], "data[0].file = 'servo.csv'", "a FIFO", "not a regular file")


def test_a_sparse_file_of_nul_bytes_is_refused_and_not_quoted(tmp_path: Path) -> None:
    spec = _fit_folder(tmp_path)
    with (tmp_path / "servo.csv").open("wb") as file:
        file.truncate(16 * 2**20)  # 16 MiB of NUL bytes, none written
    result = _run("fit", spec)
    assert_one_sentence_error(result, "data[0].file = 'servo.csv'", "NUL bytes", "CSV file is text")
    assert len(result.stderr) < 400


def test_a_huge_header_is_quoted_by_at_most_200_characters(tmp_path: Path) -> None:
    spec = _fit_folder(tmp_path)
    (tmp_path / "servo.csv").write_text("t" * 1_000_000 + "\n1\n2\n", encoding="utf-8")  # no time_s column
    result = _run("fit", spec)
    assert_one_sentence_error(result, "has no column 'time_s'")
    assert len(result.stderr) < 500


@pytest.mark.parametrize("cell", ["abc", ""])
def test_a_cell_that_is_not_a_number_is_named_by_column_and_row(tmp_path: Path, cell: str) -> None:
    table = _servo_table().astype(object)
    table.loc[2, "electrode_position_m"] = cell
    result = _run("fit", _fit_folder(tmp_path, table=table))
    assert_one_sentence_error(result, "column 'electrode_position_m'", "in row 3", "finite number")
    if cell:
        assert "'abc'" in result.stderr


# ------------------------------------------------------------------ 11. a unit slip in the data


def test_the_drive_reach_bounds_the_open_loop_speed_from_above_and_is_tight(preset: SystemParams) -> None:
    """At 12 V the nonlinear drive settles at the no-load speed less what friction and the
    screw's damping take (the mechanical time constant is about 20 ms of the 100 ms run): the
    bound is an upper bound of the model, within 20 % of it."""
    run = simulate(preset, "open-loop", "nonlinear")
    peak = float(np.max(np.abs(run["electrode_velocity_m_s"])))
    reach = drive_reach(preset, preset.experiment.open_loop_voltage_v, float(run.time_s[-1]))
    assert 0.8 * reach["m_s"] < peak <= reach["m_s"]
    assert float(np.max(np.abs(run["electrode_position_m"]))) <= reach["m"]


@pytest.mark.parametrize(("scale", "warns"), [(1.0, False), (1e3, True), (1e6, True)])
def test_positions_in_mm_or_um_warn_and_metres_do_not(tmp_path: Path, scale: float, warns: bool) -> None:
    _fit_folder(tmp_path, table=_servo_table(scale))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        spec = parse_fit_spec(FIT, "fit.toml", tmp_path)
    found = [str(w.message) for w in caught if issubclass(w.category, PlausibilityWarning)]
    reach = drive_reach(spec.base, input_range_v(spec.base), 5e-3)["m"]
    assert (280e-6 * scale > PLAUSIBLE_REACH * reach) == warns  # the bound is what decides, not the test
    assert len(found) == int(warns), found
    if warns:
        assert "'electrode_position_m'" in found[0] and "µm or mm" in found[0]


def test_the_cli_shows_the_unit_warning_as_one_line(tmp_path: Path) -> None:
    doc = {**FIT, "fit": {"max_evaluations": 1}}  # then refused: the step check alone needs more
    result = _run("fit", _fit_folder(tmp_path, doc, _servo_table(1e6)))
    warning = [line for line in result.stderr.splitlines() if line.startswith("Warning: ")]
    assert len(warning) == 1 and "electrode_position_m" in warning[0] and "µm or mm" in warning[0]
    assert_one_sentence_error(result, "fit.max_evaluations = 1")


# ------------------------------------------------------------------ 12. a folder of another run


@pytest.mark.parametrize("command", ["tune", "fit", "compare", "sweep"])
def test_a_folder_of_other_parameters_is_refused_and_left_alone(
    tmp_path: Path, preset: SystemParams, command: str
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    other = to_toml(preset.with_values({"motor.armature_resistance_ohm": 5.0}))
    (out / "params.toml").write_text(other, encoding="utf-8")
    (out / "best.toml").write_text("kept", encoding="utf-8")
    if command == "compare":
        result = invoke("compare", "--out", str(out), "--generations", "1", "--seeds", "1", "--plants", "1")
    elif command == "sweep":
        spec = _write(tmp_path, "sweep.toml", {"parameters": {"controller.kp_v_per_m": {"values": [1e5]}}})
        result = invoke("sweep", str(spec), "--out", str(out), "--no-progress")
    else:
        spec = _write(tmp_path, f"{command}.toml", TUNE) if command == "tune" else _fit_folder(tmp_path)
        result = _run(command, spec)
    assert_one_sentence_error(result, str(out), "holds results of other parameters")
    assert (out / "params.toml").read_text(encoding="utf-8") == other
    assert sorted(p.name for p in out.iterdir()) == ["best.toml", "params.toml"]
