"""Fuzzy gap controller (``components.controllers.fuzzy``): the inference equals a
hand-computed one at chosen points, the memberships form a partition of unity, and the
rule surface is odd and monotone, so the loop has the sign of a PD."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from edmsim import SystemParams, simulate
from edmsim.components.controllers.fuzzy import infer, membership


@pytest.mark.parametrize(
    ("e", "de", "expected"),
    [
        # E: ZE 0.5, PS 0.5; dE: ZE 1 -> rules (ZE,ZE)->0 and (PS,ZE)->1/2, each 0.5: U = 0.25
        (0.25, 0.0, 0.25),
        # E: PS 0.5, PB 0.5; dE: NS 0.5, ZE 0.5 -> (PS,NS)->0, (PS,ZE)->1/2, (PB,NS)->1/2,
        # (PB,ZE)->1, each 0.5: U = (0 + 0.5 + 0.5 + 1) / 4 = 0.5
        (0.75, -0.25, 0.5),
        # E: ZE 0.8, PS 0.2; dE: NS 0.4, ZE 0.6 -> (ZE,NS)->-1/2 w .4, (ZE,ZE)->0 w .6,
        # (PS,NS)->0 w .2, (PS,ZE)->1/2 w .2: U = (-0.2 + 0.1) / 1.4
        (0.1, -0.2, (-0.2 + 0.1) / 1.4),
        # beyond the range the shoulders hold: PB and NB give +-1, and the two cancel
        (3.0, 0.0, 1.0), (-3.0, -0.1, -1.0), (5.0, -5.0, 0.0),
    ],
)
def test_inference_equals_the_hand_computed_rule_base(e: float, de: float, expected: float) -> None:
    assert infer(e, de) == pytest.approx(expected, rel=1e-12, abs=1e-15)


@given(st.floats(-3.0, 3.0))
def test_memberships_sum_to_one_and_overlap_at_most_two_sets(x: float) -> None:
    mu = [membership(x, k) for k in range(5)]
    assert sum(mu) == pytest.approx(1.0, abs=1e-12)
    assert sum(m > 0.0 for m in mu) <= 2


@given(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(0.0, 1.0))
def test_the_rule_surface_is_odd_bounded_and_monotone(e: float, de: float, step: float) -> None:
    u = infer(e, de)
    assert -1.0 <= u <= 1.0
    assert infer(-e, -de) == pytest.approx(-u, abs=1e-12)
    assert infer(e + step, de) >= u - 1e-12 and infer(e, de + step) >= u - 1e-12


def test_fuzzy_controller_brings_the_servo_to_its_target_in_both_loops(preset: SystemParams) -> None:
    params = preset.with_values({"controller.kind": "fuzzy"})
    for experiment in ("servo", "edm"):
        linear = simulate(params, experiment, "linear").metrics
        assert abs(linear["steady_state_error_m"]) < 0.1e-6, experiment  # no friction: a PD settles on target
        assert linear["settling_time_s"] < 0.2
