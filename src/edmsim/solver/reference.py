"""Reference path: SciPy ``solve_ivp`` (DOP853 at tight tolerance) with its own event
location, on the same right-hand side, guards and transitions as the compiled kernel.

It is slow (Python calls per evaluation) and exists to check the fast path: a different
integrator, step control, dense output and root finder must give the same trajectories.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from . import layout as L
from .driver import initial_state
from .kernel import guards, initialise, rhs, sample_controller, settle_modes, signals, transition

__all__ = ["solve_reference"]


def solve_reference(
    p: np.ndarray, duration_s: float, output_interval_s: float, *, rtol: float = 1e-11, atol: float = 1e-14
) -> np.ndarray:
    """Signals (rows as in ``layout.SIGNALS``) every ``output_interval_s`` from 0 to ``duration_s``."""
    y = initial_state(p)
    mode = np.zeros(L.N_MODES, dtype=np.int64)
    ctrl = np.zeros(L.N_CTRL)
    g = np.empty(L.N_GUARDS)
    initialise(y, mode, ctrl, p, g)
    n_out = int(np.floor(duration_s / output_interval_s + 1e-9)) + 1
    times = np.arange(n_out) * output_interval_s
    out = np.full((n_out, L.N_SIGNALS), np.nan)
    atol_vec = atol * np.asarray(L.STATE_SCALES)
    dx = np.empty(L.N_STATES)

    def f(t: float, x: np.ndarray) -> np.ndarray:
        rhs(t, x, mode, ctrl, p, dx)
        return dx.copy()

    def make_event(k: int):  # noqa: ANN202 - scipy event protocol
        def event(t: float, x: np.ndarray) -> float:
            guards(x, mode, ctrl, p, g)
            return float(g[k])

        event.terminal = True  # type: ignore[attr-defined]
        event.direction = -1  # type: ignore[attr-defined]
        return event

    events = [make_event(k) for k in range(L.N_GUARDS)]
    t = 0.0
    signals(0.0, y, mode, ctrl, p, out, 0)
    k_out = 1
    while t < duration_s * (1 - 1e-14):
        t_stop = min(duration_s, ctrl[L.C_NEXT])
        sol = solve_ivp(f, (t, t_stop), y, method="DOP853", rtol=rtol, atol=atol_vec, events=events, dense_output=True)
        if sol.status == -1:
            raise RuntimeError(f"reference solver failed: {sol.message}")
        t_new = float(sol.t[-1])
        while k_out < n_out and times[k_out] <= t_new * (1 + 1e-13):
            signals(times[k_out], sol.sol(min(times[k_out], t_new)), mode, ctrl, p, out, k_out)
            k_out += 1
        y = sol.y[:, -1].copy()
        t = t_new
        if sol.status == 1:  # an event: apply the first guard that fired
            k = next(i for i, te in enumerate(sol.t_events) if te.size)
            y = sol.y_events[k][0].copy()
            transition(k, y, mode, p)
            settle_modes(y, mode, ctrl, p, g, k)
        elif t >= ctrl[L.C_NEXT] * (1 - 1e-13):
            sample_controller(t, y, mode, ctrl, p)
    return out
