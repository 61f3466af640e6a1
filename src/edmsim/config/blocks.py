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
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any, ClassVar, Literal

from edmsim.compiler.jit import python_function
from edmsim.components.friction.karnopp import FrictionParams
from edmsim.components.process.equations import gap_voltage_slope_v_per_m, gap_voltage_v
from edmsim.errors import ParameterError
from edmsim.parameters.block import ControllerParams, FrictionLawParams, _Block, _num, _rule
from edmsim.parameters.info import unknown_path

__all__ = [
    "MotorParams",
    "FrictionParams",
    "DeadZoneParams",
    "SaturationParams",
    "BacklashParams",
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
    "matched_control_gain_m_per_v",
]


@dataclass(frozen=True, kw_only=True)
class MotorParams(_Block):
    """Permanent-magnet DC motor, eqs. (1)-(2) of Lee et al. 2016 (corrected, MODEL.md).

    The viscous friction ``B`` is linear and therefore part of the linear model too. In SI
    units an ideal PMDC motor has ``Kt = Ke``; unequal values (as datasheets round them)
    are accepted, but then the electrical and mechanical power no longer balance exactly.
    """

    section: ClassVar[str] = "motor"
    armature_resistance_ohm: float = _num(gt=0)
    armature_inductance_h: float = _num(gt=0)
    torque_constant_nm_per_a: float = _num(gt=0)
    back_emf_constant_v_s_per_rad: float = _num(gt=0)
    rotor_inertia_kg_m2: float = _num(gt=0)
    viscous_friction_nm_s_per_rad: float = _num(ge=0)


@dataclass(frozen=True, kw_only=True)
class DeadZoneParams(_Block):
    """Dead band on the drive input voltage (Fig. 5): ``y = 0`` for ``|x| <= d``, else ``x - d sgn(x)``."""

    section: ClassVar[str] = "dead_zone"
    enabled: bool = True
    half_width_v: float = _num(ge=0)


@dataclass(frozen=True, kw_only=True)
class SaturationParams(_Block):
    """Amplifier supply rail: it limits the voltage at the motor terminals, after the dead
    band on the input. The controllers limit their command at the input range (rail plus
    dead band), and the PID's conditional clamping holds the integrator while the command is
    limited *and* the error would push it further into the limit."""

    section: ClassVar[str] = "saturation"
    enabled: bool = True
    voltage_limit_v: float = _num(gt=0)


@dataclass(frozen=True, kw_only=True)
class BacklashParams(_Block):
    """Gear backlash of total width ``2 b`` at the screw side (Fig. 6b), elastic contact.

    Inside the gap motor and screw are decoupled and each keeps its inertia. In contact the
    gear transmits ``max(0, k (|phi| - b) + c dphi/dt)`` (pushing only).
    """

    section: ClassVar[str] = "backlash"
    enabled: bool = True
    half_width_rad: float = _num(ge=0)
    contact_stiffness_nm_per_rad: float = _num(gt=0)
    contact_damping_nm_s_per_rad: float = _num(ge=0)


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
    gear_ratio: float = _num(gt=0)
    screw_inertia_kg_m2: float = _num(gt=0)
    screw_viscous_friction_nm_s_per_rad: float = _num(ge=0)
    lead_m: float = _num(gt=0)
    ram_mass_kg: float = _num(ge=0)
    gravity_acceleration_m_s2: float = _num(ge=0, default=0.0)
    guideway_friction_n: float = _num(ge=0, default=0.0)


def kinds(section: str) -> dict[str, ModuleType]:
    """The registry of a section whose block is chosen by its ``kind``: the controller kinds
    (:mod:`edmsim.components.controllers`) and the friction laws
    (:mod:`edmsim.components.friction`), each module with its block ``Params``; empty for
    the other sections."""
    if section == "controller":
        from edmsim.components.controllers import CONTROLLERS

        return CONTROLLERS
    if section == "friction":
        from edmsim.components.friction import FRICTION_LAWS

        return FRICTION_LAWS
    return {}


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
    """The parameter block of ``kind`` in ``section`` (a controller kind, a friction law), or a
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
    open_circuit_voltage_v: float = _num(gt=0)
    arc_voltage_v: float = _num(gt=0)
    short_circuit_voltage_v: float = _num(ge=0)
    gap_current_a: float = _num(gt=0)
    pulse_on_time_s: float = _num(gt=0)
    pulse_off_time_s: float = _num(gt=0)
    removal_constant: float = _num(ge=0)
    material_factor_m3_per_j: float = _num(ge=0)
    electrode_area_m2: float = _num(gt=0)
    breakdown_coefficient: float = _num(gt=0)
    breakdown_exponent: float = _num(gt=0)
    reference_ignition_delay_s: float = _num(gt=0)
    control_gain_m_per_v: float = _num(gt=0)
    voltage_filter_time_s: float = _num(ge=0)
    sparking_frequency: Literal["ignition_delay", "fixed"] = field(
        metadata=_rule(choices=("ignition_delay", "fixed"))
    )
    model: Literal["average", "pulse"] = field(default="average", metadata=_rule(choices=("average", "pulse")))
    wear_ratio: float = _num(ge=0, le=10, default=0.0)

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
    window_s: float = _num(gt=0)
    seed: int = _num(ge=0, le=2**53 - 1)
    delay_law: Literal["exponential", "weibull", "sparc", "weibull_mixture"] = field(
        metadata=_rule(choices=("exponential", "weibull", "sparc", "weibull_mixture"))
    )
    weibull_shape: float = _num(gt=0, le=100)
    open_timeout_s: float = _num(gt=0)
    crater_cv: float = _num(ge=0, le=10)
    arcs_enabled: bool = True
    deionisation_time_s: float = _num(ge=0)
    arc_removal_fraction: float = _num(ge=0, le=1)
    debris_enabled: bool = True
    flushing_time_s: float = _num(gt=0)
    debris_delay_fraction: float = _num(gt=0)
    debris_arc_fraction: float = _num(gt=0)
    debris_bridge_fraction: float = _num(gt=0)
    open_current_threshold_a: float = _num(gt=0)
    short_voltage_threshold_v: float = _num(gt=0)
    arc_delay_threshold_s: float = _num(ge=0)
    mixture_critical_gap_m: float = _num(gt=0, default=9.0e-6)
    mixture_transition_gap_m: float = _num(gt=0, default=1.0e-6)
    mixture_fast_shape: float = _num(gt=0, le=100, default=1.0)
    mixture_fast_delay_fraction: float = _num(gt=0, default=0.1)


@dataclass(frozen=True, kw_only=True)
class MotionParams(_Block):
    """Servo motions of real EDM machines (:mod:`edmsim.components.servo_motions`): a
    periodic jump (retract by ``jump_height_m`` and approach again, at ``jump_speed_m_s``,
    every ``jump_period_s``) for flushing, and a retract by ``short_retract_height_m`` when a
    pulse window spends at least ``short_retract_fraction`` of its time in short circuit."""

    section: ClassVar[str] = "motions"
    jump_enabled: bool = False
    jump_height_m: float = _num(gt=0)
    jump_period_s: float = _num(gt=0)
    jump_speed_m_s: float = _num(gt=0)
    short_retract_enabled: bool = False
    short_retract_height_m: float = _num(gt=0)
    short_retract_fraction: float = _num(gt=0, le=1)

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
    open_loop_voltage_v: float = _num(gt=0)
    open_loop_duration_s: float = _num(gt=0)
    servo_duration_s: float = _num(gt=0)
    edm_duration_s: float = _num(gt=0)
    initial_electrode_position_m: float = _num(gt=0)
    servo_target_position_m: float = _num(ge=0)


@dataclass(frozen=True, kw_only=True)
class SolverParams(_Block):
    """Adaptive Dormand-Prince 5(4) with event location at every switch; with ``method =
    "auto"`` (the default) a stiff phase goes on with the L-stable Rosenbrock method Rodas4.

    ``atol`` is relative to a per-state scale (1 A, 1 rad/s, 1 rad, 1 V, 1 um, 1 J).
    ``max_step_s`` bounds the step (guards are checked inside each step, so it is not needed
    to catch a switch); a batch holds ``max_step_s / output_interval_s`` rows more per variant.
    """

    section: ClassVar[str] = "solver"
    rtol: float = _num(gt=0, le=0.1)
    atol: float = _num(gt=0, le=0.1)
    max_step_s: float = _num(gt=0)
    output_interval_s: float = _num(gt=0)
    max_steps: int = _num(ge=1, le=1e12)
    method: str = _num(default="auto", choices=("auto", "dopri5"))


BLOCKS: dict[str, type[_Block]] = {
    cls.section: cls
    for cls in (
        MotorParams,
        FrictionLawParams,
        DeadZoneParams,
        SaturationParams,
        BacklashParams,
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


@dataclass(frozen=True, kw_only=True)
class SystemParams:
    """The whole system: one block per section, as in the TOML file."""

    motor: MotorParams
    friction: FrictionLawParams
    dead_zone: DeadZoneParams
    saturation: SaturationParams
    backlash: BacklashParams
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
        """Nested plain dict, section -> field -> value (the TOML layout). The default friction
        law writes no ``kind``, so a Karnopp file, and every digest of one, is what it was
        before the laws had kinds."""
        blocks = {name: dataclasses.asdict(getattr(self, name)) for name in BLOCKS}
        if self.friction.kind == next(iter(kinds("friction"))):
            del blocks["friction"]["kind"]
        return blocks

    def block_class(self, section: str, kind: Any = None) -> type[_Block]:
        """The block class of ``section``: the one in use, or for a section with kinds that of ``kind``."""
        if kinds(section) and kind is not None and kind != getattr(self, section).kind:
            return kind_class(section, kind)
        return type(getattr(self, section))

    def replace_block(self, section: str, values: dict[str, Any]) -> _Block:
        """Block ``section`` with ``values`` changed; a new ``kind`` (of the controller, of the
        friction law) starts from that kind's defaults."""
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
                    raise unknown_path(f"{section}.{key}", [f"{section}.{name}" for name in fields])
        changes: dict[str, Any] = {s: self.replace_block(s, kv) for s, kv in sections.items()}
        return dataclasses.replace(self, **changes)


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

