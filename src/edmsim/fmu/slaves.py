"""The FMI slave classes of an exported FMU: :class:`~edmsim.fmu.FmuModel` behind the
variables of ``pythonfmu`` (FMI 2.0) and ``pythonfmu3`` (FMI 3.0).

An exported FMU's own script holds one line of class, ``class edmsim_edm(Fmi2Adapter,
Fmi2Slave)``; the adapter reads the FMU's parameters from its resources, declares every
variable (unit, start, description, causality, variability) and turns every error into a
logged sentence and an FMI error status, so that an importing tool never sees a crash.
"""

from __future__ import annotations

import ctypes
import json
import math
from pathlib import Path
from typing import Any
from xml.etree.ElementTree import Element, SubElement

from edmsim.config.toml import parse_config
from edmsim.errors import ParameterError, SimulationError
from edmsim.fmu import CONFIG_FILE, FmuModel, Variable
from edmsim.simulation.experiments import experiment_spec

__all__ = ["Fmi2Adapter", "Fmi3Adapter", "COMMUNICATION_STEP_S", "pin_module_dict"]

COMMUNICATION_STEP_S = 1e-4
"""The default experiment's communication step."""

_ERRORS = (ParameterError, SimulationError, KeyError, TypeError, ValueError)


def _load(resources: str | None) -> FmuModel:
    """The model of the FMU whose resources folder is ``resources``."""
    config = json.loads(Path(resources or ".", CONFIG_FILE).read_text(encoding="utf-8"))
    return FmuModel(parse_config(config["params"], source=CONFIG_FILE), config["experiment"])


def _description(model: FmuModel) -> str:
    spec = experiment_spec(model.experiment)
    parts = ", ".join(c.name for c in model.system.components)
    return (f"edmsim: {spec.plain_title} ({spec.figure} of Lee et al. 2016), co-simulation of the compiled "
            f"system [{parts}]. Modes are integers, their values named in each description.")


def pin_module_dict(namespace: dict[str, Any]) -> None:
    """Take one more reference to ``namespace``, the dict of an FMU script's module.

    pythonfmu 0.7's wrapper, on each instantiation, looks up the slave class through
    ``PyModule_GetDict`` (a borrowed reference) and then releases that dict as if it owned
    it. The dict of a script with no functions of its own, like the one edmsim writes, has
    one reference, so the first instance freed it. fmpy's second instance of one FMU then
    failed ("module has no attribute 'edmsim_edm'"). The script pins its dict once when it is
    imported (for the first instance), and each instance pins it again for the next one; at
    build time this keeps a reference too many, which costs nothing. The FMI 3 script does
    the same: with the pins, a Python host aborted at exit far less often (docs/fmu.md).
    """
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(namespace))


def _sentence(err: BaseException) -> str:
    text = str(err).strip() or type(err).__name__
    return text if text.endswith(".") else text + "."


class _Adapter:
    """What both FMI versions share: the model behind the variables, and every error turned
    into a logged sentence. The wrappers of ``pythonfmu`` and ``pythonfmu3`` treat a Python
    exception as fatal (and may then crash the importing tool), so nothing here raises: a
    bad value or a failed step is logged at once, with the error status, and every later
    step fails with the same sentence, the error status of the FMI version (``fmi3Error``;
    FMI 2 through ``pythonfmu`` can only report ``fmi2Discard``)."""

    model: FmuModel
    script_namespace: dict[str, Any]
    """The FMU script's module dict (the script sets it: ``script_namespace = globals()``)."""
    _failure: str | None = None

    def _open(self, default_experiment: Any) -> FmuModel:
        """Load the model from the FMU's resources and describe it (after the wrapper's own
        ``__init__``); ``default_experiment`` is the FMI version's ``DefaultExperiment``."""
        pin_module_dict(self.script_namespace)  # for the next instance
        self.model = _load(getattr(self, "resources", None))
        self.description = _description(self.model)
        self.author = "edmsim"
        spec = experiment_spec(self.model.experiment)
        self.default_experiment = default_experiment(0.0, spec.duration_s(self.model.base), COMMUNICATION_STEP_S)
        return self.model

    def _fail(self, err: BaseException) -> None:
        """Log ``err``'s sentence with the error status (once, however often it recurs)."""
        sentence = _sentence(err)
        if sentence != self._failure:
            self._failure = sentence
            self.log(sentence, self._status("error"))  # type: ignore[attr-defined]

    def _status(self, name: str) -> Any:
        raise NotImplementedError

    def _getter(self, v: Variable) -> Any:
        nothing = 0 if v.type == "integer" else (False if v.type == "boolean" else math.nan)

        def read() -> Any:
            try:
                return self.model.get(v.name)
            except _ERRORS as err:
                self._fail(err)
                return nothing

        return read

    def _setter(self, v: Variable) -> Any:
        if v.kind == "output":
            return None

        def store(value: Any) -> None:
            try:
                self.model.set(v.name, value)
            except _ERRORS as err:
                self._fail(err)
                return
            if self.model.session is None:  # before initialisation a new value may mend an earlier one
                self._failure = None

        return store

    def _declaration(self, v: Variable, causality: Any, variability: Any, initial: Any) -> dict[str, Any]:
        """The keywords that declare ``v`` in the FMI version of the enums ``causality``,
        ``variability`` and ``initial`` (both versions name their members alike): a parameter
        fixed or tunable and exact, an input continuous, an output continuous if real (else
        discrete) and calculated; its description, getter and setter."""
        if v.kind == "parameter":
            timing = (variability.tunable if v.tunable else variability.fixed), initial.exact
        elif v.kind == "input":
            timing = variability.continuous, None
        else:
            timing = (variability.continuous if v.type == "real" else variability.discrete), initial.calculated
        return {
            "causality": getattr(causality, v.kind), "variability": timing[0], "initial": timing[1],
            "description": v.description, "getter": self._getter(v), "setter": self._setter(v),
        }

    def exit_initialization_mode(self) -> bool:
        """Start the run with the values set so far (a bad one is logged, and fails the first step)."""
        if self._failure is None:
            try:
                self.model.initialise()
            except _ERRORS as err:
                self._fail(err)
        return self._failure is None

    def _step(self, current_time: float, step_size: float) -> bool:
        """One communication step; False (with the sentence logged) if it, or an earlier call, failed."""
        if self._failure is not None:
            self.log(self._failure, self._status("error"))  # type: ignore[attr-defined]
            return False
        try:
            self.model.do_step(current_time, step_size)
        except _ERRORS as err:
            self._fail(err)
            return False
        return True


class Fmi2Adapter(_Adapter):
    """FMI 2.0 co-simulation slave (mixed into ``pythonfmu.Fmi2Slave`` by the FMU's script)."""

    vars: dict[int, Any]

    def __init__(self, **kwargs: Any) -> None:
        from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Variability, Integer, Real
        from pythonfmu.default_experiment import DefaultExperiment

        super().__init__(**kwargs)
        model = self._open(DefaultExperiment)
        classes = {"real": Real, "integer": Integer, "boolean": Boolean}
        self._units: list[str] = []
        for v in model.variables:
            var = classes[v.type](v.name, **self._declaration(v, Fmi2Causality, Fmi2Variability, Fmi2Initial))
            if v.unit and v.unit not in self._units:
                self._units.append(v.unit)
            var.edmsim_unit = v.unit
            self.register_variable(var, nested=False)  # type: ignore[attr-defined]

    def _status(self, name: str) -> Any:
        from pythonfmu.enums import Fmi2Status

        return getattr(Fmi2Status, name)

    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        """The model description, with each Real's unit, the unit definitions and the initial unknowns."""
        root: Element = super().to_xml(model_options or {})  # type: ignore[misc]
        variables = root.find("ModelVariables")
        assert variables is not None
        for node, var in zip(variables, self.vars.values(), strict=True):
            if getattr(var, "edmsim_unit", ""):
                node[0].set("unit", var.edmsim_unit)
        units = Element("UnitDefinitions")
        for unit in self._units:
            SubElement(units, "Unit", {"name": unit})
        root.insert(list(root).index(root.find("CoSimulation")) + 1, units)  # type: ignore[arg-type]
        structure = root.find("ModelStructure")
        assert structure is not None
        outputs = [str(i + 1) for i, var in enumerate(self.vars.values()) if var.causality.name == "output"]
        if outputs:
            initial = SubElement(structure, "InitialUnknowns")
            for index in outputs:
                SubElement(initial, "Unknown", {"index": index})
        return root

    def do_step(self, current_time: float, step_size: float) -> bool:
        """Advance to ``current_time + step_size``; False makes pythonfmu return ``fmi2Discard``."""
        return self._step(current_time, step_size)


class Fmi3Adapter(_Adapter):
    """FMI 3.0 co-simulation slave (mixed into ``pythonfmu3.Fmi3Slave`` by the FMU's script)."""

    def __init__(self, **kwargs: Any) -> None:
        from pythonfmu3 import Boolean, Float64, Fmi3Causality, Fmi3Initial, Fmi3Variability, Int64
        from pythonfmu3.default_experiment import DefaultExperiment
        from pythonfmu3.unit import Unit

        super().__init__(**kwargs)
        model = self._open(DefaultExperiment)
        self.time = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,  # type: ignore[attr-defined]
                                       variability=Fmi3Variability.continuous, description="simulated time",
                                       unit="s"))
        units = {"s"}
        for v in model.variables:
            options = self._declaration(v, Fmi3Causality, Fmi3Variability, Fmi3Initial)
            if v.type == "real":
                var = Float64(v.name, unit=v.unit or None, **options)
                units.add(v.unit)
            else:
                var = (Int64 if v.type == "integer" else Boolean)(v.name, **options)
            self.register_variable(var, nested=False)  # type: ignore[attr-defined]
        self.register_units([Unit(unit) for unit in sorted(units - {""})])  # type: ignore[attr-defined]

    def _status(self, name: str) -> Any:
        from pythonfmu3.enums import Fmi3Status

        return getattr(Fmi3Status, name)

    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        """The model description, saying that the communication step may vary (it may)."""
        root: Element = super().to_xml(model_options or {})  # type: ignore[misc]
        cosimulation = root.find("CoSimulation")
        assert cosimulation is not None
        cosimulation.set("canHandleVariableCommunicationStepSize", "true")
        return root

    def do_step(self, current_time: float, step_size: float) -> Any:
        """Advance to ``current_time + step_size``; a failure returns ``fmi3Error``."""
        from pythonfmu3 import Fmi3StepResult

        if not self._step(current_time, step_size):
            return Fmi3StepResult(status=self._status("error"))
        assert self.model.session is not None
        self.time = self.model.session.time_s
        return Fmi3StepResult()
