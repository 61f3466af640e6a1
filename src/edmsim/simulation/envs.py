"""Gymnasium environments on the stepping API: an agent sets the drive voltage of the
nonlinear EDM servo every control period, to machine down to a target depth.

* Observation (float32, within the declared bounds): measured gap voltage (V), electrode
  position (m), electrode velocity (m/s). Values beyond a bound are clipped to it.
* Action: the feed command, ``[-1, 1]`` times the amplifier limit (V); positive feeds down.
  Beyond ``[-1, 1]`` it is clipped; a non-finite action is refused (one sentence).
* Reward per step: the depth machined in it over ``reward_scale_m``, minus
  ``short_circuit_penalty`` if the step ends on the workpiece (a short circuit removes
  nothing). ``reward_scale_m`` is the depth that steady machining at the reference gap
  removes in one control period (eq. (5) over the electrode area, times the period: 0.33 nm
  for the ``lee2016`` preset at 0.2 ms), so a step of steady machining earns about 1 and
  a shorted step costs ``short_circuit_penalty`` (default 1) of them: both are O(1). In
  raw depth the two differ by four orders of magnitude (about 3e-4 µm against 1), which
  would leave an agent nothing to learn but to avoid shorts. ``info["depth_m"]`` keeps the
  depth in metres.
* Terminates when the workpiece surface reaches ``target_depth_m`` below its start;
  truncates after ``time_limit_s``.
* ``randomize``: relative uniform scatter of plant parameters drawn per episode from the
  environment's seeded generator, e.g. ``{"friction.coulomb_torque_nm": 0.3}``.
* With the pulse-level process (``process.model = "pulse"``) each episode draws its
  ``pulse.seed`` from that generator too, after the scatter: ``reset(seed=s)`` repeats an
  episode's pulse train to the bit, and other seeds (and the copies of the vector
  environment) see pulse trains of their own.

``gymnasium.make("edmsim/EDMGap-v0", target_depth_m=...)`` builds it once ``edmsim.simulation.envs``
is imported.

:class:`EDMGapVectorEnv` steps ``num_envs`` copies in one compiled parallel call.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import VectorEnv

from edmsim.compiler.jit import jit, python_function
from edmsim.components.amplifier import input_range_v
from edmsim.components.servo_drive import ST_BLOCKED
from edmsim.config.blocks import SystemParams, checked_params
from edmsim.config.presets import lee2016
from edmsim.errors import ParameterError, SimulationError
from edmsim.simulation.operating_point import OperatingPoint
from edmsim.simulation.stepping import Stepper, _is_number
from edmsim.solver import status as S

__all__ = ["ENV_ID", "EDMGapEnv", "EDMGapVectorEnv"]

ENV_ID = "edmsim/EDMGap-v0"
"""``gymnasium.make(ENV_ID, **kwargs)`` builds :class:`EDMGapEnv` (registered on import)."""

_OBSERVED = ("measured_gap_voltage_v", "electrode_position_m", "electrode_velocity_m_s")
PULSE_SEEDS = 10**6
"""An episode's pulse seed is drawn uniformly below this (the typical range of ``pulse.seed``)."""


def _bounds(params: SystemParams, target_depth_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Observation bounds: gap voltage 0..V_max; position from below the target depth to
    above the start; velocity within 1.5x the no-load speed at the amplifier limit."""
    d = params.drivetrain
    top_speed = 1.5 * params.saturation.voltage_limit_v / params.motor.back_emf_constant_v_s_per_rad
    v_max = top_speed / d.gear_ratio * d.lead_m / (2 * np.pi)
    z0 = params.experiment.initial_electrode_position_m
    low = np.array([0.0, -2.0 * target_depth_m - 1e-4, -v_max], dtype=np.float32)
    high = np.array([params.process.open_circuit_voltage_v, z0 + 1e-4, v_max], dtype=np.float32)
    return low, high


def _scatter(params: SystemParams, randomize: dict[str, float], rng: np.random.Generator) -> SystemParams:
    """An episode's parameters: the ``randomize`` scatter, then, for the pulse-level process, a
    pulse seed of its own, both drawn from the episode's generator ``rng``."""
    values: dict[str, float] = {}
    for path, rel in randomize.items():
        section, _, key = path.partition(".")
        values[path] = float(getattr(getattr(params, section), key)) * (1.0 + rel * rng.uniform(-1.0, 1.0))
    if params.process.model == "pulse":
        values["pulse.seed"] = int(rng.integers(PULSE_SEEDS))
    return params.with_values(values) if values else params


def _check_randomize(params: SystemParams, randomize: object) -> dict[str, float]:
    if randomize is None:
        return {}
    if not isinstance(randomize, Mapping):
        raise ParameterError(
            f"randomize = {randomize!r:.80} has the wrong type: expected a dict of path -> relative spread."
        )
    for path, rel in randomize.items():
        if not isinstance(path, str):
            raise ParameterError(f"randomize has the key {path!r}: name a plant parameter such as "
                                 "'friction.coulomb_torque_nm'.")
        section, _, key = path.partition(".")
        plant = section in ("motor", "friction", "dead_zone", "backlash", "drivetrain")
        if not plant or not hasattr(getattr(params, section), key):
            raise ParameterError(
                f"randomize[{path!r}] is not allowed: "
                "scatter a plant parameter (motor, friction, dead_zone, backlash, drivetrain)."
            )
        if not (_is_number(rel) and 0 <= rel < 1):
            raise ParameterError(f"randomize[{path!r}] = {rel!r} is not allowed: a relative spread must be in [0, 1).")
    return {path: float(rel) for path, rel in randomize.items()}


def _action(action: object) -> float:
    """The one action of :class:`EDMGapEnv` clipped to [-1, 1], or a one-sentence refusal; a
    float array of one finite value, what an agent gives, takes the short way."""
    if type(action) is np.ndarray and action.shape == (1,) and action.dtype.kind == "f":
        value = float(action[0])
        if math.isfinite(value):
            return min(max(value, -1.0), 1.0)
    return float(np.clip(_action_values(action, 1, "action")[0], -1.0, 1.0))


def _action_values(action: object, n: int, name: str) -> np.ndarray:
    """``action`` as ``n`` finite numbers (one per copy), or a one-sentence refusal."""
    try:
        values = np.asarray(action, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {action!r:.80} has the wrong type: expected numbers in [-1, 1].") from None
    if values.size != n:
        raise ParameterError(f"{name} has {values.size} values (shape {values.shape}): expected {n}, one per copy.")
    values = values.reshape(n)
    if not np.isfinite(values).all():
        bad = np.flatnonzero(~np.isfinite(values))
        where = f"{name}[{bad[0]}]" if n > 1 else name
        raise ParameterError(f"{where} = {float(values[bad[0]])!r} is not allowed: an action must be a finite "
                             "number in [-1, 1] (beyond it is clipped).")
    return values


@jit
def _step_outcome(
    w_before_m: float, w_m: float, stop_mode: float, w0_m: float, time_s: float, reward_scale_m: float, penalty: float,
    target_depth_m: float, time_limit_end_s: float,
) -> tuple[float, float, bool, bool, bool]:
    """A step's reward, depth, short circuit, terminated and truncated (the module docstring)
    from the workpiece surface before and after it, the stop mode at its end, the surface at
    the episode's start and the time: written once, for every copy of the compiled
    :func:`_copies_outcome` and, in Python (:data:`_step_outcome_in_python`), for
    :meth:`EDMGapEnv.step`."""
    shorted = stop_mode == ST_BLOCKED  # on the workpiece at the end of the period: nothing removed
    reward = (w_before_m - w_m) / reward_scale_m - (penalty if shorted else 0.0)
    depth_m = w0_m - w_m
    terminated = depth_m >= target_depth_m
    return reward, depth_m, shorted, terminated, not terminated and time_s >= time_limit_end_s


def _observed(signals: np.ndarray, space: spaces.Box) -> np.ndarray:
    """The observation of ``signals`` (one row, or one per copy): float32, clipped to ``space``
    (NaN stays NaN, as in :func:`_copies_outcome`)."""
    obs = signals.astype(np.float32)
    return obs.clip(space.low, space.high, out=obs)


_step_outcome_in_python = python_function(_step_outcome)
""":func:`_step_outcome` in Python, for one environment's step: a call into numba there would cost more than the
formula (2-5 % of the step)."""


@jit
def _copies_outcome(out: np.ndarray, obs_index: np.ndarray, w_index: int, stop_index: int, low: np.ndarray,
                    high: np.ndarray, w_before: np.ndarray, w0: np.ndarray, time_s: np.ndarray, running: np.ndarray,
                    reward_scale_m: float, penalty: float, target_depth_m: float, time_limit_end_s: float,
                    obs: np.ndarray, rewards: np.ndarray, terminated: np.ndarray, truncated: np.ndarray) -> None:
    """The step's outcome for every copy (:func:`_step_outcome`, as :meth:`EDMGapEnv.step`
    gives it for one), into ``obs``, ``rewards``, ``terminated`` and ``truncated``: in one
    compiled call, where numpy would take twenty small ones. A copy that is not ``running``
    (reset on this step) earns 0 and ends nothing. The observation is numpy's ``clip`` of the
    float32 signal: NaN stays, and ``x > low ? x : low``, then ``x < high ? x : high``."""
    for k in range(out.shape[0]):
        for j in range(obs_index.shape[0]):
            x = np.float32(out[k, obs_index[j], 0])
            if x == x:
                x = x if x > low[j] else low[j]
                x = x if x < high[j] else high[j]
            obs[k, j] = x
        if not running[k]:
            rewards[k], terminated[k], truncated[k] = 0.0, False, False
            continue
        rewards[k], _, _, terminated[k], truncated[k] = _step_outcome(
            w_before[k], out[k, w_index, 0], out[k, stop_index, 0], w0[k], time_s[k], reward_scale_m, penalty,
            target_depth_m, time_limit_end_s)


class EDMGapEnv(gym.Env[np.ndarray, np.ndarray]):
    """Machine to a target depth by setting the drive voltage (see the module docstring)."""

    metadata = {"render_modes": []}  # noqa: RUF012 - gymnasium declares it an instance attribute

    def __init__(
        self, params: SystemParams | None = None, *, control_period_s: float = 2e-4, target_depth_m: float = 1e-6,
        time_limit_s: float = 2.0, short_circuit_penalty: float = 1.0, randomize: dict[str, float] | None = None,
    ) -> None:
        self.base = params if params is not None else lee2016()
        checked_params(self.base)
        self.randomize = _check_randomize(self.base, randomize)
        for name, value in (("target_depth_m", target_depth_m), ("time_limit_s", time_limit_s)):
            if not (_is_number(value) and np.isfinite(value) and value > 0):
                raise ParameterError(f"{name} = {value!r} is not allowed: it must be a finite number > 0.")
        penalty = short_circuit_penalty
        if not (_is_number(penalty) and np.isfinite(penalty) and penalty >= 0):
            raise ParameterError(f"short_circuit_penalty = {penalty!r} is not allowed: it must be a finite number >= 0 "
                                 "(steps of steady machining per short-circuited step).")
        self.target_depth_m, self.time_limit_s = float(target_depth_m), float(time_limit_s)
        self.short_circuit_penalty = float(short_circuit_penalty)
        self.stepper = Stepper(self.base, "edm", control_period_s=control_period_s)
        self.reward_scale_m = OperatingPoint.of(self.base).recession_speed_m_s * self.stepper.control_period_s
        """The depth steady machining at the reference gap removes in one control period (m):
        the reward's unit (see the module docstring)."""
        names = self.stepper.system.signal_names
        self._obs_index = np.array([names.index(n) for n in _OBSERVED])
        self._w_index, self._stop_index = names.index("workpiece_position_m"), names.index("stop_mode")
        self._row = self.stepper.row  # a view of the session's signals, updated in place by every step
        self._time_limit_end_s = self.time_limit_s * (1 - 1e-12)
        self.voltage_limit_v = input_range_v(self.base)  # an action of +-1 is the whole amplifier input range
        low, high = _bounds(self.base, self.target_depth_m)
        self.observation_space: spaces.Box = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)

    def _observation(self) -> np.ndarray:
        return _observed(self._row[self._obs_index], self.observation_space)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.stepper.reset(_scatter(self.base, self.randomize, self.np_random))
        self._w0 = float(self._row[self._w_index])
        return self._observation(), {"time_s": 0.0, "depth_m": 0.0}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        u = _action(action) * self.voltage_limit_v
        row = self._row
        w_before = float(row[self._w_index])
        self.stepper.advance(u)
        time_s = self.stepper.time_s
        reward, depth, shorted, terminated, truncated = _step_outcome_in_python(
            w_before, float(row[self._w_index]), row[self._stop_index], self._w0, time_s, self.reward_scale_m,
            self.short_circuit_penalty, self.target_depth_m, self._time_limit_end_s)
        return self._observation(), reward, terminated, truncated, {"time_s": time_s, "depth_m": depth,
                                                                   "short_circuit": bool(shorted)}


class EDMGapVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`EDMGapEnv`, advanced in one compiled parallel call;
    each copy resets itself when it ends (Gymnasium's next-step autoreset). A step that fails
    at the solver raises :class:`~edmsim.errors.SimulationError`; :meth:`reset` then starts over.
    The call runs on numba's threads (``numba.set_num_threads``): on a loaded machine one
    thread can be the faster (see the stepping page of the docs)."""

    def __init__(self, num_envs: int, params: SystemParams | None = None, *, control_period_s: float = 2e-4,
                 target_depth_m: float = 1e-6, time_limit_s: float = 2.0, short_circuit_penalty: float = 1.0,
                 randomize: dict[str, float] | None = None) -> None:
        if isinstance(num_envs, (bool, np.bool_)) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ParameterError(f"num_envs = {num_envs!r} is not allowed: it must be a whole number >= 1.")
        num_envs = int(num_envs)
        self.env = EDMGapEnv(params, control_period_s=control_period_s, target_depth_m=target_depth_m,
                             time_limit_s=time_limit_s, short_circuit_penalty=short_circuit_penalty,
                             randomize=randomize)
        self.num_envs = num_envs
        self.single_observation_space: spaces.Box = self.env.observation_space
        self.single_action_space = self.env.action_space
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self.metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}
        system = self.env.stepper.system  # the process and the friction law that params name
        self._system, self._mod = system, system.module
        solver = self.env.base.solver
        self._settings = (solver.rtol, system.atol(solver), solver.max_step_s, int(solver.max_steps),
                          S.METHODS[solver.method])
        n = num_envs
        self._p = np.zeros((n, system.n_params))
        self._work = np.zeros((n, self._mod.N_WORK, system.n_states))
        self._mode = np.zeros((n, max(system.n_modes, 1)), np.int64)
        self._mem = np.zeros((n, max(system.n_memory, 1)))
        self._g = np.zeros((n, self._mod.N_GUARD_ROWS, max(system.n_guards, 1)))
        self._out = np.zeros((n, system.n_signals, 1))
        self._stats = np.zeros((n, S.N_STATS), np.int64)
        self._status = np.zeros(n, np.int64)
        self._time = np.zeros(n)
        self._steps = np.zeros(n, np.int64)
        self._w0 = np.zeros(n)
        self._done = np.zeros(n, bool)
        self._lockstep = True  # every copy at the same time: one compiled call on the whole buffers
        self._command = system.param_index("external_command.command_v")
        self._rngs: list[np.random.Generator] = []
        self._needs_reset = True  # until reset(): never reset, or the last step failed at the solver

    def _reset_one(self, k: int) -> None:
        params = _scatter(self.env.base, self.env.randomize, self._rngs[k])
        s = self.env.stepper
        s.reset(params)
        self._p[k], self._work[k] = s.session.p, s.session.work
        self._mode[k], self._mem[k], self._out[k, :, 0] = s.session.mode, s.session.mem, s.row
        self._time[k], self._steps[k], self._w0[k] = 0.0, 0, s.row[self.env._w_index]

    def _observations(self) -> np.ndarray:
        return _observed(self._out[:, self.env._obs_index, 0], self.single_observation_space)

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        seeds = self._seeds(seed)
        self._rngs = [np.random.default_rng(s) for s in seeds]
        for k in range(self.num_envs):
            self._reset_one(k)
        self._done[:] = False
        self._lockstep = True
        self._needs_reset = False
        return self._observations(), {}

    def _advance(self, sel: np.ndarray | None, t_end_s: float) -> None:
        """Advance the copies ``sel`` (default: all; all at one time) to ``t_end_s`` in one compiled call."""
        whole = (self._p, self._out, self._stats, self._work, self._mode, self._mem, self._g, self._status)
        p, out, stats, work, mode, mem, g, status = whole if sel is None else (buffer[sel] for buffer in whole)
        t0 = float(self._time[0 if sel is None else sel[0]])
        self._mod.advance_batch(p, t0, t_end_s, *self._settings, out, stats, work, mode, mem, g, status)
        if status.any():
            self._needs_reset = True  # the copies are where the failure left them
            raise SimulationError(f"a copy failed at the solver at t = {t0:.6g} s: "
                                  f"{S.STATUS_MESSAGES[int(status[status != S.STATUS_OK][0])]}; reset() to go on.")
        if sel is None:
            self._time[:], self._steps[:] = t_end_s, self._steps + 1
        else:  # the gathered copies back into the buffers
            self._work[sel], self._mode[sel], self._mem[sel], self._out[sel] = work, mode, mem, out
            self._time[sel], self._steps[sel] = t_end_s, self._steps[sel] + 1

    def _seeds(self, seed: object) -> list[int | None]:
        """One seed per copy: none, ``seed + k``, or a list of one per copy."""
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)) and seed >= 0:
            return [int(seed) + k for k in range(n)]
        if (isinstance(seed, list) and len(seed) == n
                and all(isinstance(s, (int, np.integer)) and not isinstance(s, (bool, np.bool_)) and s >= 0
                        for s in seed)):
            return [int(s) for s in seed]
        raise ParameterError(f"seed = {seed!r:.80} is not allowed: give None, a whole number >= 0, or a list of {n} "
                             "such numbers (one per copy).")

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance every running copy one period; a copy that ended on the previous step is
        reset instead (its action ignored, reward 0), as Gymnasium's next-step autoreset."""
        values = _action_values(actions, self.num_envs, "actions")
        if self._needs_reset:
            raise ParameterError("the environment has not been reset since it was built or its last step failed: "
                                 "call reset() before step().")
        restart = self._done  # the copies that ended on the previous step
        restarting = bool(restart.any())
        for k in np.flatnonzero(restart) if restarting else ():
            self._reset_one(int(k))
        self._p[:, self._command] = values.clip(-1.0, 1.0) * self.env.voltage_limit_v
        env, w_index = self.env, self.env._w_index
        w_before = self._out[:, w_index, 0].copy()
        period_s = env.stepper.control_period_s
        running = ~restart
        if self._lockstep and not restarting:  # the whole buffers in one call, no copies to gather
            self._advance(None, (int(self._steps[0]) + 1) * period_s)
        else:
            t1 = (self._steps + 1) * period_s
            for t_end in np.unique(t1[running]):  # copies that started together advance together
                self._advance(np.flatnonzero(running & (t1 == t_end)), float(t_end))
            self._lockstep = bool((self._steps == self._steps[0]).all())
        n, space = self.num_envs, self.single_observation_space
        obs, rewards = np.empty((n, space.shape[0]), np.float32), np.empty(n)
        terminated, truncated = np.empty(n, bool), np.empty(n, bool)
        _copies_outcome(self._out, env._obs_index, w_index, env._stop_index, space.low, space.high, w_before,
                        self._w0, self._time, running, env.reward_scale_m, env.short_circuit_penalty,
                        env.target_depth_m, env._time_limit_end_s, obs, rewards, terminated, truncated)
        self._done = terminated | truncated
        return obs, rewards, terminated, truncated, {}

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="edmsim.simulation.envs:EDMGapEnv")
