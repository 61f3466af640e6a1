"""Parameter blocks: every physically impossible value is refused with one sentence naming
``section.field`` and the value; ``SystemParams.linear()`` removes exactly the servo
nonlinearities."""

from __future__ import annotations

import dataclasses
import math

import pytest

from edmsim import ParameterError, SystemParams
from edmsim.config.blocks import BLOCKS

# What physics requires of every numeric field: "positive" (> 0: a resistance, an
# inertia, a time constant that is divided by, ...) or "non-negative" (>= 0: a loss
# coefficient, a gain, a width that may vanish). Written from the physics, not copied
# from the implementation; the completeness test below keeps it in step with the code.
PHYSICAL_SIGN: dict[str, dict[str, str]] = {
    "motor": {
        "armature_resistance_ohm": "positive",
        "armature_inductance_h": "positive",
        "torque_constant_nm_per_a": "positive",
        "back_emf_constant_v_s_per_rad": "positive",
        "rotor_inertia_kg_m2": "positive",
        "viscous_friction_nm_s_per_rad": "non-negative",
    },
    "friction": {
        "coulomb_torque_nm": "non-negative",
        "breakaway_torque_nm": "non-negative",
        "stribeck_velocity_rad_s": "positive",
    },
    "dead_zone": {"half_width_v": "non-negative"},
    "saturation": {"voltage_limit_v": "positive"},
    "backlash": {
        "half_width_rad": "non-negative",
        "contact_stiffness_nm_per_rad": "positive",
        "contact_damping_nm_s_per_rad": "non-negative",
    },
    "drivetrain": {
        "gear_ratio": "positive",
        "screw_inertia_kg_m2": "positive",
        "screw_viscous_friction_nm_s_per_rad": "non-negative",
        "lead_m": "positive",
        "ram_mass_kg": "non-negative",
        "gravity_acceleration_m_s2": "non-negative",
        "guideway_friction_n": "non-negative",
    },
    "controller": {
        "kp_v_per_m": "non-negative",
        "ki_v_per_m_s": "non-negative",
        "kd_v_s_per_m": "non-negative",
        "derivative_filter_time_s": "positive",
        "sample_period_s": "non-negative",
    },
    "process": {
        "open_circuit_voltage_v": "positive",
        "arc_voltage_v": "positive",
        "short_circuit_voltage_v": "non-negative",
        "gap_current_a": "positive",
        "pulse_on_time_s": "positive",
        "pulse_off_time_s": "positive",
        "removal_constant": "non-negative",
        "material_factor_m3_per_j": "non-negative",
        "electrode_area_m2": "positive",
        "breakdown_coefficient": "positive",
        "breakdown_exponent": "positive",
        "reference_ignition_delay_s": "positive",
        "control_gain_m_per_v": "positive",
        "voltage_filter_time_s": "non-negative",
        "wear_ratio": "non-negative",
    },
    "pulse": {
        "window_s": "positive",
        "seed": "non-negative",
        "weibull_shape": "positive",
        "open_timeout_s": "positive",
        "crater_cv": "non-negative",
        "deionisation_time_s": "non-negative",
        "arc_removal_fraction": "non-negative",
        "flushing_time_s": "positive",
        "debris_delay_fraction": "positive",
        "debris_arc_fraction": "positive",
        "debris_bridge_fraction": "positive",
        "open_current_threshold_a": "positive",
        "short_voltage_threshold_v": "positive",
        "arc_delay_threshold_s": "non-negative",
        "mixture_critical_gap_m": "positive",
        "mixture_transition_gap_m": "positive",
        "mixture_fast_shape": "positive",
        "mixture_fast_delay_fraction": "positive",
    },
    "motions": {
        "jump_height_m": "positive",
        "jump_period_s": "positive",
        "jump_speed_m_s": "positive",
        "short_retract_height_m": "positive",
        "short_retract_fraction": "positive",
    },
    "experiment": {
        "open_loop_voltage_v": "positive",
        "open_loop_duration_s": "positive",
        "servo_duration_s": "positive",
        "edm_duration_s": "positive",
        "initial_electrode_position_m": "positive",
        "servo_target_position_m": "non-negative",
    },
    "solver": {
        "rtol": "positive",
        "atol": "positive",
        "max_step_s": "positive",
        "output_interval_s": "positive",
        "max_steps": "positive",
    },
}
BOOL_FIELDS = {
    "friction": ("enabled", "stiction_enabled", "stribeck_enabled"),
    "dead_zone": ("enabled",),
    "saturation": ("enabled",),
    "backlash": ("enabled",),
    "pulse": ("arcs_enabled", "debris_enabled"),
    "motions": ("jump_enabled", "short_retract_enabled"),
}
NUMERIC = [
    (s, f, sign) for s, fields in PHYSICAL_SIGN.items() for f, sign in fields.items()
]
NUMERIC_IDS = [f"{s}.{f}" for s, f, _ in NUMERIC]


def _assert_names_field_and_value(
    err: pytest.ExceptionInfo[ParameterError], section: str, field: str, value: object
) -> None:
    message = str(err.value)
    assert f"{section}.{field}" in message
    assert repr(value) in message, message
    assert "\n" not in message and message.endswith("."), message


def test_every_numeric_and_boolean_field_has_a_physical_rule_here(preset: SystemParams) -> None:
    for section in BLOCKS:
        names = {f.name for f in dataclasses.fields(getattr(preset, section))}
        covered = set(PHYSICAL_SIGN.get(section, {})) | set(
            BOOL_FIELDS.get(section, ())
        )
        if section == "process":
            covered |= {"sparking_frequency", "model"}
        if section == "pulse":
            covered |= {"delay_law"}
        if section in ("controller", "friction", "backlash"):
            covered |= {"kind"}
        if section == "solver":
            covered |= {"method"}
        assert names == covered, (
            f"[{section}] fields without a rule in this test: {names ^ covered}"
        )


@pytest.mark.parametrize(("section", "field", "sign"), NUMERIC, ids=NUMERIC_IDS)
@pytest.mark.parametrize(
    "bad", [-1.0, math.nan, math.inf, -math.inf], ids=["negative", "nan", "inf", "-inf"]
)
def test_negative_or_non_finite_value_is_refused_naming_field_and_value(
    preset: SystemParams, section: str, field: str, sign: str, bad: float
) -> None:
    block = getattr(preset, section)
    with pytest.raises(ParameterError) as err:
        block.replace(**{field: bad})
    _assert_names_field_and_value(err, section, field, bad)
    assert isinstance(err.value, ValueError)


@pytest.mark.parametrize(("section", "field", "sign"), NUMERIC, ids=NUMERIC_IDS)
def test_zero_is_refused_exactly_where_physics_needs_a_positive_value(
    preset: SystemParams, section: str, field: str, sign: str
) -> None:
    block = getattr(preset, section)
    if sign == "positive":
        with pytest.raises(ParameterError) as err:
            block.replace(**{field: 0.0})
        _assert_names_field_and_value(err, section, field, 0.0)
        return
    changes = {field: 0.0}
    if (section, field) == ("friction", "breakaway_torque_nm"):
        changes["coulomb_torque_nm"] = 0.0  # breakaway >= Coulomb still has to hold
    assert getattr(block.replace(**changes), field) == 0.0


@pytest.mark.parametrize(("section", "field", "sign"), NUMERIC, ids=NUMERIC_IDS)
@pytest.mark.parametrize(
    "bad",
    [True, False, "4.0", None, [1.0]],
    ids=["true", "false", "string", "none", "list"],
)
def test_non_number_is_refused_as_wrong_type(
    preset: SystemParams, section: str, field: str, sign: str, bad: object
) -> None:
    with pytest.raises(ParameterError) as err:
        getattr(preset, section).replace(**{field: bad})
    _assert_names_field_and_value(err, section, field, bad)
    assert "wrong type" in str(err.value)


@pytest.mark.parametrize(
    ("section", "field"), [(s, f) for s, fs in BOOL_FIELDS.items() for f in fs]
)
@pytest.mark.parametrize("bad", [1, 0.0, "true", None])
def test_switch_that_is_not_a_bool_is_refused(
    preset: SystemParams, section: str, field: str, bad: object
) -> None:
    with pytest.raises(ParameterError) as err:
        getattr(preset, section).replace(**{field: bad})
    _assert_names_field_and_value(err, section, field, bad)


def test_integer_values_are_accepted_and_stored_as_floats(preset: SystemParams) -> None:
    motor = preset.motor.replace(armature_resistance_ohm=4)
    assert motor.armature_resistance_ohm == 4.0 and isinstance(
        motor.armature_resistance_ohm, float
    )


def test_integer_too_large_for_a_float_is_refused_as_not_finite(
    preset: SystemParams,
) -> None:
    with pytest.raises(ParameterError, match=r"motor\.armature_resistance_ohm"):
        preset.motor.replace(armature_resistance_ohm=10**400)


@pytest.mark.parametrize(
    ("field", "bad"), [("rtol", 0.5), ("atol", 1.0), ("max_steps", 0.5)]
)
def test_solver_tolerance_and_step_budget_out_of_range_are_refused(
    preset: SystemParams, field: str, bad: float
) -> None:
    with pytest.raises(ParameterError) as err:
        preset.solver.replace(**{field: bad})
    _assert_names_field_and_value(err, "solver", field, bad)


def test_unknown_sparking_frequency_reading_is_refused_with_the_choices(
    preset: SystemParams,
) -> None:
    with pytest.raises(
        ParameterError,
        match=r"process\.sparking_frequency = 'sometimes'.*'ignition_delay', 'fixed'",
    ):
        preset.process.replace(sparking_frequency="sometimes")


def test_unknown_solver_method_is_refused_with_the_choices(preset: SystemParams) -> None:
    with pytest.raises(ParameterError, match=r"solver\.method = 'rk4'.*'auto', 'dopri5'"):
        preset.solver.replace(method="rk4")


def test_breakaway_below_coulomb_is_refused_when_stiction_is_on(
    preset: SystemParams,
) -> None:
    f = preset.friction
    low = 0.5 * f.coulomb_torque_nm
    with pytest.raises(ParameterError) as err:
        f.replace(breakaway_torque_nm=low)
    _assert_names_field_and_value(err, "friction", "breakaway_torque_nm", low)
    assert "friction.coulomb_torque_nm" in str(err.value)
    # without stiction the breakaway torque is not used (breakaway = Coulomb), so it is allowed
    assert (
        f.replace(stiction_enabled=False, breakaway_torque_nm=low).breakaway_torque_nm
        == low
    )


@pytest.mark.parametrize("factor", [1.0, 1.5])
def test_arc_voltage_not_below_open_circuit_voltage_is_refused(
    preset: SystemParams, factor: float
) -> None:
    arc = factor * preset.process.open_circuit_voltage_v
    with pytest.raises(ParameterError) as err:
        preset.process.replace(arc_voltage_v=arc)
    _assert_names_field_and_value(err, "process", "arc_voltage_v", arc)
    assert "process.open_circuit_voltage_v" in str(err.value)


@pytest.mark.parametrize("factor", [1.0, 2.0])
def test_servo_target_not_below_the_start_is_refused(
    preset: SystemParams, factor: float
) -> None:
    target = factor * preset.experiment.initial_electrode_position_m
    with pytest.raises(ParameterError) as err:
        dataclasses.replace(
            preset, experiment=preset.experiment.replace(servo_target_position_m=target)
        )
    _assert_names_field_and_value(err, "experiment", "servo_target_position_m", target)


def test_block_of_the_wrong_class_is_refused(preset: SystemParams) -> None:
    with pytest.raises(
        ParameterError, match=r"^motor = .* has the wrong type: expected MotorParams\.$"
    ):
        dataclasses.replace(preset, motor=preset.friction)


def test_blocks_are_frozen_and_keyword_only(preset: SystemParams) -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        preset.motor.armature_resistance_ohm = 1.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        type(preset.saturation)(True, 24.0)  # type: ignore[misc]


def test_with_values_changes_dotted_fields_and_refuses_unknown_paths(
    preset: SystemParams,
) -> None:
    changed = preset.with_values(
        {"controller.kp_v_per_m": 3e5, "motor.armature_resistance_ohm": 5.0}
    )
    assert (
        changed.controller.kp_v_per_m == 3e5
        and changed.motor.armature_resistance_ohm == 5.0
    )
    assert changed.drivetrain == preset.drivetrain
    for path in ("controller.kp", "pid.kp_v_per_m", "kp_v_per_m"):
        with pytest.raises(ParameterError, match="unknown"):
            preset.with_values({path: 1.0})
    with pytest.raises(ParameterError, match=r"controller\.kp_v_per_m = -1\.0"):
        preset.with_values({"controller.kp_v_per_m": -1.0})


def test_linear_switches_off_friction_dead_zone_saturation_and_backlash_only(
    preset: SystemParams,
) -> None:
    linear = preset.linear()
    nonlinear_blocks = {"friction", "dead_zone", "saturation", "backlash"}
    for name in BLOCKS:
        before, after = getattr(preset, name), getattr(linear, name)
        if name in nonlinear_blocks:
            assert before.enabled and not after.enabled, name
            # only the switch changes: the values stay, so switching back on restores the plant
            assert after.replace(enabled=True) == before, name
        else:
            assert after == before, name
    # the other switches inside friction (stiction, Stribeck) are left as they were
    assert linear.friction.stiction_enabled == preset.friction.stiction_enabled
    assert preset.model("nonlinear") is preset
    assert preset.model("linear") == linear
    with pytest.raises(ParameterError, match="model = 'quadratic'"):
        preset.model("quadratic")  # type: ignore[arg-type]


def test_to_dict_has_every_section_and_field(preset: SystemParams) -> None:
    doc = preset.to_dict()
    assert set(doc) == set(BLOCKS)
    for name in BLOCKS:
        fields = {f.name for f in dataclasses.fields(getattr(preset, name))}
        if name in ("friction", "backlash"):  # a default law writes no kind: its file is what it was before the laws
            fields.discard("kind")
        assert set(doc[name]) == fields
