"""The paper's three experiments (its section 3) and the one entry point, :func:`simulate`.

* ``open-loop``: a voltage step on the motor, motor speed (Fig. 9).
* ``servo``: closed-loop PID position control of the electrode (Figs. 10-11).
* ``edm``: the complete system, PID on the gap voltage, electrode from 280 um to the
  reference gap at t_d,ref = 2 us (Fig. 12).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import cache
from typing import Literal

from edmsim.components import gap_sensor, position_reference, servo_motions, voltage_step
from edmsim.components.base import Component
from edmsim.components.controllers import CONTROLLERS, controller_label
from edmsim.components.plant import with_plant
from edmsim.components.process import PROCESS_MODELS
from edmsim.components.process.equations import reference_gap_m
from edmsim.config.blocks import SolverParams, SystemParams
from edmsim.engine.system import System
from edmsim.errors import ParameterError, SimulationError
from edmsim.parameters.info import format_value
from edmsim.simulation.result import SimulationResult
from edmsim.solver.status import STATUS_OK

__all__ = [
    "DURATION_FIELDS", "EXPERIMENTS", "FIG12_LEVEL_M", "Experiment", "ideal_open_loop_speed_rad_s", "recorded_signals",
    "simulate", "system_for", "system_of",
]

Model = Literal["linear", "nonlinear"]

_MOTION_COLUMNS = (
    "time_s",
    "voltage_cmd_v",
    "motor_voltage_v",
    "current_a",
    "motor_speed_rad_s",
    "motor_angle_rad",
    "electrode_position_m",
    "electrode_velocity_m_s",
)
_PROCESS_COLUMNS = ("workpiece_position_m", "gap_m", "ignition_delay_s", "gap_voltage_v", "measured_gap_voltage_v")


DURATION_FIELDS = {
    "open-loop": "experiment.open_loop_duration_s", "servo": "experiment.servo_duration_s",
    "edm": "experiment.edm_duration_s",
}
"""The parameter of each experiment's duration."""

FIG12_LEVEL_M = 17.5e-6
"""The gap at which the paper reads its Fig. 12 times ("10 µs" linear, "about 90 µs" nonlinear)."""


def ideal_open_loop_speed_rad_s(params: SystemParams) -> float:
    """Steady speed of the linear motor under the step: ``Kt U / (R B_eq + Kt Ke)``, eqs. (1)-(2)."""
    m, d = params.motor, params.drivetrain
    b_eq = m.viscous_friction_nm_s_per_rad + d.screw_viscous_friction_nm_s_per_rad / d.gear_ratio**2
    kt, ke = m.torque_constant_nm_per_a, m.back_emf_constant_v_s_per_rad
    return kt * params.experiment.open_loop_voltage_v / (m.armature_resistance_ohm * b_eq + kt * ke)


@dataclass(frozen=True)
class Experiment:
    """What an experiment runs, which signal its metrics judge, and what its CSV holds.

    ``scale`` is the experiment's own size of the tracked signal, of which the settling and
    limit-cycle band is 2 %; ``level``, if any, a level whose first crossing is timed.
    ``title_template`` names the run's ``{controller}`` and ``{start}`` position
    (:meth:`title`); ``plain_title`` is the title over runs of several controllers.
    Its system is a composition: the servo drive, what drives it (``source``: a voltage
    step, a position reference, or the gap-voltage sensor), the controller when the source
    gives an error, and the EDM process when there is a workpiece.
    """

    name: str
    source: Component
    title_template: str
    plain_title: str
    figure: str
    duration_s: Callable[[SystemParams], float]
    tracked: str
    tracked_unit: str
    initial: Callable[[SystemParams], float]
    reference: Callable[[SystemParams], float]
    velocity: str
    velocity_unit: str
    scale: Callable[[SystemParams], float]
    level: Callable[[SystemParams], float] | None = None
    has_workpiece: bool = False

    @property
    def csv_columns(self) -> tuple[str, ...]:
        """The trace columns written to CSV (SI, unit in the name)."""
        return _MOTION_COLUMNS + (_PROCESS_COLUMNS if self.has_workpiece else ())

    def title(self, params: SystemParams | None = None) -> str:
        """The experiment's title for a run of ``params``: its controller and start position
        filled in (without ``params``: neither, for a title over several runs)."""
        if params is None:
            return self.plain_title
        start = format_value("experiment.initial_electrode_position_m", params.experiment.initial_electrode_position_m)
        return self.title_template.format(controller=controller_label(params.controller.kind), start=start)

    @property
    def metric_signals(self) -> tuple[str, ...]:
        """The signals :attr:`SimulationResult.metrics` reads (besides ``time_s``)."""
        return (self.tracked, self.velocity, "short_circuit_time_s")

    @property
    def closed_loop(self) -> bool:
        """Whether a controller acts on the source's error."""
        return "control_error_m" in self.source.outputs

    def components(
        self, controller: str = "pid", process: str = "average", motions: bool = False, friction: str = "karnopp"
    ) -> tuple[Component, ...]:
        """The components of this experiment's system, with the controller of kind ``controller``,
        the EDM process ``process``, with ``motions`` the servo motions between the gap
        sensor and the controller, and the friction law ``friction``'s component if it has one."""
        parts = [self.source]
        if self.closed_loop:
            parts.append(CONTROLLERS[controller].COMPONENT)
        if self.has_workpiece:
            parts.append(PROCESS_MODELS[process].COMPONENT)
            if motions:
                parts[0] = servo_motions.SENSOR_COMPONENT
                parts.append(servo_motions.COMPONENT)
        return with_plant(parts, friction)


EXPERIMENTS: dict[str, Experiment] = {
    "open-loop": Experiment(
        name="open-loop",
        source=voltage_step.COMPONENT,
        title_template="Open-loop motor speed after a voltage step",
        plain_title="Open-loop motor speed after a voltage step",
        figure="Fig. 9",
        duration_s=lambda p: p.experiment.open_loop_duration_s,
        tracked="motor_speed_rad_s",
        tracked_unit="rad_s",
        initial=lambda p: 0.0,
        reference=ideal_open_loop_speed_rad_s,
        velocity="motor_speed_rad_s",
        velocity_unit="rad_s",
        scale=ideal_open_loop_speed_rad_s,
    ),
    "servo": Experiment(
        name="servo",
        source=position_reference.COMPONENT,
        title_template="Closed-loop {controller} servo, electrode position",
        plain_title="Closed-loop servo, electrode position",
        figure="Figs. 10-11",
        duration_s=lambda p: p.experiment.servo_duration_s,
        tracked="electrode_position_m",
        tracked_unit="m",
        initial=lambda p: p.experiment.initial_electrode_position_m,
        reference=lambda p: p.experiment.servo_target_position_m,
        velocity="electrode_velocity_m_s",
        velocity_unit="m_s",
        scale=lambda p: p.experiment.initial_electrode_position_m - p.experiment.servo_target_position_m,
    ),
    "edm": Experiment(
        name="edm",
        source=gap_sensor.COMPONENT,
        title_template="Complete EDM system ({controller} on the gap voltage), gap from {start} to the reference gap",
        plain_title="Complete EDM system, gap to the reference gap",
        figure="Fig. 12",
        duration_s=lambda p: p.experiment.edm_duration_s,
        tracked="gap_m",
        tracked_unit="m",
        initial=lambda p: p.experiment.initial_electrode_position_m,
        reference=reference_gap_m,
        velocity="electrode_velocity_m_s",
        velocity_unit="m_s",
        scale=reference_gap_m,
        level=lambda p: FIG12_LEVEL_M,
        has_workpiece=True,
    ),
}
"""The paper's three experiments by name: ``open-loop`` (Fig. 9), ``servo`` (Figs. 10-11), ``edm`` (Fig. 12)."""


def experiment_spec(experiment: str) -> Experiment:
    """The experiment named ``experiment``, or a one-sentence error."""
    if experiment not in EXPERIMENTS:
        raise ParameterError(
            f"experiment = {experiment!r} is unknown: choose one of {', '.join(map(repr, EXPERIMENTS))}."
        )
    return EXPERIMENTS[experiment]


def check_solver(params: SystemParams, experiment: str, solver: SolverParams) -> None:
    """A one-run ``solver`` override: a :class:`SolverParams` whose output interval divides
    this experiment's duration into 1 to 10 million rows (the rule a parameter file obeys
    for every experiment)."""
    if not isinstance(solver, SolverParams):
        raise ParameterError(
            f"solver = {solver!r} has the wrong type: expected a SolverParams, e.g. params.solver.replace(...)."
        )
    spec = experiment_spec(experiment)
    duration, interval = spec.duration_s(params), solver.output_interval_s
    rows = duration / interval
    if rows < 1.0 or abs(rows - round(rows)) > 1e-6 * rows or rows > 1e7:
        field = DURATION_FIELDS[experiment]
        raise ParameterError(
            f"solver.output_interval_s = {interval!r} is not allowed with {field} = {duration!r}: the duration"
            " must be a whole multiple of the output interval, with 1 to 10 million rows."
        )


@cache
def system_for(
    experiment: str, controller: str = "pid", process: str = "average", motions: bool = False,
    friction: str = "karnopp",
) -> System:
    """The compiled system of ``experiment`` with a controller of kind ``controller``, the
    EDM process ``process``, the servo motions if ``motions`` and the friction law
    ``friction`` (one per Python process, built on first use; the open loop has no
    controller, only ``edm`` has a process)."""
    spec = experiment_spec(experiment)
    if not spec.has_workpiece:
        process, motions = "average", False
    if not spec.closed_loop:
        return System(spec.components(friction=friction))
    return System(spec.components(controller, process, motions, friction))


def system_of(params: SystemParams, experiment: str) -> System:
    """The compiled system that runs ``params`` in ``experiment``: its controller kind,
    process model, servo motions and friction law."""
    return system_for(
        experiment, params.controller.kind, params.process.model, params.motions.any_enabled, params.friction.kind
    )


def simulate(
    params: SystemParams,
    experiment: str = "edm",
    model: Model = "nonlinear",
    *,
    solver: SolverParams | None = None,
    signals: Iterable[str] | None = None,
    progress: bool = False,
) -> SimulationResult:
    """Run one experiment on one model and return its :class:`SimulationResult`.

    ``model="linear"`` switches every servo nonlinearity off (:meth:`SystemParams.linear`);
    the EDM process equations are the same in both. ``solver`` overrides ``params.solver``.
    ``signals`` records only those signals (``time_s`` always), which saves time and memory
    on long runs; the default records every signal of the system. ``progress`` shows the
    simulated time on stderr once a run has taken 2 s (the results are the same to the bit).
    Raises :class:`SimulationError` if the integration fails (never returns NaN traces).
    The signals are views of one column-major array, not copies.
    """
    if not isinstance(params, SystemParams):
        raise ParameterError(f"params = {params!r} has the wrong type: expected a SystemParams, e.g. edmsim.lee2016().")
    if not isinstance(experiment, str):
        raise ParameterError(f"experiment = {experiment!r} has the wrong type: expected a name such as 'edm'.")
    spec = experiment_spec(experiment)
    if solver is not None:
        check_solver(params, experiment, solver)
    run_params = params.model(model)
    solver = solver or run_params.solver
    system = system_of(run_params, experiment)
    names = None if signals is None else recorded_signals(run_params, experiment, signals)
    run = system.run(system.pack(run_params), spec.duration_s(run_params), solver, signals=names, progress=progress)
    if run.status != STATUS_OK:
        raise SimulationError(f"{experiment} ({model}) failed at the solver: {run.message}.")
    return SimulationResult(
        experiment=spec, model=model, params=run_params, solver=solver,
        signals=dict(zip(run.names, run.out.T, strict=True)), stats=run.stats,
    )


def recorded_signals(params: SystemParams, experiment: str, signals: Iterable[str]) -> tuple[str, ...]:
    """``time_s`` and the names in ``signals`` (each once, in order) that a run of ``params``
    in ``experiment`` records, or a one-sentence error for a name that is no signal of it."""
    system = system_of(params, experiment)
    if isinstance(signals, str) or not isinstance(signals, Iterable):
        raise ParameterError(f"signals = {signals!r:.80} has the wrong type: expected a list of signal names.")
    names = list(signals)
    unknown = [n for n in names if n not in system.signal_names]
    if unknown:
        raise ParameterError(
            f"signals = {unknown[0]!r} is not a signal of experiment {experiment!r}: choose from "
            f"{', '.join(system.signal_names)}."
        )
    return tuple(dict.fromkeys(["time_s", *names]))
