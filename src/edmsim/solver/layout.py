"""Index layout of the flat arrays the compiled kernel works on.

Parameters, states, modes and output signals are plain float64/int64 arrays so that the
kernel is a pure array function; this module names every slot once.
"""

from __future__ import annotations

# --- parameter vector ---------------------------------------------------------------------
(
    P_RA, P_LA, P_KT, P_KE, P_JM, P_BM,
    P_TC, P_TS, P_STRIBECK_ON, P_WS,
    P_DZ_ON, P_DZ, P_SAT_ON, P_VLIM,
    P_BL_ON, P_BL_B, P_BL_K, P_BL_C,
    P_N, P_JS, P_BS, P_R, P_MASS,
    P_KP, P_KI, P_KD, P_TF, P_TSAMP,
    P_VMAX, P_VARC, P_VSHORT, P_IGAP, P_TON, P_TOFF, P_CREM, P_ALPHA, P_AREA,
    P_BDC, P_BDE, P_VREF, P_KC, P_FS_FIXED, P_TVG,
    P_EXP, P_USTEP, P_Z0, P_ZREF,
    N_PARAMS,
) = range(48)

# experiments
EXP_OPEN_LOOP, EXP_SERVO, EXP_EDM = 0, 1, 2

# --- continuous state vector --------------------------------------------------------------
(
    X_I,     # armature current, A
    X_WM,    # motor speed, rad/s
    X_THM,   # motor angle, rad
    X_WS,    # screw speed, rad/s
    X_THS,   # screw angle, rad
    X_INT,   # PID integral term, V
    X_DF,    # PID derivative filter state, m
    X_W,     # workpiece surface position, m
    X_VGF,   # measured (low-pass averaged) gap voltage, V
    X_EIN,   # electrical input energy, J
    X_ECU,   # copper loss, J
    X_EFR,   # friction loss (motor and screw, viscous and dry), J
    X_ECT,   # backlash contact damping loss, J
    X_EIMP,  # energy removed by velocity resets (end-stop impact, sticking), J
    N_STATES,
) = range(15)

# scale of each state for the absolute tolerance (atol_i = atol * scale_i)
STATE_SCALES = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1e-6, 1e-6, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)

# --- modes ------------------------------------------------------------------------------------
M_FRICTION, M_BACKLASH, M_STOP, M_INTEGRATOR, N_MODES = 0, 1, 2, 3, 4
FR_FREE, FR_POS, FR_NEG, FR_STUCK = 0, 1, 2, 3  # no dry friction / sliding + / sliding - / stuck
BL_RIGID, BL_GAP, BL_POS, BL_NEG = 0, 1, 2, 3  # no backlash / in the gap / contact + / contact -
ST_NONE, ST_FREE, ST_BLOCKED = 0, 1, 2  # no workpiece / gap open / electrode on the workpiece
IN_RUN, IN_HOLD = 0, 1  # PID integrator running / held while the output is at its limit

# guards (switching functions), one per kind of switch
G_FRICTION, G_BACKLASH_POS, G_BACKLASH_NEG, G_STOP, G_INTEGRATOR, N_GUARDS = 0, 1, 2, 3, 4, 5

# --- sampled controller memory ------------------------------------------------------------
C_U, C_INT, C_DER, C_EPREV, C_NEXT, N_CTRL = 0, 1, 2, 3, 4, 5

# --- output signals -----------------------------------------------------------------------
SIGNALS: tuple[tuple[str, str], ...] = (
    ("time_s", "time"),
    ("voltage_cmd_v", "controller voltage command"),
    ("motor_voltage_v", "voltage at the motor terminals"),
    ("current_a", "armature current"),
    ("motor_speed_rad_s", "motor speed"),
    ("motor_angle_rad", "motor angle"),
    ("screw_speed_rad_s", "lead-screw speed"),
    ("electrode_position_m", "electrode position z"),
    ("electrode_velocity_m_s", "electrode velocity dz/dt"),
    ("workpiece_position_m", "workpiece surface position w"),
    ("gap_m", "gap z - w"),
    ("ignition_delay_s", "ignition delay t_d"),
    ("gap_voltage_v", "average gap voltage V_g"),
    ("measured_gap_voltage_v", "gap voltage seen by the controller (averaging filter)"),
    ("control_error_m", "controller input error"),
    ("electrical_energy_j", "electrical input energy"),
    ("copper_loss_j", "copper loss"),
    ("friction_loss_j", "friction loss"),
    ("contact_loss_j", "backlash contact loss"),
    ("impact_loss_j", "energy lost at velocity resets"),
    ("kinetic_energy_j", "kinetic energy"),
    ("magnetic_energy_j", "magnetic energy"),
    ("elastic_energy_j", "elastic energy in the gear contact"),
    ("friction_mode", "0 free, 1 sliding +, 2 sliding -, 3 stuck"),
    ("backlash_mode", "0 rigid, 1 gap, 2 contact +, 3 contact -"),
    ("stop_mode", "0 no workpiece, 1 gap open, 2 on the workpiece"),
)
(
    S_T, S_UCMD, S_UMOT, S_I, S_WM, S_THM, S_WS, S_Z, S_VZ, S_W, S_GAP, S_TD, S_VG, S_VGM, S_ERR,
    S_EIN, S_ECU, S_EFR, S_ECT, S_EIMP, S_EKIN, S_EMAG, S_EEL,
    S_FMODE, S_BMODE, S_SMODE,
    N_SIGNALS,
) = range(27)

# --- solver statistics and status -----------------------------------------------------------
ST_STEPS, ST_REJECTED, ST_RHS, ST_EVENTS, N_STATS = 0, 1, 2, 3, 4
STATS_NAMES = ("steps", "rejected_steps", "rhs_evaluations", "events")
STATUS_OK, STATUS_MAX_STEPS, STATUS_STEP_TOO_SMALL, STATUS_NOT_FINITE, STATUS_TOO_MANY_EVENTS = 0, 1, 2, 3, 4
STATUS_MESSAGES = {
    STATUS_OK: "success",
    STATUS_MAX_STEPS: "maximum number of steps reached: increase solver.max_steps or loosen solver.rtol",
    STATUS_STEP_TOO_SMALL: "step size became too small: the model may be ill-posed (check stiffness and damping)",
    STATUS_NOT_FINITE: "the state became non-finite: check the parameters for an unstable or ill-posed model",
    STATUS_TOO_MANY_EVENTS: "too many switching events (chattering): check friction and backlash parameters",
}

SIGNAL_INDEX: dict[str, int] = {name: k for k, (name, _) in enumerate(SIGNALS)}
