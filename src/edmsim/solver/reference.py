"""Reference path: SciPy ``solve_ivp`` (DOP853 at tight tolerance) with its own event
location, on the same system functions (right-hand side, guards, transitions, settling,
time events and recorded signals) as the compiled integrator.

It is slow (Python calls per evaluation) and exists to check the fast path: a different
integrator, step control, dense output and root finder must give the same trajectories.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.integrate import solve_ivp

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.engine.system import System

__all__ = ["solve_reference", "ReferenceError"]


class ReferenceError(RuntimeError):  # shadows the builtin by name only
    """The reference solver could not follow the model (a settle failure or a SciPy failure)."""


def solve_reference(
    system: System,
    p: np.ndarray,
    duration_s: float,
    output_interval_s: float,
    *,
    rtol: float = 1e-11,
    atol: float = 1e-14,
    x0: np.ndarray | None = None,
) -> np.ndarray:
    """Signals (columns as in ``system.signal_names``) every ``output_interval_s`` from 0 to ``duration_s``."""
    mod = system.module
    y = system.initial_state(p) if x0 is None else np.array(x0, dtype=float)
    mode = np.zeros(max(system.n_modes, 1), dtype=np.int64)
    mem = np.zeros(max(system.n_memory, 1))
    g = np.empty(max(system.n_guards, 1))
    if not mod.start(y, mode, mem, p, g):
        raise ReferenceError("reference solver: the initial modes cannot be made consistent with the state.")
    n_out = mod.output_rows(duration_s, output_interval_s)
    times = np.arange(n_out) * output_interval_s
    out = np.full((n_out, system.n_signals), np.nan)
    atol_vec = atol * system.state_scales
    dx = np.empty(system.n_states)
    same_surface = {k for k, guard in enumerate(system.guard_list) if guard.same_surface}

    def f(t: float, x: np.ndarray) -> np.ndarray:
        mod.rhs(t, x, mode, mem, p, dx)
        return dx.copy()

    def make_event(k: int) -> Any:  # the scipy event protocol: a callable with attributes
        def event(t: float, x: np.ndarray) -> float:
            mod.guards(t, x, mode, mem, p, g)
            # the kernel leaves a mode when a guard goes strictly below zero; SciPy also
            # counts 0 -> 0 as a crossing, so an exact zero reads as the smallest positive
            return float(g[k]) if g[k] != 0.0 else 5e-324

        event.terminal = True  # type: ignore[attr-defined]  # SciPy reads these attributes off the function
        event.direction = -1  # type: ignore[attr-defined]  # (a crossing from above ends the integration)
        return event

    def switch(k: int, t: float) -> None:
        mod.transition(k, t, y, mode, mem, p)
        if not mod.settle_modes(t, y, mode, mem, p, g, k):
            raise ReferenceError(
                f"reference solver: the modes do not settle after the switch of guard {k} at t = {t} s."
            )

    events = [make_event(k) for k in range(system.n_guards)]
    t = 0.0
    mod.record(0.0, y, mode, mem, p, out, 0)
    k_out = 1
    instant = 0
    on_surface = -1  # a guard whose two sides are one surface sits on it after its own switch
    while t < duration_s * (1 - 1e-14):
        mod.guards(t, y, mode, mem, p, g)
        violated = [k for k in np.flatnonzero(g[: system.n_guards] < 0.0) if k != on_surface]
        on_surface = -1
        if violated:  # already outside the mode (SciPy sees no crossing): switch at once
            instant += 1
            if instant > 1000:
                raise ReferenceError(f"reference solver: modes keep switching at t = {t} s without time advancing.")
            switch(int(violated[0]), t)
            continue
        instant = 0
        t_stop = min(duration_s, mod.next_event_s(mem))
        sol = solve_ivp(f, (t, t_stop), y, method="DOP853", rtol=rtol, atol=atol_vec, events=events, dense_output=True)
        if sol.status == -1:
            raise ReferenceError(f"reference solver failed: {sol.message}")
        assert sol.sol is not None and sol.t_events is not None and sol.y_events is not None  # dense output, events
        t_new = float(sol.t[-1])
        while k_out < n_out and times[k_out] <= t_new * (1 + 1e-13):
            mod.record(times[k_out], sol.sol(min(times[k_out], t_new)), mode, mem, p, out, k_out)
            k_out += 1
        y = sol.y[:, -1].copy()
        t = t_new
        if sol.status == 1:  # an event: apply the earliest guard that fired
            k = min((te[0], i) for i, te in enumerate(sol.t_events) if te.size)[1]
            y = sol.y_events[k][0].copy()
            switch(k, t)
            if k in same_surface:
                on_surface = k
        elif t >= mod.next_event_s(mem) * (1 - 1e-13):
            mod.sample(t, y, mode, mem, p)
    return out
