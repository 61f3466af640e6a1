"""PID with model-based compensation of the servo's nonlinearities: the PID of
:mod:`.pid`, plus a Coulomb/Stribeck friction feed-forward, a dead-zone inverse and a
backlash inverse, each switched on and off on its own; the sum is limited and clamped as
the PID's.

* Friction feed-forward (Armstrong-Hélouvry, Dupont & Canudas de Wit, *Automatica* 30(7),
  1994, sec. 5.2): the voltage that produces the friction torque in steady state,
  ``u_f = (R_a / K_t) T_f(omega) d``, with ``T_f = T_C + (T_S - T_C) exp(-(omega/omega_s)^2)``
  and the direction ``d = sgn(omega)`` while the motor turns faster than
  ``friction_speed_band_rad_s``, else the direction the PID asks for,
  ``sat(u_pid / friction_command_band_v)`` (so a stuck shaft gets the breakaway torque in the
  direction it must move). Values from the steady-state (Stribeck) curve of the plant's
  friction law, whichever ``friction.kind`` it is (``friction_from_model``), or the user's.
* Dead-zone inverse (Tao & Kokotović, *Adaptive Control of Systems with Actuator and Sensor
  Nonlinearities*, 1996, ch. 3): ``u + d sat(u / dead_zone_smoothing_v)``, which the dead
  band of half width ``d`` maps back to ``u`` wherever ``|u| >= smoothing``; the smoothing
  keeps the command continuous through zero. Width from the plant's block or the user's.

* Backlash inverse (Tao & Kokotović 1996, ch. 4, the switching inverse ``v = u_d + b d``
  that places the driving side on the flank in the direction ``d`` of the desired motion):
  applied to the error, with the gear's deflection ``phi = theta_m / n - theta_s`` measured
  by the motor encoder and the electrode's scale, ``e_c = e + r (b d - phi)`` (``r`` the
  lead over 2 pi). This is the error of a motor-side position loop whose reference carries
  the inverse, ``e_c = z0 - r (theta_m / n - b d) - z_ref``: in contact on the right flank
  ``phi = b d`` and ``e_c = e``; inside the gap the loop drives the motor across it at once.
  ``d = sat(e / backlash_direction_band_m)``, a smooth switch. Half width from the plant's
  block or the user's.

The controller measures the motor speed and angle (an encoder on the motor) and the
electrode position (a linear scale), as EDM axes have.

Each switch is a mode, as the plant's kinks are (:mod:`..servo_drive`): the regions of the
three unit saturations (backlash direction, friction command direction, dead-zone inverse)
and the friction's speed band, whose edge is a jump of the feed-forward. Inside a mode the
command is smooth, so that no step straddles a kink and the stiff solver's difference
Jacobian is the command's slope (with the static laws inside, the 0.5 s EDM run took 31 285
steps and rejected 12 407). A sampled controller applies the static laws at its samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from edmsim.compiler.jit import inline, jit
from edmsim.components.base import Guard, Mode, Signal, slots
from edmsim.components.controllers import pid
from edmsim.components.controllers.common import controller_component
from edmsim.components.controllers.filters import DERIVATIVE_FILTER_TIME
from edmsim.components.friction import FRICTION_LAWS
from edmsim.components.friction.stribeck import BREAKAWAY_TORQUE, COULOMB_TORQUE, STRIBECK_VELOCITY, check_breakaway
from edmsim.components.gear.common import HALF_WIDTH
from edmsim.components.nonlinearities import (
    SAT_ABOVE,
    SAT_BELOW,
    SAT_LINEAR,
    unit_saturation_across,
    unit_saturation_held,
    unit_saturation_margin,
    unit_saturation_region,
)
from edmsim.parameters.block import SAMPLE_PERIOD, ControllerParams, assumed, controller_kind, number, switch

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SystemParams

KIND = "compensated_pid"
"""The controller's ``controller.kind``: its name in the registry and in parameter files."""
LABEL = "compensated PID"
"""The controller's name in titles and tables."""


@dataclass(frozen=True, kw_only=True)
class CompensatedPIDParams(ControllerParams):
    """The PID's gains (defaults: the ``lee2016`` preset's) and the compensation switches.
    The given friction and dead-zone values are used only without ``..._from_model``."""

    kind: str = controller_kind(KIND)
    kp_v_per_m: float = number(ge=0, default=2.0e5, **pid.PROPORTIONAL_GAIN)
    ki_v_per_m_s: float = number(ge=0, default=2.0e4, **pid.INTEGRAL_GAIN)
    kd_v_s_per_m: float = number(ge=0, default=4.0e3, **pid.DERIVATIVE_GAIN)
    derivative_filter_time_s: float = number(gt=0, default=5.0e-4, **DERIVATIVE_FILTER_TIME)
    sample_period_s: float = number(ge=0, default=0.0, **SAMPLE_PERIOD)
    friction_feedforward: bool = switch(default=True, meaning="Friction feed-forward of the compensated PID on")
    friction_from_model: bool = switch(
        default=True,
        meaning="Friction feed-forward uses the plant's friction block (else the controller's values)",
    )
    coulomb_torque_nm: float = number(ge=0, default=0.0, **assumed(
        COULOMB_TORQUE, "friction.coulomb_torque_nm",
        "Coulomb torque the friction feed-forward assumes (without friction_from_model)",
    ))
    breakaway_torque_nm: float = number(ge=0, default=0.0, **assumed(
        BREAKAWAY_TORQUE, "friction.breakaway_torque_nm",
        "Breakaway torque the friction feed-forward assumes (without friction_from_model)",
    ))
    stribeck_velocity_rad_s: float = number(gt=0, default=1.0, **assumed(
        STRIBECK_VELOCITY, "friction.stribeck_velocity_rad_s",
        "Stribeck velocity the friction feed-forward assumes (without friction_from_model)",
    ))
    friction_speed_band_rad_s: float = number(
        gt=0, default=0.5, unit="rad/s", typical=(0.01, 10.0),
        meaning="Motor speed above which the feed-forward follows sgn(ω), below it the PID's direction",
        source="chosen: small against the Stribeck velocity and the no-load speed",
    )
    friction_command_band_v: float = number(
        gt=0, default=0.05, unit="V", typical=(1e-3, 1.0),
        meaning="PID command over which the feed-forward direction sat(u / band) goes from 0 to ±1",
        source="chosen: small against the dead band and the supply",
    )
    dead_zone_inverse: bool = switch(default=True, meaning="Dead-zone inverse of the compensated PID on")
    dead_zone_from_model: bool = switch(
        default=True,
        meaning="Dead-zone inverse uses the plant's dead-zone block (else the controller's width)",
    )
    dead_zone_half_width_v: float = number(
        ge=0, default=0.0, unit="V", typical=(0.01, 2.5),
        meaning="Dead-band half width the inverse assumes (without dead_zone_from_model)",
        source="as dead_zone.half_width_v",
    )
    dead_zone_smoothing_v: float = number(
        gt=0, default=0.01, unit="V", typical=(1e-4, 0.5),
        meaning="Smoothing of the dead-zone inverse through zero, d sat(u / smoothing)",
        source="chosen: small against the dead band",
    )
    backlash_inverse: bool = switch(default=True, meaning="Backlash inverse of the compensated PID on")
    backlash_from_model: bool = switch(
        default=True,
        meaning="Backlash inverse uses the plant's backlash block (else the controller's half width)",
    )
    backlash_half_width_rad: float = number(ge=0, default=0.0, **assumed(
        HALF_WIDTH, "backlash.half_width_rad", "Backlash half width the inverse assumes (without backlash_from_model)",
    ))
    backlash_direction_band_m: float = number(
        gt=0, default=1e-6, unit="m", typical=(1e-8, 1e-4),
        meaning="Error over which the backlash inverse's direction sat(e / band) goes from 0 to ±1",
        source="chosen: below the 10-50 µm working gap",
    )

    def _check(self) -> None:
        check_breakaway(self.section, self.coulomb_torque_nm, self.breakaway_torque_nm)


Params = CompensatedPIDParams

PARAMS = (
    *pid.PARAMS, "friction_on", "resistance_over_kt_ohm_a_per_nm", "coulomb_nm", "breakaway_nm", "stribeck_rad_s",
    "speed_band_rad_s", "command_band_v", "dead_zone_on", "dead_zone_v", "dead_zone_smoothing_v",
    "backlash_on", "backlash_half_width_rad", "screw_radius_m", "direction_band_m",
)
(FR_ON, R_OVER_KT, TC, TS, WS, W_BAND, U_BAND, DZ_ON, DZ, DZ_EPS, BL_ON, BL_B, SCREW_R, D_BAND) = slots(
    PARAMS, *PARAMS[len(pid.PARAMS):]
)


MODES = (
    *pid.MODES,
    Mode("backlash_direction", ("-1", "e / band", "+1")),
    Mode("friction_speed", ("turning -", "in the speed band", "turning +")),
    Mode("friction_command", ("-1", "u / band", "+1")),
    Mode("dead_zone_inverse", ("-d", "d u / smoothing", "+d")),
)
M_BL, M_FS, M_FC, M_DZ = slots(MODES, "backlash_direction", "friction_speed", "friction_command", "dead_zone_inverse")
GUARDS = (
    Guard("integrator", "clamp margin of the compensated command", same_surface=True),
    Guard("backlash_direction", "the error inside its region of the backlash direction band", same_surface=True,
          kink=True),
    Guard("friction_speed", "the motor speed inside its region of the friction speed band", same_surface=True),
    Guard("friction_command", "the PID sum inside its region of the friction command band", same_surface=True,
          kink=True),
    Guard("dead_zone_inverse", "the command inside its region of the dead-zone smoothing", same_surface=True,
          kink=True),
)
G_BL, G_FS, G_FC, G_DZ = slots(GUARDS, "backlash_direction", "friction_speed", "friction_command", "dead_zone_inverse")


def pack(params: SystemParams) -> dict[str, float]:
    c, fr, dz, m = params.controller, params.friction, params.dead_zone, params.motor
    assert isinstance(c, CompensatedPIDParams)
    if c.friction_from_model:  # the steady-state curve of the plant's friction law (nothing when it is off)
        on = fr.enabled
        tc, ts, ws = FRICTION_LAWS[fr.kind].steady_state(fr)
    else:
        on, tc, ts, ws = True, c.coulomb_torque_nm, c.breakaway_torque_nm, c.stribeck_velocity_rad_s
    width = (dz.half_width_v if dz.enabled else 0.0) if c.dead_zone_from_model else c.dead_zone_half_width_v
    bl = params.backlash
    gap = (bl.half_width_rad if bl.enabled else 0.0) if c.backlash_from_model else c.backlash_half_width_rad
    return {
        **pid.pack_gains(c, params),
        "friction_on": float(c.friction_feedforward and on),
        "resistance_over_kt_ohm_a_per_nm": m.armature_resistance_ohm / m.torque_constant_nm_per_a,
        "coulomb_nm": tc,
        "breakaway_nm": ts,
        "stribeck_rad_s": ws,
        "speed_band_rad_s": c.friction_speed_band_rad_s,
        "command_band_v": c.friction_command_band_v,
        "dead_zone_on": float(c.dead_zone_inverse),
        "dead_zone_v": width,
        "dead_zone_smoothing_v": c.dead_zone_smoothing_v,
        "backlash_on": float(c.backlash_inverse),
        "backlash_half_width_rad": gap,
        "screw_radius_m": params.drivetrain.lead_m / (2.0 * math.pi),
        "direction_band_m": c.backlash_direction_band_m,
    }


COMPONENT = controller_component(
    __name__, params=PARAMS, pack=pack, memory=pid.MEMORY, states=pid.STATES, modes=MODES, guards=GUARDS,
    inputs=("control_error_m", "motor_speed_rad_s", "backlash_deflection_rad"),
    signals=(
        Signal("compensation_v", "friction feed-forward and dead-zone inverse added to the PID"),
        Signal("backlash_correction_m", "backlash inverse added to the error, r (b d - phi)"),
    ),
)


@jit
def _correction(e, phi, p, region):
    """``r (b d - phi)`` with ``d = sat(e / band)`` in ``region``: the switching inverse on the error."""
    if p[BL_ON] < 0.5 or p[BL_B] == 0.0:
        return 0.0
    return p[SCREW_R] * (p[BL_B] * unit_saturation_held(e, p[D_BAND], region) - phi)


@jit
def backlash_correction(e, phi, p):
    """The backlash inverse's correction of the error (the static law)."""
    return _correction(e, phi, p, unit_saturation_region(e, p[D_BAND]))


@jit
def _friction_feedforward(u_pid, omega, p, speed_region, command_region):
    """``(R_a / K_t) T_f(omega) d``: ``d = sgn(omega)`` outside the speed band, ``sat(u_pid /
    band)`` inside it, in the given regions."""
    if p[FR_ON] < 0.5:
        return 0.0
    if speed_region == SAT_ABOVE:
        d = 1.0
    elif speed_region == SAT_BELOW:
        d = -1.0
    else:
        d = unit_saturation_held(u_pid, p[U_BAND], command_region)
    r = omega / p[WS]
    return p[R_OVER_KT] * (p[TC] + (p[TS] - p[TC]) * math.exp(-r * r)) * d


@jit
def _dead_zone_inverse(u, p, region):
    """``d sat(u / smoothing)`` in ``region``."""
    return p[DZ] * unit_saturation_held(u, p[DZ_EPS], region) if p[DZ_ON] > 0.5 else 0.0


@jit
def compensation(u_pid, omega, p):
    """The volts added to the PID sum ``u_pid`` at motor speed ``omega`` (the static law)."""
    u = u_pid + _friction_feedforward(
        u_pid, omega, p, unit_saturation_region(omega, p[W_BAND]), unit_saturation_region(u_pid, p[U_BAND])
    )
    return u + _dead_zone_inverse(u, p, unit_saturation_region(u, p[DZ_EPS])) - u_pid


@jit
def _with_friction(u_pid, omega, m, p):
    """The PID sum plus the friction feed-forward in the modes' regions: what the dead-zone
    inverse acts on."""
    return u_pid + _friction_feedforward(u_pid, omega, p, m[M_FS], m[M_FC])


@jit
def corrected_error(e, phi, m, p):
    """The error of the motor-side loop ``e + r (b d - phi)``: ``d`` in the mode's region when
    continuous, the static law when sampled (only the samples read it then)."""
    region = m[M_BL] if p[pid.TSAMP] == 0.0 else unit_saturation_region(e, p[D_BAND])
    return e + _correction(e, phi, p, region)


@jit
def total(x, m, c, p, e, omega):
    """The unlimited command: PID sum plus compensation, :func:`compensation` with the regions
    of the modes held (the held value when sampled)."""
    u = pid.unlimited(x, c, p, e)
    if p[pid.TSAMP] > 0.0:
        return u
    u = _with_friction(u, omega, m, p)
    return u + _dead_zone_inverse(u, p, m[M_DZ])


@jit
def outputs(t, x, m, c, p, e, omega, phi):
    return (pid.limit(total(x, m, c, p, corrected_error(e, phi, m, p), omega), p),)


@jit
def derivatives(t, x, m, c, p, e, omega, phi, dx):
    pid.derivatives(t, x, m, c, p, corrected_error(e, phi, m, p), dx)


@jit
def guards(t, x, m, c, p, e, omega, phi, g):
    """The clamp, and (continuous only) the distance of each switched quantity inside its region."""
    ec = corrected_error(e, phi, m, p)
    u_pid = pid.unlimited(x, c, p, ec)  # the held command when sampled
    for k in (G_BL, G_FS, G_FC, G_DZ):
        g[k] = 1.0
    if p[pid.TSAMP] > 0.0:
        pid.clamp_guard(x, m, c, p, ec, u_pid, g)
        return
    u = _with_friction(u_pid, omega, m, p)
    pid.clamp_guard(x, m, c, p, ec, u + _dead_zone_inverse(u, p, m[M_DZ]), g)  # total(), from its parts
    if p[BL_ON] > 0.5 and p[BL_B] != 0.0:
        g[G_BL] = unit_saturation_margin(e, p[D_BAND], m[M_BL])
    if p[FR_ON] > 0.5:
        g[G_FS] = unit_saturation_margin(omega, p[W_BAND], m[M_FS])
        if m[M_FS] == SAT_LINEAR:
            g[G_FC] = unit_saturation_margin(u_pid, p[U_BAND], m[M_FC])
    if p[DZ_ON] > 0.5 and p[DZ] != 0.0:
        g[G_DZ] = unit_saturation_margin(u, p[DZ_EPS], m[M_DZ])


@jit
def transition(k, t, x, m, c, p, e, omega, phi):
    """The clamp, or the region being crossed; entering the speed band picks the command's region."""
    ec = corrected_error(e, phi, m, p)
    u_pid = pid.unlimited(x, c, p, ec)
    if k == 0:
        pid.transition(k, t, x, m, c, p, ec)
    elif k == G_BL:
        m[M_BL] = unit_saturation_across(e, p[D_BAND], m[M_BL])
    elif k == G_FS:
        m[M_FS] = unit_saturation_across(omega, p[W_BAND], m[M_FS])
        m[M_FC] = unit_saturation_region(u_pid, p[U_BAND])
    elif k == G_FC:
        m[M_FC] = unit_saturation_across(u_pid, p[U_BAND], m[M_FC])
    else:
        m[M_DZ] = unit_saturation_across(_with_friction(u_pid, omega, m, p), p[DZ_EPS], m[M_DZ])


@jit
def _sampled_compensation(c, p, e, omega):
    """Compensation for the PID sum the next sample will form (its integral and derivative
    memory as they stand, which the sample then updates)."""
    ts = p[pid.TSAMP]
    der = (p[pid.TF] * c[pid.C_DER] + p[pid.KD] * (e - c[pid.C_EPREV])) / (p[pid.TF] + ts)
    return compensation(p[pid.KP] * e + c[pid.C_INT] + der, omega, p)


@jit
def sample(t, x, m, c, p, e, omega, phi):
    ec = corrected_error(e, phi, m, p)
    pid.sample_with(t, c, p, ec, _sampled_compensation(c, p, ec, omega))


@jit
def start(x, p, e, omega, phi):
    pid.start(x, p, e + backlash_correction(e, phi, p))


@jit
def initialise(t, x, m, c, p, e, omega, phi):
    """The PID's start, and each region from the quantity it switches on."""
    ec = e + backlash_correction(e, phi, p)
    c[pid.C_EPREV] = ec
    pid.initialise_with(t, m, c, p, ec, _sampled_compensation(c, p, ec, omega))
    m[M_BL] = unit_saturation_region(e, p[D_BAND])
    u_pid = pid.unlimited(x, c, p, ec)
    m[M_FS] = unit_saturation_region(omega, p[W_BAND])
    m[M_FC] = unit_saturation_region(u_pid, p[U_BAND])
    m[M_DZ] = unit_saturation_region(_with_friction(u_pid, omega, m, p), p[DZ_EPS])


@inline
def record(t, x, m, c, p, e, omega, phi, row):
    ec = corrected_error(e, phi, m, p)
    row[1] = ec - e
    row[0] = 0.0 if p[pid.TSAMP] > 0.0 else total(x, m, c, p, ec, omega) - pid.unlimited(x, c, p, ec)
