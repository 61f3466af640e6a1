"""What every parameter field means: one table of meaning, SI unit, typical range and source.

Every field of every parameter block (:mod:`edmsim.config.blocks`, each controller kind's block
in :mod:`edmsim.components.controllers` and each friction law's in :mod:`edmsim.components.friction`)
has one entry, keyed by its dotted path
(``"motor.armature_resistance_ohm"``). The table feeds the comments of ``edmsim params``,
``help()`` on each block, ``edmsim params --explain NAME``, the documentation pages and the
plausibility check (:class:`PlausibilityWarning`).

The unit is read from the name's suffix (:func:`edmsim.parameters.units.si_unit`) unless the entry
says otherwise. The typical range is in SI; ``None`` marks switches and choices. A source is
a kind of reference (datasheet kinds, the friction literature, EDM handbooks, the paper) or
``"chosen: why"`` where no reference gives a range.

>>> info = parameter_info("motor.armature_resistance_ohm")
>>> info.unit, info.typical
('Ω', (0.2, 30.0))
"""

from __future__ import annotations

import math
import sys
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

from edmsim.errors import PlausibilityWarning
from edmsim.parameters.units import display, si_unit

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.errors import ParameterError

__all__ = [
    "ParameterInfo",
    "all_parameter_info",
    "block_doc",
    "check_plausible",
    "closest_path",
    "format_range",
    "format_value",
    "parameter_info",
    "unknown_path",
]


@dataclass(frozen=True)
class ParameterInfo:
    """What one parameter field means, its SI unit, its typical range (SI) and where that range comes from."""

    path: str
    meaning: str
    unit: str
    typical: tuple[float, float] | None
    source: str

    def describe(self, unit: bool = True) -> str:
        """Meaning (with the unit unless ``unit`` is false), typical range in display units and its source.

        >>> print(parameter_info("process.pulse_on_time_s").describe())
        Pulse on time t_on, eqs. (5) and (7) [s]. Typical 1 µs to 1 ms; source: EDM literature on generators (MODEL.md).
        """
        shown = f" [{self.unit}]" if unit and self.unit else ""
        if self.typical is None:
            return f"{self.meaning.rstrip('.')}{shown}: {self.source}."
        source = self.source if self.source.startswith(("chosen", "as ")) else f"source: {self.source}"
        return f"{self.meaning.rstrip('.')}{shown}. Typical {format_range(self.path, self.typical)}; {source}."


_SWITCH = "a switch, on or off"
_PAPER6 = "the paper's eq. (6)"
_GEN = "EDM literature on generators (MODEL.md)"
_SERVO_MOTORS = "small PMDC servo motor catalogues (10 W to 1 kW, 12-48 V)"
_PID_TUNING = "chosen: two decades either side of the lee2016 tuning (the preset docstring says how it was tuned)"

# path -> (meaning, typical range in SI or None, source of the range)
_TABLE: dict[str, tuple[str, tuple[float, float] | None, str]] = {
    # motor, eqs. (1)-(2)
    "motor.armature_resistance_ohm": ("Armature (winding) resistance R_a, eq. (1)", (0.2, 30.0), _SERVO_MOTORS),
    "motor.armature_inductance_h": (
        "Armature inductance L_a, eq. (1)", (1e-5, 1e-2), f"{_SERVO_MOTORS}: 0.01-10 mH (CTMS's 2.75 µH lies below)",
    ),
    "motor.torque_constant_nm_per_a": (
        "Torque constant K_t, torque per armature current, eq. (2)", (5e-3, 0.5), _SERVO_MOTORS,
    ),
    "motor.back_emf_constant_v_s_per_rad": (
        "Back-EMF constant K_e, eq. (1); equal to K_t in SI for an ideal PMDC motor", (5e-3, 0.5), _SERVO_MOTORS,
    ),
    "motor.rotor_inertia_kg_m2": ("Rotor inertia J, eq. (2)", (1e-7, 1e-3), _SERVO_MOTORS),
    "motor.viscous_friction_nm_s_per_rad": (
        "Viscous friction B of the motor shaft, eqs. (2)-(3) (linear, in the linear model too)", (1e-8, 1e-3),
        f"{_SERVO_MOTORS} (damping constant; CTMS 3.5e-6 N·m·s/rad)",
    ),
    # friction, eq. (3): every law (kind), then each law's own fields
    "friction.kind": (
        "Shaft friction law, each with its own block of fields: 'karnopp' (eq. 3 with a stuck state, the default) "
        "or 'lugre' (Canudas de Wit et al. 1995, a bristle state)", None, "a choice",
    ),
    "friction.enabled": ("Nonlinear shaft friction (Coulomb, stiction, Stribeck) on", None, _SWITCH),
    "friction.coulomb_torque_nm": (
        "Coulomb friction torque T_C at the motor shaft, eq. (3)", (1e-5, 0.05),
        f"{_SERVO_MOTORS}: friction torque (no-load current times K_t), 0.1-5 % of stall torque",
    ),
    "friction.stiction_enabled": (
        "Stiction on: a shaft at rest stays stuck while the driving torque is below the breakaway torque",
        None,
        _SWITCH,
    ),
    "friction.breakaway_torque_nm": (
        "Breakaway (static) friction torque T_S at the motor shaft, >= Coulomb", (1e-5, 0.08),
        "friction literature (Armstrong-Hélouvry, Dupont & Canudas de Wit, Automatica 1994): "
        "static friction 1-2 times Coulomb, on the Coulomb range",
    ),
    "friction.stribeck_enabled": (
        "Stribeck curve from breakaway to Coulomb on (else a step at zero speed)", None, _SWITCH,
    ),
    "friction.stribeck_velocity_rad_s": (
        "Stribeck velocity ω_s of exp(-(ω/ω_s)²) at the motor shaft", (0.01, 30.0),
        "friction literature (Armstrong-Hélouvry et al. 1994): Stribeck velocities of 1e-4 to 1e-1 m/s at the "
        "contact, over contact radii of 3 mm to 10 mm",
    ),
    "friction.bristle_stiffness_nm_per_rad": (
        "LuGre bristle stiffness sigma_0: the presliding torque per rad of bristle deflection z (kind 'lugre')",
        (1.0, 1e3),
        "chosen: presliding displacements T_S / sigma_0 of 3 µrad to 3 mrad at 3 mN·m, the micrometre presliding of "
        "steel contacts (Armstrong-Hélouvry et al. 1994) at contact radii of mm",
    ),
    "friction.bristle_damping_nm_s_per_rad": (
        "LuGre bristle damping sigma_1 on dz/dt (kind 'lugre')", (3e-5, 0.1),
        "chosen: presliding damping ratios sigma_1 / (2 sqrt(sigma_0 J)) of 0.01 to 1 for the rotor over "
        "sigma_0's range (Canudas de Wit et al. 1995 take sigma_1 = sqrt(sigma_0 m), a ratio of 0.5)",
    ),
    "friction.viscous_friction_nm_s_per_rad": (
        "LuGre viscous friction sigma_2 ω, added to the motor's B (kind 'lugre')", (1e-8, 1e-3),
        "as motor.viscous_friction_nm_s_per_rad",
    ),
    # dead zone, Fig. 5
    "dead_zone.enabled": ("Dead band on the drive input voltage on (Fig. 5)", None, _SWITCH),
    "dead_zone.half_width_v": (
        "Dead-band half width d: inputs of magnitude up to d give no output", (0.01, 2.5),
        "PWM servo amplifier datasheets: dead bands up to a few % of a 24-48 V supply",
    ),
    # saturation
    "saturation.enabled": ("Amplifier output voltage limit on", None, _SWITCH),
    "saturation.voltage_limit_v": (
        "Amplifier output voltage limit (the supply rail); controllers limit their output to it", (5.0, 200.0),
        "servo amplifier datasheets: 12-48 V for small DC servos, up to about 170 V from rectified mains",
    ),
    # backlash, Fig. 6b
    "backlash.enabled": ("Gear backlash on (Fig. 6b, elastic contact)", None, _SWITCH),
    "backlash.half_width_rad": (
        "Backlash half width b at the screw side (total play 2 b)", (1e-4, 1e-2),
        "gearhead catalogues: total backlash of 1-3 arcmin (precision planetary) to 10-60 arcmin (spur gear pairs)",
    ),
    "backlash.contact_stiffness_nm_per_rad": (
        "Torsional stiffness k of the gear mesh in contact", (1e2, 1e6),
        "gearhead catalogues: torsional stiffness of about 0.03-300 N·m/arcmin for small to mid-size gearheads",
    ),
    "backlash.contact_damping_nm_s_per_rad": (
        "Damping c of the gear mesh in contact (the contact pushes only)", (1e-4, 10.0),
        "chosen: damping ratios 0.01-2 of the mesh mode, c = 2 ζ √(k J), over the stiffness and inertia ranges",
    ),
    # drivetrain, section 2.2.2
    "drivetrain.gear_ratio": ("Gear ratio n: motor turns per screw turn", (1.0, 100.0),
                              "servo gearhead and belt catalogues: 1:1 (direct) to 100:1"),
    "drivetrain.screw_inertia_kg_m2": (
        "Lead screw inertia J_screw", (1e-7, 5e-3),
        "ball screw catalogues: steel screws of 8-40 mm diameter and 0.1-1.5 m length, J = rho π r⁴ L / 2",
    ),
    "drivetrain.screw_viscous_friction_nm_s_per_rad": (
        "Viscous friction of the screw bearings and nut", (1e-6, 1e-2),
        "chosen: bearing and nut drag, around lee2016's",
    ),
    "drivetrain.lead_m": ("Screw lead p: travel per screw turn, v = (p / 2π) ω_screw", (1e-3, 4e-2),
                          "ball screw catalogues: leads of 1-40 mm"),
    "drivetrain.ram_mass_kg": (
        "Mass m of the ram (quill) with electrode holder and electrode", (0.1, 1000.0),
        "chosen: from a small die-sinking quill (1 kg) to large machines' rams (hundreds of kg)",
    ),
    "drivetrain.gravity_acceleration_m_s2": (
        "Acceleration of gravity along the axis, towards the workpiece; the ram's weight m g loads the screw "
        "(0: a horizontal axis, off)", (0.0, 9.81),
        "0 on a horizontal axis, standard gravity 9.81 m/s² on a vertical die-sinking axis",
    ),
    "drivetrain.guideway_friction_n": (
        "Coulomb friction force of the ram's guideway, with a stuck state at rest (0: off)", (0.0, 50.0),
        "chosen: friction coefficients of 0.005-0.01 (rolling guides) to 0.1 (plain slides) on a ram of a few kg "
        "with a guide preload of up to a few hundred N",
    ),
    # controller, every kind
    "controller.kind": ("Controller kind; each has its own block of fields", None, "a choice"),
    "controller.sample_period_s": (
        "Control period T_s with a zero-order hold; 0 runs the controller continuously", (1e-5, 1e-2),
        "digital servo drives and CNC position loops: 10 µs to 10 ms",
    ),
    "controller.kp_v_per_m": ("PID proportional gain K_p on the error in metres, eq. (4)", (2e3, 2e7), _PID_TUNING),
    "controller.ki_v_per_m_s": ("PID integral gain K_i, eq. (4)", (2e2, 2e6), _PID_TUNING),
    "controller.kd_v_s_per_m": ("PID derivative gain K_d, eq. (4)", (40.0, 4e5), _PID_TUNING),
    "controller.derivative_filter_time_s": (
        "Time constant T_f of the first-order filter on de/dt", (1e-5, 5e-2),
        "Åström & Hägglund, Advanced PID Control (2006): T_f = T_d / N with N = 2-20, widened to 10 µs-50 ms",
    ),
    "controller.surface_slope_per_s": (
        "Sliding surface slope λ of s = de/dt + λ e", (1.0, 1e3),
        "chosen: below the bandwidth the drive can follow (Slotine & Li 1991, sec. 7.2), around lee2016's K_p/K_d",
    ),
    "controller.switching_gain_v": (
        "Sliding-mode switching gain K: the command ±K outside the boundary layer", (1.0, 200.0),
        "chosen: up to the amplifier limit (its typical range)",
    ),
    "controller.boundary_layer_m_per_s": (
        "Sliding-mode boundary layer φ: linear law while the sliding variable's magnitude is below φ", (6e-5, 0.6),
        "chosen: two decades either side of the default, which matches lee2016's K_d inside the layer",
    ),
    "controller.friction_feedforward": ("Friction feed-forward of the compensated PID on", None, _SWITCH),
    "controller.friction_from_model": (
        "Friction feed-forward uses the plant's friction block (else the controller's values)", None, _SWITCH,
    ),
    "controller.coulomb_torque_nm": (
        "Coulomb torque the friction feed-forward assumes (without friction_from_model)", (1e-5, 0.05),
        "as friction.coulomb_torque_nm",
    ),
    "controller.breakaway_torque_nm": (
        "Breakaway torque the friction feed-forward assumes (without friction_from_model)", (1e-5, 0.08),
        "as friction.breakaway_torque_nm",
    ),
    "controller.stribeck_velocity_rad_s": (
        "Stribeck velocity the friction feed-forward assumes (without friction_from_model)", (0.01, 30.0),
        "as friction.stribeck_velocity_rad_s",
    ),
    "controller.friction_speed_band_rad_s": (
        "Motor speed above which the feed-forward follows sgn(ω), below it the PID's direction", (0.01, 10.0),
        "chosen: small against the Stribeck velocity and the no-load speed",
    ),
    "controller.friction_command_band_v": (
        "PID command over which the feed-forward direction sat(u / band) goes from 0 to ±1", (1e-3, 1.0),
        "chosen: small against the dead band and the supply",
    ),
    "controller.dead_zone_inverse": ("Dead-zone inverse of the compensated PID on", None, _SWITCH),
    "controller.dead_zone_from_model": (
        "Dead-zone inverse uses the plant's dead-zone block (else the controller's width)", None, _SWITCH,
    ),
    "controller.dead_zone_half_width_v": (
        "Dead-band half width the inverse assumes (without dead_zone_from_model)", (0.01, 2.5),
        "as dead_zone.half_width_v",
    ),
    "controller.dead_zone_smoothing_v": (
        "Smoothing of the dead-zone inverse through zero, d sat(u / smoothing)", (1e-4, 0.5),
        "chosen: small against the dead band",
    ),
    "controller.backlash_inverse": ("Backlash inverse of the compensated PID on", None, _SWITCH),
    "controller.backlash_from_model": (
        "Backlash inverse uses the plant's backlash block (else the controller's half width)", None, _SWITCH,
    ),
    "controller.backlash_half_width_rad": (
        "Backlash half width the inverse assumes (without backlash_from_model)", (1e-4, 1e-2),
        "as backlash.half_width_rad",
    ),
    "controller.backlash_direction_band_m": (
        "Error over which the backlash inverse's direction sat(e / band) goes from 0 to ±1", (1e-8, 1e-4),
        "chosen: below the 10-50 µm working gap",
    ),
    "controller.error_scale_m": (
        "Fuzzy input scale: the error that is 'positive big'", (1e-6, 1e-3),
        "chosen: from a few µm to the 280 µm approach (EDM working gaps 10-50 µm)",
    ),
    "controller.rate_scale_m_per_s": (
        "Fuzzy input scale: the error rate that is 'positive big'", (1e-4, 0.1),
        "chosen: EDM axes move at up to tens of mm/s (MODEL.md)",
    ),
    "controller.output_scale_v": (
        "Fuzzy output scale: the command of the singleton 'positive big'", (1.0, 200.0),
        "chosen: up to the amplifier limit (its typical range)",
    ),
    "controller.closed_loop_frequency_rad_s": (
        "Self-tuning regulator: natural frequency ω_n of the placed dominant closed-loop pole pair", (10.0, 2e3),
        "chosen: around the lee2016 PID's EDM-loop bandwidth (35 ms settling), below the 1 kHz sampling",
    ),
    "controller.closed_loop_damping": (
        "Self-tuning regulator: damping ratio ζ of the placed dominant pole pair", (0.4, 2.0),
        "Åström & Wittenmark, Adaptive Control (1995), ch. 3: well-damped dominant poles, ζ about 0.7-1",
    ),
    "controller.observer_frequency_rad_s": (
        "Self-tuning regulator: frequency ω_o of the double real observer pole (faster than the dominant pair)",
        (20.0, 1e4), "chosen: two to ten times the dominant frequency (Åström & Wittenmark 1995, ch. 3)",
    ),
    "controller.forgetting_factor": (
        "Self-tuning regulator: RLS forgetting factor λ (memory of about 1 / (1 - λ) samples)", (0.95, 0.999),
        "Åström & Wittenmark, Adaptive Control (1995), ch. 2: 0.95-0.999",
    ),
    "controller.initial_covariance": (
        "Self-tuning regulator: initial RLS covariance P_0 (times the identity, on scaled regressors); also the "
        "bound of trace(P) / 4", (0.1, 1e4),
        "chosen: a weak prior that RLS overrides in tens of samples",
    ),
    "controller.adaptation_band_m": (
        "Self-tuning regulator: the estimate is updated only while |error| stays below this (eq. (7) saturates "
        "beyond: open gap, short circuit); also the scale of the error regressors", (1e-7, 1e-4),
        "chosen: inside the short-circuit error K_c V_ref (8 µm in lee2016)",
    ),
    "controller.estimate_range_factor": (
        "Self-tuning regulator: the estimated loop gain is projected to within this factor of its drive prior",
        (2.0, 1e3), "chosen: a decade either side of the linear drive's gain",
    ),
    # process, eqs. (5)-(7)
    "process.open_circuit_voltage_v": ("Open-circuit voltage V_max of the generator, eq. (7)", (80.0, 300.0), _GEN),
    "process.arc_voltage_v": (
        "Discharge (arc) voltage V_arc, eqs. (5) and (7)", (15.0, 30.0), f"{_GEN}: 20-25 V, widened by 5 V",
    ),
    "process.short_circuit_voltage_v": (
        "Gap voltage in contact (short circuit)", (0.0, 5.0), "chosen: MODEL.md's 'near zero', a few volts of cables",
    ),
    "process.gap_current_a": ("Discharge current I_gap, eq. (5)", (1.0, 50.0), _GEN),
    "process.pulse_on_time_s": ("Pulse on time t_on, eqs. (5) and (7)", (1e-6, 1e-3), _GEN),
    "process.pulse_off_time_s": ("Pulse off time t_off, eq. (7)", (1e-6, 1e-3), _GEN),
    "process.removal_constant": ("Dimensionless removal constant C, eq. (5)", (0.1, 10.0), "chosen: of order one"),
    "process.material_factor_m3_per_j": (
        "Material factor alpha, removed volume per discharge energy, eq. (5)", (5e-15, 5e-11),
        "EDM handbooks: removal of about 0.01-10 mm³/min per ampere (finishing to roughing of steel), at 25 V",
    ),
    "process.electrode_area_m2": (
        "Electrode (machined) area; the removal rate over it is the surface's recession speed", (1e-6, 1e-2),
        "chosen: die-sinking electrodes of 1 mm² to 100 cm²",
    ),
    "process.breakdown_coefficient": (
        "Breakdown coefficient a of t_d = a δ^b, eq. (6), δ in m and t_d in s", (1.04e23, 1.04e27),
        f"{_PAPER6}: two decades either side move the reference gap by a factor of 2, within the 10-50 µm working gap",
    ),
    "process.breakdown_exponent": (
        "Breakdown exponent b of t_d = a δ^b, eq. (6)", (5.0, 8.0), f"chosen: around the 6.57 of {_PAPER6}",
    ),
    "process.reference_ignition_delay_s": (
        "Reference ignition delay t_d,ref: the servo holds the gap whose delay this is", (1e-7, 1e-4),
        "EDM literature: ignition delays of 0.1 µs to tens of µs, below the pulse on time",
    ),
    "process.control_gain_m_per_v": (
        "EDM loop gain K_c of the error e = K_c (V_g - V_ref) in metres; a fixed input: it does not follow the "
        "other process values (matched_control_gain_m_per_v gives the matched 1 / (dV_g/dδ) at the reference gap)",
        (3.6e-9, 3.6e-5),
        "chosen: two decades either side of the lee2016 matched value",
    ),
    "process.voltage_filter_time_s": (
        "Time constant of the gap-voltage averaging filter the controller sees; 0: none", (1e-5, 1e-2),
        "chosen: a few to hundreds of pulse periods",
    ),
    "process.sparking_frequency": (
        "Sparking frequency F_s of eq. (5): 'ignition_delay' 1 / (t_d + t_on + t_off) or 'fixed' 1 / (t_on + t_off)",
        None, "a choice",
    ),
    "process.wear_ratio": (
        "Relative electrode wear: electrode volume lost per workpiece volume removed, over the electrode area "
        "(0: no wear)", (1e-3, 0.5),
        "below 1 % for a positive graphite or copper electrode on steel with long pulses (carbon deposition: "
        "Mohri et al., CIRP Annals 44(1), 1995; Kunieda et al., CIRP Annals 54(2), 2005); a few to tens of percent "
        "with short finishing pulses or a negative electrode (MODEL.md; the wear ratio rises with the pulse "
        "frequency: Juvkam-Wold, MIT thesis, 1967); lee2016: 0, chosen (the paper has no wear)",
    ),
    # pulse-level process and servo motions (components/process/pulse.py, components/servo_motions.py)
    "process.model": ("EDM process: 'average' (eqs. 5-7) or 'pulse' (stochastic pulse train)", None,
                      "chosen: average is the paper's"),
    "pulse.window_s": ("Pulse-clock window: the pulse train is simulated pulse by pulse over each window", (2e-5, 1e-3),
                       "chosen: a few to tens of pulse periods, below the 0.2 ms sensor filter"),
    "pulse.seed": ("Seed of the counter-based random numbers (SplitMix64); same seed, same run to the bit", (0.0, 1e6),
                   "chosen: any whole number below 2**53; seeds 0 .. N-1 for N runs"),
    "pulse.delay_law": (
        "Law of the ignition delay: 'exponential' (Laue) or 'weibull' with eq. (6)'s mean, 'sparc' (SPARC's hazard "
        "ln 2 / (0.48 g² - 3.69 g + 14.05) per µs, g in µm) or 'weibull_mixture' (two Weibull regimes split at a "
        "critical gap)", None,
        "von Laue 1925; Kunieda et al., CIRP Annals 54(2), 2005; IEC 62539 for Weibull; SPARC (github.com/geduardo/"
        "SPARC, MIT); Esteves et al., JMMP 7(5), 177, 2023 for the mixture",
    ),
    "pulse.weibull_shape": ("Weibull shape k of the ignition delay (k = 1 is exponential)", (1.0, 4.0),
                            "IEC 62539 / IEEE 930: breakdown-time shapes of a few"),
    "pulse.open_timeout_s": ("Longest wait for breakdown before the generator ends the pulse as open", (1e-5, 1e-2),
                             "chosen: 100 on-times, far beyond the 2 us reference delay"),
    "pulse.crater_cv": ("Coefficient of variation of the lognormal crater volume", (0.1, 0.6),
                        "chosen: single-discharge crater volumes scatter by tens of percent"),
    "pulse.arcs_enabled": ("Arcs on (clean-gap arcs from incomplete deionisation and debris arcs)", None, "chosen"),
    "pulse.deionisation_time_s": ("Deionisation time constant: a clean gap arcs with probability exp(-t_off / tau)",
                                  (0.0, 5e-6), "chosen: plasma channels deionise in a few us (Kunieda et al. 2005)"),
    "pulse.arc_removal_fraction": ("Removal of an arc relative to a normal discharge", (0.0, 1.0),
                                   "chosen: arcs burn at one spot and remove less"),
    "pulse.debris_enabled": ("Debris concentration state on (removal adds debris, flushing removes it)", None,
                             "chosen"),
    "pulse.flushing_time_s": ("Flushing time constant at the reference gap; it scales as (gap_ref / gap)**2",
                              (1e-4, 1e-1), "chosen: Poiseuille flow in a slot; ms for side flushing of a 1 cm2 face"),
    "pulse.debris_delay_fraction": ("Debris volume fraction that halves eq. (6)'s ignition delay", (1e-4, 1e-1),
                                    "chosen: debris lowers the breakdown strength (Schumacher, CIRP Annals 1990)"),
    "pulse.debris_arc_fraction": ("Debris volume fraction scale of the arc probability 1 - exp(-c / c_arc)",
                                  (1e-4, 1e-1), "chosen: arcs rise with contamination (Schumacher 1990)"),
    "pulse.debris_bridge_fraction": ("Debris volume fraction scale of a debris-bridge short at the reference gap",
                                     (1e-4, 1.0), "chosen: bridges need dense debris across a narrow gap"),
    "pulse.open_current_threshold_a": ("A pulse whose current stays below this is open", (0.1, 5.0),
                                       "chosen: a small fraction of the discharge current"),
    "pulse.short_voltage_threshold_v": ("A discharge below this voltage is a short circuit", (2.0, 15.0),
                                        "chosen: below the 20-25 V burning voltage of a spark"),
    "pulse.arc_delay_threshold_s": ("A discharge with a shorter ignition delay is an arc", (0.0, 5e-7),
                                    "chosen: delay-based arc detection, as pulse discriminators do"),
    "pulse.mixture_critical_gap_m": (
        "Weibull mixture: the critical gap where the fast regime gives way to the slow one", (5e-6, 2e-5),
        "Esteves, Hensen, Kuffa & Wegener, JMMP 7(5), 177, 2023: about 8-10 µm in wire EDM",
    ),
    "pulse.mixture_transition_gap_m": (
        "Weibull mixture: width of the logistic switch between the regimes around the critical gap", (1e-7, 5e-6),
        "chosen: the source gives a critical value, not a width",
    ),
    "pulse.mixture_fast_shape": (
        "Weibull mixture: shape of the fast (narrow-gap) regime; the slow regime's is weibull_shape", (0.5, 4.0),
        "chosen: the source gives no value here",
    ),
    "pulse.mixture_fast_delay_fraction": (
        "Weibull mixture: mean delay of the fast regime over eq. (6)'s (the slow regime's)", (0.01, 1.0),
        "chosen: the source gives no value here",
    ),
    "motions.jump_enabled": ("Periodic jump (retract and approach) for flushing", None, "chosen: off by default"),
    "motions.jump_height_m": ("Jump height above the working position", (5e-5, 2e-3), "chosen: 0.05-2 mm jumps"),
    "motions.jump_period_s": ("Time from one jump's start to the next", (0.05, 5.0), "chosen: jumps every 0.1-few s"),
    "motions.jump_speed_m_s": ("Electrode speed of the jump's reference, up and down", (1e-3, 0.1),
                               "chosen: tens of mm/s, as real EDM axes"),
    "motions.short_retract_enabled": ("Retract when a pulse window is mostly short circuit", None, "chosen"),
    "motions.short_retract_height_m": ("Height of the retract on short circuit", (5e-6, 2e-4), "chosen"),
    "motions.short_retract_fraction": ("Share of a window's time in short circuit that triggers a retract",
                                       (0.1, 1.0), "chosen"),
    # experiment, section 3
    "experiment.open_loop_voltage_v": ("Open-loop step voltage (Fig. 9)", (1.0, 200.0),
                                       "chosen: within the amplifier's typical range"),
    "experiment.open_loop_duration_s": ("Open-loop run duration", (1e-3, 10.0),
                                        "chosen: several mechanical time constants"),
    "experiment.servo_duration_s": ("Servo run duration", (1e-3, 60.0), "chosen: milliseconds to a minute"),
    "experiment.edm_duration_s": ("EDM run duration", (1e-3, 600.0), "chosen: milliseconds to minutes of machining"),
    "experiment.initial_electrode_position_m": (
        "Initial electrode position z(0) above the workpiece surface (the paper: 280 µm)", (1e-5, 0.05),
        "chosen: from the working gap to a 50 mm approach",
    ),
    "experiment.servo_target_position_m": (
        "Electrode position the servo experiment commands (the paper: the 21.13 µm reference gap; a fixed "
        "value, it does not follow process.reference_ignition_delay_s)",
        (1e-6, 0.05),
        "chosen: up to a 50 mm move",
    ),
    # solver
    "solver.rtol": ("Relative tolerance of the adaptive integrator", (1e-12, 1e-3),
                    "chosen: round-off below 1e-12, poor event timing above 1e-3"),
    "solver.atol": (
        "Absolute tolerance, relative to each state's scale (1 A, 1 rad/s, 1 rad, 1 V, 1 µm, 1 J)", (1e-13, 1e-3),
        "chosen: as rtol",
    ),
    "solver.max_step_s": (
        "Largest step the integrator takes (guards are checked inside every step, so it is not needed to catch "
        "a switch; a batch variant holds max_step_s / output_interval_s more output rows)", (1e-6, 10.0),
        "chosen: 1 µs to a long run's length",
    ),
    "solver.output_interval_s": ("Interval between output samples", (1e-7, 0.1),
                                 "chosen: from pulse-level detail to coarse long runs"),
    "solver.max_steps": ("Largest number of steps a run may take before it fails", (1e3, 1e10),
                         "chosen: enough for minutes of simulated time"),
    "solver.method": (
        "Integration method: 'auto' goes on from Dormand-Prince 5(4) with the L-stable Rosenbrock method Rodas4 "
        "while a phase is stiff (Hairer's stiffness test), 'dopri5' keeps Dormand-Prince throughout", None,
        "a choice",
    ),
}

_UNITS: dict[str, str] = {"process.breakdown_coefficient": "s/mᵇ"}
"""Units that the name's suffix does not tell."""

_INFO: dict[str, ParameterInfo] = {
    path: ParameterInfo(path, meaning, _UNITS.get(path, si_unit(path)), typical, source)
    for path, (meaning, typical, source) in _TABLE.items()
}


def closest_path(name: str, candidates: list[str] | None = None) -> str | None:
    """The candidate (default: every parameter path) closest to ``name``, or None if none is close.

    >>> closest_path("motor.armature_resistnce_ohm")
    'motor.armature_resistance_ohm'
    >>> closest_path("motor.lead_m")  # the field sits in another block
    'drivetrain.lead_m'
    >>> closest_path("controller.kp")  # the unit left out of the name
    'controller.kp_v_per_m'
    """
    import difflib

    pool = list(_INFO) if candidates is None else candidates
    matches = [p for p in pool if p.startswith(f"{name}_")][:1]
    matches = matches or difflib.get_close_matches(name, pool, n=1, cutoff=0.6)
    if not matches:  # the field's name under another section, or without one
        field = name.rpartition(".")[2]
        matches = [p for p in pool if p.rpartition(".")[2] == field][:1]
    return matches[0] if matches else None


def parameter_info(path: str) -> ParameterInfo:
    """The entry of one field, e.g. ``"motor.armature_resistance_ohm"``.

    Raises
    ------
    ParameterError
        For an unknown path, naming the closest valid one.
    """
    if path in _INFO:
        return _INFO[path]
    raise unknown_path(path)


def all_parameter_info() -> dict[str, ParameterInfo]:
    """Every field's entry, keyed by path, in block order."""
    return dict(_INFO)


def _did_you_mean(name: str, candidates: list[str] | None = None) -> str:
    match = closest_path(name, candidates) or (closest_path(name) if candidates is not None else None)
    return f"did you mean {match!r}?" if match else "see `edmsim params --explain BLOCK` for the valid names."


def unknown_path(path: str, valid: list[str] | None = None) -> ParameterError:
    """The one-sentence error for an unknown parameter path: it names the closest of
    ``valid`` (default: every path), or of every path when none of ``valid`` is close."""
    from edmsim.errors import ParameterError

    return ParameterError(f"parameter path {path!r} is unknown: {_did_you_mean(path, valid)}")


def format_value(path: str, value: float) -> str:
    """``value`` (SI) in the display unit that reads best, 3 significant digits.

    >>> format_value("experiment.initial_electrode_position_m", 280e-6)
    '280 µm'
    """
    shown = display(path, [value])
    return f"{value * shown.scale:.3g} {shown.unit}".rstrip()


def format_range(path: str, typical: tuple[float, float]) -> str:
    """A typical range in display units, ``"1 µs to 1 ms"``."""
    return f"{format_value(path, typical[0])} to {format_value(path, typical[1])}"


_WARNED: set[str] = set()
"""Paths that have warned in this process (each warns once)."""


def check_plausible(path: str, value: object) -> None:
    """Warn (:class:`PlausibilityWarning`, once per field per process) if ``value`` lies
    outside the typical range of ``path``. Exactly zero, where a field allows it, means
    "none" (no friction, no filter, continuous control) and never warns."""
    info = _INFO.get(path)
    if info is None or info.typical is None or path in _WARNED or isinstance(value, bool):
        return
    if not isinstance(value, (int, float)) or value == 0 or not math.isfinite(value):
        return
    low, high = info.typical
    if low <= value <= high:
        return
    _WARNED.add(path)
    warnings.warn(
        f"{path} = {format_value(path, value)} is outside its typical range of {format_range(path, info.typical)}; "
        "the run goes on.",
        PlausibilityWarning,
        stacklevel=_outside_edmsim(),
    )


def _outside_edmsim() -> int:
    """The stack level of the first caller outside edmsim and dataclasses (where the value came from)."""
    level, frame = 2, sys._getframe(2)
    inside = ("edmsim", "dataclasses")
    while frame.f_back is not None and frame.f_globals.get("__name__", "").partition(".")[0] in inside:
        level, frame = level + 1, frame.f_back
    return level


def block_doc(section: str, fields: dict[str, str]) -> str:
    """A numpydoc ``Parameters`` section for the fields (name -> type) of block ``section``."""
    lines = ["", "", "Parameters", "----------"]
    for name, kind in fields.items():
        info = _INFO.get(f"{section}.{name}")
        if info is not None:
            lines.append(f"{name} : {kind}, {info.unit}" if info.unit else f"{name} : {kind}")
            lines.append(f"    {info.describe(unit=False)}")
    return "\n".join(lines) + "\n"
