"""Running a sweep: chunk by chunk, locally or one Dask task per chunk, resumable; the
chunk files, the manifest, the gathered table and dataset, and the figure."""

from __future__ import annotations

import json
import math
import os
import re
import sys
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from edmsim.config.blocks import SystemParams
from edmsim.errors import ParameterError, SimulationError
from edmsim.io.files import remove_stale_temp_files, write_atomic, write_json
from edmsim.io.provenance import check_folder
from edmsim.simulation.batch import STATS_COLUMNS, simulate_batch
from edmsim.solver.metrics import FLAG_METRICS
from edmsim.studies.cluster import check_address, connect_scheduler
from edmsim.studies.sweep.spec import _FORMAT, SEED_PATH, SweepSpec, _read_spec

__all__ = ["chunk_path", "figure_path", "run_chunk", "run_sweep", "seed_confidence"]

_ROW_GROUP_ROWS = 1 << 16
"""``metrics.parquet`` gathers chunks into row groups of at least this many rows."""


def run_chunk(spec: SweepSpec, index: int) -> pd.DataFrame:
    """Run chunk ``index`` of ``spec``: one row per variant with ``variant`` (the global
    index), the swept parameter values, every metric, the solver statistics and
    ``status``. A variant whose combination of values is not allowed is not run: its
    metrics are missing and its status reads ``invalid parameters: <why>``."""
    rows = spec.chunk_range(index)
    values = spec.chunk_values(index)
    variants: list[SystemParams] = []
    valid: list[int] = []
    status: list[str] = []
    for i in range(len(rows)):
        try:
            variants.append(spec.base.with_values({path: float(v[i]) for path, v in values.items()}))
            valid.append(i)
            status.append("")
        except ParameterError as err:
            status.append(f"invalid parameters: {err}")
    batch = simulate_batch(variants, spec.experiment, spec.model) if variants else None
    table = pd.DataFrame({"variant": np.arange(rows.start, rows.stop, dtype=np.int64), **values})
    valid_rows = np.array(valid, dtype=np.int64)
    for name in spec.metric_columns:
        column: np.ndarray | pd.arrays.BooleanArray
        if name in FLAG_METRICS:
            column = pd.array([pd.NA] * len(rows), dtype="boolean")
        else:
            column = np.full(len(rows), np.nan)
        if batch is not None:
            column[valid_rows] = batch[name].to_numpy()
        table[name] = column
    for name in STATS_COLUMNS:
        counts = np.zeros(len(rows), dtype=np.int64)
        if batch is not None:
            counts[valid_rows] = batch[name].to_numpy()
        table[name] = counts
    if batch is not None:
        for i, message in zip(valid, batch["status"], strict=True):
            status[i] = message
    table["status"] = pd.array(status, dtype="str")
    return table


def chunk_path(out_dir: str | Path, index: int) -> Path:
    """Where chunk ``index`` of a sweep in ``out_dir`` is stored."""
    return Path(out_dir) / "chunks" / f"chunk_{index:06d}.parquet"


def _write_chunk(path: Path, table: pd.DataFrame) -> None:
    """Write one chunk's table atomically (temporary file, then rename)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrow = pa.Table.from_pandas(table, preserve_index=False)
    write_atomic(path, lambda tmp: pq.write_table(arrow, tmp))


def _run_local(spec: SweepSpec, todo: Sequence[int]) -> Iterator[tuple[int, pd.DataFrame]]:
    for index in todo:
        yield index, run_chunk(spec, index)


def _run_on_cluster(
    spec: SweepSpec, todo: Sequence[int], scheduler: str, connect_timeout: float = 10.0
) -> Iterator[tuple[int, pd.DataFrame]]:
    """One Dask task per chunk; results come back here as they finish. A task lost with
    its worker is run again by the scheduler, and only its first result arrives.
    Connecting (including the handshake) and waiting for a first worker each take at most
    ``connect_timeout`` seconds, and happen at once, before the first result is asked for."""
    from distributed import KilledWorker, as_completed

    client = connect_scheduler(scheduler, connect_timeout)

    def results() -> Iterator[tuple[int, pd.DataFrame]]:
        try:
            futures = {
                client.submit(run_chunk, spec, index, key=f"edmsim-sweep-{spec.digest[:16]}-{index:06d}"): index
                for index in todo
            }
            for future in as_completed(futures, loop=client.loop):
                index = futures.pop(future)
                try:
                    table = future.result()
                except KilledWorker as err:
                    raise SimulationError(
                        f"chunk {index} was lost with every worker that ran it ({err}); the finished chunks are "
                        "kept: fix the workers (memory, edmsim installed) and run the sweep again to resume."
                    ) from None
                yield index, table
                future.release()
        finally:
            client.close(timeout=connect_timeout)

    return results()


def _manifest(spec: SweepSpec, finished: Iterable[int], complete: bool) -> dict[str, Any]:
    return {
        "format": _FORMAT,
        "spec_hash": spec.digest,
        "experiment": spec.experiment,
        "model": spec.model,
        "method": spec.method,
        "parameters": list(spec.names),
        "n_variants": spec.n_variants,
        "chunk_size": spec.chunk_size,
        "n_chunks": spec.n_chunks,
        "complete": complete,
        "finished_chunks": sorted(finished),
        "base_parameters": spec.base.to_dict(),
    }


_CHUNK_NAME = re.compile(r"^chunk_(\d{6,})\.parquet$")
_LOCK_NAME = ".edmsim-sweep.lock"


def _say(message: str) -> None:
    """One line for the user on stderr (what a sweep did besides its work)."""
    print(message, file=sys.stderr, flush=True)


@contextmanager
def _locked(out: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``out`` (``fcntl.flock`` on ``out/.edmsim-sweep.lock``) for a
    run; a second sweep into the same folder is refused at once."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock
        yield
        return
    path = out / _LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as err:
        raise ParameterError(f"{out}: cannot create the sweep's lock file {path.name} ({err.strerror}).") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise ParameterError(
                f"{out} is in use by another sweep that is still running (it holds {path}): "
                "wait for it to finish, or use another output directory."
            ) from None
        yield
    finally:
        os.close(fd)


def _chunk_files(chunks: Path) -> dict[int, Path]:
    """The chunk files in ``chunks`` by index; any other name (a copy, ``chunk_-1.parquet``)
    is not a chunk and is ignored."""
    found: dict[int, Path] = {}
    try:
        entries = list(chunks.iterdir())
    except OSError:
        return found
    for entry in entries:
        match = _CHUNK_NAME.match(entry.name)
        if match is not None and entry.name == chunk_path(chunks.parent, int(match.group(1))).name:
            found[int(match.group(1))] = entry
    return found


def _chunk_problem(path: Path, spec: SweepSpec, index: int) -> str | None:
    """Why the chunk file ``path`` is not chunk ``index`` of ``spec`` (None if it is): it
    must be a readable Parquet file with the sweep's columns and exactly the rows of the
    chunk's variants, in order."""
    import pyarrow.parquet as pq

    columns = ["variant", *spec.names, *spec.metric_columns, *STATS_COLUMNS, "status"]
    try:
        if not path.is_file():
            return "it is not a regular file"
        source = pq.ParquetFile(path)
        names = source.schema_arrow.names
        if names != columns:
            return "its columns are not those of this sweep"
        variants = source.read(columns=["variant"]).column(0).to_numpy(zero_copy_only=False)
    except Exception as err:  # pyarrow raises many kinds for a damaged file
        return f"it cannot be read ({type(err).__name__}: {str(err).splitlines()[0] if str(err) else 'damaged'})"
    rows = spec.chunk_range(index)
    if len(variants) != len(rows):
        return f"it has {len(variants)} rows, chunk {index} has {len(rows)}"
    if not np.array_equal(variants, np.arange(rows.start, rows.stop)):
        return f"its variants are not {rows.start} to {rows.stop - 1}"
    return None


def _prepare_output(out: Path, spec: SweepSpec, spec_text: str) -> set[int]:
    """Check that ``out`` is new or holds this sweep, remove edmsim's own temporary files
    left by a killed run, copy the spec, and return the chunks already done. A chunk file
    that is damaged or holds other rows is named and recomputed (replaced when it is done)."""
    manifest_path, chunks = out / "manifest.json", out / "chunks"
    if manifest_path.exists() or manifest_path.is_symlink():
        try:
            old_hash = json.loads(manifest_path.read_text(encoding="utf-8"))["spec_hash"]
        except (OSError, ValueError, KeyError, TypeError):
            old_hash = None
        if not isinstance(old_hash, str) or re.fullmatch(r"[0-9a-f]{64}", old_hash) is None:
            raise ParameterError(
                f"{manifest_path} is not a sweep manifest (it has no valid spec_hash): "
                "use another output directory, or delete it to start over."
            )
        if old_hash != spec.digest:
            raise ParameterError(
                f"{out} holds a different sweep (spec hash {old_hash[:12]}, this spec {spec.digest[:12]}): "
                "use another output directory, or delete it to start over."
            )
    files = _chunk_files(chunks)
    if files and not manifest_path.exists():
        raise ParameterError(f"{out} has chunk files but no manifest.json: use another output directory.")
    for folder in (out, chunks):  # only edmsim's own temporary files, of processes that are gone
        remove_stale_temp_files(folder)
    done = set()
    for index, path in sorted(files.items()):
        if index >= spec.n_chunks:
            continue
        problem = _chunk_problem(path, spec, index)
        if problem is None:
            done.add(index)
        else:
            _say(f"{path} is not a good chunk {index} ({problem}): it will be recomputed.")
    write_atomic(out / "spec.toml", lambda tmp: tmp.write_text(spec_text, encoding="utf-8"))
    return done


def _write_table(out: Path, spec: SweepSpec) -> Path:
    """Concatenate the chunk files into ``metrics.parquet``, a few chunks in memory at a time."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = out / "metrics.parquet"

    def write(tmp: Path) -> None:
        with pq.ParquetWriter(tmp, pq.read_schema(chunk_path(out, 0))) as writer:
            pending: list[pa.Table] = []
            for index in range(spec.n_chunks):
                pending.append(pq.read_table(chunk_path(out, index)))
                if sum(t.num_rows for t in pending) >= _ROW_GROUP_ROWS or index == spec.n_chunks - 1:
                    writer.write_table(pa.concat_tables(pending))
                    pending = []

    write_atomic(path, write)
    return path


def _write_dataset(out: Path, spec: SweepSpec) -> Path:
    """``metrics.nc`` from ``metrics.parquet``, one column in memory at a time. A grid has
    one dimension per swept parameter; random and lhs have ``variant``. The flags (``limit_cycle``,
    ``drifting``) are stored as int8 (1 true, 0 false) with -1 as fill value for runs without a value."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    import xarray as xr

    source = pq.ParquetFile(out / "metrics.parquet")

    def column(name: str) -> np.ndarray:
        values = source.read(columns=[name]).column(0)
        if name in FLAG_METRICS:
            return values.cast(pa.int8()).fill_null(pa.scalar(-1, pa.int8())).to_numpy()
        return values.to_numpy(zero_copy_only=False)

    if spec.method == "grid":
        dims: tuple[str, ...] = spec.names
        coords: dict[str, Any] = {p.path: np.asarray(p.values) for p in spec.parameters}  # type: ignore[union-attr]  # GridAxis
    else:
        dims = ("variant",)
        coords = {"variant": column("variant"), **{name: ("variant", column(name)) for name in spec.names}}
    attrs: dict[str, Any] = {
        "experiment": spec.experiment,
        "model": spec.model,
        "method": spec.method,
        "spec_hash": spec.digest,
    }
    if spec.seed is not None:
        attrs["seed"] = spec.seed
    names = [*spec.metric_columns, *STATS_COLUMNS, "status"]
    path = out / "metrics.nc"

    def write(tmp: Path) -> None:
        xr.Dataset(coords=coords, attrs=attrs).to_netcdf(tmp, engine="h5netcdf")
        for name in names:
            data = xr.DataArray(column(name).reshape(spec.shape), dims=dims)
            encoding = {}
            if name in FLAG_METRICS:
                data.attrs = {"flag_values": [0, 1], "flag_meanings": f"no_{name} {name}"}
                encoding = {name: {"_FillValue": np.int8(-1)}}
            xr.Dataset({name: data}).to_netcdf(tmp, mode="a", engine="h5netcdf", encoding=encoding)

    write_atomic(path, write)
    return path


def _write_figure(out: Path, spec: SweepSpec) -> Path | None:
    """``heatmap_<metric>.png`` for a two-parameter grid, ``distribution_<metric>.png``
    for random and lhs; other grids get no figure."""
    import pyarrow.parquet as pq

    from edmsim.parameters.units import display
    from edmsim.reporting.plotting import save_figure
    from edmsim.reporting.sweep_plots import plot_sweep_distribution, plot_sweep_heatmap

    metric = spec.plot_metric
    if spec.method == "grid" and len(spec.parameters) != 2:
        return None
    values = pq.read_table(out / "metrics.parquet", columns=[metric]).column(0).to_numpy(zero_copy_only=False)
    if not np.isfinite(np.asarray(values, dtype=float)).any():
        _say(
            f"No figure: sweep.plot_metric = {metric!r} has no finite value in any variant "
            "(see the status column of metrics.parquet); the table and the dataset are written."
        )
        return None
    if spec.method == "grid":
        ax = plot_sweep_heatmap(out, metric, x=spec.names[0], y=spec.names[1])
        return save_figure(ax, out / f"heatmap_{metric}.png")
    ax = plot_sweep_distribution(out, metric)
    method = "Monte Carlo" if spec.method == "random" else "Latin hypercube"
    swept = ", ".join(display(name).label for name in spec.names)
    ax.set_title(f"{method}, {spec.n_variants} variants of {swept}\n{spec.experiment} experiment, {spec.model} model")
    return save_figure(ax, out / f"distribution_{metric}.png")


def figure_path(out_dir: str | Path) -> Path | None:
    """The figure a finished sweep in ``out_dir`` drew (None: none, or not finished)."""
    try:
        name = json.loads((Path(out_dir) / "manifest.json").read_text(encoding="utf-8")).get("figure")
    except (OSError, ValueError, AttributeError):
        return None
    return Path(out_dir) / name if isinstance(name, str) and "/" not in name else None


def seed_confidence(table: pd.DataFrame, spec: SweepSpec, confidence: float = 0.95) -> pd.DataFrame:
    """Monte Carlo over ``pulse.seed``: for each combination of the other swept parameters
    and each metric, the mean over the seeds that succeeded, their number and the Student-t
    confidence interval (``ci_low``, ``ci_high``)."""
    from edmsim.studies.pulse_analysis import confidence_interval

    others = [name for name in spec.names if name != SEED_PATH]
    metrics = [m for m in spec.metric_columns if m != "limit_cycle"]
    ok = table[table["status"] == "success"]
    rows = []
    for key, group in ok.groupby(others, sort=True) if others else [((), ok)]:
        for metric in metrics:
            values = group[metric].to_numpy(dtype=float)
            values = values[np.isfinite(values)]
            mean, low, high = confidence_interval(values, confidence) if values.size >= 2 else (math.nan,) * 3
            keys = key if isinstance(key, tuple) else (key,)
            rows.append({**dict(zip(others, keys, strict=True)), "metric": metric, "seeds": values.size,
                         "mean": mean, "ci_low": low, "ci_high": high})
    return pd.DataFrame(rows).set_index([*others, "metric"])


def run_sweep(
    spec_path: str | Path,
    out_dir: str | Path,
    scheduler: str | None = None,
    progress: bool = True,
    connect_timeout: float = 10.0,
) -> Path:
    """Run the sweep of the spec file ``spec_path`` into ``out_dir`` and return ``out_dir``.

    Chunks already in ``out_dir`` are kept (the manifest's spec hash must match, and each
    chunk file must hold its chunk's rows; a bad one is recomputed); the rest run here in
    one process (``scheduler=None``), or as one task per chunk on the Dask cluster at
    ``scheduler`` (e.g. ``"tcp://127.0.0.1:8786"``; workers need edmsim installed and are
    best started with one thread each, as a chunk is parallel itself). Connecting to the
    scheduler and waiting for its first worker each take at most ``connect_timeout``
    seconds; with nothing left to run, the scheduler is not contacted. Then writes
    ``metrics.parquet``, ``metrics.nc`` and the figure. ``progress`` shows a bar on stderr.
    One run at a time per ``out_dir`` (a lock file refuses a second); a folder that holds
    results of other parameters is refused (:func:`~edmsim.io.provenance.check_folder`).
    """
    from tqdm import tqdm

    spec_path, out = Path(spec_path), Path(out_dir)
    if isinstance(connect_timeout, bool) or not isinstance(connect_timeout, (int, float)) or not (
        0 < connect_timeout <= 3600
    ):
        raise ParameterError(
            f"connect_timeout = {connect_timeout!r} is not allowed: it must be a number of seconds > 0 and <= 3600."
        )
    spec_text, spec = _read_spec(spec_path)
    if scheduler is not None:
        scheduler = check_address(scheduler)
    check_folder(out, spec.base)  # a folder of another run's results (simulate, tune ...) is refused
    out.mkdir(parents=True, exist_ok=True)
    with _locked(out):
        finished = _prepare_output(out, spec, spec_text)
        write_json(out / "manifest.json", _manifest(spec, finished, complete=False))
        todo = [k for k in range(spec.n_chunks) if k not in finished]
        done_variants = sum(len(spec.chunk_range(k)) for k in finished)
        if not todo:
            runs: Iterable[tuple[int, pd.DataFrame]] = ()
        elif scheduler is None:
            runs = _run_local(spec, todo)
        else:
            runs = _run_on_cluster(spec, todo, scheduler, float(connect_timeout))
        with tqdm(
            total=spec.n_variants,
            initial=done_variants,
            unit="variant",
            desc="sweep",
            file=sys.stderr,
            disable=not progress,
        ) as bar:
            for index, table in runs:
                _write_chunk(chunk_path(out, index), table)
                finished.add(index)
                write_json(out / "manifest.json", _manifest(spec, finished, complete=False))
                bar.update(len(table))
        _write_table(out, spec)
        _write_dataset(out, spec)
        if SEED_PATH in spec.names:
            intervals = seed_confidence(pd.read_parquet(out / "metrics.parquet"), spec)
            write_atomic(out / "monte_carlo.csv", lambda tmp: intervals.to_csv(tmp))
        figure = _write_figure(out, spec)
        manifest = _manifest(spec, finished, complete=True)
        manifest["figure"] = figure.name if figure is not None else None
        write_json(out / "manifest.json", manifest)
    return out
