"""Step-response metrics: rise time, settling time, overshoot, steady-state error, peak
velocity, IAE, ITAE, times to the reference and to a level, the end slope with a drift flag,
and a limit-cycle flag with its period, swing and onset.

Conventions follow MATLAB's ``stepinfo`` for the shape: rise time (10 % to 90 %) and
overshoot are relative to the travel from the initial to the *final* value, so they are
defined even when the response keeps a steady-state error. The steady-state error and the
integral criteria are against the *reference*. The settling and limit-cycle band is
``band`` (2 %) of the experiment's own *scale* (the reference gap, the commanded move, the
ideal speed), not of the travel, so that a band means the same on a 21 µm gap as on a
259 µm move. Every time is interpolated linearly between output samples.

The computation is one compiled function, :func:`step_metrics_kernel`, called on the whole
trace by single runs and by the batch kernel alike (a batch run too long to hold feeds its
two passes row by row), so a batch variant's metrics are bitwise identical to a single run's.
"""

from __future__ import annotations

import math

import numpy as np

from edmsim.compiler.jit import jit

__all__ = [
    "FLAG_METRICS", "METRIC_NAMES", "N_ACC", "N_METRICS", "SETTLING_BAND", "metric_names", "metrics_dict",
    "step_metrics", "step_metrics_kernel",
]

SETTLING_BAND = 0.02
"""The settling and limit-cycle band: this fraction of the experiment's scale."""
CYCLE_TURNS = 4
"""A limit cycle needs at least this many band-sized turning points in the tail (two swings each way)."""
CYCLE_GAP = 1.5
"""Turning points belong to one sustained oscillation while they are at most this many periods apart."""
CYCLE_DECAY = 0.5
"""A sustained oscillation's last swing is at least this fraction of its largest swing in the tail."""

(
    M_RISE, M_SETTLE, M_OVERSHOOT, M_PAST, M_SSE, M_PEAK, M_IAE, M_ITAE, M_TREF, M_TLEVEL, M_SHORT, M_TAIL,
    M_SLOPE, M_DRIFT, M_LIMIT, M_PERIOD, M_SWING, M_ONSET, N_METRICS,
) = range(19)
"""Slots of the metrics array in :data:`METRIC_NAMES` order; ``N_METRICS`` is its length."""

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
    "time_to_level_s",
    "short_circuit_time_s",
    "tail_peak_to_peak_{u}",
    "end_slope_{u}_s",
    "drifting",
    "limit_cycle",
    "limit_cycle_period_s",
    "limit_cycle_peak_to_peak_{u}",
    "limit_cycle_onset_s",
)
"""The metrics of a run, in kernel order: ``{u}`` stands for the tracked signal's unit, ``{v}`` for its velocity's."""
FLAG_METRICS = ("drifting", "limit_cycle")
"""The metrics that are flags (true or false) rather than numbers."""

# accumulator slots of the two streaming passes (see step_metrics_kernel)
(
    A_N, A_T_PREV, A_Y_PREV, A_PAST, A_PEAK_V, A_IAE, A_ITAE, A_SHORT, A_TREF, A_TREF_PREV,
    A_TLEV, A_TLEV_PREV, A_LO, A_HI, A_FINAL, A_BAND, A_LEVEL, A_T_TAIL, A_T_MID,
    A_DIR, A_EXT, A_T_EXT, A_TURNS, A_TURN_T, A_TURN_Y, A_PREV_TURN_T,
    A_TAIL_TURNS, A_TAIL_FIRST, A_SWINGS, A_SWING_SUM, A_SWING_MAX, A_SWING_LAST, A_PERIOD, A_CYCLE, A_ONSET,
    A_R10, A_R90, A_PREV_PROGRESS, A_SETTLE, A_OUTSIDE, A_PEAK_PROGRESS, A_FIT_A,
) = range(42)
FIT_SLOTS = 7
"""A least-squares line takes 7 slots: count, sums of tau, tau^2, eta, tau eta, and the origin (t, y)."""
A_FIT_B = A_FIT_A + FIT_SLOTS
N_ACC = A_FIT_B + FIT_SLOTS
"""Accumulator slots of the two streaming passes; ``N_ACC`` is their number."""


@jit
def metrics_start(acc, reference, initial, band, level):
    """Reset the accumulators before the first pass; ``band`` is the absolute settling band
    (SI), ``level`` the level whose first crossing is timed (NaN: none)."""
    for k in range(N_ACC):
        acc[k] = 0.0
    acc[A_TREF] = 0.0 if reference == initial else math.nan
    acc[A_TLEV] = 0.0 if level == initial else math.nan
    acc[A_LO], acc[A_HI] = math.inf, -math.inf
    acc[A_R10], acc[A_R90], acc[A_PERIOD], acc[A_ONSET] = math.nan, math.nan, math.nan, math.nan
    acc[A_BAND], acc[A_LEVEL] = band, level


@jit
def _crossing(t0, t1, y0, y1, target):
    """Time at which the straight line from ``(t0, y0)`` to ``(t1, y1)`` reaches ``target``."""
    return t1 if y1 == y0 else t0 + (target - y0) / (y1 - y0) * (t1 - t0)


@jit
def _first_reach(acc, slot, prev_slot, k, t, y, initial, target):
    """Time the signal first gets from ``initial`` to ``target`` (slot stays NaN until then)."""
    if math.isnan(acc[slot]) and not math.isnan(target):
        progress = (y - initial) / (target - initial)
        if progress >= 1.0:
            acc[slot] = t if k == 0 else _crossing(acc[A_T_PREV], t, acc[prev_slot], progress, 1.0)
        acc[prev_slot] = progress


@jit
def _turning_point(acc, k, t, y):
    """Band-hysteresis extremum tracker: True when the extreme held so far is confirmed as a
    turning point (the signal has come back from it by more than the band); it moves to
    ``A_TURN_T``/``A_TURN_Y``, the one before to ``A_PREV_TURN_T``."""
    if k == 0:
        acc[A_DIR], acc[A_EXT], acc[A_T_EXT] = 0.0, y, t
        return False
    d = acc[A_DIR]
    if d == 0.0:
        if abs(y - acc[A_EXT]) > acc[A_BAND]:
            acc[A_DIR] = 1.0 if y > acc[A_EXT] else -1.0
            acc[A_EXT], acc[A_T_EXT] = y, t
        return False
    if d * (y - acc[A_EXT]) >= 0.0:
        acc[A_EXT], acc[A_T_EXT] = y, t
        return False
    if d * (acc[A_EXT] - y) <= acc[A_BAND]:
        return False
    acc[A_PREV_TURN_T] = acc[A_TURN_T]
    acc[A_TURN_T], acc[A_TURN_Y] = acc[A_T_EXT], acc[A_EXT]
    acc[A_DIR], acc[A_EXT], acc[A_T_EXT] = -d, y, t
    acc[A_TURNS] += 1.0
    return True


@jit
def _fit_add(acc, base, t, y):
    """One sample into the least-squares line in slots ``base ...`` (about its first sample)."""
    if acc[base] == 0.0:
        acc[base + 5], acc[base + 6] = t, y
    tau, eta = t - acc[base + 5], y - acc[base + 6]
    acc[base] += 1.0
    acc[base + 1] += tau
    acc[base + 2] += tau * tau
    acc[base + 3] += eta
    acc[base + 4] += tau * eta


@jit
def _fit_slope(acc, base):
    """The slope of the least-squares line in slots ``base ...`` (0 with fewer than 2 samples)."""
    n, s1, s2 = acc[base], acc[base + 1], acc[base + 2]
    spread = n * s2 - s1 * s1
    return (n * acc[base + 4] - s1 * acc[base + 3]) / spread if spread > 0.0 else 0.0


@jit
def metrics_pass1(acc, t, y, v, short, initial, reference, t_tail):
    """First pass, one sample: everything that needs no final value (past the reference,
    peak speed, IAE, ITAE, times to the reference and the level, the tail's swing and
    turning points), the final value and the time on the workpiece so far (``short``)."""
    k = acc[A_N]
    direction = 1.0 if reference >= initial else -1.0
    acc[A_PAST] = max(acc[A_PAST], direction * (y - reference))
    acc[A_PEAK_V] = max(acc[A_PEAK_V], abs(v))
    if k > 0:  # trapezoidal rule
        dt = t - acc[A_T_PREV]
        e0 = abs(acc[A_Y_PREV] - reference)
        e1 = abs(y - reference)
        acc[A_IAE] += 0.5 * dt * (e0 + e1)
        acc[A_ITAE] += 0.5 * dt * (acc[A_T_PREV] * e0 + t * e1)
    _first_reach(acc, A_TREF, A_TREF_PREV, k, t, y, initial, reference)
    _first_reach(acc, A_TLEV, A_TLEV_PREV, k, t, y, initial, acc[A_LEVEL])
    previous_turn_y = acc[A_TURN_Y]
    if _turning_point(acc, k, t, y) and acc[A_TURN_T] >= t_tail:
        acc[A_TAIL_TURNS] += 1.0
        if acc[A_TAIL_TURNS] == 1.0:
            acc[A_TAIL_FIRST] = acc[A_TURN_T]
        else:  # the swing from the turning point before, also in the tail
            swing = abs(acc[A_TURN_Y] - previous_turn_y)
            acc[A_SWINGS] += 1.0
            acc[A_SWING_SUM] += swing
            acc[A_SWING_MAX] = max(acc[A_SWING_MAX], swing)
            acc[A_SWING_LAST] = swing
    if t >= t_tail:  # tail: swing
        acc[A_LO] = min(acc[A_LO], y)
        acc[A_HI] = max(acc[A_HI], y)
    acc[A_T_TAIL] = t_tail
    acc[A_T_PREV], acc[A_Y_PREV], acc[A_FINAL], acc[A_SHORT] = t, y, y, short
    acc[A_N] = k + 1


@jit
def metrics_middle(acc):
    """Between the passes: the limit cycle of the tail (its period from the turning points,
    sustained to the end and not decaying); the sample counter and tracker restart."""
    turns = acc[A_TAIL_TURNS]
    if turns >= 2.0:
        acc[A_PERIOD] = 2.0 * (acc[A_TURN_T] - acc[A_TAIL_FIRST]) / (turns - 1.0)
    sustained = turns >= CYCLE_TURNS and acc[A_T_PREV] - acc[A_TURN_T] <= CYCLE_GAP * acc[A_PERIOD]
    acc[A_CYCLE] = 1.0 if sustained and acc[A_SWING_LAST] >= CYCLE_DECAY * acc[A_SWING_MAX] else 0.0
    acc[A_N] = 0.0
    acc[A_PREV_PROGRESS] = 0.0
    acc[A_TURNS] = 0.0
    acc[A_T_MID] = 0.5 * (acc[A_T_TAIL] + acc[A_T_PREV])  # the two halves of the tail get a line each


@jit
def metrics_pass2(acc, t, y, initial):
    """Second pass, one sample: what needs the final value, the end time or the period (rise
    crossings, the last entry into the settling band, the peak progress, the least-squares
    lines through the two halves of the tail, the limit cycle's onset)."""
    k = acc[A_N]
    final, band = acc[A_FINAL], acc[A_BAND]
    travel = final - initial
    if abs(y - final) > band:
        if k == 0:
            acc[A_SETTLE] = t
        acc[A_OUTSIDE] = 1.0
    elif acc[A_OUTSIDE] > 0.5:  # back inside: where the line crossed the band edge it came from
        edge = final + band if acc[A_Y_PREV] > final else final - band
        acc[A_SETTLE] = _crossing(acc[A_T_PREV], t, acc[A_Y_PREV], y, edge)
        acc[A_OUTSIDE] = 0.0
    if travel != 0.0:
        progress = (y - initial) / travel
        prev = acc[A_PREV_PROGRESS]
        if math.isnan(acc[A_R10]) and progress >= 0.1:
            acc[A_R10] = t if k == 0 else _crossing(acc[A_T_PREV], t, prev, progress, 0.1)
        if math.isnan(acc[A_R90]) and progress >= 0.9:
            acc[A_R90] = t if k == 0 else _crossing(acc[A_T_PREV], t, prev, progress, 0.9)
        acc[A_PEAK_PROGRESS] = max(acc[A_PEAK_PROGRESS], progress)
        acc[A_PREV_PROGRESS] = progress
    if t >= acc[A_T_TAIL]:
        _fit_add(acc, A_FIT_A if t < acc[A_T_MID] else A_FIT_B, t, y)
    if _turning_point(acc, k, t, y) and (
        acc[A_TURNS] == 1.0 or acc[A_TURN_T] - acc[A_PREV_TURN_T] > CYCLE_GAP * acc[A_PERIOD]
    ):
        acc[A_ONSET] = acc[A_TURN_T]  # a new sequence of turning points starts here
    acc[A_T_PREV], acc[A_Y_PREV] = t, y
    acc[A_N] = k + 1


@jit
def metrics_finish(acc, initial, reference, out):
    """``out[N_METRICS]`` from the accumulators after both passes (NaN: not reached)."""
    final = acc[A_FINAL]
    travel = final - initial
    cycle = acc[A_CYCLE] > 0.5
    early, slope = _fit_slope(acc, A_FIT_A), _fit_slope(acc, A_FIT_B)
    # the motion still to come: the end slope times the time constant of the decay from the
    # first half of the tail to the second, or times the run's length if it does not decay
    ahead = acc[A_T_PREV]
    if early * slope > 0.0 and abs(slope) < abs(early):
        ahead = min(ahead, (acc[A_T_PREV] - acc[A_T_TAIL]) / 2.0 / math.log(early / slope))
    out[M_RISE] = acc[A_R90] - acc[A_R10] if travel != 0.0 else math.nan
    out[M_SETTLE] = acc[A_SETTLE]
    out[M_OVERSHOOT] = max(0.0, acc[A_PEAK_PROGRESS] - 1.0) * 100.0
    out[M_PAST] = acc[A_PAST]
    out[M_SSE] = final - reference
    out[M_PEAK] = acc[A_PEAK_V]
    out[M_IAE] = acc[A_IAE]
    out[M_ITAE] = acc[A_ITAE]
    out[M_SHORT] = acc[A_SHORT]
    out[M_TREF] = acc[A_TREF]
    out[M_TLEVEL] = acc[A_TLEV]
    out[M_TAIL] = acc[A_HI] - acc[A_LO]
    out[M_SLOPE] = slope
    out[M_DRIFT] = 1.0 if not cycle and abs(slope) * ahead > acc[A_BAND] else 0.0
    out[M_LIMIT] = 1.0 if cycle else 0.0
    out[M_PERIOD] = acc[A_PERIOD] if cycle else math.nan
    out[M_SWING] = acc[A_SWING_SUM] / acc[A_SWINGS] if cycle else math.nan
    out[M_ONSET] = acc[A_ONSET] if cycle else math.nan


@jit
def step_metrics_kernel(time_s, signal, velocity, short, initial, reference, band, level, tail, out, acc):
    """Fill ``out[N_METRICS]`` with the metrics of ``signal(time_s)`` (NaN: not reached);
    ``short`` is the time spent on the workpiece so far (the servo drive's
    ``short_circuit_time_s`` signal), ``band`` the absolute settling band, ``level`` the
    level to time (NaN: none); ``acc`` (N_ACC) is scratch.

    Single runs and the batch kernel both call this on a whole trace; a batch run too long to
    hold feeds the same two passes row by row instead (:mod:`edmsim.solver.hybrid`)."""
    n = time_s.shape[0]
    t_tail = time_s[n - 1] * (1.0 - tail)
    metrics_start(acc, reference, initial, band, level)
    for k in range(n):
        metrics_pass1(acc, time_s[k], signal[k], velocity[k], short[k], initial, reference, t_tail)
    metrics_middle(acc)
    for k in range(n):
        metrics_pass2(acc, time_s[k], signal[k], initial)
    metrics_finish(acc, initial, reference, out)


def metric_names(unit: str, velocity_unit: str, *, level: bool = True) -> tuple[str, ...]:
    """Metric names with the units filled in, in kernel order (without ``time_to_level_s``
    when the experiment has no ``level``)."""
    names = (name.format(u=unit, v=velocity_unit) for name in METRIC_NAMES)
    return tuple(name for name in names if level or name != "time_to_level_s")


def metrics_dict(
    values: np.ndarray, unit: str, velocity_unit: str, *, level: bool = True
) -> dict[str, float | bool | None]:
    """Kernel metric values as a dict: NaN (not reached) becomes None, the flags bools."""
    out: dict[str, float | bool | None] = {}
    for name, value in zip(metric_names(unit, velocity_unit), values, strict=True):
        if name == "time_to_level_s" and not level:
            continue
        if name in FLAG_METRICS:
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
    short_circuit_time_s: np.ndarray | None = None,
    scale: float | None = None,
    level: float | None = None,
    band: float = SETTLING_BAND,
    tail: float = 0.25,
) -> dict[str, float | bool | None]:
    """Metrics of a step response ``signal(time_s)`` from ``initial`` towards ``reference``.

    The band is ``band * scale`` (``scale`` defaults to the commanded move
    ``|reference - initial|``). Keys carry units:

    * ``rise_time_s`` (10-90 % of the travel to the final value), ``settling_time_s`` (the
      last entry into the band around the final value), ``overshoot_pct`` (past the final
      value, % of the travel), ``past_reference_<unit>`` (furthest excursion beyond the
      reference, 0 if it never gets there), ``steady_state_error_<unit>`` (final minus
      reference), ``peak_velocity_<velocity_unit>``, ``iae_<unit>_s``, ``itae_<unit>_s2``;
    * ``time_to_reference_s`` and, with ``level``, ``time_to_level_s``: the first time the
      signal gets there from ``initial`` (``None`` if never);
    * ``short_circuit_time_s``: time on the workpiece, the last value of the cumulative
      signal ``short_circuit_time_s`` (0 without it; the servo drive accumulates it between
      the located contact and release instants, so it does not depend on the output interval);
    * over the last ``tail`` of the run: ``tail_peak_to_peak_<unit>``;
      ``end_slope_<unit>_s``, the least-squares slope over the tail's second half;
      ``drifting``: no limit cycle, and the motion still to come is larger than the band,
      estimated as the end slope times the decay time from the first half's slope to the
      second's (an exponential approach), or times the run's length if it does not decay;
    * ``limit_cycle``: at least four band-sized turning points in the tail (the signal comes
      back from an extreme by more than the band), the last one no more than 1.5 periods
      before the end and its swing at least half the largest one (sustained, not decaying),
      as the hunting that backlash and integral action cause or a stick-slip sawtooth;
      then ``limit_cycle_period_s`` (from the tail's turning points),
      ``limit_cycle_peak_to_peak_<unit>`` (their mean swing) and ``limit_cycle_onset_s``
      (the first turning point of the sequence that lasts to the end, none more than 1.5
      periods apart), else ``None``.
    """
    reach = abs(reference - initial) if scale is None else scale
    values = np.empty(N_METRICS)
    step_metrics_kernel(
        np.ascontiguousarray(time_s, dtype=float),
        np.ascontiguousarray(signal, dtype=float),
        np.ascontiguousarray(velocity, dtype=float),
        np.zeros(len(time_s)) if short_circuit_time_s is None else np.ascontiguousarray(short_circuit_time_s, float),
        float(initial),
        float(reference),
        float(band * reach),
        math.nan if level is None else float(level),
        float(tail),
        values,
        np.empty(N_ACC),
    )
    return metrics_dict(values, unit, velocity_unit, level=level is not None)
