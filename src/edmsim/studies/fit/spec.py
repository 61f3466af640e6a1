"""The fit spec: what ``edmsim fit SPEC.toml`` estimates, from which data, and how.

A spec names the parameters to estimate in ``[parameters]`` (a range ``{ low, high [, scale =
"log"] }`` is free and starts from the base value, ``{ value = ... }`` is fixed, ``times =
"other.path"`` searches a factor of another parameter), the parameters it starts from
(``[fit] preset`` or ``config``, changed by ``[base]``), and either

* ``[[data]]``, measured traces: one table (CSV or Parquet) per experiment, with a time
  column and signal columns named as edmsim's signals (SI). ``experiment`` is one of the
  paper's experiments (``open-loop``, ``servo``, ``edm``), or ``command``: the drive with no
  controller under the voltage command the table records in its ``voltage_cmd_v`` column
  (rows evenly spaced from t = 0, the command held from each row to the next: a slow ramp, a
  staircase, reversals);
* or ``[[target]]``, target metrics and inequalities over runs of the paper's experiments.

``[fit]`` keys: ``preset``/``config``, ``model``, ``seed``, ``max_evaluations`` (every model
evaluation of the whole fit, see :mod:`edmsim.studies.fit.traces`); for traces ``starts``
(global-stage start points, default 16 per free parameter), ``refine`` (how many of the
best starts are refined by least squares besides the base point, default 4) and
``interval_level`` (the profile intervals' confidence level, default 0.95); for targets
``generations`` and ``population``.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from edmsim.components.amplifier import input_range_v
from edmsim.config.blocks import SystemParams
from edmsim.config.spec_tables import spec_base, spec_entry, spec_integer, spec_model_and_base, spec_number, spec_table
from edmsim.config.toml import open_regular, read_toml
from edmsim.errors import ParameterError, PlausibilityWarning
from edmsim.simulation.experiments import EXPERIMENTS, Model, experiment_spec
from edmsim.solver.metrics import metric_names
from edmsim.studies.search import Bound, generation_size, is_tunable, parameter_value, parse_bound
from edmsim.studies.sweep import MAX_CHUNK_SIZE, check_run_count

__all__ = [
    "COMMAND",
    "DataSet",
    "FitSpec",
    "Target",
    "load_fit_spec",
    "parse_fit_spec",
]

COMMAND = "command"
"""The experiment of a data set recorded under its own voltage command (column ``voltage_cmd_v``)."""
NEAR_WEIGHT = 0.01
"""Weight of a target's distance from ``near`` against its bound violations (both in decades)."""
MISSING_VIOLATION = 10.0
"""The violation (decades) of a target value that cannot be computed (a failed run, 0/0)."""
STARTS_PER_PARAMETER = 16
"""Default global-stage start points per free parameter."""
PLAUSIBLE_REACH = 10.0
"""A length (``_m``) or velocity (``_m_s``) column warns when it exceeds this multiple of
what the drive can reach at all (:func:`drive_reach`): data in µm or mm taken as metres
exceed it by 100 to 10⁶ times, while the margin covers the linear model's unsaturated
command and a ram that gravity back-drives."""


# --- the spec -----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DataSet:
    """One measured experiment: its trace table, which signals to fit, their noise (``None``:
    estimated), the values of its own run (``changes``, dotted paths) and, for the ``command``
    experiment, the voltage command it recorded (``command_v``, one value per row)."""

    source: str
    experiment: str
    time_s: np.ndarray = field(repr=False)
    signals: dict[str, np.ndarray] = field(repr=False)
    sigma: dict[str, float | None]
    changes: dict[str, Any]
    command_v: np.ndarray | None = field(default=None, repr=False)


_TERM = r"(abs\()?([a-z-]+)\.(linear|nonlinear)\.([a-z0-9_]+)(\))?"
_EXPRESSION = re.compile(rf"^\s*{_TERM}\s*(?:/\s*{_TERM}\s*)?$")
_EXTRA_METRICS = ("peak_voltage_cmd_v",)


@dataclass(frozen=True)
class Target:
    """A target on a quantity ``value`` (a metric of one run, its ``abs()``, or a ratio of
    two): it holds within ``[low, high]``; ``near`` is the value aimed at. A group (a finding
    with several parts) holds when all its targets hold; a target may belong to several
    ``groups``. A ``constraint`` is a condition on admissible candidates (the group tables
    count only candidates that meet them all)."""

    value: str
    terms: tuple[tuple[bool, str, Model, str], ...]  # (abs, experiment, model, metric) per term
    claim: str = ""
    low: float | None = None
    high: float | None = None
    near: float | None = None
    tolerance: float = 0.05
    weight: float = 1.0
    groups: tuple[str, ...] = ()
    constraint: bool = False

    def evaluate(self, metrics: dict[tuple[str, Model], pd.DataFrame], row: int) -> float:
        """The quantity for candidate ``row`` (times never reached count as infinite)."""
        values = []
        for absolute, experiment, model, metric in self.terms:
            table = metrics[(experiment, model)]
            v = float(table[metric].iloc[row]) if table["status"].iloc[row] == "success" else math.nan
            if math.isnan(v) and metric.startswith("time_to_") and table["status"].iloc[row] == "success":
                v = math.inf
            values.append(abs(v) if absolute else v)
        if len(values) == 1:
            return values[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            return float(np.float64(values[0]) / np.float64(values[1]))

    def violation(self, value: float) -> float:
        """How far ``value`` lies outside ``[low, high]``, in decades (0 inside)."""
        if math.isnan(value):
            return MISSING_VIOLATION
        out = 0.0
        if self.low is not None and value < self.low:
            out = MISSING_VIOLATION if value <= 0.0 else math.log10(self.low / value)
        if self.high is not None and value > self.high:
            out = math.log10(value / self.high) if math.isfinite(value) else MISSING_VIOLATION
        return min(out, MISSING_VIOLATION)

    def holds(self, value: float) -> bool:
        """Within the bounds, or without bounds within ``tolerance`` of ``near``."""
        if self.low is None and self.high is None:
            return self.near is not None and abs(value / self.near - 1.0) <= self.tolerance
        return self.violation(value) == 0.0

    def nearness(self, value: float) -> float:
        """Distance from ``near`` in decades (0 without ``near``)."""
        if self.near is None:
            return 0.0
        if not (math.isfinite(value) and value > 0.0):
            return MISSING_VIOLATION
        return abs(math.log10(value / self.near))


@dataclass(frozen=True, kw_only=True)
class FitSpec:
    """What ``fit`` estimates (``parameters``), from what (``data`` or ``targets``), on which model."""

    base: SystemParams
    parameters: tuple[Bound, ...]
    fixed: dict[str, float]
    model: Model = "nonlinear"
    data: tuple[DataSet, ...] = ()
    targets: tuple[Target, ...] = ()
    generations: int = 20
    population: int = 8
    seed: int = 0
    max_evaluations: int = 10_000
    """Every model evaluation of the fit (traces: each simulates every data set once; targets:
    each candidate)."""
    starts: int = 0
    """Global-stage start points in the unit cube of the ranges (traces; ``parse_fit_spec``'s
    default is ``STARTS_PER_PARAMETER`` per free parameter)."""
    refine: int = 4
    """How many of the best starts least squares refines, besides the base point (traces)."""
    interval_level: float = 0.95
    """Confidence level of the profile-likelihood intervals (traces)."""

    @property
    def mode(self) -> Literal["traces", "targets"]:
        """``"traces"`` (least squares on ``data``) or ``"targets"`` (differential evolution)."""
        return "traces" if self.data else "targets"

    times: dict[str, str] = field(default_factory=dict)
    """Free parameters searched as a factor of another parameter's value (path -> that path)."""

    def __post_init__(self) -> None:
        fix = "lower fit.max_evaluations" + ("" if self.data else ", fit.population or the free parameters")
        if not self.data:
            check_run_count(generation_size(self.population, len(self.parameters)), "a generation of the fit", fix,
                            limit=MAX_CHUNK_SIZE, unit="candidates built in memory at once")
        runs = len(self.data) or len({(e, m) for t in self.targets for _, e, m, _ in t.terms})
        check_run_count(self.max_evaluations * runs, "the fit", fix)

    def start(self) -> np.ndarray:
        """The start point in search coordinates: the base values, clipped into the ranges."""
        return np.array([b.to_search(min(max(self._base_value(b.path), b.low), b.high)) for b in self.parameters])

    def _base_value(self, path: str) -> float:
        value = parameter_value(self.base, path)
        return value / parameter_value(self.base, self.times[path]) if path in self.times else value

    def values(self, x: Sequence[float] | np.ndarray) -> dict[str, float]:
        """The parameter values of search point ``x`` (a ``times`` factor multiplied out)."""
        searched = {b.path: b.from_search(v) for b, v in zip(self.parameters, x, strict=True)}
        plain = {p: v for p, v in searched.items() if p not in self.times}
        return plain | {p: searched[p] * plain.get(of, parameter_value(self.base, of)) for p, of in self.times.items()}

    def candidate(self, x: Sequence[float] | np.ndarray) -> SystemParams:
        """The parameter set of search point ``x``."""
        return self.base.with_values(self.values(x))


_SNIFF_BYTES = 1 << 16
"""A CSV file is refused if its first 64 KiB hold a NUL byte (it is not text)."""


def _read_table(path: Path) -> pd.DataFrame:
    """A trace table: a regular .csv (text) or .parquet file; an error quotes at most 200
    characters of what the reader said."""
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise ParameterError(
            f"the trace table must be a .csv or .parquet file, not {path.suffix or 'a file without suffix'!r:.80}."
        )
    with open_regular(path, "trace table") as file:
        if suffix == ".csv" and b"\0" in file.read(_SNIFF_BYTES):
            raise ParameterError("cannot read the trace table: it holds NUL bytes, and a CSV file is text.")
        file.seek(0)
        try:
            return pd.read_parquet(file) if suffix == ".parquet" else pd.read_csv(file)
        except (OSError, ValueError) as err:
            raise ParameterError(f"cannot read the trace table ({' '.join(str(err).split()):.200}).") from None


def _numbers(table: pd.DataFrame, column: str, where: str) -> np.ndarray:
    """The ``column`` of ``table`` as floats; the first cell that is not a finite number is
    named by its row (data rows count from 1, the header is not one) and value."""
    values = pd.to_numeric(table[column], errors="coerce").to_numpy(dtype=float)
    bad = ~np.isfinite(values)
    if bad.any():
        row = int(np.argmax(bad))
        raise ParameterError(
            f"{where}: column {column!r:.80} holds {table[column].iloc[row]!r:.40} in row {row + 1}, which is not "
            "allowed: every cell must be a finite number (SI units)."
        )
    return values


def drive_reach(run: SystemParams, command_v: float, duration_s: float) -> dict[str, float]:
    """The largest electrode speed (``"m_s"``) and position (``"m"``) the drive can reach
    in ``duration_s`` under at most ``command_v``: the motor's no-load speed at that voltage,
    ``omega = V / K_e`` (eq. 1 at steady state with no load and no friction), through the gear
    and the lead screw, ``v = (p / 2 pi) omega / n``, for the whole run from the initial
    position."""
    dt = run.drivetrain
    speed = command_v / run.motor.back_emf_constant_v_s_per_rad / dt.gear_ratio * dt.lead_m / (2.0 * math.pi)
    return {"m_s": speed, "m": abs(run.experiment.initial_electrode_position_m) + speed * duration_s}


def _check_scale(where: str, run: SystemParams, data: DataSet) -> None:
    """Warn for a length or velocity column far beyond :func:`drive_reach` (a unit slip)."""
    command = input_range_v(run)
    if data.command_v is not None:
        command = max(command, float(np.max(np.abs(data.command_v))))
    reach = drive_reach(run, command, float(data.time_s[-1]))
    for signal, values in data.signals.items():
        unit = "m_s" if signal.endswith("_m_s") else "m" if signal.endswith("_m") else None
        peak = float(np.max(np.abs(values)))
        if unit is not None and peak > PLAUSIBLE_REACH * reach[unit]:
            shown = unit.replace("_", "/")
            warnings.warn(
                f"{where}: column {signal!r:.80} reaches {peak:.3g} {shown}, more than {PLAUSIBLE_REACH:g} times the "
                f"{reach[unit]:.3g} {shown} the drive can reach at all here (no-load speed at {command:.3g} V): "
                "is it in µm or mm instead of SI units?",
                PlausibilityWarning,
                stacklevel=2,
            )


def _data_set(k: int, entry: Any, root: Path, base: SystemParams) -> DataSet:
    name = f"data[{k}]"
    entry = spec_entry(name, entry, "file", ("experiment", "signals", "time_column", "sigma", "set"))
    experiment = entry.get("experiment", "servo")
    if experiment not in (*EXPERIMENTS, COMMAND):
        raise ParameterError(
            f"{name}.experiment = {experiment!r:.80} is unknown: choose one of "
            f"{', '.join(map(repr, (*EXPERIMENTS, COMMAND)))}."
        )
    if not isinstance(entry["file"], str):
        raise ParameterError(
            f"{name}.file = {entry['file']!r:.80} has the wrong type: expected a path to a .csv or .parquet file."
        )
    path = root / entry["file"]
    try:
        table = _read_table(path)
    except ParameterError as err:
        raise ParameterError(f"{name}.file = {entry['file']!r:.80}: {err}") from None
    time_column = entry.get("time_column", "time_s")
    if not isinstance(time_column, str):
        raise ParameterError(f"{name}.time_column = {time_column!r:.80} has the wrong type: expected a column name.")
    signals = entry.get("signals")
    if (
        not isinstance(signals, list)
        or not signals
        or not all(isinstance(s, str) for s in signals)
        or len(set(signals)) < len(signals)
    ):
        raise ParameterError(
            f"{name}.signals = {signals!r:.80} is not allowed: list the signal columns to fit, each once, "
            "e.g. ['electrode_position_m']."
        )
    known = set(_signal_names(experiment, base.controller.kind))
    for s in signals:
        if s in (time_column, "time_s"):
            raise ParameterError(f"{name}.signals: {s!r:.80} is the time axis, not a signal to fit: leave it out.")
        if s not in known:
            raise ParameterError(
                f"{name}.signals: {s!r:.80} is not a signal of the {experiment!r:.80} experiment; "
                f"choose from {', '.join(sorted(known))}."
            )
    command_column = ("voltage_cmd_v",) if experiment == COMMAND else ()
    for column in (time_column, *signals, *command_column):
        if column not in table.columns:
            raise ParameterError(
                f"{name}: {path.name} has no column {column!r:.80}; it has {', '.join(map(str, table.columns))!s:.200}."
            )
    if len(table) < 2:
        raise ParameterError(f"{name}: {path.name} has {len(table)} rows, which is not allowed: at least 2.")
    columns = {c: _numbers(table, c, f"{name}: {path.name}") for c in (time_column, *signals, *command_column)}
    time = columns.pop(time_column)
    command = columns.pop("voltage_cmd_v") if command_column else None
    if np.any(np.diff(time) <= 0.0) or time[0] < 0.0:
        raise ParameterError(f"{name}: column {time_column!r:.80} of {path.name} must increase strictly from t >= 0.")
    if command is not None and (time[0] != 0.0 or not np.allclose(np.diff(time), time[1], rtol=1e-6, atol=0.0)):
        raise ParameterError(
            f"{name}: column {time_column!r:.80} of {path.name} must start at t = 0 and be evenly spaced for the "
            "'command' experiment (the command is held from each row to the next)."
        )
    changes = entry.get("set", {})
    if not isinstance(changes, dict):
        raise ParameterError(f"{name}.set = {changes!r:.80} has the wrong type: expected a table of dotted paths.")
    try:
        run = base.with_values(changes)
    except ParameterError as err:
        raise ParameterError(f"{name}.set: {err}") from None
    duration = math.inf if command is not None else experiment_spec(experiment).duration_s(run)
    if time[-1] > duration * (1.0 + 1e-9):
        raise ParameterError(
            f"{name}: the data run to t = {time[-1]:g} s, beyond the experiment's duration of {duration:g} s; "
            "set it in [base] or the data set's 'set'."
        )
    sigma_entry = entry.get("sigma", {})
    if not isinstance(sigma_entry, dict) or set(sigma_entry) - set(signals):
        raise ParameterError(
            f"{name}.sigma = {sigma_entry!r:.80} is not allowed: give a noise level (SI) for some of its signals."
        )
    sigma = {
        s: (spec_number(f"{name}.sigma.{s}", sigma_entry[s], positive=True) if s in sigma_entry else None)
        for s in signals
    }
    data = DataSet(str(path), experiment, time, columns, sigma, dict(changes), command)
    _check_scale(f"{name}: {path.name}", run, data)
    return data


def _signal_names(experiment: str, controller: str) -> tuple[str, ...]:
    """The signals a data set of ``experiment`` may fit (not ``time_s``, the time axis; nor
    the ``command`` experiment's input, ``voltage_cmd_v``: it is what the table prescribes)."""
    from edmsim.simulation.experiments import system_for
    from edmsim.simulation.stepping import stepping_system

    if experiment == COMMAND:
        return tuple(s for s in stepping_system("servo").signal_names if s not in ("time_s", "voltage_cmd_v"))
    return tuple(s for s in system_for(experiment, controller).signal_names if s != "time_s")


def _target(k: int, entry: Any) -> Target:
    name = f"target[{k}]"
    entry = spec_entry(name, entry, "value", ("claim", "low", "high", "near", "tolerance", "weight", "group",
                                              "constraint"))
    value = entry["value"]
    match = _EXPRESSION.match(value) if isinstance(value, str) else None
    if match is None:
        raise ParameterError(
            f"{name}.value = {value!r:.80} is not allowed: write EXPERIMENT.MODEL.METRIC, abs(...) of it, "
            "or a ratio of two, "
            "e.g. 'edm.nonlinear.time_to_level_s / edm.linear.time_to_level_s'."
        )
    groups = match.groups()
    terms: list[tuple[bool, str, Model, str]] = []
    for g in (groups[:5], groups[5:]):
        if g[1] is None:
            continue
        if bool(g[0]) != bool(g[4]):
            raise ParameterError(f"{name}.value = {value!r:.80} has unbalanced parentheses.")
        experiment, model, metric = g[1], g[2], g[3]
        spec = EXPERIMENTS.get(experiment)
        if spec is None:
            raise ParameterError(
                f"{name}.value: experiment {experiment!r:.80} is unknown; "
                f"choose one of {', '.join(map(repr, EXPERIMENTS))}."
            )
        known = (*metric_names(spec.tracked_unit, spec.velocity_unit, level=spec.level is not None), *_EXTRA_METRICS)
        if metric not in known:
            raise ParameterError(
                f"{name}.value: {metric!r} is not a metric of the {experiment!r} runs; choose from {', '.join(known)}."
            )
        terms.append((g[0] is not None, experiment, "linear" if model == "linear" else "nonlinear", metric))
    bounds = {
        key: spec_number(f"{name}.{key}", entry[key], positive=True) for key in ("low", "high", "near") if key in entry
    }
    if not bounds:
        raise ParameterError(
            f"{name} needs 'low', 'high' or 'near' (each a number > 0; write a difference as a ratio)."
        )
    if "low" in bounds and "high" in bounds and bounds["low"] > bounds["high"]:
        raise ParameterError(f"{name}: low = {bounds['low']!r:.80} is not allowed above high = {bounds['high']!r:.80}.")
    claim = entry.get("claim", value)
    if not isinstance(claim, str):
        raise ParameterError(f"{name}.claim = {claim!r:.80} has the wrong type: expected a sentence.")
    return Target(
        value=value,
        terms=tuple(terms),
        claim=claim,
        low=bounds.get("low"),
        high=bounds.get("high"),
        near=bounds.get("near"),
        tolerance=spec_number(f"{name}.tolerance", entry.get("tolerance", 0.05), positive=True),
        weight=spec_number(f"{name}.weight", entry.get("weight", 1.0), positive=True),
        groups=_groups(f"{name}.group", entry.get("group", claim)),
        constraint=_flag(f"{name}.constraint", entry.get("constraint", False)),
    )


def _groups(name: str, value: Any) -> tuple[str, ...]:
    names = [value] if isinstance(value, str) else value
    if not isinstance(names, list) or not names or not all(isinstance(g, str) and g for g in names):
        raise ParameterError(f"{name} = {value!r:.80} has the wrong type: expected a name or a list of names.")
    return tuple(names)


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ParameterError(f"{name} = {value!r:.80} has the wrong type: expected true or false.")
    return value


def parse_fit_spec(doc: dict[str, Any], source: str = "fit spec", root: Path | str = ".") -> FitSpec:
    """A :class:`FitSpec` from a parsed TOML document: ``[fit]``, ``[parameters]``, optional
    ``[base]``, and ``[[data]]`` or ``[[target]]``; every error is one sentence."""
    try:
        unknown = set(doc) - {"fit", "parameters", "base", "data", "target"}
        if unknown:
            raise ParameterError(f"unknown table {sorted(unknown)[0]!r}; allowed: fit, parameters, base, data, target.")
        f = spec_table(doc, "fit", ("preset", "config", "model", "generations", "population", "seed",
                                    "max_evaluations", "starts", "refine", "interval_level"))
        model, base = spec_model_and_base("fit", f, root)
        base = spec_base(base, doc)
        free, fixed, times = [], {}, {}
        for path, entry in spec_table(doc, "parameters").items():
            if isinstance(entry, dict) and set(entry) == {"value"}:
                fixed[path] = spec_number(f"parameters.{path}.value", entry["value"])
            else:
                if isinstance(entry, dict) and "times" in entry:
                    entry = dict(entry)
                    of = entry.pop("times")
                    if of == path or not isinstance(of, str) or of in times or not is_tunable(of, base):
                        raise ParameterError(
                            f"parameters.{path}.times = {of!r:.80} is not allowed: name another numeric parameter, "
                            'e.g. times = "friction.coulomb_torque_nm".'
                        )
                    times[path] = of
                free.append(parse_bound(path, entry, base))
        if not free:
            raise ParameterError(
                "[parameters] has no free parameter: give at least one range, e.g. "
                '"friction.coulomb_torque_nm" = { low = 1e-4, high = 1e-2, scale = "log" }.'
            )
        try:
            base = base.with_values(fixed)
        except ParameterError as err:
            raise ParameterError(f"[parameters] fixed values: {err}") from None
        if ("data" in doc) == ("target" in doc):
            raise ParameterError(
                "a fit spec needs either [[data]] (measured traces) or [[target]] (target metrics), "
                "not both or neither."
            )
        root = Path(root)
        data = tuple(_data_set(k, e, root, base) for k, e in enumerate(_tables("data", doc))) if "data" in doc else ()
        targets = tuple(_target(k, e) for k, e in enumerate(_tables("target", doc))) if "target" in doc else ()
        return FitSpec(
            base=base,
            parameters=tuple(free),
            fixed=fixed,
            times=times,
            model=model,
            data=data,
            targets=targets,
            generations=spec_integer("fit.generations", f.get("generations", 20), 1, 10_000),
            population=spec_integer("fit.population", f.get("population", 8), 2, 1000),
            seed=spec_integer("fit.seed", f.get("seed", 0), 0, 2**63 - 1),
            max_evaluations=spec_integer("fit.max_evaluations", f.get("max_evaluations", 10_000), 1, 10_000_000),
            starts=spec_integer("fit.starts", f.get("starts", STARTS_PER_PARAMETER * len(free)), 0, 100_000),
            refine=spec_integer("fit.refine", f.get("refine", 4), 0, 1000),
            interval_level=_level(f.get("interval_level", 0.95)),
        )
    except ParameterError as err:
        raise ParameterError(f"{source}: {err}") from None


def _level(value: Any) -> float:
    level = spec_number("fit.interval_level", value)
    if not 0.5 <= level <= 0.999:
        raise ParameterError(f"fit.interval_level = {value!r} is not allowed: give a probability from 0.5 to 0.999.")
    return level


def _tables(name: str, doc: dict[str, Any]) -> list[Any]:
    entries = doc[name]
    if not isinstance(entries, list) or not entries:
        raise ParameterError(f"{name} = {entries!r:.80} has the wrong type: expected one or more [[{name}]] tables.")
    return entries


def load_fit_spec(path: str | Path) -> FitSpec:
    """Read a fit spec file (``config`` and data ``file`` paths are relative to it)."""
    path = Path(path)
    return parse_fit_spec(read_toml(path)[1], str(path), path.parent)


