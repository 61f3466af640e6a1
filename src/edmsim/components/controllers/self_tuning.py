"""Self-tuning regulator: an indirect STR that identifies the local gain of the gap online
by recursive least squares and recomputes a pole-placement law at every sample (Åström &
Wittenmark, *Adaptive Control*, 2nd ed., 1995: ch. 2 for RLS with exponential forgetting,
ch. 3 for the indirect STR with pole placement and the Diophantine equation, ch. 11 for
conditional updating, covariance bounds, parameter projection and anti-windup).

Sampled every ``T_s`` with a zero-order hold. It measures the error in metres (``e = Kc (V_g
- V_ref)`` in the EDM loop, ``z - z_ref`` in the servo experiment) and the electrode position
``z`` (the axis's linear scale, as the compensated PID measures it).

**Identified model.** Near the working gap the error follows the gap, ``e = g (z - w) +
const``, with ``g`` the local loop gain (``Kc dV_g/d delta``, 1 when ``Kc`` is matched) and
the workpiece surface ``w`` receding at the removal rate. Over one period:

.. math:: \\Delta e_k = g\\, \\Delta z_k + c

with ``c = -g Δw`` the erosion's drift. ``theta = (g, c)`` is estimated by RLS with forgetting
factor ``lambda`` on regressors scaled by ``adaptation_band_m``:

.. math:: K = \\frac{P \\varphi}{\\lambda + \\varphi^T P \\varphi}, \\quad
          \\theta \\leftarrow \\theta + K (\\Delta e_k - \\varphi^T \\theta), \\quad
          P \\leftarrow (P - K \\varphi^T P) / \\lambda

It is updated only while ``|e|`` lies inside ``adaptation_band_m`` at both samples
(conditional updating: eq. (7) saturates at ``V_max`` for an open gap and at 0 V in a short
circuit, where the local model does not hold); ``trace(P)`` is held at most at its initial
value (no covariance wind-up while the loop is quiet), and ``g`` is projected to within
``estimate_range_factor`` of its prior either way. The prior is the matched loop gain at the
reference gap, ``g_0 = Kc dV_g/d delta`` (eqs. 6-7), and ``c_0 = 0``.

**Drive model.** The electrode's response to the command is the rigid linear drive's
(friction, dead band and backlash left out): ``dz/dt = -v``, ``tau_m dv/dt = K_v u - v``, with
``tau_m = J R / (R B + K_t K_e)`` and ``K_v = (p / 2 pi n) K_t / (R B + K_t K_e)``. Its
zero-order-hold equivalent, with ``p_m = exp(-T_s / tau_m)``, is
``(1 - q^-1)(1 - p_m q^-1) z = q^-1 (b_1 + b_2 q^-1) u``, ``b_1 = -K_v (T_s - tau_m (1 - p_m))``,
``b_2 = -K_v (tau_m (1 - p_m) - p_m T_s)``. The loop model is then

.. math:: A = (1 - q^{-1})(1 - p_m q^{-1}), \\qquad B = g\\,(b_1 + b_2 q^{-1})

**Pole placement.** With integral action (against the dry friction's offset),
``R = (1 - q^-1)(1 + r_1 q^-1)`` and ``S = s_0 + s_1 q^-1 + s_2 q^-2`` solve the Diophantine
equation

.. math:: A R + q^{-1} B S = A_c

where :math:`A_c` has the dominant pair of a continuous ``omega_n``, ``zeta`` and a double
observer pole at ``omega_o``, each mapped by ``z = exp(s T_s)``. The law ``R u = -S e`` is
run as ``u = I + w``: the integral ``I_k = I_{k-1} - K_i e_k`` with ``K_i = S(1) / R'(1)``
(``R' = 1 + r_1 q^-1``), and the rest ``R' w = -S' e`` with ``S - K_i R' = (1 - q^-1) S'``.
The command is limited to the amplifier's input range; the integral is conditional: it holds
while the error lies outside the adaptation band (the approach through an open gap, a short
circuit) and while the command is limited and integrating would push it further.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from edmsim.compiler.jit import inline, jit
from edmsim.components.base import Signal, slots
from edmsim.components.controllers.common import COMMAND_LIMIT, command_limit, controller_component
from edmsim.components.nonlinearities import saturation
from edmsim.components.process.equations import gap_voltage_slope_v_per_m
from edmsim.errors import ParameterError
from edmsim.parameters.block import SAMPLE_PERIOD, ControllerParams, controller_kind, number

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SystemParams

KIND = "self_tuning"
"""The controller's ``controller.kind``: its name in the registry and in parameter files."""
LABEL = "self-tuning regulator"
"""The controller's name in titles and tables."""


@dataclass(frozen=True, kw_only=True)
class SelfTuningParams(ControllerParams):
    """Indirect self-tuning regulator: RLS identification of the gap's local gain and pole
    placement (see the module docstring). Defaults: chosen for the ``lee2016`` EDM loop
    (``benchmarks/bench_adaptive_mrr.py`` says how)."""

    kind: str = controller_kind(KIND)
    sample_period_s: float = number(gt=0, default=1.0e-3, **SAMPLE_PERIOD)
    closed_loop_frequency_rad_s: float = number(
        gt=0, default=30.0, unit="rad/s", typical=(10.0, 2e3),
        meaning="Self-tuning regulator: natural frequency ω_n of the placed dominant closed-loop pole pair",
        source="chosen: around the lee2016 PID's EDM-loop bandwidth (35 ms settling), below the 1 kHz sampling",
    )
    closed_loop_damping: float = number(
        gt=0, default=1.0, unit="", typical=(0.4, 2.0),
        meaning="Self-tuning regulator: damping ratio ζ of the placed dominant pole pair",
        source="Åström & Wittenmark, Adaptive Control (1995), ch. 3: well-damped dominant poles, ζ about 0.7-1",
    )
    observer_frequency_rad_s: float = number(
        gt=0, default=1000.0, unit="rad/s", typical=(20.0, 1e4),
        meaning="Self-tuning regulator: frequency ω_o of the double real observer pole (faster than the dominant pair)",
        source="chosen: two to ten times the dominant frequency (Åström & Wittenmark 1995, ch. 3)",
    )
    forgetting_factor: float = number(
        gt=0, le=1, default=0.99, unit="", typical=(0.95, 0.999),
        meaning="Self-tuning regulator: RLS forgetting factor λ (memory of about 1 / (1 - λ) samples)",
        source="Åström & Wittenmark, Adaptive Control (1995), ch. 2: 0.95-0.999",
    )
    initial_covariance: float = number(
        gt=0, default=10.0, unit="", typical=(0.1, 1e4),
        meaning="Self-tuning regulator: initial RLS covariance P_0 (times the identity, on scaled regressors); also "
                "the bound of trace(P) / 4",
        source="chosen: a weak prior that RLS overrides in tens of samples",
    )
    adaptation_band_m: float = number(
        gt=0, default=5.0e-6, unit="m", typical=(1e-7, 1e-4),
        meaning="Self-tuning regulator: the estimate is updated only while |error| stays below this (eq. (7) saturates "
                "beyond: open gap, short circuit); also the scale of the error regressors",
        source="chosen: inside the short-circuit error K_c V_ref (8 µm in lee2016)",
    )
    estimate_range_factor: float = number(
        gt=1, default=10.0, unit="", typical=(2.0, 1e3),
        meaning="Self-tuning regulator: the estimated loop gain is projected to within this factor of its drive prior",
        source="chosen: a decade either side of the linear drive's gain",
    )

    def _check(self) -> None:
        product = self.closed_loop_frequency_rad_s * self.sample_period_s
        if product > 1.0:
            raise ParameterError(
                f"controller.closed_loop_frequency_rad_s = {self.closed_loop_frequency_rad_s!r} is not allowed with "
                f"controller.sample_period_s = {self.sample_period_s!r}: their product must be at most 1 (at least "
                f"six samples per closed-loop period), and it is {product:.3g}."
            )


Params = SelfTuningParams

N_THETA = 2
PARAMS = (
    "sample_period_s", "a_c1", "a_c2", "a_c3", "a_c4", "forgetting_factor", "initial_covariance", "error_scale_m",
    "drive_pole", "drive_b1_m_per_v", "drive_b2_m_per_v", "prior_gain", "estimate_range_factor", *COMMAND_LIMIT,
)
TSAMP, AC1, AC2, AC3, AC4, LAMBDA, P0, YS, POLE, BM1, BM2, G0, RANGE, SAT_ON, VLIM = slots(PARAMS, *PARAMS)
MEMORY = (
    "next_event_s", "output_v", "samples", "adapting", "error_1_m", "position_1_m", "integral_v", "rest_v",
    "gain", "drift", "covariance_00", "covariance_01", "covariance_10", "covariance_11",
    "r1", "integral_gain_v_per_m", "sigma0_v_per_m", "sigma1_v_per_m",
    *(f"scratch_{k}" for k in range(24)),
)
(
    C_NEXT, C_U, C_N, C_ADAPT, C_Y1, C_Z1, C_I, C_W, C_THETA, _, C_P, _, _, _, C_R1, C_KI, C_SIGMA0, C_SIGMA1,
) = slots(MEMORY, *MEMORY[:18])
C_SCRATCH = MEMORY.index("scratch_0")
SIGNALS = (
    Signal("str_gain", "estimated local loop gain g = d(error)/d(gap)"),
    Signal("str_drift_m", "estimated error drift c per period (the erosion's, times g)"),
    Signal("str_adapting", "1 while the last sample updated the estimate, else 0"),
)


def drive_time_constant_s(params: SystemParams) -> float:
    """Mechanical time constant of the rigid drive, ``tau_m = J R / (R B + K_t K_e)`` at the motor."""
    m, d = params.motor, params.drivetrain
    r = d.lead_m / (2.0 * math.pi)
    inertia = m.rotor_inertia_kg_m2 + (d.screw_inertia_kg_m2 + d.ram_mass_kg * r * r) / d.gear_ratio**2
    damping = m.viscous_friction_nm_s_per_rad + d.screw_viscous_friction_nm_s_per_rad / d.gear_ratio**2
    resistance = m.armature_resistance_ohm
    return inertia * resistance / (resistance * damping + m.torque_constant_nm_per_a * m.back_emf_constant_v_s_per_rad)


def feed_speed_m_s_per_v(params: SystemParams) -> float:
    """Steady electrode speed per volt of the rigid linear drive, ``(p / 2 pi n) K_t / (R B + K_t K_e)``."""
    m, d = params.motor, params.drivetrain
    damping = m.viscous_friction_nm_s_per_rad + d.screw_viscous_friction_nm_s_per_rad / d.gear_ratio**2
    kt = m.torque_constant_nm_per_a
    speed = kt / (m.armature_resistance_ohm * damping + kt * m.back_emf_constant_v_s_per_rad)
    return d.lead_m / (2.0 * math.pi * d.gear_ratio) * speed


def drive_model(params: SystemParams, period_s: float) -> tuple[float, float, float]:
    """``(p_m, b_1, b_2)``: the zero-order-hold equivalent of the rigid linear drive (module docstring)."""
    tau, kv = drive_time_constant_s(params), feed_speed_m_s_per_v(params)
    pole = math.exp(-period_s / tau)
    return pole, -kv * (period_s - tau * (1.0 - pole)), -kv * (tau * (1.0 - pole) - pole * period_s)


def prior_gain(params: SystemParams) -> float:
    """The prior loop gain ``g_0 = Kc dV_g/d delta`` at the reference gap (eqs. 6-7)."""
    pr = params.process
    slope = gap_voltage_slope_v_per_m(
        pr.reference_ignition_delay_s, pr.breakdown_coefficient, pr.breakdown_exponent, pr.open_circuit_voltage_v,
        pr.arc_voltage_v, pr.pulse_on_time_s, pr.pulse_off_time_s,
    )
    return pr.control_gain_m_per_v * slope


def desired_polynomial(frequency_rad_s: float, damping: float, observer_rad_s: float, period_s: float
                       ) -> tuple[float, float, float, float]:
    """``A_c = 1 + c_1 q^-1 + ... + c_4 q^-4``: the dominant pair of ``s^2 + 2 zeta omega s +
    omega^2`` and a double observer pole at ``-omega_o``, each mapped by ``z = exp(s T_s)``."""
    root = cmath.sqrt(complex(damping * damping - 1.0))
    dominant = [cmath.exp((-damping + sign * root) * frequency_rad_s * period_s) for sign in (1.0, -1.0)]
    observer = math.exp(-observer_rad_s * period_s)
    coefficients = np.real(np.poly([*dominant, observer, observer]))
    return float(coefficients[1]), float(coefficients[2]), float(coefficients[3]), float(coefficients[4])


def pack(params: SystemParams) -> dict[str, float]:
    """The slots; the prior's design must exist and give a stable ``R'`` (else a one-sentence error)."""
    c = params.controller
    assert isinstance(c, SelfTuningParams)
    ts = c.sample_period_s
    poles = desired_polynomial(c.closed_loop_frequency_rad_s, c.closed_loop_damping, c.observer_frequency_rad_s, ts)
    pole, b1, b2 = drive_model(params, ts)
    g0 = prior_gain(params)
    ok, r1, *_ = place_poles(-pole, g0 * b1, g0 * b2, *poles, np.zeros(20))
    if not (ok and abs(r1) < 1.0):
        raise ParameterError(
            f"controller.observer_frequency_rad_s = {c.observer_frequency_rad_s!r} is not allowed with "
            f"controller.closed_loop_frequency_rad_s = {c.closed_loop_frequency_rad_s!r} on this drive: the pole "
            f"placement on the prior model gives an unstable controller filter R' (r_1 = {r1:.3g}); place the "
            "observer pole faster or the dominant pair slower."
        )
    a_c1, a_c2, a_c3, a_c4 = poles
    return {
        "sample_period_s": ts,
        "a_c1": a_c1, "a_c2": a_c2, "a_c3": a_c3, "a_c4": a_c4,
        "forgetting_factor": c.forgetting_factor,
        "initial_covariance": c.initial_covariance,
        "error_scale_m": c.adaptation_band_m,
        "drive_pole": pole,
        "drive_b1_m_per_v": b1,
        "drive_b2_m_per_v": b2,
        "prior_gain": g0,
        "estimate_range_factor": c.estimate_range_factor,
        **command_limit(params),
    }


COMPONENT = controller_component(
    __name__, params=PARAMS, pack=pack, memory=MEMORY, inputs=("control_error_m", "electrode_position_m"),
    feedthrough=(), signals=SIGNALS,
)


# --- identification ----------------------------------------------------------------------------
@jit
def rls_update(theta, cov, phi, target, forgetting, work):
    """One step of recursive least squares with exponential forgetting (Åström &
    Wittenmark, ch. 2) on ``theta`` (n), its covariance ``cov`` (n*n, row-major, symmetric),
    the regressors ``phi`` (n) and the measured ``target``; ``work`` holds n scratch values.
    Returns the prediction error before the update."""
    n = theta.shape[0]
    denominator = forgetting
    predicted = 0.0
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += cov[i * n + j] * phi[j]
        work[i] = s  # P phi
        denominator += phi[i] * s
        predicted += phi[i] * theta[i]
    residual = target - predicted
    for i in range(n):
        theta[i] += work[i] / denominator * residual
    for i in range(n):
        for j in range(n):
            cov[i * n + j] = (cov[i * n + j] - work[i] * work[j] / denominator) / forgetting
    return residual


@jit
def bound_covariance(cov, n, largest_trace):
    """Scale ``cov`` down to ``trace <= largest_trace`` (no covariance wind-up)."""
    trace = 0.0
    for i in range(n):
        trace += cov[i * n + i]
    if trace > largest_trace:
        for k in range(n * n):
            cov[k] *= largest_trace / trace


@jit
def project(theta, p):
    """The gain ``g`` projected to within ``estimate_range_factor`` of its prior ``g_0``."""
    theta[0] = min(abs(p[G0]) * p[RANGE], max(abs(p[G0]) / p[RANGE], theta[0]))


@jit
def identify(c, p, dy, dz):
    """One RLS step of ``Δe = g Δz + c`` (scaled by the adaptation band), covariance bound and projection."""
    phi = c[C_SCRATCH + 20:C_SCRATCH + 22]
    phi[0], phi[1] = dz / p[YS], 1.0
    theta = c[C_THETA:C_THETA + N_THETA]
    cov = c[C_P:C_P + N_THETA * N_THETA]
    theta[1] /= p[YS]
    rls_update(theta, cov, phi, dy / p[YS], p[LAMBDA], c[C_SCRATCH:C_SCRATCH + N_THETA])
    theta[1] *= p[YS]
    bound_covariance(cov, N_THETA, N_THETA * p[P0])
    project(theta, p)


# --- pole placement ----------------------------------------------------------------------------
@jit
def solve_in_place(a, b, n):
    """Solve ``a x = b`` (``a`` n*n row-major) by Gaussian elimination with partial pivoting,
    overwriting ``b`` with ``x``; False if ``a`` is singular to rounding."""
    scale = 0.0
    for k in range(n * n):
        scale = max(scale, abs(a[k]))
    for col in range(n):
        pivot = col
        for row in range(col + 1, n):
            if abs(a[row * n + col]) > abs(a[pivot * n + col]):
                pivot = row
        if not abs(a[pivot * n + col]) > 1e-12 * scale:
            return False
        if pivot != col:
            for k in range(n):
                a[col * n + k], a[pivot * n + k] = a[pivot * n + k], a[col * n + k]
            b[col], b[pivot] = b[pivot], b[col]
        for row in range(col + 1, n):
            factor = a[row * n + col] / a[col * n + col]
            for k in range(col, n):
                a[row * n + k] -= factor * a[col * n + k]
            b[row] -= factor * b[col]
    for col in range(n - 1, -1, -1):
        s = b[col]
        for k in range(col + 1, n):
            s -= a[col * n + k] * b[k]
        b[col] = s / a[col * n + col]
    return True


@jit
def place_poles(a1, b1, b2, c1, c2, c3, c4, work):
    """``(r_1, s_0, s_1, s_2)`` of ``A R + q^-1 B S = A_c`` for ``A = (1 - q^-1)(1 + a_1 q^-1)``,
    ``B = b_1 + b_2 q^-1``, ``R = (1 - q^-1)(1 + r_1 q^-1)``, ``S = s_0 + s_1 q^-1 + s_2 q^-2``
    (``work``: 20 scratch values); ``ok`` False if A (1 - q^-1) and B share a root."""
    d1, d2, d3 = a1 - 2.0, 1.0 - 2.0 * a1, a1  # A (1 - q^-1) = 1 + d1 q^-1 + d2 q^-2 + d3 q^-3
    m = work[:16]
    rhs = work[16:20]
    for k in range(16):
        m[k] = 0.0
    # rows: the coefficients of q^-1 .. q^-4; columns: r1, s0, s1, s2
    m[0], m[1] = 1.0, b1
    m[4], m[5], m[6] = d1, b2, b1
    m[8], m[10], m[11] = d2, b2, b1
    m[12], m[15] = d3, b2
    rhs[0], rhs[1], rhs[2], rhs[3] = c1 - d1, c2 - d2, c3 - d3, c4
    ok = solve_in_place(m, rhs, 4)
    return ok, rhs[0], rhs[1], rhs[2], rhs[3]


@jit
def design(c, p):
    """Recompute the law from the current gain estimate (kept if the design is singular or its
    ``R'`` unstable): ``r_1``, the integral gain ``K_i = S(1) / R'(1)`` and ``S' = sigma_0 +
    sigma_1 q^-1`` with ``S - K_i R' = (1 - q^-1) S'``."""
    g = c[C_THETA]
    ok, r1, s0, s1, s2 = place_poles(-p[POLE], g * p[BM1], g * p[BM2], p[AC1], p[AC2], p[AC3], p[AC4],
                                     c[C_SCRATCH:C_SCRATCH + 20])
    if ok and abs(r1) < 1.0:
        ki = (s0 + s1 + s2) / (1.0 + r1)
        c[C_R1], c[C_KI], c[C_SIGMA0], c[C_SIGMA1] = r1, ki, s0 - ki, -s2


@jit
def limit(u, p):
    """The command limit (the amplifier's input range), when saturation is on."""
    return saturation(u, p[VLIM]) if p[SAT_ON] > 0.5 else u


# --- the component's functions -----------------------------------------------------------------
@jit
def outputs(t, x, m, c, p):
    """The held command (no feedthrough: it changes only at the samples)."""
    return (c[C_U],)


@jit
def update(c, p, y, z):
    """One control period with the error ``y`` and the electrode position ``z``: identify
    (inside the adaptation band), place the poles, and compute the held command."""
    inside = max(abs(y), abs(c[C_Y1])) < p[YS]
    c[C_ADAPT] = 0.0
    if c[C_N] >= 1.0 and inside:
        identify(c, p, y - c[C_Y1], z - c[C_Z1])
        design(c, p)
        c[C_ADAPT] = 1.0
    w = -c[C_R1] * c[C_W] - c[C_SIGMA0] * y - c[C_SIGMA1] * c[C_Y1]
    integral = c[C_I] - c[C_KI] * y
    u = limit(integral + w, p)
    if abs(y) < p[YS] and (u == integral + w or y * (integral + w) < 0.0):  # conditional integration
        c[C_I] = integral
    c[C_W] = w
    c[C_Y1] = y
    c[C_Z1] = z
    c[C_U] = u
    c[C_N] += 1.0


@jit
def sample(t, x, m, c, p, e, z):
    """One control period, held until the next."""
    update(c, p, e, z)
    c[C_NEXT] = t + p[TSAMP]


@jit
def reset(c, p, e, z):
    """The prior estimate and its law, the covariance ``P_0 I``, the history at ``(e, z)``."""
    for k in range(c.shape[0]):
        c[k] = 0.0
    c[C_Y1] = e
    c[C_Z1] = z
    c[C_THETA] = abs(p[G0])
    for i in range(N_THETA):
        c[C_P + i * N_THETA + i] = p[P0]
    design(c, p)


@jit
def initialise(t, x, m, c, p, e, z):
    """The prior, and the first sample at ``t``."""
    reset(c, p, e, z)
    sample(t, x, m, c, p, e, z)


@inline
def record(t, x, m, c, p, e, z, row):
    row[0] = c[C_THETA]
    row[1] = c[C_THETA + 1]
    row[2] = c[C_ADAPT]
