"""Calibrate parameters to measured traces or to target metrics: ``edmsim fit SPEC.toml``.

A spec names the parameters to estimate (``[parameters]``: a range ``{ low, high [, scale =
"log"] }`` is free and starts from the base value, ``{ value = ... }`` is fixed) and either

* ``[[data]]``, measured traces (CSV or Parquet with a time column and signal columns named
  as edmsim's signals, one table per experiment): nonlinear least squares on the signals,
  each scaled by its noise. The noise of a signal is ``sigma`` if the spec gives it, else it
  is estimated: a first fit weights each signal by its spread, a second by the RMS of its
  own residuals (feasible weighted least squares). The linearised covariance is

  .. math:: \\operatorname{cov}(\\hat\\theta) = s^2 (J^T J)^{-1}, \\qquad s^2 = \\frac{r^T r}{m - n},

  with ``J`` the Jacobian of the weighted residuals ``r`` (``m`` samples, ``n`` free
  parameters) at the optimum, from which come the standard errors and the correlation
  matrix. The singular values of ``J`` show how well the data fix each direction; a
  parameter is flagged as not identifiable when its standard error exceeds half its value
  or a quarter of its search range, or when it lies in a direction with a singular value
  below ``1e-8`` of the largest.
* ``[[target]]``, target metrics and inequalities over runs of the paper's experiments
  (``"edm.nonlinear.time_to_level_s / edm.linear.time_to_level_s"`` with ``near = 9``,
  ``low = 4.5``, ``high = 18``): SciPy's ``differential_evolution`` with every generation
  run through the batch kernel (``tune``'s :func:`~edmsim.analysis.tune.evolve`); the
  cost is the sum over targets of ``weight * (violation**2 + 0.01 * nearness**2)``, both in
  decades (``log10`` of the value over its violated bound or over ``near``), so that the
  bounds come first and ``near`` only ranks candidates that meet them. Every candidate is
  kept: the feasibility table says how often each target, and each pair of targets,
  held; the sensitivity table gives the Spearman rank correlation of each target with each
  parameter over all candidates.

Why SciPy rather than lmfit: ``least_squares`` (trust-region reflective, with bounds) and
``differential_evolution`` are what lmfit itself wraps; SciPy is already a core dependency,
and the covariance, correlations and singular values are a few lines from the Jacobian
that ``least_squares`` returns, while lmfit would add a dependency for its parameter
objects, which the spec's ``[parameters]`` table already provides.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from ..batch import simulate_batch
from ..config import read_toml, to_toml
from ..experiments import EXPERIMENTS, Model, experiment_spec, simulate
from ..metrics import metric_names
from ..params import ParameterError, SystemParams, block_fields
from ..result import SimulationError, SimulationResult, write_atomic, write_json
from ..units import display
from .tune import Bound, _bound, _integer, _number, _spec_model_and_base, _spec_table, _value, evolve

__all__ = [
    "DataSet",
    "FitSpec",
    "Target",
    "TargetFit",
    "TraceFit",
    "fit_targets",
    "fit_traces",
    "load_fit_spec",
    "parse_fit_spec",
    "run_fit",
]

UNIDENTIFIABLE_RELATIVE_ERROR = 0.5
"""A free parameter whose standard error exceeds this fraction of its value is not identifiable."""
UNIDENTIFIABLE_RANGE_FRACTION = 0.25
"""... or whose standard error exceeds this fraction of its search range (search coordinates)."""
NULL_SINGULAR_VALUE = 1e-8
"""Singular values of the Jacobian below this fraction of the largest span directions the data do not see."""
NEAR_WEIGHT = 0.01
"""Weight of a target's distance from ``near`` against its bound violations (both in decades)."""
MISSING_VIOLATION = 10.0
"""The violation (decades) of a target value that cannot be computed (a failed run, 0/0)."""
_FAILED_RESIDUAL = 1e3
"""Weighted residual of every sample of a run that fails during a fit."""


# --- the spec -----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DataSet:
    """One measured experiment: its trace table, which signals to fit, their noise (``None``:
    estimated) and the values of its own run (``changes``, dotted paths)."""

    source: str
    experiment: str
    time_s: np.ndarray = field(repr=False)
    signals: dict[str, np.ndarray] = field(repr=False)
    sigma: dict[str, float | None]
    changes: dict[str, Any]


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
    max_evaluations: int = 200

    @property
    def mode(self) -> Literal["traces", "targets"]:
        """``"traces"`` (least squares on ``data``) or ``"targets"`` (differential evolution)."""
        return "traces" if self.data else "targets"

    times: dict[str, str] = field(default_factory=dict)
    """Free parameters searched as a factor of another parameter's value (path -> that path)."""

    def start(self) -> np.ndarray:
        """The start point in search coordinates: the base values, clipped into the ranges."""
        return np.array([b.to_search(min(max(self._base_value(b.path), b.low), b.high)) for b in self.parameters])

    def _base_value(self, path: str) -> float:
        value = _value(self.base, path)
        return value / _value(self.base, self.times[path]) if path in self.times else value

    def values(self, x: Sequence[float] | np.ndarray) -> dict[str, float]:
        """The parameter values of search point ``x`` (a ``times`` factor multiplied out)."""
        searched = {b.path: b.from_search(v) for b, v in zip(self.parameters, x, strict=True)}
        plain = {p: v for p, v in searched.items() if p not in self.times}
        return plain | {p: searched[p] * plain.get(of, _value(self.base, of)) for p, of in self.times.items()}

    def candidate(self, x: Sequence[float] | np.ndarray) -> SystemParams:
        """The parameter set of search point ``x``."""
        return self.base.with_values(self.values(x))


def _read_table(path: Path) -> pd.DataFrame:
    try:
        if path.suffix.lower() == ".parquet":
            return pd.read_parquet(path)
        if path.suffix.lower() == ".csv":
            return pd.read_csv(path)
    except (OSError, ValueError) as err:
        raise ParameterError(f"cannot read the trace table ({err}).") from None
    raise ParameterError(
        f"the trace table must be a .csv or .parquet file, not {path.suffix or 'a file without suffix'!r}."
    )


def _data_set(k: int, entry: Any, root: Path, base: SystemParams) -> DataSet:
    name = f"data[{k}]"
    allowed = {"file", "experiment", "signals", "time_column", "sigma", "set"}
    if not isinstance(entry, dict) or set(entry) - allowed or "file" not in entry:
        raise ParameterError(
            f"{name} must be a table with 'file' and the optional keys {', '.join(sorted(allowed - {'file'}))}."
        )
    experiment = entry.get("experiment", "servo")
    if experiment not in EXPERIMENTS:
        raise ParameterError(
            f"{name}.experiment = {experiment!r} is unknown: choose one of {', '.join(map(repr, EXPERIMENTS))}."
        )
    if not isinstance(entry["file"], str):
        raise ParameterError(
            f"{name}.file = {entry['file']!r} has the wrong type: expected a path to a .csv or .parquet file."
        )
    path = root / entry["file"]
    try:
        table = _read_table(path)
    except ParameterError as err:
        raise ParameterError(f"{name}.file = {entry['file']!r}: {err}") from None
    time_column = entry.get("time_column", "time_s")
    signals = entry.get("signals")
    if not isinstance(signals, list) or not signals or not all(isinstance(s, str) for s in signals):
        raise ParameterError(
            f"{name}.signals = {signals!r} is not allowed: list the signal columns to fit, "
            "e.g. ['electrode_position_m']."
        )
    known = set(_signal_names(experiment, base.controller.kind))
    for s in signals:
        if s not in known:
            raise ParameterError(
                f"{name}.signals: {s!r} is not a signal of the {experiment!r} experiment; "
                f"choose from {', '.join(sorted(known))}."
            )
    for column in (time_column, *signals):
        if column not in table.columns:
            raise ParameterError(
                f"{name}: {path.name} has no column {column!r}; it has {', '.join(map(str, table.columns))}."
            )
    columns = {c: table[c].to_numpy(dtype=float) for c in (time_column, *signals)}
    for c, values in columns.items():
        if values.size < 2 or not np.all(np.isfinite(values)):
            raise ParameterError(f"{name}: column {c!r} of {path.name} must hold at least 2 finite numbers.")
    time = columns.pop(time_column)
    if np.any(np.diff(time) <= 0.0) or time[0] < 0.0:
        raise ParameterError(f"{name}: column {time_column!r} of {path.name} must increase strictly from t >= 0.")
    changes = entry.get("set", {})
    if not isinstance(changes, dict):
        raise ParameterError(f"{name}.set = {changes!r} has the wrong type: expected a table of dotted paths.")
    try:
        run = base.with_values(changes)
    except ParameterError as err:
        raise ParameterError(f"{name}.set: {err}") from None
    duration = experiment_spec(experiment).duration_s(run)
    if time[-1] > duration * (1.0 + 1e-9):
        raise ParameterError(
            f"{name}: the data run to t = {time[-1]:g} s, beyond the experiment's duration of {duration:g} s; "
            "set it in [base] or the data set's 'set'."
        )
    sigma_entry = entry.get("sigma", {})
    if not isinstance(sigma_entry, dict) or set(sigma_entry) - set(signals):
        raise ParameterError(
            f"{name}.sigma = {sigma_entry!r} is not allowed: give a noise level (SI) for some of its signals."
        )
    sigma = {
        s: (_number(f"{name}.sigma.{s}", sigma_entry[s], positive=True) if s in sigma_entry else None) for s in signals
    }
    return DataSet(str(path), experiment, time, columns, sigma, dict(changes))


def _signal_names(experiment: str, controller: str) -> tuple[str, ...]:
    from ..experiments import system_for

    return tuple(system_for(experiment, controller).signal_names)


def _target(k: int, entry: Any) -> Target:
    name = f"target[{k}]"
    allowed = {"value", "claim", "low", "high", "near", "tolerance", "weight", "group", "constraint"}
    if not isinstance(entry, dict) or set(entry) - allowed or "value" not in entry:
        raise ParameterError(
            f"{name} must be a table with 'value' and the optional keys {', '.join(sorted(allowed - {'value'}))}."
        )
    value = entry["value"]
    match = _EXPRESSION.match(value) if isinstance(value, str) else None
    if match is None:
        raise ParameterError(
            f"{name}.value = {value!r} is not allowed: write EXPERIMENT.MODEL.METRIC, abs(...) of it, "
            "or a ratio of two, "
            "e.g. 'edm.nonlinear.time_to_level_s / edm.linear.time_to_level_s'."
        )
    groups = match.groups()
    terms: list[tuple[bool, str, Model, str]] = []
    for g in (groups[:5], groups[5:]):
        if g[1] is None:
            continue
        if bool(g[0]) != bool(g[4]):
            raise ParameterError(f"{name}.value = {value!r} has unbalanced parentheses.")
        experiment, model, metric = g[1], g[2], g[3]
        spec = EXPERIMENTS.get(experiment)
        if spec is None:
            raise ParameterError(
                f"{name}.value: experiment {experiment!r} is unknown; "
                f"choose one of {', '.join(map(repr, EXPERIMENTS))}."
            )
        known = (*metric_names(spec.tracked_unit, spec.velocity_unit, level=spec.level is not None), *_EXTRA_METRICS)
        if metric not in known:
            raise ParameterError(
                f"{name}.value: {metric!r} is not a metric of the {experiment!r} runs; choose from {', '.join(known)}."
            )
        terms.append((g[0] is not None, experiment, "linear" if model == "linear" else "nonlinear", metric))
    bounds = {
        key: _number(f"{name}.{key}", entry[key], positive=True) for key in ("low", "high", "near") if key in entry
    }
    if not bounds:
        raise ParameterError(
            f"{name} needs 'low', 'high' or 'near' (each a number > 0; write a difference as a ratio)."
        )
    if "low" in bounds and "high" in bounds and bounds["low"] > bounds["high"]:
        raise ParameterError(f"{name}: low = {bounds['low']!r} is not allowed above high = {bounds['high']!r}.")
    claim = entry.get("claim", value)
    if not isinstance(claim, str):
        raise ParameterError(f"{name}.claim = {claim!r} has the wrong type: expected a sentence.")
    return Target(
        value=value,
        terms=tuple(terms),
        claim=claim,
        low=bounds.get("low"),
        high=bounds.get("high"),
        near=bounds.get("near"),
        tolerance=_number(f"{name}.tolerance", entry.get("tolerance", 0.05), positive=True),
        weight=_number(f"{name}.weight", entry.get("weight", 1.0), positive=True),
        groups=_groups(f"{name}.group", entry.get("group", claim)),
        constraint=_flag(f"{name}.constraint", entry.get("constraint", False)),
    )


def _groups(name: str, value: Any) -> tuple[str, ...]:
    names = [value] if isinstance(value, str) else value
    if not isinstance(names, list) or not names or not all(isinstance(g, str) and g for g in names):
        raise ParameterError(f"{name} = {value!r} has the wrong type: expected a name or a list of names.")
    return tuple(names)


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ParameterError(f"{name} = {value!r} has the wrong type: expected true or false.")
    return value


def parse_fit_spec(doc: dict[str, Any], source: str = "fit spec", root: Path | str = ".") -> FitSpec:
    """A :class:`FitSpec` from a parsed TOML document: ``[fit]``, ``[parameters]``, optional
    ``[base]``, and ``[[data]]`` or ``[[target]]``; every error is one sentence."""
    try:
        unknown = set(doc) - {"fit", "parameters", "base", "data", "target"}
        if unknown:
            raise ParameterError(f"unknown table {sorted(unknown)[0]!r}; allowed: fit, parameters, base, data, target.")
        f = _spec_table(doc, "fit", {"preset", "config", "model", "generations", "population", "seed",
                                     "max_evaluations"})
        model, base = _spec_model_and_base("fit", f, root)
        base = base.with_values(doc.get("base", {}))
        free, fixed, times = [], {}, {}
        for path, entry in doc.get("parameters", {}).items():
            if isinstance(entry, dict) and set(entry) == {"value"}:
                fixed[path] = _number(f"parameters.{path}.value", entry["value"])
            else:
                if isinstance(entry, dict) and "times" in entry:
                    entry = dict(entry)
                    of = entry.pop("times")
                    if (
                        of == path
                        or not isinstance(of, str)
                        or of in times
                        or of.partition(".")[2] not in block_fields(of.partition(".")[0])
                    ):
                        raise ParameterError(
                            f"parameters.{path}.times = {of!r} is not allowed: name another numeric parameter, "
                            'e.g. times = "friction.coulomb_torque_nm".'
                        )
                    times[path] = of
                free.append(_bound(path, entry, base))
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
            generations=_integer("fit.generations", f.get("generations", 20), 1, 10_000),
            population=_integer("fit.population", f.get("population", 8), 2, 1000),
            seed=_integer("fit.seed", f.get("seed", 0), 0, 2**63 - 1),
            max_evaluations=_integer("fit.max_evaluations", f.get("max_evaluations", 200), 1, 1_000_000),
        )
    except ParameterError as err:
        raise ParameterError(f"{source}: {err}") from None


def _tables(name: str, doc: dict[str, Any]) -> list[Any]:
    entries = doc[name]
    if not isinstance(entries, list) or not entries:
        raise ParameterError(f"{name} must be one or more [[{name}]] tables.")
    return entries


def load_fit_spec(path: str | Path) -> FitSpec:
    """Read a fit spec file (``config`` and data ``file`` paths are relative to it)."""
    path = Path(path)
    return parse_fit_spec(read_toml(path)[1], str(path), path.parent)


# --- traces: least squares ----------------------------------------------------------------------------
@dataclass(frozen=True)
class TraceFit:
    """Estimates from traces: values, standard errors (SI; of the factor for a ``times``
    parameter), correlation matrix and singular values of the weighted Jacobian (in the
    search coordinates scaled to the unit cube of the ranges), the identifiability flags,
    the noise level of each signal and the fitted runs."""

    spec: FitSpec
    best: SystemParams
    values: dict[str, float]
    standard_errors: dict[str, float]
    correlation: np.ndarray
    singular_values: np.ndarray
    identifiable: dict[str, bool]
    at_bound: dict[str, bool]
    noise: list[dict[str, float]]
    cost: float
    evaluations: int
    message: str
    runs: list[SimulationResult] = field(repr=False)


def _unit(spec: FitSpec, u: np.ndarray) -> list[float]:
    """Search coordinates from the unit cube of the ranges."""
    return [
        b.to_search(b.low) + ui * (b.to_search(b.high) - b.to_search(b.low))
        for b, ui in zip(spec.parameters, u, strict=True)
    ]


def _run(params: SystemParams, data: DataSet, model: Model) -> SimulationResult:
    return simulate(params.with_values(data.changes), data.experiment, model)


def fit_traces(spec: FitSpec) -> TraceFit:
    """Least squares of ``spec.parameters`` on ``spec.data`` (see the module docstring)."""
    from scipy.optimize import least_squares

    n = len(spec.parameters)
    lo = np.array([b.to_search(b.low) for b in spec.parameters])
    hi = np.array([b.to_search(b.high) for b in spec.parameters])
    spread = [{s: float(np.std(y)) or 1.0 for s, y in d.signals.items()} for d in spec.data]
    scales = [{s: d.sigma[s] or spread[k][s] for s in d.signals} for k, d in enumerate(spec.data)]
    evaluations = 0

    def residuals(u: np.ndarray) -> np.ndarray:
        nonlocal evaluations
        evaluations += 1
        try:
            params = spec.candidate(_unit(spec, u))
        except ParameterError:  # a combination the parameter rules refuse
            return np.full(sum(d.time_s.size * len(d.signals) for d in spec.data), _FAILED_RESIDUAL)
        parts = []
        for k, d in enumerate(spec.data):
            try:
                run = _run(params, d, spec.model)
            except SimulationError:
                parts += [np.full(d.time_s.size, _FAILED_RESIDUAL) for _ in d.signals]
                continue
            parts += [(np.interp(d.time_s, run.time_s, run[s]) - y) / scales[k][s] for s, y in d.signals.items()]
        return np.concatenate(parts)

    u = np.clip((spec.start() - lo) / (hi - lo), 0.0, 1.0)

    def solve(start: np.ndarray) -> Any:
        return least_squares(
            residuals,
            start,
            bounds=(np.zeros(n), np.ones(n)),
            x_scale=1.0,
            diff_step=np.full(n, 1e-4),
            method="trf",
            max_nfev=spec.max_evaluations,
        )

    result = solve(u)
    if any(d.sigma[s] is None for d in spec.data for s in d.signals):  # reweight by each signal's own residual RMS
        offset = 0
        for k, d in enumerate(spec.data):
            for s in d.signals:
                part = result.fun[offset : offset + d.time_s.size] * scales[k][s]
                offset += d.time_s.size
                if d.sigma[s] is None:
                    scales[k][s] = float(np.sqrt(np.mean(part**2))) or scales[k][s]
        result = solve(result.x)
    jac, r = np.asarray(result.jac), np.asarray(result.fun)
    m = r.size
    s2 = float(r @ r) / max(m - n, 1)
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    null = sv < NULL_SINGULAR_VALUE * sv[0] if sv.size and sv[0] > 0 else np.ones(n, dtype=bool)
    kept = ~null
    cov_u = s2 * (vt[kept].T / sv[kept] ** 2) @ vt[kept]
    se_u = np.sqrt(np.diag(cov_u))
    seen_null = np.any(np.abs(vt[null]) > 0.1, axis=0) if null.any() else np.zeros(n, dtype=bool)
    se_u = np.where(seen_null, math.inf, se_u)
    with np.errstate(divide="ignore", invalid="ignore"):
        correlation = cov_u / np.outer(se_u, se_u)
    np.fill_diagonal(correlation, 1.0)
    x = np.array(_unit(spec, result.x))
    values, errors, identifiable, at_bound = {}, {}, {}, {}
    for k, b in enumerate(spec.parameters):
        value = b.from_search(float(x[k]))
        slope = (hi[k] - lo[k]) * (math.log(10.0) * value if b.log else 1.0)  # d value / d u
        values[b.path], errors[b.path] = value, float(se_u[k] * abs(slope))
        identifiable[b.path] = bool(
            math.isfinite(se_u[k])
            and se_u[k] <= UNIDENTIFIABLE_RANGE_FRACTION
            and errors[b.path] <= UNIDENTIFIABLE_RELATIVE_ERROR * abs(value)
        )
        at_bound[b.path] = bool(result.active_mask[k] != 0)
    best = spec.candidate(x)
    runs = [_run(best, d, spec.model) for d in spec.data]
    noise = [{s: scales[k][s] for s in d.signals} for k, d in enumerate(spec.data)]
    return TraceFit(
        spec,
        best,
        values,
        errors,
        correlation,
        sv,
        identifiable,
        at_bound,
        noise,
        float(result.cost),
        evaluations,
        str(result.message),
        runs,
    )


def plot_trace_fit(fit: TraceFit) -> Any:
    """Data (points) and fitted run (line) of every fitted signal, stacked, in display units."""
    from ..plotting import _pyplot

    plt = _pyplot()
    panels = [(d, run, s) for d, run in zip(fit.spec.data, fit.runs, strict=True) for s in d.signals]
    fig, axes = plt.subplots(
        len(panels), 1, squeeze=False, layout="constrained", figsize=(7.5, 1.4 + 2.3 * len(panels))
    )
    for ax, (d, run, s) in zip(axes[:, 0], panels, strict=True):
        time = display("time_s", d.time_s)
        shown = display(s, np.concatenate([d.signals[s], run[s]]))
        ax.plot(
            d.time_s * time.scale,
            d.signals[s] * shown.scale,
            ".",
            ms=2.5,
            color="0.45",
            label=f"data ({Path(d.source).name})",
        )
        ax.plot(run.time_s * time.scale, run[s] * shown.scale, lw=1.5, color="C3", label=f"fit ({run.model} model)")
        ax.set_xlim(0.0, d.time_s[-1] * time.scale)
        ax.set_xlabel(time.axis_label)
        ax.set_ylabel(shown.axis_label)
        ax.set_title(f"{d.experiment}: {shown.label}", fontsize="medium")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    fig.suptitle("edmsim fit: fitted run against the data")
    return axes[0, 0]


# --- targets: differential evolution ------------------------------------------------------------------
@dataclass(frozen=True)
class TargetFit:
    """The best candidate for the targets, and every candidate evaluated (``history``:
    parameter values, each target's value and whether it held, cost, generation)."""

    spec: FitSpec
    best: SystemParams
    best_values: dict[str, float]
    best_cost: float
    history: pd.DataFrame
    feasible: bool

    def target_values(self, row: int | None = None) -> list[float]:
        """Each target's value for candidate ``row`` of the history (default: the best)."""
        k_row = int(np.argmin(self.history["cost"].to_numpy())) if row is None else row
        return [float(self.history[f"value_{k}"].to_numpy()[k_row]) for k in range(len(self.spec.targets))]

    def feasibility(self) -> pd.DataFrame:
        """Per target: how often it held over all candidates, whether it holds at the best,
        its value there, and with how many candidates it held together with each other target."""
        held = self.history[[f"holds_{k}" for k in range(len(self.spec.targets))]].to_numpy(dtype=bool)
        best = self.target_values()
        rows = []
        for k, t in enumerate(self.spec.targets):
            row: dict[str, Any] = {
                "target": t.claim,
                "held (% of candidates)": 100.0 * float(held[:, k].mean()),
                "value at best": best[k],
                "bounds": _bounds_text(t),
                "holds at best": t.holds(best[k]),
            }
            for j in range(len(self.spec.targets)):
                row[f"with {j + 1}"] = int(np.sum(held[:, k] & held[:, j]))
            rows.append(row)
        return pd.DataFrame(rows, index=pd.RangeIndex(1, len(rows) + 1, name="#"))

    def held(self) -> pd.DataFrame:
        """Per candidate (rows) and group (columns): whether every target of the group held."""
        groups: dict[str, list[str]] = {}
        for k, t in enumerate(self.spec.targets):
            for g in t.groups:
                groups.setdefault(g, []).append(f"holds_{k}")
        return pd.DataFrame({g: self.history[cols].all(axis=1) for g, cols in groups.items()})

    def admissible(self) -> np.ndarray:
        """Which candidates meet every ``constraint`` target."""
        cols = [f"holds_{k}" for k, t in enumerate(self.spec.targets) if t.constraint]
        return self.history[cols].all(axis=1).to_numpy(dtype=bool) if cols else np.ones(len(self.history), dtype=bool)

    def groups(self) -> pd.DataFrame:
        """Per group that is not a constraint: the share of candidates for which it held,
        the share among the admissible ones, and the groups it never held together with there."""
        held, ok = self.held(), self.admissible()
        names = [str(g) for g in held if not any(t.constraint for t in self.spec.targets if g in t.groups)]
        rows = []
        for g in names:
            never = [h for h in names if h != g and not (held[g].to_numpy()[ok] & held[h].to_numpy()[ok]).any()]
            rows.append(
                {
                    "group": g,
                    "held (% of candidates)": 100.0 * float(held[g].mean()),
                    "held (% of admissible)": 100.0 * float(held[g].to_numpy()[ok].mean()) if ok.any() else math.nan,
                    "never together with (admissible)": ", ".join(never) or "—",
                }
            )
        return pd.DataFrame(rows, index=pd.RangeIndex(1, len(rows) + 1, name="#"))

    def sensitivity(self) -> pd.DataFrame:
        """Spearman rank correlation of each target's value (rows) with each parameter
        (columns) over every candidate whose value is finite."""
        from scipy.stats import spearmanr

        rows = {}
        for k, t in enumerate(self.spec.targets):
            values = self.history[f"value_{k}"].to_numpy(dtype=float)
            ok = np.isfinite(values)
            row = {}
            for b in self.spec.parameters:
                x = self.history[b.path].to_numpy(dtype=float)[ok]
                row[b.path] = (
                    float(spearmanr(x, values[ok]).statistic) if ok.sum() > 2 and np.ptp(values[ok]) > 0 else math.nan
                )
            rows[t.claim] = row
        return pd.DataFrame.from_dict(rows, orient="index")


def _bounds_text(t: Target) -> str:
    parts = [
        f">= {t.low:.4g}" if t.low is not None else "",
        f"<= {t.high:.4g}" if t.high is not None else "",
        f"near {t.near:.4g}" if t.near is not None else "",
    ]
    return ", ".join(p for p in parts if p)


class _TargetEvaluator:
    """Cost of a generation: each needed (experiment, model) run through the batch kernel."""

    def __init__(self, spec: FitSpec) -> None:
        self.spec = spec
        self.runs = sorted({(e, m) for t in spec.targets for _, e, m, _ in t.terms})
        self.rows: list[dict[str, Any]] = []
        self.generation = 0

    def metrics(self, variants: list[SystemParams]) -> dict[tuple[str, Model], pd.DataFrame]:
        """Every needed run's metrics, one batch per (experiment, model)."""
        return {(experiment, model): simulate_batch(variants, experiment, model) for experiment, model in self.runs}

    def __call__(self, x_columns: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x_columns).T)  # differential_evolution gives (n_params, n_candidates)
        variants, valid, problems = [], [], {}
        for i, xi in enumerate(x):
            try:
                variants.append(self.spec.candidate(xi))
                valid.append(i)
            except ParameterError as err:  # a combination the parameter rules refuse (breakaway below Coulomb ...)
                problems[i] = str(err)
        metrics = self.metrics(variants) if variants else {}
        row_of = {i: k for k, i in enumerate(valid)}
        costs = np.empty(len(x))
        for i, xi in enumerate(x):
            if i in problems:
                values = [math.nan] * len(self.spec.targets)
            else:
                values = [t.evaluate(metrics, row_of[i]) for t in self.spec.targets]
            costs[i] = sum(
                t.weight * (t.violation(v) ** 2 + NEAR_WEIGHT * t.nearness(v) ** 2)
                for t, v in zip(self.spec.targets, values, strict=True)
            )
            self.rows.append(
                {
                    "generation": self.generation,
                    "cost": costs[i],
                    "problem": problems.get(i, ""),
                    **{b.path: b.from_search(v) for b, v in zip(self.spec.parameters, xi, strict=True)},
                    **{f"value_{k}": v for k, v in enumerate(values)},
                    **{
                        f"holds_{k}": t.holds(v) for k, (t, v) in enumerate(zip(self.spec.targets, values, strict=True))
                    },
                }
            )
        self.generation += 1
        return costs


def fit_targets(spec: FitSpec, *, progress: bool = False) -> TargetFit:
    """Differential evolution of ``spec.parameters`` on ``spec.targets`` (see the module docstring)."""
    evaluate = _TargetEvaluator(spec)
    start = spec.start()
    evaluate(start[:, None])
    evolve(
        evaluate,
        spec.parameters,
        start,
        generations=spec.generations,
        population=spec.population,
        seed=spec.seed,
        progress="fit" if progress else None,
    )
    history = pd.DataFrame(evaluate.rows)
    best = int(np.argmin(history["cost"].to_numpy()))
    best_values = spec.values([b.to_search(float(history[b.path].to_numpy()[best])) for b in spec.parameters])
    holds = history[[f"holds_{k}" for k in range(len(spec.targets))]].to_numpy(dtype=bool)
    return TargetFit(
        spec,
        spec.base.with_values(best_values),
        best_values,
        float(history["cost"].to_numpy()[best]),
        history,
        feasible=bool(holds.all(axis=1).any()),
    )


def _markdown(frame: pd.DataFrame) -> str:
    def cell(v: Any) -> str:
        if isinstance(v, (bool, np.bool_)):
            return "yes" if v else "no"
        if isinstance(v, (float, np.floating)):
            return "—" if math.isnan(v) else f"{v:.3g}"
        return str(v)

    header = [str(frame.index.name or ""), *map(str, frame.columns)]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    rows = zip(frame.index, frame.to_numpy(), strict=True)
    lines += ["| " + " | ".join([str(i), *(cell(v) for v in row)]) + " |" for i, row in rows]
    return "\n".join(lines)


def _group_section(fit: TargetFit) -> list[str]:
    """The groups table and how many groups held at once, if the spec groups or constrains."""
    if all(t.groups == (t.claim,) and not t.constraint for t in fit.spec.targets):
        return []
    ok = fit.admissible()
    names = list(fit.groups()["group"])
    counts = fit.held()[names].to_numpy()[ok].sum(axis=1)
    at_once = ", ".join(f"{k} by {int(np.sum(counts == k))}" for k in range(int(counts.max()) + 1)) if ok.any() else "—"
    return [
        "## Groups",
        "",
        f"{int(ok.sum())} of {len(ok)} candidates meet every constraint (admissible). A group holds when all its "
        "targets hold.",
        "",
        _markdown(fit.groups()),
        "",
        f"Groups held at once by the admissible candidates: {at_once}.",
        "",
    ]


def target_report(fit: TargetFit) -> str:
    """``fit.md``: the best candidate, then the feasibility and sensitivity tables."""
    spec, n = fit.spec, len(fit.history)
    all_held = fit.history[[f"holds_{k}" for k in range(len(spec.targets))]].to_numpy(dtype=bool)
    most = int(all_held.sum(axis=1).max())
    lines = [
        "# edmsim fit: targets",
        "",
        f"{n} candidates ({spec.generations} generations, population {spec.population} per parameter, "
        f"seed {spec.seed}) "
        f"over {len(spec.parameters)} parameter ranges.",
        "",
        (
            f"{int(all_held.all(axis=1).sum())} candidates meet every target."
            if fit.feasible
            else f"No candidate meets every target; the most held together is {most} of {len(spec.targets)}."
        ),
        "",
        "## Best candidate",
        "",
        *[f"- `{p}` = {v:.6g}" for p, v in fit.best_values.items()],
        "",
        "## Feasibility",
        "",
        "Per target: the share of candidates for which it held, its value at the best candidate, and in the columns "
        '"with j" the number of candidates for which it held together with target j.',
        "",
        _markdown(fit.feasibility()),
        "",
        *_group_section(fit),
        "## Sensitivity",
        "",
        "Spearman rank correlation of each target's value with each parameter over all candidates (+1: rises with it).",
        "",
        _markdown(fit.sensitivity().rename_axis("target")),
    ]
    return "\n".join(lines) + "\n"


# --- outputs ------------------------------------------------------------------------------------------
def run_fit(spec_path: str | Path, out_dir: str | Path, *, progress: bool = True) -> TraceFit | TargetFit:
    """``edmsim fit``: estimate, then write ``fitted.toml`` and ``fit.json``, and ``fit.png``
    (traces) or ``fit.md`` and ``history.parquet`` (targets) into ``out_dir``."""
    from ..plotting import save_figure

    spec = load_fit_spec(spec_path)
    out = Path(out_dir)
    doc: dict[str, Any] = {
        "mode": spec.mode,
        "model": spec.model,
        "fixed": spec.fixed,
        "ranges": {b.path: {"low": b.low, "high": b.high, "log": b.log} for b in spec.parameters},
    }
    result: TraceFit | TargetFit
    if spec.mode == "traces":
        result = fit_traces(spec)
        names = list(result.values)
        doc |= {
            "data": [
                {
                    "file": d.source,
                    "experiment": d.experiment,
                    "signals": list(d.signals),
                    "samples": int(d.time_s.size),
                    "set": d.changes,
                    "noise": result.noise[k],
                }
                for k, d in enumerate(spec.data)
            ],
            "parameters": {
                p: {
                    "value": result.values[p],
                    "times": spec.times.get(p),
                    "standard_error": result.standard_errors[p],
                    "identifiable": result.identifiable[p],
                    "at_bound": result.at_bound[p],
                }
                for p in names
            },
            "correlation": {"names": names, "matrix": result.correlation.tolist()},
            "singular_values": result.singular_values.tolist(),
            "cost": result.cost,
            "evaluations": result.evaluations,
            "message": result.message,
        }
        save_figure(plot_trace_fit(result), out / "fit.png")
    else:
        result = fit_targets(spec, progress=progress)
        write_atomic(out / "history.parquet", lambda tmp: result.history.to_parquet(tmp, index=False))
        text = target_report(result)
        write_atomic(out / "fit.md", lambda tmp: tmp.write_text(text, encoding="utf-8"))
        best = result.target_values()
        doc |= {
            "generations": spec.generations,
            "population": spec.population,
            "seed": spec.seed,
            "evaluations": len(result.history),
            "feasible": result.feasible,
            "best_values": result.best_values,
            "best_cost": result.best_cost,
            "targets": [
                {
                    "claim": t.claim,
                    "value": t.value,
                    "low": t.low,
                    "high": t.high,
                    "near": t.near,
                    "value_at_best": best[k],
                    "holds_at_best": t.holds(best[k]),
                }
                for k, t in enumerate(spec.targets)
            ],
        }
    write_atomic(out / "fitted.toml", lambda tmp: tmp.write_text(to_toml(result.best), encoding="utf-8"))
    write_json(out / "fit.json", doc)
    return result
