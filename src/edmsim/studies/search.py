"""The search over parameters that ``tune``, ``compare``, the machining benchmark and ``fit``
share: the bounds of the searched parameters (:class:`Bound`, :func:`parse_bound`) and
SciPy's differential evolution over them, a whole generation per call (:func:`evolve`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from edmsim.config.blocks import SystemParams, block_fields
from edmsim.errors import ParameterError
from edmsim.studies.sweep import Uniform, parse_parameter

__all__ = ["Bound", "evolve", "generation_size", "is_tunable", "parameter_value", "parse_bound"]


class Bound(Uniform):
    """A tuned parameter: the sweep's range of the parameter at ``path``, checked as the
    sweep's is, and searched on a log scale if ``log`` (the search starts uniform on its axis,
    as the sweep samples the range)."""

    def to_search(self, value: float) -> float:
        """The parameter ``value`` on the search axis (its log10 for a log bound)."""
        return math.log10(value) if self.log else value

    def from_search(self, value: float) -> float:
        """The parameter value of a point ``value`` on the search axis."""
        return 10.0**value if self.log else value


def generation_size(population: int, parameters: int) -> int:
    """The candidates of one generation of :func:`evolve`: ``population`` per parameter, at
    least 5 (SciPy's ``differential_evolution``)."""
    return max(5, population * parameters)


def evolve(
    evaluate: Callable[[np.ndarray], np.ndarray], parameters: Sequence[Bound], start: np.ndarray, *,
    generations: int, population: int, seed: int, progress: str | None = None,
) -> Any:
    """SciPy's ``differential_evolution`` over ``parameters`` (search coordinates), a whole
    generation per call of ``evaluate`` (columns are candidates), ``start`` in the first
    generation, reproducible from ``seed``; ``progress`` names a progress bar on stderr."""
    from scipy.optimize import Bounds, OptimizeResult, differential_evolution

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=generations, desc=progress, unit="generation")

    def advance(intermediate_result: OptimizeResult) -> None:
        """One generation done: move the progress bar."""
        if bar is not None:
            bar.update(1)

    try:
        return differential_evolution(
            evaluate,  # type: ignore[arg-type]  # vectorized=True: it costs all columns; the stubs type one point
            Bounds([b.to_search(b.low) for b in parameters], [b.to_search(b.high) for b in parameters]),
            maxiter=generations,
            popsize=population,
            rng=np.random.default_rng(seed),
            x0=start,
            tol=0.0,
            polish=False,
            vectorized=True,
            updating="deferred",
            callback=advance,
        )
    finally:
        if bar is not None:
            bar.close()


def _is_numeric(path: str) -> bool:
    section, _, key = path.partition(".")
    field = block_fields(section).get(key)
    return field is not None and field.type == "float" and section != "solver"


def parameter_value(params: SystemParams, path: str) -> float:
    """The value of the parameter at dotted ``path`` of ``params``."""
    section, _, key = path.partition(".")
    return float(getattr(getattr(params, section), key))


def is_tunable(path: str, base: SystemParams) -> bool:
    """Whether ``path`` names a real-valued parameter of ``base`` outside the solver block
    (for the controller, a field of ``base``'s controller kind)."""
    section, _, key = path.partition(".")
    return _is_numeric(path) and (section != "controller" or key in set(type(base.controller).__dataclass_fields__))


def parse_bound(path: str, entry: Any, base: SystemParams) -> Bound:
    """The search bound of spec entry ``parameters.<path>`` (a ``{ low, high [, scale] }`` range),
    refused in one sentence unless ``path`` is a tunable parameter of ``base``."""
    if not _is_numeric(path):
        raise ParameterError(
            f"parameters.{path} cannot be tuned: name a numeric parameter such as 'controller.kp_v_per_m'."
        )
    if not is_tunable(path, base):
        raise ParameterError(
            f"parameters.{path} is not a parameter of the {base.controller.kind!r} controller: set [tune] controller "
            "or pick one of its fields."
        )
    r = parse_parameter(path, entry, "lhs")  # the sweep's { low, high [, scale] } range, with its checks
    assert isinstance(r, Uniform)  # what method "lhs" parses
    return Bound(path, r.low, r.high, r.log)
