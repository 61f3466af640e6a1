"""Parameter sweeps: a TOML spec, variants built lazily per chunk, resumable output, run
locally or on a Dask cluster.

A sweep is a :class:`SweepSpec`: one experiment and model, a base parameter set, and the
swept parameters, either a full grid (:class:`GridAxis`) or samples of distributions
(:class:`Uniform`, :class:`Normal`; plain random or Latin hypercube). Variant ``i`` belongs
to chunk ``i // chunk_size``; :meth:`SweepSpec.chunk_values` builds one chunk's parameter
values from the spec and the chunk index alone, so nothing holds every variant at once,
and a rerun gives the same variants to the bit.

:func:`run_sweep` writes, in the output directory:

* ``chunks/chunk_000123.parquet``: one per chunk, written atomically as it finishes;
* ``manifest.json``: the spec hash, ``n_variants``, ``chunk_size`` and the finished chunks;
* ``spec.toml``: a copy of the spec;
* with ``pulse.seed`` swept, ``monte_carlo.csv``: each metric's mean and confidence
  interval over the seeds (:func:`seed_confidence`);
* at the end ``metrics.parquet`` (every chunk, streamed), ``metrics.nc`` (grid: one
  dimension per swept parameter; random/lhs: a ``variant`` dimension) and a figure.

A run that is killed and started again skips every chunk file that exists. With a
``scheduler`` address each chunk is one Dask task; only this process writes files.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
import sys
import threading
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any, Literal, cast, get_args

import numpy as np
import pandas as pd

from edmsim.config.blocks import SystemParams, all_parameter_info, block_fields
from edmsim.config.spec_tables import spec_base, spec_start, spec_table
from edmsim.config.toml import read_toml
from edmsim.errors import ParameterError, SimulationError
from edmsim.io.files import remove_stale_temp_files, write_atomic, write_json
from edmsim.io.provenance import check_folder
from edmsim.parameters.info import closest_path
from edmsim.simulation.batch import STATS_COLUMNS, simulate_batch
from edmsim.simulation.experiments import EXPERIMENTS, Model
from edmsim.solver.metrics import FLAG_METRICS, metric_names

__all__ = [
    "GridAxis",
    "Normal",
    "SweepSpec",
    "Uniform",
    "check_run_count",
    "chunk_path",
    "figure_path",
    "load_sweep_spec",
    "parse_sweep_spec",
    "run_chunk",
    "seed_confidence",
    "run_sweep",
]

Method = Literal["grid", "random", "lhs"]
METHODS: tuple[str, ...] = get_args(Method)
_MODELS = ("linear", "nonlinear")
_FORMAT = "edmsim-sweep/2"  # 2: peak_voltage_cmd_v column, controller kind in the base
_ROW_GROUP_ROWS = 1 << 16
"""``metrics.parquet`` gathers chunks into row groups of at least this many rows."""


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise ParameterError(f"{name} = {value!r} is not allowed: it must be a finite number.")
    return float(value)


MAX_VARIANTS = 10**9
"""The largest sweep: variant indices, chunk files and the NetCDF stay manageable."""
MAX_CHUNK_SIZE = 100_000
"""The most variants in one chunk: a chunk's parameter sets are all in memory at once."""
MAX_LHS_CELLS = 5 * 10**7
"""The largest Latin hypercube, samples x parameters (it is held in memory, 8 bytes a cell)."""


def check_run_count(count: int, what: str, fix: str, *, limit: int = MAX_VARIANTS, unit: str = "runs") -> None:
    """Refuse ``what`` (a sweep, a tune or fit spec) if it has more than ``limit`` ``unit``,
    before any of them is built: at most :data:`MAX_VARIANTS` runs in all, and at most
    :data:`MAX_CHUNK_SIZE` parameter sets held in memory at once. ``fix`` says how to shrink it."""
    if count > limit:
        raise ParameterError(f"{what} has {count} {unit}, which is not allowed: at most {limit:.0e} ({fix}).")


def _integer(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ParameterError(f"{name} = {value!r} is not allowed: it must be an integer >= {minimum}.")
    return value


@dataclass(frozen=True)
class GridAxis:
    """A grid axis: the parameter at ``path`` takes each of ``values`` in turn."""

    path: str
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        values = tuple(_number(f"parameters.{self.path}.values", v) for v in self.values)
        if not values:
            raise ParameterError(f"parameters.{self.path}.values = [] is not allowed: give at least one value.")
        if len(set(values)) != len(values):
            raise ParameterError(
                f"parameters.{self.path}.values = {list(values)!r} is not allowed: the values must differ."
            )
        object.__setattr__(self, "values", values)

    def checked_values(self) -> tuple[float, ...]:
        """The values to check against the base parameters."""
        return self.values


@dataclass(frozen=True)
class Uniform:
    """Uniform on ``[low, high)``; with ``log``, uniform in ``log(value)`` (log-uniform)."""

    path: str
    low: float
    high: float
    log: bool = False

    def __post_init__(self) -> None:
        low = _number(f"parameters.{self.path}.low", self.low)
        high = _number(f"parameters.{self.path}.high", self.high)
        if not low < high:
            raise ParameterError(f"parameters.{self.path}.high = {high!r} is not allowed: it must be > low ({low!r}).")
        if self.log and low <= 0:
            raise ParameterError(f"parameters.{self.path}.low = {low!r} is not allowed: scale = 'log' needs low > 0.")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    def checked_values(self) -> tuple[float, ...]:
        """The values to check against the base parameters (both ends)."""
        return self.low, self.high

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Map samples ``u`` in ``[0, 1)`` onto the distribution (inverse CDF)."""
        if self.log:
            return np.exp(np.log(self.low) + u * (np.log(self.high) - np.log(self.low)))
        return self.low + u * (self.high - self.low)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` independent samples."""
        return self.from_unit(rng.random(n))


@dataclass(frozen=True)
class Normal:
    """Normal with ``mean`` and standard deviation ``std`` (random method only). A sample
    outside the parameter's allowed range gives a variant with an ``invalid parameters``
    status, not a clipped value."""

    path: str
    mean: float
    std: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "mean", _number(f"parameters.{self.path}.mean", self.mean))
        std = _number(f"parameters.{self.path}.std", self.std)
        if std <= 0:
            raise ParameterError(
                f"parameters.{self.path}.std = {std!r} is not allowed: it must be > 0 (fix a value in [base] instead)."
            )
        object.__setattr__(self, "std", std)

    def checked_values(self) -> tuple[float, ...]:
        """The values to check against the base parameters (the mean)."""
        return (self.mean,)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` independent samples."""
        return rng.normal(self.mean, self.std, n)


Parameter = GridAxis | Uniform | Normal


SEED_PATH = "pulse.seed"
"""The pulse process's seed: a grid axis of whole numbers makes a sweep a Monte Carlo over
independent random streams (:func:`seed_confidence`)."""


def _check_path(path: str) -> None:
    """A swept path must name a numeric field outside ``[solver]`` (or the pulse seed)."""
    section, _, key = path.partition(".")
    fields = block_fields(section)
    if key not in fields:
        match = closest_path(path, list(all_parameter_info()))
        hint = f"did you mean {match!r}?" if match else "use 'section.field', e.g. 'controller.kp_v_per_m'."
        raise ParameterError(f"parameters.{path} is unknown: {hint}")
    if section == "solver":
        raise ParameterError(
            f"parameters.{path} cannot be swept: every variant of a batch shares one [solver] block; set it in [base]."
        )
    if path == SEED_PATH:
        return
    if fields[key].type != "float":
        raise ParameterError(
            f"parameters.{path} cannot be swept: it is a switch or a choice, not a number; set it in [base]."
        )


@dataclass(frozen=True, kw_only=True)
class SweepSpec:
    """What a sweep runs: ``experiment`` on ``model`` with ``base`` and the swept ``parameters``.

    ``method = "grid"`` takes every combination of :class:`GridAxis` values (the first
    parameter varies slowest); ``"random"`` draws ``samples`` variants of :class:`Uniform`
    and :class:`Normal` distributions, chunk ``k`` with the generator
    ``default_rng(SeedSequence(seed, spawn_key=(k,)))``; ``"lhs"`` takes ``samples``
    points of one Latin hypercube over :class:`Uniform` distributions. Variants are run in
    chunks of ``chunk_size``; ``plot_metric`` is the metric of the sweep's figure.
    """

    experiment: str
    model: Model
    base: SystemParams
    method: Method
    parameters: tuple[Parameter, ...]
    samples: int | None = None
    seed: int | None = None
    chunk_size: int = 500
    plot_metric: str = "settling_time_s"

    def __post_init__(self) -> None:
        if not isinstance(self.experiment, str) or self.experiment not in EXPERIMENTS:
            raise ParameterError(
                f"sweep.experiment = {self.experiment!r} is unknown: choose one of {', '.join(map(repr, EXPERIMENTS))}."
            )
        if not isinstance(self.model, str) or self.model not in _MODELS:
            raise ParameterError(f"sweep.model = {self.model!r} is unknown: choose 'linear' or 'nonlinear'.")
        if not isinstance(self.method, str) or self.method not in METHODS:
            raise ParameterError(
                f"sweep.method = {self.method!r} is unknown: choose one of {', '.join(map(repr, METHODS))}."
            )
        if not self.parameters:
            raise ParameterError(
                "parameters is empty: sweep at least one parameter, "
                'e.g. "controller.kp_v_per_m" = { values = [1e5, 2e5] }.'
            )
        allowed = {"grid": (GridAxis,), "random": (Uniform, Normal), "lhs": (Uniform,)}[self.method]
        paths = [p.path for p in self.parameters]
        for p in self.parameters:
            _check_path(p.path)
            if paths.count(p.path) > 1:
                raise ParameterError(f"parameters.{p.path} is given twice: sweep each parameter once.")
            if p.path == SEED_PATH and not (
                isinstance(p, GridAxis) and all(float(v).is_integer() and v >= 0 for v in p.values)
            ):
                raise ParameterError(
                    f"parameters.{SEED_PATH} is a seed: sweep it as a grid of whole numbers >= 0, "
                    "e.g. { start = 0, stop = 19, num = 20 }."
                )
            if not isinstance(p, allowed):
                raise ParameterError(
                    f"parameters.{p.path} is a {type(p).__name__} axis, which method = {self.method!r} does not "
                    f"take: {_FORMS_TEXT[self.method]}."
                )
            for value in p.checked_values():
                self._check_value(p, value)
        if self.method == "grid":
            for key in ("samples", "seed"):
                if getattr(self, key) is not None:
                    raise ParameterError(
                        f"sweep.{key} = {getattr(self, key)!r} is not allowed with method = 'grid': "
                        "the grid sets the variants; remove it."
                    )
        else:
            if self.samples is None:
                raise ParameterError(
                    f"sweep.samples is missing: method = {self.method!r} needs the number of variants "
                    "(an integer >= 1)."
                )
            _integer("sweep.samples", self.samples, 1)
            if self.seed is None:
                raise ParameterError(
                    f"sweep.seed is missing: method = {self.method!r} needs an explicit integer seed >= 0, "
                    "so that a rerun draws the same variants."
                )
            _integer("sweep.seed", self.seed, 0)
        _integer("sweep.chunk_size", self.chunk_size, 1)
        if self.chunk_size > MAX_CHUNK_SIZE:
            raise ParameterError(
                f"sweep.chunk_size = {self.chunk_size!r} is not allowed: it must be an integer from 1 to "
                f"{MAX_CHUNK_SIZE} (a chunk is built in memory)."
            )
        if self.method == "lhs" and self.samples * len(self.parameters) > MAX_LHS_CELLS:  # type: ignore[operator]  # lhs has samples
            raise ParameterError(
                f"sweep.samples = {self.samples!r} is not allowed with method = 'lhs' and {len(self.parameters)} "
                f"parameters: samples x parameters must be at most {MAX_LHS_CELLS:.0e}, as the Latin hypercube is "
                "held in memory (use method = 'random' for more)."
            )
        check_run_count(self.n_variants, "the sweep", "split it into several sweeps", unit="variants")
        numeric = [m for m in self.metric_columns if m not in FLAG_METRICS]
        if self.plot_metric not in numeric:
            raise ParameterError(
                f"sweep.plot_metric = {self.plot_metric!r} is unknown: choose one of {', '.join(numeric)}."
            )

    def _check_value(self, parameter: Parameter, value: float) -> None:
        """``value`` must fit the base, or the base with one value of another swept
        parameter (for cross-field rules such as breakaway >= Coulomb); combinations
        that still break a rule become variants with an ``invalid parameters`` status."""
        try:
            self.base.with_values({parameter.path: value})
            return
        except ParameterError as err:
            error = err
        for other in self.parameters:
            for partner in other.checked_values() if other.path != parameter.path else ():
                try:
                    self.base.with_values({parameter.path: value, other.path: partner})
                    return
                except ParameterError:
                    pass
        raise ParameterError(f"parameters.{parameter.path} = {value!r} does not fit the base parameters: {error}")

    @property
    def names(self) -> tuple[str, ...]:
        """The swept parameter paths, in spec order."""
        return tuple(p.path for p in self.parameters)

    @property
    def metric_columns(self) -> tuple[str, ...]:
        """The experiment's metric columns, in the order of :func:`~edmsim.simulation.batch.simulate_batch`."""
        spec = EXPERIMENTS[self.experiment]
        names = metric_names(spec.tracked_unit, spec.velocity_unit, level=spec.level is not None)
        return (*names, "peak_voltage_cmd_v")

    @property
    def shape(self) -> tuple[int, ...]:
        """Grid shape (one entry per parameter); ``(samples,)`` for random and lhs."""
        if self.method == "grid":
            return tuple(len(p.values) for p in self.parameters)  # type: ignore[union-attr]  # grid: GridAxis only
        return (int(self.samples),)  # type: ignore[arg-type]  # random and lhs have samples (checked on creation)

    @property
    def n_variants(self) -> int:
        """How many parameter sets the sweep runs."""
        return math.prod(self.shape)

    @property
    def n_chunks(self) -> int:
        """How many chunks of at most ``chunk_size`` variants the sweep runs in."""
        return -(-self.n_variants // self.chunk_size)

    def describe(self) -> dict[str, Any]:
        """Everything that decides the results, as plain JSON data (the hashed content)."""
        return {
            "format": _FORMAT,
            "experiment": self.experiment,
            "model": self.model,
            "method": self.method,
            "samples": self.samples,
            "seed": self.seed,
            "chunk_size": self.chunk_size,
            "parameters": [{"type": type(p).__name__, **dataclasses.asdict(p)} for p in self.parameters],
            "base": self.base.to_dict(),
        }

    @cached_property
    def digest(self) -> str:
        """SHA-256 of :meth:`describe`: equal digests give equal results."""
        text = json.dumps(self.describe(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def chunk_range(self, index: int) -> range:
        """The variant indices of chunk ``index``."""
        if not 0 <= index < self.n_chunks:
            raise IndexError(f"chunk {index} is out of range: the sweep has {self.n_chunks} chunks.")
        start = index * self.chunk_size
        return range(start, min(start + self.chunk_size, self.n_variants))

    def chunk_values(self, index: int) -> dict[str, np.ndarray]:
        """Swept parameter values of chunk ``index``, path -> array (one entry per variant)."""
        rows = self.chunk_range(index)
        if self.method == "grid":
            cells = np.unravel_index(np.arange(rows.start, rows.stop, dtype=np.int64), self.shape)
            return {p.path: np.asarray(p.values)[i] for p, i in zip(self.parameters, cells, strict=True)}  # type: ignore[union-attr]  # GridAxis
        if self.method == "random":
            rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(index,)))
            return {p.path: p.sample(rng, len(rows)) for p in self.parameters}  # type: ignore[union-attr]  # no GridAxis
        unit = _latin_hypercube(len(self.parameters), int(self.samples), int(self.seed))[rows.start : rows.stop]  # type: ignore[arg-type]  # lhs: samples, seed set
        return {p.path: p.from_unit(unit[:, j]) for j, p in enumerate(self.parameters)}  # type: ignore[union-attr]  # Uniform


@lru_cache(maxsize=2)
def _latin_hypercube(d: int, n: int, seed: int) -> np.ndarray:
    """The sweep's one Latin hypercube in ``[0, 1)^d``, made once per process."""
    from scipy.stats import qmc

    unit = qmc.LatinHypercube(d, rng=seed).random(n)
    unit.setflags(write=False)
    return unit


# ---------------------------------------------------------------------------- TOML spec

_SWEEP_KEYS = ("experiment", "model", "preset", "config", "method", "samples", "seed", "chunk_size", "plot_metric")
_FORMS: dict[str, dict[frozenset[str], str]] = {
    "grid": {
        frozenset({"values"}): "values",
        frozenset({"start", "stop", "num"}): "space",
        frozenset({"start", "stop", "num", "scale"}): "space",
    },
    "random": {
        frozenset({"low", "high"}): "uniform",
        frozenset({"low", "high", "scale"}): "uniform",
        frozenset({"mean", "std"}): "normal",
    },
    "lhs": {frozenset({"low", "high"}): "uniform", frozenset({"low", "high", "scale"}): "uniform"},
}
_FORMS_TEXT = {
    "grid": "give { values = [...] } or { start = .., stop = .., num = .. } (optionally scale = 'log')",
    "random": "give { low = .., high = .. } (optionally scale = 'log') or { mean = .., std = .. }",
    "lhs": "give { low = .., high = .. } (optionally scale = 'log')",
}


def _scale(path: str, entry: dict[str, Any]) -> bool:
    scale = entry.get("scale", "linear")
    if scale not in ("linear", "log"):
        raise ParameterError(f"parameters.{path}.scale = {scale!r} is not allowed: choose 'linear' or 'log'.")
    return scale == "log"


def _check_grid_size(parameters: dict[str, Any]) -> None:
    """Refuse a grid with more than :data:`MAX_VARIANTS` variants before any axis is built."""
    sizes = []
    for entry in parameters.values():
        if isinstance(entry, dict):
            num = entry.get("num", entry.get("values"))
            num = len(num) if isinstance(num, list) else num
            if isinstance(num, int) and not isinstance(num, bool) and num >= 1:
                sizes.append(num)
    check_run_count(math.prod(sizes), "the sweep", "split it into several sweeps", unit="variants")


def parse_parameter(path: str, entry: Any, method: str) -> Parameter:
    """One ``[parameters]`` entry as a :class:`GridAxis`, :class:`Uniform` or :class:`Normal`."""
    if not isinstance(entry, dict):
        raise ParameterError(
            f"parameters.{path} = {entry!r} has the wrong type: expected a table; {_FORMS_TEXT[method]}."
        )
    form = _FORMS[method].get(frozenset(entry))
    if form is None:
        raise ParameterError(
            f"parameters.{path} = {entry!r} is not allowed with method = {method!r}: {_FORMS_TEXT[method]}."
        )
    if form == "values":
        values = entry["values"]
        if not isinstance(values, list):
            raise ParameterError(
                f"parameters.{path}.values = {values!r} has the wrong type: expected a list of numbers."
            )
        return GridAxis(path, tuple(values))
    if form == "space":
        log = _scale(path, entry)
        start, stop = (
            _number(f"parameters.{path}.start", entry["start"]),
            _number(f"parameters.{path}.stop", entry["stop"]),
        )
        num = _integer(f"parameters.{path}.num", entry["num"], 1)
        if num > MAX_VARIANTS:
            raise ParameterError(
                f"parameters.{path}.num = {num!r} is not allowed: a sweep has at most {MAX_VARIANTS:.0e} variants."
            )
        if log and (start <= 0 or stop <= 0):
            raise ParameterError(
                f"parameters.{path}: start = {start!r}, stop = {stop!r} are not allowed with scale = 'log': "
                "both must be > 0."
            )
        space = np.geomspace if log else np.linspace
        return GridAxis(path, tuple(float(v) for v in space(start, stop, num)))
    if form == "uniform":
        return Uniform(path, entry["low"], entry["high"], log=_scale(path, entry))
    return Normal(path, entry["mean"], entry["std"])


def parse_sweep_spec(doc: dict[str, Any], source: str = "sweep spec", root: Path | str = ".") -> SweepSpec:
    """Build a :class:`SweepSpec` from a parsed TOML document (tables ``[sweep]``,
    optional ``[base]`` and ``[parameters]``); ``config`` paths are relative to ``root``.
    Every error is one :class:`ParameterError` sentence that starts with ``source``."""
    try:
        for key in doc:
            if key not in ("sweep", "base", "parameters"):
                raise ParameterError(
                    f"unknown key {key!r}: allowed top-level tables are [sweep], [base] and [parameters]."
                )
        sweep, parameters = spec_table(doc, "sweep", _SWEEP_KEYS), doc.get("parameters")
        if not isinstance(parameters, dict):
            raise ParameterError("[parameters] is missing: name at least one parameter to sweep.")
        overrides = doc.get("base", {})
        for path in parameters:
            if isinstance(overrides, dict) and path in overrides:
                raise ParameterError(f"{path} is both fixed in [base] and swept in [parameters]: keep one.")
        method = sweep.get("method", "grid")
        if not isinstance(method, str) or method not in METHODS:
            raise ParameterError(
                f"sweep.method = {method!r} is unknown: choose one of {', '.join(map(repr, METHODS))}."
            )
        if method == "grid":
            _check_grid_size(parameters)
        return SweepSpec(
            experiment=sweep.get("experiment", "servo"),
            model=sweep.get("model", "nonlinear"),
            base=spec_base(spec_start("sweep", sweep, Path(root)), doc),
            method=cast("Method", method),  # one of METHODS, checked above
            parameters=tuple(parse_parameter(path, entry, method) for path, entry in parameters.items()),
            samples=sweep.get("samples"),
            seed=sweep.get("seed"),
            chunk_size=sweep.get("chunk_size", 500),
            plot_metric=sweep.get("plot_metric", "settling_time_s"),
        )
    except ParameterError as err:
        raise ParameterError(f"{source}: {err}") from None


def _read_spec(path: Path) -> tuple[str, SweepSpec]:
    text, doc = read_toml(path)
    return text, parse_sweep_spec(doc, str(path), path.parent)


def load_sweep_spec(path: str | Path) -> SweepSpec:
    """Read a sweep spec TOML file (see :func:`parse_sweep_spec`)."""
    return _read_spec(Path(path))[1]


# ------------------------------------------------------------------------- running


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


def _check_address(scheduler: Any) -> str:
    """A scheduler address ``tcp://HOST:PORT`` (or another Dask protocol), checked before
    any connection is tried, so that a malformed one fails at once."""
    if not isinstance(scheduler, str):
        raise ParameterError(f"scheduler = {scheduler!r} has the wrong type: expected an address such as 'tcp://127.0.0.1:8786'.")
    try:
        from distributed.comm.addressing import parse_address, parse_host_port

        protocol, location = parse_address(scheduler, strict=False)
        if protocol in ("tcp", "tls", "ucx", "ws", "wss"):
            host, port = parse_host_port(location)
            if not host or not 0 < int(port) < 65536:
                raise ValueError("no host or no port in 1-65535")
    except (ValueError, TypeError) as err:
        raise ParameterError(
            f"scheduler = {scheduler!r} is not a Dask scheduler address ({err}): give one such as 'tcp://127.0.0.1:8786'."
        ) from None
    return scheduler


def _probe_scheduler(scheduler: str, timeout: float) -> None:
    """Connect to ``scheduler`` and ask who it is, every step bounded by ``timeout`` seconds
    (Dask's own client start has no bound on a listener that accepts and never answers)."""
    import asyncio

    from distributed.comm.core import connect

    async def identity() -> Any:
        comm = await asyncio.wait_for(connect(scheduler, timeout=timeout), timeout)
        try:
            await asyncio.wait_for(comm.write({"op": "identity", "reply": True}), timeout)
            return await asyncio.wait_for(comm.read(), timeout)
        finally:
            comm.abort()

    outcome: list[Any] = []

    def run() -> None:  # a thread of its own: the caller may already run an event loop
        try:
            outcome.append(asyncio.run(identity()))
        except BaseException as err:  # reported below
            outcome.append(err)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(3 * timeout + 5)
    reply = outcome[0] if outcome else TimeoutError("no answer")
    if isinstance(reply, BaseException):
        reason = str(reply).splitlines()[0] if str(reply) else type(reply).__name__
        if isinstance(reply, (asyncio.TimeoutError, TimeoutError)):
            reason = f"no answer within {timeout:g} s"
        raise ParameterError(
            f"scheduler = {scheduler!r}: cannot connect to a Dask scheduler there within {timeout:g} s "
            f"({reason[:200]}); check the address and that the scheduler runs, or raise --connect-timeout."
        )
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        raise ParameterError(
            f"scheduler = {scheduler!r}: what answers there is not a Dask scheduler; check the address."
        )


def connect_scheduler(scheduler: str, connect_timeout: float = 10.0) -> Any:
    """A ``distributed.Client`` of the Dask scheduler at ``scheduler`` with at least one
    worker; connecting (handshake included) and waiting for that worker each take at most
    ``connect_timeout`` seconds, and any failure is one :class:`ParameterError` sentence.
    Sweeps, tune and the machining benchmark connect through it."""
    import dask
    from distributed import Client

    _probe_scheduler(scheduler, connect_timeout)
    try:
        with dask.config.set({"distributed.comm.timeouts.connect": f"{connect_timeout}s"}):
            client = Client(scheduler, set_as_default=False, timeout=connect_timeout)
    except Exception as err:  # OSError, TimeoutError, or a protocol error from a listener that is not Dask
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ParameterError(
            f"scheduler = {scheduler!r}: cannot connect to a Dask scheduler there within {connect_timeout:g} s "
            f"({reason[:200]}); check the address and that the scheduler runs (sweep: or raise --connect-timeout)."
        ) from None
    try:
        client.wait_for_workers(1, timeout=connect_timeout)
    except (TimeoutError, OSError):
        client.close(timeout=connect_timeout)
        raise ParameterError(
            f"scheduler = {scheduler!r} has no workers (none joined within {connect_timeout:g} s): start some "
            f"with `dask worker {scheduler} --nthreads 1` (sweep: or raise --connect-timeout)."
        ) from None
    return client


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
        scheduler = _check_address(scheduler)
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
