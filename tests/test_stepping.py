"""The stepping API and the Gymnasium environments (``edmsim.simulation.stepping``, ``edmsim.simulation.envs``):
a PID written in Python on the Stepper reproduces edmsim's own sampled PID, resets are
exact, the environment passes Gymnasium's checker, a PID agent machines to the target
depth with the return the physics gives, and the vectorised copies equal single ones."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import edmsim
from edmsim import ParameterError, SystemParams
from edmsim.components.amplifier import input_range_v
from edmsim.components.process.equations import reference_voltage_v
from edmsim.simulation.envs import EDMGapEnv, EDMGapVectorEnv
from edmsim.simulation.stepping import Stepper

PERIOD_S = 2e-4


class _SampledPID:
    """The discrete law of ``components.controllers.pid.sample``, written again here."""

    def __init__(self, params: SystemParams) -> None:
        self.c, self.limit = params.controller, input_range_v(params)  # the amplifier's input range
        self.integral, self.derivative, self.previous = 0.0, 0.0, None

    def __call__(self, e: float) -> float:
        c = self.c
        if self.previous is None:
            self.previous = e
        tf = c.derivative_filter_time_s
        self.derivative = (tf * self.derivative + c.kd_v_s_per_m * (e - self.previous)) / (tf + PERIOD_S)
        u = c.kp_v_per_m * e + self.integral + self.derivative
        held = min(max(u, -self.limit), self.limit)
        if held == u or e * u < 0.0:
            self.integral += PERIOD_S * c.ki_v_per_m_s * e
        self.previous = e
        return held


def _error(signals: dict[str, float], params: SystemParams, experiment: str) -> float:
    if experiment == "servo":
        return signals["electrode_position_m"] - params.experiment.servo_target_position_m
    return params.process.control_gain_m_per_v * (signals["measured_gap_voltage_v"] - reference_voltage_v(params))


@pytest.mark.parametrize(("experiment", "process"), [("servo", "average"), ("edm", "average"), ("edm", "pulse")])
def test_a_python_pid_on_the_stepper_reproduces_the_sampled_pid_of_simulate(
    preset: SystemParams, experiment: str, process: str
) -> None:
    """With ``process.model = "pulse"`` the stepper steps the pulse train (its windows are
    time events inside the periods), so the same seed gives simulate's electrode path."""
    params = preset.with_values({"controller.sample_period_s": PERIOD_S, "solver.output_interval_s": PERIOD_S,
                                 "experiment.servo_duration_s": 0.1, "experiment.edm_duration_s": 0.1,
                                 "process.model": process})
    reference = edmsim.simulate(params, experiment)
    stepper, pid = Stepper(params, experiment, control_period_s=PERIOD_S), _SampledPID(params)
    signals = stepper.reset()
    z = [signals["electrode_position_m"]]
    for _ in range(len(reference.time_s) - 1):
        signals = stepper.step(pid(_error(signals, params, experiment)))
        z.append(signals["electrode_position_m"])
    travel = params.experiment.initial_electrode_position_m
    assert np.max(np.abs(np.array(z) - reference["electrode_position_m"])) <= 1e-6 * travel
    assert stepper.time_s == pytest.approx(0.1, rel=1e-12)


def test_reset_restarts_the_same_run_exactly(preset: SystemParams) -> None:
    stepper = Stepper(preset, "edm")
    first = [stepper.step(3.0)["gap_m"] for _ in range(50)]
    stepper.reset()
    assert [stepper.step(3.0)["gap_m"] for _ in range(50)] == first


def test_reset_refuses_params_of_another_composition(preset: SystemParams) -> None:
    """The stepper's system holds the process and friction law its params named: new params
    naming others would be packed into the wrong components, so reset refuses them."""
    pulse = preset.with_values({"process.model": "pulse"})
    with pytest.raises(ParameterError, match=r"params\.process\.model = 'pulse' is not allowed in reset: this "
                                             r"stepper steps 'average'"):
        Stepper(preset, "edm").reset(pulse)
    assert Stepper(preset, "servo").reset(pulse)["time_s"] == 0.0  # the servo has no workpiece, so no process


def test_stepper_refuses_a_bad_command_and_a_bad_experiment(preset: SystemParams) -> None:
    stepper = Stepper(preset, "servo")
    with pytest.raises(ParameterError, match="command_v = nan is not allowed"):
        stepper.step(float("nan"))
    with pytest.raises(ParameterError, match="experiment = 'open-loop' is not allowed for stepping"):
        Stepper(preset, "open-loop")
    with pytest.raises(ParameterError, match="control_period_s = 0 is not allowed"):
        Stepper(preset, control_period_s=0)


def test_an_environment_step_is_a_plain_steppers_period_to_the_bit() -> None:
    """The environment's step (its short action path, its views of the session's signals)
    gives exactly what the module docstring defines from a plain Stepper held at the same
    commands: the float32 signals clipped to the bounds; the depth machined over
    ``reward_scale_m``, less the penalty when the period ends on the workpiece."""
    env = EDMGapEnv(target_depth_m=1e-8, time_limit_s=0.06, randomize={"friction.coulomb_torque_nm": 0.3})
    low, high = env.observation_space.low, env.observation_space.high

    def observed(signals: dict[str, float]) -> np.ndarray:
        names = ("measured_gap_voltage_v", "electrode_position_m", "electrode_velocity_m_s")
        return np.clip(np.array([signals[name] for name in names], dtype=np.float32), low, high)

    obs, _ = env.reset(seed=3)
    plain = Stepper(env.stepper.params, "edm", control_period_s=env.stepper.control_period_s)
    signals = plain.reset()
    assert obs.tobytes() == observed(signals).tobytes()
    w0, shorts = signals["workpiece_position_m"], 0
    actions = np.random.default_rng(1).uniform(-1.5, 1.5, size=(300, 1)).astype(np.float32)
    actions[::3] = 1.0  # full feed often enough to reach the workpiece
    for k, action in enumerate(actions):
        w_before = signals["workpiece_position_m"]
        signals = plain.step(float(np.clip(action[0], -1.0, 1.0)) * env.voltage_limit_v)
        given = action if k % 4 else [float(action[0])]  # the short path and the general one
        obs, reward, terminated, truncated, info = env.step(given)  # type: ignore[arg-type]
        w, shorted = signals["workpiece_position_m"], signals["stop_mode"] == 2
        assert obs.dtype == np.float32 and obs.tobytes() == observed(signals).tobytes()
        assert reward == (w_before - w) / env.reward_scale_m - env.short_circuit_penalty * shorted
        assert info == {"time_s": plain.time_s, "depth_m": w0 - w, "short_circuit": shorted}
        assert terminated == (w0 - w >= 1e-8)
        shorts += shorted
        if terminated or truncated:
            break
    assert terminated and shorts > 0


def test_the_environment_passes_gymnasiums_checker() -> None:
    check_env(EDMGapEnv(), skip_render_check=True)


def _pid_episode(env: EDMGapEnv, seed: int) -> tuple[float, dict, bool, int]:
    params = env.base.with_values({"controller.sample_period_s": env.stepper.control_period_s})
    pid, obs = _SampledPID(params), env.reset(seed=seed)[0]
    vref, kc = reference_voltage_v(params), params.process.control_gain_m_per_v
    total, steps = 0.0, 0
    while True:
        action = np.array([pid(kc * (float(obs[0]) - vref)) / env.voltage_limit_v], dtype=np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        total, steps = total + reward, steps + 1
        assert env.observation_space.contains(obs)
        if terminated or truncated:
            return total, info, terminated, steps


def test_a_pid_agent_machines_to_the_target_depth_and_earns_the_depth_in_reward_scales() -> None:
    """No short circuit on the way, so the return is the machined depth over the reward's
    scale: the target, overshot by at most the last step's removal."""
    env = EDMGapEnv(target_depth_m=0.5e-6, time_limit_s=1.0)
    total, info, terminated, _ = _pid_episode(env, seed=0)
    assert terminated and not info["short_circuit"]
    assert total == pytest.approx(info["depth_m"] / env.reward_scale_m, rel=1e-9)
    target = 0.5e-6 / env.reward_scale_m
    assert target <= total <= target * 1.01
    assert _pid_episode(env, seed=5)[0] == total  # no randomisation: the seed changes nothing


def test_randomised_plants_follow_the_seed() -> None:
    env = EDMGapEnv(randomize={"friction.coulomb_torque_nm": 0.5})
    coulomb = []
    for seed in (1, 2, 1):
        env.reset(seed=seed)
        coulomb.append(env.stepper.params.friction.coulomb_torque_nm)
    assert coulomb[0] == coulomb[2] != coulomb[1]
    base = env.base.friction.coulomb_torque_nm
    assert all(0.5 * base <= c <= 1.5 * base for c in coulomb)
    with pytest.raises(ParameterError, match=r"randomize\['controller\.kp_v_per_m'\] is not allowed"):
        EDMGapEnv(randomize={"controller.kp_v_per_m": 0.1})


@pytest.mark.parametrize("process", ["average", "pulse"])
def test_vectorised_copies_equal_single_environments_and_autoreset_on_the_next_step(
    preset: SystemParams, process: str
) -> None:
    """Both step the composition the params name (the pulse train too, same seed, same pulses)."""
    params = preset.with_values({"process.model": process})
    vector = EDMGapVectorEnv(3, params, target_depth_m=1e-9, time_limit_s=0.01)
    singles = [EDMGapEnv(params, target_depth_m=1e-9, time_limit_s=0.01) for _ in range(3)]
    assert ("pulses_drawn" in vector.env.stepper.system.signal_names) == (process == "pulse")
    obs, _ = vector.reset(seed=0)
    assert np.array_equal(obs, np.stack([e.reset(seed=k)[0] for k, e in enumerate(singles)]))
    actions = np.array([[0.3], [0.5], [1.0]], dtype=np.float32)
    ended = np.zeros(3, bool)
    for _ in range(60):
        obs, rewards, terminated, truncated, _ = vector.step(actions)
        for k, env in enumerate(singles):
            if ended[k]:  # the vector copy reset itself on this step: reset obs, reward 0
                expected_obs, expected_reward = env.reset(seed=k)[0], 0.0
                done = False
            else:
                expected_obs, expected_reward, term, trunc, _ = env.step(actions[k])
                done = term or trunc
                assert (terminated[k], truncated[k]) == (term, trunc)
            assert np.array_equal(obs[k], expected_obs) and rewards[k] == expected_reward
            ended[k] = done
    assert vector.observation_space.shape == (3, 3) and vector.action_space.shape == (3, 1)


def test_each_pulse_episode_draws_its_own_pulse_train_from_the_reset_seed(preset: SystemParams) -> None:
    """With the pulse-level process an episode's ``pulse.seed`` comes from the environment's
    generator: the same reset seed repeats the gap voltage the servo sees to the bit, another
    seed gives another pulse train, and the copies of a vector environment (seeds 0, 1, 2)
    machine under pulse trains of their own, though they get the same actions."""
    params = preset.with_values({"process.model": "pulse", "experiment.initial_electrode_position_m": 25e-6})
    env = EDMGapEnv(params)  # 25 um from the workpiece: sparks from the first window on
    action = np.array([0.3], dtype=np.float32)

    def gap_voltages(seed: int) -> list[float]:
        env.reset(seed=seed)
        return [float(env.step(action)[0][0]) for _ in range(20)]

    first = gap_voltages(1)
    assert gap_voltages(1) == first and gap_voltages(2) != first
    vector = EDMGapVectorEnv(3, params)
    vector.reset(seed=0)
    for _ in range(20):
        obs = vector.step(np.full((3, 1), 0.3, dtype=np.float32))[0]
    assert len({float(v) for v in obs[:, 0]}) == 3


def test_a_vector_step_that_fails_at_the_solver_wants_a_reset(preset: SystemParams) -> None:
    """A failed compiled call leaves the copies where the failure left them, so the vector
    environment refuses to step on until a reset, which starts the copies afresh."""
    with pytest.warns(edmsim.PlausibilityWarning):
        starved = preset.with_values({"solver.max_steps": 1})  # too few steps for one period
    vector = EDMGapVectorEnv(2, starved)
    obs, _ = vector.reset(seed=0)
    actions = np.full((2, 1), 0.5, dtype=np.float32)
    with pytest.raises(edmsim.SimulationError, match="max_steps"):
        vector.step(actions)
    with pytest.raises(ParameterError, match=r"its last step failed: call reset\(\) before step\(\)"):
        vector.step(actions)
    assert np.array_equal(vector.reset(seed=0)[0], obs)


def test_a_vector_environment_refuses_to_step_before_its_first_reset() -> None:
    """Its copies have no state until reset(): a step is refused in one sentence, and after
    the reset the copies step."""
    vector = EDMGapVectorEnv(2)
    actions = np.full((2, 1), 0.5, dtype=np.float32)
    with pytest.raises(ParameterError, match=r"has not been reset since it was built"):
        vector.step(actions)
    vector.reset(seed=0)
    obs, rewards, terminated, truncated, _ = vector.step(actions)
    assert obs.shape == (2, 3) and np.isfinite(rewards).all() and not (terminated | truncated).any()


def test_the_environment_is_registered_with_gymnasium() -> None:
    import gymnasium as gym

    from edmsim.simulation.envs import ENV_ID

    env = gym.make(ENV_ID, target_depth_m=0.2e-6, time_limit_s=0.05)
    assert env.spec is not None and env.spec.id == ENV_ID
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


def test_steady_machining_and_a_short_circuit_both_earn_rewards_of_order_one() -> None:
    """The reward's scale is eq. (5)'s removal per control period at the reference gap, so a
    PID holding the gap near it earns about 1 per step, and a step that ends on the
    workpiece costs the penalty (exactly, once nothing is removed in the short): the two
    are of the same order, not 3e-4 against 1."""
    env = EDMGapEnv(target_depth_m=1.0, time_limit_s=0.3)
    params = env.base.with_values({"controller.sample_period_s": env.stepper.control_period_s})
    pid, obs = _SampledPID(params), env.reset(seed=0)[0]
    vref, kc = reference_voltage_v(params), params.process.control_gain_m_per_v
    rewards = []
    for _ in range(round(0.3 / env.stepper.control_period_s)):
        action = np.array([pid(kc * (float(obs[0]) - vref)) / env.voltage_limit_v], dtype=np.float32)
        obs, reward, *_ = env.step(action)
        rewards.append(reward)
    steady = float(np.mean(rewards[-len(rewards) // 4:]))  # the last quarter, at the reference gap
    assert 0.5 < steady < 2.0
    env.reset(seed=0)
    shorted, depth = [], 0.0
    for _ in range(400):  # full feed for 80 ms: onto the workpiece, and held there
        _, reward, _, _, info = env.step(np.array([1.0], dtype=np.float32))
        if info["short_circuit"]:  # on the workpiece at the end of the step: the penalty, less what it machined
            removed = (info["depth_m"] - depth) / env.reward_scale_m
            assert reward == pytest.approx(removed - env.short_circuit_penalty, abs=1e-9)
            shorted.append(reward)
        depth = info["depth_m"]
    held = [r for r in shorted if r == -1.0]  # a step spent on the workpiece throughout removes nothing
    assert len(held) >= 0.9 * len(shorted) > 100
