"""Compensated PID (``components.controllers.compensated_pid``): with everything off it is
the PID; the friction feed-forward with the exact friction model makes the servo track like
the frictionless one; the dead-zone inverse undoes the dead band."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from edmsim import ParameterError, SystemParams, lee2016, simulate
from edmsim.components.controllers.compensated_pid import compensation
from edmsim.components.nonlinearities import dead_zone
from edmsim.simulation.experiments import system_for

KIND = {"controller.kind": "compensated_pid"}


def _position(params: SystemParams) -> np.ndarray:
    return simulate(params, "servo", "nonlinear")["electrode_position_m"]


def test_with_every_compensation_off_it_is_the_pid(preset: SystemParams) -> None:
    off = preset.with_values({**KIND, "controller.friction_feedforward": False, "controller.dead_zone_inverse": False,
                              "controller.backlash_inverse": False})
    np.testing.assert_allclose(_position(off), _position(preset), rtol=0, atol=1e-12)


def _travel(params: SystemParams) -> float:
    return params.experiment.initial_electrode_position_m - params.experiment.servo_target_position_m


def _deviations_m(plant: SystemParams, ideal: SystemParams) -> tuple[float, float]:
    """The largest distance of the servo position on ``plant`` from the PID's on ``ideal``
    (the plant without the nonlinearity compensated): with the plain PID, and compensated."""
    target = _position(ideal)
    plain, compensated = (float(np.max(np.abs(_position(p) - target))) for p in (plant, plant.with_values(KIND)))
    return plain, compensated


def test_friction_feedforward_with_the_exact_model_tracks_like_the_frictionless_servo(preset: SystemParams) -> None:
    """Friction only (dead band and backlash off): the feed-forward of the plant's own
    Coulomb/Stribeck curve brings the run within 0.2 % of the travel of the frictionless one
    (the stuck phases and the current's lag behind the voltage are what is left), at least
    5 times closer than the plain PID."""
    plant = preset.with_values({"dead_zone.enabled": False, "backlash.enabled": False})
    plain, compensated = _deviations_m(plant, plant.with_values({"friction.enabled": False}))
    assert compensated <= 2e-3 * _travel(plant)
    assert compensated * 5 <= plain


@given(st.floats(0.0, 10.0), st.floats(0.02, 30.0), st.sampled_from([-1.0, 1.0]))
def test_dead_zone_inverse_is_undone_by_the_dead_band_outside_its_smoothing(
    width_v: float, magnitude_v: float, sign: float
) -> None:
    system = system_for("servo", "compensated_pid")
    params = lee2016().with_values({**KIND, "controller.friction_feedforward": False,
                                    "controller.dead_zone_from_model": False,
                                    "controller.dead_zone_half_width_v": width_v})
    p = system.pack(params)[slice(*system.slices["compensated_pid"].p)]
    u = sign * magnitude_v  # >= the 0.01 V smoothing
    assert dead_zone(u + compensation(u, 0.0, p), width_v) == pytest.approx(u, rel=1e-12, abs=1e-12)


def test_dead_zone_inverse_brings_the_servo_back_to_the_one_without_a_dead_band(preset: SystemParams) -> None:
    plant = preset.with_values({"friction.enabled": False, "backlash.enabled": False})
    plain, compensated = _deviations_m(plant, plant.with_values({"dead_zone.enabled": False}))
    assert compensated <= 1e-3 * _travel(plant)
    assert compensated * 5 <= plain


def test_breakaway_below_coulomb_is_refused(preset: SystemParams) -> None:
    with pytest.raises(ParameterError, match=r"controller\.breakaway_torque_nm = 0\.001 is not allowed"):
        preset.with_values({**KIND, "controller.coulomb_torque_nm": 2e-3, "controller.breakaway_torque_nm": 1e-3})


@pytest.mark.parametrize("widening", [5.0, 20.0])
def test_backlash_inverse_removes_the_limit_cycle_of_the_position_loop(preset: SystemParams, widening: float) -> None:
    """With 5x and 20x the preset's backlash the PID's integral action hunts across the gap
    (MODEL.md: a real nonlinear effect); the switching inverse on the measured deflection
    keeps the motor on the driving flank, and the hunting stops (friction compensation and
    dead-zone inverse off, so the backlash inverse alone is tested)."""
    plant = preset.with_values({"experiment.servo_duration_s": 1.0,
                                "backlash.half_width_rad": widening * preset.backlash.half_width_rad})
    plain = simulate(plant, "servo", "nonlinear").metrics
    inverse = simulate(plant.with_values({**KIND, "controller.friction_feedforward": False,
                                          "controller.dead_zone_inverse": False}), "servo", "nonlinear").metrics
    assert plain["limit_cycle"] and plain["tail_peak_to_peak_m"] > 10e-6, "precondition: the PID hunts"
    assert not inverse["limit_cycle"]
    assert inverse["tail_peak_to_peak_m"] < 0.01 * plain["tail_peak_to_peak_m"]
    assert inverse["itae_m_s2"] < plain["itae_m_s2"]
