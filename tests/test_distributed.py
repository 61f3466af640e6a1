"""Sweeps on a real Dask cluster (two worker processes on loopback): the same results as
the local run to the bit, and a worker killed mid-sweep loses and duplicates nothing."""

from __future__ import annotations

import os
import signal
import textwrap
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import dask
import pandas as pd
import pytest
from _support import servo_grid_spec
from distributed import Client, LocalCluster

import edmsim.studies.sweep
from edmsim import ParameterError
from edmsim.studies.sweep import run_sweep

SPEC = servo_grid_spec(
    '"controller.kp_v_per_m" = { start = 1e5, stop = 8e5, num = 10 }\n'
    '"friction.coulomb_torque_nm" = { start = 0.0, stop = 2e-3, num = 8 }\n'
)  # 80 variants, 16 chunks
N_CHUNKS = 16


@pytest.fixture(scope="module")
def spec(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("spec") / "spec.toml"
    path.write_text(textwrap.dedent(SPEC), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def cluster() -> Iterator[LocalCluster]:
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as local_cluster:
        yield local_cluster


@pytest.fixture(scope="module")
def local_run(spec: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return run_sweep(spec, tmp_path_factory.mktemp("local") / "out", progress=False)


def test_cluster_sweep_equals_the_local_sweep_bit_for_bit(
    spec: Path, cluster: LocalCluster, local_run: Path, tmp_path: Path
) -> None:
    out = run_sweep(spec, tmp_path / "cluster", scheduler=cluster.scheduler_address, progress=False)
    assert (out / "metrics.parquet").read_bytes() == (local_run / "metrics.parquet").read_bytes()
    for k in range(N_CHUNKS):
        name = f"chunks/chunk_{k:06d}.parquet"
        assert (out / name).read_bytes() == (local_run / name).read_bytes()


def test_worker_killed_mid_sweep_loses_and_duplicates_no_variant(
    spec: Path, cluster: LocalCluster, local_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "killed"
    written: list[int] = []
    write_chunk = edmsim.studies.sweep.run._write_chunk

    def slow_write(path: Path, table: pd.DataFrame) -> None:
        """Write slowly, so that results wait on the workers when one of them is killed."""
        time.sleep(0.1)
        written.append(int(path.stem.removeprefix("chunk_")))
        write_chunk(path, table)

    monkeypatch.setattr(edmsim.studies.sweep.run, "_write_chunk", slow_write)
    killed: dict[str, object] = {}

    def kill_a_busy_worker() -> None:
        with Client(cluster.scheduler_address, set_as_default=False) as client:
            while len(written) < 2:
                time.sleep(0.005)
            held = {addr: set(keys) for addr, keys in client.has_what().items()}
            for addr, keys in client.processing().items():
                held.setdefault(addr, set()).update(keys)
            unwritten = {
                addr: [k for k in map(str, keys) if "edmsim-sweep" in k and int(k[-6:]) not in written]
                for addr, keys in held.items()
            }
            victim = max(unwritten, key=lambda addr: len(unwritten[addr]))
            pids = client.run(os.getpid, workers=[victim])
            killed.update(unwritten=unwritten[victim], chunks_done=len(written))
            os.kill(pids[victim], signal.SIGKILL)

    watcher = threading.Thread(target=kill_a_busy_worker)
    watcher.start()
    run_sweep(spec, out, scheduler=cluster.scheduler_address, progress=False)
    watcher.join(timeout=30)

    assert killed["unwritten"], "the killed worker held no chunk that was still to be written"
    assert killed["chunks_done"] < N_CHUNKS
    assert sorted(written) == list(range(N_CHUNKS))  # each chunk written once, by the client
    table = pd.read_parquet(out / "metrics.parquet")
    assert list(table["variant"]) == list(range(80))
    assert (out / "metrics.parquet").read_bytes() == (local_run / "metrics.parquet").read_bytes()


def test_unreachable_scheduler_is_one_sentence(spec: Path, tmp_path: Path) -> None:
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}), pytest.raises(
        ParameterError, match=r"scheduler = 'tcp://127.0.0.1:9': cannot connect to a Dask scheduler"
    ):
        run_sweep(spec, tmp_path / "nowhere", scheduler="tcp://127.0.0.1:9", progress=False, connect_timeout=1.0)
