"""The generic hybrid integrator: adaptive Dormand-Prince 5(4), switched to Rodas4 in stiff
phases, with event location on each step's dense output, and the event semantics (locate,
transition, settle, sample) written once for every model.

Switching is handled honestly (MODEL.md, "Things already learned"): every jump of the
right-hand side is a change of *mode*; the mode is held fixed during a step, and a step
that crosses a guard is cut back to the located crossing, where the mode changes. So no
step straddles a discontinuity. Guards are checked inside every step, on its dense output,
so a switch is never stepped over however long the steps grow (``solver.max_step_s`` only
bounds the output buffers, not the accuracy). Time events (a sampled controller's period)
end a step exactly at their instant.

This file is a template: it is written against the interface of :mod:`.model`, and
:mod:`edmsim.engine.system` appends its source to each generated system module (the lines
between the ``model`` markers are dropped there), so that numba compiles one kernel per
combination of components, with every model function inlined, and caches it on disk.
It therefore uses absolute imports only.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from edmsim.compiler.jit import inline, jit
from edmsim.solver.metrics import (
    N_ACC, N_METRICS, metrics_finish, metrics_middle, metrics_pass1, metrics_pass2, metrics_start, step_metrics_kernel,
)
from edmsim.solver.status import (
    METHOD_AUTO, N_STATS, ST_EVENTS, ST_REJECTED, ST_RHS, ST_STEPS, ST_STIFF, STATUS_MAX_STEPS, STATUS_NOT_FINITE,
    STATUS_OK, STATUS_STEP_TOO_SMALL, STATUS_TOO_MANY_EVENTS,
)

# <model>
from edmsim.solver.model import (
    GUARD_KINK, N_GUARDS, N_MEMORY, N_MODES, N_QUADRATURES, N_SIGNALS, N_STATES, QUADRATURE, SIGNAL_STATE,
    STATE_SIGNAL, guards, initialise, next_event_s, record, rhs, rhs_guards, sample, state_signal, transition,
)
# </model>

# Dormand-Prince 5(4) tableau
A21 = 1.0 / 5.0
A31, A32 = 3.0 / 40.0, 9.0 / 40.0
A41, A42, A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
A51, A52, A53, A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
A61, A62, A63, A64, A65 = 9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0
B1, B3, B4, B5, B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
E1, E3, E4, E5, E6, E7 = (
    71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0,
)
C2, C3, C4, C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
# its continuous extension of order 4 (Shampine 1986; Hairer, Norsett & Wanner, Solving ODEs I, sec. II.6,
# as in dopri5.f): the quartic term q4 = h (D1 k1 + D3 k3 + D4 k4 + D5 k5 + D6 k6 + D7 k7)
D1, D3, D4 = -12715105075.0 / 11282082432.0, 87487479700.0 / 32700410799.0, -10690763975.0 / 1880347072.0
D5, D6, D7 = 701980252875.0 / 199316789632.0, -1453857185.0 / 822651844.0, 69997945.0 / 29380423.0

# Rodas4 (Hairer & Wanner 1996, Solving ODEs II, sec. IV.7; coefficients of ROCOE, METH = 1,
# in Hairer's rodas.f): L-stable, stiffly accurate, order 4 with an embedded order 3 and a
# continuous extension of order 3. Stage i solves (I / (h gamma) - J) k_i = f(t + c_i h,
# y + sum a_ij k_j) + sum c_ij k_j / h + h d_i df/dt.
R_GAMMA = 0.25
R_C2, R_C3, R_C4 = 0.386, 0.21, 0.63
R_D1, R_D2, R_D3, R_D4 = 0.25, -0.1043, 0.1035, -0.3620000000000023e-01
R_A21 = 0.1544000000000000e01
R_A31, R_A32 = 0.9466785280815826, 0.2557011698983284
R_A41, R_A42, R_A43 = 0.3314825187068521e01, 0.2896124015972201e01, 0.9986419139977817
R_A51, R_A52, R_A53, R_A54 = (
    0.1221224509226641e01, 0.6019134481288629e01, 0.1253708332932087e02, -0.6878860361058950,
)
R_C21 = -0.5668800000000000e01
R_C31, R_C32 = -0.2430093356833875e01, -0.2063599157091915
R_C41, R_C42, R_C43 = -0.1073529058151375, -0.9594562251023355e01, -0.2047028614809616e02
R_C51, R_C52, R_C53, R_C54 = (
    0.7496443313967647e01, -0.1024680431464352e02, -0.3399990352819905e02, 0.1170890893206160e02,
)
R_C61, R_C62, R_C63, R_C64, R_C65 = (
    0.8083246795921522e01, -0.7981132988064893e01, -0.3152159432874371e02, 0.1631930543123136e02,
    -0.6058818238834054e01,
)
R_Q21, R_Q22, R_Q23, R_Q24, R_Q25 = (
    0.1012623508344586e02, -0.7487995877610167e01, -0.3480091861555747e02, -0.7992771707568823e01,
    0.1025137723295662e01,
)
R_Q31, R_Q32, R_Q33, R_Q34, R_Q35 = (
    -0.6762803392801253, 0.6087714651680015e01, 0.1643084320892478e02, 0.2476722511418386e02, -0.6594389125716872e01,
)

MAX_EVENTS = 200_000
MAX_SETTLE = 8  # transitions at one instant before the modes are called inconsistent
MAX_REFINE = 12  # true steps that refine one event instant
JAC_DELTA = 1.5e-8  # relative forward-difference increment of the Jacobian, about sqrt(machine epsilon)
# stiffness detection (Hairer, Norsett & Wanner 1993, Solving ODEs I, sec. IV.2, as in dopri5.f): h |lambda|
# estimated from the last two stages of an accepted Dormand-Prince step, near its stability limit (3.3)
# STIFF_STEPS times (CALM_STEPS steps below it start the count again)
STIFF_H_LAMBDA, STIFF_STEPS, CALM_STEPS, STIFF_GRACE = 3.25, 15, 6, 5
# the step-size factor 0.9 err^(-1/(q+1)) is clamped to [FACTOR_MIN, FACTOR_MAX_*]; beyond these mean squares of
# the error a clamp decides it (with a margin far above pow's rounding), so pow is not called there
FACTOR_MIN, FACTOR_MAX_RODAS, FACTOR_MAX_DP = 0.2, 6.0, 5.0
SQ_RODAS_AT_MAX = 2.2e-7  # Rodas4 (q = 3): 0.9 sq^(-1/8) reaches 6 at sq = 2.6e-7
SQ_RODAS_AT_MIN = 2e5  # 0.9 sq^(-1/8) falls to 0.2 at sq = 1.7e5
SQ_DP_AT_MAX = 3e-8  # Dormand-Prince (q = 4): 0.9 sq^(-1/10) reaches 5 at sq = 3.6e-8
SQ_DP_AT_MIN = 4e6  # 0.9 sq^(-1/10) falls to 0.2 at sq = 3.4e6

# rows of the integrator's scratch ``work`` (N_WORK, N_STATES)
H_ROW = 12  # slot 0 carries the step size between calls
# the step's dense output, y(s) = y0 + s (y1 - y0 + (s - 1) (q2 + s (q3 + (s - 1) q4))), s in [0, 1]
Q2_ROW, Q3_ROW, Q4_ROW = 13, 14, 15
FT_ROW, FX_ROW, K_ROW = 16, 17, 18  # df/dt, an evaluation of f, and the six Rodas4 stages
CTRL_ROW = 24  # slot 0 of rows CTRL_ROW + C_*: the method switch's state, kept between calls (all 0 at a start)
C_STIFF, C_COUNT, C_CALM, C_H_SWITCH, C_STEPS, C_WAIT = 0, 1, 2, 3, 4, 5
J_ROW = 30  # the Jacobian (N_STATES rows), its LU factors (N_STATES rows) and their pivots (one row)
LU_ROW = J_ROW + N_STATES
PIV_ROW = LU_ROW + N_STATES
N_WORK = PIV_ROW + 1
"""Rows of the integrator's scratch ``work`` (N_WORK, N_STATES): the stages, the dense output, the
method switch's state, and the Rodas4 Jacobian with its LU factors and pivots."""
N_GUARD_ROWS = 5
"""Rows of the guard scratch ``g``: end of step, scratch, start of step, and two interior nodes."""


@jit
def settle_modes(t, x, mode, mem, p, g, skip):
    """Apply every transition whose guard is already violated (other than ``skip``);
    False if the modes still disagree with the state after ``MAX_SETTLE`` transitions."""
    for _ in range(MAX_SETTLE):
        guards(t, x, mode, mem, p, g)
        changed = False
        for k in range(N_GUARDS):
            if k != skip and g[k] < 0.0:
                transition(k, t, x, mode, mem, p)
                changed = True
                break
        if not changed:
            return True
    return False


@jit
def start(x, mode, mem, p, g):
    """Modes and memory at t = 0 from the state ``x``, settled; False if inconsistent."""
    initialise(0.0, x, mode, mem, p)
    return settle_modes(0.0, x, mode, mem, p, g, -1)


@jit
def fresh_solver(work, h):
    """A run's first step size ``h`` in ``work``, and the method switch at its start (Dormand-Prince)."""
    work[H_ROW, 0] = h
    for r in range(CTRL_ROW, J_ROW):
        work[r, 0] = 0.0


@inline
def _dp_step(t, y, f0, h, mode, mem, p, k2, k3, k4, k5, k6, f1, tmp, y1, err, g1):
    """One Dormand-Prince 5(4) step from ``(t, y)`` with ``f0 = f(t, y)``; FSAL ``f1 = f(t+h, y1)``
    and the guards ``g1`` there (on one evaluation of the wires); ``tmp`` is left at the sixth
    stage's point (for the stiffness estimate). Inlined into its one caller, :func:`_trial`: a call
    passes each of its 15 arrays as seven arguments, every step."""
    ns = N_STATES
    for j in range(ns):
        tmp[j] = y[j] + h * A21 * f0[j]
    rhs(t + C2 * h, tmp, mode, mem, p, k2)
    for j in range(ns):
        tmp[j] = y[j] + h * (A31 * f0[j] + A32 * k2[j])
    rhs(t + C3 * h, tmp, mode, mem, p, k3)
    for j in range(ns):
        tmp[j] = y[j] + h * (A41 * f0[j] + A42 * k2[j] + A43 * k3[j])
    rhs(t + C4 * h, tmp, mode, mem, p, k4)
    for j in range(ns):
        tmp[j] = y[j] + h * (A51 * f0[j] + A52 * k2[j] + A53 * k3[j] + A54 * k4[j])
    rhs(t + C5 * h, tmp, mode, mem, p, k5)
    for j in range(ns):
        tmp[j] = y[j] + h * (A61 * f0[j] + A62 * k2[j] + A63 * k3[j] + A64 * k4[j] + A65 * k5[j])
    rhs(t + h, tmp, mode, mem, p, k6)
    for j in range(ns):
        y1[j] = y[j] + h * (B1 * f0[j] + B3 * k3[j] + B4 * k4[j] + B5 * k5[j] + B6 * k6[j])
    rhs_guards(t + h, y1, mode, mem, p, f1, g1)
    for j in range(ns):
        err[j] = h * (E1 * f0[j] + E3 * k3[j] + E4 * k4[j] + E5 * k5[j] + E6 * k6[j] + E7 * f1[j])


@jit
def _lu_factor(a):
    """LU factors of the square ``a`` in place, partial pivoting (row swaps in ``a[n]``, the
    pivot row below the matrix); False if a pivot is zero or not finite."""
    n = a.shape[1]
    for c in range(n):
        r = c
        big = abs(a[c, c])
        for i in range(c + 1, n):
            if abs(a[i, c]) > big:
                big = abs(a[i, c])
                r = i
        a[n, c] = r
        if not (big > 0.0 and math.isfinite(big)):
            return False
        if r != c:
            for j in range(n):
                a[r, j], a[c, j] = a[c, j], a[r, j]
        inv = 1.0 / a[c, c]
        for i in range(c + 1, n):
            m = a[i, c] * inv
            a[i, c] = m
            if m != 0.0:
                for j in range(c + 1, n):
                    a[i, j] -= m * a[c, j]
    return True


@jit
def _lu_solve(a, b):
    """Solve with the factors of :func:`_lu_factor`: ``b`` becomes the solution."""
    n = a.shape[1]
    for c in range(n):
        r = int(a[n, c])
        if r != c:
            b[r], b[c] = b[c], b[r]
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= a[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= a[i, j] * b[j]
        b[i] = s / a[i, i]


@jit
def _jacobian(t, y, f0, mode, mem, p, atol, rtol, jac, ft, ys, fx):
    """Forward-difference Jacobian ``jac = df/dy`` and ``ft = df/dt`` at ``(t, y)`` in the
    current modes (increments sqrt(eps) relative to the state or its tolerance scale); the
    columns of quadratures, which no derivative reads, are zero without an evaluation."""
    ns = N_STATES
    for j in range(ns):
        ys[j] = y[j]
    for j in range(ns):
        if QUADRATURE[j] == 1:
            for i in range(ns):
                jac[i, j] = 0.0
            continue
        ys[j] = y[j] + JAC_DELTA * max(abs(y[j]), atol[j] / rtol)
        d = ys[j] - y[j]
        rhs(t, ys, mode, mem, p, fx)
        for i in range(ns):
            jac[i, j] = (fx[i] - f0[i]) / d
        ys[j] = y[j]
    dt = (t + JAC_DELTA * max(abs(t), 1.0)) - t
    rhs(t + dt, y, mode, mem, p, fx)
    for i in range(ns):
        ft[i] = (fx[i] - f0[i]) / dt


@jit
def _rodas_step(t, y, f0, h, mode, mem, p, jac, lu, ft, k, ys, fx, y1, f1, err, q2, q3, q4):
    """One Rodas4 step from ``(t, y)`` with the Jacobian ``jac`` and ``ft`` there: ``y1``,
    ``f1 = f(t+h, y1)``, the dense output and an error estimate that bounds both (the last
    stage, and the dense output's defect); False if ``I / (h gamma) - J`` is singular."""
    ns = N_STATES
    fac = 1.0 / (h * R_GAMMA)
    for i in range(ns):
        for j in range(ns):
            lu[i, j] = -jac[i, j]
        lu[i, i] += fac
    if not _lu_factor(lu):
        return False
    for i in range(ns):
        k[0, i] = f0[i] + h * R_D1 * ft[i]
    _lu_solve(lu, k[0])
    for i in range(ns):
        ys[i] = y[i] + R_A21 * k[0, i]
    rhs(t + R_C2 * h, ys, mode, mem, p, fx)
    for i in range(ns):
        k[1, i] = fx[i] + h * R_D2 * ft[i] + R_C21 * k[0, i] / h
    _lu_solve(lu, k[1])
    for i in range(ns):
        ys[i] = y[i] + R_A31 * k[0, i] + R_A32 * k[1, i]
    rhs(t + R_C3 * h, ys, mode, mem, p, fx)
    for i in range(ns):
        k[2, i] = fx[i] + h * R_D3 * ft[i] + (R_C31 * k[0, i] + R_C32 * k[1, i]) / h
    _lu_solve(lu, k[2])
    for i in range(ns):
        ys[i] = y[i] + R_A41 * k[0, i] + R_A42 * k[1, i] + R_A43 * k[2, i]
    rhs(t + R_C4 * h, ys, mode, mem, p, fx)
    for i in range(ns):
        k[3, i] = fx[i] + h * R_D4 * ft[i] + (R_C41 * k[0, i] + R_C42 * k[1, i] + R_C43 * k[2, i]) / h
    _lu_solve(lu, k[3])
    for i in range(ns):
        ys[i] = y[i] + R_A51 * k[0, i] + R_A52 * k[1, i] + R_A53 * k[2, i] + R_A54 * k[3, i]
    rhs(t + h, ys, mode, mem, p, fx)
    for i in range(ns):
        k[4, i] = fx[i] + (R_C51 * k[0, i] + R_C52 * k[1, i] + R_C53 * k[2, i] + R_C54 * k[3, i]) / h
    _lu_solve(lu, k[4])
    for i in range(ns):
        ys[i] += k[4, i]  # the embedded solution (order 3)
    rhs(t + h, ys, mode, mem, p, fx)
    for i in range(ns):
        k[5, i] = fx[i] + (R_C61 * k[0, i] + R_C62 * k[1, i] + R_C63 * k[2, i] + R_C64 * k[3, i]
                           + R_C65 * k[4, i]) / h
    _lu_solve(lu, k[5])
    for i in range(ns):
        y1[i] = ys[i] + k[5, i]
        q2[i] = -(R_Q21 * k[0, i] + R_Q22 * k[1, i] + R_Q23 * k[2, i] + R_Q24 * k[3, i] + R_Q25 * k[4, i])
        q3[i] = -(R_Q31 * k[0, i] + R_Q32 * k[1, i] + R_Q33 * k[2, i] + R_Q34 * k[3, i] + R_Q35 * k[4, i])
    # the dense output's own error (order reduction makes it far larger than the step's on stiff
    # components, and odd about mid-step): its defect y'(s) - f(y(s)) at s = 1/4 through
    # (I / (h gamma) - J)^-1, which is h gamma on the smooth components and -1/lambda on stiff ones
    _dense(y, y1, q2, q3, q4, 0.25, ys)
    rhs(t + 0.25 * h, ys, mode, mem, p, fx)
    for i in range(ns):
        k[0, i] = (y1[i] - y[i] - 0.5 * q2[i] - 0.3125 * q3[i]) / h - fx[i]
    _lu_solve(lu, k[0])
    for i in range(ns):
        err[i] = k[5, i] if abs(k[5, i]) >= abs(k[0, i]) else k[0, i]
    rhs(t + h, y1, mode, mem, p, f1)
    return True


@jit
def _trial(stiff, t, h, mode, mem, p, work, g1):
    """One step of size ``h`` from the state in ``work`` by the method in use (Rodas4 with
    the Jacobian in ``work`` if ``stiff``, else Dormand-Prince): the new state, its
    derivative, the error estimate and the dense output in their rows, the guards at its end
    in ``g1``; returns the number of right-hand-side evaluations, 0 if the step could not be
    taken (``g1`` untouched then)."""
    y, f0, y1, f1, err, q2, q3, q4 = (
        work[0], work[1], work[9], work[7], work[10], work[Q2_ROW], work[Q3_ROW], work[Q4_ROW]
    )
    if stiff:
        for j in range(N_STATES):
            q4[j] = 0.0  # Rodas4's continuous extension is cubic
        ok = _rodas_step(t, y, f0, h, mode, mem, p, work[J_ROW:LU_ROW], work[LU_ROW:N_WORK], work[FT_ROW],
                         work[K_ROW:CTRL_ROW], work[8], work[FX_ROW], y1, f1, err, q2, q3, q4)
        if not ok:
            return 0
        guards(t + h, y1, mode, mem, p, g1)
        return 7
    _dp_step(t, y, f0, h, mode, mem, p, work[2], work[3], work[4], work[5], work[6], f1, work[8], y1, err, g1)
    k3, k4, k5, k6 = work[3], work[4], work[5], work[6]
    for j in range(N_STATES):  # the order-4 continuous extension through both ends
        dy = y1[j] - y[j]
        q2[j] = dy - h * f0[j]
        q3[j] = h * (f0[j] + f1[j]) - 2.0 * dy
        q4[j] = h * (D1 * f0[j] + D3 * k3[j] + D4 * k4[j] + D5 * k5[j] + D6 * k6[j] + D7 * f1[j])
    return 6


@inline
def _dense_value(y0, y1, q2, q3, q4, s):
    """One state of the step's dense output at fraction ``s`` in [0, 1] (quartic for
    Dormand-Prince, cubic for Rodas4, whose ``q4`` is zero), from its coefficients."""
    return y0 + s * (y1 - y0 + (s - 1.0) * (q2 + s * (q3 + (s - 1.0) * q4)))


@inline
def _dense(y0, y1, q2, q3, q4, s, out):
    """The step's dense output at fraction ``s`` in [0, 1]: every state into ``out``."""
    for j in range(N_STATES):
        out[j] = _dense_value(y0[j], y1[j], q2[j], q3[j], q4[j], s)


@inline
def _fraction(tk, t, h):
    """The fraction of the step of ``h`` from ``t`` at which ``tk`` lies, in [0, 1] (1 for a step of no length)."""
    return min(max((tk - t) / h if h > 0.0 else 1.0, 0.0), 1.0)


@inline
def _state_rows(k, t, h, work, p, k_first, dt_out, first, stop, row, col0):
    """Signal ``k``, one of ``STATE_SIGNAL``, at the output times ``(k_first + r) dt_out``, ``r``
    from ``first`` to ``stop - 1``, inside the step of ``h`` from ``t`` into ``row[col0 + r]``:
    :func:`emit`'s value, from the dense output of its one state alone (its coefficients in
    locals, which the stores to ``row`` cannot change).

    The times are written first and read back: computed inline, ``(k_first + r) dt_out - t``
    would be contracted into one fused multiply-add, and the fraction would round otherwise
    than where the time is also recorded (:func:`advance`'s rows of every signal)."""
    for r in range(first, stop):
        row[col0 + r] = (k_first + r) * dt_out
    j = SIGNAL_STATE[k]
    if j < 0:  # time_s
        for r in range(first, stop):
            row[col0 + r] = state_signal(k, row[col0 + r], p)
        return
    y0, y1, q2, q3, q4 = work[0, j], work[9, j], work[Q2_ROW, j], work[Q3_ROW, j], work[Q4_ROW, j]
    for r in range(first, stop):
        s = _fraction(row[col0 + r], t, h)
        row[col0 + r] = state_signal(k, _dense_value(y0, y1, q2, q3, q4, s), p)


@jit
def _locate(k, t, h, lo, hi, work, mode, mem, p, g):
    """Fraction of the step in ``(lo, hi]`` where guard ``k`` goes below zero on the dense
    output, given that it is >= 0 at ``lo`` and < 0 at ``hi`` (bisection, right end)."""
    y, y1, q2, q3, q4, yi = work[0], work[9], work[Q2_ROW], work[Q3_ROW], work[Q4_ROW], work[8]
    for _ in range(60):
        if (hi - lo) * h < 1e-15:
            break
        mid = 0.5 * (lo + hi)
        _dense(y, y1, q2, q3, q4, mid, yi)
        guards(t + mid * h, yi, mode, mem, p, g)
        if g[k] < 0.0:
            hi = mid
        else:
            lo = mid
    return hi


@jit
def _dip(k, t, h, v0, v1, v2, v3, work, mode, mem, p, g):
    """Where guard ``k``, >= 0 at the four nodes s = 0, 1/3, 2/3, 1, dips below zero between
    them: the interior minima of the cubic through the nodes (for a guard linear in the state,
    exact on Rodas4's cubic dense output, and off by the quartic term on Dormand-Prince's),
    checked on the dense output; 2.0 if nowhere."""
    d1, d2, d3 = v1 - v0, v2 - 2.0 * v1 + v0, v3 - 3.0 * v2 + 3.0 * v1 - v0
    # the cubic in u = 3 s: v0 + d1 u + d2 u (u - 1) / 2 + d3 u (u - 1) (u - 2) / 6; its slope's roots
    a, b, c = 0.5 * d3, d2 - d3, d1 - 0.5 * d2 + d3 / 3.0
    r1, r2 = -1.0, -1.0
    if abs(a) > 1e-12 * (abs(b) + abs(c)):
        disc = b * b - 4.0 * a * c
        if disc < 0.0:
            return 2.0
        q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
        r1 = q / a
        r2 = c / q if q != 0.0 else -1.0
    elif b != 0.0:
        r1 = -c / b
    best = 2.0
    y, y1, q2, q3, q4, yi = work[0], work[9], work[Q2_ROW], work[Q3_ROW], work[Q4_ROW], work[8]
    for u in (r1, r2):
        if not 0.0 < u < 3.0:
            continue
        if v0 + d1 * u + d2 * u * (u - 1.0) / 2.0 + d3 * u * (u - 1.0) * (u - 2.0) / 6.0 >= 0.0:
            continue
        s = u / 3.0
        _dense(y, y1, q2, q3, q4, s, yi)
        guards(t + s * h, yi, mode, mem, p, g)
        if g[k] < 0.0:
            best = min(best, _locate(k, t, h, math.floor(u) / 3.0, s, work, mode, mem, p, g))
    return best


LEBESGUE_4 = 1.7  # bounds the Lebesgue constant of cubic interpolation at 4 equispaced nodes (1.631)


@jit
def _may_dip(v0, v1, v2, v3):
    """False if the cubic through four non-negative node values cannot go below zero: it
    stays within ``LEBESGUE_4`` half-ranges of their mid-range (a cheap test before :func:`_dip`)."""
    lo, hi = min(min(v0, v1), min(v2, v3)), max(max(v0, v1), max(v2, v3))
    return 0.5 * (hi + lo) <= LEBESGUE_4 * 0.5 * (hi - lo)


@jit
def _scan(t, h, work, mode, mem, p, g):
    """The earliest guard crossing inside an accepted step, from the guards at its start
    (``g[2]``), end (``g[0]``) and two interior nodes of its dense output: ``(guard,
    fraction)``, or ``(-1, 2.0)``. A crossing that starts and ends between two nodes is found
    at the interior minimum of the cubic through them."""
    y, y1, q2, q3, q4, yi = work[0], work[9], work[Q2_ROW], work[Q3_ROW], work[Q4_ROW], work[8]
    g_end, g_tmp, g0, ga, gb = g[0], g[1], g[2], g[3], g[4]
    _dense(y, y1, q2, q3, q4, 1.0 / 3.0, yi)
    guards(t + h / 3.0, yi, mode, mem, p, ga)
    _dense(y, y1, q2, q3, q4, 2.0 / 3.0, yi)
    guards(t + 2.0 * h / 3.0, yi, mode, mem, p, gb)
    k_ev, s_ev = -1, 2.0
    for k in range(N_GUARDS):
        if g0[k] < 0.0:  # below at the start (just transitioned): an end-of-step check, at the start
            s = 0.0 if g_end[k] < 0.0 else 2.0
        elif ga[k] < 0.0:
            s = _locate(k, t, h, 0.0, 1.0 / 3.0, work, mode, mem, p, g_tmp)
        elif gb[k] < 0.0:
            s = _locate(k, t, h, 1.0 / 3.0, 2.0 / 3.0, work, mode, mem, p, g_tmp)
        elif g_end[k] < 0.0:
            s = _locate(k, t, h, 2.0 / 3.0, 1.0, work, mode, mem, p, g_tmp)
        elif _may_dip(g0[k], ga[k], gb[k], g_end[k]):
            s = _dip(k, t, h, g0[k], ga[k], gb[k], g_end[k], work, mode, mem, p, g_tmp)
        else:
            s = 2.0
        if s < s_ev:
            s_ev = s
            k_ev = k
    return k_ev, s_ev


@jit
def _trial_guards(stiff, t, h, mode, mem, p, work, g1, stats):
    """:func:`_trial`, counted in ``stats``, and the guards at the step's end in ``g1`` (at the
    state in ``work[9]`` as it stands if the step could not be taken)."""
    n_rhs = _trial(stiff, t, h, mode, mem, p, work, g1)
    if n_rhs == 0:
        guards(t + h, work[9], mode, mem, p, g1)
    stats[ST_RHS] += n_rhs


@jit
def _refine(k, stiff, t, h, eta, mode, mem, p, work, g, stats):
    """The instant where guard ``k`` crosses zero, refined on true steps (the dense output
    located it at ``t + eta``): regula falsi (Illinois) on the guard at the end of a true
    step from ``t``, bracketed by its start (>= 0) and the first step (``h``) if that ended
    below zero; for a kink (``GUARD_KINK``) the first true step that ends below zero. A true
    step that ends with the guard exactly zero ends the search there (before, the search then
    fell back to the far end of its bracket: up to a whole step late). Leaves the step to the
    returned length in ``work``; a crossing of the dense output that no true step confirms
    stays where the dense output put it."""
    g_end = g[1]
    lo, g_lo = 0.0, g[2][k]
    hi, g_hi = h, g[0][k]
    _trial_guards(stiff, t, eta, mode, mem, p, work, g_end, stats)
    kink = GUARD_KINK[k] == 1
    if g_end[k] < 0.0:
        if kink:
            return eta
        hi, g_hi = eta, g_end[k]
    else:
        lo, g_lo = eta, g_end[k]
    if g_hi >= 0.0:
        return eta
    last, side = eta, 0
    for _ in range(MAX_REFINE):
        if hi - lo <= 1e-13 * max(1.0, t) or g_lo == 0.0:
            break
        eta = hi - g_hi * (hi - lo) / (g_hi - g_lo)
        if not lo < eta < hi:
            eta = 0.5 * (lo + hi)
        _trial_guards(stiff, t, eta, mode, mem, p, work, g_end, stats)
        last = eta
        if g_end[k] < 0.0:
            if kink:
                return eta
            hi, g_hi = eta, g_end[k]
            if side < 0:
                g_lo *= 0.5
            side = -1
        else:
            lo, g_lo = eta, g_end[k]
            if side > 0:
                g_hi *= 0.5
            side = 1
    best = lo if g_lo == 0.0 and lo > 0.0 else hi  # a true step that ends exactly on the surface is the instant
    if last != best:
        stats[ST_RHS] += _trial(stiff, t, best, mode, mem, p, work, g_end)
    return best


@jit
def output_rows(duration_s, interval_s):
    """Rows of output for a run: one every ``interval_s`` from 0 to ``duration_s``."""
    return math.floor(duration_s / interval_s + 1e-9) + 1


@jit
def integrate(p, x0, t_end, dt_out, rtol, atol, max_step, max_steps, method, out, sel, sig, stats, work, mode, mem,
              g):
    """Integrate the system from ``x0`` at t = 0 to ``t_end``; returns the status code.

    The caller provides every buffer (so that this loop needs no reference counting):
    ``out`` (len(sel), at least n_out = :func:`output_rows` columns, uninitialised; a row per
    signal, so that each signal is contiguous) receives the signals ``sel`` (their columns in ``record``'s row) every
    ``dt_out`` in its columns (the dense output of steps that never cross a switch; NaN from
    where a failed run stopped), ``sig`` (1, N_SIGNALS) scratch for one recorded row,
    ``stats`` (N_STATS) zeros, ``work`` (N_WORK,
    N_STATES) scratch whose row 0 holds the final state, ``mode`` (N_MODES) zeros, ``mem``
    (N_MEMORY) zeros and ``g`` (N_GUARD_ROWS, N_GUARDS) scratch. ``method`` is
    ``METHOD_DOPRI5`` or ``METHOD_AUTO`` (:mod:`edmsim.solver.status`).
    """
    for j in range(N_STATES):
        work[0, j] = x0[j]
    n_out = output_rows(t_end, dt_out)
    if not start(work[0], mode, mem, p, g[1]):
        _fill_nan(out, 0, n_out)
        return STATUS_TOO_MANY_EVENTS
    emit(0.0, work[0], mode, mem, p, sig, sel, out, 0)
    fresh_solver(work, min(max_step, 1e-7, t_end))
    return advance(p, 0.0, t_end, dt_out, 1, rtol, atol, max_step, max_steps, method, out, 1, n_out - 1, sel, sig,
                   stats, work, mode, mem, g, -1, True)[0]


@inline
def needs_record(sel):
    """False if every signal of ``sel`` is one of ``STATE_SIGNAL`` (read from one state alone),
    so that a row interpolates only their states and skips :func:`record`."""
    for c in range(sel.shape[0]):  # noqa: SIM110 - a loop that numba compiles, not a generator
        if STATE_SIGNAL[sel[c]] == 0:
            return True
    return False


@inline
def emit(t, x, mode, mem, p, sig, sel, out, col):
    """The signals ``sel`` at ``t`` into column ``col`` of ``out`` (a row per signal)."""
    _emit(t, x, mode, mem, p, sig, sel, needs_record(sel), out, col)


@inline
def _emit(t, x, mode, mem, p, sig, sel, whole, out, col):
    """:func:`emit` given ``whole = needs_record(sel)``: :func:`record` into the scratch row
    ``sig`` (1, N_SIGNALS), then the selected columns; else each signal from the value of
    its one state (:func:`state_signal`)."""
    if whole:
        record(t, x, mode, mem, p, sig, 0)
        for c in range(sel.shape[0]):
            out[c, col] = sig[0, sel[c]]
    else:
        for c in range(sel.shape[0]):
            j = SIGNAL_STATE[sel[c]]
            out[c, col] = state_signal(sel[c], t if j < 0 else x[j], p)


@jit
def advance(p, t0, t_end, dt_out, k_first, rtol, atol, max_step, max_steps, method, out, col0, n_cols, sel, sig, stats,
            work, mode, mem, g, row_budget, fresh):
    """Continue from the state in ``work[0]`` at ``t0``, with the modes and memory as they
    are, to ``t_end``; returns ``(status, rows written, time reached)`` and leaves the state
    in ``work[0]``.

    Column ``col0 + j`` of ``out`` (a row per signal, as in :func:`integrate`; ``j <
    n_cols``) receives the signals ``sel`` at ``(k_first + j) dt_out``, for the output times
    in ``(t0, t_end]``; ``work`` carries the step size and the method switch from one
    call to the next (a stepping controller calls this once per control period). With
    ``row_budget >= 0`` it returns after the step in which that many rows are written,
    without shortening that step (``n_cols`` must leave room for the rows of one more step,
    ``max_step / dt_out + 2``), so that a run in pieces takes exactly the steps of a run in one call;
    ``fresh = False`` on the next call then reuses the derivative in ``work[1]`` (first same
    as last) instead of evaluating it again.

    Every step is checked for guard crossings on its dense output (:func:`_scan`), so that a
    switch inside a step is found however long the step; the crossing instant is then
    refined on true steps (:func:`_refine`). With ``METHOD_AUTO`` a phase that holds
    Dormand-Prince at its stability limit goes on with Rodas4, until a mode changes or
    Rodas4's steps are no longer long enough to pay for its Jacobian."""
    ns = N_STATES
    n_out = n_cols
    y, f0, tmp, y1, f1, err, yi = work[0], work[1], work[8], work[9], work[7], work[10], work[11]
    q2, q3, q4 = work[Q2_ROW], work[Q3_ROW], work[Q4_ROW]
    g_end, g0 = g[0], g[2]
    t = t0
    j_out = 0
    if fresh:
        rhs(t, y, mode, mem, p, f0)
        stats[ST_RHS] += 1
    guards(t, y, mode, mem, p, g0)
    h = work[H_ROW, 0]
    stiff = work[CTRL_ROW + C_STIFF, 0] > 0.0
    have_jacobian = False
    cost_ratio = (ns - N_QUADRATURES + 8.0) / 6.0  # right-hand sides of a Rodas4 step (Jacobian included) per
    # Dormand-Prince step
    budget_spent = False
    whole = needs_record(sel)
    status = STATUS_OK
    while t < t_end * (1.0 - 1e-14):
        if stats[ST_STEPS] + stats[ST_REJECTED] >= max_steps:
            status = STATUS_MAX_STEPS
            break
        if stats[ST_EVENTS] >= MAX_EVENTS:
            status = STATUS_TOO_MANY_EVENTS
            break
        # stop exactly at the next time event (a sample instant) or the end
        t_stop = min(t_end, next_event_s(mem))
        h = min(h, max_step)
        h_prop = h
        hit = False
        if t + h >= t_stop * (1.0 - 1e-13):
            h = t_stop - t
            hit = True
        if h <= 1e-15 * max(1.0, t) and not hit:
            status = STATUS_STEP_TOO_SMALL
            break
        if stiff and not have_jacobian:
            _jacobian(t, y, f0, mode, mem, p, atol, rtol, work[J_ROW:LU_ROW], work[FT_ROW], tmp, work[FX_ROW])
            stats[ST_RHS] += ns - N_QUADRATURES + 1
            have_jacobian = True
        n_rhs = _trial(stiff, t, h, mode, mem, p, work, g_end)
        stats[ST_RHS] += n_rhs
        sq = 0.0  # mean square of the scaled error estimate (RMS norm squared)
        for j in range(ns):
            r = err[j] / (atol[j] + rtol * max(abs(y[j]), abs(y1[j])))
            sq += r * r
        sq /= ns
        if n_rhs == 0 or not math.isfinite(sq):
            stats[ST_REJECTED] += 1
            h *= 0.1
            continue
        # step-size controller h_new = h * 0.9 * err^(-1/(q+1)), err = sqrt(sq), q = 4 (Dormand-Prince), 3 (Rodas4)
        # (where a clamp decides the factor, with a margin far above pow's rounding, pow is not called)
        if stiff:
            factor = FACTOR_MAX_RODAS if sq <= SQ_RODAS_AT_MAX else (
                FACTOR_MIN if sq >= SQ_RODAS_AT_MIN else min(FACTOR_MAX_RODAS, max(FACTOR_MIN, 0.9 * sq**-0.125)))
        else:
            factor = FACTOR_MAX_DP if sq <= SQ_DP_AT_MAX else (
                FACTOR_MIN if sq >= SQ_DP_AT_MIN else min(FACTOR_MAX_DP, max(FACTOR_MIN, 0.9 * sq**-0.1)))
        if sq > 1.0:
            stats[ST_REJECTED] += 1
            h *= factor
            continue
        stats[ST_STEPS] += 1
        if stiff:
            stats[ST_STIFF] += 1
        elif method == METHOD_AUTO:  # h |lambda| from the last two stages of the step
            num, den = 0.0, 0.0
            for j in range(ns):
                num += (f1[j] - work[6, j]) ** 2
                den += (y1[j] - tmp[j]) ** 2
            if den > 0.0 and h * h * num > STIFF_H_LAMBDA**2 * den:
                work[CTRL_ROW + C_COUNT, 0] += 1.0
                work[CTRL_ROW + C_CALM, 0] = 0.0
            else:
                work[CTRL_ROW + C_CALM, 0] += 1.0
                if work[CTRL_ROW + C_CALM, 0] >= CALM_STEPS:
                    work[CTRL_ROW + C_COUNT, 0] = 0.0
        # events inside the step (the guards at its end are in g_end): the earliest guard crossing on the dense
        # output wins
        k_ev, s_ev = _scan(t, h, work, mode, mem, p, g) if N_GUARDS > 0 else (-1, 2.0)
        if k_ev >= 0:
            hit = False
            h_ev = s_ev * h
            if h_ev > 0.0:
                h_ev = _refine(k_ev, stiff, t, h, h_ev, mode, mem, p, work, g, stats)
            else:
                for j in range(ns):
                    y1[j] = y[j]
                    f1[j] = f0[j]
                    q2[j] = 0.0
                    q3[j] = 0.0
                    q4[j] = 0.0
            h_done = h_ev
        else:
            h_done = h
        t_new = t_stop if hit else t + h_done
        # outputs inside (t, t_new]: rows j_out to j_stop - 1
        j_stop = j_out
        while j_stop < n_out and (k_first + j_stop) * dt_out <= t_new * (1.0 + 1e-13):
            j_stop += 1
        if whole:
            for r in range(j_out, j_stop):
                tk = (k_first + r) * dt_out
                _dense(y, y1, q2, q3, q4, _fraction(tk, t, h_done), yi)
                _emit(tk, yi, mode, mem, p, sig, sel, True, out, col0 + r)
        else:
            for c in range(sel.shape[0]):
                _state_rows(sel[c], t, h_done, work, p, k_first, dt_out, j_out, j_stop, out[c], col0)
        j_out = j_stop
        for j in range(ns):
            y[j] = y1[j]
            f0[j] = f1[j]
            if not math.isfinite(y[j]):
                status = STATUS_NOT_FINITE
        if status != STATUS_OK:
            break
        t = t_new
        have_jacobian = False
        recompute = False
        if k_ev >= 0:
            stats[ST_EVENTS] += 1
            transition(k_ev, t, y, mode, mem, p)
            if not settle_modes(t, y, mode, mem, p, g[1], k_ev):
                status = STATUS_TOO_MANY_EVENTS
                break
            recompute = True
        if t >= next_event_s(mem) * (1.0 - 1e-13):
            sample(t, y, mode, mem, p)
            recompute = True
        if recompute:
            rhs(t, y, mode, mem, p, f0)
            stats[ST_RHS] += 1
            guards(t, y, mode, mem, p, g0)
        else:
            for k in range(N_GUARDS):
                g0[k] = g_end[k]
        if k_ev >= 0:
            h = max(h_done, 0.5 * h)
        else:
            h = h_prop if hit else h * factor
        # the method switch
        if method == METHOD_AUTO:
            ctrl = work[CTRL_ROW:J_ROW, 0]
            if stiff:
                ctrl[C_STEPS] += 1.0
                worse = ctrl[C_STEPS] > STIFF_GRACE and h < cost_ratio * ctrl[C_H_SWITCH]
                if k_ev >= 0 or worse:
                    stiff = False
                    h = min(h, ctrl[C_H_SWITCH])
                    ctrl[C_COUNT] = 0.0
                    ctrl[C_CALM] = 0.0
                    if worse:  # a failed episode: wait twice as long before the next
                        ctrl[C_WAIT] = 2.0 * max(ctrl[C_WAIT], 1.0)
                    elif ctrl[C_STEPS] > STIFF_GRACE:  # one that paid until a mode change: half as long
                        ctrl[C_WAIT] = max(0.5 * ctrl[C_WAIT], 1.0)
            elif k_ev >= 0:
                ctrl[C_COUNT] = 0.0
            elif ctrl[C_COUNT] >= STIFF_STEPS * max(ctrl[C_WAIT], 1.0):
                stiff = True
                ctrl[C_H_SWITCH] = h_done
                ctrl[C_STEPS] = 0.0
                ctrl[C_COUNT] = 0.0
            ctrl[C_STIFF] = 1.0 if stiff else 0.0
        if 0 <= row_budget <= j_out:
            budget_spent = True
            break
    work[H_ROW, 0] = h
    if status == STATUS_OK and not budget_spent:
        while j_out < n_out:  # rounding at the very end: the final state
            _emit((k_first + j_out) * dt_out, y, mode, mem, p, sig, sel, whole, out, col0 + j_out)
            j_out += 1
    elif status != STATUS_OK:
        _fill_nan(out, col0 + j_out, col0 + n_out)
    return status, j_out, t


@jit
def _fill_nan(out, first, stop):
    """Columns ``first`` to ``stop`` of ``out`` to NaN: what a failed run did not reach."""
    for k in range(out.shape[0]):
        for j in range(first, stop):
            out[k, j] = math.nan


@jit
def _feed(second, out, j, acc, initial, reference, t_tail):
    """Output column ``j`` of ``out`` (the five signals of :func:`integrate_batch`'s ``sel``) into the first
    or the second metrics pass; the first also keeps the largest magnitude of the peak signal
    in ``acc[N_ACC]``."""
    if second:
        metrics_pass2(acc, out[0, j], out[1, j], initial)
    else:
        metrics_pass1(acc, out[0, j], out[1, j], out[2, j], out[3, j], initial, reference, t_tail)
        acc[N_ACC] = max(acc[N_ACC], abs(out[4, j]))


@jit
def _stream_pass(second, p, x0, t_end, dt_out, n_out, rtol, atol, max_step, max_steps, method, chunk_rows, chunk,
                 sel, sig, stats, work, mode, mem, g, initial, reference, t_tail, acc):
    """Integrate one variant from its start, ``chunk_rows`` output rows at a time into
    ``chunk`` (the five signals of :func:`integrate_batch`'s ``sel``; it holds one more step's rows
    besides), with exactly the steps of one :func:`integrate` call, and feed every row, in
    order, to one metrics pass."""
    for j in range(N_STATES):
        work[0, j] = x0[j]
    for j in range(mode.shape[0]):
        mode[j] = 0
    for j in range(mem.shape[0]):
        mem[j] = 0.0
    if not start(work[0], mode, mem, p, g[1]):
        return STATUS_TOO_MANY_EVENTS
    emit(0.0, work[0], mode, mem, p, sig, sel, chunk, 0)
    _feed(second, chunk, 0, acc, initial, reference, t_tail)
    rows, t, fresh = 1, 0.0, True
    fresh_solver(work, min(max_step, 1e-7, t_end))
    while rows < n_out:
        capacity = min(chunk.shape[1], n_out - rows)
        status, written, t = advance(p, t, t_end, dt_out, rows, rtol, atol, max_step, max_steps, method, chunk, 0,
                                     capacity, sel, sig, stats, work, mode, mem, g, min(chunk_rows, capacity), fresh)
        if status != STATUS_OK:
            return status
        for j in range(written):
            _feed(second, chunk, j, acc, initial, reference, t_tail)
        rows, fresh = rows + written, False
    return STATUS_OK


@njit(parallel=True, cache=True, nogil=True, error_model="numpy")
def integrate_batch(
    p, x0, t_end, dt_out, rtol, atol, max_step, max_steps, method, sel, initial, reference, band, level, tail,
    trace_rows, chunk_rows, threads, metrics, peaks, stats, status,
):
    """Run variant ``v`` (row ``p[v]``, start ``x0[v]``, duration ``t_end[v]``) in parallel
    over the cores and fill ``metrics[v]`` (N_METRICS), ``peaks[v]`` (the largest magnitude
    of the peak signal), ``stats[v]`` (N_STATS) and ``status[v]``. ``sel`` holds the columns
    of five signals in ``record``'s row: time, the tracked signal, the velocity and the
    short-circuit time, which feed the metrics, and the peak signal; only these are recorded.
    The metrics use the absolute settling band ``band[v]`` and the timed level ``level[v]``
    (NaN: none).

    A run of at most ``trace_rows`` rows goes the way of a single run: :func:`integrate`
    into a whole trace, then :func:`~edmsim.solver.metrics.step_metrics_kernel` on its signals. A
    longer one, so that memory does not grow with its length, is integrated twice with the
    same steps, ``chunk_rows`` rows at a time, each row fed to the first metrics pass and
    then to the second (which needs the final value). The variants go to ``threads`` groups
    (one per thread: every ``threads``-th variant), each reusing its buffers from one variant
    to the next."""
    n = p.shape[0]
    n_rows = 1
    for v in range(n):
        n_rows = max(n_rows, output_rows(t_end[v], dt_out))
    groups = max(1, min(n, threads))
    for first in prange(groups):
        work = np.empty((N_WORK, N_STATES))
        mode = np.empty(max(N_MODES, 1), dtype=np.int64)
        mem = np.empty(max(N_MEMORY, 1))
        g = np.empty((N_GUARD_ROWS, max(N_GUARDS, 1)))
        acc = np.empty(N_ACC + 1)
        sig = np.empty((1, N_SIGNALS))
        out = np.empty((sel.shape[0], min(n_rows, trace_rows)))
        chunk = np.empty((sel.shape[0], chunk_rows + int(max_step / dt_out) + 2))
        second_stats = np.zeros(N_STATS, dtype=np.int64)
        for v in range(first, n, groups):
            n_out = output_rows(t_end[v], dt_out)
            work[:] = 0.0
            mode[:] = 0
            mem[:] = 0.0
            g[:] = 0.0
            acc[:] = 0.0
            if n_out <= trace_rows:
                status[v] = integrate(p[v], x0[v], t_end[v], dt_out, rtol, atol, max_step, max_steps, method, out,
                                      sel, sig, stats[v], work, mode, mem, g)
                if status[v] == STATUS_OK:
                    step_metrics_kernel(out[0, :n_out], out[1, :n_out], out[2, :n_out], out[3, :n_out], initial[v],
                                        reference[v], band[v], level[v], tail, metrics[v], acc)
                    for j in range(n_out):
                        acc[N_ACC] = max(acc[N_ACC], abs(out[4, j]))
            else:
                t_tail = (n_out - 1) * dt_out * (1.0 - tail)
                metrics_start(acc, reference[v], initial[v], band[v], level[v])
                status[v] = _stream_pass(False, p[v], x0[v], t_end[v], dt_out, n_out, rtol, atol, max_step, max_steps,
                                         method, chunk_rows, chunk, sel, sig, stats[v], work, mode, mem, g, initial[v],
                                         reference[v], t_tail, acc)
                if status[v] == STATUS_OK:
                    metrics_middle(acc)
                    second_stats[:] = 0
                    status[v] = _stream_pass(True, p[v], x0[v], t_end[v], dt_out, n_out, rtol, atol, max_step,
                                             max_steps, method, chunk_rows, chunk, sel, sig, second_stats, work, mode,
                                             mem, g, initial[v], reference[v], t_tail, acc)
                if status[v] == STATUS_OK:
                    metrics_finish(acc, initial[v], reference[v], metrics[v])
            peaks[v] = acc[N_ACC] if status[v] == STATUS_OK else math.nan
            if status[v] != STATUS_OK:
                for k in range(N_METRICS):
                    metrics[v, k] = math.nan


@njit(parallel=True, cache=True, nogil=True, error_model="numpy")
def advance_batch(p, t0, t_end, rtol, atol, max_step, max_steps, method, out, stats, work, mode, mem, g, status):
    """:func:`advance` for many independent copies at once, in parallel over the cores:
    copy ``v`` has row ``p[v]``, state ``work[v, 0]``, ``mode[v]``, ``mem[v]``; ``out[v]``
    (N_SIGNALS, 1) receives its signals at ``t_end``; ``stats[v]`` is reset first."""
    sel = np.arange(N_SIGNALS)
    for v in prange(p.shape[0]):
        for k in range(N_STATS):
            stats[v, k] = 0
        sig = np.empty((1, N_SIGNALS))
        status[v] = advance(p[v], t0, t_end, t_end, 1, rtol, atol, max_step, max_steps, method, out[v], 0, 1, sel, sig,
                            stats[v], work[v], mode[v], mem[v], g[v], -1, True)[0]


__all__ = [
    "N_GUARD_ROWS", "N_STATS", "N_WORK", "advance", "advance_batch", "emit", "fresh_solver", "integrate",
    "integrate_batch",
    "output_rows", "settle_modes", "start",
]
