"""Stepping throughput: environment steps per second of ``edmsim.simulation.envs.EDMGapEnv`` (one
environment), of ``EDMGapVectorEnv`` (copies in one compiled parallel call), and, side by
side, of the step a user would otherwise write: SciPy ``solve_ivp`` (RK45, the same
tolerances) over one control period on the same compiled right-hand side, with the modes
frozen inside the step (so it does *less* than edmsim's step, which locates every switch).

Run: ``python benchmarks/bench_env.py``. Quote the ratios: these machines are shared.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

import edmsim
from edmsim.simulation.envs import EDMGapEnv, EDMGapVectorEnv

STEPS = 5000


def rate(fn, steps: int) -> float:
    fn(10)  # warm-up (compiles on the first run)
    t0 = time.perf_counter()
    fn(steps)
    return steps / (time.perf_counter() - t0)


def env_steps(n: int) -> None:
    env = EDMGapEnv(time_limit_s=1e9, target_depth_m=1.0)
    env.reset(seed=0)
    action = np.array([0.25], dtype=np.float32)
    for _ in range(n):
        env.step(action)


def scipy_steps(n: int) -> None:
    env = EDMGapEnv()
    env.reset(seed=0)
    s = env.stepper
    mod, p, mode, mem = s.system.module, s._p.copy(), s._mode.copy(), s._mem.copy()
    p[s._command] = 0.25 * env.voltage_limit_v
    dx = np.empty(s.system.n_states)

    def f(t: float, x: np.ndarray) -> np.ndarray:
        mod.rhs(t, x, mode, mem, p, dx)
        return dx.copy()

    y, t = s._work[0].copy(), 0.0
    solver = env.base.solver
    for _ in range(n):
        sol = solve_ivp(f, (t, t + s.control_period_s), y, method="RK45", rtol=solver.rtol, atol=s._atol)
        y, t = sol.y[:, -1], t + s.control_period_s


def main() -> None:
    single = rate(env_steps, STEPS)
    peer = rate(scipy_steps, 500)
    print(f"EDMGapEnv, control period 0.2 ms, rtol {edmsim.lee2016().solver.rtol:g}")
    print(f"{'stepper':<44} {'env steps/s':>12} {'ratio':>8}")
    print(f"{'edmsim EDMGapEnv (one env)':<44} {single:>12.0f} {1.0:>7.1f}x")
    print(f"{'SciPy solve_ivp RK45 per step (modes frozen)':<44} {peer:>12.0f} {peer / single:>7.3f}x")
    for n in (1, 4, 16, 64):
        vector = EDMGapVectorEnv(n, time_limit_s=1e9, target_depth_m=1.0)
        vector.reset(seed=0)
        actions = np.full((n, 1), 0.25, dtype=np.float32)

        def vector_steps(k: int, vector: EDMGapVectorEnv = vector, actions: np.ndarray = actions) -> None:
            for _ in range(k):
                vector.step(actions)

        r = rate(vector_steps, 1000) * n
        print(f"{f'edmsim EDMGapVectorEnv, {n} copies':<44} {r:>12.0f} {r / single:>7.1f}x")


if __name__ == "__main__":
    main()
