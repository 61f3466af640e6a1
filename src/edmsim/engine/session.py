"""One run of a compiled system: the run session.

A :class:`RunSession` owns a run's buffers (the solver's work rows, the modes, the memory,
the guard rows, the statistics, the scratch signal row), its parameter vector and its
solver settings, and calls the generated kernel's ``start``, ``integrate`` and ``advance``
with them. Every way of running a composition goes through one: :meth:`System.run
<edmsim.engine.system.System.run>` (``simulate``, in one call or in pieces behind a progress
bar), ``edmsim machine`` (in pieces until a depth is reached), the
:class:`~edmsim.simulation.stepping.Stepper` and the Gymnasium environments (one control
period at a time) and the FMU (one communication step at a time). The batch runs keep their
own compiled driver (:func:`~edmsim.solver.hybrid.integrate_batch`), which runs many
variants in parallel inside one compiled call.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from edmsim.config.blocks import checked_params
from edmsim.errors import SimulationError
from edmsim.solver import status as S

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SolverParams, SystemParams
    from edmsim.engine.system import System

__all__ = ["RunSession", "SteppingSession"]


class RunSession:
    """A run of ``system`` with the packed parameters ``p`` and the ``solver`` settings,
    recording ``signals`` (default: all, in the order of ``system.signal_names``).

    :attr:`p` may be changed between calls (a held input, a tuned parameter). :attr:`stats`
    counts the steps, evaluations and events of the calls since it was last zeroed;
    ``solver.max_steps`` bounds that count.
    """

    def __init__(self, system: System, p: np.ndarray, solver: SolverParams, *,
                 signals: Sequence[str] | None = None) -> None:
        n, mod = system, system.module
        self.system = system
        self.p = p
        self.signal_names = system.signal_names if signals is None else tuple(signals)
        self.sel = np.array([system.signal_index(name) for name in self.signal_names], dtype=np.int64)
        self.work = np.zeros((mod.N_WORK, n.n_states))
        self.mode = np.zeros(max(n.n_modes, 1), np.int64)
        self.mem = np.zeros(max(n.n_memory, 1))
        self.g = np.zeros((mod.N_GUARD_ROWS, max(n.n_guards, 1)))
        self.sig = np.empty((1, n.n_signals))
        self.stats = np.zeros(S.N_STATS, dtype=np.int64)
        self.time_s = 0.0
        self.rows = 0
        """The output rows of the run so far, the start's (row 0, at t = 0) included."""
        self._fresh = True
        self.set_solver(solver)

    def set_solver(self, solver: SolverParams) -> None:
        """Use ``solver``'s tolerances, step limits and method from the next call on."""
        self.solver = solver
        self._settings = (solver.rtol, self.system.atol(solver), solver.max_step_s, int(solver.max_steps),
                          S.METHODS[solver.method])

    # --- a whole run in one call --------------------------------------------------------------------
    def integrate(self, duration_s: float, out: np.ndarray, x0: np.ndarray | None = None) -> int:
        """Integrate from ``x0`` (default: the initial state) at t = 0 to ``duration_s`` in
        one kernel call, writing a column per output row into ``out`` (a row per signal);
        returns the status code."""
        x0 = self.system.initial_state(self.p) if x0 is None else x0
        status = int(self.system.module.integrate(
            self.p, x0, duration_s, self.solver.output_interval_s, *self._settings, out, self.sel, self.sig,
            self.stats, self.work, self.mode, self.mem, self.g,
        ))
        self.time_s, self.rows = duration_s, out.shape[1]
        return status

    # --- a run in pieces ----------------------------------------------------------------------------
    def start(self, x0: np.ndarray | None = None, *, first_step_s: float = 1e-7) -> bool:
        """Back to t = 0 at ``x0`` (default: the initial state) with the modes settled and a
        first step of at most ``first_step_s``; False if the modes cannot be made consistent
        with the state."""
        mod = self.system.module
        self.work[:] = 0.0
        self.mode[:] = 0
        self.mem[:] = 0.0
        self.work[0] = self.system.initial_state(self.p) if x0 is None else x0
        self.time_s, self.rows, self._fresh = 0.0, 1, True
        if not mod.start(self.work[0], self.mode, self.mem, self.p, self.g[1]):
            return False
        mod.fresh_solver(self.work, min(self._settings[2], first_step_s))
        return True

    def emit(self, out: np.ndarray, column: int) -> None:
        """The recorded signals at :attr:`time_s` into ``out[:, column]`` (a row per signal)."""
        self.system.module.emit(self.time_s, self.work[0], self.mode, self.mem, self.p, self.sig, self.sel, out,
                                column)

    def advance(self, t_end_s: float, out: np.ndarray, column: int, n_columns: int, *, row_budget: int = -1,
                output_interval_s: float | None = None, first_row: int | None = None,
                fresh: bool | None = None) -> tuple[int, int]:
        """Integrate from :attr:`time_s` towards ``t_end_s``, writing the output rows that fall
        in between into ``out[:, column:column + n_columns]``; returns the status code and
        the rows written, and moves :attr:`time_s` to the time reached.

        With ``row_budget >= 0`` it stops after the step in which that many rows are written
        (``n_columns`` must leave room for one more step's rows), so that a run in pieces takes
        exactly the steps of a run in one call. Rows fall at ``k * output_interval_s`` (default
        ``solver.output_interval_s``), ``k`` counting on from ``first_row`` (default
        :attr:`rows`). ``fresh`` (default: only on the first call after :meth:`start`)
        evaluates the derivative afresh instead of reusing the last step's."""
        dt = self.solver.output_interval_s if output_interval_s is None else output_interval_s
        status, written, t = self.system.module.advance(
            self.p, self.time_s, t_end_s, dt, self.rows if first_row is None else first_row, *self._settings, out,
            column, n_columns, self.sel, self.sig, self.stats, self.work, self.mode, self.mem, self.g, row_budget,
            self._fresh if fresh is None else fresh,
        )
        self.time_s, self.rows, self._fresh = float(t), self.rows + int(written), False
        return int(status), int(written)

    def warm_up(self) -> None:
        """Load (or compile) the kernel's ``advance`` on copies of the buffers, so that a
        timed run does not count it."""
        out = np.empty((self.sel.size, 1))
        self.system.module.advance(
            self.p, 0.0, 0.0, 1.0, 0, *self._settings[:3], 1, self._settings[4], out, 0, 1, self.sel,
            self.sig.copy(), np.zeros(S.N_STATS, dtype=np.int64), self.work.copy(), self.mode.copy(),
            self.mem.copy(), self.g.copy(), 0, True,
        )


class SteppingSession(RunSession):
    """A :class:`RunSession` of :class:`~edmsim.config.blocks.SystemParams`, one output
    column at a time: the session the :class:`~edmsim.simulation.stepping.Stepper`, the
    Gymnasium environments and the FMU export advance, exactly as ``simulate`` integrates
    (the same kernel, the same event location inside each step).

    ``held`` sets slots of :attr:`p` (held inputs) after each packing. A call of
    :meth:`advance_to` that fails at the solver raises :class:`~edmsim.errors.SimulationError`
    and leaves the session as it was before it.
    """

    def __init__(self, system: System, params: SystemParams, held: Mapping[int, float] | None = None) -> None:
        super().__init__(system, system.pack(checked_params(params)), params.solver)
        # the state of the run (work rows, modes, memory, guard rows and the signals at time_s, a
        # column) as views of one block, so that a period saves it and a failure restores it in one copy
        parts = (self.work, self.mode, self.mem, self.g, np.zeros((self.sel.size, 1)))
        if any(part.itemsize != 8 for part in parts):  # the block is of 8-byte items
            raise TypeError(f"the stepping state needs 8-byte items, not {[part.dtype.name for part in parts]}.")
        self._state = np.zeros(sum(part.size for part in parts), np.int64)
        views: list[Any] = []  # each part's dtype and shape, on the block
        start = 0
        for part in parts:
            views.append(self._state[start:start + part.size].view(part.dtype).reshape(part.shape))
            start += part.size
        self.work, self.mode, self.mem, self.g, self._out = views
        self._saved = np.empty_like(self._state)
        self.row = self._out[:, 0]
        """The signals at :attr:`time_s`, in the order of ``system.signal_names`` (a view, updated
        in place by every call)."""
        self._advance = system.module.advance
        self.reset(params, held)

    def reset(self, params: SystemParams, held: Mapping[int, float] | None = None) -> None:
        """Back to t = 0 with ``params`` (packed afresh into :attr:`p`, then the slots of
        ``held`` set, before the start's modes are settled)."""
        self.params = checked_params(params)
        self.p = self.system.pack(params)
        for slot, value in (held or {}).items():
            self.p[slot] = value
        self.set_solver(params.solver)
        if not self.start():
            raise SimulationError("the initial modes cannot be made consistent with the state.")
        self.emit(self._out, 0)

    def retune(self, params: SystemParams) -> None:
        """Go on with ``params`` from the present state (the modes and memory as they are):
        :attr:`p` and the tolerances are packed afresh; the caller sets its held inputs again."""
        self.params = checked_params(params)
        self.p[:] = self.system.pack(params)
        self.set_solver(params.solver)

    def advance_to(self, t_end_s: float) -> None:
        """Integrate from :attr:`time_s` to exactly ``t_end_s``, locating every switch inside."""
        t0 = self.time_s
        self.stats.fill(0)
        np.copyto(self._saved, self._state)
        status = self._advance(  # advance() inlined: this is the hot path of the stepping API
            self.p, t0, t_end_s, t_end_s, 1, *self._settings, self._out, 0, 1, self.sel, self.sig, self.stats,
            self.work, self.mode, self.mem, self.g, -1, True,
        )[0]
        if status != S.STATUS_OK:
            np.copyto(self._state, self._saved)  # back to the start of the period
            raise SimulationError(f"step at t = {t0:.6g} s failed at the solver: {S.STATUS_MESSAGES[status]}; "
                                  "the run is back at the start of that step.")
        self.time_s = t_end_s

    @property
    def signals(self) -> dict[str, float]:
        """The signals at :attr:`time_s`, by name."""
        return dict(zip(self.system.signal_names, (float(v) for v in self._out[:, 0]), strict=True))

    @property
    def state(self) -> dict[str, float]:
        """The continuous states, by name."""
        return dict(zip(self.system.state_names, (float(v) for v in self.work[0]), strict=True))
