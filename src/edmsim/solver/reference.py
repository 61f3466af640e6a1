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
from .kernel import guards, initialise, output_rows, rhs, sample_controller, settle_modes, signals, transition

__all__ = ["solve_reference"]

# guards whose switching surface is the same on both sides of the switch (a backlash flank,
# the integrator clamp): right after that switch the state sits on it, within rounding
_SAME_SURFACE = (L.G_BACKLASH_POS, L.G_BACKLASH_NEG, L.G_INTEGRATOR)


def solve_reference(
    p: np.ndarray, duration_s: float, output_interval_s: float, *, rtol: float = 1e-11, atol: float = 1e-14
) -> np.ndarray:
    """Signals (rows as in ``layout.SIGNALS``) every ``output_interval_s`` from 0 to ``duration_s``."""
    y = initial_state(p)
    mode = np.zeros(L.N_MODES, dtype=np.int64)
    ctrl = np.zeros(L.N_CTRL)
    g = np.empty(L.N_GUARDS)
    initialise(y, mode, ctrl, p, g)
    n_out = output_rows(duration_s, output_interval_s)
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
            # the kernel leaves a mode when a guard goes strictly below zero; SciPy also
            # counts 0 -> 0 as a crossing, so an exact zero reads as the smallest positive
            return float(g[k]) if g[k] != 0.0 else 5e-324

        event.terminal = True  # type: ignore[attr-defined]
        event.direction = -1  # type: ignore[attr-defined]
        return event

    events = [make_event(k) for k in range(L.N_GUARDS)]
    t = 0.0
    signals(0.0, y, mode, ctrl, p, out, 0)
    k_out = 1
    instant = 0
    on_surface = -1  # a guard whose two sides are one surface sits on it after its own switch
    while t < duration_s * (1 - 1e-14):
        guards(y, mode, ctrl, p, g)
        violated = [k for k in np.flatnonzero(g < 0.0) if k != on_surface]
        on_surface = -1
        if violated:  # already outside the mode (SciPy sees no crossing): switch at once
            instant += 1
            if instant > 1000:
                raise RuntimeError(f"reference solver: modes keep switching at t = {t} s without time advancing")
            k = int(violated[0])
            transition(k, y, mode, p)
            settle_modes(y, mode, ctrl, p, g, k)
            continue
        instant = 0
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
        if sol.status == 1:  # an event: apply the earliest guard that fired
            k = min((te[0], i) for i, te in enumerate(sol.t_events) if te.size)[1]
            y = sol.y_events[k][0].copy()
            transition(k, y, mode, p)
            settle_modes(y, mode, ctrl, p, g, k)
            if k in _SAME_SURFACE:
                on_surface = k
        elif t >= ctrl[L.C_NEXT] * (1 - 1e-13):
            sample_controller(t, y, mode, ctrl, p)
    return out
