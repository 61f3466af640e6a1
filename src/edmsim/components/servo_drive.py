"""The servo drive, the plant's mechanical body: DC motor (eqs. 1-2) driven by the terminal
voltage ``motor_voltage_v`` of the :mod:`amplifier <edmsim.components.amplifier>`, shaft
friction (eq. 3: viscous, Coulomb, stiction, Stribeck), gear with backlash (Fig. 6b, its
contact law chosen by ``backlash.kind``), lead screw and ram (optionally with its weight and
a Coulomb guideway friction), and the workpiece as an end stop: the input
``stop_position_m`` is the electrode position ``z`` at which the (worn) electrode tip
touches the workpiece, the surface ``w`` less the electrode's worn length (the EDM process
provides it).

Vertical axis (optional, ``drivetrain.gravity_acceleration_m_s2 > 0``): the ram's weight
``m g`` pulls the electrode towards the workpiece, a torque ``m g p / 2 pi`` at the screw
that aids positive rotation, so holding the ram still takes ``m g p / (2 pi n)`` at the
motor. Guideway friction (``drivetrain.guideway_friction_n > 0``): a Coulomb force on the
ram, ``F p / 2 pi`` at the screw, with a true stuck state while the screw-side torque stays
below it; on a rigid drive it adds ``F p / (2 pi n)`` to the motor's dry friction.

Motor, gear, screw and ram are one component because their stuck states and rigid contacts
couple them: a rigid gear or a rigid contact makes them one body, and a stuck shaft or
guideway holds its side against the torque the gear passes on. The static laws it uses (the
friction curve) are the functions of :mod:`edmsim.components.nonlinearities`.
The shaft friction law is chosen by ``friction.kind`` (:mod:`edmsim.components.friction`):
the Karnopp law's stick-slip modes are this component's (they reset and hold the body's
speed), packed from the law's ``body_friction``; a law with a state of its own (LuGre) is a
component beside this one, whose torque arrives on the input ``friction_torque_nm`` and
joins ``T_f`` in every mode that moves the shaft. The gear contact law is chosen by
``backlash.kind`` (:mod:`edmsim.components.gear`), packed from the law's ``body_contact``:
``"elastic"`` (the Kelvin-Voigt contact below) or ``"ideal"`` (rigid contact: an impact at a
flank resets both speeds to their common one, and in contact the bodies move as one, as the
rigid gear does, until the constraint torque would pull; :mod:`edmsim.components.gear.ideal`).

Every jump of the dynamics is a mode change: the slip direction or the stuck state, the
backlash gap or a contact side, the electrode free or on the workpiece (the amplifier's
kinks are the amplifier's modes), and the contact's pushing-only clip: a flank still
overlapped whose Kelvin-Voigt force ``k (phi - b) + c dphi/dt`` would pull is *unloaded*
(no torque) until that force pushes again. Inside a mode the right-hand side is smooth, so
that the Rodas4 Jacobian's difference quotients never straddle the clip (they did while a
separating gear held a nearly zero force, and Rodas4 then needed sub-microsecond steps).
Electrode position
``z = z0 - (p / 2 pi) theta_screw``: positive rotation feeds towards the workpiece.

With the terminal voltage ``v`` (the amplifier's output) and the screw-side load inertia
``J_L = J_s + m (p / 2 pi)^2``: the paper's armature circuit (1), rotor (2) and friction (3)
(its viscous part ``B_m omega_m`` written in (2), its Coulomb part with a Stribeck curve from
the breakaway torque), and the lead-screw load of Fig. 6a, for which the paper writes no
equation (Newton's second law):

.. math::

    L_a \\frac{di}{dt} = v - R_a i - K_e \\omega_m \\qquad \\text{(1)}

    J_m \\frac{d\\omega_m}{dt} = K_t i - B_m \\omega_m - T_f - \\frac{T_c}{n} \\qquad \\text{(2)}

    T_f = \\operatorname{sgn}(\\omega_m) \\left(T_C + (T_S - T_C)
    e^{-(\\omega_m / \\omega_s)^2}\\right) \\qquad \\text{(3)}

    J_L \\frac{d\\omega_s}{dt} = T_c - B_s \\omega_s \\qquad \\text{(Fig. 6a)}

where ``T_c = max(0, k (phi - b) + c dphi/dt)`` on the positive flank (mirrored on the
negative one, 0 in the gap) is the gear contact torque at the screw, ``phi = theta_m / n -
theta_s``. Without backlash the gear is rigid and the two bodies are one:
``(J_m + J_L / n^2) domega_m/dt = K_t i - (B_m + B_s / n^2) omega_m - T_f``. A stuck shaft
(``|K_t i - T_c / n| < T_S`` at rest) has ``domega_m/dt = 0`` exactly.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from edmsim.compiler.jit import inline, jit
from edmsim.components.base import Component, Guard, Input, Mode, Signal, State, slots
from edmsim.components.friction import FRICTION_LAWS
from edmsim.components.gear import GEAR_LAWS
from edmsim.components.nonlinearities import kinetic_friction_nm

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SystemParams

PARAMS = (
    "armature_resistance_ohm", "armature_inductance_h", "torque_constant_nm_per_a", "back_emf_constant_v_s_per_rad",
    "rotor_inertia_kg_m2", "viscous_friction_nm_s_per_rad",
    "coulomb_torque_nm", "breakaway_torque_nm", "stribeck_on", "stribeck_velocity_rad_s",
    "backlash_on", "backlash_half_width_rad", "contact_stiffness_nm_per_rad", "contact_damping_nm_s_per_rad",
    "rigid_contact",
    "gear_ratio", "screw_inertia_kg_m2", "screw_viscous_friction_nm_s_per_rad", "screw_radius_m", "ram_mass_kg",
    "gravity_torque_nm", "guideway_torque_nm", "initial_electrode_position_m",
)
(
    RA, LA, KT, KE, JM, BM, TC, TS, STRIBECK_ON, WS_STRIBECK,
    BL_ON, BL_B, BL_K, BL_C, RIGID_CONTACT, N, JS, BS, R, MASS, TG, TGW, Z0,
) = slots(PARAMS, *PARAMS)

STATES = (
    State("current_a", "armature current"),
    State("motor_speed_rad_s", "motor speed"),
    State("motor_angle_rad", "motor angle"),
    State("screw_speed_rad_s", "lead-screw speed"),
    State("screw_angle_rad", "lead-screw angle"),
    State("electrical_energy_j", "electrical input energy", quadrature=True),
    State("copper_loss_j", "copper loss", quadrature=True),
    State("friction_loss_j", "friction loss (motor and screw, viscous and dry)", quadrature=True),
    State("contact_loss_j", "backlash contact damping loss", quadrature=True),
    State("impact_loss_j", "energy removed by velocity resets (end-stop impact, sticking)", quadrature=True),
)
I, WM, THM, WS, THS, EIN, ECU, EFR, ECT, EIMP = slots(STATES, *(s.name for s in STATES))  # noqa: E741 - armature current

MODES = (
    Mode("friction", ("free", "sliding +", "sliding -", "stuck")),
    Mode("backlash", ("rigid", "gap", "contact +", "contact -", "unloaded +", "unloaded -")),
    Mode("stop", ("no workpiece", "gap open", "on the workpiece")),
    Mode("guideway", ("free", "sliding +", "sliding -", "stuck")),
)
M_FRICTION, M_BACKLASH, M_STOP, M_GUIDE = slots(MODES, "friction", "backlash", "stop", "guideway")
FR_FREE, FR_POS, FR_NEG, FR_STUCK = 0, 1, 2, 3
BL_RIGID, BL_GAP, BL_POS, BL_NEG, BL_UNLOADED_POS, BL_UNLOADED_NEG = 0, 1, 2, 3, 4, 5
ST_NONE, ST_FREE, ST_BLOCKED = 0, 1, 2

GUARDS = (
    Guard("friction", "slip speed (sliding) or breakaway margin (stuck)"),
    Guard("backlash_pos", "positive flank of the backlash gap", same_surface=True),
    Guard("backlash_neg", "negative flank of the backlash gap", same_surface=True),
    Guard("contact_force", "pushing force of the gear contact (loaded) or the force it lacks to push (unloaded)",
          same_surface=True, kink=True),
    Guard("stop", "gap (free) or pushing force (on the workpiece)"),
    Guard("guideway", "screw slip speed (sliding) or guideway breakaway margin (stuck)"),
)
N_GUARDS = len(GUARDS)
G_FRICTION, G_BACKLASH_POS, G_BACKLASH_NEG, G_CONTACT, G_STOP, G_GUIDE = slots(
    GUARDS, "friction", "backlash_pos", "backlash_neg", "contact_force", "stop", "guideway"
)

SIGNALS = (
    Signal("current_a", "armature current", state="current_a"),
    Signal("motor_speed_rad_s", "motor speed", state="motor_speed_rad_s"),
    Signal("motor_angle_rad", "motor angle", state="motor_angle_rad"),
    Signal("screw_speed_rad_s", "lead-screw speed", state="screw_speed_rad_s"),
    Signal("electrode_position_m", "electrode position z", state="screw_angle_rad"),
    Signal("electrode_velocity_m_s", "electrode velocity dz/dt", state="screw_speed_rad_s"),
    Signal("electrical_energy_j", "electrical input energy", state="electrical_energy_j"),
    Signal("copper_loss_j", "copper loss", state="copper_loss_j"),
    Signal("friction_loss_j", "friction loss", state="friction_loss_j"),
    Signal("contact_loss_j", "backlash contact loss", state="contact_loss_j"),
    Signal("impact_loss_j", "energy lost at velocity resets", state="impact_loss_j"),
    Signal("kinetic_energy_j", "kinetic energy"),
    Signal("magnetic_energy_j", "magnetic energy", state="current_a"),
    Signal("elastic_energy_j", "elastic energy in the gear contact"),
    Signal("potential_energy_j", "potential energy of the ram's weight, from the start",
           state="screw_angle_rad"),
    Signal("friction_mode", "0 free, 1 sliding +, 2 sliding -, 3 stuck"),
    Signal("backlash_mode", "0 rigid, 1 gap, 2 contact +, 3 contact -, 4 unloaded +, 5 unloaded -"),
    Signal("stop_mode", "0 no workpiece, 1 gap open, 2 on the workpiece"),
    Signal("guideway_mode", "0 free, 1 sliding +, 2 sliding -, 3 stuck"),
    Signal("short_circuit_time_s", "time on the workpiece so far, between the located contact and release instants"),
)
(
    S_I, S_WM, S_THM, S_WS, S_Z, S_VZ, S_EIN, S_ECU, S_EFR, S_ECT, S_EIMP, S_EKIN, S_EMAG, S_EEL,
    S_EPOT, S_FMODE, S_BMODE, S_SMODE, S_GMODE, S_SHORT,
) = slots(SIGNALS, *(s.name for s in SIGNALS))

MEMORY = ("blocked_since_s", "blocked_time_s")
"""The instant the electrode last came to rest on the workpiece, and its time there before that instant."""
C_SINCE, C_BLOCKED = slots(MEMORY, *MEMORY)


def pack(params: SystemParams) -> dict[str, float]:
    """Parameter slots (switched-off blocks packed as off; the stick-slip friction from the
    friction law's ``body_friction``, the gear slots from the gear law's ``body_contact``)."""
    m, fr, bl, dt = params.motor, params.friction, params.backlash, params.drivetrain
    return {
        "armature_resistance_ohm": m.armature_resistance_ohm,
        "armature_inductance_h": m.armature_inductance_h,
        "torque_constant_nm_per_a": m.torque_constant_nm_per_a,
        "back_emf_constant_v_s_per_rad": m.back_emf_constant_v_s_per_rad,
        "rotor_inertia_kg_m2": m.rotor_inertia_kg_m2,
        "viscous_friction_nm_s_per_rad": m.viscous_friction_nm_s_per_rad,
        **dict(zip(("coulomb_torque_nm", "breakaway_torque_nm", "stribeck_on", "stribeck_velocity_rad_s"),
                   FRICTION_LAWS[fr.kind].body_friction(fr), strict=True)),
        **dict(zip(("backlash_on", "backlash_half_width_rad", "contact_stiffness_nm_per_rad",
                    "contact_damping_nm_s_per_rad", "rigid_contact"),
                   GEAR_LAWS[bl.kind].body_contact(bl), strict=True)),
        "gear_ratio": dt.gear_ratio,
        "screw_inertia_kg_m2": dt.screw_inertia_kg_m2,
        "screw_viscous_friction_nm_s_per_rad": dt.screw_viscous_friction_nm_s_per_rad,
        "screw_radius_m": dt.lead_m / (2.0 * math.pi),
        "ram_mass_kg": dt.ram_mass_kg,
        "gravity_torque_nm": dt.ram_mass_kg * dt.gravity_acceleration_m_s2 * dt.lead_m / (2.0 * math.pi),
        "guideway_torque_nm": dt.guideway_friction_n * dt.lead_m / (2.0 * math.pi),
        "initial_electrode_position_m": params.experiment.initial_electrode_position_m,
    }


COMPONENT = Component(
    name="servo_drive",
    module=__name__,
    params=PARAMS,
    pack=pack,
    states=STATES,
    modes=MODES,
    guards=GUARDS,
    memory=MEMORY,
    inputs=(Input("motor_voltage_v"), Input("stop_position_m", default=-math.inf),
            Input("friction_torque_nm", default=0.0)),
    outputs=("electrode_position_m", "electrode_velocity_m_s", "on_workpiece", "motor_speed_rad_s",
             "backlash_deflection_rad"),
    signals=SIGNALS,
)


# --- physics ---------------------------------------------------------------------------------
@jit
def electrode_position(x, p):
    """Electrode position ``z = z0 - (p / 2 pi) theta_screw`` (positive rotation feeds down)."""
    return position_at(x[THS], p)


@inline
def position_at(theta_screw, p):
    """The electrode position at the screw angle ``theta_screw``: ``z0 - (p / 2 pi) theta_screw``."""
    return p[Z0] - p[R] * theta_screw


@jit
def electrode_velocity(omega_screw, p):
    """Electrode velocity ``dz/dt = -(p / 2 pi) omega_screw``."""
    return -p[R] * omega_screw


@jit
def magnetic_energy(current, p):
    """Energy in the armature inductance, ``L_a i^2 / 2``."""
    return 0.5 * p[LA] * current**2


@jit
def potential_energy(theta_screw, p):
    """Potential energy of the ram's weight from the start, ``-T_g theta_screw`` (its torque at the screw)."""
    return -p[TG] * theta_screw


@jit
def one_body(m, p):
    """True while motor, gear, screw and ram move as one body: a rigid gear, or a flank of the
    ideal (rigid-contact) gear law in contact."""
    return m[M_BACKLASH] == BL_RIGID or (p[RIGID_CONTACT] > 0.5 and m[M_BACKLASH] in (BL_POS, BL_NEG))


@jit
def overlapped(m):
    """True while a flank is overlapped (loaded or unloaded contact)."""
    return m[M_BACKLASH] >= BL_POS


@jit
def contact_force(x, m, p):
    """The Kelvin-Voigt torque ``k (phi -+ b) + c dphi/dt`` of the overlapped flank (Fig. 6b,
    unclipped) and that flank's deflection."""
    phi = x[THM] / p[N] - x[THS]
    flank = p[BL_B] if m[M_BACKLASH] in (BL_POS, BL_UNLOADED_POS) else -p[BL_B]
    defl = phi - flank
    return p[BL_K] * defl + p[BL_C] * (x[WM] / p[N] - x[WS]), defl


@jit
def contact_torque(x, m, p):
    """Gear contact torque at the screw and the loss power of the contact (pushing-only
    Kelvin-Voigt): the flank's force while loaded, none while unloaded, where the elastic
    energy ``k defl^2 / 2`` that the separating flank gives up is lost."""
    if not overlapped(m):
        return 0.0, 0.0
    force, defl = contact_force(x, m, p)
    dphi = x[WM] / p[N] - x[WS]
    tc = force if m[M_BACKLASH] in (BL_POS, BL_NEG) else 0.0
    return tc, tc * dphi - p[BL_K] * defl * dphi


@jit
def load_inertia(p):
    """Inertia at the screw: ``J_screw + m (p / 2 pi)^2``."""
    return p[JS] + p[MASS] * p[R] * p[R]


@jit
def applied_motor_torque(x, m, p):
    """Torque on the motor shaft other than its own friction (at rest): ``Kt i - T_c / n``;
    on one body (:func:`one_body`) ``Kt i + T_g / n``, the ram's weight included."""
    if one_body(m, p):
        return p[KT] * x[I] + p[TG] / p[N]
    return p[KT] * x[I] - contact_torque(x, m, p)[0] / p[N]


@jit
def applied_screw_torque(x, m, p):
    """Torque on the screw other than its own friction (at rest, with backlash): ``T_c + T_g``."""
    return contact_torque(x, m, p)[0] + p[TG]


@jit
def motor_breakaway(m, p):
    """Dry friction the motor shaft holds at rest: its breakaway torque, plus the guideway's
    ``F p / (2 pi n)`` on one body (:func:`one_body`)."""
    return p[TS] + p[TGW] / p[N] if one_body(m, p) else p[TS]


@jit
def kinetic_energy(x, m, p):
    """Kinetic energy of motor, screw and ram (one body without backlash or in rigid contact)."""
    if one_body(m, p):
        jeq = p[JM] + load_inertia(p) / (p[N] * p[N])
        return 0.5 * jeq * x[WM] ** 2
    return 0.5 * p[JM] * x[WM] ** 2 + 0.5 * load_inertia(p) * x[WS] ** 2


@jit
def shaft_friction(x, m, p, t_law):
    """The motor shaft's friction torque other than viscous: the sliding friction of eq. (3)
    with the slip direction of the mode, plus a law's own torque ``t_law`` (LuGre; 0 for
    Karnopp), plus on one body the guideway's ``F p / (2 pi n)``."""
    fm = m[M_FRICTION]
    tf = t_law
    if fm in (FR_POS, FR_NEG):
        s = 1.0 if fm == FR_POS else -1.0
        tf += kinetic_friction_nm(x[WM], s, p[TC], p[TS], p[STRIBECK_ON] > 0.5, p[WS_STRIBECK])
        if one_body(m, p):
            tf += s * p[TGW] / p[N]  # the guideway, through the rigid screw and gear
    return tf


@jit
def one_body_acceleration(x, m, p, tf):
    """(2) of one body, motor + load reflected through the gear: ``domega_m/dt`` (0 while the
    shaft sticks or the electrode rests on the workpiece)."""
    if m[M_FRICTION] == FR_STUCK or m[M_STOP] == ST_BLOCKED:
        return 0.0
    n = p[N]
    jeq = p[JM] + load_inertia(p) / (n * n)
    return (p[KT] * x[I] - (p[BM] + p[BS] / (n * n)) * x[WM] - tf + p[TG] / n) / jeq


@jit
def constraint_torque(x, m, p, t_law):
    """The torque a rigid contact transmits to the screw while the bodies move as one, from
    the screw's equation of motion (Fig. 6a, the module docstring): ``T_c = J_L domega_s/dt
    + B_s omega_s - T_g`` with ``omega_s = omega_m / n`` (the guideway is refused with the
    ideal law)."""
    n = p[N]
    dwm = one_body_acceleration(x, m, p, shaft_friction(x, m, p, t_law))
    return load_inertia(p) * dwm / n + p[BS] * x[WM] / n - p[TG]


@jit
def outputs(t, x, m, c, p):
    """Electrode position and velocity; 1.0 while the electrode is on the workpiece; motor
    speed; the gear's deflection ``theta_m / n - theta_s`` (the motor's lead over the screw)."""
    phi = 0.0 if m[M_BACKLASH] == BL_RIGID else x[THM] / p[N] - x[THS]
    return electrode_position(x, p), electrode_velocity(x[WS], p), 1.0 if m[M_STOP] == ST_BLOCKED else 0.0, x[WM], phi


@inline
def derivatives(t, x, m, c, p, v, w, t_law, dx):
    """Eqs. (1)-(3) and the drivetrain in the current mode, with the energy accounts; ``t_law``
    is the friction law's own torque on the motor shaft (the input ``friction_torque_nm``)."""
    i = x[I]
    wm = x[WM]
    n = p[N]
    fm = m[M_FRICTION]
    # (1) armature circuit
    dx[I] = (v - p[RA] * i - p[KE] * wm) / p[LA]
    # (3) sliding friction with the slip direction of the mode, plus a law's own torque
    tf = shaft_friction(x, m, p, t_law)
    blocked = m[M_STOP] == ST_BLOCKED
    jl = load_inertia(p)
    pct = 0.0
    tf_screw = 0.0
    if one_body(m, p):
        # (2) one body: motor + load reflected through the gear (rigid gear or rigid contact)
        ws = wm / n
        dwm = one_body_acceleration(x, m, p, tf)
        dx[WM] = dwm
        dx[THM] = wm
        dx[WS] = dwm / n
        dx[THS] = ws
    else:
        # (2) two bodies coupled through the backlash contact
        ws = x[WS]
        tc, pct = contact_torque(x, m, p)
        gm = m[M_GUIDE]
        tg = 0.0
        if gm in (FR_POS, FR_NEG):
            tg = p[TGW] if gm == FR_POS else -p[TGW]
        dx[WM] = 0.0 if fm == FR_STUCK else (p[KT] * i - p[BM] * wm - tf - tc / n) / p[JM]
        dx[THM] = wm
        dx[WS] = 0.0 if blocked or gm == FR_STUCK else (tc - p[BS] * ws - tg + p[TG]) / jl
        dx[THS] = ws
        tf_screw = tg
    dx[EIN] = v * i
    dx[ECU] = p[RA] * i * i
    dx[EFR] = (p[BM] * wm + tf) * wm + (p[BS] * ws + tf_screw) * ws
    dx[ECT] = pct
    dx[EIMP] = 0.0


@inline
def guards(t, x, m, c, p, v, w, t_law, g):
    """Slip speed or breakaway margin, backlash flanks, gap or pushing force."""
    for k in range(N_GUARDS):
        g[k] = 1.0
    fm = m[M_FRICTION]
    as_one_body = one_body(m, p)
    blocked = m[M_STOP] == ST_BLOCKED
    if fm == FR_POS:
        g[G_FRICTION] = x[WM]
    elif fm == FR_NEG:
        g[G_FRICTION] = -x[WM]
    elif fm == FR_STUCK and not (as_one_body and blocked):
        g[G_FRICTION] = motor_breakaway(m, p) - abs(applied_motor_torque(x, m, p))
    gm = m[M_GUIDE]
    if gm == FR_POS:
        g[G_GUIDE] = x[WS]
    elif gm == FR_NEG:
        g[G_GUIDE] = -x[WS]
    elif gm == FR_STUCK and not blocked:
        g[G_GUIDE] = p[TGW] - abs(applied_screw_torque(x, m, p))
    if as_one_body and m[M_BACKLASH] != BL_RIGID and not blocked:  # rigid contact: the force that pushes the flank
        push = -p[TG] if fm == FR_STUCK else constraint_torque(x, m, p, t_law)
        g[G_CONTACT] = push if m[M_BACKLASH] == BL_POS else -push
    if not as_one_body:
        phi = x[THM] / p[N] - x[THS]
        bm = m[M_BACKLASH]
        if bm == BL_GAP:
            g[G_BACKLASH_POS] = p[BL_B] - phi
            g[G_BACKLASH_NEG] = phi + p[BL_B]
        elif bm in (BL_POS, BL_UNLOADED_POS):
            g[G_BACKLASH_POS] = phi - p[BL_B]
        else:
            g[G_BACKLASH_NEG] = -(phi + p[BL_B])
        if bm >= BL_POS:  # loaded: the force that pushes the flank; unloaded: the force it lacks to push
            push = contact_force(x, m, p)[0]
            if bm in (BL_NEG, BL_UNLOADED_NEG):
                push = -push
            g[G_CONTACT] = push if bm <= BL_NEG else -push
    if m[M_STOP] == ST_FREE:
        g[G_STOP] = electrode_position(x, p) - w
    elif blocked:
        g[G_STOP] = applied_motor_torque(x, m, p) if as_one_body else applied_screw_torque(x, m, p)


@jit
def _stop_shaft(x, m, p, motor, screw):
    """Set speeds to zero; the kinetic energy removed goes to the reset-loss account."""
    before = kinetic_energy(x, m, p)
    if one_body(m, p):
        x[WM] = 0.0
        x[WS] = 0.0
    else:
        if motor:
            x[WM] = 0.0
        if screw:
            x[WS] = 0.0
    x[EIMP] += before - kinetic_energy(x, m, p)


@jit
def _touch(x, p, w):
    """Put the electrode exactly on the workpiece surface (gap 0, never below): the located
    contact is off by rounding, and a gap of -1e-17 m would re-trigger contact at release."""
    x[THS] = (p[Z0] - w) / p[R]
    while electrode_position(x, p) - w < 0.0:
        x[THS] = np.nextafter(x[THS], -np.inf)


@jit
def _leave_workpiece(t, m, c):
    """The electrode leaves the workpiece: the stop is free again, and the time on the
    workpiece since it came to rest joins the time there before."""
    m[M_STOP] = ST_FREE
    c[C_BLOCKED] += t - c[C_SINCE]


@jit
def _impact(t, x, m, c, p, flank):
    """A flank of the rigid contact closes: a perfectly inelastic impact that conserves the
    angular momentum reflected to the motor, ``J_m omega_m + (J_L / n) omega_s``, and leaves
    both bodies at the common speed ``omega_m = n omega_s`` (:mod:`edmsim.components.gear.ideal`);
    the kinetic energy lost goes to the reset-loss account. On the workpiece the positive
    flank pushes the screw into it, so the motor stops dead; the negative one pulls the
    electrode off it. A sliding shaft takes the sign of its new speed (stuck if it is zero)."""
    before = kinetic_energy(x, m, p)
    n, jl = p[N], load_inertia(p)
    common = (p[JM] * x[WM] + jl / n * x[WS]) / (p[JM] + jl / (n * n))
    if m[M_STOP] == ST_BLOCKED:
        if flank == BL_POS:
            common = 0.0
        else:
            _leave_workpiece(t, m, c)
    x[WM] = common
    x[WS] = common / n
    m[M_BACKLASH] = flank
    x[EIMP] += before - kinetic_energy(x, m, p)
    if m[M_FRICTION] != FR_FREE:
        m[M_FRICTION] = FR_STUCK if common == 0.0 else (FR_POS if common > 0.0 else FR_NEG)


@jit
def _release(x, m, p):
    """The rigid contact's flank stops pushing: the bodies part into the gap, the screw put
    exactly inside it (the located instant is off by rounding, and a flank guard of -1e-19
    would close the flank again); with no play the other flank takes over."""
    if p[BL_B] == 0.0:
        m[M_BACKLASH] = BL_NEG if m[M_BACKLASH] == BL_POS else BL_POS
        return
    up = m[M_BACKLASH] == BL_NEG  # leaving the negative flank: phi must rise above -b
    m[M_BACKLASH] = BL_GAP
    while (p[BL_B] - (x[THM] / p[N] - x[THS]) < 0.0) if not up else (x[THM] / p[N] - x[THS] + p[BL_B] < 0.0):
        x[THS] = np.nextafter(x[THS], np.inf if not up else -np.inf)


@jit
def transition(k, t, x, m, c, p, v, w, t_law):
    """The mode change of guard ``k`` at a located crossing, with its state resets."""
    if k == G_FRICTION:
        fm = m[M_FRICTION]
        if fm in (FR_POS, FR_NEG):
            _stop_shaft(x, m, p, True, False)
            ta = applied_motor_torque(x, m, p)
            if abs(ta) <= motor_breakaway(m, p):
                m[M_FRICTION] = FR_STUCK
            else:
                m[M_FRICTION] = FR_POS if ta > 0.0 else FR_NEG
        else:  # breakaway from stuck
            m[M_FRICTION] = FR_POS if applied_motor_torque(x, m, p) > 0.0 else FR_NEG
    elif k == G_GUIDE:
        if m[M_GUIDE] in (FR_POS, FR_NEG):
            _stop_shaft(x, m, p, False, True)
            ta = applied_screw_torque(x, m, p)
            if abs(ta) <= p[TGW]:
                m[M_GUIDE] = FR_STUCK
            else:
                m[M_GUIDE] = FR_POS if ta > 0.0 else FR_NEG
        else:
            m[M_GUIDE] = FR_POS if applied_screw_torque(x, m, p) > 0.0 else FR_NEG
    elif k == G_BACKLASH_POS:
        if p[RIGID_CONTACT] > 0.5:
            _impact(t, x, m, c, p, BL_POS)
        else:
            m[M_BACKLASH] = BL_POS if m[M_BACKLASH] == BL_GAP else BL_GAP
    elif k == G_BACKLASH_NEG:
        if p[RIGID_CONTACT] > 0.5:
            _impact(t, x, m, c, p, BL_NEG)
        else:
            m[M_BACKLASH] = BL_NEG if m[M_BACKLASH] == BL_GAP else BL_GAP
    elif k == G_CONTACT:
        bm = m[M_BACKLASH]  # a flank loses or regains its load: contact +- <-> unloaded +-
        if p[RIGID_CONTACT] > 0.5:
            _release(x, m, p)
        else:
            m[M_BACKLASH] = bm + (BL_UNLOADED_POS - BL_POS) if bm <= BL_NEG else bm - (BL_UNLOADED_POS - BL_POS)
    elif k == G_STOP:
        if m[M_STOP] == ST_FREE:  # electrode reaches the workpiece: inelastic stop
            if p[RIGID_CONTACT] > 0.5 and m[M_BACKLASH] == BL_NEG:
                m[M_BACKLASH] = BL_GAP  # the motor, held back by the screw, runs on into the gap
            _stop_shaft(x, m, p, False, True)
            _touch(x, p, w)
            m[M_STOP] = ST_BLOCKED
            c[C_SINCE] = t
            if one_body(m, p) and m[M_FRICTION] != FR_FREE:
                m[M_FRICTION] = FR_STUCK
            if m[M_GUIDE] != FR_FREE:
                m[M_GUIDE] = FR_STUCK
        else:
            _leave_workpiece(t, m, c)


@jit
def initialise(t, x, m, c, p, v, w, t_law):
    """A shaft at rest with dry friction starts stuck (on a rigid drive the guideway's counts
    as the motor's); the gear in the middle of its backlash; with backlash the screw has its
    own guideway mode; the stop free when there is a workpiece (a finite surface position),
    with no time on it yet. A rigid contact without play starts on its positive flank (the
    release hands over to the other one if that one pushes)."""
    m[M_BACKLASH] = (BL_POS if p[RIGID_CONTACT] > 0.5 and p[BL_B] == 0.0 else BL_GAP) if p[BL_ON] > 0.5 else BL_RIGID
    if motor_breakaway(m, p) > 0.0:
        m[M_FRICTION] = FR_STUCK if x[WM] == 0.0 else (FR_POS if x[WM] > 0.0 else FR_NEG)
    else:
        m[M_FRICTION] = FR_FREE
    if p[TGW] > 0.0 and m[M_BACKLASH] != BL_RIGID:
        m[M_GUIDE] = FR_STUCK if x[WS] == 0.0 else (FR_POS if x[WS] > 0.0 else FR_NEG)
    else:
        m[M_GUIDE] = FR_FREE
    m[M_STOP] = ST_NONE if math.isinf(w) else ST_FREE
    c[C_SINCE], c[C_BLOCKED] = 0.0, 0.0


@inline
def record(t, x, m, c, p, v, w, t_law, row):
    """The signals of :data:`SIGNALS`."""
    row[S_I] = x[I]
    row[S_WM] = x[WM]
    row[S_THM] = x[THM]
    row[S_WS] = x[WS]
    row[S_Z] = electrode_position(x, p)
    row[S_VZ] = electrode_velocity(x[WS], p)
    row[S_EIN] = x[EIN]
    row[S_ECU] = x[ECU]
    row[S_EFR] = x[EFR]
    row[S_ECT] = x[ECT]
    row[S_EIMP] = x[EIMP]
    row[S_EKIN] = kinetic_energy(x, m, p)
    row[S_EMAG] = magnetic_energy(x[I], p)
    eel = 0.0
    if overlapped(m):
        defl = abs(x[THM] / p[N] - x[THS]) - p[BL_B]
        if defl > 0.0:
            eel = 0.5 * p[BL_K] * defl * defl
    row[S_EEL] = eel
    row[S_EPOT] = potential_energy(x[THS], p)
    row[S_FMODE] = m[M_FRICTION]
    row[S_BMODE] = m[M_BACKLASH]
    row[S_SMODE] = m[M_STOP]
    row[S_GMODE] = m[M_GUIDE]
    row[S_SHORT] = c[C_BLOCKED] + (t - c[C_SINCE] if m[M_STOP] == ST_BLOCKED else 0.0)


@inline
def state_signal(k, v, p):
    """Signal ``k`` of :data:`SIGNALS`, one that declares its ``state``, from the value ``v``
    of that state: what :func:`record` writes, in every mode."""
    if k == S_Z:
        return position_at(v, p)
    if k == S_VZ:
        return electrode_velocity(v, p)
    if k == S_EMAG:
        return magnetic_energy(v, p)
    if k == S_EPOT:
        return potential_energy(v, p)
    return v  # the state itself
