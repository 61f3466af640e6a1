"""Sliding-mode controller (``components.controllers.sliding_mode``): it reaches its
boundary layer when an independent linear model predicts, chattering shrinks as the
boundary layer widens, and a bad block is refused."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest
from _support import equivalent_damping_nm_s, equivalent_inertia_kg_m2, screw_radius_m
from scipy import signal

from edmsim import ParameterError, SystemParams, simulate
from edmsim.components.controllers import CONTROLLERS

SMC = {"controller.kind": "sliding_mode"}


def test_reaches_the_boundary_layer_when_the_relay_phase_predicts(preset: SystemParams) -> None:
    """Outside the layer the command is the constant +K, so until s falls to phi the linear
    plant and the derivative filter are an LTI system under a step of K volts; scipy.signal
    gives the instant s = de/dt_filtered + lambda e reaches phi, independently of edmsim."""
    params = preset.with_values({**SMC, "solver.output_interval_s": 1e-6, "experiment.servo_duration_s": 0.02}).linear()
    c, m, e = params.controller, params.motor, params.experiment
    ra, la, kt, ke = (m.armature_resistance_ohm, m.armature_inductance_h, m.torque_constant_nm_per_a,
                      m.back_emf_constant_v_s_per_rad)
    j, b = equivalent_inertia_kg_m2(params), equivalent_damping_nm_s(params)
    r, n = screw_radius_m(params), params.drivetrain.gear_ratio
    tf, lam = c.derivative_filter_time_s, c.surface_slope_per_s
    # states: current, motor speed, motor angle, filter x_f - e0 (all zero at t = 0); input K
    a = np.array([
        [-ra / la, -ke / la, 0.0, 0.0],
        [kt / j, -b / j, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, -r / n / tf, -1.0 / tf],
    ])
    bm = np.array([[c.switching_gain_v / la], [0.0], [0.0], [0.0]])
    e0 = e.initial_electrode_position_m - e.servo_target_position_m
    # e = e0 - (r/n) theta;  s = (e - x_f) / tf + lam e = (-(r/n) theta - (x_f - e0)) / tf + lam e
    cm = np.array([[0.0, 0.0, -r / n * (1.0 / tf + lam), -1.0 / tf]])
    t = np.arange(0.0, 0.02, 1e-7)
    _, s_ltil, _ = signal.lsim((a, bm, cm, np.zeros((1, 1))), np.ones_like(t), t)
    s_lti = s_ltil + lam * e0
    assert s_lti[0] > c.boundary_layer_m_per_s, "precondition: the run starts outside the layer"
    predicted = t[np.argmax(s_lti <= c.boundary_layer_m_per_s)]
    result = simulate(params, "servo", "linear")
    s = result["sliding_surface_m_s"]
    reached = result.time_s[np.argmax(s <= c.boundary_layer_m_per_s)]
    assert np.all(result["voltage_cmd_v"][result.time_s < reached - 1e-6] == c.switching_gain_v)  # relay phase
    assert reached == pytest.approx(predicted, abs=2e-6)
    assert 1e-3 < predicted < 0.02


def test_chattering_shrinks_as_the_boundary_layer_widens_and_the_error_grows(preset: SystemParams) -> None:
    """Sampled at 0.2 ms on the nonlinear servo: a thin layer is a relay (the command jumps
    between +-K at the end of the run), a wide one settles; the price is the steady error."""
    layers = (2e-4, 1e-3, 6e-3, 2e-2)
    rms, error = [], []
    for phi in layers:
        params = preset.with_values(
            {**SMC, "controller.sample_period_s": 2e-4, "controller.boundary_layer_m_per_s": phi}
        )
        result = simulate(params, "servo", "nonlinear")
        u, t = result["voltage_cmd_v"], result.time_s
        tail = u[t > 0.75 * t[-1]]
        rms.append(float(np.sqrt(np.mean((tail - tail.mean()) ** 2))))
        error.append(abs(result.metrics["steady_state_error_m"]))
    assert np.ptp(tail) < 1e-6  # the widest layer does not chatter
    assert rms[0] > 0.8 * params.controller.switching_gain_v  # the thinnest is a relay
    assert all(a >= b - 1e-6 for a, b in itertools.pairwise(rms)), rms  # 1 µV: the settled runs are equal
    assert error[-1] > error[0], error


@pytest.mark.parametrize(
    ("path", "value"),
    [("controller.boundary_layer_m_per_s", 0.0), ("controller.switching_gain_v", -1.0),
     ("controller.surface_slope_per_s", float("nan"))],
)
def test_bad_sliding_mode_block_is_refused_naming_the_field(preset: SystemParams, path: str, value: float) -> None:
    with pytest.raises(ParameterError, match=path.replace(".", r"\.")):
        preset.with_values({**SMC, path: value})


def test_an_unknown_controller_kind_lists_the_kinds(preset: SystemParams) -> None:
    message = f"controller.kind = 'fuzzy_pd' is not allowed: choose one of {', '.join(map(repr, CONTROLLERS))}."
    with pytest.raises(ParameterError, match=re.escape(message)):
        preset.with_values({"controller.kind": "fuzzy_pd"})
