"""Calibration (``edmsim.studies.fit``): least squares recovers known plant parameters from
noisy synthetic traces within the uncertainty it reports, flags a parameter the data cannot
see, the target search finds the analytic answer and reports targets that cannot hold
together, the files it writes are accepted by ``simulate --config``, and bad specs are
refused in one sentence."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from edmsim import ParameterError, lee2016, load_config, simulate
from edmsim.cli import main
from edmsim.simulation.batch import simulate_batch
from edmsim.studies.fit import (
    TraceFit,
    fit_targets,
    fit_traces,
    parse_fit_spec,
    run_fit,
    simulate_data_set,
    target_report,
)
from edmsim.studies.fit.output import summary

TRUTH = {
    "friction.coulomb_torque_nm": 2.5e-3,
    "backlash.half_width_rad": 2.0e-3,
    "dead_zone.half_width_v": 0.5,
    "motor.torque_constant_nm_per_a": 0.030,
}
SHORT = {"experiment.servo_duration_s": 0.06, "experiment.open_loop_duration_s": 0.04, "solver.output_interval_s": 1e-4}
SIGNALS = {
    "servo": ["electrode_position_m", "motor_angle_rad", "current_a"],
    "open-loop": ["motor_speed_rad_s", "current_a"],
}
RANGES = {
    "friction.coulomb_torque_nm": {"low": 5e-4, "high": 1e-2, "scale": "log"},
    "backlash.half_width_rad": {"low": 2e-4, "high": 5e-3, "scale": "log"},
    "dead_zone.half_width_v": {"low": 0.05, "high": 2.0},
    "motor.torque_constant_nm_per_a": {"low": 0.01, "high": 0.06},
    "friction.breakaway_torque_nm": {"value": 4e-3},
}


@pytest.fixture(scope="module")
def traces(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Noisy servo and open-loop traces of the nonlinear plant with TRUTH (noise 1 % of each
    signal's spread, seed 1), as CSV files an experimenter would record."""
    folder = tmp_path_factory.mktemp("traces")
    truth = lee2016().with_values(SHORT).with_values(TRUTH).with_values({"friction.breakaway_torque_nm": 4e-3})
    rng = np.random.default_rng(1)
    for experiment, signals in SIGNALS.items():
        run = simulate(truth, experiment, "nonlinear")
        table = pd.DataFrame({"time_s": run.time_s})
        for s in signals:
            table[s] = run[s] + rng.normal(0.0, 0.01 * np.std(run[s]), run.time_s.size)
        table.to_csv(folder / f"{experiment}.csv", index=False)
    return folder


def _traces_doc(parameters: dict[str, Any] = RANGES) -> dict[str, Any]:
    return {
        "base": SHORT,
        "parameters": parameters,
        "data": [{"file": f"{e}.csv", "experiment": e, "signals": s} for e, s in SIGNALS.items()],
    }


def test_least_squares_recovers_friction_backlash_dead_zone_and_kt_within_three_standard_errors(traces: Path) -> None:
    """From a start at the preset (Coulomb 2.0 mN m, backlash 1.75 mrad, dead zone 0.3 V,
    Kt 0.0274), every free parameter ends within 3 reported standard errors of the value that
    made the data and inside its 95 % profile interval, each is identifiable, the Jacobian's
    step check agrees, and the estimated noise is the 1 % put in (so χ²/dof is no test)."""
    fit = fit_traces(parse_fit_spec(_traces_doc(), root=traces))
    for path, truth in TRUTH.items():
        assert fit.identifiable[path] and not fit.at_bound[path]
        assert 0.0 < fit.standard_errors[path] < 0.01 * truth
        assert abs(fit.values[path] - truth) <= 3.0 * fit.standard_errors[path], path
        low, high = fit.intervals[path] or (math.nan, math.nan)
        assert low <= truth <= high, path
        assert fit.step_disagreement[path] < 0.1, path
    assert fit.goodness.expected is None and "not a test" in fit.goodness.note
    spread = pd.read_csv(traces / "servo.csv")["electrode_position_m"].std()
    assert fit.noise[0]["electrode_position_m"] == pytest.approx(0.01 * spread, rel=0.1)
    assert np.all(np.abs(fit.correlation) <= 1.0 + 1e-12)
    assert np.allclose(fit.correlation, fit.correlation.T)


def test_a_parameter_the_data_cannot_see_is_flagged(traces: Path) -> None:
    """The gap current acts only in the EDM process, which the servo and open-loop runs do
    not have: its Jacobian column is zero, so it is flagged with an infinite standard error
    and a profile open over its whole range, while the friction fitted beside it stays
    identifiable; no drive command would inform it either, so none is suggested and a
    warning says it needs an experiment in which it acts."""
    parameters = {
        "friction.coulomb_torque_nm": RANGES["friction.coulomb_torque_nm"],
        "process.gap_current_a": {"low": 1.0, "high": 50.0},
    }
    doc = _traces_doc(parameters)
    doc["base"] = {
        **SHORT,
        **{p: v for p, v in TRUTH.items() if p != "friction.coulomb_torque_nm"},
        "friction.breakaway_torque_nm": 4e-3,
    }
    fit = fit_traces(parse_fit_spec(doc, root=traces))
    assert not fit.identifiable["process.gap_current_a"]
    assert fit.interval_closed["process.gap_current_a"] == (False, False)
    assert fit.intervals["process.gap_current_a"] == pytest.approx((1.0, 50.0))
    assert math.isinf(fit.standard_errors["process.gap_current_a"])
    assert fit.identifiable["friction.coulomb_torque_nm"]
    assert fit.singular_values[-1] < 1e-8 * fit.singular_values[0]
    assert fit.suggestion is None
    assert any(w.startswith("process.gap_current_a is not identifiable") and "in which it acts" in w
               for w in fit.warnings)


OPEN_LOOP = {"experiment.open_loop_duration_s": 0.2, "solver.output_interval_s": 1e-4}


def _voltage_for_speed(speed_rad_s: float) -> float:
    """The step voltage whose linear steady speed is ``speed_rad_s``: eqs. (1)-(2) at rest,
    U = omega (R B_eq + Kt Ke) / Kt."""
    p = lee2016()
    m, d = p.motor, p.drivetrain
    b_eq = m.viscous_friction_nm_s_per_rad + d.screw_viscous_friction_nm_s_per_rad / d.gear_ratio**2
    kt, ke = m.torque_constant_nm_per_a, m.back_emf_constant_v_s_per_rad
    return speed_rad_s * (m.armature_resistance_ohm * b_eq + kt * ke) / kt


def test_target_search_finds_the_analytic_step_voltage() -> None:
    """A peak speed between 190 and 220 rad/s of the linear motor (a first-order response,
    run for 12 time constants) needs the voltage of eqs. (1)-(2) at those speeds; the best
    candidate lies there and the table says the target held."""
    doc = {
        "fit": {"generations": 12, "population": 10, "seed": 2},
        "base": OPEN_LOOP,
        "parameters": {"experiment.open_loop_voltage_v": {"low": 1.0, "high": 24.0}},
        "target": [{"value": "open-loop.linear.peak_velocity_rad_s", "low": 190.0, "high": 220.0, "near": 205.0}],
    }
    fit = fit_targets(parse_fit_spec(doc))
    voltage = fit.best_values["experiment.open_loop_voltage_v"]
    assert _voltage_for_speed(190.0) <= voltage <= _voltage_for_speed(220.0)
    assert fit.feasible
    assert bool(fit.feasibility()["holds at best"].iloc[0])


def test_targets_that_exclude_each_other_never_hold_together() -> None:
    """A peak speed below 150 rad/s and one above 200 rad/s of the same run: each holds for
    some candidates, never both, and the sensitivity of the speed to the voltage is +1."""
    doc = {
        "fit": {"generations": 3, "population": 10, "seed": 0},
        "base": OPEN_LOOP,
        "parameters": {"experiment.open_loop_voltage_v": {"low": 1.0, "high": 24.0}},
        "target": [
            {"value": "open-loop.linear.peak_velocity_rad_s", "high": 150.0},
            {"value": "open-loop.linear.peak_velocity_rad_s", "low": 200.0},
        ],
    }
    fit = fit_targets(parse_fit_spec(doc))
    table = fit.feasibility()
    assert not fit.feasible
    assert table["held (% of candidates)"].min() > 0.0
    assert table.loc[1, "with 2"] == 0 and table.loc[2, "with 1"] == 0
    assert fit.sensitivity().iloc[0]["experiment.open_loop_voltage_v"] == pytest.approx(1.0)


def test_groups_hold_when_all_their_targets_hold_among_admissible_candidates() -> None:
    """Group "band" (peak speed in 150-250 rad/s, as two targets) and group "fast" (above
    200 rad/s, sharing the lower target) under a constraint on the peak speed that eqs.
    (1)-(2) turn into "step at most 20 V": the admissible candidates are exactly those with
    a step up to 20 V, and a group holds exactly where all its targets hold."""
    doc = {"fit": {"generations": 3, "population": 10, "seed": 1}, "base": OPEN_LOOP,
           "parameters": {"experiment.open_loop_voltage_v": {"low": 1.0, "high": 24.0}},
           "target": [{"value": "open-loop.linear.peak_velocity_rad_s", "low": 150.0, "group": ["band", "fast"]},
                      {"value": "open-loop.linear.peak_velocity_rad_s", "high": 250.0, "group": "band"},
                      {"value": "open-loop.linear.peak_velocity_rad_s", "low": 200.0, "group": "fast"},
                      {"value": "open-loop.linear.peak_velocity_rad_s", "high": 20.0 / _voltage_for_speed(1.0),
                       "constraint": True}]}
    fit = fit_targets(parse_fit_spec(doc))
    held, ok = fit.held(), fit.admissible()
    assert list(held.columns) == ["band", "fast", doc["target"][3]["value"]]
    voltage = fit.history["experiment.open_loop_voltage_v"].to_numpy()
    assert np.array_equal(ok, voltage <= 20.0 + 1e-6)
    h = fit.history
    assert np.array_equal(held["band"], h["holds_0"] & h["holds_1"])
    groups = fit.groups().set_index("group")
    assert list(groups.index) == ["band", "fast"]
    assert groups.loc["band", "held (% of admissible)"] == pytest.approx(100.0 * held["band"][ok].mean())
    assert "## Groups" in target_report(fit)


def test_cli_writes_a_fitted_set_that_simulate_accepts(traces: Path, tmp_path: Path) -> None:
    """``edmsim fit`` on a spec file: fitted.toml loads with the fitted values, fit.json has
    each parameter's interval with its level, the linearised standard errors, correlations,
    goodness of fit and the global stage, fit.md and fit.png exist; the printout names each
    value with its interval."""
    import tomli_w

    doc = _traces_doc(
        {
            "friction.coulomb_torque_nm": RANGES["friction.coulomb_torque_nm"],
            "motor.torque_constant_nm_per_a": RANGES["motor.torque_constant_nm_per_a"],
        }
    )
    doc["base"] = {
        **SHORT,
        "friction.breakaway_torque_nm": 4e-3,
        "backlash.half_width_rad": 2.0e-3,
        "dead_zone.half_width_v": 0.5,
    }
    for entry in doc["data"]:
        entry["file"] = str(traces / entry["file"])
    spec = tmp_path / "fit.toml"
    spec.write_text(tomli_w.dumps(doc), encoding="utf-8")
    result = CliRunner().invoke(main, ["fit", str(spec), "--out", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    assert "friction.coulomb_torque_nm = 2.5" in result.output and "mN·m" in result.output
    fitted = load_config(tmp_path / "out" / "fitted.toml")
    report = json.loads((tmp_path / "out" / "fit.json").read_text(encoding="utf-8"))
    assert fitted.friction.coulomb_torque_nm == report["parameters"]["friction.coulomb_torque_nm"]["value"]
    assert report["correlation"]["names"] == ["friction.coulomb_torque_nm", "motor.torque_constant_nm_per_a"]
    entry = report["parameters"]["friction.coulomb_torque_nm"]
    assert entry["interval"][0] < entry["value"] < entry["interval"][1] and entry["interval_level"] == 0.95
    assert entry["identifiable"] and entry["standard_error_linearised"] > 0.0
    assert report["goodness"]["sigma_known"] is False and report["warning"] is None
    assert report["starts"]["agreeing"] >= 1 and report["evaluations"] <= report["max_evaluations"]
    assert report["suggestion"] is None
    assert (tmp_path / "out" / "fit.png").stat().st_size > 0
    assert "## Global stage" in (tmp_path / "out" / "fit.md").read_text(encoding="utf-8")
    assert "95% profile-likelihood intervals" in result.output


def test_a_factor_of_another_parameter_keeps_breakaway_above_coulomb() -> None:
    """``times`` searches the breakaway torque as a multiple of the Coulomb torque (a
    stiction ratio), so every candidate is a valid friction block."""
    spec = parse_fit_spec(
        {
            "parameters": {
                "friction.coulomb_torque_nm": {"low": 1e-3, "high": 5e-3},
                "friction.breakaway_torque_nm": {"low": 1.1, "high": 2.0, "times": "friction.coulomb_torque_nm"},
            },
            "target": [{"value": "open-loop.nonlinear.peak_velocity_rad_s", "low": 1.0}],
        }
    )
    params = spec.candidate([5e-3, 1.5])
    assert params.friction.breakaway_torque_nm == pytest.approx(7.5e-3)
    assert spec.start()[1] == pytest.approx(1.5)  # the preset's 3.0 / 2.0 mN m


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ({"parameters": {"friction.coulomb_torque_nm": {"low": 1e-3, "high": 2e-3}}}, "needs either"),
        ({"parameters": {}, "target": [{"value": "edm.linear.iae_m_s", "low": 1.0}]}, "no free parameter"),
        (
            {
                "parameters": {"friction.coulomb_torque_nm": {"low": 1e-3, "high": 2e-3}},
                "target": [{"value": "edm.linear.bogus_s", "low": 1.0}],
            },
            "'bogus_s' is not a metric",
        ),
        (
            {
                "parameters": {"friction.coulomb_torque_nm": {"low": 1e-3, "high": 2e-3}},
                "target": [{"value": "servo.linear.time_to_level_s", "low": 1.0}],
            },
            "'time_to_level_s' is not a metric of the 'servo' runs",
        ),
        (
            {
                "parameters": {"friction.coulomb_torque_nm": {"low": 1e-3, "high": 2e-3}},
                "target": [{"value": "edm.linear.iae_m_s + 1", "low": 1.0}],
            },
            "is not allowed: write EXPERIMENT.MODEL.METRIC",
        ),
        (
            {
                "parameters": {"friction.coulomb_torque_nm": {"low": 1e-3, "high": 2e-3}},
                "target": [{"value": "edm.linear.iae_m_s", "low": -1.0}],
            },
            "it must be > 0",
        ),
        (
            {
                "parameters": {"friction.coulomb_torque_nm": {"low": 1e-3, "high": 2e-3}},
                "target": [{"value": "edm.linear.iae_m_s"}],
            },
            "needs 'low', 'high' or 'near'",
        ),
        (
            {
                "parameters": {"solver.rtol": {"low": 1e-9, "high": 1e-6}},
                "target": [{"value": "edm.linear.iae_m_s", "low": 1.0}],
            },
            "cannot be tuned",
        ),
        (
            {
                "fit": {"generations": 0},
                "parameters": {"friction.coulomb_torque_nm": {"low": 1e-3, "high": 2e-3}},
                "target": [{"value": "edm.linear.iae_m_s", "low": 1.0}],
            },
            "fit.generations = 0",
        ),
        (
            {
                "parameters": {"friction.coulomb_torque_nm": {"low": 1e-3, "high": 2e-3}},
                "data": [{"file": "missing.csv", "signals": ["electrode_position_m"]}],
            },
            "cannot read the trace table",
        ),
        (
            {
                "parameters": {"friction.coulomb_torque_nm": {"low": 1e-3, "high": 2e-3}},
                "data": [{"file": "servo.csv", "signals": ["gap_m"]}],
            },
            "'gap_m' is not a signal of the 'servo' experiment",
        ),
        (
            {
                "parameters": {"friction.coulomb_torque_nm": {"low": 1e-3, "high": 2e-3}},
                "data": [{"file": "servo.csv", "signals": ["motor_speed_rad_s"]}],
            },
            "has no column 'motor_speed_rad_s'",
        ),
        (
            {
                "fit": {"interval_level": 1.5},
                "parameters": {"friction.coulomb_torque_nm": {"low": 1e-3, "high": 2e-3}},
                "data": [{"file": "servo.csv", "signals": ["electrode_position_m"]}],
            },
            "fit.interval_level = 1.5 is not allowed",
        ),
        (
            {
                "fit": {"starts": -1},
                "parameters": {"friction.coulomb_torque_nm": {"low": 1e-3, "high": 2e-3}},
                "data": [{"file": "servo.csv", "signals": ["electrode_position_m"]}],
            },
            "fit.starts = -1 is not allowed",
        ),
        (
            {
                "parameters": {"friction.coulomb_torque_nm": {"low": 1e-3, "high": 2e-3}},
                "data": [{"file": "servo.csv", "experiment": "command", "signals": ["electrode_position_m"]}],
            },
            "has no column 'voltage_cmd_v'",
        ),
        (
            {
                "parameters": {"friction.coulomb_torque_nm": {"low": 1e-3, "high": 2e-3}},
                "data": [{"file": "servo.csv", "experiment": "command", "signals": ["voltage_cmd_v"]}],
            },
            "'voltage_cmd_v' is not a signal of the 'command' experiment",
        ),
        (
            {
                "base": {"experiment.servo_duration_s": 0.03},
                "parameters": {"friction.coulomb_torque_nm": {"low": 1e-3, "high": 2e-3}},
                "data": [{"file": "servo.csv", "signals": ["electrode_position_m"]}],
            },
            "beyond the experiment's duration",
        ),
    ],
)
def test_bad_spec_input_is_one_sentence(doc: dict[str, Any], message: str, traces: Path) -> None:
    with pytest.raises(ParameterError, match=message) as err:
        parse_fit_spec(doc, "spec.toml", root=traces)
    text = str(err.value)
    assert text.startswith("spec.toml: ") and "\n" not in text and text.endswith(".")


EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_the_example_specs_parse(tmp_path: Path) -> None:
    """examples/fit_lee2016_findings.toml parses with its 17 targets and every range, and
    examples/fit_servo_traces.toml reads a trace as `edmsim simulate` writes it."""
    findings = parse_fit_spec(tomllib.loads((EXAMPLES / "fit_lee2016_findings.toml").read_text("utf-8")))
    assert len(findings.targets) == 17
    assert findings.times == {"friction.breakaway_torque_nm": "friction.coulomb_torque_nm"}
    run = simulate(lee2016().with_values({"solver.output_interval_s": 1e-4}), "servo", "nonlinear")
    run.to_csv(tmp_path / "measured" / "traces" / "servo_nonlinear.csv")
    doc = tomllib.loads((EXAMPLES / "fit_servo_traces.toml").read_text("utf-8"))
    (tmp_path / "examples").mkdir()
    spec = parse_fit_spec(doc, root=tmp_path / "examples")
    assert spec.data[0].time_s.size == run.time_s.size
    assert spec.fixed == {"motor.back_emf_constant_v_s_per_rad": 0.0274}


def test_the_findings_time_targets_read_the_level_metric() -> None:
    """F6 of the findings spec is the ratio of the EDM runs' ``time_to_level_s`` metric (the
    gap's first crossing of 17.5 µm, Fig. 12) as a single run computes it, with gains at
    which both models get there."""
    findings = parse_fit_spec(tomllib.loads((EXAMPLES / "fit_lee2016_findings.toml").read_text("utf-8")))
    timed = [t for t in findings.targets if any(metric == "time_to_level_s" for *_, metric in t.terms)]
    assert [t.value for t in timed] == ["edm.nonlinear.time_to_level_s / edm.linear.time_to_level_s"]
    params = findings.base.with_values({"controller.kp_v_per_m": 1e6})
    tables = {(e, m): simulate_batch([params], e, m) for _, e, m, _ in timed[0].terms}
    times = [simulate(params, e, m).metrics["time_to_level_s"] for _, e, m, _ in timed[0].terms]
    assert all(isinstance(t, float) and 0.0 < t < params.experiment.edm_duration_s for t in times)
    assert timed[0].evaluate(tables, 0) == pytest.approx(times[0] / times[1], rel=1e-12)


def test_cli_refuses_a_bad_spec_in_one_sentence(tmp_path: Path) -> None:
    spec = tmp_path / "bad.toml"
    spec.write_text('[parameters]\n"friction.coulomb_torque_nm" = { low = 1e-3, high = 2e-3 }\n', encoding="utf-8")
    result = CliRunner().invoke(main, ["fit", str(spec), "--out", str(tmp_path / "out")])
    assert result.exit_code == 1
    assert result.output.startswith("Error: ") and result.output.count("\n") == 1
    assert "needs either [[data]]" in result.output and not (tmp_path / "out").exists()


# --- issue 17: the optimum and honest uncertainty --------------------------------------------------------
USER_RANGES: dict[str, dict[str, Any]] = {
    "motor.armature_resistance_ohm": {"low": 0.5, "high": 20.0, "scale": "log"},
    "friction.coulomb_torque_nm": {"low": 1e-5, "high": 1e-2, "scale": "log"},
    "friction.breakaway_torque_nm": {"low": 1.0, "high": 3.0, "times": "friction.coulomb_torque_nm"},
    "friction.stribeck_velocity_rad_s": {"low": 0.01, "high": 30.0, "scale": "log"},
    "backlash.half_width_rad": {"low": 1e-4, "high": 1e-2, "scale": "log"},
}
USER_BASE = {
    "experiment.servo_duration_s": 0.1, "experiment.open_loop_duration_s": 0.1, "solver.output_interval_s": 1e-4,
}
USER_SIGNALS = {"open-loop": ["current_a", "motor_speed_rad_s"], "servo": ["electrode_position_m"]}


def _plant(truth: dict[str, float], base: dict[str, float]) -> Any:
    values = dict(truth)
    values["friction.breakaway_torque_nm"] *= truth["friction.coulomb_torque_nm"]
    return lee2016().with_values(base).with_values(values)


@pytest.fixture(scope="module")
def user_traces(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any], dict[str, float]]:
    """The user's experiments on a secret plant, integrated more finely than the fit does
    (rows every 10 µs, tolerances 100 times tighter, every tenth row kept): the open-loop
    12 V step (current, speed) and the servo step (position), noise 1 % of each signal's
    spread, given as sigma. The plant (each parameter uniform in the middle 80 % of its
    range, in search coordinates) and the noise are draw 18 of a sweep of 24 in which the
    earlier fit (one SciPy least squares from the preset, relative difference steps) failed
    on 4: here it ended at χ²/dof = 13.5 with the backlash 2 350 standard errors off.
    Returns the folder, the fit spec and the truth (the breakaway as its factor)."""
    folder = tmp_path_factory.mktemp("user")
    rng = np.random.default_rng(18)
    truth = {}
    for path, r in USER_RANGES.items():
        u = rng.uniform(0.1, 0.9)
        low, high = (math.log10(r["low"]), math.log10(r["high"])) if "scale" in r else (r["low"], r["high"])
        truth[path] = 10.0 ** (low + u * (high - low)) if "scale" in r else low + u * (high - low)
    fine = _plant(truth, USER_BASE).with_values(
        {"solver.output_interval_s": 1e-5, "solver.rtol": 1e-10, "solver.atol": 1e-11}
    )
    data = []
    for experiment, signals in USER_SIGNALS.items():
        run = simulate(fine, experiment, "nonlinear")
        table = pd.DataFrame({"time_s": run.time_s[::10]})
        sigma = {s: 0.01 * float(np.std(run[s][::10])) for s in signals}
        for s in signals:
            table[s] = run[s][::10] + rng.normal(0.0, sigma[s], table["time_s"].size)
        table.to_csv(folder / f"{experiment}.csv", index=False)
        data.append({"file": f"{experiment}.csv", "experiment": experiment, "signals": signals, "sigma": sigma})
    return folder, {"base": USER_BASE, "parameters": USER_RANGES, "data": data}, truth


def _chi2_at(spec: Any, params: Any) -> float:
    """χ² of ``spec``'s data (given sigmas) at the parameter set ``params``."""
    total = 0.0
    for d in spec.data:
        model = simulate_data_set(params, d, spec.model)
        total += sum(float(np.sum(((model[s] - y) / d.sigma[s]) ** 2)) for s, y in d.signals.items())
    return total


def test_a_local_fit_from_the_preset_stalls_where_the_global_stage_reaches_the_truths_cost(
    user_traces: tuple[Path, dict[str, Any], dict[str, float]],
) -> None:
    """The issue's failure and its fix on the user's five-parameter problem. Least squares
    from the preset alone (``starts = 0``, ``refine = 0``: the earlier method) ends in a
    local minimum: χ²/dof far above its 95 % range for the given noise, and the fit says so
    in its warning. With the global stage the fit reaches at least the χ² of the plant that
    made the data, χ²/dof lies in its range, every profile interval covers the truth, and
    the two friction parameters the steps cannot fix are reported not identifiable (their
    profiles stay open), not as values with tiny errors."""
    folder, doc, truth = user_traces
    local_only = {"starts": 0, "refine": 0, "max_evaluations": 400}
    stalled = fit_traces(parse_fit_spec({**doc, "fit": local_only}, root=folder))
    g = stalled.goodness
    assert g.expected is not None and g.reduced_chi2 > 3.0 * g.expected[1]
    assert stalled.warnings[0].startswith("The model does not explain the data: χ²/dof =")
    fit = fit_traces(parse_fit_spec(doc, root=folder))
    assert fit.goodness.chi2 <= _chi2_at(fit.spec, _plant(truth, USER_BASE)) + 0.5
    expected = fit.goodness.expected
    assert expected is not None and expected[0] <= fit.goodness.reduced_chi2 <= expected[1]
    assert f"expected in [{expected[0]:.4g}, {expected[1]:.4g}]" in fit.goodness.note
    assert fit.goodness.warning is None and fit.budget_exhausted is None
    for path, value in truth.items():
        interval = fit.intervals[path]
        assert interval is not None and interval[0] <= value <= interval[1], path
    assert {p for p, ok in fit.identifiable.items() if not ok} == {
        "friction.breakaway_torque_nm", "friction.stribeck_velocity_rad_s"
    }
    assert not any(fit.interval_closed["friction.stribeck_velocity_rad_s"])
    assert 1 <= fit.starts_agreeing < len(fit.starts)  # the preset's start is not among those that reached it
    assert not fit.starts[0].agrees and fit.starts[0].label == "base point"


def test_a_parameter_near_its_lower_bound_gets_the_same_standard_error_as_in_mid_range(traces: Path) -> None:
    """The Jacobian's step is absolute in the unit cube of the ranges: Coulomb friction fitted
    alone (the one-parameter profile) with the truth 1.1 % of a linear range (5 standard
    errors) above its lower bound has the linearised standard error it has in the middle of
    a range of the same width (a step relative to the coordinate, SciPy's ``diff_step``,
    would be 45 times smaller there and drown in the solver's noise); its profile interval
    is closed and covers the truth in both."""
    base = {**SHORT, **{p: v for p, v in TRUTH.items() if p != "friction.coulomb_torque_nm"},
            "friction.breakaway_torque_nm": 4e-3}
    fits = []
    for low in (2.45e-3, 0.25e-3):  # truth 2.5 mN m: 0.05 mN m above the bound, or mid-range
        doc = _traces_doc({"friction.coulomb_torque_nm": {"low": low, "high": low + 4.5e-3}})
        fits.append(fit_traces(parse_fit_spec({**doc, "base": base}, root=traces)))
    near, middle = (f.standard_errors["friction.coulomb_torque_nm"] for f in fits)
    assert near == pytest.approx(middle, rel=0.05)
    for f in fits:
        low, high = f.intervals["friction.coulomb_torque_nm"] or (math.nan, math.nan)
        assert f.interval_closed["friction.coulomb_torque_nm"] == (True, True) and low <= 2.5e-3 <= high
        assert f.step_disagreement["friction.coulomb_torque_nm"] < 0.01


def test_each_data_set_informs_only_the_parameters_its_experiment_has(traces: Path) -> None:
    """Fisher information per data set: the open-loop step voltage acts only in the open-loop
    run and the PID gain only in the servo run, so each has all its information (share 1)
    from its own experiment and none from the other, whose standard error alone is infinite."""
    doc = _traces_doc({
        "experiment.open_loop_voltage_v": {"low": 6.0, "high": 18.0},
        "controller.kp_v_per_m": {"low": 1e5, "high": 4e5, "scale": "log"},
    })
    doc["base"] = {**SHORT, **TRUTH, "friction.breakaway_torque_nm": 4e-3}
    fit = fit_traces(parse_fit_spec(doc, root=traces))
    servo, open_loop = fit.information  # the data sets in the order of SIGNALS
    assert open_loop["experiment.open_loop_voltage_v"]["share"] == pytest.approx(1.0, abs=1e-12)
    assert servo["controller.kp_v_per_m"]["share"] == pytest.approx(1.0, abs=1e-12)
    assert math.isinf(servo["experiment.open_loop_voltage_v"]["standard_error_alone"])
    assert math.isinf(open_loop["controller.kp_v_per_m"]["standard_error_alone"])
    assert open_loop["experiment.open_loop_voltage_v"]["standard_error_alone"] == pytest.approx(
        fit.standard_errors["experiment.open_loop_voltage_v"], rel=1e-9
    )


def test_max_evaluations_counts_every_simulation_of_the_fit(traces: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every simulation counts against ``max_evaluations``: global stage, least squares,
    Jacobians, the step check, profiles and the suggestion together stay within it (each
    evaluation simulates both data sets once), the count reported is the count made, and a
    budget that runs out is reported with the stage where it did."""
    from edmsim.studies.fit import problem as trace_module

    calls = []
    real = trace_module.simulate_data_set
    monkeypatch.setattr(trace_module, "simulate_data_set", lambda *a: calls.append(a[1].experiment) or real(*a))
    valid = {**RANGES, "friction.coulomb_torque_nm": {"low": 5e-4, "high": 4e-3, "scale": "log"}}  # below breakaway
    doc = {**_traces_doc(valid), "fit": {"max_evaluations": 300}}
    fit = fit_traces(parse_fit_spec(doc, root=traces))
    assert len(calls) == 2 * fit.evaluations and fit.evaluations <= 300
    assert fit.budget_exhausted is not None
    assert any("ran out during" in w and "fit.max_evaluations = 300" in w for w in fit.warnings)
    unprofiled = [p for p, interval in fit.intervals.items() if interval is None]
    assert unprofiled  # the budget ran out before some profile
    printed = summary(fit, Path("out")).splitlines()
    for path in unprofiled:  # no profile, no verdict: not "not identifiable from these data"
        line = next(x for x in printed if x.strip().startswith(f"{path} ="))
        assert "not known: no profile (budget)" in line and "not identifiable" not in line
    with pytest.raises(ParameterError, match=r"fit.max_evaluations = 17 is too small"):
        fit_traces(parse_fit_spec({**doc, "fit": {"max_evaluations": 17}}, root=traces))


def test_the_target_search_stops_at_max_evaluations() -> None:
    """Targets count candidates: the search stops before the generation that would pass the
    budget and says so."""
    doc = {
        "fit": {"generations": 12, "population": 10, "seed": 2, "max_evaluations": 35},
        "base": OPEN_LOOP,
        "parameters": {"experiment.open_loop_voltage_v": {"low": 1.0, "high": 24.0}},
        "target": [{"value": "open-loop.linear.peak_velocity_rad_s", "low": 190.0, "high": 220.0}],
    }
    fit = fit_targets(parse_fit_spec(doc))
    assert fit.budget_exhausted and len(fit.history) == 31  # the start, then three generations of 10
    assert "stopped at the evaluation budget" in target_report(fit)


COMMAND_BASE = {**USER_BASE, "solver.output_interval_s": 5e-4}
COMMAND_TRUTH = {
    "motor.armature_resistance_ohm": 2.3488,
    "friction.coulomb_torque_nm": 1.0514e-3,
    "friction.breakaway_torque_nm": 1.6490,  # times Coulomb
    "friction.stribeck_velocity_rad_s": 1.5,
    "backlash.half_width_rad": 5.6452e-3,
}


def test_the_suggested_command_makes_the_breakaway_identifiable(tmp_path: Path) -> None:
    """Experiment design: from the steps alone (R and backlash fixed) the breakaway ratio is
    not identifiable and the fit suggests a triangle of the drive command; recording that
    command on the plant (simulated from the truth with the noise the suggestion assumed)
    and fitting again makes the breakaway identifiable, with an interval less than half as
    wide as the steps' alone (as the suggestion's information predicted) and the truth within
    reach of it, at a χ² no higher than the truth's."""
    plant = _plant(COMMAND_TRUTH, COMMAND_BASE)
    rng = np.random.default_rng(3)
    data = []
    for experiment, signals in USER_SIGNALS.items():
        run = simulate(plant, experiment, "nonlinear")
        table = pd.DataFrame({"time_s": run.time_s})
        sigma = {s: 0.01 * float(np.std(run[s])) for s in signals}
        for s in signals:
            table[s] = run[s] + rng.normal(0.0, sigma[s], run.time_s.size)
        table.to_csv(tmp_path / f"{experiment}.csv", index=False)
        data.append({"file": f"{experiment}.csv", "experiment": experiment, "signals": signals, "sigma": sigma})
    fixed = {p: {"value": COMMAND_TRUTH[p]} for p in ("motor.armature_resistance_ohm", "backlash.half_width_rad")}
    free = {p: USER_RANGES[p] for p in ("friction.coulomb_torque_nm", "friction.breakaway_torque_nm",
                                        "friction.stribeck_velocity_rad_s")}
    doc = {"base": COMMAND_BASE, "parameters": {**free, **fixed}, "data": data}
    import tomli_w

    (tmp_path / "spec.toml").write_text(tomli_w.dumps(doc), encoding="utf-8")
    steps = run_fit(tmp_path / "spec.toml", tmp_path / "out", progress=False)
    assert isinstance(steps, TraceFit) and not steps.identifiable["friction.breakaway_torque_nm"]
    suggestion = steps.suggestion
    assert suggestion is not None and "friction.breakaway_torque_nm" in suggestion.parameters
    path = "friction.breakaway_torque_nm"
    assert suggestion.standard_errors_with[path] < 0.1 * suggestion.standard_errors_now[path]
    from edmsim.studies.fit.spec import DataSet

    command = pd.read_csv(tmp_path / "out" / "suggested_command.csv")  # what the user plays on the drive
    time_s, command_v = command["time_s"].to_numpy(), command["voltage_cmd_v"].to_numpy()
    draft = DataSet("", "command", time_s, dict.fromkeys(suggestion.signals, time_s),
                    dict.fromkeys(suggestion.signals), {}, command_v)
    clean = simulate_data_set(plant, draft, "nonlinear")
    for s in suggestion.signals:
        command[s] = clean[s] + rng.normal(0.0, suggestion.sigma[s], time_s.size)
    command.to_csv(tmp_path / "measured_command.csv", index=False)
    snippet = tomllib.loads((tmp_path / "out" / "suggested_data.toml").read_text(encoding="utf-8"))
    both = fit_traces(parse_fit_spec({**doc, "data": [*data, *snippet["data"]]}, root=tmp_path))
    interval, value = both.intervals[path], both.values[path]
    assert both.identifiable[path] and interval is not None
    before = steps.intervals[path]
    assert before is not None and interval[1] - interval[0] < 0.5 * (before[1] - before[0])
    # one seed: a 95 % interval may miss (the recovery check tallies coverage); a miss beyond
    # 2.5 half-widths (4.9 standard errors) would be the method's fault
    half = value - interval[0] if COMMAND_TRUTH[path] < value else interval[1] - value
    assert abs(COMMAND_TRUTH[path] - value) <= 2.5 * half
    goodness = both.goodness
    assert goodness.expected is not None and goodness.reduced_chi2 <= goodness.expected[1]
    assert goodness.chi2 <= _chi2_at(both.spec, plant)  # the optimum, not a local minimum above the truth


def test_a_constant_command_reproduces_the_open_loop_step(tmp_path: Path) -> None:
    """The ``command`` experiment (the drive under a recorded command, held from row to row)
    with 12 V from t = 0 is the open-loop experiment's 12 V step: speed and current agree to
    the solver's tolerance, though the command run restarts the integrator at every row."""
    params = lee2016().with_values({"experiment.open_loop_duration_s": 0.02, "solver.output_interval_s": 1e-4})
    run = simulate(params, "open-loop", "nonlinear")
    table = pd.DataFrame({"time_s": run.time_s, "voltage_cmd_v": np.full(run.time_s.size, 12.0),
                          "motor_speed_rad_s": run["motor_speed_rad_s"], "current_a": run["current_a"]})
    table.to_csv(tmp_path / "command.csv", index=False)
    spec = parse_fit_spec({"base": {"solver.output_interval_s": 1e-4},
                           "parameters": {"friction.coulomb_torque_nm": {"low": 1e-3, "high": 3e-3}},
                           "data": [{"file": "command.csv", "experiment": "command",
                                     "signals": ["motor_speed_rad_s", "current_a"]}]}, root=tmp_path)
    model = simulate_data_set(params, spec.data[0], "nonlinear")
    for s in ("motor_speed_rad_s", "current_a"):
        assert np.max(np.abs(model[s] - run[s])) <= 1e-5 * np.max(np.abs(run[s])), s
    table["time_s"] = table["time_s"] ** 1.1  # no longer evenly spaced
    table.to_csv(tmp_path / "command.csv", index=False)
    with pytest.raises(ParameterError, match="must start at t = 0 and be evenly spaced"):
        parse_fit_spec({"parameters": {"friction.coulomb_torque_nm": {"low": 1e-3, "high": 3e-3}},
                        "data": [{"file": "command.csv", "experiment": "command", "signals": ["current_a"]}]},
                       root=tmp_path)


def test_noise_levels_given_too_large_fail_the_chi2_test_from_below(traces: Path) -> None:
    """Sigmas ten times the noise that is in the data make χ²/dof about 1/100, far below its
    95 % range: the fit says the given noise levels are too large (its intervals too wide)."""
    doc = _traces_doc({"friction.coulomb_torque_nm": RANGES["friction.coulomb_torque_nm"]})
    doc["base"] = {**SHORT, **{p: v for p, v in TRUTH.items() if p != "friction.coulomb_torque_nm"},
                   "friction.breakaway_torque_nm": 4e-3}
    for entry in doc["data"]:
        table = pd.read_csv(traces / entry["file"])
        entry["sigma"] = {s: 0.1 * float(table[s].std()) for s in entry["signals"]}
    fit = fit_traces(parse_fit_spec(doc, root=traces))
    expected = fit.goodness.expected
    assert expected is not None and fit.goodness.reduced_chi2 == pytest.approx(0.01, rel=0.15)
    assert fit.goodness.warning is not None and "larger than the scatter of the data" in fit.goodness.warning


def test_runs_that_fail_wall_off_their_region_and_the_fit_still_finds_the_truth(
    traces: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run that fails at the solver costs a fixed large residual on every sample: with
    every run above 3.5 mN m of Coulomb friction failing, the fit keeps out of there and
    still recovers the 2.5 mN m that made the data, inside its interval."""
    from edmsim.errors import SimulationError
    from edmsim.studies.fit import problem as trace_module

    real = trace_module.simulate_data_set

    def failing(params: Any, data: Any, model: Any) -> dict[str, np.ndarray]:
        if params.friction.coulomb_torque_nm > 3.5e-3:
            raise SimulationError("servo (nonlinear) failed at the solver: too many steps.")
        return real(params, data, model)

    monkeypatch.setattr(trace_module, "simulate_data_set", failing)
    doc = _traces_doc({"friction.coulomb_torque_nm": {"low": 5e-4, "high": 4e-3, "scale": "log"},
                       "backlash.half_width_rad": RANGES["backlash.half_width_rad"]})
    doc["base"] = {**SHORT, "friction.breakaway_torque_nm": 4e-3, "dead_zone.half_width_v": 0.5,
                   "motor.torque_constant_nm_per_a": 0.030}
    fit = fit_traces(parse_fit_spec(doc, root=traces))
    low, high = fit.intervals["friction.coulomb_torque_nm"] or (math.nan, math.nan)
    assert low <= 2.5e-3 <= high < 3.5e-3


def test_cli_fits_targets_and_prints_what_held(tmp_path: Path) -> None:
    """``edmsim fit`` on a target spec: fit.md, history.parquet and fit.json with the
    evaluations it spent; the printout says which targets hold."""
    import tomli_w

    doc = {
        "fit": {"generations": 2, "population": 5, "seed": 1},
        "base": OPEN_LOOP,
        "parameters": {"experiment.open_loop_voltage_v": {"low": 1.0, "high": 24.0}},
        "target": [{"value": "open-loop.linear.peak_velocity_rad_s", "low": 150.0, "claim": "fast enough"}],
    }
    spec = tmp_path / "targets.toml"
    spec.write_text(tomli_w.dumps(doc), encoding="utf-8")
    result = CliRunner().invoke(main, ["fit", str(spec), "--out", str(tmp_path / "out"), "--no-progress"])
    assert result.exit_code == 0, result.output
    assert "holds  fast enough" in result.output
    report = json.loads((tmp_path / "out" / "fit.json").read_text(encoding="utf-8"))
    history = pd.read_parquet(tmp_path / "out" / "history.parquet")
    assert report["evaluations"] == len(history) <= report["max_evaluations"]
    assert not report["budget_exhausted"] and (tmp_path / "out" / "fit.md").exists()
