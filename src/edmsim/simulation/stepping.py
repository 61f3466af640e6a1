"""The stepping API: advance the plant (and the EDM process) by one control period under a
command from Python, so that any Python controller or RL agent can drive the compiled model.

The system is the servo drive with an :mod:`external command <edmsim.components.external_command>`
as its input, plus the averaged process and the gap-voltage sensor in the ``edm``
experiment. Between calls the command is held (zero-order hold), as a sampled controller's.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from functools import cache

import numpy as np

from edmsim.components import external_command, gap_sensor, servo_drive
from edmsim.components.friction import friction_components
from edmsim.components.process import average
from edmsim.config.blocks import SystemParams
from edmsim.engine.system import System
from edmsim.errors import ParameterError, SimulationError
from edmsim.simulation.experiments import Model
from edmsim.solver import status as S

__all__ = ["RunSession", "Stepper", "stepping_system"]


def stepping_system(experiment: str, friction: str = "karnopp") -> System:
    """The system a :class:`Stepper` advances: ``servo`` (no workpiece) or ``edm``, with the
    friction law ``friction``."""
    if not isinstance(experiment, str) or experiment not in ("servo", "edm"):
        raise ParameterError(f"experiment = {experiment!r} is not allowed for stepping: choose 'servo' or 'edm'.")
    return _stepping_system(experiment, friction)


@cache
def _stepping_system(experiment: str, friction: str) -> System:
    law = friction_components(friction)
    if experiment == "servo":
        return System([servo_drive.COMPONENT, external_command.COMPONENT, *law])
    return System([servo_drive.COMPONENT, external_command.COMPONENT, average.COMPONENT, gap_sensor.COMPONENT, *law])


def _check_params(params: object) -> SystemParams:
    if not isinstance(params, SystemParams):
        raise ParameterError(f"params = {params!r:.80} has the wrong type: expected SystemParams.")
    return params


class RunSession:
    """One compiled run of ``system`` that owns its buffers and advances on request: the
    run session the stepping API and the FMU export advance, exactly as :func:`~edmsim.simulate`
    integrates (the same kernel, the same event location inside each step).

    ``p`` is the packed parameter vector; a caller may change its slots between calls of
    :meth:`advance_to` (a held input, a tuned parameter). A call that fails at the solver
    raises :class:`~edmsim.simulation.result.SimulationError` and leaves the session as it was before it.
    """

    def __init__(self, system: System, params: SystemParams, held: Mapping[int, float] | None = None) -> None:
        self.system = system
        n = system
        self._work = np.zeros((n.module.N_WORK, n.n_states))
        self._mode = np.zeros(max(n.n_modes, 1), np.int64)
        self._mem = np.zeros(max(n.n_memory, 1))
        self._g = np.zeros((n.module.N_GUARD_ROWS, max(n.n_guards, 1)))
        self._out = np.zeros((n.n_signals, 1))  # the signals at time_s, a column
        self._all = np.arange(n.n_signals)
        self._sig = np.zeros((1, n.n_signals))
        self._stats = np.zeros(S.N_STATS, np.int64)
        self._saved = (self._work.copy(), self._mode.copy(), self._mem.copy(), self._g.copy(), self._out.copy())
        self.reset(params, held)

    def reset(self, params: SystemParams, held: Mapping[int, float] | None = None) -> None:
        """Back to t = 0 with ``params`` (packed afresh into :attr:`p`, then the slots of
        ``held`` set, before the start's modes are settled)."""
        self.params = _check_params(params)
        self.p = self.system.pack(params)
        for slot, value in (held or {}).items():
            self.p[slot] = value
        self._atol = self.system.atol(params.solver)
        self.time_s = 0.0
        self._work[:] = 0.0
        self._mode[:] = 0
        self._mem[:] = 0.0
        self._work[0] = self.system.initial_state(self.p)
        if not self.system.module.start(self._work[0], self._mode, self._mem, self.p, self._g[1]):
            raise SimulationError("the initial modes cannot be made consistent with the state.")
        self.system.module.fresh_solver(self._work, min(params.solver.max_step_s, 1e-7))
        self.system.module.emit(0.0, self._work[0], self._mode, self._mem, self.p, self._sig, self._all, self._out, 0)

    def retune(self, params: SystemParams) -> None:
        """Go on with ``params`` from the present state (the modes and memory as they are):
        :attr:`p` and the tolerances are packed afresh; the caller sets its held inputs again."""
        self.params = _check_params(params)
        self.p[:] = self.system.pack(params)
        self._atol = self.system.atol(params.solver)

    def advance_to(self, t_end_s: float) -> None:
        """Integrate from :attr:`time_s` to exactly ``t_end_s``, locating every switch inside."""
        solver = self.params.solver
        t0 = self.time_s
        self._stats[:] = 0
        state = (self._work, self._mode, self._mem, self._g, self._out)
        for saved, now in zip(self._saved, state, strict=True):
            np.copyto(saved, now)
        status = self.system.module.advance(
            self.p, t0, t_end_s, t_end_s, 1, solver.rtol, self._atol, solver.max_step_s, int(solver.max_steps),
            S.METHODS[solver.method], self._out, 0, 1, self._all, self._sig,
            self._stats, self._work, self._mode, self._mem, self._g, -1, True,
        )[0]
        if status != S.STATUS_OK:
            for saved, now in zip(self._saved, state, strict=True):  # back to the start of the period
                np.copyto(now, saved)
            raise SimulationError(f"step at t = {t0:.6g} s failed at the solver: {S.STATUS_MESSAGES[int(status)]}; "
                                  "the run is back at the start of that step.")
        self.time_s = t_end_s

    @property
    def row(self) -> np.ndarray:
        """The signals at :attr:`time_s`, in the order of ``system.signal_names``."""
        return self._out[:, 0]

    @property
    def signals(self) -> dict[str, float]:
        """The signals at :attr:`time_s`, by name."""
        return dict(zip(self.system.signal_names, (float(v) for v in self._out[:, 0]), strict=True))

    @property
    def state(self) -> dict[str, float]:
        """The continuous states, by name."""
        return dict(zip(self.system.state_names, (float(v) for v in self._work[0]), strict=True))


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
    at the end of the period; ``state`` the continuous states. The solver settings are
    ``params.solver`` (its ``output_interval_s`` is not used). ``model`` holds for every
    :meth:`reset`, new parameters included. A step that fails at the solver raises
    :class:`~edmsim.simulation.result.SimulationError` and leaves the stepper as it was before it.
    It advances a :class:`RunSession` (``session``).
    """

    def __init__(
        self, params: SystemParams, experiment: str = "edm", *, control_period_s: float = 2e-4,
        model: Model = "nonlinear",
    ) -> None:
        _check_params(params)
        if not (_is_number(control_period_s) and np.isfinite(control_period_s) and control_period_s > 0):
            raise ParameterError(
                f"control_period_s = {control_period_s!r} is not allowed: it must be a finite number > 0."
            )
        self.system = stepping_system(experiment, params.friction.kind)
        self.control_period_s = float(control_period_s)
        self._command = self.system.param_index("external_command.command_v")
        self.model: Model = model
        self.session = RunSession(self.system, params.model(model))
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
        the signals at the start."""
        self.session.reset(self.params if params is None else _check_params(params).model(self.model))
        self._steps = 0
        return self.signals

    def step(self, command_v: float) -> dict[str, float]:
        """Hold ``command_v`` on the drive for one control period; returns the signals then."""
        self.advance(command_v)
        return self.signals

    def advance(self, command_v: float) -> None:
        """:meth:`step` without building the signal dict (read :attr:`row` for speed)."""
        if not _is_number(command_v):
            raise ParameterError(f"command_v = {command_v!r:.80} has the wrong type: expected a number (volts).")
        command = float(command_v)
        if not np.isfinite(command):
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


def _is_number(value: object) -> bool:
    """A real number (Python's or numpy's), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
