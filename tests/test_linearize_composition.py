"""Generic linearisation of a composition (``edmsim.studies.linearize.linearize_composition``):
the Jacobians of the compiled right-hand side equal the hand-derived linear servo and EDM
loop (the oracle) to 1e-6, follow a plant law's analytic slope (Stribeck), predict another
controller kind's nonlinear run with an error of second order in the step, and are refused
where they do not exist."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

import edmsim
from edmsim import ParameterError, SystemParams
from edmsim.components.process.equations import reference_gap_m
from edmsim.studies.linearize import LinearComposition, linearize, linearize_composition

TARGET = "position_reference.servo_target_position_m"


def _servo(params: SystemParams, state: dict[str, float] | None = None,
           modes: dict[str, str] | None = None) -> LinearComposition:
    """The servo loop from its reference to the electrode position."""
    return linearize_composition(params, "servo", inputs=[TARGET], outputs=["electrode_position_m"], state=state,
                                 modes=modes)


def _frequency_response(model: object, omega: np.ndarray) -> np.ndarray:
    return np.asarray(ct.frequency_response(model, omega).complex).ravel()


def _band(*models: object) -> np.ndarray:
    """300 frequencies over the loop's band, from its slowest to ten times its fastest pole.
    Beyond the top, |G| has rolled off by 1e7 or more. Below the bottom, a channel that
    vanishes at DC (integral action rejects a steady recession) is a small difference: there
    the generic EDM model's relative error grows as 1/omega^2 (1e-6 at a tenth of the slowest
    pole, 1e-4 at a hundredth), because a 1e-12 mismatch between the columns of the two
    positions (screw angle and workpiece) leaves the loop's translation mode uncancelled."""
    poles = np.abs(np.concatenate([ct.poles(m) for m in models]))
    poles = poles[poles > 1e-6 * poles.max()]
    return np.geomspace(poles.min(), 10 * poles.max(), 300)


def _nonzero_poles(model: object) -> tuple[np.ndarray, np.ndarray]:
    """The poles sorted, split into those near zero (below 1e-9 of the largest) and the rest."""
    poles = np.asarray(ct.poles(model))
    small = np.abs(poles) < 1e-9 * np.abs(poles).max()
    return np.sort_complex(poles[~small]), poles[small]


def _servo_drive_angle(params: SystemParams, position_m: float) -> dict[str, float]:
    """The screw and motor angles that put a rigid drive's electrode at ``position_m`` (the
    gap, over the fresh workpiece at 0)."""
    d = params.drivetrain
    screw = (params.experiment.initial_electrode_position_m - position_m) / (d.lead_m / (2 * math.pi))
    return {"screw_angle_rad": screw, "motor_angle_rad": d.gear_ratio * screw}


def test_the_generic_servo_model_equals_the_hand_derived_linear_servo(preset: SystemParams) -> None:
    """Reference to position: the frequency responses agree to 1e-6 at 300 frequencies, the
    poles agree, and the two states the hand model folds away (a rigid drive's motor angle,
    which nothing reads, and its screw speed) add two poles at exactly zero."""
    generic = _servo(preset.linear())
    hand = linearize(preset).closed_loop
    omega = _band(hand)
    g, h = _frequency_response(generic.model, omega), _frequency_response(hand, omega)
    assert np.max(np.abs(g - h) / np.abs(h)) < 1e-6
    poles, zero = _nonzero_poles(generic.model)
    assert poles == pytest.approx(np.sort_complex(ct.poles(hand)), rel=1e-6)
    assert zero.tolist() == [0.0, 0.0]
    assert generic.model.input_labels == [TARGET.replace(".", "_")]
    assert generic.modes["friction"] == "free" and generic.modes["backlash"] == "rigid"


def test_the_generic_edm_loop_equals_the_hand_derived_one_on_both_disturbance_channels(preset: SystemParams) -> None:
    """About the reference gap, the hand model's recession speed is minus a rate on the
    workpiece position (the surface recedes as w decreases) and its voltage disturbance ``n``
    enters the filter as the rate ``n / T_v``: both channels to the gap agree to 1e-6, with the
    gap-voltage slope (eq. 7 through eq. 6) and the recession slope (eq. 5) taken by
    differences of the compiled process."""
    params = preset.linear().with_values({"experiment.servo_target_position_m": 1e-6,
                                          "experiment.initial_electrode_position_m": reference_gap_m(preset)})
    generic = linearize_composition(params, "edm", inputs=["workpiece_position_m", "measured_gap_voltage_v"],
                                    outputs=["gap_m"])
    hand = linearize(params, "edm").closed_loop
    tv = params.process.voltage_filter_time_s
    omega = _band(hand)
    for k, scale in ((0, -1.0), (1, 1.0 / tv)):
        g = scale * _frequency_response(generic.model[0, k], omega)
        h = _frequency_response(hand[0, k], omega)
        assert np.max(np.abs(g - h) / np.abs(h)) < 1e-6, k
    poles, _ = _nonzero_poles(generic.model)
    assert poles == pytest.approx(np.sort_complex(ct.poles(hand)), rel=1e-6)
    # off an equilibrium: the surface recedes at eq. (5)'s speed, the operating point's drift
    op = linearize(params, "edm").operating_point
    assert -generic.drift["workpiece_position_m"] == pytest.approx(op.recession_speed_m_s, rel=1e-12)
    assert generic.outputs["gap_m"] == pytest.approx(op.reference_gap_m, rel=1e-12)


def test_the_sliding_motor_has_the_stribeck_slope_as_damping(preset: SystemParams) -> None:
    """The open loop, the motor sliding at 0.6 omega_s: d(domega/dt)/domega is
    ``-(B_eq + T_f'(omega)) / J_eq`` with the slope of the Stribeck curve
    ``T_f' = -2 (T_S - T_C) omega / omega_s^2 exp(-(omega/omega_s)^2)``, to 1e-6."""
    params = preset.with_values({"dead_zone.enabled": False, "saturation.enabled": False, "backlash.enabled": False})
    fr, m, d = params.friction, params.motor, params.drivetrain
    speed = 0.6 * fr.stribeck_velocity_rad_s
    lin = linearize_composition(params, "open-loop", inputs=["voltage_step.open_loop_voltage_v"],
                                outputs=["motor_speed_rad_s"], state={"motor_speed_rad_s": speed},
                                modes={"friction": "sliding +"})
    r = d.lead_m / (2 * math.pi)
    j = m.rotor_inertia_kg_m2 + (d.screw_inertia_kg_m2 + d.ram_mass_kg * r * r) / d.gear_ratio**2
    b = m.viscous_friction_nm_s_per_rad + d.screw_viscous_friction_nm_s_per_rad / d.gear_ratio**2
    ws, dt = fr.stribeck_velocity_rad_s, fr.breakaway_torque_nm - fr.coulomb_torque_nm
    slope = -2 * dt * speed / ws**2 * math.exp(-((speed / ws) ** 2))
    k = lin.model.state_labels.index("motor_speed_rad_s")
    assert lin.model.A[k, k] == pytest.approx(-(b + slope) / j, rel=1e-6)
    assert slope < 0 and -(b + slope) / j > 0  # below omega_s the Stribeck drop is negative damping


def _deviation_response(lin: LinearComposition, start: LinearComposition, time_s: np.ndarray) -> np.ndarray:
    """The linear model's output from the state ``start`` (as a deviation from ``lin``'s
    operating point), inputs held."""
    x0 = [start.state[name] - lin.state[name] for name in lin.model.state_labels]
    response = ct.forced_response(lin.model, time_s, np.zeros((lin.model.ninputs, time_s.size)), X0=x0)
    return np.asarray(response.outputs).reshape(lin.model.noutputs, -1)[0]


def test_a_sliding_mode_servo_inside_its_boundary_layer_follows_its_generic_linear_model(
    preset: SystemParams,
) -> None:
    """Inside the boundary layer the sliding-mode law is the PD ``(K/phi)(de/dt + lambda e)``:
    on the linear plant the whole loop is linear, so the nonlinear hybrid run from a 9 um step
    equals the generic linear model about the target (an equilibrium) to solver accuracy."""
    params = preset.linear().with_values({"controller.kind": "sliding_mode",
                                          "experiment.initial_electrode_position_m": 30e-6,
                                          "experiment.servo_duration_s": 0.05})
    target = params.experiment.servo_target_position_m
    at_target = _servo(params, _servo_drive_angle(params, target))
    assert max(abs(v) for v in at_target.drift.values()) < 1e-9  # the target is an equilibrium (to rounding)
    assert at_target.modes["boundary_layer"] == "inside"
    start = _servo(params)
    run = edmsim.simulate(params, "servo", "linear")
    phi = params.controller.boundary_layer_m_per_s  # type: ignore[attr-defined]
    assert np.max(np.abs(run["sliding_surface_m_s"])) < phi  # the run never leaves the layer
    predicted = target + _deviation_response(at_target, start, run.time_s)
    travel = params.experiment.initial_electrode_position_m - target
    assert np.max(np.abs(predicted - run["electrode_position_m"])) < 1e-6 * travel


def test_the_linear_edm_gap_error_is_of_second_order_in_the_step(preset: SystemParams) -> None:
    """The EDM loop with the sliding-mode controller on a workpiece that does not erode
    (removal constant 0, so the reference gap is an equilibrium): the only nonlinearity is the
    gap voltage of eqs. (6)-(7). From the reference gap plus 0.4 um and 0.2 um, the linear
    model about the reference gap misses the nonlinear run by an error of second order in the
    step: a quarter when the step halves (within 5 %), and a few per cent of the step."""
    base = preset.linear().with_values({"controller.kind": "sliding_mode", "process.removal_constant": 0.0,
                                        "experiment.servo_target_position_m": 1e-6, "experiment.edm_duration_s": 0.2,
                                        "solver.rtol": 1e-11, "solver.atol": 1e-13})
    gap = reference_gap_m(base)
    errors = []
    for step in (0.4e-6, 0.2e-6):
        params = base.with_values({"experiment.initial_electrode_position_m": gap + step})
        lin = linearize_composition(params, "edm", inputs=["gap_sensor.reference_voltage_v"], outputs=["gap_m"],
                                    state=_servo_drive_angle(params, gap))
        assert lin.outputs["gap_m"] == pytest.approx(gap, rel=1e-12)
        assert max(abs(v) for v in lin.drift.values()) < 1e-9  # at rest on the reference gap (Vg = Vref to rounding)
        start = linearize_composition(params, "edm", inputs=["gap_sensor.reference_voltage_v"], outputs=["gap_m"])
        run = edmsim.simulate(params, "edm", "linear")
        predicted = gap + _deviation_response(lin, start, run.time_s)
        assert abs(run["gap_m"][-1] - gap) < 0.01 * step  # the run settles back on the reference gap
        errors.append(float(np.max(np.abs(predicted - run["gap_m"]))))
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.05)
    assert errors[0] < 0.05 * 0.4e-6


def test_linearize_composition_refuses_points_without_a_jacobian(preset: SystemParams) -> None:
    with pytest.raises(ParameterError, match=r"modes\['friction'\] = 'stuck' is not allowed for linearisation"):
        _servo(preset)  # the nonlinear servo starts at rest, stuck
    rigid = preset.with_values({"backlash.enabled": False})
    with pytest.raises(ParameterError, match="guard 'friction'"):  # sliding at zero speed: on the slip guard
        _servo(rigid, modes={"friction": "sliding +"})
    no_friction = preset.with_values({"friction.enabled": False})
    with pytest.raises(ParameterError, match=r"modes\['backlash'\] = 'gap' is not allowed"):
        _servo(no_friction)  # the gear starts in the middle of its play
    sampled = preset.linear().with_values({"controller.sample_period_s": 1e-4})
    with pytest.raises(ParameterError, match="time events"):
        _servo(sampled)
    with pytest.raises(ParameterError, match="'gap_m' is not a signal"):
        linearize_composition(preset.linear(), "servo", inputs=[TARGET], outputs=["gap_m"])
    with pytest.raises(ParameterError, match=r"'pid\.kp' is neither a parameter nor a state"):
        linearize_composition(preset.linear(), "servo", inputs=["pid.kp"], outputs=["electrode_position_m"])
    with pytest.raises(ParameterError, match=r"modes\['friction'\] = 'sticky' is not allowed"):
        _servo(preset.linear(), modes={"friction": "sticky"})
    with pytest.raises(ParameterError, match="'angle' is not a state"):
        _servo(preset.linear(), state={"angle": 1.0})
