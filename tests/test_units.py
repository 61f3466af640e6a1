"""``edmsim.parameters.units.display``: one reading of the unit suffix of every signal, metric and
parameter name, and a prefix chosen from the values so that they read between 1 and 1000."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from edmsim import lee2016
from edmsim.parameters.units import Display, display, si_unit
from edmsim.simulation.experiments import EXPERIMENTS, system_for


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("gap_m", (1e6, "µm", "gap")),
        ("electrode_velocity_m_s", (1e3, "mm/s", "electrode velocity")),
        ("motor_speed_rad_s", (1.0, "rad/s", "motor speed")),
        ("ignition_delay_s", (1e3, "ms", "ignition delay")),
        ("current_a", (1.0, "A", "current")),
        ("gap_voltage_v", (1.0, "V", "gap voltage")),
        ("motor_angle_rad", (1.0, "rad", "motor angle")),
        ("kinetic_energy_j", (1.0, "J", "kinetic energy")),
        ("friction_mode", (1.0, "", "friction mode")),
    ],
)
def test_signal_names_read_their_unit_suffix(name: str, expected: tuple[float, str, str]) -> None:
    assert display(name) == expected


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("settling_time_s", (1e3, "ms", "settling time")),
        ("time_to_reference_s", (1e3, "ms", "time to reference")),
        ("overshoot_pct", (1.0, "%", "stepinfo overshoot")),  # relative to the travel, not the reference
        ("overshoot_past_reference_pct", (1.0, "%", "overshoot past reference")),
        ("steady_state_error_m", (1e6, "µm", "steady state error")),
        ("peak_velocity_m_s", (1e3, "mm/s", "peak velocity")),
        ("peak_velocity_rad_s", (1.0, "rad/s", "peak velocity")),
        ("iae_m_s", (1e6, "µm·s", "IAE")),
        ("itae_m_s2", (1e6, "µm·s²", "ITAE")),
        ("iae_rad_s_s", (1.0, "(rad/s)·s", "IAE")),
        ("itae_rad_s_s2", (1.0, "(rad/s)·s²", "ITAE")),
        ("limit_cycle", (1.0, "", "limit cycle")),
    ],
)
def test_metric_names_and_integral_criteria(name: str, expected: tuple[float, str, str]) -> None:
    assert display(name) == expected


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("controller.kp_v_per_m", (1.0, "V/m", "controller: kp")),
        ("controller.ki_v_per_m_s", (1.0, "V/(m·s)", "controller: ki")),
        ("controller.kd_v_s_per_m", (1.0, "V·s/m", "controller: kd")),
        ("motor.torque_constant_nm_per_a", (1.0, "N·m/A", "motor: torque constant")),
        ("motor.back_emf_constant_v_s_per_rad", (1.0, "V·s/rad", "motor: back emf constant")),
        ("motor.viscous_friction_nm_s_per_rad", (1.0, "N·m·s/rad", "motor: viscous friction")),
        ("motor.rotor_inertia_kg_m2", (1.0, "kg·m²", "motor: rotor inertia")),
        ("motor.armature_resistance_ohm", (1.0, "Ω", "motor: armature resistance")),
        ("motor.armature_inductance_h", (1e3, "mH", "motor: armature inductance")),
        ("backlash.contact_stiffness_nm_per_rad", (1.0, "N·m/rad", "backlash: contact stiffness")),
        ("friction.coulomb_torque_nm", (1e3, "mN·m", "friction: coulomb torque")),
        ("friction.stribeck_velocity_rad_s", (1.0, "rad/s", "friction: stribeck velocity")),
        ("process.material_factor_m3_per_j", (1.0, "m³/J", "process: material factor")),
        ("process.control_gain_m_per_v", (1e6, "µm/V", "process: control gain")),
        ("process.electrode_area_m2", (1e4, "cm²", "process: electrode area")),
        ("dead_zone.half_width_v", (1.0, "V", "dead zone: half width")),
        ("drivetrain.lead_m", (1e6, "µm", "drivetrain: lead")),
        ("drivetrain.gear_ratio", (1.0, "", "drivetrain: gear ratio")),
        ("pulse_frequency_hz", (1.0, "Hz", "pulse frequency")),
    ],
)
def test_parameter_paths_read_compound_units_not_their_last_token(name: str, expected: tuple[float, str, str]) -> None:
    assert display(name) == expected


@pytest.mark.parametrize(
    ("name", "values", "unit"),
    [
        ("settling_time_s", [0.02, 0.2], "ms"),
        ("ignition_delay_s", [2e-6], "µs"),
        ("experiment.servo_duration_s", [1.5], "s"),
        ("gap_m", [2e-5], "µm"),
        ("gap_m", [3e-4], "µm"),
        ("drivetrain.lead_m", [5e-3], "mm"),
        ("tail_peak_to_peak_m", [1.4e-9, 3e-9], "nm"),
        ("electrode_velocity_m_s", [-0.01, 0.0], "mm/s"),
        ("electrode_velocity_m_s", [2e-4], "µm/s"),
        ("motor.armature_inductance_h", [2.75e-4], "µH"),
        ("friction.coulomb_torque_nm", [0.0, 2.8e-3], "mN·m"),
        ("iae_m_s", [5.8e-6, 7.7e-6], "µm·s"),
        ("iae_m_s", [2e-3], "mm·s"),
        ("pulse_frequency_hz", [5e4], "kHz"),
        ("controller.kp_v_per_m", [5e4, 1.6e6], "V/m"),
    ],
)
def test_values_choose_a_readable_prefix(name: str, values: list[float], unit: str) -> None:
    assert display(name, values).unit == unit


def test_without_finite_nonzero_values_the_default_unit_is_kept() -> None:
    for values in ([], [0.0, 0.0], [np.nan, np.inf]):
        assert display("settling_time_s", values) == display("settling_time_s")


@given(st.floats(min_value=1e-9, max_value=999.0))
def test_a_length_reads_between_1_and_1000_of_its_unit(peak_m: float) -> None:
    shown = display("gap_m", [peak_m, -peak_m / 3])
    assert 1.0 - 1e-9 <= peak_m * shown.scale < 1000.0


def test_every_signal_and_parameter_with_a_unit_suffix_gets_its_unit() -> None:
    """No name of the solver's signals or of the preset's parameters is shown without a
    unit unless it is dimensionless, a flag or a count."""
    preset = lee2016()
    names = [name for e in EXPERIMENTS for name in system_for(e).signal_names] + [
        f"{section.name}.{f.name}"
        for section in dataclasses.fields(preset)
        for f in dataclasses.fields(getattr(preset, section.name))
    ]
    without = {name for name in names if not display(name).unit}
    unitless = {
        "enabled", "ratio", "coefficient", "exponent", "constant", "mode", "frequency", "rtol", "atol", "steps", "kind",
        "model", "seed", "law", "shape", "cv", "fraction", "method",
    }
    assert all(name.split(".")[-1].split("_")[-1] in unitless for name in without), sorted(without)


def test_axis_label_puts_the_unit_in_brackets() -> None:
    assert display("gap_m").axis_label == "gap (µm)"
    assert display("limit_cycle").axis_label == "limit cycle"
    assert isinstance(display("gap_m"), Display)


@pytest.mark.parametrize(
    ("name", "si", "shown"),
    [
        ("controller.rate_scale_m_per_s", "m/s", "mm/s"),  # not seconds: the longest suffix is m_per_s
        ("controller.surface_slope_per_s", "1/s", "1/s"),
        ("chattering_v_per_s", "V/s", "V/s"),
        ("process.control_gain_m_per_v", "m/V", "µm/V"),
        ("friction.coulomb_torque_nm", "N·m", "mN·m"),
        ("iae_m_s", "m·s", "µm·s"),
        ("drivetrain.gear_ratio", "", ""),
    ],
)
def test_si_unit_is_the_unscaled_unit_of_the_suffix(name: str, si: str, shown: str) -> None:
    assert si_unit(name) == si
    assert display(name).unit == shown
    assert display(name, [1.5]).unit == si  # a value of order one reads in SI
