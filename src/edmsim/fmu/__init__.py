"""FMU export: edmsim's servo, EDM loop or open loop as a co-simulation Functional Mock-up
Unit (FMI 2.0 through ``pythonfmu``, FMI 3.0 through ``pythonfmu3``), for Simulink, Dymola,
OpenModelica or any co-simulation master.

The FMU runs the experiment's own compiled system (:func:`~edmsim.simulation.experiments.system_of`)
in a :class:`~edmsim.engine.session.SteppingSession`: each ``do_step`` integrates exactly to the
communication point with the kernel of :func:`~edmsim.simulate`, switches located inside
the step. :class:`FmuModel` is that run behind the FMI variables, independent of the FMI
version; :mod:`edmsim.fmu.slaves` adapts it to ``pythonfmu`` and ``pythonfmu3``, and
:func:`export_fmu` builds the archive. The importing tool needs a Python with edmsim (see
``docs/fmu.md``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import shutil
import sys
import sysconfig
import tempfile
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from edmsim.components.process.equations import reference_voltage_v
from edmsim.config.blocks import SystemParams, checked_params, parameter_info
from edmsim.engine.session import SteppingSession
from edmsim.engine.system import System
from edmsim.errors import ParameterError
from edmsim.simulation.experiments import experiment_spec, system_of

__all__ = ["CONFIG_FILE", "FmuModel", "FmuWarning", "Variable", "export_fmu", "libpython_problem", "model_identifier"]

CONFIG_FILE = "edmsim_fmu.json"
"""The FMU resource holding the exported parameters and experiment."""



class FmuWarning(UserWarning):
    """An FMU that was written but will not run everywhere (one sentence: where not, and the fix)."""


def libpython_problem(enable_shared: object | None = None) -> str | None:
    """Why a tool that is not itself Python cannot load an FMU built with this Python, or
    None. The FMU's binary takes the Python C API from the process that loads it, so a tool
    must load a *shared* libpython first; without one (``Py_ENABLE_SHARED`` unset, as in
    some conda and Docker Pythons) only a Python host such as fmpy can run the FMU.
    ``enable_shared`` overrides this Python's ``Py_ENABLE_SHARED`` (for the tests)."""
    if enable_shared is None:
        enable_shared = sysconfig.get_config_var("Py_ENABLE_SHARED")
    if enable_shared:
        return None
    return (f"this Python ({sys.executable}) has no shared libpython, so a tool that is not Python (Dymola, "
            "OpenModelica, Simulink) cannot load the FMU ('undefined symbol: _Py_NoneStruct'); fmpy and other "
            "Python hosts can: to serve the other tools, use a Python built with --enable-shared (python.org, "
            "pyenv with PYTHON_CONFIGURE_OPTS=--enable-shared) with edmsim installed.")


Kind = Literal["parameter", "input", "output"]
Type = Literal["real", "integer", "boolean"]


@dataclass(frozen=True)
class Variable:
    """One FMI variable: its name (a parameter's dotted path), causality, type, SI unit
    (FMI spelling, ``""`` for none), description, start value and whether it is tunable."""

    name: str
    kind: Kind
    type: Type
    unit: str
    description: str
    start: float | int | bool
    tunable: bool = False


_FIXED = frozenset({
    "backlash.half_width_rad", "drivetrain.gear_ratio", "drivetrain.lead_m", "controller.sample_period_s",
    "process.voltage_filter_time_s", "pulse.seed", "pulse.window_s", "motions.jump_period_s",
    "experiment.initial_electrode_position_m",
})
"""Numeric parameters fixed after initialisation: a change mid-run would reinterpret the
state (the gear and screw angles, the backlash gap), or move a time event or the start."""

_INTEGER_SIGNAL = re.compile(r"(_mode|^motion_phase|^pulse_kind|^pulses_\w+|^jumps|^short_retracts)$")
"""Signals that are integers: the modes (their values named in the description) and counts."""

_UNIT_SPELLING = (("·", "."), ("Ω", "Ohm"), ("²", "2"), ("³", "3"))


def _fmi_unit(name: str) -> str:
    """The SI unit of ``name`` in ASCII, as FMI tools spell units (``N.m/A``, ``Ohm``)."""
    from edmsim.parameters.units import si_unit

    unit = si_unit(name)
    for symbol, ascii_spelling in _UNIT_SPELLING:
        unit = unit.replace(symbol, ascii_spelling)
    return unit


def _input_slots(experiment: str, params: SystemParams) -> dict[str, tuple[str, str, float]]:
    """The inputs of ``experiment``: name -> (packed slot, description, start value)."""
    inputs: dict[str, tuple[str, str, float]] = {}
    if experiment == "open-loop":
        inputs["voltage_command_v"] = (
            "voltage_step.open_loop_voltage_v", "voltage command on the drive input (the open-loop step)",
            params.experiment.open_loop_voltage_v,
        )
    elif experiment == "servo":
        inputs["target_position_m"] = (
            "position_reference.servo_target_position_m", "electrode position reference z_ref",
            params.experiment.servo_target_position_m,
        )
    else:
        inputs["servo_reference_voltage_v"] = (
            "gap_sensor.reference_voltage_v",
            "servo reference voltage V_ref of the EDM loop (start: eq. (7) at process.reference_ignition_delay_s)",
            reference_voltage_v(params),
        )
    inputs["disturbance_torque_nm"] = (
        "servo_drive.gravity_torque_nm",
        "external load torque on the lead screw, positive towards the workpiece (added to the ram's weight)", 0.0,
    )
    if experiment == "edm" and params.process.model == "pulse":
        inputs["flushing_time_s"] = (
            "pulse_process.flushing_time_s", "flushing time constant of the debris at the reference gap",
            params.pulse.flushing_time_s,
        )
    return inputs


_INPUT_PARAMETERS = {
    "target_position_m": "experiment.servo_target_position_m",
    "voltage_command_v": "experiment.open_loop_voltage_v",
    "flushing_time_s": "pulse.flushing_time_s",
}
"""Parameters whose role an input takes (so they are not FMU parameters as well)."""


def _sections(params: SystemParams, experiment: str) -> tuple[str, ...]:
    spec = experiment_spec(experiment)
    sections = ["motor", "friction", "dead_zone", "saturation", "backlash", "drivetrain"]
    if spec.closed_loop:
        sections.append("controller")
    if spec.has_workpiece:
        sections.append("process")
        if params.process.model == "pulse":
            sections.append("pulse")
        if params.motions.any_enabled:
            sections.append("motions")
    return (*sections, "experiment", "solver")


def _parameters(params: SystemParams, experiment: str) -> list[Variable]:
    """Every numeric and switch field of the composition (choices such as ``controller.kind``
    fix the composition at export and are not parameters)."""
    taken = {_INPUT_PARAMETERS[name] for name in _input_slots(experiment, params) if name in _INPUT_PARAMETERS}
    found = []
    for section in _sections(params, experiment):
        block = getattr(params, section)
        for f in dataclasses.fields(block):
            path, value = f"{section}.{f.name}", getattr(block, f.name)
            if path in taken or isinstance(value, str) or path == "solver.output_interval_s":
                continue
            if section == "experiment" and path != "experiment.initial_electrode_position_m":
                continue
            if section == "motions" and f.name.endswith("_enabled"):
                continue  # the motions component is in the composition or not
            info = parameter_info(path)
            if isinstance(value, bool):
                found.append(Variable(path, "parameter", "boolean", "", info.meaning, value))
            elif f.type in ("int", int):
                found.append(Variable(path, "parameter", "integer", "", info.meaning, int(value), path not in _FIXED))
            else:
                found.append(Variable(path, "parameter", "real", _fmi_unit(path), info.meaning, float(value),
                                      path not in _FIXED))
    return found


class FmuModel:
    """The run behind an FMU's variables: parameters set before (or, where tunable, between)
    steps, inputs held over each step, outputs read after it.

    Errors a user can act on (a bad parameter value, a solver failure) are raised as
    :class:`~edmsim.config.blocks.ParameterError` or :class:`~edmsim.simulation.result.SimulationError`, one
    sentence each, and the run stays where it was; the FMI adapters log that sentence and
    return an error status.

    Parameters
    ----------
    params
        The exported parameter set (its values are the parameters' start values).
    experiment
        ``"servo"``, ``"edm"`` or ``"open-loop"``.
    """

    def __init__(self, params: SystemParams, experiment: str) -> None:
        checked_params(params)
        self.experiment = experiment_spec(experiment).name
        self.base = params
        self.system: System = system_of(params, experiment)
        inputs = _input_slots(experiment, params)
        self._input_slot = {name: self.system.param_index(slot) for name, (slot, _, _) in inputs.items()}
        self.variables: list[Variable] = _parameters(params, experiment)
        self.variables += [
            Variable(name, "input", "real", _fmi_unit(name), description, start)
            for name, (_, description, start) in inputs.items()
        ]
        for name, description in zip(self.system.signal_names[1:], self.system.signal_descriptions[1:], strict=True):
            integer = bool(_INTEGER_SIGNAL.search(name))
            self.variables.append(Variable(name, "output", "integer" if integer else "real",
                                           "" if integer else _fmi_unit(name), description, 0 if integer else 0.0))
        self._by_name = {v.name: v for v in self.variables}
        self.values: dict[str, float | int | bool] = {v.name: v.start for v in self.variables if v.kind != "output"}
        self._changed: set[str] = set()
        self._dirty = False
        self._weight_torque_nm = 0.0
        self._preview_run: tuple[tuple[tuple[str, str], ...], SteppingSession] | None = None
        self._signal_column = {name: k for k, name in enumerate(self.system.signal_names)}
        self.session: SteppingSession | None = None

    # --- values -----------------------------------------------------------------------------------
    def set(self, name: str, value: float | int | bool) -> None:
        """Set parameter or input ``name``; a fixed parameter only before :meth:`initialise`."""
        variable = self._by_name[name]
        if variable.kind == "output":
            raise ParameterError(f"{name} is an output of the FMU: it cannot be set.")
        if variable.kind == "parameter" and self.session is not None and not variable.tunable:
            raise ParameterError(f"{name} = {value!r} cannot change after initialisation: it is a fixed parameter.")
        self.values[name] = value
        if variable.kind == "parameter":
            self._changed.add(name)
            self._dirty = True

    def get(self, name: str) -> float | int | bool:
        """The value of ``name``: a parameter or input as set, an output at the time reached."""
        variable = self._by_name[name]
        if variable.kind != "output":
            return self.values[name]
        session = self.session or self._preview()
        value = float(session.row[self._signal_column[name]])
        return round(value) if variable.type == "integer" else value

    # --- the run ----------------------------------------------------------------------------------
    def _params(self) -> SystemParams:
        """The exported parameters with every parameter set so far (validated, one sentence if bad)."""
        changes = {name: self.values[name] for name in self._changed}
        return self.base.with_values(changes) if changes else self.base

    def _held(self, params: SystemParams) -> dict[int, float]:
        """The packed slots the inputs hold, by slot."""
        held = {}
        for name, slot in self._input_slot.items():
            value = self.values[name]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ParameterError(f"input {name} = {value!r} is not allowed: it must be a finite number.")
            if name == "disturbance_torque_nm":  # on top of the ram's weight
                value += self._weight_torque_nm
            held[slot] = float(value)
        return held

    def _preview(self) -> SteppingSession:
        """Before initialisation: a run at t = 0 of the values set so far, for the outputs' start."""
        key = tuple(sorted((k, repr(v)) for k, v in self.values.items()))
        if self._preview_run is None or self._preview_run[0] != key:
            params = self._params()
            self._use(params)
            self._preview_run = (key, SteppingSession(self.system, params, self._held(params)))
        return self._preview_run[1]

    def _use(self, params: SystemParams) -> None:
        self._weight_torque_nm = float(self.system.pack(params)[self._input_slot["disturbance_torque_nm"]])
        self._dirty = False

    def initialise(self) -> None:
        """Start the run at t = 0 with the parameters and inputs set so far."""
        params = self._params()
        self._use(params)
        self.session = SteppingSession(self.system, params, self._held(params))

    def do_step(self, current_time_s: float, step_size_s: float) -> None:
        """Hold the inputs (and any tuned parameter) and integrate to ``current_time_s + step_size_s``."""
        if self.session is None:
            self.initialise()
        session = self.session
        assert session is not None
        if abs(current_time_s - session.time_s) > 1e-9 * max(step_size_s, 1e-12):
            raise ParameterError(
                f"do_step at t = {current_time_s!r} s is not allowed: the FMU is at t = {session.time_s!r} s "
                "(it cannot go back or skip time)."
            )
        if not (math.isfinite(step_size_s) and step_size_s > 0.0):
            raise ParameterError(f"step size = {step_size_s!r} s is not allowed: it must be a finite number > 0.")
        if self._dirty:
            params = self._params()
            self._use(params)
            session.retune(params)
        for slot, value in self._held(session.params).items():
            session.p[slot] = value
        session.advance_to(current_time_s + step_size_s)  # the master's clock


def model_identifier(experiment: str) -> str:
    """The FMU's model identifier (and its class and binary name) for ``experiment``."""
    return "edmsim_" + experiment_spec(experiment).name.replace("-", "_")


def _script(identifier: str, fmi: int) -> str:
    if fmi == 2:
        return (f'"""edmsim FMU (FMI 2.0), written by edmsim export-fmu."""\n'
                f"from pythonfmu import Fmi2Slave\n\nfrom edmsim.fmu.slaves import Fmi2Adapter, pin_module_dict\n\n"
                f"pin_module_dict(globals())  # the wrapper releases this dict once per instance\n\n\n"
                f"class {identifier}(Fmi2Adapter, Fmi2Slave):\n    script_namespace = globals()\n")
    return (f'"""edmsim FMU (FMI 3.0), written by edmsim export-fmu."""\n'
            f"from pythonfmu3 import Fmi3Slave\n\nfrom edmsim.fmu.slaves import Fmi3Adapter, pin_module_dict\n\n"
            f"pin_module_dict(globals())  # the wrapper releases this dict once per instance\n\n\n"
            f"class {identifier}(Fmi3Adapter, Fmi3Slave):\n    script_namespace = globals()\n")


def export_fmu(params: SystemParams, experiment: str, out: str | Path, *, fmi: int = 2) -> Path:
    """Write ``params`` on ``experiment`` as a co-simulation FMU (``fmi`` 2 or 3) to ``out``.

    The archive holds the parameters (:data:`CONFIG_FILE`) and a few lines of slave class
    that import :mod:`edmsim.fmu.slaves` at run time. Raises :class:`ParameterError` for a bad
    experiment, FMI version or output name, or when ``pythonfmu``/``pythonfmu3`` is missing.
    """
    checked_params(params)
    experiment_spec(experiment)  # a known experiment, or one sentence
    if fmi not in (2, 3) or isinstance(fmi, bool):
        raise ParameterError(f"fmi = {fmi!r} is not allowed: choose 2 (FMI 2.0) or 3 (FMI 3.0).")
    out = Path(out)
    if out.suffix != ".fmu":
        raise ParameterError(f"out = {str(out)!r} is not allowed: an FMU's file name ends in .fmu.")
    builder = _builder(fmi)
    FmuModel(params, experiment)  # the variables can be made (a composition that wires)
    identifier = model_identifier(experiment)
    with tempfile.TemporaryDirectory(prefix="edmsim_fmu_") as tmp:
        folder = Path(tmp)
        script = folder / f"{identifier}.py"
        script.write_text(_script(identifier, fmi), encoding="utf-8")
        config = folder / CONFIG_FILE
        config.write_text(json.dumps({"experiment": experiment, "params": params.to_dict()}), encoding="utf-8")
        built = Path(builder(script, folder / "build", [config]))
        out.parent.mkdir(parents=True, exist_ok=True)
        partial = out.with_name(out.name + ".part")
        shutil.copyfile(built, partial)
        partial.replace(out)  # never a half-written FMU under its name
    problem = libpython_problem()
    if problem is not None:
        warnings.warn(problem, FmuWarning, stacklevel=2)
    return out


def _builder(fmi: int) -> Callable[[Path, Path, list[Path]], Any]:
    """The ``build_FMU`` of ``pythonfmu`` (FMI 2) or ``pythonfmu3`` (FMI 3), or a one-sentence error."""
    package = "pythonfmu" if fmi == 2 else "pythonfmu3"
    try:
        module = __import__(f"{package}.builder", fromlist=["FmuBuilder"])
    except ImportError:
        raise ParameterError(
            f"--fmi {fmi} needs the package {package}, which is not installed: pip install 'edmsim[fmu]'."
        ) from None
    build: Callable[..., Any] = module.FmuBuilder.build_FMU

    def run(script: Path, dest: Path, files: list[Path]) -> Any:
        return build(script, dest=dest, project_files=files)

    return run
