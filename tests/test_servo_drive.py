"""The servo drive's physics choices: the ram's weight on a vertical axis and the guideway
friction (the amplifier's are in test_amplifier.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _support import column, run

import edmsim
from edmsim import SystemParams
from edmsim.components.servo_drive import BL_NEG, BL_POS
from edmsim.simulation.experiments import system_for

STEP_VOLTAGE = "voltage_step.open_loop_voltage_v"
G = 9.81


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
