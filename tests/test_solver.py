"""The compiled solver (``solver.hybrid`` on the composed systems): analytic motor
response, stiction, backlash, lead-screw kinematics, the energy balance, the PID integrator
clamp, the electrode on the workpiece, and failures reported as a status."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _support import (
    ENERGY_TERMS,
    column,
    equivalent_damping_nm_s,
    equivalent_inertia_kg_m2,
    run,
    screw_radius_m,
    touching_start,
)
from scipy import signal

from edmsim import SystemParams
from edmsim.components.amplifier import input_range_v
from edmsim.components.controllers.pid import IN_HOLD
from edmsim.components.servo_drive import (
    BL_GAP,
    BL_NEG,
    BL_POS,
    BL_UNLOADED_NEG,
    BL_UNLOADED_POS,
    FR_POS,
    FR_STUCK,
)
from edmsim.engine.system import KernelRun
from edmsim.simulation.experiments import system_for
from edmsim.solver.status import STATUS_MAX_STEPS, STATUS_OK

STEP_VOLTAGE = "voltage_step.open_loop_voltage_v"


def _open_loop_only_friction(
    preset: SystemParams, volts: float, **changes: float
) -> SystemParams:
    """Open loop with friction on and the dead zone and backlash off (MODEL.md, stiction)."""
    values = {
        "dead_zone.enabled": False,
        "backlash.enabled": False,
        "experiment.open_loop_voltage_v": volts,
    }
    values.update(changes)
    return preset.with_values(values)


def _between_coulomb_and_breakaway(preset: SystemParams, **changes: float) -> SystemParams:
    """:func:`_open_loop_only_friction` at the voltage whose steady drive torque ``Kt U / R`` lies
    midway between the Coulomb and the breakaway torque."""
    f, m = preset.friction, preset.motor
    torque = 0.5 * (f.coulomb_torque_nm + f.breakaway_torque_nm)
    return _open_loop_only_friction(preset, torque * m.armature_resistance_ohm / m.torque_constant_nm_per_a, **changes)


def _one_second_open_loop(params: SystemParams) -> KernelRun:
    """1 s of the open loop at the tolerances the stiction tests and their control case share."""
    return run(params, "open-loop", 1.0, rtol=1e-8, atol=1e-11, output_interval_s=1e-3, max_step_s=1e-2)


# --- eqs. (1)-(2): the linear motor -------------------------------------------------------------
def test_linear_open_loop_speed_matches_the_analytic_second_order_step_response(
    preset: SystemParams,
) -> None:
    """La di/dt = u - Ra i - Ke w, J_eq dw/dt = Kt i - B_eq w, with J_eq and B_eq of the whole
    drivetrain reflected to the motor; the exact step response from scipy.signal."""
    params = preset.linear()
    m, u = params.motor, params.experiment.open_loop_voltage_v
    j_eq, b_eq = equivalent_inertia_kg_m2(params), equivalent_damping_nm_s(params)
    ra, la, kt, ke = (
        m.armature_resistance_ohm,
        m.armature_inductance_h,
        m.torque_constant_nm_per_a,
        m.back_emf_constant_v_s_per_rad,
    )
    a = np.array([[-ra / la, -ke / la], [kt / j_eq, -b_eq / j_eq]])
    b = np.array([[u / la], [0.0]])  # unit step scaled by the step voltage
    duration = 0.1
    out = run(
        params,
        "open-loop",
        duration,
        rtol=1e-10,
        atol=1e-12,
        output_interval_s=1e-4,
        max_step_s=2e-4,
    )
    t = column(out, "time_s")
    _, y, _ = signal.lsim((a, b, np.eye(2), np.zeros((2, 1))), np.ones_like(t), t)
    omega_ss = kt * u / (ra * b_eq + kt * ke)
    speed_error = np.max(np.abs(column(out, "motor_speed_rad_s") - y[:, 1])) / omega_ss
    current_error = np.max(np.abs(column(out, "current_a") - y[:, 0])) / (u / ra)
    assert speed_error < 1e-6
    assert current_error < 1e-6
    # the steady state is the textbook Kt U / (R B + Kt Ke)
    assert y[-1, 1] == pytest.approx(omega_ss, rel=1e-2)


def test_nonlinear_open_loop_settles_at_the_speed_dead_zone_and_coulomb_friction_allow(
    preset: SystemParams,
) -> None:
    """Steady state with dead band d and Coulomb torque T_C (Stribeck term gone at speed):
    Kt (U - d - Ke w) / R = B_eq w + T_C, so the nonlinear motor is slower (Fig. 9)."""
    params = preset
    m, u = params.motor, params.experiment.open_loop_voltage_v
    d, tc = params.dead_zone.half_width_v, params.friction.coulomb_torque_nm
    kt, ke, ra = (
        m.torque_constant_nm_per_a,
        m.back_emf_constant_v_s_per_rad,
        m.armature_resistance_ohm,
    )
    expected = (kt * (u - d) / ra - tc) / (
        equivalent_damping_nm_s(params) + kt * ke / ra
    )
    linear_expected = kt * u / (ra * equivalent_damping_nm_s(params) + kt * ke)
    out = run(params, "open-loop", 0.4, rtol=1e-9, atol=1e-12, output_interval_s=1e-3)
    assert (
        expected / params.friction.stribeck_velocity_rad_s > 10
    )  # Stribeck excess is e^-100: nil
    assert column(out, "motor_speed_rad_s")[-1] == pytest.approx(expected, rel=1e-6)
    assert expected < linear_expected


# --- eq. (3): stiction ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "inductance_factor", [1.0, 300.0], ids=["step-torque", "slow-ramp-torque"]
)
@pytest.mark.parametrize(
    "level", [0.05, 0.5, 0.95], ids=["near-coulomb", "mid", "near-breakaway"]
)
def test_stuck_shaft_does_not_move_below_breakaway(
    preset: SystemParams, level: float, inductance_factor: float
) -> None:
    """A drive torque Kt U / R between Coulomb and breakaway: above Coulomb, so a smoothed
    (tanh) friction would creep, but below breakaway, so the shaft must stay exactly still.
    A 300x inductance makes the current (and torque) ramp up slowly instead of stepping."""
    f, m = preset.friction, preset.motor
    torque = f.coulomb_torque_nm + level * (f.breakaway_torque_nm - f.coulomb_torque_nm)
    volts = torque * m.armature_resistance_ohm / m.torque_constant_nm_per_a
    params = _open_loop_only_friction(
        preset,
        volts,
        **{"motor.armature_inductance_h": m.armature_inductance_h * inductance_factor},
    )
    out = _one_second_open_loop(params)
    current = column(out, "current_a")
    assert current[-1] == pytest.approx(
        volts / m.armature_resistance_ohm, rel=1e-3
    )  # full torque is reached
    assert np.all(column(out, "motor_angle_rad") == 0.0)
    assert np.all(column(out, "motor_speed_rad_s") == 0.0)
    assert np.all(
        column(out, "electrode_position_m")
        == params.experiment.initial_electrode_position_m
    )
    assert np.all(column(out, "friction_mode") == FR_STUCK)


def test_stuck_shaft_does_not_creep_over_a_long_run(preset: SystemParams) -> None:
    params = _between_coulomb_and_breakaway(
        preset, **{"motor.armature_inductance_h": 100 * preset.motor.armature_inductance_h}
    )
    out = run(
        params,
        "open-loop",
        20.0,
        rtol=1e-6,
        atol=1e-9,
        output_interval_s=0.05,
        max_step_s=0.05,
    )
    assert np.all(column(out, "motor_angle_rad") == 0.0)
    assert np.all(column(out, "motor_speed_rad_s") == 0.0)
    assert out.stats["events"] == 0


def test_same_torque_moves_the_shaft_without_stiction(preset: SystemParams) -> None:
    """Control case: the torque of the stuck tests exceeds Coulomb, so with breakaway = Coulomb it slides."""
    params = _between_coulomb_and_breakaway(preset, **{"friction.stiction_enabled": False})
    out = _one_second_open_loop(params)
    assert column(out, "motor_angle_rad")[-1] > 0.0
    assert column(out, "motor_speed_rad_s")[-1] > 0.0


@pytest.mark.parametrize("overdrive", [1.2, 2.0, 10.0])
def test_shaft_breaks_away_when_the_rising_current_torque_reaches_breakaway(
    preset: SystemParams, overdrive: float
) -> None:
    """i(t) = U/R (1 - e^(-t R/L)) at rest, so motion starts at t_b = -(L/R) ln(1 - T_S R / (Kt U))."""
    f, m = preset.friction, preset.motor
    volts = (
        overdrive
        * f.breakaway_torque_nm
        * m.armature_resistance_ohm
        / m.torque_constant_nm_per_a
    )
    params = _open_loop_only_friction(preset, volts)
    tau_e = m.armature_inductance_h / m.armature_resistance_ohm
    t_break = -tau_e * math.log(
        1
        - f.breakaway_torque_nm
        * m.armature_resistance_ohm
        / (m.torque_constant_nm_per_a * volts)
    )
    dt = 1e-7
    out = run(
        params,
        "open-loop",
        t_break + 50 * dt + 1e-5,
        rtol=1e-10,
        atol=1e-13,
        output_interval_s=dt,
    )
    t, speed, angle = (
        column(out, "time_s"),
        column(out, "motor_speed_rad_s"),
        column(out, "motor_angle_rad"),
    )
    assert np.all(speed[t < t_break - dt] == 0.0) and np.all(
        angle[t < t_break - dt] == 0.0
    )
    assert np.all(speed[t > t_break + dt] > 0.0)
    assert column(out, "friction_mode")[-1] == FR_POS


# --- backlash (Fig. 6b) -------------------------------------------------------------------------
def _screw_angle(out, params: SystemParams) -> np.ndarray:
    return (
        params.experiment.initial_electrode_position_m
        - column(out, "electrode_position_m")
    ) / screw_radius_m(params)


def _first_load_motion(out, params: SystemParams) -> int:
    moved = np.flatnonzero(
        column(out, "electrode_position_m")
        != params.experiment.initial_electrode_position_m
    )
    assert moved.size, "the load never moved"
    return int(moved[0])


@pytest.fixture(scope="module")
def backlash_params(preset: SystemParams) -> SystemParams:
    return preset.with_values({"backlash.enabled": True})


@pytest.mark.parametrize("direction", [1.0, -1.0], ids=["forward", "reverse"])
def test_load_stays_still_until_the_motor_has_turned_n_b(
    backlash_params: SystemParams, direction: float
) -> None:
    """From rest the gear sits mid-gap: the motor turns n b (either way) before the flank is met."""
    params = backlash_params
    n, b = params.drivetrain.gear_ratio, params.backlash.half_width_rad
    dt = 1e-6
    volts = direction * params.experiment.open_loop_voltage_v
    out = run(
        params,
        "open-loop",
        3e-3,
        param_changes={STEP_VOLTAGE: volts},
        rtol=1e-10,
        atol=1e-13,
        output_interval_s=dt,
    )
    k = _first_load_motion(out, params)
    motor_turn = column(out, "motor_angle_rad") / n  # in screw radians
    # before the flank the load is exactly still; the motor has not yet turned b
    assert np.all(direction * motor_turn[:k] <= b * (1 + 1e-9))
    assert np.all(column(out, "backlash_mode")[:k] == BL_GAP)
    # it starts to move within one output interval of the motor reaching b
    step = abs(column(out, "motor_speed_rad_s")[k]) / n * dt
    assert b - step <= direction * motor_turn[k - 1] <= b
    assert b <= direction * motor_turn[k] <= b + step
    assert column(out, "backlash_mode")[k] == (BL_POS if direction > 0 else BL_NEG)
    # and it moves in the direction of the drive
    assert (
        direction
        * (
            column(out, "electrode_position_m")[-1]
            - params.experiment.initial_electrode_position_m
        )
        < 0
    )


def test_reversal_crosses_the_whole_gap_2b_before_the_load_moves(
    backlash_params: SystemParams,
) -> None:
    """Start on the + flank (motor angle n b, load at 0, at rest) and drive backwards: the
    load stays still until the motor has turned back 2 n b, the full width of the loop."""
    params = backlash_params
    n, b = params.drivetrain.gear_ratio, params.backlash.half_width_rad
    system = system_for("open-loop")
    x0 = system.initial_state(system.pack(params))
    x0[system.state_index("motor_angle_rad")] = n * b  # on the positive flank
    dt = 1e-6
    volts = -params.experiment.open_loop_voltage_v
    out = run(
        params,
        "open-loop",
        4e-3,
        param_changes={STEP_VOLTAGE: volts},
        x0=x0,
        rtol=1e-10,
        atol=1e-13,
        output_interval_s=dt,
    )
    motor_turn = column(out, "motor_angle_rad") / n
    assert motor_turn[0] == pytest.approx(b, rel=1e-15), (
        "precondition: the run must start on the + flank"
    )
    k = _first_load_motion(out, params)
    step = abs(column(out, "motor_speed_rad_s")[k]) / n * dt
    travelled = motor_turn[0] - motor_turn[k]
    assert 2 * b <= travelled <= 2 * b + step
    assert np.all(motor_turn[0] - motor_turn[:k] <= 2 * b * (1 + 1e-9))


def test_steady_drive_deflects_the_gear_contact_by_torque_over_stiffness(
    backlash_params: SystemParams,
) -> None:
    """In steady rotation the contact carries the screw's viscous torque B_s w_s, so the
    motor leads the screw by b + B_s w_s / k: the flank is at b to within the contact stiffness."""
    params = backlash_params
    n, b = params.drivetrain.gear_ratio, params.backlash.half_width_rad
    k_c, b_s = (
        params.backlash.contact_stiffness_nm_per_rad,
        params.drivetrain.screw_viscous_friction_nm_s_per_rad,
    )
    out = run(params, "open-loop", 0.4, rtol=1e-11, atol=1e-14, output_interval_s=1e-3)
    lead = column(out, "motor_angle_rad")[-1] / n - _screw_angle(out, params)[-1]
    screw_speed = column(out, "screw_speed_rad_s")[-1]
    assert column(out, "backlash_mode")[-1] == BL_POS
    assert screw_speed == pytest.approx(
        column(out, "motor_speed_rad_s")[-1] / n, rel=1e-9
    )
    assert lead - b == pytest.approx(b_s * screw_speed / k_c, rel=1e-3)
    assert column(out, "elastic_energy_j")[-1] == pytest.approx(
        0.5 * k_c * (lead - b) ** 2, rel=2e-3
    )


def test_a_loaded_flank_pushes_and_an_unloaded_one_would_pull(preset: SystemParams) -> None:
    """The contact is pushing-only (Fig. 6b): the Kelvin-Voigt torque ``k (phi -+ b) + c
    dphi/dt`` pushes the flank at every output row in contact, and would pull it, with the
    flank still overlapped, at every row unloaded. The closed-loop servo has both: impacts,
    and a gear that separates faster than its spring relaxes."""
    params = preset
    out = run(params, "servo", 1.0, rtol=1e-8, output_interval_s=1e-5)
    bl, n, r = params.backlash, params.drivetrain.gear_ratio, screw_radius_m(params)
    screw_angle = (params.experiment.initial_electrode_position_m - column(out, "electrode_position_m")) / r
    phi = column(out, "motor_angle_rad") / n - screw_angle
    dphi = column(out, "motor_speed_rad_s") / n - column(out, "screw_speed_rad_s")
    mode = column(out, "backlash_mode")
    for loaded, unloaded, flank in (
        (BL_POS, BL_UNLOADED_POS, bl.half_width_rad), (BL_NEG, BL_UNLOADED_NEG, -bl.half_width_rad)
    ):
        side = math.copysign(1.0, flank)
        push = side * (bl.contact_stiffness_nm_per_rad * (phi - flank) + bl.contact_damping_nm_s_per_rad * dphi)
        assert np.any(mode == loaded) and np.any(mode == unloaded), "precondition: both phases on this flank"
        assert np.all(push[mode == loaded] >= -1e-12)
        assert np.all(push[mode == unloaded] <= 1e-12)
        assert np.all(side * (phi - flank)[mode == unloaded] > 0.0)


# --- lead screw ----------------------------------------------------------------------------------
def test_rigid_gear_electrode_moves_minus_lead_over_2pi_per_screw_radian(
    preset: SystemParams,
) -> None:
    params = preset.linear()
    n, r = params.drivetrain.gear_ratio, screw_radius_m(params)
    out = run(params, "open-loop", 0.02, rtol=1e-9, atol=1e-12, output_interval_s=1e-5)
    z0 = params.experiment.initial_electrode_position_m
    theta_screw = column(out, "motor_angle_rad") / n
    omega_screw = column(out, "motor_speed_rad_s") / n
    # z is stored, so z - z0 carries the rounding of z0 (a few ulps)
    np.testing.assert_allclose(
        column(out, "electrode_position_m") - z0,
        -r * theta_screw,
        rtol=1e-12,
        atol=4 * np.spacing(z0),
    )
    np.testing.assert_allclose(
        column(out, "electrode_velocity_m_s"), -r * omega_screw, rtol=1e-12, atol=1e-20
    )
    np.testing.assert_allclose(
        column(out, "screw_speed_rad_s"), omega_screw, rtol=1e-12, atol=1e-15
    )
    # positive voltage turns the motor forward and feeds the electrode down, towards the workpiece
    assert (
        column(out, "motor_angle_rad")[-1] > 0
        and column(out, "electrode_position_m")[-1] < z0
    )
    assert np.all(column(out, "electrode_velocity_m_s")[1:] < 0)


def test_electrode_velocity_integrates_to_its_displacement_through_the_backlash(
    preset: SystemParams,
) -> None:
    params = preset  # friction, dead zone, saturation and backlash on
    out = run(params, "open-loop", 0.02, rtol=1e-10, atol=1e-13, output_interval_s=1e-6)
    t, v, z = (
        column(out, "time_s"),
        column(out, "electrode_velocity_m_s"),
        column(out, "electrode_position_m"),
    )
    np.testing.assert_allclose(
        v, -screw_radius_m(params) * column(out, "screw_speed_rad_s"), rtol=1e-15
    )
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    travel = z[-1] - z[0]
    assert travel < 0
    np.testing.assert_allclose(z - z[0], integral, rtol=0, atol=1e-6 * abs(travel))


# --- energy balance ------------------------------------------------------------------------------
ENERGY_CASES = {
    "servo": ("servo", {}),
    "edm": ("edm", {}),
    "edm-with-impacts": ("edm", {"controller.kd_v_s_per_m": 0.0}),
    "open-loop": ("open-loop", {}),
    "edm-vertical-axis": (
        "edm", {"drivetrain.gravity_acceleration_m_s2": 9.81, "drivetrain.guideway_friction_n": 10.0}
    ),
}


@pytest.mark.parametrize("case", list(ENERGY_CASES))
def test_energy_balance_closes_at_every_output_time_on_the_nonlinear_plant(
    preset: SystemParams, case: str
) -> None:
    """E_in = copper + friction + contact + impact losses + kinetic + magnetic + elastic
    + potential (the ram's weight on a vertical axis; its guideway friction is a friction loss).

    Tolerance: every account is an integrated state under the same error control, so each
    carries a global error of order rtol times its size; ten accounts and the stored energies
    give a bound of 10 rtol max(E_in). A missing or wrong term would not shrink with rtol:
    the second run at 1000x tighter rtol must meet the 1000x tighter bound."""
    experiment, changes = ENERGY_CASES[case]
    params = preset.with_values(changes)
    assert all(
        getattr(params, b).enabled
        for b in ("friction", "dead_zone", "saturation", "backlash")
    )
    assert params.friction.stiction_enabled and params.friction.stribeck_enabled
    duration = 0.1
    for rtol in (1e-6, 1e-9):
        out = run(
            params,
            experiment,
            duration,
            rtol=rtol,
            atol=rtol * 1e-3,
            output_interval_s=1e-4,
        )
        e_in = column(out, "electrical_energy_j")
        residual = e_in - sum(column(out, name) for name in ENERGY_TERMS)
        assert np.max(np.abs(residual)) <= 10 * rtol * np.max(np.abs(e_in)), (
            rtol,
            np.max(np.abs(residual)),
        )
    if case == "edm-with-impacts":
        assert column(out, "impact_loss_j")[-1] > 1e-6, (
            "precondition: this run must have an electrode impact"
        )
    # the losses are dissipation: none of them ever decreases
    for name in ("copper_loss_j", "friction_loss_j", "contact_loss_j", "impact_loss_j"):
        assert np.all(
            np.diff(column(out, name)) >= -10 * 1e-9 * np.max(np.abs(e_in))
        ), name
    assert np.all(column(out, "kinetic_energy_j") >= 0) and np.all(
        column(out, "elastic_energy_j") >= 0
    )


def test_energy_balance_holds_on_the_linear_plant_too(preset: SystemParams) -> None:
    out = run(
        preset.linear(), "edm", 0.1, rtol=1e-8, atol=1e-11, output_interval_s=1e-4
    )
    e_in = column(out, "electrical_energy_j")
    residual = e_in - sum(column(out, name) for name in ENERGY_TERMS)
    assert np.max(np.abs(residual)) <= 10 * 1e-8 * np.max(e_in)
    # no dry friction, no gear contact in the linear plant
    assert np.all(column(out, "contact_loss_j") == 0.0) and np.all(
        column(out, "elastic_energy_j") == 0.0
    )


# --- eq. (4): the PID integrator clamp -------------------------------------------------------------
def test_integrator_holds_while_the_output_is_at_the_limit(
    preset: SystemParams,
) -> None:
    """With saturation, the integral term is exactly Ki times the integral of the error over
    the times the command is *not* at the limit (clamping anti-windup)."""
    params = preset
    lim, ki = input_range_v(params), params.controller.ki_v_per_m_s  # the command's limit: rail + dead band
    out = run(params, "servo", 0.15, rtol=1e-9, atol=1e-12, output_interval_s=1e-6)
    t, u, e = (
        column(out, "time_s"),
        column(out, "voltage_cmd_v"),
        column(out, "control_error_m"),
    )
    limited = np.abs(u) >= lim
    assert limited[0] and 0 < limited.mean() < 1, (
        "precondition: the run starts at the limit and leaves it"
    )
    running = (~limited).astype(float)
    clamped = ki * np.sum(
        0.5 * (e[1:] * running[1:] + e[:-1] * running[:-1]) * np.diff(t)
    )
    unclamped = ki * np.sum(0.5 * (e[1:] + e[:-1]) * np.diff(t))
    assert out.x_end[out.system.state_index("pid_integral_v")] == pytest.approx(clamped, rel=1e-4)
    assert abs(unclamped - clamped) > 100 * 1e-4 * abs(
        clamped
    )  # the test can tell the two apart


def test_integrator_does_not_grow_during_a_run_spent_at_the_limit(
    preset: SystemParams,
) -> None:
    out = run(preset, "servo", 1e-3, rtol=1e-9, atol=1e-12, output_interval_s=1e-5)
    assert np.all(column(out, "voltage_cmd_v") == input_range_v(preset)), (
        "precondition: at the limit"
    )
    assert np.all(column(out, "control_error_m") > 0)
    assert out.x_end[out.system.state_index("pid_integral_v")] == 0.0
    # without the limit the same error would wind the integrator up
    free = run(
        preset.with_values({"saturation.enabled": False}),
        "servo",
        1e-3,
        rtol=1e-9,
        atol=1e-12,
        output_interval_s=1e-5,
    )
    e = column(free, "control_error_m")
    assert free.x_end[free.system.state_index("pid_integral_v")] == pytest.approx(
        preset.controller.ki_v_per_m_s * np.trapezoid(e, column(free, "time_s")),
        rel=1e-6,
    )


# --- the electrode on the workpiece ------------------------------------------------------------------
@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_servo_retracts_an_electrode_that_starts_exactly_on_the_workpiece(
    preset: SystemParams, model: str
) -> None:
    params = preset.model(model)
    out = system_for("edm").run(
        system_for("edm").pack(params),
        5e-3,
        params.solver.replace(rtol=1e-8, atol=1e-11, output_interval_s=1e-5),
        x0=touching_start(params, 0.0),
    )
    assert column(out, "gap_m")[0] == 0.0, "precondition: the run must start in contact"
    assert out.status == STATUS_OK, out.message
    assert (
        column(out, "gap_m")[-1] > 0.0
    )  # short circuit: Vg < Vref, so the servo backs off


@pytest.mark.parametrize("overlap_m", [1e-18, 1e-15])
@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_servo_retracts_an_electrode_that_starts_a_hair_inside_the_workpiece(
    preset: SystemParams, model: str, overlap_m: float
) -> None:
    """Regression (fixed in b61443b): a located contact used to leave the gap at about
    -1e-17 m; at release the free-flight guard z - w was then already negative, contact
    re-triggered at zero step length, and the run died with "step size became too small"."""
    params = preset.model(model)
    out = system_for("edm").run(
        system_for("edm").pack(params),
        5e-3,
        params.solver.replace(rtol=1e-8, atol=1e-11, output_interval_s=1e-5),
        x0=touching_start(params, overlap_m),
    )
    assert out.status == STATUS_OK, out.message
    gap = column(out, "gap_m")
    assert gap.min() >= -overlap_m  # never deeper than where it started
    assert gap[-1] > 0.0


def test_aggressive_sampled_edm_servo_survives_touching_the_workpiece(
    preset: SystemParams,
) -> None:
    """Regression (fixed in b61443b), the same failure reached from an ordinary run: a 3x
    control gain and a 1 ms sampled PID put the electrode on the workpiece while the motor
    already brakes (Kt i < 0); the run used to stop at 40 ms with "step size became too small"."""
    params = preset.with_values(
        {
            "process.control_gain_m_per_v": 3 * preset.process.control_gain_m_per_v,
            "controller.sample_period_s": 1e-3,
        }
    ).linear()
    out = system_for("edm").run(
        system_for("edm").pack(params),
        0.2,
        params.solver.replace(rtol=1e-8, atol=1e-11, output_interval_s=1e-4),
    )
    assert out.status == STATUS_OK, out.message
    assert column(out, "impact_loss_j")[-1] > 0.0, (
        "precondition: the electrode must hit the workpiece"
    )
    assert column(out, "gap_m").min() >= -1e-18  # interpolation rounding of z only


# --- failures are a status, never NaN traces silently ---------------------------------------------------
def test_step_budget_exhaustion_is_reported_as_a_status(preset: SystemParams) -> None:
    out = system_for("edm").run(
        system_for("edm").pack(preset),
        0.05,
        preset.solver.replace(max_steps=50, output_interval_s=1e-3),
    )
    assert out.status == STATUS_MAX_STEPS
    assert "max_steps" in out.message


# --- the integrator clamp is sign-aware ------------------------------------------------------------
@pytest.mark.parametrize("error_m, held", [(+1e-6, True), (-1e-6, False)])
def test_integrator_holds_only_while_integrating_would_push_further_into_the_limit(
    preset: SystemParams, error_m: float, held: bool
) -> None:
    """Output at +Vlim: a positive error would wind the integrator further (hold); a negative
    error unwinds it, so the integrator must run even though the output is still limited."""
    system = system_for("servo")
    mod, p = system.module, system.pack(preset)
    x = system.initial_state(p)
    e = preset.experiment
    radius = preset.drivetrain.lead_m / (2 * np.pi)
    x[system.state_index("screw_angle_rad")] = (
        e.initial_electrode_position_m - e.servo_target_position_m - error_m
    ) / radius  # e = z - z_ref = error_m
    x[system.state_index("pid_derivative_filter_m")] = error_m  # no derivative action
    integral = system.state_index("pid_integral_v")
    x[integral] = 2.0 * preset.saturation.voltage_limit_v  # far beyond the limit
    mode, mem = np.zeros(system.n_modes, np.int64), np.zeros(system.n_memory)
    g, dx = np.zeros(system.n_guards), np.zeros(system.n_states)
    assert mod.start(x, mode, mem, p, g)
    assert (mode[system.mode_index("integrator")] == IN_HOLD) == held
    mod.rhs(0.0, x, mode, mem, p, dx)
    expected = 0.0 if held else preset.controller.ki_v_per_m_s * error_m
    assert dx[integral] == pytest.approx(expected, rel=1e-12, abs=0.0)
    mod.guards(0.0, x, mode, mem, p, g)
    assert g[system.guard_index("integrator")] > 0.0  # the mode it settled in is consistent


# --- long runs: the stiff phases ---------------------------------------------------------------------
@pytest.mark.parametrize("rtol", [1e-6, 1e-8])
def test_a_breakaway_after_15_s_stuck_is_placed_alike_by_long_stiff_steps_and_short_explicit_ones(
    preset: SystemParams, rtol: float
) -> None:
    """Without the dead band the PID integrator ramps the stuck motor's torque up to breakaway
    at about 15.6 s. Rodas4 crosses that ramp in steps of up to 0.1 s, Dormand-Prince in
    0.2 ms ones; the refined instant must agree within 1 ms (the benchmark's run once placed it
    90 ms late, at the far end of a 0.1 s step, when the event refinement met the guard exactly
    zero)."""
    params = preset.with_values({"dead_zone.enabled": False})
    breakaway = {}
    for method in ("dopri5", "auto"):
        r = run(params, "servo", 20.0, method=method, rtol=rtol, output_interval_s=1e-4, max_step_s=0.1)
        t, mode = column(r, "time_s"), column(r, "friction_mode")
        late = t > 5.0
        assert (mode[late] == FR_STUCK).any(), "precondition: stuck after the approach"
        breakaway[method] = t[late][np.argmax((mode[late] != FR_STUCK) & (np.roll(mode[late], 1) == FR_STUCK))]
    assert breakaway["dopri5"] > 15.0, "precondition: it breaks away after 15 s"
    assert abs(breakaway["auto"] - breakaway["dopri5"]) <= 1e-3


@pytest.mark.parametrize("dead_zone", [True, False], ids=["resting", "breaking-away"])
def test_auto_method_follows_the_explicit_run_through_a_20_s_servo_at_a_fraction_of_the_steps(
    preset: SystemParams, dead_zone: bool
) -> None:
    """The nonlinear servo sticks (at 0.57 s; 0.66 s without the dead band), a phase in which
    the winding (R/L) and the gear contact hold Dormand-Prince at its stability limit. With
    ``auto`` Rodas4 takes over there: the electrode position stays within 5 nm of the explicit
    run (both at rtol 1e-8 of a 259 um travel), the energy balance still closes to 10 rtol, and
    the run takes less than a fifth of the explicit steps. Without the dead band the PID
    integrator ramps the stuck motor's torque up to breakaway after 15 s: an ill-conditioned
    instant (the torque creeps towards breakaway), which both methods must place alike."""
    params = preset.with_values({"dead_zone.enabled": dead_zone})
    runs = {
        method: run(params, "servo", 20.0, method=method, output_interval_s=1e-3, max_step_s=0.1)
        for method in ("dopri5", "auto")
    }
    assert all(r.status == STATUS_OK for r in runs.values())
    z = {m: column(r, "electrode_position_m") for m, r in runs.items()}
    assert np.max(np.abs(z["auto"] - z["dopri5"])) <= 5e-9
    assert runs["auto"].stats["stiff_steps"] > 0 and runs["dopri5"].stats["stiff_steps"] == 0
    assert runs["auto"].stats["steps"] < 0.2 * runs["dopri5"].stats["steps"]
    for r in runs.values():
        e_in = column(r, "electrical_energy_j")
        residual = e_in - sum(column(r, name) for name in ENERGY_TERMS)
        assert np.max(np.abs(residual)) <= 10 * preset.solver.rtol * np.max(np.abs(e_in))
    t, stuck = column(runs["auto"], "time_s"), column(runs["auto"], "friction_mode") == FR_STUCK
    assert stuck[t > 1.0].any(), "precondition: the motor sticks"
    slips_again = not stuck[t > 1.0].all()
    assert slips_again != dead_zone, "precondition: with the dead band it rests, without it breaks away (and sticks)"
