"""Servo motions: the jump's reference geometry, the jump in closed loop, the retract on
short circuit, and their validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from edmsim import SystemParams, simulate
from edmsim.components import servo_motions as sm
from edmsim.errors import ParameterError
from edmsim.simulation.experiments import system_of


def test_jump_reference_is_a_trapezoid_of_the_height_at_the_speed() -> None:
    speed, height, base, start = 0.02, 2e-4, 30e-6, 0.1
    p = np.zeros(len(sm.PARAMS))
    p[sm.SPEED] = speed
    c = np.zeros(len(sm.MEMORY))
    c[sm.C_PHASE], c[sm.C_START], c[sm.C_BASE], c[sm.C_HEIGHT] = sm.UP, start, base, height
    rise = height / speed
    assert sm.motion_reference_m(start, c, p) == base
    assert sm.motion_reference_m(start + 0.25 * rise, c, p) == pytest.approx(base + 0.25 * height, rel=1e-12)
    assert sm.motion_reference_m(start + rise, c, p) == pytest.approx(base + height, rel=1e-12)
    c[sm.C_PHASE] = sm.DOWN
    assert sm.motion_reference_m(start + rise, c, p) == pytest.approx(base + height, rel=1e-12)
    assert sm.motion_reference_m(start + 1.5 * rise, c, p) == pytest.approx(base + 0.5 * height, rel=1e-12)
    assert sm.motion_reference_m(start + 2.0 * rise, c, p) == pytest.approx(base, abs=1e-18)


def test_jump_period_must_leave_time_for_the_travel(preset: SystemParams) -> None:
    with pytest.raises(ParameterError, match=r"motions\.jump_period_s = 0\.01 is not allowed"):
        preset.with_values({"motions.jump_enabled": True, "motions.jump_period_s": 0.01})
    assert not preset.motions.any_enabled  # the paper's runs have no motions (and no extra component)
    assert "servo_motions" not in {c.name for c in system_of(preset, "edm").components}


def test_jump_in_closed_loop_retracts_by_the_height_and_comes_back(preset: SystemParams) -> None:
    """Average process, linear servo, jump at 0.12 s: the electrode follows the trapezoid up
    by the height and, back under gap control, returns to the gap it held before the jump
    (the linear servo has no stiction to stop it elsewhere)."""
    height, speed = 1e-4, 0.01
    params = preset.with_values({
        "motions.jump_enabled": True, "motions.jump_height_m": height, "motions.jump_speed_m_s": speed,
        "motions.jump_period_s": 0.12, "experiment.edm_duration_s": 0.2,
    })
    result = simulate(params, "edm", model="linear")
    t, gap, phase = result.time_s, result["gap_m"], result["motion_phase"]
    moving = np.flatnonzero(phase > 0)
    assert result["jumps"][-1] == 1.0
    start, end = t[moving[0]], t[moving[-1]]
    assert start == pytest.approx(0.12, abs=2 * result.solver.output_interval_s)
    assert end - start == pytest.approx(2 * height / speed, abs=2 * result.solver.output_interval_s)
    before = gap[np.searchsorted(t, 0.115)]
    peak = gap[moving].max()
    assert peak - before > 0.8 * height  # the PID lags its ramp, but follows most of it
    assert peak - before < 1.1 * height
    after = gap[-1]
    assert abs(after - before) < 0.5e-6  # gap control takes over at the same working gap


def test_retract_on_short_circuit_lifts_the_electrode(preset: SystemParams) -> None:
    """A pulse run whose debris bridges the gap at almost every pulse: short-circuit
    windows start retracts, whose reference rises above the electrode's position."""
    params = preset.with_values({
        "process.model": "pulse", "motions.short_retract_enabled": True, "motions.short_retract_height_m": 2e-5,
        "experiment.edm_duration_s": 0.08, "pulse.debris_bridge_fraction": 1e-4,  # bridges nearly every pulse
    })
    result = simulate(params, "edm")
    retracts = result["short_retracts"][-1]
    assert retracts >= 1
    assert math.isfinite(result["gap_m"][-1])
    rising = result["motion_phase"] == sm.UP
    assert np.all(result["motion_reference_m"][rising] >= result["electrode_position_m"][rising] - 1e-7)
