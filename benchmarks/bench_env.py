"""Stepping throughput: environment steps per second of ``edmsim.simulation.envs.EDMGapEnv`` (one
environment), of ``EDMGapVectorEnv`` (copies in one compiled parallel call, on 1 and on 2
numba threads), and, side by side, of the step a user would otherwise write: SciPy
``solve_ivp`` (RK45, the same tolerances) over one control period on the same compiled
right-hand side, with the modes frozen inside the step (so it does *less* than edmsim's step,
which locates every switch).

The split of one environment's step: the rate of ``Stepper.advance`` (the environment less
its action check, observation and reward) and of the compiled ``advance`` alone over the same
periods (the stepper less its session's Python: the period's save, the argument marshalling).

Run: ``python benchmarks/bench_env.py``. Each rate is the best of three timed runs after a
warm-up; the split of a step is also given in CPU time (``time.thread_time``, the best of
five runs of 3 000 steps), which other jobs on the machine disturb less. Quote the ratios:
these machines are shared.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numba
import numpy as np
from scipy.integrate import solve_ivp

import edmsim
from edmsim.simulation.envs import EDMGapEnv, EDMGapVectorEnv

STEPS = 5000
COPIES = (1, 4, 16, 64, 256)


def rate(fn: Callable[[int], None], steps: int, repeats: int = 3,
         clock: Callable[[], float] = time.perf_counter) -> float:
    """Calls of ``fn``'s loop per second of ``clock``: the best of ``repeats`` runs of ``steps``."""
    fn(10)  # warm-up (compiles on the first run)
    best = np.inf
    for _ in range(repeats):
        t0 = clock()
        fn(steps)
        best = min(best, clock() - t0)
    return steps / best


def _env() -> EDMGapEnv:
    env = EDMGapEnv(time_limit_s=1e9, target_depth_m=1.0)
    env.reset(seed=0)
    return env


def env_steps(env: EDMGapEnv, n: int) -> None:
    action = np.array([0.25], dtype=np.float32)
    for _ in range(n):
        env.step(action)


def stepper_steps(env: EDMGapEnv, n: int) -> None:
    command_v = 0.25 * env.voltage_limit_v
    for _ in range(n):
        env.stepper.advance(command_v)


def kernel_steps(env: EDMGapEnv, n: int) -> None:
    """The compiled ``advance`` of the stepper's session over the next ``n`` periods."""
    s, period_s = env.stepper.session, env.stepper.control_period_s
    s.p[s.system.param_index("external_command.command_v")] = 0.25 * env.voltage_limit_v
    advance, t = s.system.module.advance, s.time_s
    for _ in range(n):
        advance(s.p, t, t + period_s, t + period_s, 1, *s._settings, s._out, 0, 1, s.sel, s.sig, s.stats, s.work,
                s.mode, s.mem, s.g, -1, True)
        t += period_s
    s.time_s = t


def scipy_steps(n: int) -> None:
    env = EDMGapEnv()
    env.reset(seed=0)
    s = env.stepper.session
    mod, p, mode, mem = s.system.module, s.p.copy(), s.mode.copy(), s.mem.copy()
    p[s.system.param_index("external_command.command_v")] = 0.25 * env.voltage_limit_v
    dx = np.empty(s.system.n_states)

    def f(t: float, x: np.ndarray) -> np.ndarray:
        mod.rhs(t, x, mode, mem, p, dx)
        return dx.copy()

    y, t = s.work[0].copy(), 0.0
    solver, period_s = env.base.solver, env.stepper.control_period_s
    atol = s.system.atol(solver)
    for _ in range(n):
        sol = solve_ivp(f, (t, t + period_s), y, method="RK45", rtol=solver.rtol, atol=atol)
        y, t = sol.y[:, -1], t + period_s


def vector_rate(n: int, threads: int) -> float:
    """Environment steps per second of ``n`` copies (lockstep) on ``threads`` numba threads."""
    vector = EDMGapVectorEnv(n, time_limit_s=1e9, target_depth_m=1.0)
    vector.reset(seed=0)
    actions = np.full((n, 1), 0.25, dtype=np.float32)

    def vector_steps(k: int) -> None:
        for _ in range(k):
            vector.step(actions)

    numba.set_num_threads(threads)
    try:
        return rate(vector_steps, max(200, 4000 // n)) * n
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)


def main() -> None:
    env = _env()
    single = rate(lambda n: env_steps(env, n), STEPS)
    stepper = rate(lambda n: stepper_steps(env, n), STEPS)
    kernel = rate(lambda n: kernel_steps(env, n), STEPS)
    peer = rate(scipy_steps, 500)
    print(f"EDMGapEnv, control period 0.2 ms, rtol {edmsim.lee2016().solver.rtol:g}, constant action 0.25")
    print(f"{'stepper':<48} {'env steps/s':>12} {'ratio':>8}")
    print(f"{'edmsim EDMGapEnv (one env)':<48} {single:>12.0f} {1.0:>7.1f}x")
    print(f"{'  its Stepper.advance alone':<48} {stepper:>12.0f} {stepper / single:>7.1f}x")
    print(f"{'  its compiled advance alone':<48} {kernel:>12.0f} {kernel / single:>7.1f}x")
    print(f"{'SciPy solve_ivp RK45 per step (modes frozen)':<48} {peer:>12.0f} {peer / single:>7.3f}x")
    step_us = 1e6 / rate(lambda n: env_steps(env, n), 3000, 5, time.thread_time)  # CPU time: less load noise
    kernel_us = 1e6 / rate(lambda n: kernel_steps(env, n), 3000, 5, time.thread_time)
    print(f"one env step: {step_us:.2f} us of CPU time, {kernel_us:.2f} us the compiled advance, "
          f"{step_us - kernel_us:.2f} us ({(step_us - kernel_us) / step_us:.0%}) Python")
    for threads in (1, 2):
        for n in COPIES:
            r = vector_rate(n, threads)
            label = f"edmsim EDMGapVectorEnv, {n} copies, {threads} thread{'s' if threads > 1 else ''}"
            print(f"{label:<48} {r:>12.0f} {r / single:>7.1f}x")


if __name__ == "__main__":
    main()
