"""Self-tuning regulator (``components.controllers.self_tuning``): its RLS converges to the
gain and drift of a known gap model, its pole placement puts the closed-loop poles where
they were placed (on the linear drive model, through the component's own update law), it
runs in the EDM experiment with both processes, and bad parameters are refused."""

from __future__ import annotations

import numpy as np
import pytest

from edmsim import SystemParams, simulate
from edmsim.components.controllers import self_tuning as st
from edmsim.errors import ParameterError
from edmsim.studies.pulse_analysis import run_metrics


@pytest.fixture(scope="module")
def params(preset: SystemParams) -> SystemParams:
    return preset.with_values({"controller.kind": "self_tuning"})


def _memory(p: np.ndarray, e: float, z: float) -> np.ndarray:
    c = np.zeros(len(st.MEMORY))
    st.reset(c, p, e, z)
    return c


@pytest.mark.parametrize(("gain", "noise_m", "forgetting", "rel"), [(1.7, 0.0, 0.99, 1e-9), (0.6, 0.2e-6, 0.999, 0.02)])
def test_rls_converges_to_the_gain_and_drift_of_a_known_gap_model(
    params: SystemParams, gain: float, noise_m: float, forgetting: float, rel: float
) -> None:
    """Fed ``e = g (z - w) + noise`` with ``w`` eroding at a constant rate and ``z`` random
    around the working gap, the update function's estimate reaches ``(g, -g dw)`` (noise-free:
    to rounding, once the prior's weight ``lambda^n`` has gone)."""
    p = np.array(st.COMPONENT.packed(params.with_values({"controller.forgetting_factor": forgetting})))
    rng = np.random.default_rng(3)
    dw = -2e-9  # workpiece recession per period (2 nm, 4 µm/s)
    w, z = 0.0, 0.0
    c = _memory(p, 0.0, z)
    adapted = 0.0
    for _ in range(1, 6000):
        w += dw
        z = w + rng.uniform(-2.5e-6, 2.5e-6) / gain  # |e| inside the 5 µm band
        st.update(c, p, gain * (z - w) + noise_m * rng.standard_normal(), z)
        adapted += c[st.C_ADAPT]
    assert adapted == 5998.0  # every sample but the first, which has no previous one
    g_est, drift = c[st.C_THETA], c[st.C_THETA + 1]
    assert g_est == pytest.approx(gain, rel=rel)
    assert drift == pytest.approx(-gain * dw, rel=max(rel, 1e-6), abs=3e-3 * noise_m)


def test_the_gain_estimate_is_projected_into_its_range(params: SystemParams) -> None:
    p = np.array(st.COMPONENT.packed(params))
    c = _memory(p, 0.0, 0.0)
    estimates = []
    for k in range(1, 500):  # a gain 50 times the prior: held at the projection bound, 10 times
        z = 0.8e-7 * (-1.0) ** k
        st.update(c, p, 50.0 * p[st.G0] * z, z)
        estimates.append(c[st.C_THETA])
    bound = 10.0 * p[st.G0]
    assert max(estimates) == pytest.approx(bound, rel=1e-12)
    assert all(g <= bound * (1.0 + 1e-12) for g in estimates)


@pytest.mark.parametrize(("frequency", "damping", "observer"), [(90.0, 1.0, 1000.0), (40.0, 0.7, 400.0),
                                                                (200.0, 1.5, 2000.0)])
def test_pole_placement_puts_the_closed_loop_poles_where_they_were_placed(
    params: SystemParams, frequency: float, damping: float, observer: float
) -> None:
    """``A R + q^-1 B S`` has exactly the placed roots: the dominant pair and the double observer pole."""
    ts = params.controller.sample_period_s
    pole, b1, b2 = st.drive_model(params, ts)
    coefficients = st.desired_polynomial(frequency, damping, observer, ts)
    ok, r1, s0, s1, s2 = st.place_poles(-pole, b1, b2, *coefficients, np.zeros(20))
    assert ok
    a = np.polymul([1.0, -1.0], [1.0, -pole])  # (1 - q^-1)(1 - p q^-1), coefficients in q^-1
    r = np.polymul([1.0, -1.0], [1.0, r1])
    closed = np.polyadd(np.polymul(a, r), np.concatenate([[0.0], np.polymul([b1, b2], [s0, s1, s2])]))
    root = np.sqrt(complex(damping**2 - 1.0))
    placed = [np.exp((-damping + sign * root) * frequency * ts) for sign in (1, -1)] + [np.exp(-observer * ts)] * 2
    np.testing.assert_allclose(np.sort_complex(np.roots(closed)), np.sort_complex(np.array(placed)), atol=2e-6)


def test_the_update_law_realises_the_placed_poles_on_the_linear_drive(params: SystemParams) -> None:
    """Closing the loop over the drive's own discrete model ``A z = q^-1 B u`` with the gap
    ``e = g0 z`` (the prior, so the estimate stays put), the error obeys ``A_c e = 0``."""
    p = np.array(st.COMPONENT.packed(params))
    pole, b1, b2, g0 = p[st.POLE], p[st.BM1], p[st.BM2], p[st.G0]
    a_c = np.array([1.0, p[st.AC1], p[st.AC2], p[st.AC3], p[st.AC4]])
    z = [2e-6 / g0] * 2  # at rest, 2 µm of error: inside the band, far from the command limit
    u = [0.0, 0.0]
    c = _memory(p, g0 * z[-1], z[-1])
    errors = []
    for _ in range(1500):
        e = g0 * z[-1]
        errors.append(e)
        st.update(c, p, e, z[-1])
        u.append(c[st.C_U])
        # (1 - q^-1)(1 - p q^-1) z = q^-1 (b1 + b2 q^-1) u
        z.append((1.0 + pole) * z[-1] - pole * z[-2] + b1 * u[-1] + b2 * u[-2])  # the command held since this sample
    e = np.array(errors)
    assert np.abs(e[-1]) < 1e-3 * np.abs(e[0])  # the loop regulates
    residual = np.convolve(e, a_c)[4:len(e)]
    assert np.abs(residual[4:]).max() < 1e-9 * np.abs(e).max()


def test_it_runs_the_edm_experiment_on_the_average_process(params: SystemParams) -> None:
    result = simulate(params, "edm")
    metrics = result.metrics
    assert metrics["short_circuit_time_s"] == 0.0  # the approach stops short of the workpiece
    assert abs(metrics["steady_state_error_m"]) < 1e-6  # the integral overcomes the friction (the PID: -5.2 µm)
    assert 0.5 < result["str_gain"][-1] < 3.0  # the local gain near the reference gap (1 where Kc is matched)
    assert result["str_adapting"].mean() > 0.5


def test_it_machines_with_the_pulse_process(params: SystemParams) -> None:
    pulse = params.with_values({"process.model": "pulse", "experiment.edm_duration_s": 0.5,
                                "solver.output_interval_s": 1e-4})
    metrics = run_metrics(simulate(pulse, "edm"))
    assert metrics["short_ratio"] < 0.03
    assert metrics["mrr_mm3_per_min"] > 8.0  # eq. (5) at the reference delay gives 10.0


@pytest.mark.parametrize(("changes", "message"), [
    ({"controller.forgetting_factor": 1.2}, r"controller\.forgetting_factor = 1\.2 is not allowed"),
    ({"controller.forgetting_factor": 0.0}, r"controller\.forgetting_factor = 0\.0 is not allowed"),
    ({"controller.sample_period_s": 0.0}, r"controller\.sample_period_s = 0\.0 is not allowed"),
    ({"controller.estimate_range_factor": 1.0}, r"controller\.estimate_range_factor = 1\.0 is not allowed"),
    ({"controller.closed_loop_frequency_rad_s": 3000.0}, r"their product must be at most 1"),
    ({"controller.adaptation_band_m": -1e-6}, r"controller\.adaptation_band_m = -1e-06 is not allowed"),
])
def test_bad_parameters_are_refused_in_one_sentence(params: SystemParams, changes: dict, message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        params.with_values(changes)


def test_a_design_with_an_unstable_controller_filter_is_refused_before_the_run(params: SystemParams) -> None:
    slow = params.with_values({"controller.closed_loop_frequency_rad_s": 10.0, "controller.closed_loop_damping": 0.4,
                               "controller.observer_frequency_rad_s": 20.0})
    with pytest.raises(ParameterError, match=r"unstable controller filter R'"):
        simulate(slow, "edm")
