"""Step-response metrics: rise time, 2 % settling time, overshoot, steady-state error,
peak velocity, IAE and ITAE.

Conventions follow MATLAB's ``stepinfo``: rise time (10 % to 90 %), settling band and
overshoot are relative to the travel from the initial to the *final* value, so they are
defined even when the response keeps a steady-state error. The steady-state error and the
integral criteria are against the *reference*.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import trapezoid

__all__ = ["step_metrics"]


def _first_crossing(time_s: np.ndarray, progress: np.ndarray, level: float) -> float | None:
    """First time the normalised progress reaches ``level`` (linear interpolation)."""
    idx = np.flatnonzero(progress >= level)
    if idx.size == 0:
        return None
    k = int(idx[0])
    if k == 0:
        return float(time_s[0])
    p0, p1 = progress[k - 1], progress[k]
    return float(time_s[k - 1] + (level - p0) / (p1 - p0) * (time_s[k] - time_s[k - 1]))


def step_metrics(
    time_s: np.ndarray,
    signal: np.ndarray,
    *,
    initial: float,
    reference: float,
    unit: str,
    velocity: np.ndarray,
    velocity_unit: str,
    band: float = 0.02,
) -> dict[str, float | None]:
    """Metrics of a step response ``signal(time_s)`` from ``initial`` towards ``reference``.

    Keys carry units: ``rise_time_s``, ``settling_time_s``, ``overshoot_pct``,
    ``steady_state_error_<unit>`` (final minus reference), ``peak_velocity_<velocity_unit>``,
    ``iae_<unit>_s``, ``itae_<unit>_s2`` and ``time_to_reference_s`` (first time the
    reference is reached; ``None`` if never).
    """
    final = float(signal[-1])
    travel = final - initial
    progress = (signal - initial) / travel if travel != 0.0 else np.zeros_like(signal)
    t10 = _first_crossing(time_s, progress, 0.1)
    t90 = _first_crossing(time_s, progress, 0.9)
    outside = np.flatnonzero(np.abs(signal - final) > band * abs(travel))
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] + 1 < time_s.size:
        settling = float(time_s[outside[-1] + 1])
    else:
        settling = float(time_s[-1])
    overshoot = max(0.0, float(np.max(progress)) - 1.0) * 100.0 if travel != 0.0 else 0.0
    ref_progress = (signal - initial) / (reference - initial) if reference != initial else np.ones_like(signal)
    error = np.abs(signal - reference)
    return {
        "rise_time_s": (t90 - t10) if t10 is not None and t90 is not None else None,
        "settling_time_s": settling,
        "overshoot_pct": overshoot,
        f"steady_state_error_{unit}": final - reference,
        f"peak_velocity_{velocity_unit}": float(np.max(np.abs(velocity))),
        f"iae_{unit}_s": float(trapezoid(error, time_s)),
        f"itae_{unit}_s2": float(trapezoid(time_s * error, time_s)),
        "time_to_reference_s": _first_crossing(time_s, ref_progress, 1.0),
    }
