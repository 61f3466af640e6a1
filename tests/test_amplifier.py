"""The amplifier's physics choices: the dead band on the input, the rail at the terminals,
and its kinks held as modes that follow the command."""

from __future__ import annotations

import numpy as np
import pytest

import edmsim
from edmsim import SystemParams
from edmsim.components.amplifier import (
    AMP_DEAD,
    AMP_LINEAR,
    AMP_NEG,
    AMP_POS,
    AMP_RAIL_NEG,
    AMP_RAIL_POS,
    COMPONENT,
    amplifier_across,
    amplifier_region,
    input_range_v,
    motor_voltage,
)
from edmsim.simulation.experiments import system_for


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
