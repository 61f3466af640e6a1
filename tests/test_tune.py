"""Controller tuning (``edmsim.studies.tune``): it finds a known optimum on a linear
plant, strictly improves the nonlinear loop, is reproducible by seed, gives the same answer
on a Dask cluster, writes files ``simulate --config`` accepts, and refuses bad specs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _support import equivalent_damping_nm_s, equivalent_inertia_kg_m2, screw_radius_m
from scipy import optimize, signal

from edmsim import ParameterError, SystemParams, load_config, simulate
from edmsim.studies.tune import parse_tune_spec, run_tune, tune

SERVO_KP = {
    "tune": {"experiment": "servo", "model": "linear", "generations": 25, "population": 10, "seed": 3},
    "objective": {"itae": 1.0},
    # a 10 kV amplifier: the linear model's command never reaches it, so only the objective decides
    "base": {"solver.output_interval_s": 1e-4, "experiment.servo_duration_s": 0.3, "saturation.voltage_limit_v": 1e4},
    "parameters": {"controller.kd_v_s_per_m": {"low": 1e2, "high": 2e4, "scale": "log"}},
}


def _lti_itae(params: SystemParams, kd: float, t: np.ndarray) -> float:
    """ITAE of the linear PID position loop written from eqs. (1), (2), (4) as an LTI system
    (states i, w, theta, integral, filter; constant input 1 carrying the initial error e0)."""
    m, c, e = params.motor, params.controller, params.experiment
    ra, la = m.armature_resistance_ohm, m.armature_inductance_h
    kt, ke = m.torque_constant_nm_per_a, m.back_emf_constant_v_s_per_rad
    j, b = equivalent_inertia_kg_m2(params), equivalent_damping_nm_s(params)
    g = screw_radius_m(params) / params.drivetrain.gear_ratio
    kp, ki, tf = c.kp_v_per_m, c.ki_v_per_m_s, c.derivative_filter_time_s
    e0 = e.initial_electrode_position_m - e.servo_target_position_m
    # e = e0 - g theta; u = kp e + I + kd (e - xf) / tf; state xf' = xf - e0 (starts at 0)
    de = np.array([0.0, 0.0, -g, 0.0, 0.0])  # d e / d x
    u_x = kp * de + np.array([0.0, 0.0, 0.0, 1.0, 0.0]) + kd / tf * (de - np.array([0.0, 0.0, 0.0, 0.0, 1.0]))
    u_1 = kp * e0 + kd / tf * (e0 - e0)  # constant part of u
    a = np.zeros((5, 5))
    a[0] = u_x / la
    a[0, 0] -= ra / la
    a[0, 1] -= ke / la
    a[1, 0], a[1, 1] = kt / j, -b / j
    a[2, 1] = 1.0
    a[3] = ki * de
    a[4] = (de - np.array([0.0, 0.0, 0.0, 0.0, 1.0])) / tf
    bvec = np.array([u_1 / la, 0.0, 0.0, ki * e0, 0.0])[:, None]
    _, y, _ = signal.lsim((a, bvec, -g * np.eye(5)[2:3], np.array([[e0]])), np.ones_like(t), t)
    return float(np.trapezoid(t * np.abs(y), t))


def test_tune_finds_the_itae_optimal_gain_of_an_independent_linear_model() -> None:
    """The ITAE-optimal derivative gain of the linear servo (Kp, Ki fixed), from
    scipy.optimize on an LTI model written here, and from ``tune`` on edmsim's runs."""
    spec = parse_tune_spec(SERVO_KP)
    t = np.linspace(0.0, 0.3, 30001)
    independent = optimize.minimize_scalar(
        lambda log_kd: _lti_itae(spec.base.linear(), 10**log_kd, t), bounds=(2.0, math.log10(2e4)),
        method="bounded", options={"xatol": 1e-5},
    )
    kd_star = 10**independent.x
    assert 1e2 * 1.5 < kd_star < 2e4 / 1.5, "precondition: an interior optimum"
    found = tune(spec).best_values["controller.kd_v_s_per_m"]
    assert found == pytest.approx(kd_star, rel=0.02)


def test_on_the_linear_model_the_amplifier_limit_bounds_the_gain() -> None:
    """Without saturation the ITAE keeps falling as Kp grows; the limit makes the best Kp the
    one whose initial command Kp e0 (no derivative kick) just fits in the 24 V (with a Kd small
    enough that braking stays within it too)."""
    base = {**SERVO_KP["base"], "saturation.voltage_limit_v": 24.0, "controller.kd_v_s_per_m": 800.0}
    doc = {**SERVO_KP, "base": base,
           "parameters": {"controller.kp_v_per_m": {"low": 2e4, "high": 2e6, "scale": "log"}}}
    spec = parse_tune_spec(doc)
    result = tune(spec)
    e0 = spec.base.experiment.initial_electrode_position_m - spec.base.experiment.servo_target_position_m
    kp = result.best_values["controller.kp_v_per_m"]
    assert result.feasible
    assert 0.9 * 24.0 <= kp * e0 <= 24.0 * (1 + 1e-9)
    assert not result.history.loc[result.history["controller.kp_v_per_m"] * e0 > 24.0 * (1 + 1e-9), "feasible"].any()


def test_tune_strictly_improves_the_nonlinear_edm_loop_and_is_reproducible() -> None:
    doc = {
        "tune": {"experiment": "edm", "generations": 8, "population": 5, "seed": 7},
        "objective": {"itae": 1.0, "settling_time": 0.5},
        "base": {"experiment.edm_duration_s": 0.2, "solver.output_interval_s": 1e-4},
        "parameters": {"controller.kp_v_per_m": {"low": 5e4, "high": 1e6, "scale": "log"},
                       "controller.ki_v_per_m_s": {"low": 1e2, "high": 1e5, "scale": "log"},
                       "controller.kd_v_s_per_m": {"low": 1e2, "high": 2e4, "scale": "log"}},
    }
    first, second = tune(parse_tune_spec(doc)), tune(parse_tune_spec(doc))
    assert first.best_cost < first.start_cost == pytest.approx(1.5)
    pd.testing.assert_frame_equal(first.history, second.history)
    assert first.history["generation"].max() == 9  # the start, the initial population, 8 generations


def test_validation_rejects_candidates_that_cycle_only_after_the_short_horizon() -> None:
    """A servo with twice the backlash, Kp tuned on 0.2 s runs: the larger gains have the
    lower ITAE and look settled at 0.2 s, but go into a limit cycle after it. Validation on
    2 s rejects them and keeps the best candidate that still meets every constraint there;
    an independent 2 s run confirms both verdicts."""
    doc = {
        "tune": {"experiment": "servo", "generations": 3, "population": 6, "seed": 1,
                 "validation_duration_s": 2.0, "validation_candidates": 100},
        "objective": {"itae": 1.0},
        "base": {"solver.output_interval_s": 1e-4, "experiment.servo_duration_s": 0.2,
                 "backlash.half_width_rad": 0.0035, "controller.kd_v_s_per_m": 3300.0, "controller.kp_v_per_m": 2e5},
        "parameters": {"controller.kp_v_per_m": {"low": 1.8e5, "high": 6e5, "scale": "log"}},
    }
    spec = parse_tune_spec(doc)
    result = tune(spec)
    checked = result.validation
    assert checked is not None and result.feasible
    assert list(checked["cost"]) == sorted(checked["cost"])  # best first
    first = checked.iloc[0]  # what tuning without validation would have chosen
    assert first["cost"] == result.history["cost"].min() and not first["validated"] and first["limit_cycle"]
    chosen = checked[checked["chosen"]].iloc[0]
    assert chosen["validated"] and chosen["cost"] == result.best_cost
    assert not checked.loc[checked["cost"] < result.best_cost, "validated"].any()
    assert result.best_values == {"controller.kp_v_per_m": chosen["controller.kp_v_per_m"]}

    def long_run(kp: float) -> dict:
        return simulate(spec.base.with_values({"controller.kp_v_per_m": kp, "experiment.servo_duration_s": 2.0}),
                        "servo").metrics

    rejected = long_run(first["controller.kp_v_per_m"])
    assert rejected["limit_cycle"] and rejected["limit_cycle_onset_s"] > 0.2  # it starts after the short horizon
    short = result.history.loc[first["history_row"]]
    assert short["feasible"]  # and the 0.2 s run had passed
    kept = long_run(result.best_values["controller.kp_v_per_m"])
    assert not kept["limit_cycle"] and kept["tail_peak_to_peak_m"] <= 1e-6 and kept["short_circuit_time_s"] == 0.0


def test_robust_tuning_scatters_the_plant_the_same_way_for_every_candidate() -> None:
    doc = {**SERVO_KP, "tune": {**SERVO_KP["tune"], "model": "nonlinear", "robust_samples": 3, "robust": "worst"},
           "spread": {"friction.coulomb_torque_nm": 0.3}}
    spec = parse_tune_spec(doc)
    plants = spec.plants()
    assert len(plants) == 3 and plants == spec.plants()
    coulomb = spec.base.friction.coulomb_torque_nm
    assert all(0.7 * coulomb <= p["friction.coulomb_torque_nm"] <= 1.3 * coulomb for p in plants)


def test_tune_on_a_dask_cluster_gives_the_local_answer() -> None:
    from distributed import LocalCluster

    doc = {**SERVO_KP, "tune": {**SERVO_KP["tune"], "generations": 3, "population": 4}}
    local = tune(parse_tune_spec(doc))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None) as c:
        remote = tune(parse_tune_spec(doc), scheduler=c.scheduler_address)
    pd.testing.assert_frame_equal(local.history, remote.history)


def test_run_tune_writes_a_config_that_simulate_accepts(tmp_path: Path) -> None:
    import tomli_w

    doc = {**SERVO_KP, "tune": {**SERVO_KP["tune"], "generations": 2, "population": 3, "validation_duration_s": 0.6,
                                "validation_candidates": 2}}
    spec_path = tmp_path / "tune.toml"
    spec_path.write_text(tomli_w.dumps(doc), encoding="utf-8")
    result = run_tune(spec_path, tmp_path / "out", progress=False)
    for name in ("best.toml", "history.parquet", "convergence.png", "before_after.png", "tune.json"):
        assert (tmp_path / "out" / name).stat().st_size > 0, name
    best = load_config(tmp_path / "out" / "best.toml")
    assert best == result.best
    assert best.controller.kd_v_s_per_m == result.best_values["controller.kd_v_s_per_m"]
    assert simulate(best, "servo", "linear").metrics["itae_m_s2"] > 0.0
    validation = json.loads((tmp_path / "out" / "tune.json").read_text(encoding="utf-8"))["validation"]
    assert len(validation) == 2 and [v["chosen"] for v in validation].count(True) == int(result.feasible)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"objective": {"speed": 1.0}}, r"objective\.speed is unknown: choose from itae"),
        ({"parameters": {"controller.kp_v_per_m": {"low": 1e6, "high": 1e5}}},
         r"controller\.kp_v_per_m\.high = 100000\.0 is not allowed: it must be > low \(1000000\.0\)"),
        ({"parameters": {"controller.boundary_layer_m_per_s": {"low": 1e-3, "high": 1e-2}}},
         r"is not a parameter of the 'pid' controller"),
        ({"parameters": {}}, r"\[parameters\] is empty"),
        ({"tune": {"experiment": "open-loop"}}, r"tune\.experiment = 'open-loop' is not allowed"),
        ({"spread": {"controller.kp_v_per_m": 0.1}}, r"spread\.controller\.kp_v_per_m is not allowed"),
        ({"tune": {"generations": 0}}, r"tune\.generations = 0 is not allowed"),
        ({"tune": {"validation_duration_s": 0.2}},
         r"tune\.validation_duration_s = 0\.2 is not allowed: it must be longer than experiment\.edm_duration_s"),
        ({"tune": {"validation_duration_s": 1.00005}}, r"a whole multiple of solver\.output_interval_s = 0\.0001"),
        ({"tune": {"validation_candidates": 3}}, r"tune\.validation_candidates needs tune\.validation_duration_s"),
        ({"tune": {"validation_duration_s": 1.0, "validation_candidates": 0}},
         r"tune\.validation_candidates = 0 is not allowed"),
    ],
)
def test_a_bad_tune_spec_is_refused_in_one_sentence(change: dict, message: str) -> None:
    doc = {**SERVO_KP, **change}
    with pytest.raises(ParameterError, match=message) as err:
        parse_tune_spec(doc, "tune.toml")
    assert str(err.value).startswith("tune.toml: ") and "\n" not in str(err.value)
