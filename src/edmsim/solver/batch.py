"""Compiled batch kernel: many packed variants in one call, in parallel over the cores
(numba ``prange``), each through the same :func:`~edmsim.solver.kernel.integrate` and the
same metrics function as a single run, with only the metrics kept."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..metrics import N_METRICS, step_metrics_kernel
from .kernel import N_WORK, integrate, output_rows
from .layout import N_CTRL, N_GUARDS, N_MODES, N_SIGNALS, N_STATES, S_SMODE, S_T, STATUS_OK

__all__ = ["integrate_batch"]


@njit(parallel=True, cache=True, nogil=True, error_model="numpy")
def integrate_batch(
    p, x0, t_end, dt_out, rtol, atol, max_step, max_steps, tracked, velocity, initial, reference, band, tail,
    metrics, stats, status,
):
    """Run variant ``v`` (row ``p[v]``, start ``x0[v]``, duration ``t_end[v]``) and fill
    ``metrics[v]`` (N_METRICS), ``stats[v]`` (N_STATS) and ``status[v]``."""
    for v in prange(p.shape[0]):
        n_out = output_rows(t_end[v], dt_out)
        out = np.full((n_out, N_SIGNALS), np.nan)
        work = np.zeros((N_WORK, N_STATES))
        mode = np.zeros(N_MODES, dtype=np.int64)
        ctrl = np.zeros(N_CTRL)
        g = np.zeros((2, N_GUARDS))
        status[v] = integrate(
            p[v], x0[v], t_end[v], dt_out, rtol, atol, max_step, max_steps, out, stats[v], work, mode, ctrl, g
        )
        if status[v] == STATUS_OK:
            time_s = out[:, S_T].copy()
            signal = out[:, tracked].copy()
            speed = out[:, velocity].copy()
            stop_mode = out[:, S_SMODE].copy()
            step_metrics_kernel(time_s, signal, speed, stop_mode, initial[v], reference[v], band, tail, metrics[v])
        else:
            for k in range(N_METRICS):
                metrics[v, k] = math.nan
