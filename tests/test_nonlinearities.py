"""Static servo nonlinearities (``components.nonlinearities``): properties that hold for every
input, checked with hypothesis, and the hysteresis loop of the ideal backlash (Fig. 6b)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from edmsim.components.nonlinearities import (
    SAT_ABOVE,
    SAT_BELOW,
    SAT_LINEAR,
    backlash_play,
    dead_zone,
    kinetic_friction_nm,
    saturation,
    unit_saturation_across,
    unit_saturation_held,
    unit_saturation_margin,
    unit_saturation_region,
)

EPS = np.finfo(float).eps
values = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
widths = st.floats(min_value=0.0, max_value=1e3, allow_nan=False, allow_infinity=False)
positive = st.floats(
    min_value=1e-6, max_value=1e3, allow_nan=False, allow_infinity=False
)
signs = st.sampled_from([1.0, -1.0])


def _ulps(*xs: float) -> float:
    """A rounding allowance of a few ulps of the largest operand."""
    return 4 * EPS * max(1.0, *(abs(x) for x in xs))


# --- dead zone (Fig. 5) ------------------------------------------------------------------
@given(values, widths)
def test_dead_zone_is_odd_symmetric(x: float, d: float) -> None:
    assert dead_zone(-x, d) == -dead_zone(x, d)


@given(values, widths)
def test_dead_zone_never_amplifies_and_keeps_the_sign(x: float, d: float) -> None:
    y = dead_zone(x, d)
    assert abs(y) <= abs(x)
    assert y == 0.0 or math.copysign(1.0, y) == math.copysign(1.0, x)


@given(widths, st.floats(min_value=-1.0, max_value=1.0))
def test_dead_zone_is_zero_inside_the_band(d: float, fraction: float) -> None:
    assert dead_zone(fraction * d, d) == 0.0


@given(widths, positive, positive, signs)
def test_dead_zone_has_slope_one_and_offset_d_outside_the_band(
    d: float, a: float, b: float, s: float
) -> None:
    x1, x2 = s * (d + a), s * (d + a + b)
    y1, y2 = dead_zone(x1, d), dead_zone(x2, d)
    assert y1 == pytest.approx(x1 - s * d, abs=_ulps(x1, d))
    assert (y2 - y1) == pytest.approx(x2 - x1, abs=_ulps(x1, x2, d))


# --- saturation ----------------------------------------------------------------------------
@given(values, positive)
def test_saturation_is_bounded_by_the_limit(x: float, limit: float) -> None:
    assert abs(saturation(x, limit)) <= limit


@given(values, positive)
def test_saturation_is_idempotent(x: float, limit: float) -> None:
    y = saturation(x, limit)
    assert saturation(y, limit) == y


@given(positive, st.floats(min_value=-1.0, max_value=1.0))
def test_saturation_passes_inputs_inside_the_limit_unchanged(
    limit: float, fraction: float
) -> None:
    x = fraction * limit
    assert saturation(x, limit) == x


@given(values, values, positive)
def test_saturation_is_monotone_and_odd(x1: float, x2: float, limit: float) -> None:
    lo, hi = min(x1, x2), max(x1, x2)
    assert saturation(lo, limit) <= saturation(hi, limit)
    assert saturation(-x1, limit) == -saturation(x1, limit)


# --- ideal backlash (Fig. 6b) --------------------------------------------------------------
@given(values, values, widths)
def test_backlash_output_stays_within_b_of_the_input(
    x: float, y_prev: float, b: float
) -> None:
    y = backlash_play(x, y_prev, b)
    assert abs(x - y) <= b + _ulps(x, y_prev, b)


@given(values, st.floats(min_value=-1.0, max_value=1.0), widths)
def test_backlash_output_holds_while_the_input_is_inside_the_gap(
    y_prev: float, fraction: float, b: float
) -> None:
    x = y_prev + fraction * b
    if abs(x - y_prev) <= b:  # guard against rounding in forming x
        assert backlash_play(x, y_prev, b) == y_prev


@given(values, positive, widths, signs)
def test_backlash_output_is_dragged_at_distance_b_in_contact(
    y_prev: float, beyond: float, b: float, s: float
) -> None:
    x = y_prev + s * (b + beyond)
    y = backlash_play(x, y_prev, b)
    assert (y - y_prev) * s > 0  # moves towards the input, never away from it
    assert abs(x - y) == pytest.approx(b, abs=_ulps(x, y_prev, b) * 4)


def _triangle(amplitude: float, n: int) -> np.ndarray:
    up = np.linspace(-amplitude, amplitude, n)
    return np.concatenate([up, up[::-1][1:], up[1:]])


@pytest.mark.parametrize("b", [0.0, 0.1, 0.25])
def test_backlash_loop_width_is_the_total_gap_2b(b: float) -> None:
    """Drive the play with a triangle: on the rising branch y = x - b, on the falling branch
    y = x + b, so at the same output the two inputs differ by the whole gap 2b."""
    amplitude, n = 1.0, 2001
    x = _triangle(amplitude, n)
    y = np.empty_like(x)
    prev = 0.0
    for k, xk in enumerate(x):
        prev = backlash_play(float(xk), prev, b)
        y[k] = prev
    falling = slice(n, 2 * n - 1)  # second half-period: from +A down to -A
    rising = slice(2 * n - 1, None)  # third: from -A up to +A, after a full reversal
    # inside the loop (away from the reversals, where the input first crosses the gap)
    yf, xf = y[falling], x[falling]
    yr, xr = y[rising], x[rising]
    mid_f = xf < amplitude - 2 * b - 1e-9
    mid_r = xr > -amplitude + 2 * b + 1e-9
    np.testing.assert_allclose(yf[mid_f] - xf[mid_f], b, atol=1e-12)
    np.testing.assert_allclose(xr[mid_r] - yr[mid_r], b, atol=1e-12)
    # horizontal width of the loop at output 0: input on the falling branch minus rising = -2b
    x_at_zero_falling = float(np.interp(0.0, yf[::-1], xf[::-1]))
    x_at_zero_rising = float(np.interp(0.0, yr, xr))
    assert x_at_zero_rising - x_at_zero_falling == pytest.approx(2 * b, abs=1e-9)
    # at a reversal the output stands still while the input crosses the gap
    reversal = n - 1  # x = +A, then the input falls
    held = np.flatnonzero(x[reversal : reversal + n] >= amplitude - 2 * b) + reversal
    assert np.all(y[held] == y[reversal])


# --- sliding friction of eq. (3) with a Stribeck curve ----------------------------------
friction_pairs = st.tuples(
    st.floats(min_value=0.0, max_value=1.0), st.floats(min_value=0.0, max_value=1.0)
).map(sorted)


@given(values, signs, friction_pairs, positive)
def test_kinetic_friction_lies_between_coulomb_and_breakaway_with_the_sign_of_the_slip(
    speed: float, s: float, pair: list[float], ws: float
) -> None:
    coulomb, breakaway = pair
    speed = s * abs(speed)  # the slip direction is the sign of the speed while sliding
    for stribeck in (True, False):
        t = kinetic_friction_nm(speed, s, coulomb, breakaway, stribeck, ws)
        assert coulomb * (1 - 1e-12) <= abs(t) <= breakaway * (1 + 1e-12)
        assert t == 0.0 or math.copysign(1.0, t) == s


@given(values, signs, friction_pairs, positive)
def test_kinetic_friction_without_stribeck_is_the_coulomb_torque(
    speed: float, s: float, pair: list[float], ws: float
) -> None:
    coulomb, breakaway = pair
    assert kinetic_friction_nm(speed, s, coulomb, breakaway, False, ws) == s * coulomb


@given(signs, friction_pairs, positive, positive, positive)
def test_stribeck_friction_starts_at_breakaway_and_falls_towards_coulomb(
    s: float, pair: list[float], ws: float, v1: float, dv: float
) -> None:
    coulomb, breakaway = pair
    assert kinetic_friction_nm(0.0, s, coulomb, breakaway, True, ws) == pytest.approx(
        s * breakaway, rel=1e-15, abs=0
    )
    slow = abs(kinetic_friction_nm(s * v1, s, coulomb, breakaway, True, ws))
    fast = abs(kinetic_friction_nm(s * (v1 + dv), s, coulomb, breakaway, True, ws))
    assert fast <= slow  # the Stribeck curve never rises with speed
    # one Stribeck speed: the excess over Coulomb has fallen by exactly e^-1
    at_ws = abs(kinetic_friction_nm(s * ws, s, coulomb, breakaway, True, ws))
    assert at_ws - coulomb == pytest.approx(
        (breakaway - coulomb) * math.exp(-1.0), rel=1e-12, abs=1e-15
    )


@given(values, positive)
def test_the_held_unit_saturation_is_the_static_law_in_the_region_that_holds_the_value(v: float, band: float) -> None:
    region = unit_saturation_region(v, band)
    assert unit_saturation_held(v, band, region) == pytest.approx(saturation(v / band, 1.0), rel=4 * EPS, abs=0.0)
    assert unit_saturation_margin(v, band, region) >= 0.0  # the mode of the value is consistent


@given(values, positive, st.sampled_from([SAT_BELOW, SAT_LINEAR, SAT_ABOVE]))
def test_one_switch_reaches_the_region_of_the_value_from_any_region(v: float, band: float, region: int) -> None:
    """From a region that does not hold ``v`` (its margin <= 0: on its edge at best), one
    switch lands in the one that does, however far it came from (a start with stale modes
    settles in one step); from the region that holds it, the switch crosses the nearer edge."""
    holding = unit_saturation_region(v, band)
    if holding != region:
        assert unit_saturation_margin(v, band, region) <= 0.0
        assert unit_saturation_across(v, band, region) == holding
    elif region == SAT_LINEAR:
        assert unit_saturation_across(v, band, region) == (SAT_ABOVE if v > 0.0 else SAT_BELOW)
    else:
        assert unit_saturation_across(v, band, region) == SAT_LINEAR
