"""Step-response metrics on synthetic responses with known analytic values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from edmsim.components.servo_drive import ST_BLOCKED, ST_FREE
from edmsim.metrics import step_metrics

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
        math.log(50.0) * TAU, abs=dt
    )  # 3.912 tau, to the sample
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


def test_short_circuit_time_is_the_time_spent_on_the_workpiece() -> None:
    """The electrode sits on the workpiece (stop mode 2) from 0.3 s to 0.5 s of a 1 s run."""
    t = np.linspace(0.0, 1.0, 1001)
    stop_mode = np.where((t >= 0.3) & (t < 0.5), ST_BLOCKED, ST_FREE).astype(float)
    m = step_metrics(t, np.exp(-t), initial=1.0, reference=0.0, unit="m", velocity=-np.exp(-t),
                     velocity_unit="m_s", stop_mode=stop_mode)
    assert m["short_circuit_time_s"] == pytest.approx(0.2, abs=1e-12)
    assert step_metrics(t, np.exp(-t), initial=1.0, reference=0.0, unit="m", velocity=-np.exp(-t),
                        velocity_unit="m_s")["short_circuit_time_s"] == 0.0
