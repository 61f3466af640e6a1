"""FMU export (``edmsim.fmu``, ``edmsim export-fmu``): the FMUs pass fmpy's validation, run
in a fresh process under fmpy exactly as :func:`edmsim.simulate` (the same kernel), a tuned
parameter acts from the step it is set on, the inputs act as the physics says, and every
failure reaches the importing tool as a logged sentence with an error status, never a crash."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

import edmsim
from edmsim import ParameterError, SystemParams
from edmsim.cli import main as cli
from edmsim.fmu import FmuModel, FmuWarning, export_fmu, libpython_problem

_MISSING = [name for name in ("pythonfmu", "pythonfmu3", "fmpy") if importlib.util.find_spec(name) is None]
needs_fmu_tools = pytest.mark.skipif(
    bool(_MISSING), reason=f"FMU export needs {', '.join(_MISSING)}: pip install 'edmsim[fmu]' (the test extra has it)"
)

HOST = Path(__file__).with_name("_fmu_host.py")
STOP_S, STEP_S = 0.05, 1e-4
TUNE_AT_S, RAIL_V = 1e-3, 12.0  # the servo's first millisecond sits on the 24 V rail


def _servo(preset: SystemParams) -> SystemParams:
    return preset.with_values({"experiment.servo_duration_s": STOP_S, "solver.output_interval_s": STEP_S})


@pytest.fixture(scope="module")
def servo_fmus(tmp_path_factory: pytest.TempPathFactory, preset: SystemParams) -> dict[int, Path]:
    folder = tmp_path_factory.mktemp("fmu")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FmuWarning)  # a Python without a shared libpython still builds
        return {fmi: export_fmu(_servo(preset), "servo", folder / f"servo{fmi}.fmu", fmi=fmi) for fmi in (2, 3)}


def _host(fmu: Path, fmi: int, *args: str) -> dict[str, Any]:
    """Run the FMU under fmpy in a fresh Python process (the test's own interpreter)."""
    done = subprocess.run([sys.executable, str(HOST), str(fmu), str(fmi), str(STOP_S), str(STEP_S), *args],
                          capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, f"the host process failed (exit {done.returncode}): {done.stderr[-2000:]}"
    result: dict[str, Any] = json.loads(done.stdout.splitlines()[-1])
    return result


@pytest.fixture(scope="module")
def servo_runs(servo_fmus: dict[int, Path]) -> dict[tuple[int, str], dict[str, Any]]:
    """Per FMI version: the plain run, the run with the rail lowered mid-run, a bad parameter
    and a solver failure, each in its own fresh process."""
    runs = {}
    for fmi, fmu in servo_fmus.items():
        runs[fmi, "plain"] = _host(fmu, fmi)
        runs[fmi, "tuned"] = _host(fmu, fmi, "--tune", str(TUNE_AT_S), f"saturation.voltage_limit_v={RAIL_V}")
        runs[fmi, "bad"] = _host(fmu, fmi, "friction.breakaway_torque_nm=0.001")
        runs[fmi, "solver"] = _host(fmu, fmi, "solver.max_steps=3")
    return runs


@needs_fmu_tools
@pytest.mark.parametrize("fmi", [2, 3])
def test_fmpy_validation_finds_nothing_wrong_in_the_fmu(servo_fmus: dict[int, Path], fmi: int) -> None:
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(servo_fmus[fmi])) == []
    md = read_model_description(str(servo_fmus[fmi]))
    by_name = {v.name: v for v in md.modelVariables}
    coulomb = by_name["friction.coulomb_torque_nm"]
    assert (coulomb.causality, coulomb.variability, coulomb.unit, float(coulomb.start)) == (
        "parameter", "tunable", "N.m", 0.002)
    assert by_name["experiment.initial_electrode_position_m"].variability == "fixed"
    assert by_name["target_position_m"].causality == "input"
    assert by_name["friction_mode"].type in ("Integer", "Int64") and "3 stuck" in by_name["friction_mode"].description
    outputs = {v.name for v in md.modelVariables if v.causality == "output"}
    assert {"electrode_position_m", "electrode_velocity_m_s", "current_a", "motor_speed_rad_s",
            "motor_voltage_v"} <= outputs
    assert {u.variable.name for u in md.initialUnknowns} == outputs  # every output's start is calculated


@needs_fmu_tools
@pytest.mark.parametrize("fmi", [2, 3])
def test_fmu_under_fmpy_in_a_fresh_process_equals_simulate_to_a_nanometre(
    servo_runs: dict[tuple[int, str], dict[str, Any]], preset: SystemParams, fmi: int
) -> None:
    run = servo_runs[fmi, "plain"]
    assert run["error"] is None, run
    rows = np.array(run["rows"])
    reference = edmsim.simulate(_servo(preset), "servo")
    assert rows.shape[0] == reference["time_s"].size == round(STOP_S / STEP_S) + 1
    np.testing.assert_allclose(rows[:, 0], reference["time_s"], rtol=0, atol=1e-12)
    error_m = np.max(np.abs(rows[:, 1] - reference["electrode_position_m"]))
    assert error_m <= 1e-9
    assert reference["electrode_position_m"][-1] < 0.5 * reference["electrode_position_m"][0]  # it really moved


@needs_fmu_tools
@pytest.mark.parametrize("fmi", [2, 3])
def test_a_rail_lowered_mid_run_limits_the_motor_voltage_from_that_step_on(
    servo_runs: dict[tuple[int, str], dict[str, Any]], fmi: int
) -> None:
    plain, tuned = np.array(servo_runs[fmi, "plain"]["rows"]), np.array(servo_runs[fmi, "tuned"]["rows"])
    assert servo_runs[fmi, "tuned"]["error"] is None
    before, after = plain[:, 0] <= TUNE_AT_S + 1e-12, plain[:, 0] > TUNE_AT_S + 1e-12
    # the same run up to the change (fmpy's loop and this one round the communication times apart)
    np.testing.assert_allclose(tuned[before], plain[before], rtol=1e-12, atol=0)
    assert np.max(np.abs(plain[after, 2])) > RAIL_V + 1.0  # the untouched run drives past the new rail
    assert np.max(np.abs(tuned[after, 2])) <= RAIL_V * (1 + 1e-12)  # amplifier output = sat(dz(u)): within the rail
    assert np.max(np.abs(tuned[after, 1] - plain[after, 1])) > 1e-7  # and the electrode moves slower


@needs_fmu_tools
@pytest.mark.parametrize("fmi", [2, 3])
def test_a_bad_parameter_is_a_logged_sentence_and_the_run_fails_cleanly(
    servo_runs: dict[tuple[int, str], dict[str, Any]], fmi: int
) -> None:
    run = servo_runs[fmi, "bad"]
    sentence = "friction.breakaway_torque_nm = 0.001 is not allowed: it must be >= friction.coulomb_torque_nm (0.002)."
    assert [3, sentence] in run["messages"]  # status 3: error
    rows = np.array(run.get("rows") or [[0.0, np.nan, np.nan]])
    assert np.all(rows[:, 0] == 0.0) and np.all(np.isnan(rows[:, 1:]))  # no step taken, no made-up output
    if fmi == 3:
        assert run["error"] == "fmi3DoStep failed with status 3 (error)."
    # FMI 2 through pythonfmu can only report fmi2Discard from a step, on which fmpy ends the run


@needs_fmu_tools
@pytest.mark.parametrize("fmi", [2, 3])
def test_a_solver_failure_is_a_logged_sentence_that_names_the_fix(
    servo_runs: dict[tuple[int, str], dict[str, Any]], fmi: int
) -> None:
    run = servo_runs[fmi, "solver"]
    errors = [message for status, message in run["messages"] if status == 3]
    assert len(errors) == 1 and errors[0].startswith("step at t = 0 s failed at the solver: maximum number of steps")
    assert "increase solver.max_steps" in errors[0]


def test_the_fmu_parameters_are_the_composition_fields_with_units(preset: SystemParams) -> None:
    names = {v.name: v for v in FmuModel(preset, "edm").variables}
    for path in ("motor.armature_resistance_ohm", "friction.coulomb_torque_nm", "controller.kp_v_per_m",
                 "process.gap_current_a", "solver.rtol", "friction.enabled"):
        assert names[path].kind == "parameter"
    assert names["controller.kp_v_per_m"].unit == "V/m" and names["motor.armature_resistance_ohm"].unit == "Ohm"
    assert "pulse.seed" not in names and "controller.kind" not in names  # the average process; a choice
    assert names["servo_reference_voltage_v"].kind == "input"
    assert names["gap_m"].kind == "output" and names["amplifier_mode"].type == "integer"
    pulse = {v.name for v in FmuModel(preset.with_values({"process.model": "pulse"}), "edm").variables}
    assert {"pulse.seed", "flushing_time_s", "pulses_arc", "pulses_short", "removed_volume_m3"} <= pulse
    assert "pulse.flushing_time_s" not in pulse  # an input takes its role
    open_loop = {v.name for v in FmuModel(preset, "open-loop").variables}
    assert "voltage_command_v" in open_loop and not any(n.startswith("controller.") for n in open_loop)


def test_a_fixed_parameter_cannot_change_once_the_run_started(preset: SystemParams) -> None:
    model = FmuModel(preset, "open-loop")
    model.set("backlash.half_width_rad", 1e-3)  # before initialisation: fine
    model.initialise()
    with pytest.raises(ParameterError, match=r"^backlash.half_width_rad = 0.002 cannot change after initialisation"):
        model.set("backlash.half_width_rad", 2e-3)
    with pytest.raises(ParameterError, match=r"^do_step at t = 0.5 s is not allowed: the FMU is at t = 0.0 s"):
        model.do_step(0.5, 1e-4)


@pytest.mark.parametrize(("torque_nm", "moves"), [(0.9 * 10 * 0.003, False), (1.1 * 10 * 0.003, True)])
def test_a_disturbance_torque_moves_the_resting_screw_only_beyond_breakaway(
    preset: SystemParams, torque_nm: float, moves: bool
) -> None:
    """Rigid gear (ratio 10), no voltage: the screw-side torque reaches the motor divided by
    the ratio and must exceed the breakaway torque, 3 mN·m, before the stuck shaft slips."""
    params = preset.with_values({"backlash.enabled": False, "dead_zone.enabled": False})
    model = FmuModel(params, "open-loop")
    model.set("voltage_command_v", 0.0)
    model.set("disturbance_torque_nm", torque_nm)
    model.initialise()
    for k in range(20):
        model.do_step(k * 1e-4, 1e-4)
    travel_m = params.experiment.initial_electrode_position_m - float(model.get("electrode_position_m"))
    if moves:
        assert travel_m > 1e-9 and model.get("friction_mode") == 1  # sliding +: towards the workpiece
    else:
        assert travel_m == 0.0 and model.get("friction_mode") == 3  # stuck, exactly


def test_without_a_shared_libpython_the_export_warns_with_the_loader_error(
    preset: SystemParams, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    sentence = libpython_problem(enable_shared=0)
    assert sentence is not None and sentence.count(". ") == 0 and "undefined symbol: _Py_NoneStruct" in sentence
    assert libpython_problem(enable_shared=1) is None
    if _MISSING:
        pytest.skip(f"FMU export needs {', '.join(_MISSING)}")
    monkeypatch.setattr("edmsim.fmu.libpython_problem", lambda: sentence)
    with pytest.warns(FmuWarning, match="no shared libpython"):
        assert export_fmu(preset, "open-loop", tmp_path / "open.fmu").is_file()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--fmi", "4"], "Invalid value for '--fmi': '4' is not one of '2', '3'."),
        (["--experiment", "wire"], "Invalid value for '--experiment': 'wire' is not one of"),
        (["--out", "servo.zip"], "out = 'servo.zip' is not allowed: an FMU's file name ends in .fmu."),
    ],
)
def test_export_fmu_refuses_bad_options_in_one_sentence(args: list[str], message: str, tmp_path: Path) -> None:
    full = ["export-fmu", "--out", str(tmp_path / "x.fmu"), *args]
    result = CliRunner().invoke(cli, full)
    assert result.exit_code != 0 and message in result.output
    assert result.output.count("\n") == 1 and not (tmp_path / "x.fmu").exists()


@needs_fmu_tools
def test_export_fmu_writes_the_fmu_and_says_so(tmp_path: Path) -> None:
    out = tmp_path / "deep" / "edm.fmu"
    result = CliRunner().invoke(cli, ["export-fmu", "--experiment", "edm", "--fmi", "3", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert f"Wrote {out}: FMI 3.0 co-simulation FMU of the edm experiment" in result.output
    assert out.is_file() and not out.with_name("edm.fmu.part").exists()
