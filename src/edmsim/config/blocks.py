"""Typed, frozen, validated parameter sets for every block of the EDM servo system.

All values are SI with the unit in the field name. Every block is a keyword-only frozen
dataclass that validates itself when it is built; a bad value raises
:class:`ParameterError` with one sentence naming the field, the value and what is allowed.

Sign convention (MODEL.md, "Conventions"): positive motor voltage turns the motor in the
positive sense, and positive rotation moves the electrode *towards* the workpiece, i.e. it
decreases the electrode position ``z``. The gap is ``z - w`` with ``w`` the workpiece surface.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import ModuleType
from typing import Any, ClassVar, Literal

from edmsim.compiler.jit import python_function
from edmsim.components.friction.karnopp import FrictionParams
from edmsim.components.gear.elastic import BacklashParams
from edmsim.components.gear.ideal import IdealBacklashParams
from edmsim.components.process import PROCESS_MODELS
from edmsim.components.process.equations import gap_voltage_slope_v_per_m, gap_voltage_v
from edmsim.errors import ParameterError
from edmsim.parameters.block import ControllerParams, FrictionLawParams, GearLawParams, _Block, choice, number, switch
from edmsim.parameters.info import ParameterInfo, field_info, unknown_path

__all__ = [
    "MotorParams",
    "FrictionParams",
    "DeadZoneParams",
    "SaturationParams",
    "BacklashParams",
    "IdealBacklashParams",
    "DrivetrainParams",
    "block_classes",
    "kind_class",
    "kinds",
    "ProcessParams",
    "PulseParams",
    "MotionParams",
    "ExperimentParams",
    "SolverParams",
    "SystemParams",
    "BLOCKS",
    "block_fields",
    "parameter_info",
    "all_parameter_info",
    "checked_params",
    "matched_control_gain_m_per_v",
]

_SERVO_MOTORS = "small PMDC servo motor catalogues (10 W to 1 kW, 12-48 V)"
_GEN = "EDM literature on generators (MODEL.md)"


@dataclass(frozen=True, kw_only=True)
class MotorParams(_Block):
    """Permanent-magnet DC motor, eqs. (1)-(2) of Lee et al. 2016 (corrected, MODEL.md).

    The viscous friction ``B`` is linear and therefore part of the linear model too. In SI
    units an ideal PMDC motor has ``Kt = Ke``; unequal values (as datasheets round them)
    are accepted, but then the electrical and mechanical power no longer balance exactly.
    """

    section: ClassVar[str] = "motor"
    armature_resistance_ohm: float = number(
        gt=0, unit="Ω", typical=(0.2, 30.0),
        meaning="Armature (winding) resistance R_a, eq. (1)",
        source=_SERVO_MOTORS,
    )
    armature_inductance_h: float = number(
        gt=0, unit="H", typical=(1e-5, 1e-2),
        meaning="Armature inductance L_a, eq. (1)",
        source=f"{_SERVO_MOTORS}: 0.01-10 mH (CTMS's 2.75 µH lies below)",
    )
    torque_constant_nm_per_a: float = number(
        gt=0, unit="N·m/A", typical=(5e-3, 0.5),
        meaning="Torque constant K_t, torque per armature current, eq. (2)",
        source=_SERVO_MOTORS,
    )
    back_emf_constant_v_s_per_rad: float = number(
        gt=0, unit="V·s/rad", typical=(5e-3, 0.5),
        meaning="Back-EMF constant K_e, eq. (1); equal to K_t in SI for an ideal PMDC motor",
        source=_SERVO_MOTORS,
    )
    rotor_inertia_kg_m2: float = number(
        gt=0, unit="kg·m²", typical=(1e-7, 1e-3),
        meaning="Rotor inertia J, eq. (2)",
        source=_SERVO_MOTORS,
    )
    viscous_friction_nm_s_per_rad: float = number(
        ge=0, unit="N·m·s/rad", typical=(1e-8, 1e-3),
        meaning="Viscous friction B of the motor shaft, eqs. (2)-(3) (linear, in the linear model too)",
        source=f"{_SERVO_MOTORS} (damping constant; CTMS 3.5e-6 N·m·s/rad)",
    )


@dataclass(frozen=True, kw_only=True)
class DeadZoneParams(_Block):
    """Dead band on the drive input voltage (Fig. 5): ``y = 0`` for ``|x| <= d``, else ``x - d sgn(x)``."""

    section: ClassVar[str] = "dead_zone"
    enabled: bool = switch(default=True, meaning="Dead band on the drive input voltage on (Fig. 5)")
    half_width_v: float = number(
        ge=0, unit="V", typical=(0.01, 2.5),
        meaning="Dead-band half width d: inputs of magnitude up to d give no output",
        source="PWM servo amplifier datasheets: dead bands up to a few % of a 24-48 V supply",
    )


@dataclass(frozen=True, kw_only=True)
class SaturationParams(_Block):
    """Amplifier supply rail: it limits the voltage at the motor terminals, after the dead
    band on the input. The controllers limit their command at the input range (rail plus
    dead band), and the PID's conditional clamping holds the integrator while the command is
    limited *and* the error would push it further into the limit."""

    section: ClassVar[str] = "saturation"
    enabled: bool = switch(default=True, meaning="Amplifier output voltage limit on")
    voltage_limit_v: float = number(
        gt=0, unit="V", typical=(5.0, 200.0),
        meaning="Amplifier output voltage limit (the supply rail); controllers limit their output to it",
        source="servo amplifier datasheets: 12-48 V for small DC servos, up to about 170 V from rectified mains",
    )


@dataclass(frozen=True, kw_only=True)
class DrivetrainParams(_Block):
    """Gear (ratio ``n`` = motor turns per screw turn), lead screw of lead ``p``, and the ram.

    ``v = (p / 2 pi) omega_screw``; the load inertia at the screw is ``J_screw + m (p/2pi)^2``.
    Optional plant parts, off at 0: ``gravity_acceleration_m_s2`` is the acceleration of
    gravity along the axis towards the workpiece (9.81 on a vertical die-sinking axis), so
    the ram's weight loads the screw with ``m g p / 2 pi``; ``guideway_friction_n`` is the
    Coulomb friction force of the ram's guideway (with a stuck state at rest).
    """

    section: ClassVar[str] = "drivetrain"
    gear_ratio: float = number(
        gt=0, unit="", typical=(1.0, 100.0),
        meaning="Gear ratio n: motor turns per screw turn",
        source="servo gearhead and belt catalogues: 1:1 (direct) to 100:1",
    )
    screw_inertia_kg_m2: float = number(
        gt=0, unit="kg·m²", typical=(1e-7, 5e-3),
        meaning="Lead screw inertia J_screw",
        source="ball screw catalogues: steel screws of 8-40 mm diameter and 0.1-1.5 m length, J = rho π r⁴ L / 2",
    )
    screw_viscous_friction_nm_s_per_rad: float = number(
        ge=0, unit="N·m·s/rad", typical=(1e-6, 1e-2),
        meaning="Viscous friction of the screw bearings and nut",
        source="chosen: bearing and nut drag, around lee2016's",
    )
    lead_m: float = number(
        gt=0, unit="m", typical=(1e-3, 4e-2),
        meaning="Screw lead p: travel per screw turn, v = (p / 2π) ω_screw",
        source="ball screw catalogues: leads of 1-40 mm",
    )
    ram_mass_kg: float = number(
        ge=0, unit="kg", typical=(0.1, 1000.0),
        meaning="Mass m of the ram (quill) with electrode holder and electrode",
        source="chosen: from a small die-sinking quill (1 kg) to large machines' rams (hundreds of kg)",
    )
    gravity_acceleration_m_s2: float = number(
        ge=0, default=0.0, unit="m/s²", typical=(0.0, 9.81),
        meaning="Acceleration of gravity along the axis, towards the workpiece; the ram's weight m g loads the screw "
                "(0: a horizontal axis, off)",
        source="0 on a horizontal axis, standard gravity 9.81 m/s² on a vertical die-sinking axis",
    )
    guideway_friction_n: float = number(
        ge=0, default=0.0, unit="N", typical=(0.0, 50.0),
        meaning="Coulomb friction force of the ram's guideway, with a stuck state at rest (0: off)",
        source="chosen: friction coefficients of 0.005-0.01 (rolling guides) to 0.1 (plain slides) on a ram of a few "
               "kg with a guide preload of up to a few hundred N",
    )


def kinds(section: str) -> dict[str, ModuleType]:
    """The registry of a section whose block is chosen by its ``kind``: the controller kinds
    (:mod:`edmsim.components.controllers`), the friction laws
    (:mod:`edmsim.components.friction`) and the gear contact laws
    (:mod:`edmsim.components.gear`), each module with its block ``Params``; empty for the
    other sections."""
    if section == "controller":
        from edmsim.components.controllers import CONTROLLERS

        return CONTROLLERS
    if section == "friction":
        from edmsim.components.friction import FRICTION_LAWS

        return FRICTION_LAWS
    if section == "backlash":
        from edmsim.components.gear import GEAR_LAWS

        return GEAR_LAWS
    return {}


def all_parameter_info() -> dict[str, ParameterInfo]:
    """What every field means, read from its declaration (its metadata), keyed by path in the
    order of a parameter file; the controller's fields are those of every registered kind."""
    found = {}
    for section in BLOCKS:
        for name, f in block_fields(section).items():
            info = field_info(f"{section}.{name}", f.metadata)
            if info is not None:
                found[info.path] = info
    return found


def parameter_info(path: str) -> ParameterInfo:
    """What one field means, e.g. ``"motor.armature_resistance_ohm"``: its meaning, SI unit,
    typical range and source, as its block declares them.

    >>> info = parameter_info("motor.armature_resistance_ohm")
    >>> info.unit, info.typical
    ('Ω', (0.2, 30.0))

    Raises
    ------
    ParameterError
        For an unknown path, naming the closest valid one.
    """
    section, _, name = path.partition(".")
    f = block_fields(section).get(name)
    info = None if f is None else field_info(path, f.metadata)
    if info is None:
        raise unknown_path(path, list(all_parameter_info()))
    return info


def block_classes(section: str) -> tuple[type[_Block], ...]:
    """Every block class of ``section``: one per kind where a kind chooses it, else its one block."""
    registry = kinds(section)
    if registry:
        return tuple(module.Params for module in registry.values())
    return (BLOCKS[section],) if section in BLOCKS else ()


def block_fields(section: str) -> dict[str, dataclasses.Field[Any]]:
    """The fields a path ``section.field`` may name; for a section with kinds, those of any kind."""
    return {f.name: f for cls in block_classes(section) for f in dataclasses.fields(cls)}


def kind_class(section: str, kind: Any) -> type[_Block]:
    """The parameter block of ``kind`` in ``section`` (a controller kind, a plant law), or a
    one-sentence error."""
    registry = kinds(section)
    if not isinstance(kind, str) or kind not in registry:
        raise ParameterError(
            f"{section}.kind = {kind!r} is not allowed: choose one of {', '.join(map(repr, registry))}."
        )
    cls: type[_Block] = registry[kind].Params
    return cls


@dataclass(frozen=True, kw_only=True)
class ProcessParams(_Block):
    """EDM process, eqs. (5)-(7): removal rate, breakdown (ignition delay), gap voltage.

    The controller sees eq. (7) through a first-order averaging filter of time constant
    ``voltage_filter_time_s`` (0: none), as a real gap-voltage sensor averages over pulses.
    The electrode loses ``wear_ratio`` times the workpiece volume it removes (0: no wear), and
    the gap is measured from its worn tip.
    """

    section: ClassVar[str] = "process"
    open_circuit_voltage_v: float = number(
        gt=0, unit="V", typical=(80.0, 300.0),
        meaning="Open-circuit voltage V_max of the generator, eq. (7)",
        source=_GEN,
    )
    arc_voltage_v: float = number(
        gt=0, unit="V", typical=(15.0, 30.0),
        meaning="Discharge (arc) voltage V_arc, eqs. (5) and (7)",
        source=f"{_GEN}: 20-25 V, widened by 5 V",
    )
    short_circuit_voltage_v: float = number(
        ge=0, unit="V", typical=(0.0, 5.0),
        meaning="Gap voltage in contact (short circuit)",
        source="chosen: MODEL.md's 'near zero', a few volts of cables",
    )
    gap_current_a: float = number(
        gt=0, unit="A", typical=(1.0, 50.0),
        meaning="Discharge current I_gap, eq. (5)",
        source=_GEN,
    )
    pulse_on_time_s: float = number(
        gt=0, unit="s", typical=(1e-6, 1e-3),
        meaning="Pulse on time t_on, eqs. (5) and (7)",
        source=_GEN,
    )
    pulse_off_time_s: float = number(
        gt=0, unit="s", typical=(1e-6, 1e-3),
        meaning="Pulse off time t_off, eq. (7)",
        source=_GEN,
    )
    removal_constant: float = number(
        ge=0, unit="", typical=(0.1, 10.0),
        meaning="Dimensionless removal constant C, eq. (5)",
        source="chosen: of order one",
    )
    material_factor_m3_per_j: float = number(
        ge=0, unit="m³/J", typical=(5e-15, 5e-11),
        meaning="Material factor alpha, removed volume per discharge energy, eq. (5)",
        source="EDM handbooks: removal of about 0.01-10 mm³/min per ampere (finishing to roughing of steel), at 25 V",
    )
    electrode_area_m2: float = number(
        gt=0, unit="m²", typical=(1e-6, 1e-2),
        meaning="Electrode (machined) area; the removal rate over it is the surface's recession speed",
        source="chosen: die-sinking electrodes of 1 mm² to 100 cm²",
    )
    breakdown_coefficient: float = number(
        gt=0, unit="s/mᵇ", typical=(1.04e23, 1.04e27),
        meaning="Breakdown coefficient a of t_d = a δ^b, eq. (6), δ in m and t_d in s",
        source="the paper's eq. (6): two decades either side move the reference gap by a factor of 2, within the "
               "10-50 µm working gap",
    )
    breakdown_exponent: float = number(
        gt=0, unit="", typical=(5.0, 8.0),
        meaning="Breakdown exponent b of t_d = a δ^b, eq. (6)",
        source="chosen: around the 6.57 of the paper's eq. (6)",
    )
    reference_ignition_delay_s: float = number(
        gt=0, unit="s", typical=(1e-7, 1e-4),
        meaning="Reference ignition delay t_d,ref: the servo holds the gap whose delay this is",
        source="EDM literature: ignition delays of 0.1 µs to tens of µs, below the pulse on time",
    )
    control_gain_m_per_v: float = number(
        gt=0, unit="m/V", typical=(3.6e-9, 3.6e-5),
        meaning="EDM loop gain K_c of the error e = K_c (V_g - V_ref) in metres; a fixed input: it does not follow the "
                "other process values (matched_control_gain_m_per_v gives the matched 1 / (dV_g/dδ) at the reference "
                "gap)",
        source="chosen: two decades either side of the lee2016 matched value",
    )
    voltage_filter_time_s: float = number(
        ge=0, unit="s", typical=(1e-5, 1e-2),
        meaning="Time constant of the gap-voltage averaging filter the controller sees; 0: none",
        source="chosen: a few to hundreds of pulse periods",
    )
    sparking_frequency: Literal["ignition_delay", "fixed"] = choice(
        choices=("ignition_delay", "fixed"),
        meaning="Sparking frequency F_s of eq. (5): 'ignition_delay' 1 / (t_d + t_on + t_off) or 'fixed' 1 / (t_on + "
                "t_off)",
    )
    model: str = choice(
        choices=tuple(PROCESS_MODELS), default="average",
        meaning="EDM process: 'average' (eqs. 5-7) or 'pulse' (stochastic pulse train)",
        source="chosen: average is the paper's",
    )
    wear_ratio: float = number(
        ge=0, le=10, default=0.0, unit="", typical=(1e-3, 0.5),
        meaning="Relative electrode wear: electrode volume lost per workpiece volume removed, over the electrode area "
                "(0: no wear)",
        source="below 1 % for a positive graphite or copper electrode on steel with long pulses (carbon deposition: "
               "Mohri et al., CIRP Annals 44(1), 1995; Kunieda et al., CIRP Annals 54(2), 2005); a few to tens of "
               "percent with short finishing pulses or a negative electrode (MODEL.md; the wear ratio rises with the "
               "pulse frequency: Juvkam-Wold, MIT thesis, 1967); lee2016: 0, chosen (the paper has no wear)",
    )

    def _check(self) -> None:
        if self.arc_voltage_v >= self.open_circuit_voltage_v:
            raise ParameterError(
                f"process.arc_voltage_v = {self.arc_voltage_v!r} is not allowed: it must be "
                f"< process.open_circuit_voltage_v ({self.open_circuit_voltage_v!r})."
            )
        reference_v = python_function(gap_voltage_v)(  # eq. (7) in Python: checking needs no compiler
            self.reference_ignition_delay_s, self.open_circuit_voltage_v, self.arc_voltage_v,
            self.pulse_on_time_s, self.pulse_off_time_s,
        )
        try:  # eq. (6) inverted at t_d,ref, in logarithms so that no power overflows
            log_gap = (
                math.log(self.reference_ignition_delay_s) - math.log(self.breakdown_coefficient)
            ) / self.breakdown_exponent
            gap = math.exp(log_gap)
        except OverflowError:
            gap = math.inf
        if not (math.isfinite(gap) and gap > 0.0):
            raise ParameterError(
                f"process.breakdown_coefficient = {self.breakdown_coefficient!r} and process.breakdown_exponent = "
                f"{self.breakdown_exponent!r} are not allowed with process.reference_ignition_delay_s = "
                f"{self.reference_ignition_delay_s!r}: the reference gap (t_d,ref / coefficient) ** (1 / exponent) "
                f"must be a finite number > 0, and it is {gap!r} m."
            )
        if self.short_circuit_voltage_v >= reference_v:
            raise ParameterError(
                f"process.short_circuit_voltage_v = {self.short_circuit_voltage_v!r} is not allowed: it must be "
                f"below the reference gap voltage ({reference_v:.4g} V), or a short circuit would drive the "
                "electrode further into the workpiece."
            )


@dataclass(frozen=True, kw_only=True)
class PulseParams(_Block):
    """The pulse-level process (``process.model = "pulse"``): its clock, its random laws,
    debris and arcs, and the thresholds that classify each pulse.

    The generator's on-time, off-time, open-circuit voltage, discharge current and arc
    (burning) voltage are those of ``[process]``. Every pulse draws its ignition delay from
    ``delay_law`` with the law's mean at the gap (eq. (6), or SPARC's hazard), shortened by
    debris; the laws are documented in :mod:`edmsim.components.process.pulse`.
    """

    section: ClassVar[str] = "pulse"
    window_s: float = number(
        gt=0, unit="s", typical=(2e-5, 1e-3),
        meaning="Pulse-clock window: the pulse train is simulated pulse by pulse over each window",
        source="chosen: a few to tens of pulse periods, below the 0.2 ms sensor filter",
    )
    seed: int = number(
        ge=0, le=2**53 - 1, unit="", typical=(0.0, 1e6),
        meaning="Seed of the counter-based random numbers (SplitMix64); same seed, same run to the bit",
        source="chosen: any whole number below 2**53; seeds 0 .. N-1 for N runs",
    )
    delay_law: Literal["exponential", "weibull", "sparc", "weibull_mixture"] = choice(
        choices=("exponential", "weibull", "sparc", "weibull_mixture"),
        meaning="Law of the ignition delay: 'exponential' (Laue) or 'weibull' with eq. (6)'s mean, 'sparc' (SPARC's "
                "hazard ln 2 / (0.48 g² - 3.69 g + 14.05) per µs, g in µm) or 'weibull_mixture' (two Weibull regimes "
                "split at a critical gap)",
        source="von Laue 1925; Kunieda et al., CIRP Annals 54(2), 2005; IEC 62539 for Weibull; SPARC "
               "(github.com/geduardo/SPARC, MIT); Esteves et al., JMMP 7(5), 177, 2023 for the mixture",
    )
    weibull_shape: float = number(
        gt=0, le=100, unit="", typical=(1.0, 4.0),
        meaning="Weibull shape k of the ignition delay (k = 1 is exponential)",
        source="IEC 62539 / IEEE 930: breakdown-time shapes of a few",
    )
    open_timeout_s: float = number(
        gt=0, unit="s", typical=(1e-5, 1e-2),
        meaning="Longest wait for breakdown before the generator ends the pulse as open",
        source="chosen: 100 on-times, far beyond the 2 us reference delay",
    )
    crater_cv: float = number(
        ge=0, le=10, unit="", typical=(0.1, 0.6),
        meaning="Coefficient of variation of the lognormal crater volume",
        source="chosen: single-discharge crater volumes scatter by tens of percent",
    )
    arcs_enabled: bool = switch(
        default=True,
        meaning="Arcs on (clean-gap arcs from incomplete deionisation and debris arcs)",
        source="chosen",
    )
    deionisation_time_s: float = number(
        ge=0, unit="s", typical=(0.0, 5e-6),
        meaning="Deionisation time constant: a clean gap arcs with probability exp(-t_off / tau)",
        source="chosen: plasma channels deionise in a few us (Kunieda et al. 2005)",
    )
    arc_removal_fraction: float = number(
        ge=0, le=1, unit="", typical=(0.0, 1.0),
        meaning="Removal of an arc relative to a normal discharge",
        source="chosen: arcs burn at one spot and remove less",
    )
    debris_enabled: bool = switch(
        default=True,
        meaning="Debris concentration state on (removal adds debris, flushing removes it)",
        source="chosen",
    )
    flushing_time_s: float = number(
        gt=0, unit="s", typical=(1e-4, 1e-1),
        meaning="Flushing time constant at the reference gap; it scales as (gap_ref / gap)**2",
        source="chosen: Poiseuille flow in a slot; ms for side flushing of a 1 cm2 face",
    )
    debris_delay_fraction: float = number(
        gt=0, unit="", typical=(1e-4, 1e-1),
        meaning="Debris volume fraction that halves eq. (6)'s ignition delay",
        source="chosen: debris lowers the breakdown strength (Schumacher, CIRP Annals 1990)",
    )
    debris_arc_fraction: float = number(
        gt=0, unit="", typical=(1e-4, 1e-1),
        meaning="Debris volume fraction scale of the arc probability 1 - exp(-c / c_arc)",
        source="chosen: arcs rise with contamination (Schumacher 1990)",
    )
    debris_bridge_fraction: float = number(
        gt=0, unit="", typical=(1e-4, 1.0),
        meaning="Debris volume fraction scale of a debris-bridge short at the reference gap",
        source="chosen: bridges need dense debris across a narrow gap",
    )
    open_current_threshold_a: float = number(
        gt=0, unit="A", typical=(0.1, 5.0),
        meaning="A pulse whose current stays below this is open",
        source="chosen: a small fraction of the discharge current",
    )
    short_voltage_threshold_v: float = number(
        gt=0, unit="V", typical=(2.0, 15.0),
        meaning="A discharge below this voltage is a short circuit",
        source="chosen: below the 20-25 V burning voltage of a spark",
    )
    arc_delay_threshold_s: float = number(
        ge=0, unit="s", typical=(0.0, 5e-7),
        meaning="A discharge with a shorter ignition delay is an arc",
        source="chosen: delay-based arc detection, as pulse discriminators do",
    )
    mixture_critical_gap_m: float = number(
        gt=0, default=9.0e-6, unit="m", typical=(5e-6, 2e-5),
        meaning="Weibull mixture: the critical gap where the fast regime gives way to the slow one",
        source="Esteves, Hensen, Kuffa & Wegener, JMMP 7(5), 177, 2023: about 8-10 µm in wire EDM",
    )
    mixture_transition_gap_m: float = number(
        gt=0, default=1.0e-6, unit="m", typical=(1e-7, 5e-6),
        meaning="Weibull mixture: width of the logistic switch between the regimes around the critical gap",
        source="chosen: the source gives a critical value, not a width",
    )
    mixture_fast_shape: float = number(
        gt=0, le=100, default=1.0, unit="", typical=(0.5, 4.0),
        meaning="Weibull mixture: shape of the fast (narrow-gap) regime; the slow regime's is weibull_shape",
        source="chosen: the source gives no value here",
    )
    mixture_fast_delay_fraction: float = number(
        gt=0, default=0.1, unit="", typical=(0.01, 1.0),
        meaning="Weibull mixture: mean delay of the fast regime over eq. (6)'s (the slow regime's)",
        source="chosen: the source gives no value here",
    )


@dataclass(frozen=True, kw_only=True)
class MotionParams(_Block):
    """Servo motions of real EDM machines (:mod:`edmsim.components.servo_motions`): a
    periodic jump (retract by ``jump_height_m`` and approach again, at ``jump_speed_m_s``,
    every ``jump_period_s``) for flushing, and a retract by ``short_retract_height_m`` when a
    pulse window spends at least ``short_retract_fraction`` of its time in short circuit."""

    section: ClassVar[str] = "motions"
    jump_enabled: bool = switch(
        default=False,
        meaning="Periodic jump (retract and approach) for flushing",
        source="chosen: off by default",
    )
    jump_height_m: float = number(
        gt=0, unit="m", typical=(5e-5, 2e-3),
        meaning="Jump height above the working position",
        source="chosen: 0.05-2 mm jumps",
    )
    jump_period_s: float = number(
        gt=0, unit="s", typical=(0.05, 5.0),
        meaning="Time from one jump's start to the next",
        source="chosen: jumps every 0.1-few s",
    )
    jump_speed_m_s: float = number(
        gt=0, unit="m/s", typical=(1e-3, 0.1),
        meaning="Electrode speed of the jump's reference, up and down",
        source="chosen: tens of mm/s, as real EDM axes",
    )
    short_retract_enabled: bool = switch(
        default=False,
        meaning="Retract when a pulse window is mostly short circuit",
        source="chosen",
    )
    short_retract_height_m: float = number(
        gt=0, unit="m", typical=(5e-6, 2e-4),
        meaning="Height of the retract on short circuit",
        source="chosen",
    )
    short_retract_fraction: float = number(
        gt=0, le=1, unit="", typical=(0.1, 1.0),
        meaning="Share of a window's time in short circuit that triggers a retract",
        source="chosen",
    )

    def _check(self) -> None:
        travel_s = 2.0 * self.jump_height_m / self.jump_speed_m_s
        if self.jump_enabled and self.jump_period_s <= travel_s:
            raise ParameterError(
                f"motions.jump_period_s = {self.jump_period_s!r} is not allowed: it must be longer than the jump's "
                f"travel up and down, 2 jump_height_m / jump_speed_m_s = {travel_s:.4g} s."
            )

    @property
    def any_enabled(self) -> bool:
        """Whether any motion is on (the system then has the motions component)."""
        return self.jump_enabled or self.short_retract_enabled


@dataclass(frozen=True, kw_only=True)
class ExperimentParams(_Block):
    """Inputs and durations of the paper's three experiments (its section 3)."""

    section: ClassVar[str] = "experiment"
    open_loop_voltage_v: float = number(
        gt=0, unit="V", typical=(1.0, 200.0),
        meaning="Open-loop step voltage (Fig. 9)",
        source="chosen: within the amplifier's typical range",
    )
    open_loop_duration_s: float = number(
        gt=0, unit="s", typical=(1e-3, 10.0),
        meaning="Open-loop run duration",
        source="chosen: several mechanical time constants",
    )
    servo_duration_s: float = number(
        gt=0, unit="s", typical=(1e-3, 60.0),
        meaning="Servo run duration",
        source="chosen: milliseconds to a minute",
    )
    edm_duration_s: float = number(
        gt=0, unit="s", typical=(1e-3, 600.0),
        meaning="EDM run duration",
        source="chosen: milliseconds to minutes of machining",
    )
    initial_electrode_position_m: float = number(
        gt=0, unit="m", typical=(1e-5, 0.05),
        meaning="Initial electrode position z(0) above the workpiece surface (the paper: 280 µm)",
        source="chosen: from the working gap to a 50 mm approach",
    )
    servo_target_position_m: float = number(
        ge=0, unit="m", typical=(1e-6, 0.05),
        meaning="Electrode position the servo experiment commands (the paper: the 21.13 µm reference gap; a fixed "
                "value, it does not follow process.reference_ignition_delay_s)",
        source="chosen: up to a 50 mm move",
    )


@dataclass(frozen=True, kw_only=True)
class SolverParams(_Block):
    """Adaptive Dormand-Prince 5(4) with event location at every switch; with ``method =
    "auto"`` (the default) a stiff phase goes on with the L-stable Rosenbrock method Rodas4.

    ``atol`` is relative to a per-state scale (1 A, 1 rad/s, 1 rad, 1 V, 1 um, 1 J).
    ``max_step_s`` bounds the step (guards are checked inside each step, so it is not needed
    to catch a switch); a batch holds ``max_step_s / output_interval_s`` rows more per variant.
    """

    section: ClassVar[str] = "solver"
    rtol: float = number(
        gt=0, le=0.1, unit="", typical=(1e-12, 1e-3),
        meaning="Relative tolerance of the adaptive integrator",
        source="chosen: round-off below 1e-12, poor event timing above 1e-3",
    )
    atol: float = number(
        gt=0, le=0.1, unit="", typical=(1e-13, 1e-3),
        meaning="Absolute tolerance, relative to each state's scale (1 A, 1 rad/s, 1 rad, 1 V, 1 µm, 1 J)",
        source="chosen: as rtol",
    )
    max_step_s: float = number(
        gt=0, unit="s", typical=(1e-6, 10.0),
        meaning="Largest step the integrator takes (guards are checked inside every step, so it is not needed to catch "
                "a switch; a batch variant holds max_step_s / output_interval_s more output rows)",
        source="chosen: 1 µs to a long run's length",
    )
    output_interval_s: float = number(
        gt=0, unit="s", typical=(1e-7, 0.1),
        meaning="Interval between output samples",
        source="chosen: from pulse-level detail to coarse long runs",
    )
    max_steps: int = number(
        ge=1, le=1e12, unit="", typical=(1e3, 1e10),
        meaning="Largest number of steps a run may take before it fails",
        source="chosen: enough for minutes of simulated time",
    )
    method: str = choice(
        choices=("auto", "dopri5"), default="auto",
        meaning="Integration method: 'auto' goes on from Dormand-Prince 5(4) with the L-stable Rosenbrock method "
                "Rodas4 while a phase is stiff (Hairer's stiffness test), 'dopri5' keeps Dormand-Prince throughout",
    )


BLOCKS: dict[str, type[_Block]] = {
    cls.section: cls
    for cls in (
        MotorParams,
        FrictionLawParams,
        DeadZoneParams,
        SaturationParams,
        GearLawParams,
        DrivetrainParams,
        ControllerParams,
        ProcessParams,
        PulseParams,
        MotionParams,
        ExperimentParams,
        SolverParams,
    )
}
"""The parameter block class of each section, in the order of a parameter file."""

_NONLINEAR_BLOCKS = ("friction", "dead_zone", "saturation", "backlash")
_LAW_SECTIONS = ("friction", "backlash")
"""The plant-law sections: their default kind is written as no ``kind``."""


@dataclass(frozen=True, kw_only=True)
class SystemParams:
    """The whole system: one block per section, as in the TOML file."""

    motor: MotorParams
    friction: FrictionLawParams
    dead_zone: DeadZoneParams
    saturation: SaturationParams
    backlash: GearLawParams
    drivetrain: DrivetrainParams
    controller: ControllerParams
    process: ProcessParams
    pulse: PulseParams
    motions: MotionParams
    experiment: ExperimentParams
    solver: SolverParams

    def __post_init__(self) -> None:
        for name, cls in BLOCKS.items():
            if not isinstance(getattr(self, name), cls):
                raise ParameterError(f"{name} = {getattr(self, name)!r} has the wrong type: expected {cls.__name__}.")
        interval = self.solver.output_interval_s
        for name in ("open_loop_duration_s", "servo_duration_s", "edm_duration_s"):
            duration = getattr(self.experiment, name)
            rows = duration / interval
            if rows < 1.0 or abs(rows - round(rows)) > 1e-6 * rows or rows > 1e7:
                raise ParameterError(
                    f"experiment.{name} = {duration!r} is not allowed with solver.output_interval_s = {interval!r}: "
                    "it must be a whole multiple of the output interval, with 1 to 10 million rows."
                )
        if self.backlash.kind == "ideal" and self.drivetrain.guideway_friction_n > 0.0:
            raise ParameterError(
                f"drivetrain.guideway_friction_n = {self.drivetrain.guideway_friction_n!r} is not allowed with "
                "backlash.kind = 'ideal': the rigid contact has no guideway stuck state; set it to 0 or use the "
                "'elastic' gear law."
            )
        if self.experiment.servo_target_position_m >= self.experiment.initial_electrode_position_m:
            raise ParameterError(
                f"experiment.servo_target_position_m = {self.experiment.servo_target_position_m!r} is not allowed: "
                "it must be < experiment.initial_electrode_position_m "
                f"({self.experiment.initial_electrode_position_m!r})."
            )

    def with_solver(self, solver: Any) -> SystemParams:
        """A copy with the ``[solver]`` block ``solver``, checked like any other (it must be a
        :class:`SolverParams` that fits the experiment durations)."""
        if not isinstance(solver, SolverParams):
            raise ParameterError(
                f"solver = {solver!r} has the wrong type: expected a SolverParams, e.g. params.solver.replace(...)."
            )
        return dataclasses.replace(self, solver=solver)

    def linear(self) -> SystemParams:
        """The linear model: every servo nonlinearity off (friction, dead zone, saturation, backlash)."""
        changes = {name: getattr(self, name).replace(enabled=False) for name in _NONLINEAR_BLOCKS}
        return dataclasses.replace(self, **changes)

    def model(self, name: Literal["linear", "nonlinear"]) -> SystemParams:
        """``"linear"`` gives :meth:`linear`; ``"nonlinear"`` gives these parameters unchanged."""
        if name == "linear":
            return self.linear()
        if name == "nonlinear":
            return self
        raise ParameterError(f"model = {name!r} is not allowed: choose 'linear' or 'nonlinear'.")

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Nested plain dict, section -> field -> value (the TOML layout). The default plant
        laws (of friction, of the gear contact) write no ``kind``, so a file of them, and
        every digest of one, is what it was before the laws had kinds."""
        blocks = {name: dataclasses.asdict(getattr(self, name)) for name in BLOCKS}
        for section in _LAW_SECTIONS:
            if getattr(self, section).kind == next(iter(kinds(section))):
                del blocks[section]["kind"]
        return blocks

    def block_class(self, section: str, kind: Any = None) -> type[_Block]:
        """The block class of ``section``: the one in use, or for a section with kinds that of ``kind``."""
        if kinds(section) and kind is not None and kind != getattr(self, section).kind:
            return kind_class(section, kind)
        return type(getattr(self, section))

    def replace_block(self, section: str, values: dict[str, Any]) -> _Block:
        """Block ``section`` with ``values`` changed; a new ``kind`` (of the controller, of a
        plant law) starts from that kind's defaults."""
        kind = values.get("kind") if kinds(section) else None
        if kind is not None and kind != getattr(self, section).kind:
            return self.block_class(section, kind)(**values)
        return getattr(self, section).replace(**values)

    def with_values(self, values: dict[str, Any]) -> SystemParams:
        """A copy with dotted-path values changed, e.g. ``{"controller.kp_v_per_m": 3e5}``."""
        if not isinstance(values, Mapping):
            raise ParameterError(
                f"values = {values!r} has the wrong type: expected a dict of 'section.field' paths to values, "
                "e.g. {'controller.kp_v_per_m': 3e5}."
            )
        sections: dict[str, dict[str, Any]] = {}
        for path, value in values.items():
            if not isinstance(path, str):
                raise ParameterError(
                    f"parameter path {path!r} has the wrong type: expected a string 'section.field', "
                    "e.g. 'controller.kp_v_per_m'."
                )
            section, _, key = path.partition(".")
            sections.setdefault(section, {})[key] = value
        for section, kv in sections.items():
            known = dataclasses.fields(self.block_class(section, kv.get("kind"))) if section in BLOCKS else ()
            fields = {f.name for f in known}
            for key in kv:
                if key not in fields:
                    valid = [f"{section}.{name}" for name in fields]
                    raise unknown_path(f"{section}.{key}", valid, list(all_parameter_info()))
        changes: dict[str, Any] = {s: self.replace_block(s, kv) for s, kv in sections.items()}
        return dataclasses.replace(self, **changes)


def checked_params(params: object) -> SystemParams:
    """``params`` if it is a :class:`SystemParams`, else a one-sentence refusal."""
    if not isinstance(params, SystemParams):
        raise ParameterError(
            f"params = {params!r:.80} has the wrong type: expected SystemParams, e.g. edmsim.lee2016()."
        )
    return params


def matched_control_gain_m_per_v(params: SystemParams) -> float:
    """The EDM loop gain ``Kc`` matched to the process values: ``1 / (dVg/d delta)`` at the
    reference gap (:func:`~edmsim.components.process.equations.gap_voltage_slope_v_per_m`),
    so that near the reference the EDM loop has the position loop's gain, as the ``lee2016``
    preset chose it.

    ``process.control_gain_m_per_v`` is a fixed input: it does not follow the process values.
    To keep it matched after changing them, set it to this value:

    >>> from edmsim import lee2016
    >>> params = lee2016().with_values({"process.pulse_off_time_s": 20e-6})
    >>> params = params.with_values({"process.control_gain_m_per_v": matched_control_gain_m_per_v(params)})
    """
    p = params.process
    return 1.0 / gap_voltage_slope_v_per_m(
        p.reference_ignition_delay_s, p.breakdown_coefficient, p.breakdown_exponent, p.open_circuit_voltage_v,
        p.arc_voltage_v, p.pulse_on_time_s, p.pulse_off_time_s,
    )

