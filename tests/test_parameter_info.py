"""Parameter documentation lives with the field: every field of every block and controller kind
declares its unit, meaning, typical range and source next to its rule, each range consistent
with what the rule allows, and the lee2016 preset inside every typical range; ``parameter_info``,
``help()``, the TOML comments and ``--explain`` read it from the declarations."""

from __future__ import annotations

import dataclasses
import math
import pydoc
import tomllib
import warnings
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import ClassVar, Literal

import numpy as np
import pytest
from click.testing import CliRunner

from edmsim import SystemParams, lee2016, parse_config, to_toml
from edmsim.cli import main
from edmsim.components.controllers import CONTROLLERS
from edmsim.components.process.equations import gap_for_ignition_delay_m, gap_voltage_v, ignition_delay_s
from edmsim.config.blocks import (
    BLOCKS,
    all_parameter_info,
    block_classes,
    block_fields,
    matched_control_gain_m_per_v,
    parameter_info,
)
from edmsim.config.explain import explain
from edmsim.errors import ParameterError, PlausibilityWarning
from edmsim.io.provenance import check_folder, write_provenance
from edmsim.parameters.block import SAMPLE_PERIOD, ControllerParams, _Block, choice, controller_kind, number, switch
from edmsim.parameters.info import ParameterInfo, field_info, format_value
from edmsim.parameters.units import si_unit
from edmsim.studies.sweep import load_sweep_spec


def _all_fields() -> list[tuple[str, dataclasses.Field[object]]]:
    """(path, field) of every field of every block, of every controller kind and of every
    friction law (a field that several kinds share comes once per kind)."""
    fields = []
    for section in BLOCKS:
        for block in block_classes(section):  # every kind's block where a kind chooses it
            fields += [(f"{section}.{f.name}", f) for f in dataclasses.fields(block)]  # type: ignore[arg-type]
    return fields


def _declared(path: str, f: dataclasses.Field[object]) -> ParameterInfo:
    info = field_info(path, f.metadata)
    assert info is not None, f"{path} declares no documentation: declare it with number(), switch() or choice()"
    return info


def test_every_field_of_every_block_and_controller_kind_declares_unit_meaning_range_and_source() -> None:
    """The rule: a unit (``""`` declared for a dimensionless number or a switch), a meaning, a
    source and, for a number, a finite typical range inside its validation rule; none for a
    switch or a choice."""
    for path, f in _all_fields():
        info = _declared(path, f)
        assert info.path == path and isinstance(info.unit, str), path
        assert info.meaning.strip() and info.source.strip(), path
        rule = f.metadata
        if f.type in ("bool", bool) or rule.get("choices") is not None:
            assert info.typical is None and info.unit == "", path
            continue
        assert info.typical is not None, f"{path} is a number without a typical range"
        low, high = info.typical
        assert math.isfinite(low) and math.isfinite(high) and low < high, path
        assert rule.get("gt") is None or low > rule["gt"], path
        assert rule.get("ge") is None or low >= rule["ge"], path
        assert rule.get("le") is None or high <= rule["le"], path


def test_the_declared_unit_is_the_one_the_name_suffix_names() -> None:
    """Where the name ends in a unit (``_ohm``, ``_m_per_v``), the declared unit is that one;
    a name without a unit suffix declares its own (``process.breakdown_coefficient``: s/mᵇ)."""
    for path, f in _all_fields():
        assert si_unit(path) in ("", _declared(path, f).unit), path
    assert parameter_info("process.breakdown_coefficient").unit == "s/mᵇ"


def test_a_field_that_several_controller_kinds_share_means_the_same_in_each() -> None:
    """``parameter_info("controller.kp_v_per_m")`` is one entry, so the kinds that declare
    the same field must not disagree on what it means."""
    declared: dict[str, set[ParameterInfo]] = {}
    for path, f in _all_fields():
        declared.setdefault(path, set()).add(_declared(path, f))
    kinds = Counter(path for path, _ in _all_fields() if path.startswith("controller."))
    shared = {path for path, count in kinds.items() if count > 1}
    assert {"controller.kind", "controller.sample_period_s", "controller.kp_v_per_m"} <= shared
    assert {path: infos for path, infos in declared.items() if len(infos) > 1} == {}


def test_all_parameter_info_has_one_entry_per_field_path_in_file_order() -> None:
    paths = list(dict.fromkeys(path for path, _ in _all_fields()))
    assert list(all_parameter_info()) == paths
    assert all(parameter_info(path) == info for path, info in all_parameter_info().items())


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


# --- a new block or kind is documented where it is declared ----------------------------------


@dataclass(frozen=True, kw_only=True)
class _SpringParams(_Block):
    """A block declared only here: its documentation is in its fields, in no table."""

    section: ClassVar[str] = "spring"
    enabled: bool = switch(default=True, meaning="Torsion spring on")
    stiffness_nm_per_rad: float = number(
        gt=0, default=50.0, unit="N·m/rad", typical=(1.0, 1e3), meaning="Torsion spring stiffness k",
        source="chosen: a test block",
    )
    law: str = choice(choices=("linear", "cubic"), default="linear", meaning="Spring law: 'linear' or 'cubic'")


@dataclass(frozen=True, kw_only=True)
class _GainOnlyParams(ControllerParams):
    """A controller kind declared only here."""

    kind: Literal["gain_only"] = controller_kind("gain_only")
    gain_v_per_m: float = number(
        ge=0, default=1e5, unit="V/m", typical=(1e3, 1e7), meaning="Proportional gain of the test kind",
        source="chosen: a test kind",
    )
    sample_period_s: float = number(ge=0, default=0.0, **SAMPLE_PERIOD)


def test_a_new_block_is_documented_by_parameter_info_help_explain_and_the_plausibility_check(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(BLOCKS, "spring", _SpringParams)  # registering the block is all it takes
    assert parameter_info("spring.stiffness_nm_per_rad") == ParameterInfo(
        "spring.stiffness_nm_per_rad", "Torsion spring stiffness k", "N·m/rad", (1.0, 1e3), "chosen: a test block"
    )
    assert parameter_info("spring.enabled").describe() == "Torsion spring on: a switch, on or off."
    assert parameter_info("spring.law").describe() == "Spring law: 'linear' or 'cubic': a choice."
    assert (_SpringParams.__doc__ or "").endswith(
        "Parameters\n----------\nenabled : bool\n    Torsion spring on: a switch, on or off.\n"
        "stiffness_nm_per_rad : float, N·m/rad\n"
        "    Torsion spring stiffness k. Typical 1 N·m/rad to 1e+03 N·m/rad; chosen: a test block.\n"
        "law : str\n    Spring law: 'linear' or 'cubic': a choice.\n"
    )
    assert [line for line in explain("spring").splitlines() if not line.startswith(" ")] == [
        "spring.enabled", "spring.stiffness_nm_per_rad", "spring.law"
    ]
    assert _warnings_of(lambda: _SpringParams(stiffness_nm_per_rad=5e3)) == [
        "spring.stiffness_nm_per_rad = 5e+03 N·m/rad is outside its typical range of 1 N·m/rad to 1e+03 N·m/rad; "
        "the run goes on."
    ]


def test_a_new_controller_kind_is_documented_by_parameter_info_and_explain(monkeypatch: pytest.MonkeyPatch) -> None:
    module = ModuleType("gain_only")
    module.Params = _GainOnlyParams  # type: ignore[attr-defined]
    monkeypatch.setitem(CONTROLLERS, "gain_only", module)
    info = parameter_info("controller.gain_v_per_m")
    assert (info.meaning, info.unit, info.typical) == ("Proportional gain of the test kind", "V/m", (1e3, 1e7))
    assert "    Controller kinds: gain_only." in explain("controller.gain_v_per_m").splitlines()
    sample = explain("controller.sample_period_s")
    assert "self_tuning 1 ms, gain_only 0 ms" in sample
    monkeypatch.delitem(CONTROLLERS, "gain_only")
    with pytest.raises(ParameterError, match=r"'controller\.gain_v_per_m' is unknown"):
        parameter_info("controller.gain_v_per_m")


# --- where the documentation is used: TOML comments, help(), --explain -----------------------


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
    assert named == [f"backlash.{name}" for name in block_fields("backlash")]  # every gear law's fields, once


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
