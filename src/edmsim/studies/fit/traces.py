"""Trace mode of ``edmsim fit``: least squares on measured traces, with a global stage before
it and uncertainty that a switched, nonconvex model can be trusted with.

**Residuals.** For each fitted signal, model minus data at the data's times, divided by the
signal's noise sigma: the spec's ``sigma``, else estimated (feasible weighted least squares: a
first local fit from the base point weights each signal by its spread, then each signal is
weighted by the RMS of its own residuals, and again at the optimum).

**Coordinates.** Every free parameter is searched in the unit cube of its range, ``u = (z -
z_low) / (z_high - z_low)`` with ``z`` the value or its ``log10`` (``scale = "log"``).

1. **Global stage.** ``starts`` Latin-hypercube points in the unit cube (SciPy's ``qmc``,
   seeded by ``seed``) are evaluated; the ``SCREEN_FACTOR * refine`` of lowest cost are
   screened by short least-squares fits (a few iterations move the steep directions, such
   as the resistance, to their valley, so that what is left of the cost ranks the basins
   of the others, such as the backlash); least squares refines the base point and the
   ``refine`` best screened fits to convergence. The refined starts *agree* when they end
   within the interval's threshold of the best χ² (``Δχ² = χ²₁(level)``, times the noise
   scale below): the report says how many did. A single basin reached from every start is evidence of the
   global optimum, not a proof; the profiles below are a second check (a profile point with
   a lower χ² than the optimum restarts least squares from there, at most twice).
2. **Local least squares**: lmfit's ``Minimizer`` with SciPy's trust-region reflective
   ``least_squares`` (bounds kept, not transformed). Its Jacobian is ours: finite
   differences with an *absolute* step ``h = JACOBIAN_STEP`` in the unit cube (forward,
   towards the inside at a bound), so that a parameter near its lower bound gets the same
   resolution as any other (SciPy's ``diff_step`` is relative to the coordinate: near 0 it
   shrinks to the solver's noise).
3. **Step check.** At the optimum the Jacobian is taken by central differences with ``h``
   and with ``h / 2``; each parameter's column difference relative to its norm is reported
   and a warning names the parameters where it exceeds ``STEP_DISAGREEMENT`` (a switch within
   the step, or solver noise: their linearised errors are not reliable).
4. **Goodness of fit.** ``χ²/dof`` with ``dof = m - n``. With every sigma given it is a test: the
   report gives its expected range (the central ``level`` range of ``χ²(dof)/dof``) and one
   warning sentence when it lies outside. With estimated sigmas it is about 1 by construction and
   tests nothing. The noise scale ``s²`` is 1 when the sigmas are given and χ²/dof is not above its
   range, else χ²/dof (the misfit widens every uncertainty below, as an F-test).
5. **Linearised standard errors** (kept, labelled as such): ``cov = s² (JᵀJ)⁻¹`` in the unit
   cube from the singular values of ``J`` (a direction with a singular value below
   ``NULL_SINGULAR_VALUE`` of the largest is unseen: infinite errors), with the correlations.
6. **Profile-likelihood intervals**: lmfit's ``conf_interval`` fixes each parameter at values
   on either side of the optimum, re-fits all others (the same trust-region least squares
   with our Jacobian) and finds where the test reaches ``level``: the χ² difference against
   ``χ²₁`` (sigmas given and a fit within its range), else lmfit's F-test. A side that never
   reaches it before the bound is *open* (reported as the range's bound). With one free
   parameter the profile is the χ² curve itself, and its ends are found by root finding.
   A parameter is **identifiable** when its interval is closed on both sides, strictly
   inside the range, no wider than ``IDENTIFIABLE_RELATIVE_WIDTH`` times the value and no
   wider than ``IDENTIFIABLE_RANGE_FRACTION`` of the range in search coordinates.
7. **Information per data set.** ``F_k = J_kᵀ J_k`` of each data set's rows: its share of
   each parameter's information (``F_k[j, j] / F[j, j]``) and the linearised standard
   error it alone would give.
8. **Budget.** ``max_evaluations`` counts every model evaluation (one simulation of every
   data set at one parameter point): the global stage, each least-squares iteration and
   every Jacobian column, the step check, the profiles and the suggested experiment. The
   step check's evaluations are held back for the end; when the rest runs out, later
   stages stop and the report says where.

**Why lmfit and SciPy together.** ``conf_interval`` is the established profile-likelihood
routine; it needs lmfit's ``Minimizer`` and ``MinimizerResult``, so the local fits go
through the same ``Minimizer`` (its ``least_squares`` method is SciPy's trust-region
reflective, with our Jacobian passed as ``Dfun``), whose result supplies χ², AIC and BIC.
``conf_interval`` re-fits with ``Minimizer.leastsq`` (MINPACK's Levenberg-Marquardt behind a
sine transform of the bounds); here that is ``least_squares`` too: the transform freezes a
parameter on its bound, and Levenberg-Marquardt stalled in the flat, rugged directions of
the friction (it left a profile point 4.6 in χ² above its minimum without moving, which
trust-region reflective reached from the same start), which made intervals too narrow.
The standard errors and correlations are computed here from the singular values of the
Jacobian rather than by lmfit's matrix inverse, which fails or returns noise when a
direction is unseen; lmfit works in the unit cube (shifted to ``[1, 2]`` so that
``conf_interval``'s first step is the linearised standard error) and knows nothing of the
physical parameters.
"""

from __future__ import annotations

import math
import os
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import lmfit  # type: ignore[import-untyped]
import numpy as np

from edmsim.config.blocks import SystemParams
from edmsim.errors import ParameterError
from edmsim.studies.fit.problem import (
    _IMPROVEMENT,
    _PROFILE_STEPS,
    _RESTARTS,
    _SCREEN_EVALUATIONS,
    IDENTIFIABLE_RANGE_FRACTION,
    IDENTIFIABLE_RELATIVE_WIDTH,
    JACOBIAN_STEP,
    NULL_SINGULAR_VALUE,
    SCREEN_FACTOR,
    STEP_DISAGREEMENT,
    _Budget,
    _BudgetExhausted,
    _covariance,
    _Local,
    _local_fit,
    _Problem,
    _slope,
    simulate_data_set,
)
from edmsim.studies.fit.spec import FitSpec

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.studies.fit.design import Suggestion

__all__ = [
    "JACOBIAN_STEP",
    "STEP_DISAGREEMENT",
    "NULL_SINGULAR_VALUE",
    "IDENTIFIABLE_RELATIVE_WIDTH",
    "IDENTIFIABLE_RANGE_FRACTION",
    "SCREEN_FACTOR",
    "Goodness",
    "Start",
    "TraceFit",
    "fit_traces",
    "simulate_data_set",
]

@dataclass(frozen=True)
class Start:
    """One start the global stage refined: its label, the parameter values it began and
    ended at, its χ² (in the global stage's weights) and whether it reached the best."""

    label: str
    begin: dict[str, float]
    end: dict[str, float]
    chi2: float
    agrees: bool


@dataclass(frozen=True)
class Goodness:
    """χ² at the optimum, its degrees of freedom, χ²/dof and, with every sigma given, the
    expected range of χ²/dof; AIC and BIC (lmfit's), ``noise_scale`` (s², see the module
    docstring), each signal's χ² per sample, and the warning sentence if the fit fails the test."""

    chi2: float
    dof: int
    reduced_chi2: float
    expected: tuple[float, float] | None
    aic: float
    bic: float
    noise_scale: float
    per_signal: list[dict[str, float]]
    warning: str | None

    @property
    def note(self) -> str:
        """What χ²/dof means here."""
        if self.expected is None:
            return ("χ²/dof is about 1 by construction (the noise was estimated from the residuals); "
                    "it is not a test of the model.")
        return (f"χ²/dof = {self.reduced_chi2:.4g}; expected in [{self.expected[0]:.4g}, {self.expected[1]:.4g}] "
                "if the model explains the data within the given noise levels.")


@dataclass(frozen=True)
class TraceFit:
    """Estimates from traces (see the module docstring): values; profile-likelihood
    ``intervals`` at ``level`` (SI; the factor for a ``times`` parameter) with which sides
    are ``closed``; linearised standard errors, correlations and singular values (unit cube);
    identifiability; each signal's noise; goodness of fit; the refined ``starts``; the step
    check; each data set's information; the evaluations spent; warnings; the model's values
    at the data's times (``predictions``); and a suggested experiment, if one is needed."""

    spec: FitSpec
    best: SystemParams
    values: dict[str, float]
    intervals: dict[str, tuple[float, float] | None]
    interval_closed: dict[str, tuple[bool, bool]]
    level: float
    standard_errors: dict[str, float]
    correlation: np.ndarray
    singular_values: np.ndarray
    identifiable: dict[str, bool]
    at_bound: dict[str, bool]
    noise: list[dict[str, float]]
    goodness: Goodness
    starts: list[Start]
    agreement_tolerance: float
    step_disagreement: dict[str, float]
    information: list[dict[str, dict[str, float]]]
    evaluations: int
    profile_restarts: int
    budget_exhausted: str | None
    warnings: list[str]
    predictions: list[dict[str, np.ndarray]] = field(repr=False)
    suggestion: Suggestion | None = None

    @property
    def sigma_known(self) -> bool:
        """Whether every signal's noise was given (χ²/dof is then a test)."""
        return self.goodness.expected is not None

    @property
    def starts_agreeing(self) -> int:
        """How many refined starts reached the best χ² within the tolerance."""
        return sum(s.agrees for s in self.starts)


# --- the stages ---------------------------------------------------------------------------------------
def _noise_scale(chi2: float, dof: int, known: bool, level: float) -> tuple[float, tuple[float, float] | None]:
    """``s²`` and, with known sigmas, the expected central ``level`` range of χ²/dof."""
    from scipy.stats import chi2 as chi2_distribution

    reduced = chi2 / dof
    if not known:
        return reduced, None
    expected = (
        float(chi2_distribution.ppf((1.0 - level) / 2.0, dof) / dof),
        float(chi2_distribution.ppf((1.0 + level) / 2.0, dof) / dof),
    )
    return (reduced if reduced > expected[1] else 1.0), expected


def _threshold(level: float) -> float:
    """The χ² difference of one parameter at ``level`` (3.84 at 95 %)."""
    from scipy.stats import chi2 as chi2_distribution

    return float(chi2_distribution.ppf(level, 1))


def _global_stage(
    problem: _Problem, spec: FitSpec, u0: np.ndarray
) -> tuple[list[tuple[str, np.ndarray, _Local]], bool]:
    """Evaluate the Latin-hypercube starts, screen the best ``SCREEN_FACTOR * refine`` of
    them by short fits, and refine the base point and the ``refine`` best screened; returns
    (label, start, fit) per refined start and whether the budget ran out."""
    from scipy.stats import qmc

    sample = qmc.LatinHypercube(d=problem.n, rng=spec.seed).random(spec.starts) if spec.starts else np.empty((0, 0))
    refined: list[tuple[str, np.ndarray, _Local]] = []
    try:
        costs = [float(r @ r) for r in problem.residuals(list(sample))]
        screened = []
        for i in np.argsort(costs, kind="stable")[: SCREEN_FACTOR * spec.refine]:
            short = _local_fit(problem, sample[i], _SCREEN_EVALUATIONS)
            screened.append((short.chi2, f"start {int(i) + 1}", sample[i], short.u))
        screened.sort(key=lambda s: s[0])
        refined.append(("base point", u0, _local_fit(problem, u0)))
        for _, label, u, end in screened[: spec.refine]:
            refined.append((label, u, _local_fit(problem, end)))
    except _BudgetExhausted:
        return refined, True
    return refined, False


def _reweight(problem: _Problem, u: np.ndarray, estimated: list[dict[str, bool]]) -> None:
    """Each estimated signal's noise: the RMS of its residuals at ``u``."""
    diff = problem.differences([u])[0]
    scales = [dict(s) for s in problem.scales]
    for k, s, sl in problem.slices:
        if estimated[k][s]:
            part = diff[sl]
            rms = float(np.sqrt(np.mean(part**2))) if np.all(np.isfinite(part)) else 0.0
            scales[k][s] = rms or scales[k][s]
    problem.set_scales(scales)


@dataclass
class _Profile:
    """A parameter's profile interval in the unit cube, which sides closed, and notes."""

    interval: tuple[float, float]
    closed: tuple[bool, bool]
    note: str = ""


class _Test:
    """The profile test: the probability of a fit with one parameter fixed against the best
    (``prob_func`` of lmfit's ``conf_interval``): χ²₁ of the χ² difference if ``chi2_test``,
    else lmfit's F-test."""

    def __init__(self, chi2_test: bool) -> None:
        self.chi2_test = chi2_test

    def __call__(self, best_fit: Any, new_fit: Any) -> float:
        from scipy.stats import chi2 as chi2_distribution

        if self.chi2_test:
            return float(chi2_distribution.cdf(max(new_fit.chisqr - best_fit.chisqr, 0.0), 1))
        return float(lmfit.confidence.f_compare(best_fit, new_fit))


def _profiles(
    problem: _Problem, local: _Local, se_u: np.ndarray, level: float, test: _Test
) -> tuple[dict[int, _Profile], bool]:
    """Each parameter's profile interval (lmfit's ``conf_interval``; one parameter: root
    finding on the χ² curve); returns them and whether the budget ran out."""
    out: dict[int, _Profile] = {}
    try:
        if problem.n == 1:
            out[0] = _scan(problem, local, level, test)
            return out, False
        for k in range(problem.n):
            params = local.result.params
            for j in range(problem.n):
                params[f"u{j}"].stderr = float(se_u[j])
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                with np.errstate(all="ignore"):
                    ci = lmfit.conf_interval(  # min_rel_change 0: a first step at Δχ² <= 0 is not a flat profile
                        local.minimizer, local.result, p_names=[f"u{k}"], sigmas=[level], maxiter=_PROFILE_STEPS,
                        prob_func=test, min_rel_change=0.0,
                    )
            (_, low), _, (_, high) = ci[f"u{k}"]
            walked_out = any("maxiter" in str(w.message) for w in caught)
            closed = (bool(np.isfinite(low)), bool(np.isfinite(high)))
            out[k] = _Profile(
                (float(low) - 1.0 if closed[0] else 0.0, float(high) - 1.0 if closed[1] else 1.0),
                closed,
                f"the profile walk stopped after {_PROFILE_STEPS} steps" if walked_out else "",
            )
    except _BudgetExhausted:
        return out, True
    return out, False


def _scan(problem: _Problem, local: _Local, level: float, test: _Test) -> _Profile:
    """The one-parameter profile: where the test of the χ² curve reaches ``level``."""
    from scipy.optimize import root_scalar

    best = SimpleNamespace(chisqr=local.chi2, nfree=problem.m - 1, nvarys=1)
    u_best = float(local.u[0])

    def excess(u: float) -> float:
        r = problem.residual(np.array([u]))
        return test(best, SimpleNamespace(chisqr=float(r @ r), nfree=problem.m, nvarys=0)) - level

    ends, closed = [0.0, 1.0], [False, False]
    for side, bound in enumerate((0.0, 1.0)):
        if bound != u_best and excess(bound) > 0.0:
            bracket = (min(u_best, bound), max(u_best, bound))
            ends[side] = float(root_scalar(excess, bracket=bracket, method="toms748", rtol=1e-4).root)
            closed[side] = True
    return _Profile((ends[0], ends[1]), (closed[0], closed[1]))


def _searched(spec: FitSpec, problem: _Problem, u: np.ndarray) -> dict[str, float]:
    """The searched value of each free parameter at ``u`` (a ``times`` parameter's factor)."""
    x = problem.search(u)
    return {b.path: b.from_search(float(x[k])) for k, b in enumerate(spec.parameters)}


def fit_traces(spec: FitSpec, *, workers: int | None = None) -> TraceFit:
    """Fit ``spec.parameters`` to ``spec.data`` (see the module docstring); ``workers``
    threads run the simulations (default: the cores this process may use)."""
    from edmsim.studies.fit.design import suggest

    n = len(spec.parameters)
    reserve = 4 * n + 1  # the step check at the optimum
    if spec.max_evaluations <= reserve:
        raise ParameterError(
            f"fit.max_evaluations = {spec.max_evaluations} is too small: the step check at the optimum alone needs "
            f"{reserve + 1} evaluations with {n} free parameters."
        )
    budget = _Budget(spec.max_evaluations, spec.max_evaluations - reserve)
    known = all(d.sigma[s] is not None for d in spec.data for s in d.signals)
    estimated = [{s: d.sigma[s] is None for s in d.signals} for d in spec.data]
    spread = [{s: float(np.std(y)) or 1.0 for s, y in d.signals.items()} for d in spec.data]
    scales = [{s: d.sigma[s] or spread[k][s] for s in d.signals} for k, d in enumerate(spec.data)]
    threads = workers or (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)
    notes: list[str] = []
    exhausted: str | None = None
    with ThreadPoolExecutor(max(1, threads)) as pool:
        problem = _Problem(spec, spec.data, scales, budget, pool)
        u0 = problem.unit(spec.start())
        dof = max(problem.m - n, 1)
        level = spec.interval_level
        if not known:
            try:
                _reweight(problem, _local_fit(problem, u0).u, estimated)
            except _BudgetExhausted:
                exhausted = "the first pass (noise estimate)"
        refined, ran_out = _global_stage(problem, spec, u0) if exhausted is None else ([], True)
        if ran_out and exhausted is None:
            exhausted = "the global stage"
        best_chi2 = min((f.chi2 for _, _, f in refined), default=math.inf)
        scale, _ = _noise_scale(best_chi2, dof, known, level)
        tolerance = _threshold(level) * scale
        starts = [
            Start(label, _searched(spec, problem, u), _searched(spec, problem, f.u), f.chi2,
                  f.chi2 <= best_chi2 + tolerance)
            for label, u, f in refined
        ]
        local: _Local | None = min((f for _, _, f in refined), key=lambda f: f.chi2, default=None)
        if not known and local is not None and exhausted is None:
            try:
                _reweight(problem, local.u, estimated)
                local = _local_fit(problem, local.u)
            except _BudgetExhausted:
                exhausted = "the final pass (noise estimate)"
        u_best = local.u if local is not None else (problem.lowest[1] if problem.lowest[1] is not None else u0)
        restarts = 0
        while True:
            budget.ceiling = budget.limit  # the step check draws on the evaluations held back for it
            jac = problem.jacobian(u_best, JACOBIAN_STEP, central=True)
            half = problem.jacobian(u_best, JACOBIAN_STEP / 2.0, central=True)
            r = problem.residual(u_best)
            budget.ceiling = budget.limit - reserve  # ... and holds them back again for a restart's
            chi2 = float(r @ r)
            scale, expected = _noise_scale(chi2, dof, known, level)
            cov, sv = _covariance(jac, scale)
            se_u = np.sqrt(np.diag(cov))
            profiles: dict[int, _Profile] = {}
            test = _Test(known and scale == 1.0)
            if local is not None and exhausted is None:
                profiles, ran_out = _profiles(problem, local, se_u, level, test)
                if ran_out:
                    exhausted = "the profiles"
            lowest, where = problem.lowest  # a profile fit may have found a lower χ² than the optimum
            if where is None or lowest >= chi2 - _IMPROVEMENT * scale or restarts == _RESTARTS or exhausted:
                break
            restarts += 1
            try:
                local = _local_fit(problem, where)
            except _BudgetExhausted:
                exhausted = "a restart from a profile point"
                break
            u_best = local.u
        norms = np.maximum(np.linalg.norm(jac, axis=0), np.linalg.norm(half, axis=0))
        seen = norms > 1e-12 * max(float(norms.max()), 1e-300)
        disagreement = np.where(seen, np.linalg.norm(jac - half, axis=0) / np.where(seen, norms, 1.0), 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            correlation = cov / np.outer(se_u, se_u)
        np.fill_diagonal(correlation, 1.0)
        searched = _searched(spec, problem, u_best)
        values: dict[str, float] = {}
        errors: dict[str, float] = {}
        intervals: dict[str, tuple[float, float] | None] = {}
        closed: dict[str, tuple[bool, bool]] = {}
        identifiable: dict[str, bool] = {}
        at_bound: dict[str, bool] = {}
        steps: dict[str, float] = {}
        for k, b in enumerate(spec.parameters):
            value = searched[b.path]
            values[b.path], errors[b.path] = value, float(se_u[k] * abs(_slope(spec, problem, k, value)))
            at_bound[b.path] = bool(u_best[k] <= 1e-6 or u_best[k] >= 1.0 - 1e-6)
            steps[b.path] = float(disagreement[k])
            profile = profiles.get(k)
            if profile is None:
                intervals[b.path], closed[b.path], identifiable[b.path] = None, (False, False), False
                continue
            ends = [b.from_search(float(problem.low[k] + e * (problem.high[k] - problem.low[k])))
                    for e in profile.interval]
            intervals[b.path], closed[b.path] = (ends[0], ends[1]), profile.closed
            identifiable[b.path] = bool(
                all(profile.closed)
                and profile.interval[0] > 1e-6
                and profile.interval[1] < 1.0 - 1e-6
                and ends[1] - ends[0] <= IDENTIFIABLE_RELATIVE_WIDTH * abs(value)
                and profile.interval[1] - profile.interval[0] <= IDENTIFIABLE_RANGE_FRACTION
            )
            if profile.note:
                notes.append(f"{b.path}: {profile.note}, so its interval is left open on that side.")
        unreliable = [p for p, d in steps.items() if d > STEP_DISAGREEMENT]
        if unreliable:
            notes.append(
                f"The Jacobian changes by more than {STEP_DISAGREEMENT:.0%} when its step is halved for "
                f"{', '.join(unreliable)}: their linearised standard errors are not reliable (the profile "
                "intervals do not use them)."
            )
        information = _information(problem, jac, scale, spec, values)
        goodness = _goodness(problem, r, chi2, dof, expected, scale, level, local)
        suggestion = None
        if exhausted is None and not all(identifiable.values()):
            design = u_best.copy()  # the not-identifiable parameters at the middle of their intervals
            for k, b in enumerate(spec.parameters):
                if not identifiable[b.path]:
                    design[k] = float(np.mean(profiles[k].interval)) if k in profiles else 0.5
            unseen = [p for p, ok in identifiable.items() if not ok]
            try:
                suggestion = suggest(problem, design, scale, spec, unseen)
            except _BudgetExhausted:
                exhausted = "the suggested experiment"
            else:
                left = [p for p in unseen if suggestion is None or p not in suggestion.parameters]
                if left:
                    notes.append(
                        f"{', '.join(left)} {'is' if len(left) == 1 else 'are'} not identifiable from these data, and "
                        f"no slow command of the drive would inform {'it' if len(left) == 1 else 'them'} much: record "
                        f"an experiment in which {'it acts' if len(left) == 1 else 'they act'}."
                    )
        budget.ceiling = budget.limit + 1  # the optimum's runs for the plots, if the cache has dropped them
        diff = problem.differences([u_best])[0]
    if exhausted:
        notes.append(
            f"The evaluation budget (fit.max_evaluations = {spec.max_evaluations}) ran out during {exhausted}: "
            "later stages were skipped; raise it."
        )
    predictions = [
        {s: d.signals[s] + diff[sl] for kk, s, sl in problem.slices if kk == k} for k, d in enumerate(spec.data)
    ]
    return TraceFit(
        spec=spec,
        best=spec.candidate(problem.search(u_best)),
        values=values,
        intervals=intervals,
        interval_closed=closed,
        level=level,
        standard_errors=errors,
        correlation=correlation,
        singular_values=sv,
        identifiable=identifiable,
        at_bound=at_bound,
        noise=[{s: problem.scales[k][s] for s in d.signals} for k, d in enumerate(spec.data)],
        goodness=goodness,
        starts=starts,
        agreement_tolerance=tolerance,
        step_disagreement=steps,
        information=information,
        evaluations=budget.used,
        profile_restarts=restarts,
        budget_exhausted=exhausted,
        warnings=([goodness.warning] if goodness.warning else []) + notes,
        predictions=predictions,
        suggestion=suggestion,
    )


def _information(
    problem: _Problem, jac: np.ndarray, scale: float, spec: FitSpec, values: dict[str, float]
) -> list[dict[str, dict[str, float]]]:
    """Per data set and parameter: its share of the information and the linearised standard
    error (SI) it alone would give."""
    total = np.sum(jac**2, axis=0) / scale
    out = []
    for k in range(len(problem.data)):
        rows = np.concatenate([np.arange(sl.start, sl.stop) for kk, _, sl in problem.slices if kk == k])
        part = jac[rows]
        cov, _ = _covariance(part, scale)
        share = np.sum(part**2, axis=0) / scale
        out.append({
            b.path: {
                "share": float(share[j] / total[j]) if total[j] > 0 else math.nan,
                "standard_error_alone": float(
                    math.sqrt(cov[j, j]) * abs(_slope(spec, problem, j, values[b.path]))
                ),
            }
            for j, b in enumerate(spec.parameters)
        })
    return out


def _goodness(
    problem: _Problem, r: np.ndarray, chi2: float, dof: int, expected: tuple[float, float] | None, scale: float,
    level: float, local: _Local | None,
) -> Goodness:
    reduced = chi2 / dof
    per_signal: list[dict[str, float]] = [{} for _ in problem.data]
    for k, s, sl in problem.slices:
        per_signal[k][s] = float(np.mean(r[sl] ** 2))
    warning = None
    if expected is not None and reduced > expected[1]:
        worst = max(((k, s) for k, s, _ in problem.slices), key=lambda ks: per_signal[ks[0]][ks[1]])
        warning = (
            f"The model does not explain the data: χ²/dof = {reduced:.4g} lies above its {level:.0%} range "
            f"[{expected[0]:.4g}, {expected[1]:.4g}] for the given noise levels (worst: data[{worst[0]}] {worst[1]}, "
            f"{per_signal[worst[0]][worst[1]]:.3g} per sample), so every uncertainty here is widened by the misfit "
            "and only approximate."
        )
    elif expected is not None and reduced < expected[0]:
        warning = (
            f"χ²/dof = {reduced:.4g} lies below its {level:.0%} range [{expected[0]:.4g}, {expected[1]:.4g}]: the "
            "given noise levels are larger than the scatter of the data, so the intervals are too wide."
        )
    aic = float(local.result.aic) if local is not None else math.nan
    bic = float(local.result.bic) if local is not None else math.nan
    return Goodness(chi2, dof, reduced, expected, aic, bic, scale, per_signal, warning)

