"""The servo drive's physics choices: the amplifier order (dead band on the input, the rail at
the terminals), the ram's weight on a vertical axis and the guideway friction."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _support import column, run

import edmsim
from edmsim import SystemParams
from edmsim.components.servo_drive import (
    AMP_DEAD,
    AMP_LINEAR,
    AMP_NEG,
    AMP_POS,
    AMP_RAIL_NEG,
    AMP_RAIL_POS,
    BL_NEG,
    BL_POS,
    COMPONENT,
    amplifier_across,
    amplifier_region,
    input_range_v,
    motor_voltage,
)
from edmsim.simulation.experiments import system_for

STEP_VOLTAGE = "voltage_step.open_loop_voltage_v"
G = 9.81


@pytest.mark.parametrize(
    ("command_v", "terminal_v"),
    [(30.0, 24.0), (24.3, 24.0), (24.2, 23.9), (10.0, 9.7), (0.3, 0.0), (-0.2, 0.0), (-10.0, -9.7), (-50.0, -24.0)],
)
def test_dead_band_acts_on_the_input_and_the_rail_limits_the_terminal_voltage(
    preset: SystemParams, command_v: float, terminal_v: float
) -> None:
    """``v = sat(dz(u))`` with a 0.3 V dead band and a 24 V rail: the motor can get the whole
    supply (the old order, ``dz(sat(u))``, never gave more than 23.7 V)."""
    assert motor_voltage(command_v, np.array(COMPONENT.packed(preset))) == pytest.approx(terminal_v, abs=1e-12)


def test_controllers_limit_the_command_at_the_input_range_and_the_motor_gets_the_full_rail(
    preset: SystemParams,
) -> None:
    """The input range is rail + dead band (24.3 V): the servo's saturated start commands exactly
    that and puts exactly the 24 V supply on the motor, never more."""
    assert input_range_v(preset) == pytest.approx(24.3)
    assert input_range_v(preset.linear()) == 24.0  # no dead band in the linear model
    strong = {"pid": {}, "compensated_pid": {}, "sliding_mode": {"controller.switching_gain_v": 30.0},
              "fuzzy": {"controller.output_scale_v": 30.0}}  # the last two: gains beyond the range
    for kind, gains in strong.items():
        result = edmsim.simulate(preset.with_values({"controller.kind": kind, **gains}), "servo", "nonlinear")
        assert np.max(np.abs(result["voltage_cmd_v"])) <= 24.3 * (1 + 1e-12), kind
        assert np.max(np.abs(result["motor_voltage_v"])) == pytest.approx(24.0, abs=1e-12), kind


@pytest.mark.parametrize("dead_band", [True, False])
@pytest.mark.parametrize("rail", [True, False])
def test_amplifier_regions_follow_each_other_along_the_command(preset: SystemParams, dead_band: bool,
                                                               rail: bool) -> None:
    """Sweeping the command from -30 V to +30 V crosses the regions in order (rail -, flank -,
    dead band, flank +, rail +, the absent ones left out), and each crossing's neighbour is the
    region the command enters."""
    p = np.array(COMPONENT.packed(preset.with_values({"dead_zone.enabled": dead_band, "saturation.enabled": rail})))
    commands = np.linspace(-30.0, 30.0, 6001)
    regions = [amplifier_region(u, p) for u in commands]
    visited = [r for i, r in enumerate(regions) if i == 0 or r != regions[i - 1]]
    expected = [AMP_RAIL_NEG, AMP_NEG, AMP_DEAD, AMP_POS, AMP_RAIL_POS] if dead_band else [
        AMP_RAIL_NEG, AMP_LINEAR, AMP_RAIL_POS]
    assert visited == [r for r in expected if rail or r not in (AMP_RAIL_NEG, AMP_RAIL_POS)]
    for i in range(1, len(commands)):
        if regions[i] != regions[i - 1]:  # the first command past an edge, upwards and downwards
            assert amplifier_across(regions[i - 1], commands[i], p) == regions[i]
            assert amplifier_across(regions[i], commands[i - 1], p) == regions[i - 1]


@pytest.mark.parametrize("controller", ["pid", "compensated_pid", "sliding_mode"])
def test_a_stale_amplifier_region_settles_in_one_switch(preset: SystemParams, controller: str) -> None:
    """The plant's modes are initialised before the controller's, so its amplifier region may
    come from a command built on stale controller modes; from any wrong region one switch of
    the amplifier guard lands in the region that holds the command."""
    system = system_for("servo", controller)
    params = preset.with_values({"controller.kind": controller})
    p = system.pack(params)
    x = system.initial_state(p)
    mode, mem = np.zeros(system.n_modes, np.int64), np.zeros(max(system.n_memory, 1))
    assert system.module.start(x, mode, mem, p, np.zeros(system.n_guards))
    u_cmd = dict(zip(system.wires, system.module._wires(0.0, x, mode, mem, p), strict=True))["voltage_cmd_v"]
    held = mode[system.mode_index("amplifier")]
    assert held == amplifier_region(u_cmd, np.array(COMPONENT.packed(params)))
    for wrong in {AMP_LINEAR, AMP_DEAD, AMP_POS, AMP_NEG, AMP_RAIL_POS, AMP_RAIL_NEG} - {held}:
        mode[system.mode_index("amplifier")] = wrong
        system.module.transition(system.guard_index("amplifier"), 0.0, x, mode, mem, p)
        assert mode[system.mode_index("amplifier")] == held


def test_amplifier_mode_holds_the_static_law_at_every_sample(preset: SystemParams) -> None:
    """With the dead band's and the rail's edges as mode changes, the terminal voltage that
    drives the motor is still ``v = sat(dz(u))`` at every output row of the nonlinear EDM run,
    which enters and leaves the dead band many times."""
    result = edmsim.simulate(preset.with_values({"process.model": "pulse", "experiment.edm_duration_s": 0.05}), "edm")
    p = np.array(COMPONENT.packed(preset))
    expected = np.array([motor_voltage(u, p) for u in result["voltage_cmd_v"]])
    assert np.max(np.abs(result["motor_voltage_v"] - expected)) < 1e-9
    changes = np.count_nonzero(np.diff(result["amplifier_mode"]))
    assert changes > 20  # the check is not vacuous: the command crosses the dead band's edges


def _rigid_vertical(preset: SystemParams, **changes: float) -> SystemParams:
    """A rigid drive (no backlash) without motor dry friction or dead band, on a vertical axis."""
    values = {"backlash.enabled": False, "friction.enabled": False, "dead_zone.enabled": False,
              "saturation.enabled": False, "drivetrain.gravity_acceleration_m_s2": G}
    return preset.with_values({**values, **changes})


def _holding_current_a(params: SystemParams) -> float:
    """Static balance: ``Kt i = -m g p / (2 pi n)`` (the motor pulls the ram up)."""
    d = params.drivetrain
    holding_torque = d.ram_mass_kg * G * d.lead_m / (2 * math.pi * d.gear_ratio)
    return -holding_torque / params.motor.torque_constant_nm_per_a


@pytest.mark.parametrize(("factor", "direction"), [(1.0, 0.0), (1.01, 1.0), (0.99, -1.0)])
def test_the_holding_torque_keeps_the_ram_still_and_one_percent_moves_it(
    preset: SystemParams, factor: float, direction: float
) -> None:
    """At rest with ``Kt i = -m g p / (2 pi n)`` (the terminal voltage ``R i`` keeps the current)
    the weight is balanced and z stays where it is, to rounding; 1 % more current lifts the
    ram (z grows), 1 % less lets it sink."""
    params = _rigid_vertical(preset)
    current = factor * _holding_current_a(params)
    system = system_for("open-loop")
    x0 = system.initial_state(system.pack(params))
    x0[system.state_index("current_a")] = current
    out = run(params, "open-loop", 0.05, x0=x0,
              param_changes={STEP_VOLTAGE: params.motor.armature_resistance_ohm * current})
    moved = column(out, "electrode_position_m") - params.experiment.initial_electrode_position_m
    if direction == 0.0:
        assert np.max(np.abs(moved)) <= 1e-15
    else:
        assert np.sign(moved[-1]) == direction and abs(moved[-1]) > 1e-9


@pytest.mark.parametrize(("ratio", "still"), [(1.01, True), (0.99, False)])
def test_guideway_friction_holds_the_ram_only_if_it_exceeds_its_weight(
    preset: SystemParams, ratio: float, still: bool
) -> None:
    """With no current, only the guideway holds the ram: stuck (z exactly still) while its
    Coulomb force exceeds ``m g``, sliding down when it is 1 % short."""
    weight_n = preset.drivetrain.ram_mass_kg * G
    params = _rigid_vertical(preset, **{"drivetrain.guideway_friction_n": ratio * weight_n})
    system = system_for("open-loop")
    out = run(params, "open-loop", 0.05, x0=system.initial_state(system.pack(params)),
              param_changes={STEP_VOLTAGE: 0.0})
    moved = column(out, "electrode_position_m") - params.experiment.initial_electrode_position_m
    if still:
        assert np.all(moved == 0.0)
    else:
        assert moved[-1] < -1e-9


def test_a_vertical_axis_always_loads_one_flank_of_the_backlash(preset: SystemParams) -> None:
    """Horizontal, the nonlinear servo spends most of its settling inside the backlash gap; with
    the ram's weight the screw leans on the negative flank (it runs ahead of the motor, which
    holds it back) once the motor no longer accelerates it, and the gear never opens."""
    horizontal = edmsim.simulate(preset, "servo", "nonlinear")
    vertical = edmsim.simulate(preset.with_values({"drivetrain.gravity_acceleration_m_s2": G}), "servo", "nonlinear")
    late = horizontal.time_s > 0.05
    assert np.mean(horizontal["backlash_mode"][late] == 1) > 0.2
    assert BL_POS in vertical["backlash_mode"][~late]  # the motor pushes during the approach
    assert np.all(vertical["backlash_mode"][late] == BL_NEG)
