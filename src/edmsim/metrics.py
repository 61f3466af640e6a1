"""Step-response metrics: rise time, 2 % settling time, overshoot, steady-state error,
peak velocity, IAE, ITAE, time to reference and a limit-cycle flag.

Conventions follow MATLAB's ``stepinfo``: rise time (10 % to 90 %), settling band and
overshoot are relative to the travel from the initial to the *final* value, so they are
defined even when the response keeps a steady-state error. The steady-state error and the
integral criteria are against the *reference*.

The computation is one compiled function, shared by single runs and the batch kernel, so
a batch variant's metrics are bitwise identical to a single run's.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import jit
from .components.servo_drive import ST_BLOCKED

__all__ = ["METRIC_NAMES", "N_METRICS", "metric_names", "metrics_dict", "step_metrics", "step_metrics_kernel"]

(M_RISE, M_SETTLE, M_OVERSHOOT, M_PAST, M_SSE, M_PEAK, M_IAE, M_ITAE, M_TREF, M_SHORT, M_TAIL, M_LIMIT, N_METRICS) = range(13)

# names with the unit of the tracked signal ("{u}") or of its velocity ("{v}") to fill in
METRIC_NAMES = (
    "rise_time_s",
    "settling_time_s",
    "overshoot_pct",
    "past_reference_{u}",
    "steady_state_error_{u}",
    "peak_velocity_{v}",
    "iae_{u}_s",
    "itae_{u}_s2",
    "time_to_reference_s",
    "short_circuit_time_s",
    "tail_peak_to_peak_{u}",
    "limit_cycle",
)


@jit
def _first_crossing(time_s, signal, initial, span, level):
    """First time ``(signal - initial) / span`` reaches ``level`` (linear interpolation); NaN if never."""
    prev = 0.0
    for k in range(time_s.shape[0]):
        progress = (signal[k] - initial) / span
        if progress >= level:
            if k == 0:
                return time_s[0]
            return time_s[k - 1] + (level - prev) / (progress - prev) * (time_s[k] - time_s[k - 1])
        prev = progress
    return math.nan


@jit
def step_metrics_kernel(time_s, signal, velocity, stop_mode, initial, reference, band, tail, out):
    """Fill ``out[N_METRICS]`` with the metrics of ``signal(time_s)`` (NaN: not reached);
    ``stop_mode`` is the solver's stop-mode signal (2 while the electrode is on the workpiece)."""
    n = time_s.shape[0]
    final = signal[n - 1]
    travel = final - initial
    if travel != 0.0:
        out[M_RISE] = _first_crossing(time_s, signal, initial, travel, 0.9) - _first_crossing(
            time_s, signal, initial, travel, 0.1
        )
    else:
        out[M_RISE] = math.nan
    settle = 0.0
    peak_progress = 0.0
    past = 0.0
    direction = 1.0 if reference >= initial else -1.0
    peak_v = 0.0
    iae = 0.0
    itae = 0.0
    shorted = 0.0
    for k in range(n):
        if abs(signal[k] - final) > band * abs(travel):
            settle = time_s[min(k + 1, n - 1)]
        if travel != 0.0:
            peak_progress = max(peak_progress, (signal[k] - initial) / travel)
        past = max(past, direction * (signal[k] - reference))
        peak_v = max(peak_v, abs(velocity[k]))
        if k > 0:  # trapezoidal rule
            dt = time_s[k] - time_s[k - 1]
            e0 = abs(signal[k - 1] - reference)
            e1 = abs(signal[k] - reference)
            iae += 0.5 * dt * (e0 + e1)
            if stop_mode[k - 1] == ST_BLOCKED:
                shorted += dt
            itae += 0.5 * dt * (time_s[k - 1] * e0 + time_s[k] * e1)
    out[M_SETTLE] = settle
    out[M_OVERSHOOT] = max(0.0, peak_progress - 1.0) * 100.0
    out[M_PAST] = past
    out[M_SSE] = final - reference
    out[M_PEAK] = peak_v
    out[M_IAE] = iae
    out[M_ITAE] = itae
    out[M_SHORT] = shorted
    out[M_TREF] = _first_crossing(time_s, signal, initial, reference - initial, 1.0) if reference != initial else 0.0
    # tail: peak-to-peak and direction reversals over the last ``tail`` of the run
    t_tail = time_s[n - 1] * (1.0 - tail)
    lo, hi = math.inf, -math.inf
    reversals = 0
    last_dir = 0.0
    for k in range(n):
        if time_s[k] < t_tail:
            continue
        lo = min(lo, signal[k])
        hi = max(hi, signal[k])
        if k > 0 and time_s[k - 1] >= t_tail:
            step = signal[k] - signal[k - 1]
            if step != 0.0:
                step_dir = 1.0 if step > 0.0 else -1.0
                if last_dir != 0.0 and step_dir != last_dir:
                    reversals += 1
                last_dir = step_dir
    out[M_TAIL] = hi - lo
    out[M_LIMIT] = 1.0 if (hi - lo > band * abs(travel) and reversals >= 2) else 0.0


def metric_names(unit: str, velocity_unit: str) -> tuple[str, ...]:
    """Metric names with the units filled in, in kernel order."""
    return tuple(name.format(u=unit, v=velocity_unit) for name in METRIC_NAMES)


def metrics_dict(values: np.ndarray, unit: str, velocity_unit: str) -> dict[str, float | bool | None]:
    """Kernel metric values as a dict: NaN (not reached) becomes None, the flag a bool."""
    out: dict[str, float | bool | None] = {}
    for name, value in zip(metric_names(unit, velocity_unit), values):
        if name == "limit_cycle":
            out[name] = bool(value)
        else:
            out[name] = None if math.isnan(value) else float(value)
    return out


def step_metrics(
    time_s: np.ndarray,
    signal: np.ndarray,
    *,
    initial: float,
    reference: float,
    unit: str,
    velocity: np.ndarray,
    velocity_unit: str,
    stop_mode: np.ndarray | None = None,
    band: float = 0.02,
    tail: float = 0.25,
) -> dict[str, float | bool | None]:
    """Metrics of a step response ``signal(time_s)`` from ``initial`` towards ``reference``.

    Keys carry units: ``rise_time_s``, ``settling_time_s``, ``overshoot_pct`` (past the
    final value, % of the travel), ``past_reference_<unit>`` (furthest excursion beyond the
    reference, 0 if it never gets there), ``steady_state_error_<unit>`` (final minus reference), ``peak_velocity_<velocity_unit>``,
    ``iae_<unit>_s``, ``itae_<unit>_s2``, ``time_to_reference_s`` (first time the
    reference is reached; ``None`` if never), ``tail_peak_to_peak_<unit>`` over the last
    ``tail`` of the run, ``short_circuit_time_s`` (time on the workpiece, from the solver's
    ``stop_mode`` signal; 0 without it), and ``limit_cycle``: the tail still swings by more than the
    settling band and reverses direction at least twice (a sustained oscillation, such as
    the hunting that backlash and integral action cause).
    """
    values = np.empty(N_METRICS)
    step_metrics_kernel(
        np.ascontiguousarray(time_s, dtype=float),
        np.ascontiguousarray(signal, dtype=float),
        np.ascontiguousarray(velocity, dtype=float),
        np.zeros(len(time_s)) if stop_mode is None else np.ascontiguousarray(stop_mode, dtype=float),
        float(initial),
        float(reference),
        float(band),
        float(tail),
        values,
    )
    return metrics_dict(values, unit, velocity_unit)
