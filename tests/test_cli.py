"""The ``edmsim`` command line: parameter round trip, one run, the full reproduction, and
one-sentence errors for bad input."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner, Result

import edmsim
from edmsim import lee2016, load_config
from edmsim.cli import main
from edmsim.parameters.info import _WARNED
from edmsim.reporting.report import findings, format_metric

MOTION_COLUMNS = [
    "time_s",
    "voltage_cmd_v",
    "current_a",
    "motor_speed_rad_s",
    "motor_angle_rad",
    "electrode_position_m",
    "electrode_velocity_m_s",
]
PROCESS_COLUMNS = ["workpiece_position_m", "gap_m", "ignition_delay_s", "gap_voltage_v"]
FIGURES = [
    "fig09_open_loop_speed.png",
    "fig10_servo_velocity.png",
    "fig11_servo_position.png",
    "fig12_edm_gap.png",
]


def invoke(*args: str) -> Result:
    return CliRunner().invoke(main, list(args))


def assert_one_sentence_error(result: Result, *words: str) -> None:
    """Non-zero exit, one ``Error: ...`` line on stderr naming ``words``, no traceback
    (plausibility warnings, one line each, may come before it)."""
    assert result.exit_code != 0
    assert result.exception is None or isinstance(result.exception, SystemExit)
    lines = [line for line in result.stderr.strip().splitlines() if not line.startswith("Warning: ")]
    assert len(lines) == 1 and lines[0].startswith("Error: ")
    assert "Traceback" not in result.output
    for word in words:
        assert word in lines[0]


@pytest.fixture(scope="module")
def config_text() -> str:
    result = invoke("params", "--preset", "lee2016")
    assert result.exit_code == 0, result.output
    return result.stdout


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("reproduce")
    result = invoke("reproduce", "--out", str(out))
    assert result.exit_code == 0, result.output
    return out


def test_params_toml_round_trips_to_the_same_parameters(config_text: str) -> None:
    params = edmsim.parse_config(tomllib.loads(config_text))
    assert params == edmsim.lee2016()
    assert params.to_dict() == edmsim.lee2016().to_dict()


def test_params_out_writes_the_same_toml(tmp_path: Path, config_text: str) -> None:
    path = tmp_path / "lee2016.toml"
    assert invoke("params", "--out", str(path)).exit_code == 0
    assert path.read_text(encoding="utf-8") == config_text


@pytest.mark.parametrize("experiment", ["servo", "edm"])
def test_simulate_edited_config_writes_csv_metrics_and_png(tmp_path: Path, config_text: str, experiment: str) -> None:
    doc = tomllib.loads(config_text)
    doc["controller"]["kp_v_per_m"] = 1.5e5
    path = tmp_path / "edited.toml"
    path.write_text(config_text.replace("kp_v_per_m = 200000.0", "kp_v_per_m = 150000.0"), encoding="utf-8")
    assert edmsim.load_config(path) == edmsim.parse_config(doc)  # the edit took effect

    out = tmp_path / "run"
    result = invoke(
        "simulate", "--config", str(path), "--experiment", experiment, "--model", "linear", "--out", str(out)
    )
    assert result.exit_code == 0, result.output
    frame = pd.read_csv(out / "traces" / f"{experiment}_linear.csv")
    required = MOTION_COLUMNS + (PROCESS_COLUMNS if experiment == "edm" else [])
    assert set(required) <= set(frame.columns)
    assert frame["time_s"].is_monotonic_increasing and frame.notna().all().all()
    metrics = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert "settling_time_s" in metrics[experiment]["linear"]
    assert (out / f"{experiment}_linear.png").stat().st_size > 0
    assert "settling time" in result.stdout and " ms" in result.stdout


def test_simulate_twice_keeps_both_models_in_metrics_json(tmp_path: Path) -> None:
    for model in ("linear", "nonlinear"):
        result = invoke("simulate", "--experiment", "open-loop", "--model", model, "--out", str(tmp_path))
        assert result.exit_code == 0, result.output
    metrics = json.loads((tmp_path / "metrics.json").read_text(encoding="utf-8"))
    assert set(metrics["open-loop"]) == {"linear", "nonlinear"}


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (("[motor]", "[motor]\nwinding_colour = 3.0"), ["motor.winding_colour"]),
        (("armature_resistance_ohm = 4.0", "armature_resistance_ohm = nan"), ["motor.armature_resistance_ohm", "nan"]),
        (
            ("armature_resistance_ohm = 4.0", 'armature_resistance_ohm = "four"'),
            ["motor.armature_resistance_ohm", "type"],
        ),
        (("armature_resistance_ohm = 4.0", "armature_resistance_ohm = -4.0"), ["motor.armature_resistance_ohm", "> 0"]),
    ],
    ids=["unknown-key", "nan", "string-for-number", "out-of-range"],
)
def test_bad_config_is_one_sentence_naming_the_field(
    tmp_path: Path, config_text: str, edit: tuple[str, str], words: list[str]
) -> None:
    assert edit[0] in config_text
    path = tmp_path / "bad.toml"
    path.write_text(config_text.replace(edit[0], edit[1], 1), encoding="utf-8")
    result = invoke("simulate", "--config", str(path), "--out", str(tmp_path / "out"))
    assert_one_sentence_error(result, *words)
    assert not (tmp_path / "out").exists()


def test_solver_failure_is_one_sentence_with_the_fix(tmp_path: Path) -> None:
    path = tmp_path / "few_steps.toml"
    path.write_text("[solver]\nmax_steps = 10\n", encoding="utf-8")
    _WARNED.discard("solver.max_steps")  # warned once per process: an earlier test may have used it up
    result = invoke("simulate", "--config", str(path), "--out", str(tmp_path / "out"))
    assert result.stderr.startswith("Warning: solver.max_steps = 10 is outside its typical range")  # conftest resets
    assert_one_sentence_error(result, "solver", "max_steps")


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["params", "--preset", "lee2017"], ["lee2017"]),
        (["simulate", "--experiment", "wire-edm"], ["wire-edm"]),
        (["simulate", "--model", "quadratic"], ["quadratic"]),
        (["simulate", "--config", "no/such/file.toml"], ["no/such/file.toml"]),
        (["reproduce", "--config", "x.toml", "--preset", "lee2016"], ["--config", "--preset"]),
    ],
    ids=["preset", "experiment", "model", "missing-config", "config-and-preset"],
)
def test_bad_option_is_one_sentence(args: list[str], words: list[str]) -> None:
    assert_one_sentence_error(invoke(*args), *words)


def test_entry_point_prints_no_traceback(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[motor]\narmature_resistance_ohm = nan\n", encoding="utf-8")
    code = "from edmsim.cli import main; main()"
    proc = subprocess.run(
        [sys.executable, "-c", code, "simulate", "--config", str(path)],
        capture_output=True, text=True, timeout=120, check=False,
    )
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [proc.stderr.strip()]
    assert proc.stderr.startswith("Error: ") and "motor.armature_resistance_ohm" in proc.stderr


def test_reproduce_writes_every_listed_file(reproduced: Path) -> None:
    expected = {*FIGURES, "metrics.json", "report.md", "traces"}
    assert expected <= {p.name for p in reproduced.iterdir()}
    traces = {f"{e}_{m}.csv" for e in edmsim.EXPERIMENTS for m in ("linear", "nonlinear")}
    assert {p.name for p in (reproduced / "traces").iterdir()} == traces
    assert not list(reproduced.rglob("*.tmp"))
    for name in FIGURES:
        assert (reproduced / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_reproduce_metrics_json_is_experiment_model_metric(reproduced: Path) -> None:
    text = (reproduced / "metrics.json").read_text(encoding="utf-8")
    metrics = json.loads(text, parse_constant=lambda c: pytest.fail(f"invalid JSON constant {c}"))
    assert set(metrics) == set(edmsim.EXPERIMENTS)
    for by_model in metrics.values():
        assert set(by_model) == {"linear", "nonlinear"}
        for values in by_model.values():
            assert {"settling_time_s", "overshoot_pct", "time_to_reference_s"} <= set(values)
            assert all(v is None or isinstance(v, (float, bool)) for v in values.values())
    for experiment in ("servo", "edm"):
        assert "steady_state_error_m" in metrics[experiment]["nonlinear"]


def test_report_judges_every_finding_from_the_metrics(reproduced: Path) -> None:
    report = (reproduced / "report.md").read_text(encoding="utf-8")
    assert "26 m/s" in report and "ms" in report
    findings = report.split("## Findings", 1)[1].split("## Solver statistics", 1)[0]
    rows = [line for line in findings.splitlines() if line.startswith("| ") and "verdict" not in line]
    assert len(rows) == 9
    for row in rows:
        assert any(f"**{v}**" in row for v in ("reproduced", "partly", "not reproduced"))
        assert "ratio" in row
    assert "9x slower" in findings and "time to reference" in findings and "settling time" in findings
    assert "time to level" in findings  # the paper's own Fig. 12 measure
    assert "## Solver statistics" in report and "events" in report


def test_report_names_the_runs_beyond_the_supply_and_hides_ratios_of_near_zero_amounts(reproduced: Path) -> None:
    """The linear model has no rail: its motor gets more than the 24 V supply, and the report
    says so; the nonlinear runs stay within it. A ratio to an amount inside the settling band
    (the linear EDM run's overshoot of a few nm) is not printed."""
    report = (reproduced / "report.md").read_text(encoding="utf-8")
    supply = report.split("**Beyond the supply**", 1)[1].split("\n", 1)[0]
    assert "servo (linear)" in supply and "edm (linear)" in supply and "nonlinear" not in supply.split(":", 1)[1]
    results = {e: {m: pd.read_csv(reproduced / "traces" / f"{e}_{m}.csv") for m in ("linear", "nonlinear")}
               for e in ("servo", "edm")}
    for by_model in results.values():
        assert by_model["linear"]["motor_voltage_v"].abs().max() > 24.0
        assert by_model["nonlinear"]["motor_voltage_v"].abs().max() <= 24.0
    edm = report.split("(Fig. 12)\n", 1)[1].split("## Findings", 1)[0]
    overshoot = next(line for line in edm.splitlines() if line.startswith("| stepinfo overshoot "))
    assert overshoot.rstrip().endswith("| — |")
    assert "| drifting |  | no | yes |" in edm  # the nonlinear electrode sticks while the gap erodes
    assert "dead band acts on its input and its rail limits the terminal voltage" in report
    assert "a horizontal axis (no weight on the ram) and no guideway friction" in report  # lee2016: both off



def test_the_edm_overshoot_leads_past_the_reference_gap_and_each_failed_finding_names_its_reason(
    reproduced: Path,
) -> None:
    """The overshoot a paper reader means is past_reference over the reference gap (the
    nonlinear run goes several µm past a 21 µm gap); stepinfo's, over the 259 µm travel,
    follows it under its own name. Each finding that does not hold points to its reason
    from the calibration search."""
    from edmsim.components.process.equations import reference_gap_m

    metrics = json.loads((reproduced / "metrics.json").read_text(encoding="utf-8"))["edm"]
    for run in metrics.values():
        assert run["overshoot_past_reference_pct"] == pytest.approx(
            100 * run["past_reference_m"] / reference_gap_m(lee2016()), rel=1e-12)
    nonlinear = metrics["nonlinear"]
    assert nonlinear["overshoot_past_reference_pct"] > 20 * nonlinear["overshoot_pct"]  # the misreading it prevents
    report = (reproduced / "report.md").read_text(encoding="utf-8")
    edm = report.split("(Fig. 12)\n", 1)[1].split("## Findings", 1)[0]
    rows = [line.split(" | ")[0] for line in edm.splitlines() if "overshoot" in line]
    assert rows == ["| overshoot past reference", "| stepinfo overshoot"]
    failed = report.split("disagrees with the paper, fully or in part, on:", 1)[1].split("\n\n")[1].splitlines()
    reasons = {line.split(" Why: ")[0]: line.split(" Why: ")[1] for line in failed if " Why: " in line}
    assert all(" Why: " in line for line in failed if line.startswith("- not reproduced"))
    settles = reasons["- not reproduced: Open loop (Fig. 9): the nonlinear motor settles a little later."]
    assert "first-order" in settles and "docs/findings_calibration.md" in settles
    overshoot = reasons["- not reproduced: EDM (Fig. 12): the nonlinear run has a lower overshoot."]
    assert "gains" in overshoot and "docs/findings_calibration.md" in overshoot

@pytest.mark.parametrize(
    ("name", "value", "shown"),
    [
        ("settling_time_s", 0.0823, "82.3 ms"),
        ("overshoot_pct", 0.6789, "0.679 %"),
        ("overshoot_pct", 0.0009866, "9.87e-04 %"),
        ("steady_state_error_m", -5.723e-6, "-5.72 µm"),
        ("steady_state_error_m", -1.098e-7, "-0.110 µm"),
        ("peak_velocity_m_s", 0.01127, "11.3 mm/s"),
        ("peak_velocity_rad_s", 426.2, "426 rad/s"),
        ("iae_m_s", 5.766e-6, "5.77 µm·s"),
        ("itae_m_s2", 1.736e-7, "0.174 µm·s²"),
        ("iae_rad_s_s", 7.562, "7.56 (rad/s)·s"),
        ("tail_peak_to_peak_m", 6.796e-9, "0.00680 µm"),
        ("end_slope_m_s", 2.33e-6, "0.00233 mm/s"),
        ("end_slope_rad_s_s", 122.3, "122 rad/s²"),
        ("time_to_reference_s", None, "never"),
        ("time_to_level_s", None, "never"),
        ("limit_cycle_period_s", 1.19175, "1190 ms"),
        ("limit_cycle", False, "no"),
        ("drifting", True, "yes"),
    ],
)
def test_report_shows_metrics_in_display_units(name: str, value: float | bool | None, shown: str) -> None:
    assert format_metric(name, value) == shown


def test_findings_follow_the_metrics_not_the_paper() -> None:
    """With every nonlinearity off in both models, no linear/nonlinear difference is claimed."""
    params = edmsim.lee2016().linear()
    results = {e: {m: edmsim.simulate(params, e, m) for m in ("linear", "nonlinear")} for e in edmsim.EXPERIMENTS}
    verdicts = {f.claim.split(":", 1)[1].strip(): f.verdict for f in findings(results)}
    comparative = [
        "the nonlinear motor reaches a lower maximum speed.",
        "the nonlinear motor settles a little later.",
        "the nonlinear system is about 9x slower to reach the reference gap.",
        "the nonlinear run has a lower overshoot.",
        "the nonlinear run has a larger steady-state error.",
    ]
    for claim in comparative:
        assert verdicts[claim] == "not reproduced", claim


def test_every_output_folder_records_its_parameters_and_origin(tmp_path: Path) -> None:
    import json

    out = tmp_path / "run"
    result = CliRunner().invoke(main, ["simulate", "--experiment", "servo", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert load_config(out / "params.toml") == lee2016()
    doc = json.loads((out / "provenance.json").read_text(encoding="utf-8"))
    assert {"edmsim", "python", "numpy", "scipy", "numba", "command", "created_utc", "params_sha256"} <= set(doc)
    assert doc["numba"] == __import__("numba").__version__


def test_simulate_into_a_folder_of_other_parameters_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert CliRunner().invoke(main, ["simulate", "--experiment", "servo", "--out", str(out)]).exit_code == 0
    config = tmp_path / "edited.toml"
    config.write_text("[controller]\nkp_v_per_m = 3e5\n", encoding="utf-8")
    result = CliRunner().invoke(main, ["simulate", "--config", str(config), "--experiment", "servo", "--out", str(out)])
    assert result.exit_code == 1
    assert "holds results of other parameters" in result.output
    # the same parameters may add another experiment to the folder
    assert CliRunner().invoke(main, ["simulate", "--experiment", "open-loop", "--out", str(out)]).exit_code == 0


def test_simulate_and_reproduce_have_different_default_folders() -> None:
    defaults = {name: next(p.default for p in main.commands[name].params if p.name == "out")
                for name in ("simulate", "reproduce")}
    assert defaults["simulate"] != defaults["reproduce"]


def test_figures_from_edited_parameters_are_not_titled_as_the_papers(tmp_path: Path) -> None:
    config = tmp_path / "edited.toml"
    config.write_text("[controller]\nkp_v_per_m = 3e5\n", encoding="utf-8")
    edited = CliRunner().invoke(main, ["reproduce", "--config", str(config), "--out", str(tmp_path / "edited")])
    assert edited.exit_code == 0, edited.output
    report = (tmp_path / "edited" / "report.md").read_text(encoding="utf-8")
    assert "![Fig. 9:" not in report and "not the lee2016 preset of the paper's Fig. 9" in report
    title = edmsim.simulate(load_config(config), "servo").plot().axes[0].get_title()
    assert "Lee et al." not in title and "edited parameters" in title
    assert "Figs. 10-11 of Lee et al. 2016" in edmsim.simulate(lee2016(), "servo").plot().axes[0].get_title()


@pytest.mark.parametrize(("duration_s", "moving"), [(0.5, True), (1.0, False)])
def test_the_report_says_when_a_steady_state_error_is_not_of_a_steady_state(duration_s: float, moving: bool) -> None:
    """At 0.5 s the nonlinear servo's motor still creeps; it sticks (exactly zero speed) at
    0.568 s, so a 1 s run ends in a true steady state."""
    params = lee2016().with_values({"experiment.servo_duration_s": duration_s})
    results = {e: {m: edmsim.simulate(params, e, m) for m in ("linear", "nonlinear")} for e in edmsim.EXPERIMENTS}
    finding = next(f for f in findings(results) if f.claim.startswith("Servo (Figs. 10-11), nonlinear model: a steady"))
    assert ("not of a steady state" in finding.evidence) is moving


def test_version_follows_the_changelog() -> None:
    """``edmsim --version`` prints the package version, the newest release of CHANGELOG.md
    (not its ``[Unreleased]`` section)."""
    changelog = (Path(__file__).resolve().parents[1] / "CHANGELOG.md").read_text(encoding="utf-8")
    newest = next(name for name in re.findall(r"\n## \[([^\]]+)\]", changelog) if name != "Unreleased")
    result = CliRunner().invoke(main, ["--version"])
    assert result.exit_code == 0 and result.output.strip().endswith(newest)
    assert edmsim.__version__ == newest


def test_output_interval_is_checked_against_the_run_it_is_for(tmp_path: Path) -> None:
    """0.0625 s divides the 0.5 s servo run (8 rows) but not the 0.1 s open loop, which this run is not."""
    ok = CliRunner().invoke(main, ["simulate", "--experiment", "servo", "--output-interval", "0.0625",
                                   "--out", str(tmp_path / "ok")])
    assert ok.exit_code == 0, ok.output
    bad = CliRunner().invoke(main, ["simulate", "--experiment", "servo", "--output-interval", "3e-5",
                                    "--out", str(tmp_path / "bad")])
    assert bad.exit_code == 2 and "experiment.servo_duration_s = 0.5" in bad.output


def test_changing_the_controller_kind_in_an_edited_file_says_what_to_remove(tmp_path: Path) -> None:
    config = tmp_path / "my.toml"
    text = CliRunner().invoke(main, ["params"]).output.replace('kind = "pid"', 'kind = "sliding_mode"')
    config.write_text(text, encoding="utf-8")
    result = CliRunner().invoke(main, ["simulate", "--config", str(config), "--out", str(tmp_path / "o")])
    assert result.exit_code == 1
    assert "with kind = 'sliding_mode'" in result.output and "remove the other kind's keys" in result.output


def test_an_output_folder_that_is_not_a_folder_is_one_sentence(tmp_path: Path) -> None:
    """A FIFO (like a device node such as /dev/full) passes click's path check but is no folder."""
    import os
    import stat

    blocker = tmp_path / "fifo"
    os.mkfifo(blocker)
    result = CliRunner().invoke(main, ["simulate", "--experiment", "servo", "--no-trace", "--out", str(blocker)])
    assert result.exit_code == 1 and "it exists and is not a folder" in result.output
    assert stat.S_ISFIFO(blocker.stat().st_mode)  # left as it was
