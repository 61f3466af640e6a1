"""Hard to break (issue 9): outputs, temporary files, sweeps, Dask and the Python API under
bad input, kills and odd files. Each case ends in the right behaviour or in one sentence
that says what is wrong. ``pytest -m robustness`` runs these alone."""

from __future__ import annotations

import dataclasses
import fcntl
import os
import socket
import stat
import subprocess
import sys
import textwrap
import threading
import time
import tracemalloc
from pathlib import Path

import pandas as pd
import pytest
from _support import GRID_SPEC
from click.testing import CliRunner, Result

import edmsim
import edmsim.studies.sweep
from edmsim import ParameterError, lee2016
from edmsim.cli import main
from edmsim.config.toml import load_config, to_toml
from edmsim.io.files import OutputPathError, write_atomic, write_json
from edmsim.reporting.report import findings
from edmsim.simulation.batch import simulate_batch
from edmsim.studies.sweep import chunk_path, parse_sweep_spec, run_sweep

pytestmark = pytest.mark.robustness

SPEC = GRID_SPEC  # 12 variants in 3 chunks


def invoke(*args: str) -> Result:
    return CliRunner().invoke(main, list(args))


def assert_one_sentence_error(result: Result, *words: str) -> None:
    """Non-zero exit, one ``Error: ...`` line on stderr naming ``words``, no traceback
    (plausibility warnings, one line each, may come before it)."""
    assert result.exit_code != 0, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    lines = [line for line in result.stderr.strip().splitlines() if not line.startswith("Warning: ")]
    assert len(lines) == 1 and lines[0].startswith("Error: "), result.stderr
    assert "Traceback" not in result.output
    for word in words:
        assert word in lines[0], lines[0]


def one_sentence(err: pytest.ExceptionInfo[BaseException], *words: str) -> str:
    text = str(err.value)
    assert "\n" not in text and text.endswith("."), text
    for word in words:
        assert word in text, text
    return text


def dead_pid() -> int:
    """The id of a process that has ended (and been reaped)."""
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def write_spec(folder: Path, text: str = SPEC) -> Path:
    path = folder / "spec.toml"
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, bytes]:
    """A finished sweep folder and the bytes of its metrics.parquet."""
    out = tmp_path_factory.mktemp("finished") / "out"
    run_sweep(write_spec(out.parent), out, progress=False)
    return out, (out / "metrics.parquet").read_bytes()


def copy_sweep(source: Path, target: Path) -> Path:
    """A copy of a sweep folder (chunks, manifest and spec), without the final outputs."""
    (target / "chunks").mkdir(parents=True)
    for name in ("manifest.json", "spec.toml"):
        (target / name).write_bytes((source / name).read_bytes())
    for chunk in (source / "chunks").iterdir():
        (target / "chunks" / chunk.name).write_bytes(chunk.read_bytes())
    return target


# --------------------------------------------------------------------------- 1. outputs


def test_params_out_to_a_device_refuses_and_leaves_the_device_alone(tmp_path: Path) -> None:
    # a device node of our own (like /dev/full), so that a regression cannot harm the real one
    device = tmp_path / "full"
    try:
        os.mknod(device, stat.S_IFCHR | 0o666, os.makedev(1, 7))
    except (PermissionError, OSError):
        pytest.skip("creating a device node needs privileges here")
    result = invoke("params", "--out", str(device))
    assert_one_sentence_error(result, str(device), "a device", "regular file")
    assert stat.S_ISCHR(os.stat(device).st_mode)
    assert [p.name for p in tmp_path.iterdir()] == ["full"]


def test_params_out_to_a_fifo_refuses_and_leaves_it_alone(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    result = invoke("params", "--out", str(fifo))
    assert_one_sentence_error(result, str(fifo), "a FIFO", "regular file")
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


@pytest.mark.parametrize("kind", ["fifo", "folder"])
def test_write_atomic_refuses_a_path_that_is_not_a_regular_file(tmp_path: Path, kind: str) -> None:
    path = tmp_path / "out.json"
    os.mkfifo(path) if kind == "fifo" else path.mkdir()
    with pytest.raises(OutputPathError) as err:
        write_json(path, {"a": 1})
    assert "regular file" in err.value.strerror and err.value.filename == str(path)
    mode = os.stat(path).st_mode
    assert stat.S_ISFIFO(mode) if kind == "fifo" else stat.S_ISDIR(mode)
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]  # no temporary file left


def test_write_atomic_writes_through_a_symlink(tmp_path: Path) -> None:
    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "metrics.json"
    target.write_text("old", encoding="utf-8")
    link = tmp_path / "metrics.json"
    link.symlink_to(target)
    write_json(link, {"a": 1})
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_text(encoding="utf-8").strip().startswith("{")
    dangling = tmp_path / "new.json"
    dangling.symlink_to(tmp_path / "real" / "new.json")
    write_json(dangling, {"b": 2})
    assert dangling.is_symlink() and (tmp_path / "real" / "new.json").is_file()


# ----------------------------------------------------------------------- 2. temp files


def test_stale_temp_files_of_a_killed_run_are_removed_and_nothing_else(tmp_path: Path) -> None:
    out = tmp_path / "run"
    (out / "traces").mkdir(parents=True)
    gone = dead_pid()
    stale = [
        out / "traces" / f".open-loop_linear.csv.edmsim-{gone}-abcd1234.tmp",
        out / f".metrics.json.edmsim-{gone}-zz_99xyz.tmp",
    ]
    kept = [
        out / ".notes.tmp",  # the user's own
        out / "traces" / ".x.csv.tmp",
        out / f".metrics.json.edmsim-{os.getpid()}-running1.tmp",  # a process still running
    ]
    for path in stale + kept:
        path.write_text("partial", encoding="utf-8")
    result = invoke("simulate", "--preset", "lee2016", "--experiment", "open-loop", "--model", "linear",
                    "--out", str(out), "--no-trace")
    assert result.exit_code == 0, result.output
    assert not any(p.exists() for p in stale)
    assert all(p.exists() for p in kept)


KILLED_MID_WRITE = """
import os, signal, sys
from pathlib import Path
from edmsim.simulation.result import write_atomic

def write(tmp):
    tmp.write_text("half a trace", encoding="utf-8")
    os.kill(os.getpid(), signal.SIGKILL)  # killed mid-write, as a user's kill -9

write_atomic(Path(sys.argv[1]), write)
"""


def test_a_run_killed_mid_write_leaves_a_temp_file_the_next_run_removes(tmp_path: Path) -> None:
    out = tmp_path / "results"
    trace = out / "traces" / "open-loop_linear.csv"
    killed = subprocess.run([sys.executable, "-c", KILLED_MID_WRITE, str(trace)], timeout=120)
    assert killed.returncode == -9
    left = list((out / "traces").glob(".*.tmp"))
    assert len(left) == 1 and not trace.exists()
    result = invoke("simulate", "--experiment", "open-loop", "--model", "linear", "--out", str(out))
    assert result.exit_code == 0, result.output
    assert not list(out.rglob("*.tmp")) and trace.is_file()


def test_params_out_removes_its_own_stale_temp_file(tmp_path: Path) -> None:
    out = tmp_path / "my.toml"
    stale = tmp_path / f".my.toml.edmsim-{dead_pid()}-abcdefgh.tmp"
    other = tmp_path / f".other.toml.edmsim-{dead_pid()}-abcdefgh.tmp"  # another file's: left alone here
    stale.write_text("partial", encoding="utf-8")
    other.write_text("partial", encoding="utf-8")
    result = invoke("params", "--out", str(out))
    assert result.exit_code == 0, result.output
    assert not stale.exists() and other.exists() and out.is_file()


def test_a_sweep_keeps_the_users_own_tmp_files(tmp_path: Path) -> None:
    out = tmp_path / "out"
    (out / "chunks").mkdir(parents=True)
    mine = [out / ".mine.tmp", out / "chunks" / ".notes.tmp"]
    gone = dead_pid()
    stale = [
        out / f".metrics.parquet.edmsim-{gone}-abcdefgh.tmp",
        out / "chunks" / f".chunk_000001.parquet.edmsim-{gone}-abcdefgh.tmp",
    ]
    for path in mine + stale:
        path.write_text("mine", encoding="utf-8")
    run_sweep(write_spec(tmp_path), out, progress=False)
    assert all(p.read_text(encoding="utf-8") == "mine" for p in mine)
    assert not any(p.exists() for p in stale)


def test_write_atomic_names_its_temp_file_with_its_own_pattern(tmp_path: Path) -> None:
    seen = []
    write_atomic(tmp_path / "a.txt", lambda tmp: (seen.append(tmp.name), tmp.write_text("x")))
    assert seen[0].startswith(f".a.txt.edmsim-{os.getpid()}-") and seen[0].endswith(".tmp")


# ------------------------------------------------------------------------------ 3. lock


def test_a_second_sweep_into_the_same_folder_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    with open(out / ".edmsim-sweep.lock", "w") as held:  # what a running sweep holds
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(ParameterError) as err:
            run_sweep(write_spec(tmp_path), out, progress=False)
        one_sentence(err, "in use by another sweep")
        assert not (out / "manifest.json").exists()
    run_sweep(write_spec(tmp_path), out, progress=False)  # free again
    assert (out / "metrics.parquet").exists()


# ---------------------------------------------------------------------------- 4. resume


@pytest.mark.parametrize("damage", ["truncated", "empty", "other_rows", "not_parquet"])
def test_a_bad_chunk_file_is_named_and_recomputed(
    finished_sweep: tuple[Path, bytes], tmp_path: Path, capfd: pytest.CaptureFixture[str], damage: str
) -> None:
    source, table = finished_sweep
    out = copy_sweep(source, tmp_path / "out")
    bad = chunk_path(out, 1)
    if damage == "truncated":
        bad.write_bytes(bad.read_bytes()[:100])
    elif damage == "empty":
        bad.write_bytes(b"")
    elif damage == "other_rows":
        bad.write_bytes(chunk_path(out, 0).read_bytes())
    else:
        bad.write_text("not parquet at all", encoding="utf-8")
    capfd.readouterr()
    run_sweep(out / "spec.toml", out, progress=False)
    err = capfd.readouterr().err
    assert "chunk_000001.parquet" in err and "recomputed" in err
    assert (out / "metrics.parquet").read_bytes() == table


def test_stray_files_in_a_sweep_folder_are_ignored(finished_sweep: tuple[Path, bytes], tmp_path: Path) -> None:
    source, table = finished_sweep
    out = copy_sweep(source, tmp_path / "out")
    for name in ("chunk_-1.parquet", "chunk_000000 (copy).parquet", "chunk_1.parquet", "chunk_000099.parquet"):
        (out / "chunks" / name).write_bytes(chunk_path(out, 0).read_bytes())
    (out / "chunks" / "chunk_000007.parquet").mkdir()
    run_sweep(out / "spec.toml", out, progress=False)
    assert (out / "metrics.parquet").read_bytes() == table


@pytest.mark.parametrize("manifest", ['{"spec_hash": null}', '{"spec_hash": 3}', "[1, 2]", '{"spec_hash": "abc"}', "{"])
def test_a_broken_manifest_is_one_sentence(tmp_path: Path, manifest: str) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "manifest.json").write_text(manifest, encoding="utf-8")
    with pytest.raises(ParameterError) as err:
        run_sweep(write_spec(tmp_path), out, progress=False)
    one_sentence(err, "manifest.json", "not a sweep manifest")


# ------------------------------------------------------------------ 5. plot metric


@pytest.mark.parametrize("method", ["grid", "random"])
def test_a_plot_metric_without_finite_values_skips_the_figure(
    tmp_path: Path, capfd: pytest.CaptureFixture[str], method: str
) -> None:
    # 1 ms is far too short to reach the target: time_to_reference_s is never finite
    if method == "grid":
        parameters = """
        "controller.kp_v_per_m" = { values = [1e5, 2e5] }
        "friction.coulomb_torque_nm" = { values = [0.0, 1e-3] }"""
        head = 'method = "grid"'
    else:
        parameters = '"controller.kp_v_per_m" = { low = 1e5, high = 2e5 }'
        head = 'method = "random"\nsamples = 4\nseed = 1'
    spec = write_spec(tmp_path, f"""
[sweep]
experiment = "servo"
{head}
chunk_size = 2
plot_metric = "time_to_reference_s"
[base]
"solver.output_interval_s" = 1e-4
"experiment.servo_duration_s" = 1e-3
[parameters]
{textwrap.dedent(parameters)}
""")
    out = tmp_path / "out"
    for _ in range(2):  # and again on a rerun
        capfd.readouterr()
        result = invoke("sweep", str(spec), "--out", str(out), "--no-progress")
        assert result.exit_code == 0, result.output
        assert "No figure" in capfd.readouterr().err + result.stderr
        assert (out / "metrics.parquet").exists() and (out / "metrics.nc").exists()
        assert not list(out.glob("*.png"))
        assert "and heatmap" not in result.stdout and "and distribution" not in result.stdout


# ------------------------------------------------------------------ 6. huge sweeps


@pytest.mark.parametrize(
    ("sweep", "parameters", "words"),
    [
        (
            'method = "grid"',
            '"controller.kp_v_per_m" = { start = 1e5, stop = 2e5, num = 1_000_000_000_000 }',
            "variants",
        ),
        (
            'method = "grid"',
            '"controller.kp_v_per_m" = { start = 1e5, stop = 2e5, num = 2_000_000 }\n'
            '"friction.coulomb_torque_nm" = { start = 0.0, stop = 1e-3, num = 2_000_000 }',
            "variants",
        ),
        (
            'method = "lhs"\nsamples = 1_000_000_000\nseed = 1',
            '"controller.kp_v_per_m" = { low = 1e5, high = 2e5 }',
            "lhs",
        ),
        (
            'method = "random"\nsamples = 1_000_000_000\nseed = 1\nchunk_size = 1_000_000_000',
            '"controller.kp_v_per_m" = { low = 1e5, high = 2e5 }',
            "chunk_size",
        ),
    ],
)
def test_a_huge_sweep_is_refused_before_anything_is_allocated(sweep: str, parameters: str, words: str) -> None:
    import tomllib

    doc = tomllib.loads(f"[sweep]\n{sweep}\n[parameters]\n{parameters}\n")
    tracemalloc.start()
    try:
        with pytest.raises(ParameterError) as err:
            parse_sweep_spec(doc)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    one_sentence(err, words, "not allowed")
    assert peak < 20 * 2**20


# -------------------------------------------------------------------- 7. config files


def test_config_from_a_device_is_one_sentence() -> None:
    result = invoke("simulate", "--config", "/dev/zero", "--out", "unused")
    assert_one_sentence_error(result, "/dev/zero", "not a regular file")


def test_config_from_a_fifo_is_refused_without_waiting(tmp_path: Path) -> None:
    fifo = tmp_path / "params.toml"
    os.mkfifo(fifo)
    outcome: list[BaseException | None] = []

    def load() -> None:
        try:
            load_config(fifo)
            outcome.append(None)
        except BaseException as err:  # recorded for the assertion
            outcome.append(err)

    worker = threading.Thread(target=load, daemon=True)
    worker.start()
    worker.join(10)
    if worker.is_alive():  # unblock the reader so the test ends, then fail
        fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
        os.close(fd)
        worker.join(10)
        pytest.fail("reading a FIFO as a config file blocked")
    assert isinstance(outcome[0], ParameterError) and "FIFO" in str(outcome[0])


def test_config_with_a_utf8_bom_is_read(tmp_path: Path) -> None:
    path = tmp_path / "bom.toml"
    params = lee2016().with_values({"controller.kp_v_per_m": 3.5e5})
    path.write_bytes(b"\xef\xbb\xbf" + to_toml(params, preset="lee2016").encode("utf-8"))
    assert load_config(path) == params


# ------------------------------------------------------------------------ 8. the API


def test_simulate_checks_the_solver_block(preset: edmsim.SystemParams) -> None:
    duration = preset.experiment.servo_duration_s
    with pytest.raises(ParameterError) as err:  # 0.3 s rows on a 0.5 s run
        edmsim.simulate(preset, "servo", solver=preset.solver.replace(output_interval_s=0.6 * duration))
    one_sentence(err, "output_interval_s", "whole multiple")
    with pytest.raises(ParameterError) as err:  # 5e9 rows
        edmsim.simulate(preset, "servo", solver=preset.solver.replace(output_interval_s=1e-10))
    one_sentence(err, "10 million rows")
    with pytest.raises(ParameterError) as err:
        edmsim.simulate(preset, "servo", solver={"rtol": 1e-6})  # type: ignore[arg-type]
    one_sentence(err, "solver", "SolverParams")


@pytest.mark.parametrize(
    "call",
    [
        lambda p: edmsim.simulate("lee2016"),  # type: ignore[arg-type]
        lambda p: edmsim.simulate(p, ["servo"]),  # type: ignore[arg-type]
        lambda p: p.with_values({1: 2.0}),  # type: ignore[dict-item]
        lambda p: p.with_values([("controller.kp_v_per_m", 2.0)]),  # type: ignore[arg-type]
        lambda p: simulate_batch([p.to_dict()]),  # type: ignore[list-item]
        lambda p: simulate_batch(p),  # type: ignore[arg-type]
        lambda p: simulate_batch([p], ["servo"]),  # type: ignore[arg-type]
    ],
)
def test_wrong_argument_types_are_one_sentence(preset: edmsim.SystemParams, call) -> None:
    with pytest.raises(ParameterError) as err:
        call(preset)
    one_sentence(err, "wrong type")


# ------------------------------------------------------------ 9. non-finite results


def test_a_reference_gap_that_is_not_finite_is_refused(preset: edmsim.SystemParams) -> None:
    for coefficient in (1e-300, 1e300):  # the gap overflows to inf, or underflows to 0
        with pytest.raises(ParameterError) as err:
            preset.with_values({"process.breakdown_coefficient": coefficient, "process.breakdown_exponent": 0.01})
        one_sentence(err, "process.breakdown_coefficient", "reference gap", "finite")


def test_a_non_finite_metric_is_never_a_success(preset: edmsim.SystemParams) -> None:
    fast = preset.with_values({"solver.output_interval_s": 1e-4, "experiment.edm_duration_s": 0.02})
    process = dataclasses.replace(fast.process)  # a reference gap of inf, past every check, as a bug might
    object.__setattr__(process, "breakdown_coefficient", 1e-300)
    object.__setattr__(process, "breakdown_exponent", 0.01)
    broken = dataclasses.replace(fast)
    object.__setattr__(broken, "process", process)
    table = simulate_batch([fast, broken], "edm")
    assert table["status"][0] == "success"
    assert table["status"][1].startswith("non-finite result:") and "inf" in table["status"][1]


# --------------------------------------------------------------------------- 10. Dask


def test_a_malformed_scheduler_address_fails_at_once(tmp_path: Path) -> None:
    start = time.monotonic()
    for address in ("tcp://127.0.0.1:notaport", "tcp://127.0.0.1", "tcp://127.0.0.1:0"):
        with pytest.raises(ParameterError) as err:
            run_sweep(write_spec(tmp_path), tmp_path / "out", scheduler=address, progress=False)
        one_sentence(err, repr(address), "not a Dask scheduler address")
    assert time.monotonic() - start < 10
    assert not (tmp_path / "out").exists()


def test_a_listener_that_is_not_dask_is_bounded_by_the_connect_timeout(tmp_path: Path) -> None:
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(8)
        address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
        start = time.monotonic()
        with pytest.raises(ParameterError) as err:
            run_sweep(write_spec(tmp_path), tmp_path / "out", scheduler=address, progress=False, connect_timeout=1.0)
        elapsed = time.monotonic() - start
    one_sentence(err, address, "cannot connect", "1 s")
    assert elapsed < 15


def test_a_scheduler_without_workers_is_one_sentence(tmp_path: Path) -> None:
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=0, processes=False, protocol="tcp", host="127.0.0.1", dashboard_address=None
    ) as cluster:
        start = time.monotonic()
        with pytest.raises(ParameterError) as err:
            run_sweep(
                write_spec(tmp_path), tmp_path / "out", scheduler=cluster.scheduler_address,
                progress=False, connect_timeout=1.0,
            )
        elapsed = time.monotonic() - start
    one_sentence(err, "has no workers", "dask worker")
    assert elapsed < 15


def test_a_complete_sweep_does_not_contact_the_scheduler(
    finished_sweep: tuple[Path, bytes], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    source, table = finished_sweep
    out = copy_sweep(source, tmp_path / "out")
    monkeypatch.setattr(edmsim.studies.sweep.run, "_run_on_cluster",
                        lambda *a, **k: pytest.fail("contacted the scheduler"))
    run_sweep(out / "spec.toml", out, scheduler="tcp://127.0.0.1:9", progress=False)
    assert (out / "metrics.parquet").read_bytes() == table


def test_connect_timeout_option_reaches_the_sweep_and_is_checked(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen = {}
    monkeypatch.setattr(edmsim.studies.sweep, "run_sweep", lambda spec, out, **kw: seen.update(kw) or out)
    spec = write_spec(tmp_path)
    result = invoke("sweep", str(spec), "--out", str(tmp_path / "x"), "--scheduler", "tcp://127.0.0.1:9",
                    "--connect-timeout", "2.5")
    assert result.exit_code == 0, result.output
    assert seen["connect_timeout"] == 2.5 and seen["scheduler"] == "tcp://127.0.0.1:9"
    result = invoke("sweep", str(spec), "--out", str(tmp_path / "x"), "--connect-timeout", "-1")
    assert_one_sentence_error(result, "--connect-timeout")
    assert result.exit_code == 2
    with pytest.raises(ParameterError) as err:
        run_sweep(spec, tmp_path / "y", connect_timeout=0)
    one_sentence(err, "connect_timeout")


# ------------------------------------------------------------------------- 11. report


def test_a_run_that_does_not_move_gets_no_verdict() -> None:
    params = lee2016().with_values(
        {"dead_zone.half_width_v": 1e3, "solver.output_interval_s": 1e-4, "experiment.servo_duration_s": 0.1,
         "experiment.edm_duration_s": 0.1}
    )
    results = {e: {m: edmsim.simulate(params, e, m) for m in ("linear", "nonlinear")} for e in edmsim.EXPERIMENTS}
    assert results["open-loop"]["nonlinear"].metrics["peak_velocity_rad_s"] == 0.0
    found = findings(results)
    assert len(found) == 9 and all(f.verdict == "not judged" for f in found), [f.verdict for f in found]
    peak = next(f for f in found if "lower maximum speed" in f.claim)
    assert peak.verdict == "not judged" and "did not move" in peak.evidence


# --------------------------------------------------------------------- 12. trace options


def test_simulate_trace_options(tmp_path: Path) -> None:
    common = ["simulate", "--preset", "lee2016", "--experiment", "servo", "--model", "linear"]
    result = invoke(*common, "--out", str(tmp_path / "p"), "--output-interval", "1e-3", "--trace-format", "parquet")
    assert result.exit_code == 0, result.output
    frame = pd.read_parquet(tmp_path / "p" / "traces" / "servo_linear.parquet")
    assert len(frame) == round(lee2016().experiment.servo_duration_s / 1e-3) + 1
    assert frame["time_s"].diff().dropna().round(12).eq(1e-3).all()
    assert not (tmp_path / "p" / "traces" / "servo_linear.csv").exists()

    result = invoke(*common, "--out", str(tmp_path / "n"), "--no-trace")
    assert result.exit_code == 0, result.output
    assert not (tmp_path / "n" / "traces").exists() and (tmp_path / "n" / "metrics.json").exists()

    result = invoke(*common, "--out", str(tmp_path / "bad"), "--output-interval", "0.3")
    assert_one_sentence_error(result, "--output-interval", "whole multiple")
    assert result.exit_code == 2
