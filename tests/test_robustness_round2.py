"""Hard to break, round 2 (issue 21): the compile cache of generated kernels, ``pulse`` and
``machine``, the Python API and Gymnasium. Each case ends in the right behaviour or in one
sentence that names the field, the value and what is allowed. ``pytest -m robustness`` runs
these alone (the playground's cases are in ``tests/test_app.py``)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner, Result

import edmsim
from edmsim import ParameterError, SystemParams
from edmsim.cli import main
from edmsim.config.toml import load_config, to_toml
from edmsim.errors import SimulationError
from edmsim.simulation.envs import EDMGapEnv, EDMGapVectorEnv
from edmsim.simulation.machining import machine
from edmsim.simulation.operating_point import OperatingPoint
from edmsim.simulation.stepping import Stepper
from edmsim.studies.linearize import linearize, predict_limit_cycles, to_nlsys

pytestmark = pytest.mark.robustness


def invoke(*args: str) -> Result:
    return CliRunner().invoke(main, list(args))


def assert_one_sentence_error(result: Result, *words: str) -> None:
    """Non-zero exit, one ``Error: ...`` line on stderr naming ``words``, no traceback."""
    assert result.exit_code != 0, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    lines = [line for line in result.stderr.strip().splitlines() if not line.startswith("Warning: ")]
    assert len(lines) == 1 and lines[-1].startswith("Error: "), result.stderr
    assert "Traceback" not in result.output
    for word in words:
        assert word in lines[-1], lines[-1]


def one_sentence(err: pytest.ExceptionInfo[BaseException], *words: str) -> str:
    text = str(err.value)
    assert "\n" not in text and text.endswith("."), text
    assert len(text) < 300, text  # a sentence, not a dump of the parameters
    for word in words:
        assert word in text, text
    return text


# ------------------------------------------------------------ D. the Python API and Gymnasium


def test_reset_with_new_params_keeps_the_steppers_linear_model(preset: SystemParams) -> None:
    def trace(stepper: Stepper) -> list[float]:
        return [stepper.step(5.0)["electrode_position_m"] for _ in range(20)]

    linear = trace(Stepper(preset, "servo", model="linear"))
    nonlinear = trace(Stepper(preset, "servo"))
    assert linear != nonlinear  # friction and the dead zone slow the nonlinear drive: the two differ
    stepper = Stepper(preset, "servo", model="linear")
    stepper.reset(preset)
    assert stepper.model == "linear" and trace(stepper) == linear


def test_a_failed_step_leaves_the_stepper_where_it_was(preset: SystemParams) -> None:
    """A step that fails at the solver restores the state, modes, memory and signals, so the
    next step (with a working solver) continues exactly as if the failed one never ran."""
    steady = Stepper(preset, "edm")
    for _ in range(5):
        steady.step(3.0)
    expected = steady.step(3.0)

    stepper = Stepper(preset, "edm")
    for _ in range(5):
        stepper.step(3.0)
    state, signals, time_s = stepper.state, stepper.signals, stepper.time_s
    good = stepper.params
    with pytest.warns(edmsim.PlausibilityWarning):
        stepper.session.retune(good.with_values({"solver.max_steps": 1}))  # too few steps for one period
    with pytest.raises(SimulationError) as err:
        stepper.step(3.0)
    one_sentence(err, "max_steps", "back at the start of that step")
    assert stepper.state == state and stepper.signals == signals and stepper.time_s == time_s
    stepper.session.retune(good)
    assert stepper.step(3.0) == expected


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda p: Stepper(p, ["edm"]), ("experiment", "'servo' or 'edm'")),  # type: ignore[arg-type]
        (lambda p: Stepper(p).step("x"), ("command_v", "wrong type")),  # type: ignore[arg-type]
        (lambda p: Stepper(p).step(None), ("command_v", "wrong type")),  # type: ignore[arg-type]
        (lambda p: Stepper(p).step(np.array([1.0, 2.0])), ("command_v", "wrong type")),  # type: ignore[arg-type]
        (lambda p: Stepper(p).reset({"motor": {}}), ("params", "wrong type")),  # type: ignore[arg-type]
        (lambda p: linearize("lee2016"), ("params", "wrong type")),  # type: ignore[call-overload]
        (lambda p: linearize(None, "edm"), ("params", "wrong type")),  # type: ignore[call-overload]
        (lambda p: OperatingPoint.of(p.to_dict()), ("params", "wrong type")),  # type: ignore[arg-type]
        (lambda p: to_nlsys("lee2016"), ("params", "wrong type")),  # type: ignore[arg-type]
        (lambda p: predict_limit_cycles(3), ("params", "wrong type")),  # type: ignore[arg-type]
        (lambda p: edmsim.compare({"a": (p,)}, "servo"), ("runs['a']", "tuple of 1")),
        (lambda p: edmsim.compare({"a": (p, "linear", 3)}, "servo"), ("runs['a']", "tuple of 3")),  # type: ignore[dict-item]
        (lambda p: edmsim.compare({1: p, "1": p}, "servo"), ("two labels", "'1'")),  # type: ignore[dict-item]
        (lambda p: EDMGapVectorEnv("2"), ("num_envs", "whole number")),  # type: ignore[arg-type]
        (lambda p: EDMGapVectorEnv(True), ("num_envs", "whole number")),
        (lambda p: EDMGapEnv(randomize=["friction.coulomb_torque_nm"]), ("randomize", "wrong type")),  # type: ignore[arg-type]
        (lambda p: EDMGapEnv(randomize={3: 0.1}), ("randomize", "3")),  # type: ignore[dict-item]
        (lambda p: EDMGapEnv("lee2016"), ("params", "wrong type")),  # type: ignore[arg-type]
        (lambda p: p.with_values({"controller.kind": ["pid"]}), ("controller.kind", "['pid']", "'pid'")),
    ],
)
def test_wrong_types_in_the_python_api_are_one_sentence(preset: SystemParams, call, words: tuple[str, ...]) -> None:
    with pytest.raises(ParameterError) as err:
        call(preset)
    one_sentence(err, *words)


def test_a_controller_kind_that_is_a_list_in_a_config_is_one_sentence(tmp_path: Path) -> None:
    path = tmp_path / "kind.toml"
    path.write_text('preset = "lee2016"\n[controller]\nkind = ["pid"]\n', encoding="utf-8")
    with pytest.raises(ParameterError) as err:
        load_config(path)
    one_sentence(err, "controller.kind = ['pid']", "choose one of")
    assert_one_sentence_error(invoke("simulate", "--config", str(path), "--out", str(tmp_path / "o")),
                              "controller.kind")


def test_the_vector_env_accepts_a_numpy_integer_and_refuses_bad_actions_and_seeds() -> None:
    env = EDMGapVectorEnv(np.int64(2))
    assert env.num_envs == 2 and env.action_space.shape == (2, 1)
    with pytest.raises(ParameterError) as err:
        env.step(np.zeros((2, 1)))
    one_sentence(err, "reset()")
    env.reset(seed=np.int64(3))
    before = env._out.copy()
    for actions, words in (
        (np.array([[math.nan], [0.5]]), ("actions[0] = nan", "finite")),
        (np.array([[0.5], [math.inf]]), ("actions[1] = inf", "finite")),
        (np.zeros(3), ("3 values", "expected 2")),
        ("a", ("actions", "wrong type")),
    ):
        with pytest.raises(ParameterError) as err:
            env.step(actions)
        one_sentence(err, *words)
    assert np.array_equal(env._out, before)  # nothing advanced
    for seed in ("a", [1], [1, -2], 1.5):
        with pytest.raises(ParameterError) as err:
            env.reset(seed=seed)  # type: ignore[arg-type]
        one_sentence(err, "seed", "one per copy")


def test_the_single_env_refuses_a_nan_action_without_stepping() -> None:
    env = EDMGapEnv()
    env.reset(seed=0)
    with pytest.raises(ParameterError) as err:
        env.step(np.array([math.nan], dtype=np.float32))
    one_sentence(err, "action = nan", "finite")
    assert env.stepper.time_s == 0.0


@pytest.mark.parametrize("penalty", [math.nan, math.inf, -1.0, "1", True])
def test_a_short_circuit_penalty_that_is_not_a_finite_number_at_least_zero_is_refused(penalty: object) -> None:
    for make in (lambda: EDMGapEnv(short_circuit_penalty=penalty),  # type: ignore[arg-type]
                 lambda: EDMGapVectorEnv(2, short_circuit_penalty=penalty)):  # type: ignore[arg-type]
        with pytest.raises(ParameterError) as err:
            make()
        one_sentence(err, "short_circuit_penalty", ">= 0")


# --------------------------------------------------------------------- C. pulse and machine


@pytest.fixture
def pulse_config(tmp_path: Path, preset: SystemParams) -> Path:
    """A short pulse-process EDM run (50 ms) as a parameter file."""
    path = tmp_path / "pulse.toml"
    path.write_text(to_toml(preset.with_values({"process.model": "pulse", "experiment.edm_duration_s": 0.05})),
                    encoding="utf-8")
    return path


def test_machine_refuses_an_interval_the_window_analysis_cannot_use_before_running(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import edmsim.simulation.machining

    monkeypatch.setattr(edmsim.simulation.machining, "machine",
                        lambda *a, **k: pytest.fail("simulated before refusing"))
    out = tmp_path / "m"
    # 40 us rows: pulse.window_s = 100 us is no whole multiple of them, nor they of it
    result = invoke("machine", "--depth", "1e-6", "--output-interval", "4e-5", "--out", str(out))
    assert_one_sentence_error(result, "solver.output_interval_s = 4e-05", "pulse.window_s = 0.0001", "whole multiple")
    assert not out.exists()


def test_pulse_refuses_an_interval_the_replay_cannot_use_before_running(
    tmp_path: Path, preset: SystemParams, monkeypatch: pytest.MonkeyPatch
) -> None:
    import edmsim.cli.run

    path = tmp_path / "bad.toml"
    path.write_text(to_toml(preset.with_values({"process.model": "pulse", "solver.output_interval_s": 4e-5})),
                    encoding="utf-8")
    monkeypatch.setattr(edmsim.cli.run, "_run", lambda *a, **k: pytest.fail("simulated before refusing"))
    out = tmp_path / "p"
    result = invoke("pulse", "--config", str(path), "--seeds", "3", "--out", str(out))
    assert_one_sentence_error(result, "pulse.window_s = 0.0001", "solver.output_interval_s = 4e-05", "whole multiple")
    assert not out.exists()


def test_machine_refuses_more_than_ten_million_rows_before_allocating(preset: SystemParams) -> None:
    tracemalloc.start()
    try:
        with pytest.raises(ParameterError) as err:  # 3600 s at 50 ns: 7.2e10 rows, 26 TB
            machine(preset, 1e-6, output_interval_s=5e-8, progress=False)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    one_sentence(err, "output_interval_s = 5e-08", "max_duration_s = 3600", "7.2e+10 rows", "10 million", "0.00036 s")
    assert peak < 20 * 2**20
    result = invoke("machine", "--depth", "1e-6", "--output-interval", "5e-8", "--out", "unused")
    assert_one_sentence_error(result, "output_interval_s = 5e-08", "10 million")


def test_a_depth_beyond_a_metre_is_refused_and_an_implausible_one_warns(preset: SystemParams) -> None:
    with pytest.raises(ParameterError) as err:  # 50 m: µm meant
        machine(preset, 50.0, progress=False)
    one_sentence(err, "depth_m = 50.0", "at most 1 m", "5e-05")
    result = invoke("machine", "--depth", "50", "--out", "unused")
    assert_one_sentence_error(result, "depth_m = 50.0", "at most 1 m")
    with pytest.warns(edmsim.PlausibilityWarning, match=r"depth_m = 0\.2 m is outside the typical range"):
        run = machine(preset, 0.2, max_duration_s=2e-3, output_interval_s=1e-3, progress=False)
    assert not run.reached
    with warnings.catch_warnings():
        warnings.simplefilter("error", edmsim.PlausibilityWarning)  # a typical depth is quiet
        assert machine(preset, 1e-6, max_duration_s=2e-3, output_interval_s=1e-3, progress=False).wall_s >= 0


PEAK_MEMORY = """
import sys, tracemalloc
from edmsim import load_config, simulate
from edmsim.cli import main
from edmsim.studies.pulse_analysis import pulse_log

config, seeds, out = sys.argv[1:4]
warm = simulate(load_config(config), "edm")  # the kernel is loaded before the count starts
pulse_log(warm)
one_run = sum(v.nbytes for v in warm.signals.values())
del warm
tracemalloc.start()
main(["pulse", "--config", config, "--seeds", seeds, "--out", out], standalone_mode=False)
print(tracemalloc.get_traced_memory()[1], one_run)
"""


def test_pulse_memory_does_not_grow_with_the_number_of_seeds(tmp_path: Path, pulse_config: Path) -> None:
    """The peak of traced memory (numpy's arrays included) with 16 seeds stays within a few
    runs' worth of the peak with 2: each seed leaves only its summary. Keeping every run (and
    its pulse log), as before, grew by about 1.5 runs per seed, some 20 runs here."""
    peaks = {}
    for seeds in (2, 16):
        done = subprocess.run([sys.executable, "-c", PEAK_MEMORY, str(pulse_config), str(seeds),
                               str(tmp_path / f"out{seeds}")], capture_output=True, text=True, timeout=900,
                              env={**os.environ, "MPLBACKEND": "Agg"})
        assert done.returncode == 0, done.stderr
        peak, one_run = map(int, done.stdout.split()[-2:])
        peaks[seeds] = peak
        assert json.loads((tmp_path / f"out{seeds}" / "metrics.json").read_text())["runs"][-1]["seed"] == seeds - 1
    assert peaks[16] - peaks[2] < 3 * one_run, (peaks, one_run)


def test_the_streamed_delay_histogram_holds_its_share_of_the_law_below_the_995_quantile(preset: SystemParams) -> None:
    """Summed log by log, the histogram keeps every delay: 99.5 % of them fall in its bins
    (which end at the law's 99.5 % quantile), within 4 binomial standard errors."""
    from edmsim.studies.pulse_analysis import DelayHistogram, pulse_train

    params = preset.with_values({"process.model": "pulse"})
    histogram = DelayHistogram(params)
    logs = [pulse_train(params.with_values({"pulse.seed": seed}), 20e-6, 0.02) for seed in range(3)]
    for log in logs:
        histogram.add(log)
    drawn = sum(int(((log["law_mean_delay_s"] > 0) & (log["state"] != "open")).sum()) for log in logs)
    assert histogram.total == drawn > 2000
    inside = float((histogram.density * np.diff(histogram.edges)).sum())
    assert abs(inside - 0.995) < 4 * math.sqrt(0.995 * 0.005 / drawn), (inside, drawn)


def test_the_depth_band_bounds_and_averages_the_runs_it_is_given() -> None:
    from edmsim.studies.pulse_analysis import DepthBand

    time_s = np.linspace(0.0, 1.0, 11)
    runs = [np.sqrt(time_s) * k for k in (1.0, 3.0, 2.0)]
    band = DepthBand(time_s)
    for depth in runs:
        band.add(time_s, depth)
    assert band.runs == 3
    assert np.array_equal(band.low_m, runs[0]) and np.array_equal(band.high_m, runs[1])
    assert np.allclose(band.mean_m, np.mean(runs, axis=0), rtol=1e-15)
    with pytest.raises(ParameterError) as err:
        band.add(time_s[:-1], runs[0][:-1])
    one_sentence(err, "time grid")
