"""The pulse-level EDM process: a stochastic pulse train behind the same generator as
eqs. (5)-(7), simulated pulse by pulse inside the windows of a pulse clock.

Every ``pulse.window_s`` a time event simulates the pulses of the next window at the gap of
that instant (the electrode moves well under 1 um in a 0.1 ms window); a pulse that runs past
the window's end carries on into the next one. The servo sees the window's mean gap voltage
(the waveform's exact average over the window), through the gap sensor's averaging filter.

Each pulse, at its start:

* **short circuit** if the electrode touches the workpiece (gap <= 0), or through a debris
  bridge with probability :math:`1 - \\exp(-(c / c_b)(\\delta_{ref} / \\delta))` (chosen: a
  bridge needs dense debris across a narrow gap);
* else an **arc** (ignition with no delay) with probability
  :math:`1 - (1 - p_0) \\exp(-c / c_a)`, with :math:`p_0 = e^{-t_{off}/\\tau_{di}}` the arcs of a
  clean gap not yet deionised in the off time (chosen; arcs rise with contamination,
  Schumacher, CIRP Annals 39(1), 1990);
* else a spark whose **ignition delay** is drawn by inverse CDF (:func:`ignition_delay_draw_s`)
  from ``pulse.delay_law`` with the law's mean at the gap shortened by debris,
  :math:`\\bar t_d = t_d(\\delta) / (1 + c / c_d)` (chosen: debris lowers the breakdown
  strength, Schumacher 1990); a delay beyond the generator's ``open_timeout_s`` makes an
  **open** pulse. The laws: exponential or Weibull with the mean of eq. (6); SPARC's hazard
  (:func:`sparc_median_delay_s`); a two-regime Weibull mixture with a critical gap
  (:func:`mixture_fast_weight`).

A discharge removes a lognormal crater of mean :math:`C \\alpha V_{arc} I t_{on}` (eq. 5 per
discharge, so that the mean rate is eq. (5) with ``F_s = 1 / (t_d + t_on + t_off)``); an arc
removes ``arc_removal_fraction`` of it; a short removes nothing. The crater's volume enters
the gap as debris (volume fraction ``c`` of the gap volume ``A delta``), which flushing
removes with the time constant :math:`\\tau_f (\\delta_{ref} / \\delta)^2` (chosen: Poiseuille
flow in a slot carries :math:`\\propto \\delta^3`, the gap holds :math:`\\propto \\delta`).
Each discharge also wears ``wear_ratio`` times its crater off the electrode, over the
electrode area, and the gap is measured from the worn tip, ``delta = z + ell - w`` (as in
:mod:`.average`); the servo drive's end stop is ``w - ell``.

Each finished pulse is classified from its simulated levels by :func:`classify_levels`, the
same rule :mod:`edmsim.studies.pulse_analysis` applies to sampled waveforms. Random numbers are
counter-based (:mod:`.rng`): draw ``slot`` of pulse ``n`` is SplitMix64 output
``8 n + slot`` of ``pulse.seed``, so a run is reproducible to the bit from its seed.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from edmsim.compiler.jit import inline, jit
from edmsim.components.base import Component, Input, Signal, slots
from edmsim.components.process.equations import (
    GENERATOR_PARAMS,
    gap_voltage_v,
    generator_slots,
    ignition_delay_s,
    reference_gap_m,
)
from edmsim.components.process.rng import uniform

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SystemParams

OPEN, NORMAL, ARC, SHORT = 0, 1, 2, 3
STATE_NAMES = ("open", "normal", "arc", "short")
PENDING = -1.0  # the next pulse is not drawn yet; it starts at the pulse-start slot
DRAWS_PER_PULSE = 8
D_BRIDGE, D_ARC, D_DELAY, D_CRATER1, D_CRATER2, D_REGIME = 0, 1, 2, 3, 4, 5
DELAY_LAWS = ("exponential", "weibull", "sparc", "weibull_mixture")
"""The ignition-delay laws of ``pulse.delay_law``, by their code in the parameter vector."""
LAW_EXPONENTIAL, LAW_WEIBULL, LAW_SPARC, LAW_MIXTURE = range(len(DELAY_LAWS))
SPARC_A_S_PER_M2, SPARC_B_S_PER_M, SPARC_C_S = 0.48e-6 / 1e-12, -3.69e-6 / 1e-6, 14.05e-6
"""SPARC's median delay ``0.48 g^2 - 3.69 g + 14.05`` (µs, g in µm) in SI: s/m², s/m, s."""
SPARC_VERTEX_GAP_M = -SPARC_B_S_PER_M / (2.0 * SPARC_A_S_PER_M2)
"""The gap of the SPARC quadratic's minimum (3.84 µm): below it the median is held (chosen)."""
GAP_FLOOR_M = 1e-6  # the narrowest gap of the debris and flushing laws (contact holds debris in the roughness)
LOG_FIELDS = ("start_s", "ignition_delay_s", "state", "crater_m3", "end_s", "gap_m", "law_mean_delay_s")
L_START, L_DELAY, L_STATE, L_CRATER, L_END, L_GAP, L_MEAN = range(len(LOG_FIELDS))
N_LOG = len(LOG_FIELDS)

KIND = "pulse"
"""The process model's ``process.model``: its name in the registry and in parameter files."""

PARAMS = (
    *GENERATOR_PARAMS, "reference_gap_m",
    "window_s", "seed", "delay_law", "weibull_shape", "weibull_scale_per_mean", "open_timeout_s", "crater_sigma",
    "arcs_on", "clean_arc_probability", "arc_removal_fraction", "debris_on", "flushing_time_s",
    "debris_delay_fraction", "debris_arc_fraction", "debris_bridge_fraction",
    "open_current_threshold_a", "short_voltage_threshold_v", "arc_delay_threshold_s", "wear_ratio",
    "mixture_critical_gap_m", "mixture_transition_gap_m", "mixture_fast_shape", "mixture_fast_scale_per_mean",
)
(
    VMAX, VARC, VSHORT, IGAP, TON, TOFF, CREM, ALPHA, AREA, BDC, BDE, GAP_REF,
    WINDOW, SEED, LAW, WSHAPE, WSCALE, TIMEOUT, CSIGMA, ARCS_ON, P_CLEAN, ARC_REM, DEBRIS_ON, TFLUSH,
    C_DELAY, C_ARC, C_BRIDGE, THR_OPEN, THR_SHORT, THR_ARC, WEAR, MIX_GAP, MIX_WIDTH, MIX_SHAPE, MIX_SCALE,
) = slots(PARAMS, *PARAMS)

MEMORY = (
    "next_event_s", "window_voltage_v", "workpiece_position_m", "debris_fraction", "debris_time_s", "pulses_drawn",
    "pulse_start_s", "pulse_delay_s", "pulse_mean_delay_s", "pulse_kind", "pulse_crater_m3", "pulses_open",
    "pulses_normal", "pulses_arc", "pulses_short", "ignition_delay_sum_s", "removed_volume_m3",
    "short_circuit_pulse_time_s", "short_circuit_fraction", "electrode_wear_m",
)
(
    C_NEXT, C_VWIN, C_W, C_DEBRIS, C_DEBRIS_T, C_DRAWN, C_PSTART, C_PDELAY, C_PMEAN, C_PKIND, C_PCRATER, C_NOPEN,
    C_NNORMAL,
    C_NARC, C_NSHORT, C_DELAY_SUM, C_REMOVED, C_SHORT_T, C_SHORT_FRAC, C_WEAR,
) = slots(MEMORY, *MEMORY)
REPLAYED = MEMORY[3:]  # recorded under their own names, with the window voltage and the surface, so that
# any window can be replayed from a recorded row

SIGNALS = (
    Signal("workpiece_position_m", "workpiece surface position w"),
    Signal("gap_m", "gap between the worn electrode tip and the workpiece, z + wear - w"),
    Signal("ignition_delay_s", "mean ignition delay of the law (eq. (6), or SPARC's) shortened by debris"),
    Signal("gap_voltage_v", "the pulse window's mean gap voltage"),
    Signal("debris_fraction", "debris volume fraction of the gap"),
    Signal("debris_time_s", "time of the debris value"),
    Signal("pulses_drawn", "pulses started so far (the random-number counter)"),
    Signal("pulse_start_s", "start of the pulse in progress"),
    Signal("pulse_delay_s", "drawn ignition delay of the pulse in progress"),
    Signal("pulse_mean_delay_s", "the law's mean delay for the pulse in progress (0: no delay was drawn)"),
    Signal("pulse_kind", "kind of the pulse in progress (-1 not drawn, 0 open, 1 spark, 2 arc, 3 short)"),
    Signal("pulse_crater_m3", "crater volume of the pulse in progress"),
    Signal("pulses_open", "open pulses so far"),
    Signal("pulses_normal", "normal sparks so far"),
    Signal("pulses_arc", "arcs so far"),
    Signal("pulses_short", "short-circuit pulses so far"),
    Signal("ignition_delay_sum_s", "sum of the ignition delays of the sparks and arcs so far"),
    Signal("removed_volume_m3", "volume removed so far"),
    Signal("short_circuit_pulse_time_s", "time in short-circuit pulses so far"),
    Signal("short_circuit_fraction", "share of the last window's time in short circuit"),
    Signal("electrode_wear_m", "electrode length worn off the tip"),
)
S_W, S_GAP, S_TD, S_VG = 0, 1, 2, 3
S_MEMORY = 4  # the replayed memory follows, in REPLAYED order


def weibull_scale_per_mean(shape: float) -> float:
    """Weibull scale over mean, :math:`1 / \\Gamma(1 + 1/k)`, so that the law keeps eq. (6)'s mean."""
    return 1.0 / math.gamma(1.0 + 1.0 / shape)


def pack(params: SystemParams) -> dict[str, float]:
    """The process's slots: the generator of ``[process]``, the laws of ``[pulse]``."""
    pr, pu = params.process, params.pulse
    return {
        **generator_slots(pr),
        "reference_gap_m": reference_gap_m(params),
        "window_s": pu.window_s,
        "seed": float(pu.seed),
        "delay_law": float(DELAY_LAWS.index(pu.delay_law)),
        "weibull_shape": pu.weibull_shape,
        "weibull_scale_per_mean": weibull_scale_per_mean(pu.weibull_shape),
        "open_timeout_s": pu.open_timeout_s,
        "crater_sigma": math.sqrt(math.log1p(pu.crater_cv**2)),
        "arcs_on": float(pu.arcs_enabled),
        "clean_arc_probability": (
            math.exp(-pr.pulse_off_time_s / pu.deionisation_time_s) if pu.deionisation_time_s > 0.0 else 0.0
        ),
        "arc_removal_fraction": pu.arc_removal_fraction,
        "debris_on": float(pu.debris_enabled),
        "flushing_time_s": pu.flushing_time_s,
        "debris_delay_fraction": pu.debris_delay_fraction,
        "debris_arc_fraction": pu.debris_arc_fraction,
        "debris_bridge_fraction": pu.debris_bridge_fraction,
        "open_current_threshold_a": pu.open_current_threshold_a,
        "short_voltage_threshold_v": pu.short_voltage_threshold_v,
        "arc_delay_threshold_s": pu.arc_delay_threshold_s,
        "wear_ratio": pr.wear_ratio,
        "mixture_critical_gap_m": pu.mixture_critical_gap_m,
        "mixture_transition_gap_m": pu.mixture_transition_gap_m,
        "mixture_fast_shape": pu.mixture_fast_shape,
        "mixture_fast_scale_per_mean": pu.mixture_fast_delay_fraction * weibull_scale_per_mean(pu.mixture_fast_shape),
    }


COMPONENT = Component(
    name="pulse_process",
    module=__name__,
    params=PARAMS,
    pack=pack,
    memory=MEMORY,
    time_event=True,
    inputs=(Input("electrode_position_m"), Input("on_workpiece")),
    feedthrough=("electrode_position_m",),
    outputs=("stop_position_m", "gap_voltage_v", "short_circuit_fraction"),
    signals=SIGNALS,
)


# --- the laws ----------------------------------------------------------------------------------
@jit
def ignition_delay_draw_s(u: float, mean_s: float, weibull: bool, shape: float, scale_per_mean: float) -> float:
    """Inverse CDF of an exponential or Weibull delay law of mean ``mean_s`` at ``u`` in [0, 1).

    Exponential (the statistical time lag of breakdown, von Laue 1925; Kunieda et al., CIRP
    Annals 54(2), 2005), :math:`F(t) = 1 - e^{-t/\\bar t}`:

    .. math:: t = -\\bar t \\ln(1 - u)

    Weibull (breakdown times, IEC 62539), :math:`F(t) = 1 - e^{-(t/\\lambda)^k}` with
    :math:`\\lambda = \\bar t / \\Gamma(1 + 1/k)`:

    .. math:: t = \\lambda (-\\ln(1 - u))^{1/k}
    """
    hazard = -math.log1p(-u)
    if weibull:
        return mean_s * scale_per_mean * hazard ** (1.0 / shape)
    return mean_s * hazard


@jit
def sparc_median_delay_s(gap_m: float) -> float:
    """SPARC's ignition law (E. Gonzalez Sanchez, github.com/geduardo/SPARC, its ignition
    module): a constant hazard :math:`\\lambda = \\ln 2 / (0.48 g^2 - 3.69 g + 14.05)` per µs
    with ``g`` the gap in µm, i.e. an exponential delay whose median is the denominator, in µs.

    SPARC applies it above its 2 µm hard-short gap; the quadratic has no real root (it stays
    positive) and its minimum, 6.96 µs, lies at 3.84 µm, below which it would lengthen as the
    gap narrows: the median is held at the minimum there (chosen)."""
    g = max(gap_m, SPARC_VERTEX_GAP_M)
    return (SPARC_A_S_PER_M2 * g + SPARC_B_S_PER_M) * g + SPARC_C_S


@jit
def mixture_fast_weight(gap_m: float, p: np.ndarray) -> float:
    """The weight of the fast regime of the two-regime Weibull mixture (Esteves, Hensen, Kuffa
    & Wegener, "Ignition delay time modeling in wire-EDM", JMMP 7(5), 177, 2023: the delay
    distribution splits into two Weibull regimes at a critical gap of about 8-10 µm):
    :math:`w = 1 / (1 + e^{(\\delta - \\delta_c) / \\Delta})`, the narrow gap's fast regime
    giving way to the slow one over ``mixture_transition_gap_m`` (the logistic form, its width,
    the fast regime's shape and mean are chosen: the source gives no values for them here)."""
    return 1.0 / (1.0 + math.exp(min((gap_m - p[MIX_GAP]) / p[MIX_WIDTH], 700.0)))


@jit
def law_mean_s(gap_m: float, p: np.ndarray) -> float:
    """The law's mean delay on a clean gap: eq. (6) (exponential, Weibull and the mixture's slow
    regime), or SPARC's median over ``ln 2``."""
    if p[LAW] == LAW_SPARC:
        return sparc_median_delay_s(gap_m) / math.log(2.0)
    return ignition_delay_s(gap_m, p[BDC], p[BDE])


@jit
def draw_delay_s(u: float, u_regime: float, gap_m: float, mean_s: float, p: np.ndarray) -> float:
    """The ignition delay of ``pulse.delay_law`` at ``u`` (``u_regime`` picks the mixture's
    regime), with ``mean_s`` the law's mean at the gap and debris (:func:`mean_delay_s`): the
    mixture draws its fast regime, of mean ``mixture_fast_delay_fraction`` times eq. (6)'s and
    shape ``mixture_fast_shape``, with probability :func:`mixture_fast_weight`, else its slow
    regime, the Weibull law of eq. (6)'s mean and shape ``weibull_shape``."""
    law = p[LAW]
    if law == LAW_MIXTURE:
        if u_regime < mixture_fast_weight(gap_m, p):
            return ignition_delay_draw_s(u, mean_s, True, p[MIX_SHAPE], p[MIX_SCALE])
        return ignition_delay_draw_s(u, mean_s, True, p[WSHAPE], p[WSCALE])
    return ignition_delay_draw_s(u, mean_s, law == LAW_WEIBULL, p[WSHAPE], p[WSCALE])


@jit
def classify_levels(delay_s: float, discharge_voltage_v: float, current_a: float, open_current_a: float,
                    short_voltage_v: float, arc_delay_s: float) -> int:
    """The gap state of one pulse from its levels: no current is **open**; a discharge below
    the short-circuit voltage is a **short**; one that ignites sooner than ``arc_delay_s`` is
    an **arc**; else a **normal** spark (the delay-and-voltage discrimination of pulse
    discriminators)."""
    if current_a < open_current_a:
        return OPEN
    if discharge_voltage_v < short_voltage_v:
        return SHORT
    if delay_s < arc_delay_s:
        return ARC
    return NORMAL


@jit
def mean_delay_s(gap_m: float, debris: float, p: np.ndarray) -> float:
    """The law's mean ignition delay (:func:`law_mean_s`: eq. (6), or SPARC's) shortened by
    debris, :math:`t_d / (1 + c / c_d)`; the mixture's slow regime has this mean."""
    return law_mean_s(gap_m, p) / (1.0 + debris / p[C_DELAY])


@jit
def flushing_time_s(gap_m: float, p: np.ndarray) -> float:
    """Flushing time constant :math:`\\tau_f (\\delta_{ref} / \\delta)^2` (slot Poiseuille flow)."""
    ratio = p[GAP_REF] / max(gap_m, GAP_FLOOR_M)
    return p[TFLUSH] * ratio * ratio


@jit
def bridge_probability(gap_m: float, debris: float, p: np.ndarray) -> float:
    """Probability of a debris-bridge short (0 without debris):
    :math:`1 - \\exp(-(c / c_b)(\\delta_{ref} / \\delta))`."""
    if p[DEBRIS_ON] < 0.5:
        return 0.0
    return -math.expm1(-(debris / p[C_BRIDGE]) * (p[GAP_REF] / gap_m))


@jit
def arc_probability(debris: float, p: np.ndarray) -> float:
    """Probability of an arc, :math:`1 - (1 - p_0) \\exp(-c / c_a)` (0 with arcs off)."""
    if p[ARCS_ON] < 0.5:
        return 0.0
    return 1.0 - (1.0 - p[P_CLEAN]) * math.exp(-debris / p[C_ARC])


@jit
def levels(kind: int, delay_s: float, p: np.ndarray) -> tuple[float, float, float]:
    """The simulated levels of a pulse: its time before discharge at the open-circuit
    voltage, its discharge voltage and current (an open pulse never discharges)."""
    if kind == OPEN:
        return p[TIMEOUT], p[VMAX], 0.0
    if kind == SHORT:
        return 0.0, p[VSHORT], p[IGAP]
    return delay_s, p[VARC], p[IGAP]


@jit
def _draw(c: np.ndarray, p: np.ndarray, slot: int) -> float:
    return uniform(p[SEED], c[C_DRAWN] * DRAWS_PER_PULSE + slot)


@jit
def start_pulse(t_s: float, gap_m: float, on_workpiece: float, c: np.ndarray, p: np.ndarray) -> None:
    """Draw the pulse that starts at ``t_s``: its kind, ignition delay and crater."""
    if p[DEBRIS_ON] > 0.5 and t_s > c[C_DEBRIS_T]:
        c[C_DEBRIS] *= math.exp(-(t_s - c[C_DEBRIS_T]) / flushing_time_s(gap_m, p))
    c[C_DEBRIS_T] = t_s
    debris = c[C_DEBRIS]
    kind, delay, mean_delay = NORMAL, 0.0, 0.0
    if on_workpiece > 0.5 or gap_m <= 0.0 or _draw(c, p, D_BRIDGE) < bridge_probability(gap_m, debris, p):
        kind = SHORT
    elif _draw(c, p, D_ARC) < arc_probability(debris, p):
        kind = ARC
    else:
        mean_delay = mean_delay_s(gap_m, debris, p)
        delay = draw_delay_s(_draw(c, p, D_DELAY), _draw(c, p, D_REGIME), gap_m, mean_delay, p)
        if delay > p[TIMEOUT]:
            kind, delay = OPEN, p[TIMEOUT]
    crater = 0.0
    if kind in (NORMAL, ARC):
        mean = p[CREM] * p[ALPHA] * p[VARC] * p[IGAP] * p[TON]  # eq. (5) per discharge
        sigma = p[CSIGMA]
        z = math.sqrt(-2.0 * math.log1p(-_draw(c, p, D_CRATER1))) * math.cos(2.0 * math.pi * _draw(c, p, D_CRATER2))
        crater = mean * math.exp(sigma * z - 0.5 * sigma * sigma)  # lognormal of that mean (Box-Muller normal)
        if kind == ARC:
            crater *= p[ARC_REM]
    c[C_DRAWN] += 1.0
    c[C_PSTART] = t_s
    c[C_PDELAY] = delay
    c[C_PMEAN] = mean_delay
    c[C_PKIND] = float(kind)
    c[C_PCRATER] = crater


@jit
def _overlap(a: float, b: float, t0: float, t1: float) -> float:
    return max(0.0, min(b, t1) - max(a, t0))


@jit
def run_window(t0: float, t1: float, gap_m: float, on_workpiece: float, c: np.ndarray, p: np.ndarray,
               log: np.ndarray) -> int:
    """Simulate the pulses of the window ``[t0, t1)`` at a fixed gap; returns how many
    pulses ended in it. Updates the memory ``c`` (window voltage, workpiece, debris,
    counters, the pulse in progress) and, while ``log`` has room, writes one row of
    :data:`LOG_FIELDS` per finished pulse into it (flat)."""
    finished = 0
    volt_s = 0.0
    short_s = 0.0
    while True:
        if c[C_PKIND] == PENDING:
            start_pulse(c[C_PSTART], gap_m, on_workpiece, c, p)
        ts = c[C_PSTART]
        kind = int(c[C_PKIND])
        delay, v_dis, i_dis = levels(kind, c[C_PDELAY], p)
        burn = p[TON] if i_dis > 0.0 else 0.0
        end = ts + delay + burn + p[TOFF]
        volt_s += p[VMAX] * _overlap(ts, ts + delay, t0, t1) + v_dis * _overlap(ts + delay, ts + delay + burn, t0, t1)
        if kind == SHORT:
            short_s += _overlap(ts, end, t0, t1)
        if end > t1:
            break
        state = classify_levels(delay, v_dis, i_dis, p[THR_OPEN], p[THR_SHORT], p[THR_ARC])
        c[C_NOPEN + state] += 1.0
        if state in (NORMAL, ARC):
            c[C_DELAY_SUM] += delay
        if kind == SHORT:
            c[C_SHORT_T] += end - ts
        crater = c[C_PCRATER]
        c[C_REMOVED] += crater
        c[C_W] -= crater / p[AREA]
        c[C_WEAR] += p[WEAR] * crater / p[AREA]
        if p[DEBRIS_ON] > 0.5 and crater > 0.0:
            c[C_DEBRIS] = min(1.0, c[C_DEBRIS] + crater / (p[AREA] * max(gap_m, GAP_FLOOR_M)))
        k = finished * N_LOG
        if k + N_LOG <= log.shape[0]:
            log[k + L_START] = ts
            log[k + L_DELAY] = delay
            log[k + L_STATE] = state
            log[k + L_CRATER] = crater
            log[k + L_END] = end
            log[k + L_GAP] = gap_m
            log[k + L_MEAN] = c[C_PMEAN]
        finished += 1
        c[C_PKIND] = PENDING
        c[C_PSTART] = end
        if end >= t1:
            break
    c[C_VWIN] = volt_s / (t1 - t0)
    c[C_SHORT_FRAC] = short_s / (t1 - t0)
    return finished


# --- the component's functions -----------------------------------------------------------------
@jit
def outputs(t, x, m, c, p, z):
    """The end stop (the surface less the worn length), the window's mean gap voltage (before
    the first window: eq. (7) at the gap) and the window's share of short circuit."""
    stop = c[C_W] - c[C_WEAR]
    if c[C_NEXT] > 0.0:
        return stop, c[C_VWIN], c[C_SHORT_FRAC]
    td = ignition_delay_s(z - stop, p[BDC], p[BDE])
    return stop, gap_voltage_v(td, p[VMAX], p[VARC], p[TON], p[TOFF]), 0.0


@jit
def window_bounds(t: float, window_s: float) -> tuple[float, float]:
    """Window ``k = round(t / window_s)`` as ``(k window_s, (k + 1) window_s)``: products, never
    sums, so that a replay from the window's index finds the very same bounds."""
    k = math.floor(t / window_s + 0.5)
    return k * window_s, (k + 1.0) * window_s


@jit
def sample(t, x, m, c, p, z, on_workpiece):
    """The pulse clock: simulate the window that starts at ``t`` at the gap of ``t``."""
    t0, t1 = window_bounds(t, p[WINDOW])
    run_window(t0, t1, z + c[C_WEAR] - c[C_W], on_workpiece, c, p, c[0:0])
    c[C_NEXT] = t1


@jit
def initialise(t, x, m, c, p, z, on_workpiece):
    """A clean gap and the surface at 0; the first pulse starts at ``t``; its window is simulated."""
    for k in range(c.shape[0]):
        c[k] = 0.0
    c[C_PKIND] = PENDING
    c[C_PSTART] = t
    c[C_DEBRIS_T] = t
    sample(t, x, m, c, p, z, on_workpiece)


@inline
def record(t, x, m, c, p, z, on_workpiece, row):
    """The process signals, and the memory that lets any window be replayed."""
    gap = z + c[C_WEAR] - c[C_W]
    row[S_W] = c[C_W]
    row[S_GAP] = 0.0 if on_workpiece > 0.5 else gap
    row[S_TD] = mean_delay_s(gap, c[C_DEBRIS], p) if gap > 0.0 and on_workpiece < 0.5 else 0.0
    row[S_VG] = c[C_VWIN]
    for k in range(C_DEBRIS, c.shape[0]):
        row[S_MEMORY + k - C_DEBRIS] = c[k]

