"""``edmsim.parameters.info``: one entry for every field of every block, each range consistent
with what the block allows, and the lee2016 preset inside every typical range."""

from __future__ import annotations

import dataclasses
import math
import pydoc
import tomllib
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from edmsim import SystemParams, lee2016, parse_config, to_toml
from edmsim.cli import main
from edmsim.components.controllers import CONTROLLERS
from edmsim.components.process.equations import gap_for_ignition_delay_m, gap_voltage_v, ignition_delay_s
from edmsim.config.blocks import BLOCKS, block_classes, matched_control_gain_m_per_v
from edmsim.errors import ParameterError, PlausibilityWarning
from edmsim.io.provenance import check_folder, write_provenance
from edmsim.parameters.info import ParameterInfo, all_parameter_info, format_value, parameter_info
from edmsim.studies.sweep import load_sweep_spec


def _all_fields() -> dict[str, dataclasses.Field[object]]:
    fields: dict[str, dataclasses.Field[object]] = {}
    for section in BLOCKS:
        for block in block_classes(section):  # every kind's block where a kind chooses it
            fields.update({f"{section}.{f.name}": f for f in dataclasses.fields(block)})  # type: ignore[arg-type]
    return fields


def test_every_field_of_every_block_and_controller_kind_has_an_entry() -> None:
    missing = sorted(set(_all_fields()) - set(all_parameter_info()))
    assert not missing, f"fields without an entry in parameter_info: {missing}"


def test_no_entry_names_a_field_that_does_not_exist() -> None:
    extra = sorted(set(all_parameter_info()) - set(_all_fields()))
    assert not extra, f"entries for fields that do not exist: {extra}"


def test_entries_are_complete_and_keyed_by_their_path() -> None:
    for path, info in all_parameter_info().items():
        assert isinstance(info, ParameterInfo)
        assert info.path == path
        assert info.meaning and info.source, path


def test_switches_and_choices_have_no_range_and_numbers_have_one() -> None:
    for path, f in _all_fields().items():
        info = parameter_info(path)
        is_choice = f.type in ("bool", bool) or f.metadata.get("choices") is not None
        assert (info.typical is None) == is_choice, path


def test_typical_ranges_lie_inside_what_each_block_allows() -> None:
    for path, f in _all_fields().items():
        typical = parameter_info(path).typical
        if typical is None:
            continue
        low, high = typical
        assert math.isfinite(low) and math.isfinite(high) and low < high, path
        rule = f.metadata
        assert rule.get("gt") is None or low > rule["gt"], path
        assert rule.get("ge") is None or low >= rule["ge"], path
        assert rule.get("le") is None or high <= rule["le"], path


def test_lee2016_values_lie_inside_their_typical_ranges() -> None:
    params = lee2016()
    for section, values in params.to_dict().items():
        for name, value in values.items():
            typical = parameter_info(f"{section}.{name}").typical
            if typical is not None and value != 0:
                assert typical[0] <= value <= typical[1], f"{section}.{name} = {value}"


def test_every_controller_kind_default_lies_inside_its_typical_range() -> None:
    for module in CONTROLLERS.values():
        for name, value in dataclasses.asdict(module.Params()).items():
            typical = parameter_info(f"controller.{name}").typical
            if typical is not None and value != 0:
                assert typical[0] <= value <= typical[1], f"{module.__name__}: controller.{name} = {value}"


@pytest.mark.parametrize(
    ("path", "unit"),
    [
        ("motor.armature_resistance_ohm", "Ω"),
        ("motor.torque_constant_nm_per_a", "N·m/A"),
        ("process.control_gain_m_per_v", "m/V"),
        ("controller.rate_scale_m_per_s", "m/s"),
        ("controller.surface_slope_per_s", "1/s"),
        ("controller.ki_v_per_m_s", "V/(m·s)"),
        ("drivetrain.gear_ratio", ""),
        ("friction.enabled", ""),
    ],
)
def test_unit_is_the_si_unit_of_the_name_suffix(path: str, unit: str) -> None:
    assert parameter_info(path).unit == unit


def test_unknown_path_names_the_closest_valid_one() -> None:
    with pytest.raises(ParameterError, match=r"'motor\.armature_resistnce_ohm' is unknown: did you mean "
                                             r"'motor\.armature_resistance_ohm'\?"):
        parameter_info("motor.armature_resistnce_ohm")


# --- where the table is used: TOML comments, help(), --explain -------------------------------


def _every_kind(preset: SystemParams) -> list[SystemParams]:
    return [preset.with_values({"controller.kind": kind}) for kind in CONTROLLERS]


def test_commented_toml_loads_back_identically_for_every_controller_kind(preset: SystemParams) -> None:
    for params in [*_every_kind(preset), preset.linear()]:
        text = to_toml(params, preset="lee2016")
        assert parse_config(tomllib.loads(text)) == params


def test_every_key_of_the_toml_stands_under_its_meaning_and_typical_range(preset: SystemParams) -> None:
    for params in _every_kind(preset):
        lines = to_toml(params).splitlines()
        section = ""
        for i, line in enumerate(lines):
            if line.startswith("["):
                section = line.strip("[]")
            elif " = " in line and not line.startswith("#") and section:
                info = parameter_info(f"{section}.{line.partition(' = ')[0]}")
                comment = []
                for above in reversed(lines[:i]):
                    if not above.startswith("#"):
                        break
                    comment.insert(0, above.removeprefix("#").strip())
                assert " ".join(comment).startswith(info.describe()), info.path


def test_the_toml_says_kc_is_fixed_and_gives_the_matched_value(preset: SystemParams) -> None:
    params = preset.with_values({"process.pulse_off_time_s": 20e-6})
    text = " ".join(line.lstrip("# ") for line in to_toml(params).splitlines())
    matched = matched_control_gain_m_per_v(params)
    assert "a fixed input: it does not follow the other process values" in text
    assert f"Matched to these process values: {format_value('process.control_gain_m_per_v', matched)}" in text
    assert params.process.control_gain_m_per_v == preset.process.control_gain_m_per_v != pytest.approx(matched)


def test_help_on_each_block_lists_every_field_with_its_unit_and_range() -> None:
    for cls in [cls for section in BLOCKS for cls in block_classes(section)]:
        doc = pydoc.render_doc(cls, renderer=pydoc.plaintext)
        assert "Parameters" in doc
        for f in dataclasses.fields(cls):
            info = parameter_info(f"{cls.section}.{f.name}")
            assert f"{f.name} : {f.type}, {info.unit}" in doc if info.unit else f"{f.name} : {f.type}" in doc
            assert " ".join(info.describe(unit=False).split()) in " ".join(doc.split()), info.path


def test_explain_one_field_gives_its_meaning_unit_range_source_and_preset_value() -> None:
    result = CliRunner().invoke(main, ["params", "--explain", "experiment.initial_electrode_position_m"])
    assert result.exit_code == 0, result.output
    assert result.output.splitlines() == [
        "experiment.initial_electrode_position_m",
        f"    {parameter_info('experiment.initial_electrode_position_m').describe()}",
        "    In lee2016: 280 µm.",
    ]


def test_explain_a_block_lists_each_of_its_fields() -> None:
    result = CliRunner().invoke(main, ["params", "--explain", "backlash"])
    assert result.exit_code == 0, result.output
    named = [line for line in result.output.splitlines() if not line.startswith(" ")]
    assert named == [f"backlash.{f.name}" for f in dataclasses.fields(BLOCKS["backlash"])]  # type: ignore[arg-type]


def test_explain_a_controller_field_names_the_kinds_that_have_it() -> None:
    result = CliRunner().invoke(main, ["params", "--explain", "controller.boundary_layer_m_per_s"])
    assert "Controller kinds: sliding_mode." in result.output
    assert "In lee2016" not in result.output  # the preset's PID has no boundary layer


def test_explain_a_controller_field_gives_the_default_of_each_kind_that_has_it() -> None:
    """A field the preset's PID lacks still shows a value: each kind's default, in display units."""
    default = CONTROLLERS["sliding_mode"].Params.__dataclass_fields__["boundary_layer_m_per_s"].default
    result = CliRunner().invoke(main, ["params", "--explain", "controller.boundary_layer_m_per_s"])
    assert f"Default: sliding_mode {default * 1e3:.3g} mm/s" in result.output
    gain = CliRunner().invoke(main, ["params", "--explain", "controller.kp_v_per_m"]).output
    assert "pid 2e+05 V/m" in gain and "compensated_pid 2e+05 V/m" in gain


@pytest.mark.parametrize("kind", sorted(CONTROLLERS))
def test_params_kind_prints_the_preset_with_that_kinds_default_block_which_loads_back(kind: str) -> None:
    result = CliRunner().invoke(main, ["params", "--kind", kind])
    assert result.exit_code == 0, result.output
    loaded = parse_config(tomllib.loads(result.output))
    assert loaded == (lee2016() if kind == "pid" else lee2016().with_values({"controller.kind": kind}))


@pytest.mark.parametrize(
    ("name", "closest"),
    [
        ("motr", "motor"),
        ("process.pulse_ontime_s", "process.pulse_on_time_s"),
        ("kp_v_per_m", "controller.kp_v_per_m"),
        ("motor.lead_m", "drivetrain.lead_m"),  # the README's example once named the wrong block
    ],
)
def test_explain_an_unknown_name_is_one_sentence_with_the_closest_match(name: str, closest: str) -> None:
    result = CliRunner().invoke(main, ["params", "--explain", name])
    assert result.exit_code == 1
    assert result.stderr.strip().splitlines() == [
        f"Error: {name!r} is neither a parameter path nor a block: did you mean {closest!r}?"
    ]


# --- plausibility -----------------------------------------------------------------------------


def _warnings_of(build: Callable[[], object]) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        build()
    return [str(w.message) for w in caught if issubclass(w.category, PlausibilityWarning)]


@pytest.mark.parametrize(
    ("values", "expected"),
    [
        (
            {"experiment.initial_electrode_position_m": 280.0},
            "experiment.initial_electrode_position_m = 280 m is outside its typical range of 10 µm to 50 mm; "
            "the run goes on.",
        ),
        (
            {"process.pulse_on_time_s": 10.0},
            "process.pulse_on_time_s = 10 s is outside its typical range of 1 µs to 1 ms; the run goes on.",
        ),
        (
            {"process.pulse_off_time_s": 10.0},
            "process.pulse_off_time_s = 10 s is outside its typical range of 1 µs to 1 ms; the run goes on.",
        ),
    ],
)
def test_a_value_outside_its_typical_range_warns_in_one_sentence(
    preset: SystemParams, values: dict[str, float], expected: str
) -> None:
    assert _warnings_of(lambda: preset.with_values(values)) == [expected]


def test_the_lee2016_preset_and_every_controller_default_do_not_warn(preset: SystemParams) -> None:
    def build() -> None:
        parse_config(tomllib.loads(to_toml(lee2016())))
        _every_kind(lee2016())

    assert _warnings_of(build) == []


def test_zero_where_allowed_means_none_and_does_not_warn(preset: SystemParams) -> None:
    zeros = {"controller.ki_v_per_m_s": 0.0, "process.voltage_filter_time_s": 0.0, "drivetrain.ram_mass_kg": 0.0}
    assert _warnings_of(lambda: preset.with_values(zeros)) == []


def test_a_field_warns_once_per_process_so_a_wide_sweep_does_not_flood(preset: SystemParams) -> None:
    def sweep() -> None:
        for kp in np.geomspace(1.0, 1e9, 50):
            preset.with_values({"controller.kp_v_per_m": float(kp)})

    messages = _warnings_of(sweep)
    assert len(messages) == 1 and messages[0].startswith("controller.kp_v_per_m = 1 V/m is outside")


def test_an_implausible_run_goes_on_and_the_cli_prints_one_warning_line(tmp_path: Path) -> None:
    config = tmp_path / "long_pulses.toml"
    config.write_text(
        "[process]\npulse_on_time_s = 10.0\npulse_off_time_s = 10.0\n\n[experiment]\nedm_duration_s = 0.02\n"
    )
    result = CliRunner().invoke(main, ["simulate", "--config", str(config), "--experiment", "edm", "--out",
                                       str(tmp_path / "run")])
    assert result.exit_code == 0, result.output
    warned = [line for line in result.stderr.splitlines() if line.startswith("Warning:")]
    assert warned == [
        "Warning: process.pulse_on_time_s = 10 s is outside its typical range of 1 µs to 1 ms; the run goes on.",
        "Warning: process.pulse_off_time_s = 10 s is outside its typical range of 1 µs to 1 ms; the run goes on.",
    ]
    assert (tmp_path / "run" / "params.toml").is_file()


# --- unknown paths suggest the closest valid one ---------------------------------------------


def test_with_values_suggests_the_closest_valid_path(preset: SystemParams) -> None:
    with pytest.raises(ParameterError, match=r"^parameter path 'motor\.armature_resistnce_ohm' is unknown: "
                                             r"did you mean 'motor\.armature_resistance_ohm'\?$"):
        preset.with_values({"motor.armature_resistnce_ohm": 1})
    with pytest.raises(ParameterError, match=r"'motors\.armature_resistance_ohm' is unknown: did you mean "
                                             r"'motor\.armature_resistance_ohm'\?"):
        preset.with_values({"motors.armature_resistance_ohm": 1})


def test_block_replace_suggests_the_closest_field(preset: SystemParams) -> None:
    with pytest.raises(ParameterError, match=r"did you mean 'friction\.coulomb_torque_nm'\?"):
        preset.friction.replace(coulomb_torque=1e-3)


def test_a_swept_path_suggests_the_closest_valid_one(tmp_path: Path) -> None:
    spec = tmp_path / "sweep.toml"
    spec.write_text("[sweep]\n[parameters]\n'controller.kp_v_per_mm' = { values = [1.0] }\n", encoding="utf-8")
    with pytest.raises(ParameterError, match=r"parameters\.controller\.kp_v_per_mm is unknown: did you mean "
                                             r"'controller\.kp_v_per_m'\?"):
        load_sweep_spec(spec)


def test_a_config_key_suggests_the_closest_valid_key() -> None:
    with pytest.raises(ParameterError, match=r"^my\.toml: unknown key 'motor\.armature_resistnce_ohm' \(did you mean "
                                             r"'armature_resistance_ohm'\?\); allowed keys in \[motor\] are "):
        parse_config({"motor": {"armature_resistnce_ohm": 4.0}}, "my.toml")
    with pytest.raises(ParameterError, match=r"^my\.toml: unknown key 'proces' \(did you mean 'process'\?\); "):
        parse_config({"proces": {}}, "my.toml")


# --- the derived EDM loop gain ---------------------------------------------------------------


def test_matched_control_gain_is_the_inverse_slope_of_eqs_6_and_7_at_the_reference_gap(preset: SystemParams) -> None:
    p = preset.process
    gap = gap_for_ignition_delay_m(p.reference_ignition_delay_s, p.breakdown_coefficient, p.breakdown_exponent)

    def vg(delta: float) -> float:
        delay = ignition_delay_s(delta, p.breakdown_coefficient, p.breakdown_exponent)
        return gap_voltage_v(delay, p.open_circuit_voltage_v, p.arc_voltage_v, p.pulse_on_time_s, p.pulse_off_time_s)

    h = 1e-4 * gap
    slope = (vg(gap + h) - vg(gap - h)) / (2 * h)  # central difference, error O(h^2)
    assert matched_control_gain_m_per_v(preset) == pytest.approx(1.0 / slope, rel=1e-6)


def test_the_lee2016_kc_is_the_matched_value_to_its_four_digits(preset: SystemParams) -> None:
    assert preset.process.control_gain_m_per_v == float(f"{matched_control_gain_m_per_v(preset):.4g}")


def test_comments_do_not_count_when_an_output_folder_is_checked(preset: SystemParams, tmp_path: Path) -> None:
    write_provenance(tmp_path, preset)
    (tmp_path / "params.toml").write_text(to_toml(preset, comments=False), encoding="utf-8")  # older comments
    check_folder(tmp_path, preset)  # same values: accepted
    with pytest.raises(ParameterError, match="holds results of other parameters"):
        check_folder(tmp_path, preset.with_values({"motor.armature_resistance_ohm": 5.0}))
    assert parse_config(tomllib.loads(to_toml(preset, comments=False))) == preset
