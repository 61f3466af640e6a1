"""The stepping API: advance the plant (and the EDM process) by one control period under a
command from Python, so that any Python controller or RL agent can drive the compiled model.

The system is the servo drive with an :mod:`external command <edmsim.components.external_command>`
as its input and the friction law ``friction.kind`` names, plus the EDM process that
``process.model`` names and the gap-voltage sensor in the ``edm`` experiment. Between calls
the command is held (zero-order hold), as a sampled controller's.
"""

from __future__ import annotations

import math
import numbers
from functools import cache

import numpy as np

from edmsim.components import external_command, gap_sensor
from edmsim.components.plant import with_plant
from edmsim.components.process import PROCESS_MODELS
from edmsim.config.blocks import SystemParams, checked_params
from edmsim.engine.session import SteppingSession
from edmsim.engine.system import System
from edmsim.errors import ParameterError
from edmsim.simulation.experiments import Model

__all__ = ["Stepper", "stepping_system"]


def stepping_system(experiment: str, process: str = "average", friction: str = "karnopp") -> System:
    """The system a :class:`Stepper` advances: ``servo`` (no workpiece) or ``edm``, there
    with the EDM process model ``process`` (one of :data:`~edmsim.components.process.PROCESS_MODELS`),
    and the friction law ``friction``."""
    if not isinstance(experiment, str) or experiment not in ("servo", "edm"):
        raise ParameterError(f"experiment = {experiment!r} is not allowed for stepping: choose 'servo' or 'edm'.")
    if not isinstance(process, str) or process not in PROCESS_MODELS:
        raise ParameterError(
            f"process = {process!r} is not allowed for stepping: choose one of {', '.join(map(repr, PROCESS_MODELS))}."
        )
    return _stepping_system(experiment, process, friction)


@cache
def _stepping_system(experiment: str, process: str, friction: str) -> System:
    workpiece = (PROCESS_MODELS[process].COMPONENT, gap_sensor.COMPONENT) if experiment == "edm" else ()
    return System(with_plant((external_command.COMPONENT, *workpiece), friction))


class Stepper:
    """Advance ``params`` on ``experiment`` one ``control_period_s`` at a time.

    >>> import edmsim
    >>> stepper = edmsim.Stepper(edmsim.lee2016(), "edm", control_period_s=1e-4)
    >>> signals = stepper.reset()
    >>> round(signals["gap_m"] * 1e6)  # the electrode starts 280 um above the workpiece
    280
    >>> signals = stepper.step(5.0)  # 5 V on the drive for 0.1 ms
    >>> stepper.time_s
    0.0001

    ``signals`` maps every signal name of the system (SI, unit in the name) to its value
    at the end of the period; ``state`` the continuous states. The system has the friction
    law of ``params.friction.kind`` and, in ``edm``, the process of ``params.process.model``
    (the pulse train's windows are time events, located inside each period as ``simulate``
    locates them). The solver settings are ``params.solver`` (its ``output_interval_s`` is
    not used). ``model`` holds for every :meth:`reset`, new parameters included. A step that
    fails at the solver raises :class:`~edmsim.simulation.result.SimulationError` and leaves
    the stepper as it was before it.
    It advances a :class:`~edmsim.engine.session.SteppingSession` (``session``).
    """

    def __init__(
        self, params: SystemParams, experiment: str = "edm", *, control_period_s: float = 2e-4,
        model: Model = "nonlinear",
    ) -> None:
        checked_params(params)
        if not (_is_number(control_period_s) and np.isfinite(control_period_s) and control_period_s > 0):
            raise ParameterError(
                f"control_period_s = {control_period_s!r} is not allowed: it must be a finite number > 0."
            )
        self.experiment = experiment
        self.system = stepping_system(experiment, **_composition(params, experiment))
        self.control_period_s = float(control_period_s)
        self._command = self.system.param_index("external_command.command_v")
        self.model: Model = model
        self.session = SteppingSession(self.system, params.model(model))
        self._steps = 0

    @property
    def params(self) -> SystemParams:
        """The parameters of the run (on the stepper's ``model``)."""
        return self.session.params

    @property
    def time_s(self) -> float:
        """The time reached."""
        return self.session.time_s

    def reset(self, params: SystemParams | None = None) -> dict[str, float]:
        """Back to t = 0 (with new ``params`` if given, on the stepper's ``model``); returns
        the signals at the start. New ``params`` must name the stepper's composition (its
        friction law and, in ``edm``, its process model)."""
        if params is not None:
            stepped = _composition(self.params, self.experiment)
            for field, value in _composition(checked_params(params), self.experiment).items():
                if value != stepped[field]:
                    raise ParameterError(
                        f"{_FIELDS[field]} = {value!r} is not allowed in reset: this stepper steps {stepped[field]!r}; "
                        "build a new Stepper for another composition."
                    )
        self.session.reset(self.params if params is None else params.model(self.model))
        self._steps = 0
        return self.signals

    def step(self, command_v: float) -> dict[str, float]:
        """Hold ``command_v`` on the drive for one control period; returns the signals then."""
        self.advance(command_v)
        return self.signals

    def advance(self, command_v: float) -> None:
        """:meth:`step` without building the signal dict (read :attr:`row` for speed)."""
        if type(command_v) is not float and not _is_number(command_v):  # a float first: the hot path
            raise ParameterError(f"command_v = {command_v!r:.80} has the wrong type: expected a number (volts).")
        command = float(command_v)
        if not math.isfinite(command):
            raise ParameterError(f"command_v = {command_v!r} is not allowed: it must be a finite voltage.")
        self.session.p[self._command] = command
        self.session.advance_to((self._steps + 1) * self.control_period_s)
        self._steps += 1

    @property
    def row(self) -> np.ndarray:
        """The signals at the end of the last period, in the order of ``system.signal_names``."""
        return self.session.row

    @property
    def signals(self) -> dict[str, float]:
        """The signals at the end of the last period, by name."""
        return self.session.signals

    @property
    def state(self) -> dict[str, float]:
        """The continuous states, by name."""
        return self.session.state


_FIELDS = {"process": "params.process.model", "friction": "params.friction.kind"}


def _composition(params: SystemParams, experiment: str) -> dict[str, str]:
    """The components ``params`` name for :func:`stepping_system` (no process without a workpiece)."""
    if experiment == "servo":
        return {"friction": params.friction.kind}
    return {"process": params.process.model, "friction": params.friction.kind}


def _is_number(value: object) -> bool:
    """A real number (Python's or numpy's), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
