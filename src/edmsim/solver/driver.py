"""The Python side of the solver: pack parameters into the kernel's arrays and run it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..blocks.process import gap_for_ignition_delay_m, gap_voltage_v
from ..params import ParameterError, SolverParams, SystemParams
from . import layout as L
from .kernel import N_WORK, integrate, output_rows

__all__ = ["EXPERIMENTS", "KernelRun", "pack", "initial_state", "run_kernel", "reference_gap_m", "reference_voltage_v"]

EXPERIMENTS: dict[str, int] = {"open-loop": L.EXP_OPEN_LOOP, "servo": L.EXP_SERVO, "edm": L.EXP_EDM}


def reference_gap_m(params: SystemParams) -> float:
    """The reference gap: eq. (6) inverted at ``t_d,ref`` (2 us gives 21.13 um)."""
    pr = params.process
    return gap_for_ignition_delay_m(pr.reference_ignition_delay_s, pr.breakdown_coefficient, pr.breakdown_exponent)


def reference_voltage_v(params: SystemParams) -> float:
    """``Vref``: eq. (7) at the reference ignition delay."""
    pr = params.process
    return gap_voltage_v(
        pr.reference_ignition_delay_s, pr.open_circuit_voltage_v, pr.arc_voltage_v, pr.pulse_on_time_s, pr.pulse_off_time_s
    )


def pack(params: SystemParams, experiment: str) -> np.ndarray:
    """The kernel's parameter vector for ``experiment`` (switched-off blocks packed as off)."""
    if experiment not in EXPERIMENTS:
        raise ParameterError(f"experiment = {experiment!r} is unknown: choose one of {', '.join(map(repr, EXPERIMENTS))}.")
    m, fr, dz, sat, bl, dt = params.motor, params.friction, params.dead_zone, params.saturation, params.backlash, params.drivetrain
    c, pr, ex = params.controller, params.process, params.experiment
    p = np.zeros(L.N_PARAMS)
    p[L.P_RA], p[L.P_LA] = m.armature_resistance_ohm, m.armature_inductance_h
    p[L.P_KT], p[L.P_KE] = m.torque_constant_nm_per_a, m.back_emf_constant_v_s_per_rad
    p[L.P_JM], p[L.P_BM] = m.rotor_inertia_kg_m2, m.viscous_friction_nm_s_per_rad
    coulomb = fr.coulomb_torque_nm if fr.enabled else 0.0
    breakaway = (fr.breakaway_torque_nm if fr.stiction_enabled else fr.coulomb_torque_nm) if fr.enabled else 0.0
    p[L.P_TC], p[L.P_TS] = coulomb, breakaway
    p[L.P_STRIBECK_ON] = float(fr.stiction_enabled and fr.stribeck_enabled)
    p[L.P_WS] = fr.stribeck_velocity_rad_s
    p[L.P_DZ_ON], p[L.P_DZ] = float(dz.enabled), dz.half_width_v
    p[L.P_SAT_ON], p[L.P_VLIM] = float(sat.enabled), sat.voltage_limit_v
    p[L.P_BL_ON] = float(bl.enabled)
    p[L.P_BL_B], p[L.P_BL_K], p[L.P_BL_C] = bl.half_width_rad, bl.contact_stiffness_nm_per_rad, bl.contact_damping_nm_s_per_rad
    p[L.P_N], p[L.P_JS], p[L.P_BS] = dt.gear_ratio, dt.screw_inertia_kg_m2, dt.screw_viscous_friction_nm_s_per_rad
    p[L.P_R], p[L.P_MASS] = dt.lead_m / (2.0 * math.pi), dt.ram_mass_kg
    p[L.P_KP], p[L.P_KI], p[L.P_KD] = c.kp_v_per_m, c.ki_v_per_m_s, c.kd_v_s_per_m
    p[L.P_TF], p[L.P_TSAMP] = c.derivative_filter_time_s, c.sample_period_s
    p[L.P_VMAX], p[L.P_VARC], p[L.P_VSHORT] = pr.open_circuit_voltage_v, pr.arc_voltage_v, pr.short_circuit_voltage_v
    p[L.P_IGAP], p[L.P_TON], p[L.P_TOFF] = pr.gap_current_a, pr.pulse_on_time_s, pr.pulse_off_time_s
    p[L.P_CREM], p[L.P_ALPHA], p[L.P_AREA] = pr.removal_constant, pr.material_factor_m3_per_j, pr.electrode_area_m2
    p[L.P_BDC], p[L.P_BDE] = pr.breakdown_coefficient, pr.breakdown_exponent
    p[L.P_VREF], p[L.P_KC] = reference_voltage_v(params), pr.control_gain_m_per_v
    p[L.P_FS_FIXED] = float(pr.sparking_frequency == "fixed")
    p[L.P_TVG] = pr.voltage_filter_time_s
    p[L.P_EXP], p[L.P_USTEP] = EXPERIMENTS[experiment], ex.open_loop_voltage_v
    p[L.P_Z0], p[L.P_ZREF] = ex.initial_electrode_position_m, ex.servo_target_position_m
    return p


def initial_state(p: np.ndarray) -> np.ndarray:
    """At rest, no current, electrode at ``z0``, workpiece at 0; no derivative kick."""
    x0 = np.zeros(L.N_STATES)
    if int(p[L.P_EXP]) == L.EXP_SERVO:
        x0[L.X_DF] = p[L.P_Z0] - p[L.P_ZREF]
    elif int(p[L.P_EXP]) == L.EXP_EDM:
        gap = p[L.P_Z0]
        td = p[L.P_BDC] * gap ** p[L.P_BDE]
        vg = gap_voltage_v(td, p[L.P_VMAX], p[L.P_VARC], p[L.P_TON], p[L.P_TOFF])
        x0[L.X_VGF] = vg
        x0[L.X_DF] = p[L.P_KC] * (vg - p[L.P_VREF])
    return x0


@dataclass(frozen=True)
class KernelRun:
    """Raw kernel output: signal rows, final state, statistics and status."""

    out: np.ndarray
    x_end: np.ndarray
    stats: dict[str, int]
    status: int

    @property
    def message(self) -> str:
        return L.STATUS_MESSAGES[self.status]


def run_kernel(p: np.ndarray, duration_s: float, solver: SolverParams) -> KernelRun:
    """Run the compiled integrator on a packed parameter vector."""
    atol = solver.atol * np.asarray(L.STATE_SCALES)
    out = np.full((output_rows(duration_s, solver.output_interval_s), L.N_SIGNALS), np.nan)
    stats = np.zeros(L.N_STATS, dtype=np.int64)
    work = np.zeros((N_WORK, L.N_STATES))
    mode = np.zeros(L.N_MODES, dtype=np.int64)
    status = integrate(
        p, initial_state(p), duration_s, solver.output_interval_s, solver.rtol, atol, solver.max_step_s,
        int(solver.max_steps), out, stats, work, mode, np.zeros(L.N_CTRL), np.zeros((2, L.N_GUARDS)),
    )
    return KernelRun(out, work[0].copy(), dict(zip(L.STATS_NAMES, (int(s) for s in stats))), int(status))
