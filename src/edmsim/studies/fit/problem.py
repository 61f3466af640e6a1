"""The fit problem of ``edmsim fit``: the search space, the weighted residuals the
simulations give, the budget of evaluations and the local least squares (lmfit); its
Jacobian's covariance. :mod:`~edmsim.studies.fit.traces` fits with it,
:mod:`~edmsim.studies.fit.design` suggests the next experiment from it."""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import lmfit  # type: ignore[import-untyped]
import numpy as np

from edmsim.config.blocks import SystemParams
from edmsim.errors import ParameterError, SimulationError
from edmsim.simulation.experiments import Model, simulate
from edmsim.studies.fit.spec import COMMAND, DataSet, FitSpec

JACOBIAN_STEP = 1e-3
"""Finite-difference step of the Jacobian, absolute in the unit cube of the ranges."""
STEP_DISAGREEMENT = 0.1
"""Relative difference of a Jacobian column between steps ``h`` and ``h / 2`` above which it is unreliable."""
NULL_SINGULAR_VALUE = 1e-8
"""Singular values of the Jacobian below this fraction of the largest span directions the data do not see."""
IDENTIFIABLE_RELATIVE_WIDTH = 1.0
"""An identifiable parameter's interval is at most this multiple of its value wide (about ±50 %)."""
IDENTIFIABLE_RANGE_FRACTION = 0.5
"""... and at most this fraction of its search range (search coordinates) wide."""
SCREEN_FACTOR = 4
"""The global stage screens ``SCREEN_FACTOR * refine`` of its starts by short fits."""
_FAILED_RESIDUAL = 1e3
"""Weighted residual of every sample of a run that fails (or of a point the parameter rules refuse)."""
_FIT_EVALUATIONS = 40
"""Residual evaluations (the Jacobians aside) of one local fit, and of one profile fit."""
_SCREEN_EVALUATIONS = 6
"""Residual evaluations of a short fit that screens a start of the global stage."""
_TOLERANCE = 1e-6
"""Relative tolerance on χ² and on the parameters of every local fit."""
_PROFILE_STEPS = 25
"""Steps of ``conf_interval``'s walk away from the optimum before it gives a side up as open."""
_IMPROVEMENT = 0.1
"""A profile point this much below the optimum's χ² (times the noise scale) restarts least squares."""
_RESTARTS = 2
"""Restarts from a profile point at most."""
_CACHE = 512
"""Evaluations kept (by point), so that a point the optimisers ask for again costs nothing."""


class _BudgetExhausted(Exception):
    """``max_evaluations`` is spent."""


@dataclass
class _Budget:
    """Model evaluations allowed (``limit``), spent (``used``), and the ``ceiling`` the current
    stage may reach (below the limit while the step check's evaluations are held back)."""

    limit: int
    ceiling: int
    used: int = 0

    def take(self, count: int) -> None:
        if self.used + count > self.ceiling:
            raise _BudgetExhausted
        self.used += count


# --- the model of the data --------------------------------------------------------------------------
def simulate_data_set(params: SystemParams, data: DataSet, model: Model) -> dict[str, np.ndarray]:
    """The model's values of ``data``'s fitted signals at its times: its experiment run with
    ``params`` and the data set's own ``set`` values (the ``command`` experiment: the drive
    under the recorded command, held from each row to the next)."""
    run_params = params.with_values(data.changes)
    if data.experiment == COMMAND:
        return _command_run(run_params, data, model)
    run = simulate(run_params, data.experiment, model)
    return {s: np.interp(data.time_s, run.time_s, run[s]) for s in data.signals}


def _command_run(params: SystemParams, data: DataSet, model: Model) -> dict[str, np.ndarray]:
    from edmsim.simulation.stepping import Stepper

    assert data.command_v is not None  # the spec parser reads it for every command data set
    stepper = Stepper(params, "servo", control_period_s=float(data.time_s[1]), model=model)
    index = [stepper.system.signal_names.index(s) for s in data.signals]
    out = np.empty((data.time_s.size, len(index)))
    out[0] = stepper.row[index]
    for k, command in enumerate(data.command_v[:-1]):
        stepper.advance(float(command))
        out[k + 1] = stepper.row[index]
    return {s: out[:, j] for j, s in enumerate(data.signals)}


class _Problem:
    """Weighted residuals of ``data`` at points ``u`` of the unit cube of ``spec``'s ranges,
    each point simulated once (the budget counts it), in parallel on ``pool``."""

    def __init__(
        self, spec: FitSpec, data: Sequence[DataSet], scales: list[dict[str, float]], budget: _Budget,
        pool: ThreadPoolExecutor,
    ) -> None:
        self.spec, self.data, self.budget, self.pool = spec, tuple(data), budget, pool
        self.low = np.array([b.to_search(b.low) for b in spec.parameters])
        self.high = np.array([b.to_search(b.high) for b in spec.parameters])
        self.n = len(spec.parameters)
        self.slices: list[tuple[int, str, slice]] = []
        offset = 0
        for k, d in enumerate(self.data):
            for s in d.signals:
                self.slices.append((k, s, slice(offset, offset + d.time_s.size)))
                offset += d.time_s.size
        self.m = offset
        self._cache: dict[bytes, np.ndarray] = {}
        self.set_scales(scales)

    def set_scales(self, scales: list[dict[str, float]]) -> None:
        """Weight each signal by ``scales[data set][signal]`` (its noise level)."""
        self.scales = [dict(s) for s in scales]
        self.weights = np.concatenate([np.full(sl.stop - sl.start, self.scales[k][s]) for k, s, sl in self.slices])
        self.lowest: tuple[float, np.ndarray | None] = (math.inf, None)

    def search(self, u: np.ndarray) -> np.ndarray:
        """Search coordinates of unit-cube point ``u``."""
        return self.low + np.clip(u, 0.0, 1.0) * (self.high - self.low)

    def unit(self, x: np.ndarray) -> np.ndarray:
        """Unit-cube point of search coordinates ``x``."""
        return np.clip((np.asarray(x, dtype=float) - self.low) / (self.high - self.low), 0.0, 1.0)

    def differences(self, points: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Model minus data (unweighted, NaN where a run failed) at each point."""
        keys = [np.asarray(p, dtype=float).tobytes() for p in points]
        found = {key: self._cache[key] for key in keys if key in self._cache}
        todo = {key: np.asarray(p, dtype=float) for key, p in zip(keys, points, strict=True) if key not in found}
        self.budget.take(len(todo))
        for key, value in zip(todo, self.pool.map(self._simulate, todo.values()), strict=True):
            while len(self._cache) >= _CACHE:
                del self._cache[next(iter(self._cache))]
            self._cache[key] = found[key] = value
        return [found[key] for key in keys]

    def _simulate(self, u: np.ndarray) -> np.ndarray:
        try:
            params = self.spec.candidate(self.search(u))
        except ParameterError:  # a combination the parameter rules refuse
            return np.full(self.m, math.nan)
        parts = []
        for d in self.data:
            try:
                model = simulate_data_set(params, d, self.spec.model)
            except SimulationError:
                parts += [np.full(d.time_s.size, math.nan) for _ in d.signals]
                continue
            parts += [model[s] - y for s, y in d.signals.items()]
        return np.concatenate(parts)

    def residuals(self, points: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Weighted residuals at each point (a failed run's samples count ``_FAILED_RESIDUAL``)."""
        out = []
        for p, diff in zip(points, self.differences(points), strict=True):
            r = np.where(np.isnan(diff), _FAILED_RESIDUAL, diff / self.weights)
            chi2 = float(r @ r)
            if chi2 < self.lowest[0]:
                self.lowest = (chi2, np.clip(np.asarray(p, dtype=float), 0.0, 1.0))
            out.append(r)
        return out

    def residual(self, u: np.ndarray) -> np.ndarray:
        """Weighted residuals at ``u``."""
        return self.residuals([u])[0]

    def jacobian(self, u: np.ndarray, step: float, *, central: bool = False,
                 columns: Sequence[int] | None = None) -> np.ndarray:
        """Finite-difference Jacobian of the weighted residuals at ``u`` with the absolute
        ``step``: central where the step fits inside the cube (if ``central``), else one-sided
        towards the inside; only ``columns`` if given."""
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        points, plan = [u], []
        for k in range(self.n) if columns is None else columns:
            e = np.zeros(self.n)
            e[k] = step
            if central and step <= u[k] <= 1.0 - step:
                plan.append((len(points), len(points) + 1, 2.0 * step))
                points += [u + e, u - e]
            else:
                h = step if u[k] + step <= 1.0 else -step
                plan.append((len(points), 0, h))
                points.append(np.clip(u + np.sign(h) * e, 0.0, 1.0))
        r = self.residuals(points)
        return np.column_stack([(r[a] - r[b]) / h for a, b, h in plan])


# --- lmfit in the unit cube ----------------------------------------------------------------------------
class _Minimizer(lmfit.Minimizer):  # type: ignore[misc]  # lmfit has no type information
    """lmfit's ``Minimizer`` whose ``leastsq``, what ``conf_interval`` re-fits with, is its
    ``least_squares`` (SciPy's trust-region reflective), as the main fit's (see the module
    docstring)."""

    def leastsq(self, params: Any = None, max_nfev: int | None = None, **kws: Any) -> Any:
        """The trust-region fit, with lmfit's result."""
        return self.least_squares(params, max_nfev, **kws)


def _parameters(u: np.ndarray) -> Any:
    """lmfit parameters ``u0 ...`` holding ``1 + u`` in ``[1, 2]``."""
    params = lmfit.Parameters()
    for k, v in enumerate(u):
        params.add(f"u{k}", value=1.0 + float(np.clip(v, 0.0, 1.0)), min=1.0, max=2.0)
    return params


def _unit_of(params: Any, n: int) -> np.ndarray:
    return np.clip(np.array([params[f"u{k}"].value - 1.0 for k in range(n)]), 0.0, 1.0)


def _minimizer(problem: _Problem, u: np.ndarray) -> Any:
    """An lmfit ``Minimizer`` of ``problem``'s residuals from ``u``, with our Jacobian."""
    n = problem.n

    def residual(params: Any) -> np.ndarray:
        return problem.residual(_unit_of(params, n))

    def jacobian(params: Any) -> np.ndarray:
        vary = [k for k in range(n) if params[f"u{k}"].vary]
        return problem.jacobian(_unit_of(params, n), JACOBIAN_STEP, columns=vary)

    return _Minimizer(
        residual, _parameters(u), Dfun=jacobian, max_nfev=_FIT_EVALUATIONS, scale_covar=False,
        ftol=_TOLERANCE, xtol=_TOLERANCE,
    )


@dataclass
class _Local:
    """A local least-squares fit: its end point, χ², and lmfit's minimizer and result."""

    u: np.ndarray
    chi2: float
    minimizer: Any
    result: Any


def _local_fit(problem: _Problem, u0: np.ndarray, evaluations: int = 0) -> _Local:
    """Least squares from ``u0``; ``evaluations`` caps its residual evaluations (the
    Jacobians aside) below ``_FIT_EVALUATIONS``."""
    minimizer = _minimizer(problem, u0)
    if evaluations:
        minimizer.max_nfev = evaluations
    with np.errstate(all="ignore"):
        result = minimizer.least_squares()
    u = _unit_of(result.params, problem.n)
    r = problem.residual(u)
    return _Local(u, float(r @ r), minimizer, result)


# --- the results ---------------------------------------------------------------------------------------
def _covariance(jac: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """``s² (JᵀJ)⁻¹`` from the singular values (unseen directions: infinite variances) and
    the singular values."""
    n = jac.shape[1]
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    null = sv < NULL_SINGULAR_VALUE * sv[0] if sv.size and sv[0] > 0 else np.ones(n, dtype=bool)
    kept = ~null
    cov = scale * (vt[kept].T / sv[kept] ** 2) @ vt[kept]
    seen_null = np.any(np.abs(vt[null]) > 0.1, axis=0) if null.any() else np.zeros(n, dtype=bool)
    variance = np.where(seen_null, math.inf, np.diag(cov))
    cov[np.diag_indices(n)] = variance
    return cov, sv


def _slope(spec: FitSpec, problem: _Problem, k: int, value: float) -> float:
    """d value / d u of parameter ``k`` at ``value``."""
    b = spec.parameters[k]
    return float((problem.high[k] - problem.low[k]) * (math.log(10.0) * value if b.log else 1.0))
