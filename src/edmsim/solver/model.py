"""The interface between a composed model and the generic integrator (:mod:`.hybrid`).

:mod:`edmsim.engine.system` generates, for each combination of components, one module that
defines every name below for the whole system (flat arrays, the layout generated from the
components' declarations) and then holds the integrator's source, so that numba compiles
and caches one specialised kernel per combination. This module only documents the
interface, so that :mod:`.hybrid` reads (and type-checks) on its own; its functions are
never compiled.

Arrays: ``x`` states (float), ``mode`` modes (int64), ``mem`` memory, i.e. discrete state
such as a sampled controller's held output, and next event times (float), ``p``
parameters (float).
"""

from __future__ import annotations

from typing import Any

N_STATES = 0
N_MODES = 0
N_MEMORY = 0
N_GUARDS = 0
N_SIGNALS = 0
"""Sizes of the state, mode, memory and guard vectors, and signals per output row."""
GUARD_KINK: tuple[int, ...] = (0,)
"""1 for each guard across which the right-hand side is continuous (:class:`~edmsim.components.base.Guard`)."""
QUADRATURE: tuple[int, ...] = (0,)
N_QUADRATURES = 0
"""1 for each state that no derivative reads (:class:`~edmsim.components.base.State`), and their number."""
STATE_SIGNAL: tuple[int, ...] = (1,)
"""1 for each signal column that :func:`state_signal` gives: ``time_s``, and each signal that reads one state
alone (:class:`~edmsim.components.base.Signal`)."""
SIGNAL_STATE: tuple[int, ...] = (-1,)
"""The state slot that each signal column of :data:`STATE_SIGNAL` reads (-1: none, as ``time_s``)."""


def _interface(*args: Any) -> Any:
    raise NotImplementedError(
        "edmsim.solver.model is an interface; edmsim.engine.system generates its implementations."
    )


def rhs(t: float, x: Any, mode: Any, mem: Any, p: Any, dx: Any) -> None:
    """``dx = f(t, x)`` in the current modes (smooth inside a mode)."""
    _interface()


def guards(t: float, x: Any, mode: Any, mem: Any, p: Any, g: Any) -> None:
    """Every switching function: > 0 inside the current modes; a crossing below 0 leaves them."""
    _interface()


def rhs_guards(t: float, x: Any, mode: Any, mem: Any, p: Any, dx: Any, g: Any) -> None:
    """:func:`rhs` and :func:`guards` at one point, on one evaluation of the wires (the end of every step)."""
    _interface()


def transition(k: int, t: float, x: Any, mode: Any, mem: Any, p: Any) -> None:
    """The mode change (and state resets) of guard ``k``."""
    _interface()


def next_event_s(mem: Any) -> float:
    """The earliest pending time event (inf: none)."""
    return _interface()


def sample(t: float, x: Any, mode: Any, mem: Any, p: Any) -> None:
    """Run every time event due at ``t`` (each sets its next time)."""
    _interface()


def initialise(t: float, x: Any, mode: Any, mem: Any, p: Any) -> None:
    """Modes and memory at the start, from the initial state."""
    _interface()


def record(t: float, x: Any, mode: Any, mem: Any, p: Any, out: Any, row: int) -> None:
    """Output row ``row`` of ``out`` (time first, then every component's signals)."""
    _interface()


def state_signal(k: int, v: float, p: Any) -> float:
    """Signal column ``k``, one of :data:`STATE_SIGNAL`, from the value ``v`` of its state ``SIGNAL_STATE[k]``
    (of ``time_s``: the time): what :func:`record` writes there, in every mode."""
    return _interface()
