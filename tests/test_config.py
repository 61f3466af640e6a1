"""TOML configuration: a full round trip, partial files on top of the preset, and one clear
sentence (a ParameterError naming the file and the field) for every kind of bad input."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from edmsim import ParameterError, SystemParams, lee2016, load_config, parse_config, to_toml


def _assert_one_sentence(
    err: pytest.ExceptionInfo[ParameterError], *words: str
) -> None:
    message = str(err.value)
    assert "\n" not in message, message
    assert message.endswith("."), message
    assert "Traceback" not in message
    for word in words:
        assert word in message, (word, message)


def _write(tmp_path: Path, text: str | bytes, name: str = "run.toml") -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def test_full_toml_round_trips_to_the_same_parameters(
    preset: SystemParams, tmp_path: Path
) -> None:
    text = to_toml(preset, "lee2016")
    assert parse_config(tomllib.loads(text)) == preset
    assert load_config(_write(tmp_path, text)) == preset


def test_partial_file_changes_only_what_it_names(
    preset: SystemParams, tmp_path: Path
) -> None:
    params = load_config(
        _write(
            tmp_path,
            "[motor]\narmature_resistance_ohm = 5\n[backlash]\nenabled = false\n",
        )
    )
    assert params.motor == preset.motor.replace(armature_resistance_ohm=5.0)
    assert params.backlash == preset.backlash.replace(enabled=False)
    assert params.friction == preset.friction and params.process == preset.process


def test_empty_file_is_the_preset(preset: SystemParams, tmp_path: Path) -> None:
    assert load_config(_write(tmp_path, "")) == preset


@pytest.mark.parametrize(
    ("text", "words"),
    [
        (
            "[motors]\narmature_resistance_ohm = 4.0\n",
            ["unknown key 'motors'", "motor"],
        ),
        (
            "[motor]\nresistance = 4.0\n",
            ["unknown key 'motor.resistance'", "armature_resistance_ohm"],
        ),
        (
            '[motor]\narmature_resistance_ohm = "4"\n',
            ["motor.armature_resistance_ohm", "'4'", "wrong type"],
        ),
        (
            "[motor]\narmature_resistance_ohm = true\n",
            ["motor.armature_resistance_ohm", "True", "wrong type"],
        ),
        ("[friction]\nenabled = 1\n", ["friction.enabled", "1", "wrong type"]),
        (
            "[motor]\narmature_resistance_ohm = nan\n",
            ["motor.armature_resistance_ohm", "nan"],
        ),
        (
            "[motor]\narmature_resistance_ohm = inf\n",
            ["motor.armature_resistance_ohm", "inf"],
        ),
        (
            "[process]\nopen_circuit_voltage_v = -inf\n",
            ["process.open_circuit_voltage_v", "-inf"],
        ),
        (
            "[motor]\narmature_resistance_ohm = -4.0\n",
            ["motor.armature_resistance_ohm", "-4.0"],
        ),
        (
            "[friction]\nbreakaway_torque_nm = 1e-3\n",
            ["friction.breakaway_torque_nm", "0.001", "coulomb"],
        ),
        (
            "[process]\narc_voltage_v = 130.0\n",
            ["process.arc_voltage_v", "130.0", "open_circuit_voltage_v"],
        ),
        (
            "[experiment]\nservo_target_position_m = 3e-4\n",
            ["experiment.servo_target_position_m", "0.0003"],
        ),
        ("motor = 3\n", ["motor", "3", "table"]),
        ("preset = 3\n", ["preset", "3"]),
        ('preset = "lee2099"\n', ["lee2099", "lee2016"]),
        ("[controller]\nkp = 1e5\n", ["unknown key 'controller.kp'", "did you mean 'kp_v_per_m'"]),
        ("[controller]\nboundary_layer_m_per_s = 2e-3\n",
         ["unknown key 'controller.boundary_layer_m_per_s'", "belongs to kind = 'sliding_mode'"]),
    ],
    ids=[
        "unknown-section",
        "unknown-key",
        "string-for-number",
        "bool-for-number",
        "number-for-bool",
        "nan",
        "inf",
        "minus-inf",
        "negative",
        "breakaway-below-coulomb",
        "arc-above-open",
        "target-above-start",
        "section-not-a-table",
        "preset-not-a-string",
        "unknown-preset",
        "unit-left-out",
        "another-kinds-key",
    ],
)
def test_bad_config_gives_one_sentence_naming_the_field(
    tmp_path: Path, text: str, words: list[str]
) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(ParameterError) as err:
        load_config(path)
    _assert_one_sentence(err, *words)


def test_error_names_the_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "[motor]\narmature_resistance_ohm = nan\n", "named.toml")
    with pytest.raises(ParameterError) as err:
        load_config(path)
    _assert_one_sentence(err, str(path))


def test_invalid_toml_is_one_sentence_with_the_position(tmp_path: Path) -> None:
    path = _write(tmp_path, "[motor\narmature_resistance_ohm = 4.0\n")
    with pytest.raises(ParameterError) as err:
        load_config(path)
    _assert_one_sentence(err, str(path), "not valid TOML", "line 1")


def test_missing_file_is_one_sentence(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.toml"
    with pytest.raises(ParameterError) as err:
        load_config(path)
    _assert_one_sentence(err, str(path), "cannot read")


def test_directory_instead_of_file_is_one_sentence(tmp_path: Path) -> None:
    with pytest.raises(ParameterError) as err:
        load_config(tmp_path)
    _assert_one_sentence(err, "cannot read")


def test_file_that_is_not_utf8_is_one_sentence(tmp_path: Path) -> None:
    # a comment written in Latin-1 ("gap in um" with the micro sign 0xB5); TOML must be UTF-8
    path = _write(tmp_path, b"# gap in \xb5m\n[motor]\narmature_resistance_ohm = 4.0\n")
    with pytest.raises(ParameterError) as err:
        load_config(path)
    _assert_one_sentence(err, str(path))


def test_integer_too_large_for_a_float_is_one_sentence(tmp_path: Path) -> None:
    path = _write(tmp_path, "[motor]\narmature_resistance_ohm = 1" + "0" * 400 + "\n")
    with pytest.raises(ParameterError) as err:
        load_config(path)
    _assert_one_sentence(err, "motor.armature_resistance_ohm")


def test_a_controller_kind_in_the_file_starts_from_that_kinds_defaults_and_round_trips() -> None:
    params = parse_config({"controller": {"kind": "sliding_mode", "boundary_layer_m_per_s": 1e-3}}, "my.toml")
    assert params.controller.kind == "sliding_mode"
    assert params.controller.boundary_layer_m_per_s == 1e-3
    assert params.controller.switching_gain_v == 24.0  # the kind's default
    assert parse_config(tomllib.loads(to_toml(params))) == params


def test_a_key_of_another_controller_kind_is_refused_naming_the_allowed_keys() -> None:
    with pytest.raises(
        ParameterError, match=r"my\.toml: unknown key 'controller\.kp_v_per_m'; allowed keys in \[controller\]"
    ):
        parse_config({"controller": {"kind": "sliding_mode", "kp_v_per_m": 1.0}}, "my.toml")
    with pytest.raises(ParameterError, match=r"my\.toml: controller\.kind = 'neural' is not allowed: choose one of"):
        parse_config({"controller": {"kind": "neural"}}, "my.toml")


def test_solver_method_is_read_from_the_file_and_a_bad_one_names_the_field(tmp_path: Path) -> None:
    path = tmp_path / "explicit.toml"
    path.write_text('[solver]\nmethod = "dopri5"\n', encoding="utf-8")
    assert load_config(path).solver.method == "dopri5"
    assert lee2016().solver.method == "auto"
    path.write_text('[solver]\nmethod = "euler"\n', encoding="utf-8")
    with pytest.raises(ParameterError, match=r"solver\.method = 'euler' is not allowed: choose one of 'auto', 'dopri5"):
        load_config(path)
