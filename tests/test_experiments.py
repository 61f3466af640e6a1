"""The one entry point, ``simulate``: finite named signals for every experiment and model,
failures as SimulationError, the linear closed loop against its characteristic polynomial,
and the sampled PID converging to the continuous one at first order."""

from __future__ import annotations

import numpy as np
import pytest
from _support import equivalent_damping_nm_s, equivalent_inertia_kg_m2, screw_radius_m
from numpy.polynomial import polynomial as P

import edmsim
from edmsim import EXPERIMENTS, ParameterError, SimulationError, SystemParams, lee2016, simulate
from edmsim.components.controllers import CONTROLLERS, controller_label
from edmsim.reporting.plotting import plot_tracked
from edmsim.simulation.experiments import ideal_open_loop_speed_rad_s, system_for

MODELS = ("linear", "nonlinear")


def _short(params: SystemParams, duration_s: float = 0.05) -> SystemParams:
    return params.with_values(
        {
            "experiment.open_loop_duration_s": duration_s,
            "experiment.servo_duration_s": duration_s,
            "experiment.edm_duration_s": duration_s,
        }
    )


@pytest.fixture(scope="module")
def results(preset: SystemParams) -> dict:
    params = _short(preset)
    solver = params.solver.replace(rtol=1e-6, atol=1e-9, output_interval_s=1e-4)
    return {
        (e, m): simulate(params, e, m, solver=solver)
        for e in EXPERIMENTS
        for m in MODELS
    }


@pytest.mark.parametrize("experiment", list(EXPERIMENTS))
@pytest.mark.parametrize("model", MODELS)
def test_simulate_returns_finite_named_signals_on_the_output_grid(
    results: dict, experiment: str, model: str
) -> None:
    result = results[(experiment, model)]
    assert set(result.signals) == set(system_for(experiment).signal_names)
    for name, values in result.signals.items():
        assert np.all(np.isfinite(values)), name
    t = result.time_s
    assert t[0] == 0.0 and t[-1] == pytest.approx(0.05)
    np.testing.assert_allclose(np.diff(t), 1e-4, rtol=1e-9)
    assert result.model == model and result.experiment.name == experiment
    assert result.params == (
        result.params.linear() if model == "linear" else result.params
    )
    # every metric is a number or "not reached", never NaN
    for key, value in result.metrics.items():
        assert value is None or isinstance(value, bool) or np.isfinite(value), key


def test_simulate_refuses_an_unknown_experiment_and_model(preset: SystemParams) -> None:
    with pytest.raises(ParameterError, match="experiment = 'spark'"):
        simulate(preset, "spark")
    with pytest.raises(ParameterError, match="model = 'cubic'"):
        simulate(preset, "edm", "cubic")  # type: ignore[arg-type]


def test_solver_failure_raises_simulation_error_with_the_fix(
    preset: SystemParams,
) -> None:
    with pytest.raises(SimulationError, match="max_steps"):
        simulate(preset, "edm", "nonlinear", solver=preset.solver.replace(max_steps=20))


def test_signal_lookup_names_the_available_signals(results: dict) -> None:
    result = results[("edm", "nonlinear")]
    assert result["gap_m"] is result.signals["gap_m"]
    with pytest.raises(KeyError, match="gap_m"):
        result["gap_um"]


def test_to_pandas_indexes_every_signal_by_time(results: dict) -> None:
    frame = results[("servo", "linear")].to_pandas()
    assert frame.index.name == "time_s"
    assert set(frame.columns) == set(system_for("servo").signal_names) - {"time_s"}
    assert "gap_voltage_v" not in frame.columns  # no workpiece in the servo experiment
    edm = results[("edm", "linear")].to_pandas()
    assert set(edm.columns) == set(system_for("edm").signal_names) - {"time_s"}


def test_linear_open_loop_metrics_reference_is_the_analytic_steady_speed(
    preset: SystemParams,
) -> None:
    m = preset.motor
    expected = (
        m.torque_constant_nm_per_a
        * preset.experiment.open_loop_voltage_v
        / (
            m.armature_resistance_ohm * equivalent_damping_nm_s(preset)
            + m.torque_constant_nm_per_a * m.back_emf_constant_v_s_per_rad
        )
    )
    assert ideal_open_loop_speed_rad_s(preset) == pytest.approx(expected, rel=1e-14)


def _closed_loop_poles(params: SystemParams) -> np.ndarray:
    """Roots of 1 + C(s) G(s) for the linear position servo.

    G(s) = (r / n) Kt / (s [(L s + R)(J_eq s + B_eq) + Kt Ke]) (position per volt, sign
    folded in: e = z - z_ref and positive voltage lowers z), C(s) = Kp + Ki / s + Kd s / (T_f s + 1).
    """
    m, c = params.motor, params.controller
    j, b = equivalent_inertia_kg_m2(params), equivalent_damping_nm_s(params)
    la, ra, kt, ke = (
        m.armature_inductance_h,
        m.armature_resistance_ohm,
        m.torque_constant_nm_per_a,
        m.back_emf_constant_v_s_per_rad,
    )
    gain = screw_radius_m(params) * kt / params.drivetrain.gear_ratio
    den_g = P.polymul([0, 1], P.polyadd(P.polymul([ra, la], [b, j]), [kt * ke]))
    tf = c.derivative_filter_time_s
    num_c = P.polyadd(
        P.polyadd(
            P.polymul([0, c.kp_v_per_m], [1, tf]), P.polymul([c.ki_v_per_m_s], [1, tf])
        ),
        [0, 0, c.kd_v_s_per_m],
    )
    den_c = P.polymul([0, 1], [1, tf])
    return P.polyroots(P.polyadd(P.polymul(den_g, den_c), gain * num_c))


def test_linear_servo_is_stable_and_its_error_decays_at_the_slowest_closed_loop_pole(
    preset: SystemParams,
) -> None:
    """The plant has an integrator and the PID integral action, so a step has no steady-state
    error: the error dies out, in the end as exp(p_slow t) with p_slow the slowest root of
    the characteristic polynomial. This checks the whole linear loop (motor, drivetrain,
    PID with derivative filter) against a hand-derived transfer function."""
    params = preset.linear()
    poles = _closed_loop_poles(params)
    assert np.all(poles.real < 0), poles
    order = np.argsort(np.abs(poles.real))
    slow, next_slow = poles[order[0]], poles[order[1]]
    assert abs(slow.imag) < 1e-9 * abs(slow.real), (
        "precondition: the slowest mode is not oscillatory"
    )
    t1 = 30.0 / abs(next_slow.real)  # every faster mode has decayed by e^-30
    t2 = t1 + min(2.0 / abs(slow.real), 5.0)
    duration = float(np.ceil(t2 * 100) / 100)
    run_params = params.with_values({"experiment.servo_duration_s": duration})
    result = simulate(
        run_params,
        "servo",
        "linear",
        solver=run_params.solver.replace(
            rtol=1e-10, atol=1e-13, output_interval_s=1e-3
        ),
    )
    t, e = result.time_s, result["control_error_m"]
    i1, i2 = round(t1 / 1e-3), round(t2 / 1e-3)
    rate = np.log(abs(e[i2]) / abs(e[i1])) / (t[i2] - t[i1])
    assert rate == pytest.approx(slow.real, rel=1e-4)
    assert abs(e[-1]) < abs(e[i1])  # heading to zero error


@pytest.mark.parametrize(
    ("experiment", "model"), [("servo", "linear"), ("edm", "nonlinear")]
)
def test_sampled_pid_converges_to_the_continuous_one_at_first_order(
    preset: SystemParams, experiment: str, model: str
) -> None:
    """Zero-order hold and a forward-Euler integral: the error against the continuous
    controller halves when the sample period halves (first order), on the linear servo and
    on the full nonlinear EDM loop."""
    params = _short(preset, 0.1)
    solver = params.solver.replace(rtol=1e-9, atol=1e-12, output_interval_s=1e-4)
    continuous = simulate(params, experiment, model, solver=solver)[
        "electrode_position_m"
    ]
    travel = np.ptp(continuous)
    periods = [4e-4, 2e-4, 1e-4, 5e-5]
    errors = []
    for ts in periods:
        sampled = simulate(
            params.with_values({"controller.sample_period_s": ts}),
            experiment,
            model,
            solver=solver,
        )
        errors.append(
            np.max(np.abs(sampled["electrode_position_m"] - continuous)) / travel
        )
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 1.6) & (ratios < 2.5)), (errors, ratios)
    assert errors[-1] < 0.01


def test_nonlinear_open_loop_reaches_a_lower_top_speed_than_the_linear_one(
    results: dict, preset: SystemParams
) -> None:
    """Fig. 9: dead band and dry friction take speed off the motor."""
    linear = results[("open-loop", "linear")]["motor_speed_rad_s"]
    nonlinear = results[("open-loop", "nonlinear")]["motor_speed_rad_s"]
    assert nonlinear.max() < linear.max()


@pytest.mark.parametrize("experiment", ["servo", "edm"])
def test_a_run_with_progress_is_the_same_run_to_the_bit(preset: SystemParams, experiment: str) -> None:
    """With ``progress`` the run goes in pieces of output rows; it takes exactly the same steps."""
    params = preset.with_values({"solver.output_interval_s": 1e-5})
    plain = simulate(params, experiment)
    shown = simulate(params, experiment, progress=True)
    assert plain.stats == shown.stats
    for name in plain.signals:
        assert np.array_equal(plain[name], shown[name], equal_nan=True), name


def test_a_long_nonlinear_edm_run_settles_into_a_stick_slip_limit_cycle() -> None:
    """Over 20 s the stuck electrode lets the gap erode open until the PID's integral breaks
    it away; it slips back and sticks again: a sawtooth of about a second and a few µm, the
    stick-slip that Coulomb friction with stiction and integral action make. The metrics must
    see it as a limit cycle (its swing is several bands of 0.42 µm), not as settled."""
    params = lee2016().with_values({"experiment.edm_duration_s": 20.0, "solver.output_interval_s": 1e-3})
    m = simulate(params, "edm", "nonlinear").metrics
    assert m["limit_cycle"] is True and m["drifting"] is False
    assert 0.5 < m["limit_cycle_period_s"] < 2.0
    assert 4 * 0.02 * 21.13e-6 < m["limit_cycle_peak_to_peak_m"] < 10e-6
    assert 1.0 < m["limit_cycle_onset_s"] < 15.0  # after a long first stick, within the run
    assert m["settling_time_s"] > m["limit_cycle_onset_s"]  # it never settles


@pytest.mark.parametrize("kind", sorted(CONTROLLERS))
def test_titles_name_the_runs_controller_and_start_not_the_papers(kind: str) -> None:
    """A sliding-mode run from 150 µm is not titled "PID" or "from 280 µm"; a title over
    several controllers names none."""
    params = edmsim.lee2016().with_values(
        {"controller.kind": kind, "experiment.initial_electrode_position_m": 150e-6}
    )
    label = controller_label(kind)
    assert EXPERIMENTS["servo"].title(params) == f"Closed-loop {label} servo, electrode position"
    assert EXPERIMENTS["edm"].title(params) == (
        f"Complete EDM system ({label} on the gap voltage), gap from 150 µm to the reference gap"
    )
    assert "PID" not in EXPERIMENTS["servo"].title() and "µm" not in EXPERIMENTS["edm"].title()


def test_a_plots_title_is_its_runs_title_and_a_comparisons_the_plain_one() -> None:
    """``result.plot()`` is titled with the run's own title (it printed the bound method's
    repr, 1 330 characters); a plot of two controllers names neither."""
    params = edmsim.lee2016().with_values({"experiment.servo_duration_s": 0.02})
    sliding = params.with_values({"controller.kind": "sliding_mode"})
    run = simulate(sliding, "servo")
    title = run.plot().axes[0].get_title()
    assert title.splitlines()[0] == EXPERIMENTS["servo"].title(sliding) and "bound method" not in title
    both = plot_tracked([simulate(params, "servo"), run])
    assert both.get_title().splitlines()[0] == EXPERIMENTS["servo"].title()
