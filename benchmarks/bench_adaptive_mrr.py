"""Does the self-tuning regulator remove more metal than a fixed PID, without more shorts?

Issue 22's goal: the adaptive controller beats the fixed PID on MRR by at least 10 % at an
equal or lower short ratio, over at least 30 seeds of the pulse process, with the 95 %
confidence interval of the difference excluding 0.

Each controller machines the ``lee2016`` preset with ``process.model = "pulse"`` for 2 s
(the machining API, :func:`edmsim.simulation.machining.machine`, from the 280 µm approach on), seeds
100 .. 129 (the tuning below used seeds 0-2 only, so the benchmark seeds are fresh). MRR and
short ratio per run come from :func:`edmsim.studies.pulse_analysis.run_metrics`; the comparison is
paired by seed (the same random streams), with Student-t 95 % intervals of the mean paired
difference from :func:`scipy.stats.ttest_rel` and :func:`scipy.stats.ttest_1samp`.

How each controller was tuned (MRR of the 2 s pulse-process run, mean of seeds 0-2):

* ``PID lee2016``: the preset's gains, tuned on the linear model (its docstring).
* ``PID MRR-tuned``: the best of a grid Kp in {1, 2, 4, 6} x 1e5 V/m, Kd in {1, 2, 4} x 1e3
  V s/m, Ki in {2e4, 2e5} V/(m s) (24 points): Kp 4e5, Ki 2e5, Kd 1e3 gave 9.45 mm³/min at a
  1.05 % short ratio (the preset: 9.35 and 1.26 %); the grid's MRR spans 8.0-9.45.
* ``STR default``: the self_tuning defaults (omega_n 30 rad/s, zeta 1, omega_o 1000 rad/s,
  T_s 1 ms, lambda 0.99): the best of the designs whose approach on the averaged process does
  not touch the workpiece; 9.28 mm³/min at 0.92 %.
* ``STR MRR-tuned``: the best of two grids, omega_n in {15, 30, 60} x omega_o in {300, 600,
  1000} x zeta in {0.7, 1} (T_s 1 ms, lambda 0.99), then omega_n in {45, 60, 90} x omega_o
  in {1000, 2000} x T_s in {0.5, 1} ms x lambda in {0.99, 0.999} (zeta 1), 42 designs with
  MRR from 0.001 (a slow design that never starts the approach) to 9.36 mm³/min: omega_n 90,
  omega_o 1000, T_s 0.5 ms, 9.36 mm³/min at 0.99 % (its averaged-process approach touches
  the workpiece for 2 ms).

The generator bounds the answer: eq. (5) per discharge over ``t_on + t_off`` (every pulse a
normal spark with no ignition delay) is printed as the ceiling.

Run: ``python benchmarks/bench_adaptive_mrr.py`` (``--quick``: 5 seeds).
"""

from __future__ import annotations

import sys
import time
import warnings

import numpy as np
import pandas as pd
from scipy import stats

import edmsim
from edmsim.components.process.equations import removal_rate_m3_s
from edmsim.config.blocks import SystemParams
from edmsim.errors import PlausibilityWarning
from edmsim.simulation.machining import machine
from edmsim.studies.pulse_analysis import run_metrics

DURATION_S = 2.0
SEEDS = range(100, 130)
M3_PER_S_TO_MM3_PER_MIN = 1e9 * 60.0
CONTROLLERS: dict[str, dict[str, object]] = {
    "PID lee2016": {},
    "PID MRR-tuned": {"controller.kp_v_per_m": 4e5, "controller.ki_v_per_m_s": 2e5, "controller.kd_v_s_per_m": 1e3},
    "STR default": {"controller.kind": "self_tuning"},
    "STR MRR-tuned": {"controller.kind": "self_tuning", "controller.closed_loop_frequency_rad_s": 90.0,
                      "controller.sample_period_s": 5e-4},
}
BASELINE, CHALLENGERS = "PID MRR-tuned", ("STR default", "STR MRR-tuned")


def machined(params: SystemParams, seed: int) -> dict[str, float]:
    """One 2 s machining run (an unreachable depth: the run ends at the time limit)."""
    run = machine(params.with_values({"pulse.seed": seed}), 1.0, max_duration_s=DURATION_S, output_interval_s=1e-3,
                  progress=False)
    return run_metrics(run.result)


def ceiling_mm3_per_min(params: SystemParams) -> float:
    """Eq. (5) with every pulse a normal spark and no ignition delay: the generator's bound."""
    pr = params.process
    rate = removal_rate_m3_s(pr.removal_constant, pr.material_factor_m3_per_j, pr.arc_voltage_v, pr.gap_current_a,
                             1.0 / (pr.pulse_on_time_s + pr.pulse_off_time_s), pr.pulse_on_time_s)
    return rate * M3_PER_S_TO_MM3_PER_MIN


def paired(table: pd.DataFrame, challenger: str, metric: str) -> tuple[float, float, float, float]:
    """Mean paired difference challenger - baseline with its 95 % interval, and the p-value."""
    a, b = table[(challenger, metric)].to_numpy(), table[(BASELINE, metric)].to_numpy()
    test = stats.ttest_rel(a, b)
    ci = test.confidence_interval(0.95)
    return float(np.mean(a - b)), float(ci.low), float(ci.high), float(test.pvalue)


def relative(table: pd.DataFrame, challenger: str) -> tuple[float, float, float]:
    """Mean paired relative MRR difference (challenger / baseline - 1) with its 95 % interval."""
    ratio = table[(challenger, "mrr_mm3_per_min")].to_numpy() / table[(BASELINE, "mrr_mm3_per_min")].to_numpy() - 1.0
    ci = stats.ttest_1samp(ratio, 0.0).confidence_interval(0.95)
    return float(ratio.mean()), float(ci.low), float(ci.high)


def main() -> None:
    warnings.simplefilter("ignore", PlausibilityWarning)
    seeds = list(SEEDS)[:5] if "--quick" in sys.argv else list(SEEDS)
    base = edmsim.lee2016().with_values({"process.model": "pulse"})
    base = base.with_solver(base.solver.replace(max_steps=10**9))
    rows: dict[tuple[str, str], list[float]] = {}
    start = time.perf_counter()
    for name, changes in CONTROLLERS.items():
        params = base.with_values(changes)
        for seed in seeds:
            m = machined(params, seed)
            for metric in ("mrr_mm3_per_min", "short_ratio", "arc_ratio", "ignition_delay_mean_s"):
                rows.setdefault((name, metric), []).append(m[metric])
    table = pd.DataFrame(rows, index=pd.Index(seeds, name="seed"))
    print(f"{len(seeds)} seeds x {len(CONTROLLERS)} controllers, {DURATION_S:g} s of pulse-process machining each "
          f"({time.perf_counter() - start:.0f} s wall)")
    print(f"generator ceiling (eq. 5, every pulse a spark with no delay): {ceiling_mm3_per_min(base):.2f} mm³/min\n")
    print(f"{'controller':<15} {'MRR mm³/min':>12} {'short %':>8} {'arc %':>7} {'delay µs':>9}")
    for name in CONTROLLERS:
        mean = {metric: table[(name, metric)].mean() for metric in
                ("mrr_mm3_per_min", "short_ratio", "arc_ratio", "ignition_delay_mean_s")}
        print(f"{name:<15} {mean['mrr_mm3_per_min']:12.3f} {100 * mean['short_ratio']:8.2f} "
              f"{100 * mean['arc_ratio']:7.2f} {1e6 * mean['ignition_delay_mean_s']:9.2f}")
    print(f"\npaired against {BASELINE} (95 % Student-t intervals over seeds):")
    for name in CHALLENGERS:
        mean, low, high = relative(table, name)
        d_short = paired(table, name, "short_ratio")
        d_mrr = paired(table, name, "mrr_mm3_per_min")
        goal = low >= 0.10 and d_short[2] <= 0.0
        print(f"  {name}: MRR {100 * mean:+.2f} % [{100 * low:+.2f}, {100 * high:+.2f}] "
              f"({d_mrr[0]:+.3f} mm³/min, p = {d_mrr[3]:.2g}); short ratio {100 * d_short[0]:+.3f} points "
              f"[{100 * d_short[1]:+.3f}, {100 * d_short[2]:+.3f}] (p = {d_short[3]:.2g}); "
              f"goal (MRR +10 %, no more shorts) {'met' if goal else 'NOT met'}")


if __name__ == "__main__":
    main()
