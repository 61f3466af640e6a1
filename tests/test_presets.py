"""The lee2016 preset carries the values the paper gives, and its derived values follow
from the paper's equations."""

from __future__ import annotations

import math

import pytest
from _support import equivalent_inertia_kg_m2

from edmsim import PRESETS, ParameterError, SystemParams, get_preset, lee2016
from edmsim.components.process.equations import gap_voltage_v, ignition_delay_s, reference_gap_m, reference_voltage_v

PAPER_START_GAP_M = 280e-6  # Lee et al. 2016, section 3
PAPER_REFERENCE_DELAY_S = 2.0e-6  # Fig. 12
PAPER_REFERENCE_GAP_M = 21.13e-6  # Fig. 12
PAPER_EQ6 = (1.04e25, 6.57)  # eq. (6), delta in m, t_d in s


def test_preset_start_gap_and_eq6_constants_are_the_papers(
    preset: SystemParams,
) -> None:
    assert preset.experiment.initial_electrode_position_m == PAPER_START_GAP_M
    pr = preset.process
    assert (pr.breakdown_coefficient, pr.breakdown_exponent) == PAPER_EQ6
    assert pr.reference_ignition_delay_s == PAPER_REFERENCE_DELAY_S


def test_preset_reference_gap_is_21_13_um_and_servo_target_is_the_same(
    preset: SystemParams,
) -> None:
    # eq. (6) inverted at 2 us: 21.13 um, to the 4 digits the paper prints
    assert reference_gap_m(preset) == pytest.approx(PAPER_REFERENCE_GAP_M, abs=0.005e-6)
    assert preset.experiment.servo_target_position_m == PAPER_REFERENCE_GAP_M
    assert ignition_delay_s(
        preset.experiment.servo_target_position_m, *PAPER_EQ6
    ) == pytest.approx(2.0e-6, abs=0.05e-6)


def test_preset_reference_voltage_is_eq7_at_the_reference_delay(
    preset: SystemParams,
) -> None:
    pr = preset.process
    td, ton, toff = PAPER_REFERENCE_DELAY_S, pr.pulse_on_time_s, pr.pulse_off_time_s
    expected = (pr.open_circuit_voltage_v * td + pr.arc_voltage_v * ton) / (
        ton + toff + td
    )
    assert reference_voltage_v(preset) == pytest.approx(expected, rel=1e-14)


def test_preset_control_gain_inverts_the_gap_voltage_slope_at_the_reference(
    preset: SystemParams,
) -> None:
    """Kc = 1 / (dVg/d delta) at the reference gap (the preset docstring's definition),
    checked with a central difference of eqs. (6)-(7), not the preset's own formula."""
    pr = preset.process
    gap, h = reference_gap_m(preset), 1e-10

    def vg(d: float) -> float:
        return gap_voltage_v(
            ignition_delay_s(d, pr.breakdown_coefficient, pr.breakdown_exponent),
            pr.open_circuit_voltage_v,
            pr.arc_voltage_v,
            pr.pulse_on_time_s,
            pr.pulse_off_time_s,
        )

    slope = (vg(gap + h) - vg(gap - h)) / (2 * h)
    assert pr.control_gain_m_per_v == pytest.approx(
        1.0 / slope, rel=1e-3
    )  # the preset rounds to 4 digits


def test_preset_removal_rate_is_10_mm3_per_min_at_the_reference_gap(
    preset: SystemParams,
) -> None:
    """The preset docstring's choice of alpha: eq. (5) with F_s = 1 / (t_d + t_on + t_off)."""
    pr = preset.process
    fs = 1.0 / (PAPER_REFERENCE_DELAY_S + pr.pulse_on_time_s + pr.pulse_off_time_s)
    rate_m3_s = (
        pr.removal_constant
        * pr.material_factor_m3_per_j
        * pr.arc_voltage_v
        * pr.gap_current_a
        * fs
        * pr.pulse_on_time_s
    )
    assert rate_m3_s * 1e9 * 60 == pytest.approx(10.0, rel=0.01)


def test_preset_generator_values_are_inside_the_edm_literature_ranges(
    preset: SystemParams,
) -> None:
    pr = preset.process
    assert 80 <= pr.open_circuit_voltage_v <= 300
    assert 20 <= pr.arc_voltage_v <= 25
    assert 1e-6 <= pr.pulse_on_time_s <= 1e-3 and 1e-6 <= pr.pulse_off_time_s <= 1e-3
    assert 1 <= pr.gap_current_a <= 50


def test_preset_motor_is_the_ctms_dc_motor_with_separated_time_constants(
    preset: SystemParams,
) -> None:
    m = preset.motor
    assert (m.rotor_inertia_kg_m2, m.viscous_friction_nm_s_per_rad) == (
        3.2284e-6,
        3.5077e-6,
    )
    assert (
        m.torque_constant_nm_per_a == m.back_emf_constant_v_s_per_rad == 0.0274
    )  # SI: Kt = Ke
    assert m.armature_resistance_ohm == 4.0
    # the chosen L (not the CTMS 2.75 uH) still leaves the electrical time constant well below
    # the mechanical one R J_eq / (Kt Ke), so the motor is a proper second-order lag
    tau_e = m.armature_inductance_h / m.armature_resistance_ohm
    tau_m = (
        m.armature_resistance_ohm
        * equivalent_inertia_kg_m2(preset)
        / (m.torque_constant_nm_per_a * m.back_emf_constant_v_s_per_rad)
    )
    assert 1e-4 * tau_m < tau_e < 0.1 * tau_m


def test_preset_stiction_exceeds_coulomb_friction(preset: SystemParams) -> None:
    f = preset.friction
    assert (
        f.enabled
        and f.stiction_enabled
        and f.breakaway_torque_nm > f.coulomb_torque_nm > 0
    )


def test_preset_is_rebuilt_fresh_and_equal_each_time() -> None:
    assert lee2016() == lee2016() == get_preset("lee2016") == PRESETS["lee2016"]()
    with pytest.raises(ParameterError, match="preset = 'lee2017' is unknown"):
        get_preset("lee2017")


def test_preset_backlash_is_0_2_degrees_total_at_the_screw(
    preset: SystemParams,
) -> None:
    total_rad = 2 * preset.backlash.half_width_rad
    assert math.degrees(total_rad) == pytest.approx(0.2, rel=0.01)
    # the electrode's lost motion on a reversal is the whole gap 2b times the screw radius
    lost_motion_m = total_rad * preset.drivetrain.lead_m / (2 * math.pi)
    assert lost_motion_m == pytest.approx(2.79e-6, rel=0.01)
