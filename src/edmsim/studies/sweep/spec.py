"""A sweep's spec: the swept parameters (a grid of :class:`GridAxis`, or samples of
:class:`Uniform` and :class:`Normal`), the base parameter set, the TOML form and its checks;
variants built per chunk from the spec and the chunk index alone."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any, Literal, cast, get_args

import numpy as np

from edmsim.config.blocks import SystemParams, all_parameter_info, block_fields
from edmsim.config.spec_tables import spec_base, spec_start, spec_table
from edmsim.config.toml import read_toml
from edmsim.errors import ParameterError
from edmsim.parameters.info import closest_path
from edmsim.simulation.experiments import EXPERIMENTS, Model
from edmsim.solver.metrics import FLAG_METRICS, metric_names

__all__ = [
    "GridAxis", "Normal", "SweepSpec", "Uniform", "Parameter", "MAX_CHUNK_SIZE", "MAX_VARIANTS", "check_run_count",
    "load_sweep_spec", "parse_parameter", "parse_sweep_spec",
]

Method = Literal["grid", "random", "lhs"]
METHODS: tuple[str, ...] = get_args(Method)
_MODELS = ("linear", "nonlinear")
_FORMAT = "edmsim-sweep/2"  # 2: peak_voltage_cmd_v column, controller kind in the base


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
"""A swept parameter: a grid axis or a distribution to sample."""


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


