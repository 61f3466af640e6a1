"""The compiled core: right-hand side, switching guards and an adaptive Dormand-Prince 5(4)
integrator with event location (pure array functions, numba, cached on disk).

Switching is handled honestly (MODEL.md, "Things already learned"): every jump of the
right-hand side is a change of *mode* (slip direction, stuck, backlash contact side,
electrode on the workpiece, integrator clamped); the mode is held fixed during a step, and
a step that crosses a guard is cut back to the located crossing, where the mode changes.
So no step straddles a discontinuity, and a stuck shaft has exactly zero speed. Inside a
mode the right-hand side is continuous; its kinks (the dead-zone corners, the clip of the
pushing-only contact force) are left to the step-size control.
"""

from __future__ import annotations

import math

import numpy as np
from .._jit import jit

from ..blocks.nonlinearities import dead_zone, kinetic_friction_nm, saturation
from ..blocks.process import gap_voltage_v, ignition_delay_s, removal_rate_m3_s, sparking_frequency_hz
from .layout import (
    BL_GAP, BL_NEG, BL_POS, BL_RIGID, C_DER, C_EPREV, C_INT, C_NEXT, C_U, EXP_EDM, EXP_OPEN_LOOP, EXP_SERVO,
    FR_FREE, FR_NEG, FR_POS, FR_STUCK, G_BACKLASH_NEG, G_BACKLASH_POS, G_FRICTION, G_INTEGRATOR, G_STOP, IN_HOLD, IN_RUN, M_BACKLASH,
    M_FRICTION, M_INTEGRATOR, M_STOP, N_GUARDS, N_STATES, P_ALPHA, P_AREA, P_BDC, P_BDE,
    P_BL_B, P_BL_C, P_BL_ON, P_BL_K, P_BM, P_BS, P_CREM, P_DZ, P_DZ_ON, P_EXP, P_FS_FIXED, P_IGAP, P_JM, P_JS, P_KC, P_KD,
    P_KE, P_KI, P_KP, P_KT, P_LA, P_MASS, P_N, P_R, P_RA, P_SAT_ON, P_STRIBECK_ON, P_TC, P_TF, P_TOFF, P_TON,
    P_TS, P_TSAMP, P_TVG, P_USTEP, P_VARC, P_VLIM, P_VMAX, P_VREF, P_VSHORT, P_WS, P_Z0, P_ZREF, S_BMODE, S_ECT,
    S_ECU, S_EEL, S_EFR, S_EIMP, S_EIN, S_EKIN, S_EMAG, S_ERR, S_FMODE, S_GAP, S_I, S_SMODE, S_T, S_TD, S_THM,
    S_UCMD, S_UMOT, S_VG, S_VGM, S_VZ, S_W, S_WM, S_WS, S_Z, ST_BLOCKED, ST_EVENTS, ST_FREE, ST_NONE, ST_REJECTED,
    ST_RHS, ST_STEPS, STATUS_MAX_STEPS, STATUS_NOT_FINITE, STATUS_OK, STATUS_STEP_TOO_SMALL,
    STATUS_TOO_MANY_EVENTS, X_DF, X_ECT, X_ECU, X_EFR, X_EIMP, X_EIN, X_I, X_INT, X_THM, X_THS, X_VGF, X_W, X_WM, X_WS,
)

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

MAX_EVENTS = 200_000
N_WORK = 12  # scratch rows of the integrator


# --- physics ---------------------------------------------------------------------------------
@jit
def electrode_position(x, p):
    """Electrode position ``z = z0 - (p / 2 pi) theta_screw`` (positive rotation feeds down)."""
    return p[P_Z0] - p[P_R] * x[X_THS]


@jit
def process_state(x, mode, p):
    """Gap, ignition delay (eq. 6) and average gap voltage (eq. 7); contact is a short circuit."""
    gap = electrode_position(x, p) - x[X_W]
    if mode[M_STOP] == ST_BLOCKED or gap <= 0.0:
        return gap, 0.0, p[P_VSHORT]
    td = ignition_delay_s(gap, p[P_BDC], p[P_BDE])
    return gap, td, gap_voltage_v(td, p[P_VMAX], p[P_VARC], p[P_TON], p[P_TOFF])


@jit
def control_error(x, mode, p):
    """Controller input in metres: ``z - z_ref`` (servo) or ``Kc (Vg - Vref)`` (EDM)."""
    exp = int(p[P_EXP])
    if exp == EXP_SERVO:
        return electrode_position(x, p) - p[P_ZREF]
    if exp == EXP_EDM:
        return p[P_KC] * (measured_gap_voltage(x, mode, p) - p[P_VREF])
    return 0.0


@jit
def measured_gap_voltage(x, mode, p):
    """The gap voltage the controller sees: the averaging filter's output, or eq. (7) itself."""
    return x[X_VGF] if p[P_TVG] > 0.0 else process_state(x, mode, p)[2]


@jit
def limit(u, p):
    """The amplifier (and controller output) limit, when saturation is on."""
    return saturation(u, p[P_VLIM]) if p[P_SAT_ON] > 0.5 else u


@jit
def drive(x, mode, ctrl, p):
    """Controller output ``(limited command, unlimited PID sum, error)``; eq. (4) corrected
    (a sampled controller returns its held, already limited output for both).

    Continuous PID with a first-order derivative filter:
    ``u = Kp e + I + Kd (e - x_f) / T_f``, ``dx_f/dt = (e - x_f) / T_f``.
    """
    exp = int(p[P_EXP])
    if exp == EXP_OPEN_LOOP:
        return p[P_USTEP], p[P_USTEP], 0.0
    e = control_error(x, mode, p)
    if p[P_TSAMP] > 0.0:
        return ctrl[C_U], ctrl[C_U], e
    u = p[P_KP] * e + x[X_INT] + p[P_KD] * (e - x[X_DF]) / p[P_TF]
    return limit(u, p), u, e


@jit
def motor_voltage(u_cmd, p):
    """Amplifier: saturation, then the drive dead band (Fig. 5)."""
    v = limit(u_cmd, p)
    if p[P_DZ_ON] > 0.5:
        v = dead_zone(v, p[P_DZ])
    return v


@jit
def contact_torque(x, mode, p):
    """Gear contact torque at the screw and its damping loss power (pushing-only Kelvin-Voigt)."""
    bm = mode[M_BACKLASH]
    if bm != BL_POS and bm != BL_NEG:
        return 0.0, 0.0
    n = p[P_N]
    phi = x[X_THM] / n - x[X_THS]
    dphi = x[X_WM] / n - x[X_WS]
    if bm == BL_POS:
        defl = phi - p[P_BL_B]
        tc = max(p[P_BL_K] * defl + p[P_BL_C] * dphi, 0.0)
    else:
        defl = phi + p[P_BL_B]
        tc = min(p[P_BL_K] * defl + p[P_BL_C] * dphi, 0.0)
    return tc, tc * dphi - p[P_BL_K] * defl * dphi


@jit
def load_inertia(p):
    """Inertia at the screw: ``J_screw + m (p / 2 pi)^2``."""
    return p[P_JS] + p[P_MASS] * p[P_R] * p[P_R]


@jit
def applied_motor_torque(x, mode, p):
    """Torque on the motor shaft other than its own friction (at rest): ``Kt i - T_c / n``."""
    return p[P_KT] * x[X_I] - contact_torque(x, mode, p)[0] / p[P_N]


@jit
def rhs(t, x, mode, ctrl, p, dx):
    """Right-hand side in the current mode: eqs. (1)-(3), drivetrain, PID (4), eq. (5)."""
    u_cmd, u_raw, e = drive(x, mode, ctrl, p)
    v = motor_voltage(u_cmd, p)
    i = x[X_I]
    wm = x[X_WM]
    n = p[P_N]
    fm = mode[M_FRICTION]
    # (1) armature circuit
    dx[X_I] = (v - p[P_RA] * i - p[P_KE] * wm) / p[P_LA]
    # (3) sliding friction with the slip direction of the mode
    tf = 0.0
    if fm == FR_POS or fm == FR_NEG:
        s = 1.0 if fm == FR_POS else -1.0
        tf = kinetic_friction_nm(wm, s, p[P_TC], p[P_TS], p[P_STRIBECK_ON] > 0.5, p[P_WS])
    blocked = mode[M_STOP] == ST_BLOCKED
    jl = load_inertia(p)
    pct = 0.0
    if mode[M_BACKLASH] == BL_RIGID:
        # (2) one rigid body: motor + load reflected through the gear
        ws = wm / n
        if fm == FR_STUCK or blocked:
            dwm = 0.0
        else:
            jeq = p[P_JM] + jl / (n * n)
            dwm = (p[P_KT] * i - (p[P_BM] + p[P_BS] / (n * n)) * wm - tf) / jeq
        dx[X_WM] = dwm
        dx[X_THM] = wm
        dx[X_WS] = dwm / n
        dx[X_THS] = ws
    else:
        # (2) two bodies coupled through the backlash contact
        ws = x[X_WS]
        tc, pct = contact_torque(x, mode, p)
        dx[X_WM] = 0.0 if fm == FR_STUCK else (p[P_KT] * i - p[P_BM] * wm - tf - tc / n) / p[P_JM]
        dx[X_THM] = wm
        dx[X_WS] = 0.0 if blocked else (tc - p[P_BS] * ws) / jl
        dx[X_THS] = ws
    # (4) continuous PID; anti-windup by clamping: the integrator holds while the output is limited
    if int(p[P_EXP]) != EXP_OPEN_LOOP and p[P_TSAMP] == 0.0:
        dx[X_INT] = 0.0 if mode[M_INTEGRATOR] == IN_HOLD else p[P_KI] * e
        dx[X_DF] = (e - x[X_DF]) / p[P_TF]
    else:
        dx[X_INT] = 0.0
        dx[X_DF] = 0.0
    # (5) material removal: the workpiece surface recedes (w decreases)
    dx[X_W] = 0.0
    dx[X_VGF] = 0.0
    if int(p[P_EXP]) == EXP_EDM:
        gap, td, vg = process_state(x, mode, p)
        if p[P_TVG] > 0.0:
            dx[X_VGF] = (vg - x[X_VGF]) / p[P_TVG]
        if gap > 0.0 and not blocked:
            fs = sparking_frequency_hz(td, p[P_TON], p[P_TOFF], p[P_FS_FIXED] > 0.5)
            dx[X_W] = -removal_rate_m3_s(p[P_CREM], p[P_ALPHA], p[P_VARC], p[P_IGAP], fs, p[P_TON]) / p[P_AREA]
    # energy bookkeeping
    dx[X_EIN] = v * i
    dx[X_ECU] = p[P_RA] * i * i
    dx[X_EFR] = (p[P_BM] * wm + tf) * wm + p[P_BS] * ws * ws
    dx[X_ECT] = pct
    dx[X_EIMP] = 0.0


@jit
def guards(x, mode, ctrl, p, g):
    """Switching functions of the current mode: positive inside the mode, a crossing below 0 leaves it."""
    for k in range(N_GUARDS):
        g[k] = 1.0
    fm = mode[M_FRICTION]
    rigid = mode[M_BACKLASH] == BL_RIGID
    blocked = mode[M_STOP] == ST_BLOCKED
    if fm == FR_POS:
        g[G_FRICTION] = x[X_WM]
    elif fm == FR_NEG:
        g[G_FRICTION] = -x[X_WM]
    elif fm == FR_STUCK and not (rigid and blocked):
        g[G_FRICTION] = p[P_TS] - abs(applied_motor_torque(x, mode, p))
    if not rigid:
        phi = x[X_THM] / p[P_N] - x[X_THS]
        bm = mode[M_BACKLASH]
        if bm == BL_GAP:
            g[G_BACKLASH_POS] = p[P_BL_B] - phi
            g[G_BACKLASH_NEG] = phi + p[P_BL_B]
        elif bm == BL_POS:
            g[G_BACKLASH_POS] = phi - p[P_BL_B]
        else:
            g[G_BACKLASH_NEG] = -(phi + p[P_BL_B])
    if mode[M_STOP] == ST_FREE:
        g[G_STOP] = electrode_position(x, p) - x[X_W]
    elif blocked:
        g[G_STOP] = p[P_KT] * x[X_I] if rigid else contact_torque(x, mode, p)[0]
    if p[P_SAT_ON] > 0.5 and p[P_TSAMP] == 0.0 and int(p[P_EXP]) != EXP_OPEN_LOOP:
        # clamp: hold while the output is at its limit and integrating would push it further
        _, u, e = drive(x, mode, ctrl, p)
        running = max(p[P_VLIM] - abs(u), -e * u)
        g[G_INTEGRATOR] = running if mode[M_INTEGRATOR] == IN_RUN else -running


@jit
def kinetic_energy(x, mode, p):
    """Kinetic energy of motor, screw and ram (one rigid body without backlash)."""
    if mode[M_BACKLASH] == BL_RIGID:
        jeq = p[P_JM] + load_inertia(p) / (p[P_N] * p[P_N])
        return 0.5 * jeq * x[X_WM] ** 2
    return 0.5 * p[P_JM] * x[X_WM] ** 2 + 0.5 * load_inertia(p) * x[X_WS] ** 2


@jit
def _stop_shaft(x, mode, p, motor, screw):
    """Set speeds to zero; the kinetic energy removed goes to the reset-loss account."""
    before = kinetic_energy(x, mode, p)
    if mode[M_BACKLASH] == BL_RIGID:
        x[X_WM] = 0.0
        x[X_WS] = 0.0
    else:
        if motor:
            x[X_WM] = 0.0
        if screw:
            x[X_WS] = 0.0
    x[X_EIMP] += before - kinetic_energy(x, mode, p)


@jit
def _touch(x, p):
    """Put the electrode exactly on the workpiece surface (gap 0, never below): the located
    contact is off by rounding, and a gap of -1e-17 m would re-trigger contact at release."""
    x[X_THS] = (p[P_Z0] - x[X_W]) / p[P_R]
    while electrode_position(x, p) - x[X_W] < 0.0:
        x[X_THS] = np.nextafter(x[X_THS], -np.inf)


@jit
def transition(k, x, mode, p):
    """Apply the mode change of guard ``k`` at a located crossing (with its state resets)."""
    if k == G_FRICTION:
        fm = mode[M_FRICTION]
        if fm == FR_POS or fm == FR_NEG:
            _stop_shaft(x, mode, p, True, False)
            ta = applied_motor_torque(x, mode, p)
            if abs(ta) <= p[P_TS]:
                mode[M_FRICTION] = FR_STUCK
            else:
                mode[M_FRICTION] = FR_POS if ta > 0.0 else FR_NEG
        else:  # breakaway from stuck
            mode[M_FRICTION] = FR_POS if applied_motor_torque(x, mode, p) > 0.0 else FR_NEG
    elif k == G_BACKLASH_POS:
        mode[M_BACKLASH] = BL_POS if mode[M_BACKLASH] == BL_GAP else BL_GAP
    elif k == G_BACKLASH_NEG:
        mode[M_BACKLASH] = BL_NEG if mode[M_BACKLASH] == BL_GAP else BL_GAP
    elif k == G_INTEGRATOR:
        mode[M_INTEGRATOR] = IN_HOLD if mode[M_INTEGRATOR] == IN_RUN else IN_RUN
    elif k == G_STOP:
        if mode[M_STOP] == ST_FREE:  # electrode reaches the workpiece: inelastic stop
            _stop_shaft(x, mode, p, False, True)
            _touch(x, p)
            mode[M_STOP] = ST_BLOCKED
            if mode[M_BACKLASH] == BL_RIGID and mode[M_FRICTION] != FR_FREE:
                mode[M_FRICTION] = FR_STUCK
        else:
            mode[M_STOP] = ST_FREE


@jit
def settle_modes(x, mode, ctrl, p, g, skip):
    """Apply every transition whose guard is already violated (other than ``skip``);
    False if the modes still disagree with the state after 8 transitions."""
    for _ in range(8):
        guards(x, mode, ctrl, p, g)
        changed = False
        for k in range(N_GUARDS):
            if k != skip and g[k] < 0.0:
                transition(k, x, mode, p)
                changed = True
                break
        if not changed:
            return True
    return False


@jit
def sample_controller(t, x, mode, ctrl, p):
    """Sampled PID with zero-order hold: forward-Euler integral, filtered backward difference."""
    ts = p[P_TSAMP]
    e = control_error(x, mode, p)
    der = (p[P_TF] * ctrl[C_DER] + p[P_KD] * (e - ctrl[C_EPREV])) / (p[P_TF] + ts)
    u = p[P_KP] * e + ctrl[C_INT] + der
    ctrl[C_U] = limit(u, p)
    ctrl[C_DER] = der
    ctrl[C_EPREV] = e
    if ctrl[C_U] == u or e * u < 0.0:  # clamping: hold while limited and pushing further
        ctrl[C_INT] += ts * p[P_KI] * e
    ctrl[C_NEXT] = t + ts


@jit
def signals(t, x, mode, ctrl, p, out, row):
    """Row ``row`` of the output signals (layout.SIGNALS) from a state; the process signals
    are NaN outside the EDM experiment (``simulate`` leaves them out there)."""
    u_cmd, _, e = drive(x, mode, ctrl, p)
    if int(p[P_EXP]) == EXP_EDM:
        gap, td, vg = process_state(x, mode, p)
        if mode[M_STOP] == ST_BLOCKED:
            gap = 0.0  # on the workpiece (the interpolant can be off by an ulp)
        vgm = measured_gap_voltage(x, mode, p)
    else:  # no workpiece in this experiment: no process signals
        gap, td, vg, vgm = math.nan, math.nan, math.nan, math.nan
    n = p[P_N]
    out[row, S_T] = t
    out[row, S_UCMD] = u_cmd
    out[row, S_UMOT] = motor_voltage(u_cmd, p)
    out[row, S_I] = x[X_I]
    out[row, S_WM] = x[X_WM]
    out[row, S_THM] = x[X_THM]
    out[row, S_WS] = x[X_WS]
    out[row, S_Z] = electrode_position(x, p)
    out[row, S_VZ] = -p[P_R] * x[X_WS]
    out[row, S_W] = x[X_W]
    out[row, S_GAP] = gap
    out[row, S_TD] = td
    out[row, S_VG] = vg
    out[row, S_VGM] = vgm
    out[row, S_ERR] = e
    out[row, S_EIN] = x[X_EIN]
    out[row, S_ECU] = x[X_ECU]
    out[row, S_EFR] = x[X_EFR]
    out[row, S_ECT] = x[X_ECT]
    out[row, S_EIMP] = x[X_EIMP]
    out[row, S_EKIN] = kinetic_energy(x, mode, p)
    out[row, S_EMAG] = 0.5 * p[P_LA] * x[X_I] ** 2
    eel = 0.0
    if mode[M_BACKLASH] == BL_POS or mode[M_BACKLASH] == BL_NEG:
        phi = x[X_THM] / n - x[X_THS]
        defl = abs(phi) - p[P_BL_B]
        if defl > 0.0:
            eel = 0.5 * p[P_BL_K] * defl * defl
    out[row, S_EEL] = eel
    out[row, S_FMODE] = mode[M_FRICTION]
    out[row, S_BMODE] = mode[M_BACKLASH]
    out[row, S_SMODE] = mode[M_STOP]


@jit
def initialise(y, mode, ctrl, p, g):
    """Modes and controller memory at t = 0: a shaft at rest with dry friction starts stuck,
    the gear in the middle of its backlash, the integrator running unless already limited.
    False if the modes cannot be made consistent with the state."""
    if p[P_TS] > 0.0:
        mode[M_FRICTION] = FR_STUCK if y[X_WM] == 0.0 else (FR_POS if y[X_WM] > 0.0 else FR_NEG)
    mode[M_BACKLASH] = BL_GAP if p[P_BL_ON] > 0.5 else BL_RIGID
    mode[M_STOP] = ST_FREE if int(p[P_EXP]) == EXP_EDM else ST_NONE
    if p[P_TSAMP] > 0.0 and int(p[P_EXP]) != EXP_OPEN_LOOP:
        ctrl[C_EPREV] = control_error(y, mode, p)
        sample_controller(0.0, y, mode, ctrl, p)
    else:
        ctrl[C_NEXT] = np.inf
    return settle_modes(y, mode, ctrl, p, g, -1)


# --- integrator ---------------------------------------------------------------------------------
@jit
def _dp_step(t, y, f0, h, mode, ctrl, p, k2, k3, k4, k5, k6, f1, tmp, y1, err):
    """One Dormand-Prince 5(4) step from ``(t, y)`` with ``f0 = f(t, y)``; FSAL ``f1 = f(t+h, y1)``."""
    ns = y.shape[0]
    for j in range(ns):
        tmp[j] = y[j] + h * A21 * f0[j]
    rhs(t + C2 * h, tmp, mode, ctrl, p, k2)
    for j in range(ns):
        tmp[j] = y[j] + h * (A31 * f0[j] + A32 * k2[j])
    rhs(t + C3 * h, tmp, mode, ctrl, p, k3)
    for j in range(ns):
        tmp[j] = y[j] + h * (A41 * f0[j] + A42 * k2[j] + A43 * k3[j])
    rhs(t + C4 * h, tmp, mode, ctrl, p, k4)
    for j in range(ns):
        tmp[j] = y[j] + h * (A51 * f0[j] + A52 * k2[j] + A53 * k3[j] + A54 * k4[j])
    rhs(t + C5 * h, tmp, mode, ctrl, p, k5)
    for j in range(ns):
        tmp[j] = y[j] + h * (A61 * f0[j] + A62 * k2[j] + A63 * k3[j] + A64 * k4[j] + A65 * k5[j])
    rhs(t + h, tmp, mode, ctrl, p, k6)
    for j in range(ns):
        y1[j] = y[j] + h * (B1 * f0[j] + B3 * k3[j] + B4 * k4[j] + B5 * k5[j] + B6 * k6[j])
    rhs(t + h, y1, mode, ctrl, p, f1)
    for j in range(ns):
        err[j] = h * (E1 * f0[j] + E3 * k3[j] + E4 * k4[j] + E5 * k5[j] + E6 * k6[j] + E7 * f1[j])


@jit
def _hermite(y0, f0, y1, f1, h, s, out):
    """Cubic Hermite interpolant on a step, at fraction ``s`` in [0, 1]."""
    s2 = s * s
    s3 = s2 * s
    h00 = 2.0 * s3 - 3.0 * s2 + 1.0
    h10 = s3 - 2.0 * s2 + s
    h01 = -2.0 * s3 + 3.0 * s2
    h11 = s3 - s2
    for j in range(y0.shape[0]):
        out[j] = h00 * y0[j] + h10 * h * f0[j] + h01 * y1[j] + h11 * h * f1[j]


@jit
def _locate(k, y0, f0, y1, f1, h, mode, ctrl, p, tmp, g):
    """Fraction of the step where guard ``k`` first goes below zero (bisection, right end)."""
    lo, hi = 0.0, 1.0
    _hermite(y0, f0, y1, f1, h, 0.0, tmp)
    guards(tmp, mode, ctrl, p, g)
    if g[k] < 0.0:
        return 0.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        _hermite(y0, f0, y1, f1, h, mid, tmp)
        guards(tmp, mode, ctrl, p, g)
        if g[k] < 0.0:
            hi = mid
        else:
            lo = mid
        if (hi - lo) * h < 1e-15:
            break
    return hi


@jit
def output_rows(duration_s, interval_s):
    """Rows of output for a run: one every ``interval_s`` from 0 to ``duration_s``."""
    return int(math.floor(duration_s / interval_s + 1e-9)) + 1


@jit
def integrate(p, x0, t_end, dt_out, rtol, atol, max_step, max_steps, out, stats, work, mode, ctrl, g):
    """Integrate the system from ``x0`` at t = 0 to ``t_end``; returns the status code.

    The caller provides every buffer (so that this loop needs no reference counting):
    ``out`` (n_out, N_SIGNALS) receives one row of signals every ``dt_out`` (cubic Hermite
    interpolation inside steps that never cross a switch), ``stats`` (N_STATS) zeros,
    ``work`` (N_WORK, N_STATES) scratch whose row 0 holds the final state, ``mode``
    (N_MODES) zeros, ``ctrl`` (N_CTRL) zeros and ``g`` (2, N_GUARDS) scratch.
    """
    ns = N_STATES
    n_out = out.shape[0]
    for j in range(ns):
        work[0, j] = x0[j]
    y, f0, k2, k3, k4, k5, k6 = work[0], work[1], work[2], work[3], work[4], work[5], work[6]
    f1, tmp, y1, err, yi = work[7], work[8], work[9], work[10], work[11]
    g_end, g_tmp = g[0], g[1]

    if not initialise(y, mode, ctrl, p, g_tmp):
        return STATUS_TOO_MANY_EVENTS
    t = 0.0
    signals(t, y, mode, ctrl, p, out, 0)
    k_out = 1
    rhs(t, y, mode, ctrl, p, f0)
    stats[ST_RHS] += 1
    h = min(max_step, 1e-7, t_end)
    status = STATUS_OK
    while t < t_end * (1.0 - 1e-14):
        if stats[ST_STEPS] + stats[ST_REJECTED] >= max_steps:
            status = STATUS_MAX_STEPS
            break
        if stats[ST_EVENTS] >= MAX_EVENTS:
            status = STATUS_TOO_MANY_EVENTS
            break
        # stop exactly at the next time event (sample instant or the end)
        t_stop = min(t_end, ctrl[C_NEXT])
        h = min(h, max_step)
        h_prop = h
        hit = False
        if t + h >= t_stop * (1.0 - 1e-13):
            h = t_stop - t
            hit = True
        if h <= 1e-15 * max(1.0, t) and not hit:
            status = STATUS_STEP_TOO_SMALL
            break
        _dp_step(t, y, f0, h, mode, ctrl, p, k2, k3, k4, k5, k6, f1, tmp, y1, err)
        stats[ST_RHS] += 6
        sq = 0.0  # mean square of the scaled error estimate (RMS norm squared)
        for j in range(ns):
            r = err[j] / (atol[j] + rtol * max(abs(y[j]), abs(y1[j])))
            sq += r * r
        sq /= ns
        if not math.isfinite(sq):
            stats[ST_REJECTED] += 1
            h *= 0.1
            continue
        # step-size controller h_new = h * 0.9 * err^(-1/5), with err = sqrt(sq)
        factor = 5.0 if sq == 0.0 else min(5.0, max(0.2, 0.9 * sq**-0.1))
        if sq > 1.0:
            stats[ST_REJECTED] += 1
            h *= factor
            continue
        stats[ST_STEPS] += 1
        # events inside the step: the earliest guard crossing wins
        guards(y1, mode, ctrl, p, g_end)
        k_ev = -1
        s_ev = 2.0
        for k in range(N_GUARDS):
            if g_end[k] < 0.0:
                s = _locate(k, y, f0, y1, f1, h, mode, ctrl, p, tmp, g_tmp)
                if s < s_ev:
                    s_ev = s
                    k_ev = k
        if k_ev >= 0:
            hit = False
            h_ev = s_ev * h
            if h_ev > 0.0:
                _dp_step(t, y, f0, h_ev, mode, ctrl, p, k2, k3, k4, k5, k6, f1, tmp, y1, err)
                stats[ST_RHS] += 6
            else:
                for j in range(ns):
                    y1[j] = y[j]
                    f1[j] = f0[j]
            h_done = h_ev
        else:
            h_done = h
        t_new = t_stop if hit else t + h_done
        # outputs inside (t, t_new]
        while k_out < n_out and k_out * dt_out <= t_new * (1.0 + 1e-13):
            tk = k_out * dt_out
            s = (tk - t) / h_done if h_done > 0.0 else 1.0
            _hermite(y, f0, y1, f1, h_done, min(max(s, 0.0), 1.0), yi)
            signals(tk, yi, mode, ctrl, p, out, k_out)
            k_out += 1
        for j in range(ns):
            y[j] = y1[j]
            f0[j] = f1[j]
            if not math.isfinite(y[j]):
                status = STATUS_NOT_FINITE
        if status != STATUS_OK:
            break
        t = t_new
        recompute = False
        if k_ev >= 0:
            stats[ST_EVENTS] += 1
            transition(k_ev, y, mode, p)
            if not settle_modes(y, mode, ctrl, p, g_tmp, k_ev):
                status = STATUS_TOO_MANY_EVENTS
                break
            recompute = True
        if t >= ctrl[C_NEXT] * (1.0 - 1e-13):
            sample_controller(t, y, mode, ctrl, p)
            recompute = True
        if recompute:
            rhs(t, y, mode, ctrl, p, f0)
            stats[ST_RHS] += 1
        if k_ev >= 0:
            h = max(h_done, 0.5 * h)
        else:
            h = h_prop if hit else h * factor
    if status == STATUS_OK:
        while k_out < n_out:  # rounding at the very end: the final state
            signals(k_out * dt_out, y, mode, ctrl, p, out, k_out)
            k_out += 1
    return status
