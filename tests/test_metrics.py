"""Step-response metrics on synthetic responses with known analytic values."""

from __future__ import annotations

import math

import numpy as np
import pytest

import edmsim
from edmsim.components.servo_drive import ST_BLOCKED
from edmsim.solver.metrics import step_metrics

TAU = 2e-3


def _first_order(
    initial: float, reference: float, t_end_taus: float = 20.0, dt_taus: float = 1e-3
):
    t = np.arange(0.0, t_end_taus + dt_taus / 2, dt_taus) * TAU
    a = reference - initial
    y = initial + a * (1 - np.exp(-t / TAU))
    v = a / TAU * np.exp(-t / TAU)
    return t, y, v


def _metrics(
    t: np.ndarray, y: np.ndarray, v: np.ndarray, initial: float, reference: float
) -> dict:
    return step_metrics(
        t,
        y,
        initial=initial,
        reference=reference,
        unit="m",
        velocity=v,
        velocity_unit="m_s",
    )


@pytest.mark.parametrize(
    ("initial", "reference"),
    [(0.0, 1.0), (280e-6, 21.13e-6)],
    ids=["rising", "falling-gap"],
)
def test_first_order_step_metrics_match_their_analytic_values(
    initial: float, reference: float
) -> None:
    t, y, v = _first_order(initial, reference)
    dt, a, t_end = t[1] - t[0], abs(reference - initial), t[-1]
    m = _metrics(t, y, v, initial, reference)
    assert m["rise_time_s"] == pytest.approx(
        math.log(9.0) * TAU, abs=dt * 1e-3
    )  # 2.197 tau (interpolated)
    assert m["settling_time_s"] == pytest.approx(
        math.log(50.0) * TAU, abs=1e-3 * dt
    )  # 3.912 tau, interpolated between samples (the chord's error is dt^2 / (8 tau))
    assert m["overshoot_pct"] == 0.0 and m["past_reference_m"] == 0.0
    assert m["steady_state_error_m"] == pytest.approx(
        (initial - reference) * math.exp(-t_end / TAU), rel=1e-6
    )
    assert m["peak_velocity_m_s"] == pytest.approx(a / TAU, rel=1e-12)
    # IAE = tau * step, ITAE = tau^2 * step (to e^-20 and the trapezoid rule's (dt/tau)^2 / 12)
    assert m["iae_m_s"] == pytest.approx(a * TAU, rel=1e-6)
    assert m["itae_m_s2"] == pytest.approx(a * TAU**2, rel=1e-6)
    assert (
        m["time_to_reference_s"] is None
    )  # an exponential never reaches its asymptote
    tail = a * (math.exp(-0.75 * t_end / TAU) - math.exp(-t_end / TAU))
    assert m["tail_peak_to_peak_m"] == pytest.approx(tail, rel=1e-2)
    assert m["limit_cycle"] is False


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
def test_second_order_overshoot_and_time_to_reference_match_the_textbook(
    zeta: float,
) -> None:
    wn = 1000.0
    wd = wn * math.sqrt(1 - zeta**2)
    t = np.linspace(0.0, 30.0 / (zeta * wn), 300_001)
    phase = math.atan2(math.sqrt(1 - zeta**2), zeta)
    y = 1 - np.exp(-zeta * wn * t) * np.sin(wd * t + phase) / math.sqrt(1 - zeta**2)
    v = wn / math.sqrt(1 - zeta**2) * np.exp(-zeta * wn * t) * np.sin(wd * t)
    m = _metrics(t, y, v, 0.0, 1.0)
    overshoot = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert m["overshoot_pct"] == pytest.approx(100 * overshoot, rel=1e-6)
    assert m["past_reference_m"] == pytest.approx(overshoot, rel=1e-6)
    # y = 1 first when sin(wd t + phase) = 0, i.e. wd t = pi - phase
    assert m["time_to_reference_s"] == pytest.approx((math.pi - phase) / wd, rel=1e-6)
    assert m["peak_velocity_m_s"] == pytest.approx(
        wn * math.exp(-zeta * phase / math.sqrt(1 - zeta**2)), rel=1e-6
    )
    assert m["limit_cycle"] is False


def test_sustained_oscillation_is_flagged_as_a_limit_cycle() -> None:
    """Hunting: a response that settles into a steady oscillation about the reference."""
    t = np.linspace(0.0, 0.5, 50_001)
    amplitude = 0.1
    y = 1 - np.exp(-t / 0.01) + amplitude * np.sin(2 * math.pi * 50 * t)
    m = _metrics(t, y, np.gradient(y, t), 0.0, 1.0)
    assert m["limit_cycle"] is True
    assert m["tail_peak_to_peak_m"] == pytest.approx(2 * amplitude, rel=1e-3)


def test_constant_error_gives_iae_error_times_duration() -> None:
    t = np.linspace(0.0, 1.0, 101)
    y = np.full_like(t, 0.9)
    m = step_metrics(
        t,
        np.r_[0.0, y[1:]],
        initial=0.0,
        reference=1.0,
        unit="m",
        velocity=np.zeros_like(t),
        velocity_unit="m_s",
    )
    # |e| = 1 over the first interval's start, 0.1 afterwards (trapezoid)
    assert m["iae_m_s"] == pytest.approx(0.1 * 1.0 + 0.5 * 0.9 * 0.01, rel=1e-12)
    assert m["steady_state_error_m"] == pytest.approx(-0.1)


def test_short_circuit_time_is_the_last_value_of_the_time_spent_on_the_workpiece() -> None:
    """The electrode sits on the workpiece from 0.3 s to 0.5 s of a 1 s run: the servo
    drive's cumulative signal ends at 0.2 s, and so does the metric; none given is 0."""
    t = np.linspace(0.0, 1.0, 1001)
    on_workpiece = np.clip(t - 0.3, 0.0, 0.2)
    m = step_metrics(t, np.exp(-t), initial=1.0, reference=0.0, unit="m", velocity=-np.exp(-t),
                     velocity_unit="m_s", short_circuit_time_s=on_workpiece)
    assert m["short_circuit_time_s"] == pytest.approx(0.2, abs=1e-12)
    assert step_metrics(t, np.exp(-t), initial=1.0, reference=0.0, unit="m", velocity=-np.exp(-t),
                        velocity_unit="m_s")["short_circuit_time_s"] == 0.0


def test_short_circuit_time_does_not_depend_on_the_output_interval() -> None:
    """A soft PID without derivative action on the nonlinear plant hits the workpiece and
    rests on it. The time on it is accumulated between the located contact and release instants, so
    the same run reads the same time at 2e-5, 1e-4 and 1e-3 s rows (the steps do not depend
    on the rows); counting 1 µs samples of the stop mode agrees to within a sample per contact."""
    base = edmsim.lee2016().with_values(
        {"controller.kp_v_per_m": 1e5, "controller.kd_v_s_per_m": 0.0, "experiment.edm_duration_s": 0.1}
    )
    times = {}
    for interval in (2e-5, 1e-4, 1e-3):
        run = edmsim.simulate(base.with_values({"solver.output_interval_s": interval}), "edm")
        times[interval] = run.metrics["short_circuit_time_s"]
    fine = edmsim.simulate(base.with_values({"solver.output_interval_s": 1e-6}), "edm")
    held = fine["stop_mode"] == ST_BLOCKED
    contacts = int(np.count_nonzero(np.diff(held.astype(int)) == 1)) + int(held[0])
    assert times[1e-4] > 1e-3, "precondition: the electrode rests on the workpiece for over a millisecond"
    assert times[2e-5] == pytest.approx(times[1e-4], rel=1e-12)
    assert times[1e-3] == pytest.approx(times[1e-4], rel=1e-12)
    assert abs(np.count_nonzero(held[:-1]) * 1e-6 - times[1e-4]) <= 1e-6 * (contacts + 1)


def test_settling_band_is_relative_to_the_given_scale_not_to_the_travel() -> None:
    """A gap closing from 280 um on 21.13 um: with the reference gap as the scale the band is
    0.42 um, so settling takes tau ln(travel / 0.42 um), not tau ln(50)."""
    initial, reference = 280e-6, 21.13e-6
    t, y, v = _first_order(initial, reference)
    m = step_metrics(t, y, initial=initial, reference=reference, unit="m", velocity=v, velocity_unit="m_s",
                     scale=reference)
    a = initial - reference
    assert m["settling_time_s"] == pytest.approx(TAU * math.log(a / (0.02 * reference)), rel=1e-6)
    assert m["settling_time_s"] > 1.5 * math.log(50.0) * TAU


def test_time_to_level_is_the_interpolated_first_crossing() -> None:
    initial, reference, level = 280e-6, 21.13e-6, 100e-6
    t, y, v = _first_order(initial, reference)
    m = step_metrics(t, y, initial=initial, reference=reference, unit="m", velocity=v, velocity_unit="m_s",
                     level=level)
    expected = TAU * math.log((initial - reference) / (level - reference))
    assert m["time_to_level_s"] == pytest.approx(expected, abs=1e-3 * (t[1] - t[0]))
    assert "time_to_level_s" not in _metrics(t, y, v, initial, reference)  # no level, no key
    below = step_metrics(t, y, initial=initial, reference=reference, unit="m", velocity=v, velocity_unit="m_s",
                         level=10e-6)
    assert below["time_to_level_s"] is None  # below the reference: never reached


def _sawtooth(period: float, rise: float, onset: float, t_end: float, dt: float = 1e-3) -> tuple:
    """Stick-slip: flat until ``onset``, then a slow ramp up by ``rise`` and a quick slip back."""
    t = np.arange(0.0, t_end + dt / 2, dt)
    phase = np.clip(t - onset, 0.0, None) % period
    slip = 0.05 * period
    y = np.where(phase < period - slip, rise * phase / (period - slip), rise * (period - phase) / slip)
    return t, np.where(t < onset, 0.0, y)


def test_stick_slip_sawtooth_is_a_limit_cycle_with_its_period_swing_and_onset() -> None:
    period, rise, onset = 1.15, 3e-6, 5.0
    t, y = _sawtooth(period, rise, onset, 20.0)
    m = step_metrics(t, y, initial=0.0, reference=0.0, unit="m", velocity=np.gradient(y, t), velocity_unit="m_s",
                     scale=21.13e-6)
    assert m["limit_cycle"] is True and m["drifting"] is False
    assert m["limit_cycle_period_s"] == pytest.approx(period, rel=0.02)
    assert m["limit_cycle_peak_to_peak_m"] == pytest.approx(rise, rel=0.01)
    # the first turning point is the top of the first ramp
    assert m["limit_cycle_onset_s"] == pytest.approx(onset + 0.95 * period, abs=2e-3)
    # the same swing, 10x smaller than the band: no turning points, no limit cycle
    small = step_metrics(t, y, initial=0.0, reference=0.0, unit="m", velocity=np.gradient(y, t), velocity_unit="m_s",
                         scale=21.13e-5)
    assert small["limit_cycle"] is False and small["limit_cycle_period_s"] is None


def test_an_oscillation_that_stops_or_decays_is_no_limit_cycle() -> None:
    t, y = _sawtooth(1.0, 3e-6, 2.0, 20.0)
    stopped = np.where(t > 17.5, y[np.searchsorted(t, 17.5)], y)  # sticks for good 2.5 periods before the end
    m = step_metrics(t, stopped, initial=0.0, reference=0.0, unit="m", velocity=np.zeros_like(t), velocity_unit="m_s",
                     scale=21.13e-6)
    assert m["limit_cycle"] is False
    ringing = 1e-5 * np.exp(-t / 4.0) * np.sin(2 * math.pi * t)  # decays by e^-1.25 over the tail
    m = step_metrics(t, ringing, initial=0.0, reference=0.0, unit="m", velocity=np.zeros_like(t), velocity_unit="m_s",
                     scale=1e-6)
    # even its last swing (2e-5 e^-5 = 1.3e-7 m) is larger than the 2e-8 m band, but it decays
    assert m["tail_peak_to_peak_m"] > 0.02 * 1e-6
    assert m["limit_cycle"] is False


def test_a_constant_drift_at_the_end_is_flagged_an_exponential_approach_is_not() -> None:
    t = np.linspace(0.0, 0.5, 25_001)
    rate = 2.4e-6  # um/s: an electrode stuck while the gap erodes
    creeping = 15e-6 + rate * t
    m = step_metrics(t, creeping, initial=15e-6, reference=21.13e-6, unit="m", velocity=np.zeros_like(t),
                     velocity_unit="m_s", scale=21.13e-6)
    assert m["end_slope_m_s"] == pytest.approx(rate, rel=1e-9)
    assert m["drifting"] is True  # 1.2 um over one more run length, the band is 0.42 um
    tiny = step_metrics(t, 15e-6 + 0.1 * rate * t, initial=15e-6, reference=21.13e-6, unit="m",
                        velocity=np.zeros_like(t), velocity_unit="m_s", scale=21.13e-6)
    assert tiny["drifting"] is False
    # an exponential approach with tau = T/6, 0.35 % short at the end: moving, but all that is
    # left (the end slope times tau) is well inside the band
    tau = 0.5 / 6
    y = 1.0 - np.exp(-t / tau)
    m = _metrics(t, y, np.zeros_like(t), 0.0, 1.0)
    assert m["end_slope_m_s"] == pytest.approx(np.exp(-0.5 / tau * (1 - 0.125 / 2)) / tau, rel=0.02)
    assert m["drifting"] is False
