"""python-control interop (``edmsim.studies.linearize``): the linear closed loop equals
edmsim's linear servo, the analytic describing functions equal python-control's numerical
ones, the EDM loop linearised about the reference gap follows edmsim's linear EDM run to
within the curvature of eqs. (5)-(7), the nlsys plant follows edmsim's nonlinear open loop,
and limit cycles predicted from the backlash's describing function are compared with
simulation, or reported as missing."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

import edmsim
from edmsim import ParameterError, SystemParams
from edmsim.components.process.equations import gap_voltage_v, reference_gap_m, reference_voltage_v
from edmsim.studies.linearize import (
    BacklashNonlinearity,
    DeadZoneNonlinearity,
    FrictionNonlinearity,
    linearize,
    predict_limit_cycles,
    to_nlsys,
)


def test_the_linear_closed_loop_equals_edmsims_linear_servo(preset: SystemParams) -> None:
    run = edmsim.simulate(preset, "servo", "linear")
    lin = linearize(preset)
    travel = preset.experiment.initial_electrode_position_m - preset.experiment.servo_target_position_m
    assert np.max(np.abs(lin.servo_response(run.time_s) - run["electrode_position_m"])) <= 1e-6 * travel
    assert ct.dcgain(lin.closed_loop) == pytest.approx(1.0, rel=1e-9)  # integral action: no steady error
    assert np.all(np.real(ct.poles(lin.closed_loop)) < 0)
    # the loop assembled from plant and controller has the same poles as the closed loop
    loop = ct.feedback(-lin.plant * lin.controller, 1)  # in state space: the transfer functions' coefficients span 1e21
    assert np.sort_complex(ct.poles(loop)) == pytest.approx(np.sort_complex(ct.poles(lin.closed_loop)), rel=1e-6)


def test_linearize_refuses_what_it_cannot_linearise(preset: SystemParams) -> None:
    with pytest.raises(ParameterError, match="experiment = 'open-loop' is not allowed"):
        linearize(preset, "open-loop")  # type: ignore[call-overload]
    with pytest.raises(ParameterError, match=r"controller\.kind = 'fuzzy' is not allowed"):
        linearize(preset.with_values({"controller.kind": "fuzzy"}))
    with pytest.raises(ParameterError, match=r"controller\.kind = 'sliding_mode' is not allowed"):
        linearize(preset.with_values({"controller.kind": "sliding_mode"}), "edm")


def _gap_voltage_v(p: SystemParams, gap_m: np.ndarray) -> np.ndarray:
    """Eq. (7) through eq. (6), from edmsim's own process equations."""
    pr = p.process
    td = pr.breakdown_coefficient * gap_m**pr.breakdown_exponent
    on, off = pr.pulse_on_time_s, pr.pulse_off_time_s
    return np.array([gap_voltage_v(t, pr.open_circuit_voltage_v, pr.arc_voltage_v, on, off) for t in td])


def _recession_m_s(p: SystemParams, gap_m: np.ndarray) -> np.ndarray:
    """Eq. (5) over the electrode area, with the sparking frequency of eq. (6)'s delay."""
    pr = p.process
    td = pr.breakdown_coefficient * gap_m**pr.breakdown_exponent
    fs = 1.0 / (td + pr.pulse_on_time_s + pr.pulse_off_time_s)
    per_pulse = pr.removal_constant * pr.material_factor_m3_per_j * pr.arc_voltage_v * pr.gap_current_a
    return per_pulse * pr.pulse_on_time_s * fs / pr.electrode_area_m2


def _near_reference(preset: SystemParams, offset_m: float) -> SystemParams:
    start = reference_gap_m(preset) + offset_m
    return preset.with_values({"experiment.initial_electrode_position_m": start, "experiment.edm_duration_s": 0.2})


def test_the_edm_operating_point_has_the_slopes_of_eqs_5_to_7(preset: SystemParams) -> None:
    """S = dVg/d delta and dr/d delta equal central differences of eqs. (5)-(7); the preset's
    Kc is 1/S to its 4 printed digits, so the EDM loop's error is the gap deviation."""
    op = linearize(preset, "edm").operating_point
    gap, h = op.reference_gap_m, 1e-10
    assert op.reference_gap_m == pytest.approx(21.13e-6, rel=1e-3)
    around = np.array([gap - h, gap + h])
    assert op.gap_voltage_slope_v_per_m == pytest.approx(np.diff(_gap_voltage_v(preset, around))[0] / (2 * h), rel=1e-6)
    assert op.recession_slope_per_s == pytest.approx(np.diff(_recession_m_s(preset, around))[0] / (2 * h), rel=1e-5)
    assert op.recession_speed_m_s == pytest.approx(_recession_m_s(preset, np.array([gap]))[0], rel=1e-12)
    assert preset.process.control_gain_m_per_v * op.gap_voltage_slope_v_per_m == pytest.approx(1.0, rel=1e-4)
    lin = linearize(preset, "edm")
    assert np.all(np.real(ct.poles(lin.closed_loop)) < 0)
    # a steady recession is followed without a steady gap error (plant and PID integrate: type 2);
    # a steady voltage offset n moves the gap to where S d + n = 0, the integral's rest
    from_recession, from_voltage = np.ravel(ct.dcgain(lin.closed_loop))
    assert from_recession == pytest.approx(0.0, abs=1e-12)
    assert from_voltage == pytest.approx(-1.0 / op.gap_voltage_slope_v_per_m, rel=1e-9)


def test_the_linear_edm_loop_follows_edmsims_linear_edm_run_near_the_reference_gap(preset: SystemParams) -> None:
    """Started 0.3 um above the reference gap. edmsim's linear EDM run is the linear servo
    with eqs. (5)-(7) themselves; the model replaces them by their tangent. So the run is the
    linear loop driven by the residuals n_v = Vg(delta) - Vref - S d on the voltage input and
    n_r = r(delta) - r0 - r' d on the recession input (plus the filter's start on the true
    Vg), and the gap differs by at most ||h_v||_1 max|n_v| + ||h_r||_1 max|n_r| + the free
    response of that start: the tolerance, computed from the range of gaps the run visits.
    The residuals are second order, so the error falls as the square of the offset."""
    errors = []
    for offset in (0.15e-6, 0.3e-6):
        p = _near_reference(preset, offset)
        run = edmsim.simulate(p, "edm", "linear")
        lin = linearize(p, "edm")
        op = lin.operating_point
        error = np.max(np.abs(lin.edm_response(run.time_s) - run["gap_m"]))
        errors.append(error)
        gaps = np.linspace(run["gap_m"].min(), run["gap_m"].max(), 201)
        d = gaps - op.reference_gap_m
        vref = reference_voltage_v(p)
        n_v = np.max(np.abs(_gap_voltage_v(p, gaps) - vref - op.gap_voltage_slope_v_per_m * d))
        n_r = np.max(np.abs(_recession_m_s(p, gaps) - op.recession_speed_m_s - op.recession_slope_per_s * d))
        t = np.linspace(0.0, p.experiment.edm_duration_s, 100_001)
        h = ct.impulse_response(lin.closed_loop, t).outputs  # (output, input, time)
        l1_r, l1_v = (np.trapezoid(np.abs(h[0, k]), t) for k in (0, 1))
        start_vg = _gap_voltage_v(p, np.array([offset + op.reference_gap_m]))[0]
        start = start_vg - vref - op.gap_voltage_slope_v_per_m * offset
        x0 = np.zeros(lin.closed_loop.nstates)
        x0[3], x0[5] = start, p.process.control_gain_m_per_v * start  # the filter and the PID's derivative filter
        free = np.max(np.abs(ct.initial_response(lin.closed_loop, t, x0).outputs))
        bound = l1_v * n_v + l1_r * n_r + free
        assert error <= bound, (offset, error, bound)
        assert error <= 0.01 * offset  # under 1 % of the offset: a small-signal model worth its name
    assert 3.5 < errors[1] / errors[0] < 4.5  # second order in the offset


@pytest.mark.parametrize(
    ("nonlinearity", "amplitudes"),
    [
        (DeadZoneNonlinearity(0.3), (0.31, 0.5, 1.0, 3.0, 30.0)),
        (FrictionNonlinearity(2e-3, 3e-3, 0.5), (0.01, 0.1, 0.5, 1.0, 10.0)),
        (BacklashNonlinearity(0.1), (0.12, 0.2, 0.5, 2.0, 20.0)),
    ],
    ids=["dead-zone", "coulomb-stribeck", "backlash"],
)
def test_analytic_describing_functions_equal_python_controls_numerical_ones(nonlinearity, amplitudes) -> None:
    """To 1e-4; the numerical integral of a jump (the relay of Coulomb friction) converges
    like 1/num_points, hence 40 000 points."""
    for a in amplitudes:
        analytic = complex(nonlinearity.describing_function(a))
        numerical = ct.describing_function(nonlinearity, a, num_points=40_000, try_method=False)
        numerical = complex(np.asarray(numerical).item())
        assert abs(analytic - numerical) <= 1e-4 * abs(analytic), a


def test_the_nlsys_plant_follows_edmsims_nonlinear_open_loop(preset: SystemParams) -> None:
    """Sliding all the way (no stuck phase), so the tanh-smoothed friction of the nlsys is
    the mode-switched one of edmsim to within e^-(w/0.01)."""
    run = edmsim.simulate(preset, "open-loop", "nonlinear")
    t = run.time_s[::10]
    u = np.full(t.size, preset.experiment.open_loop_voltage_v)
    response = ct.input_output_response(to_nlsys(preset), t, u, np.zeros(5), solve_ivp_method="LSODA",
                                        solve_ivp_kwargs={"rtol": 1e-9, "atol": 1e-12})
    z = run["electrode_position_m"][::10]
    assert np.max(np.abs(response.outputs[0] - z)) <= 1e-5 * abs(z[-1] - z[0])
    assert response.outputs[1][-1] == pytest.approx(run["electrode_velocity_m_s"][-1], rel=1e-6)


def test_a_predicted_backlash_limit_cycle_meets_the_simulated_one(preset: SystemParams) -> None:
    """A PI position loop (Kd = 0) hunts across the backlash: the describing function
    predicts 3.4 b at 24.7 Hz; edmsim's run cycles at 30 Hz with the same amplitude. The
    harmonic balance of an ideal backlash is good to about 20 % in frequency here."""
    report = predict_limit_cycles(preset.with_values({"controller.kd_v_s_per_m": 0.0}))
    assert report.predicted and report.simulated is not None
    assert abs(report.frequency_error) < 0.25
    assert abs(report.amplitude_error) < 0.05
    assert report.simulated.amplitude_rad > preset.backlash.half_width_rad


def test_a_cycle_the_describing_function_misses_is_reported_as_such(preset: SystemParams) -> None:
    """With the PID's derivative and 5x the backlash the DF of an ideal backlash predicts no
    crossing, but the real (coasting, elastic) gear hunts: no prediction, and the note says why."""
    report = predict_limit_cycles(preset.with_values({"backlash.half_width_rad": 5 * preset.backlash.half_width_rad}))
    assert report.predicted == () and report.simulated is not None
    assert report.note.startswith("no prediction") and "cycles at" in report.note
    settled = predict_limit_cycles(preset)
    assert settled.predicted == () and settled.simulated is None and settled.note.endswith("the run settles.")
