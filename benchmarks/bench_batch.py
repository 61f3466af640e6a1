"""Batch throughput of ``simulate_batch`` (only the metrics kept), against the cost of one run.

Two workloads, each with the PID gain Kp varied by +-10 % over the variants:

* the 0.2 s nonlinear servo of ``bench_peers.py`` (dead band off, rtol 1e-8, atol 1e-9, a
  row every 0.1 ms);
* the preset's own servo (0.5 s, a row every 20 us, the preset's solver settings).

For each: wall time and variants per second through ``simulate_batch`` on all cores (after
one warm-up batch, so that compilation is excluded); what a run costs in the batch per core
(cores x wall / variants) and in CPU time (the process's CPU time over all threads /
variants, which the machine's other load does not inflate); and the floor under it: the CPU
time of one run's integration alone in this process (``System.run`` recording only the
time, the least of repeated runs).

Run: ``python benchmarks/bench_batch.py`` (``--variants N``, default 2 000). Ratios are what
to quote: these machines are shared and noisy.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import edmsim
from edmsim.simulation.batch import simulate_batch
from edmsim.simulation.experiments import system_of


def workloads() -> dict[str, edmsim.SystemParams]:
    """The two workloads' base parameters."""
    return {
        "0.2 s servo, 0.1 ms rows, dead band off": edmsim.lee2016().with_values({
            "dead_zone.enabled": False, "experiment.servo_duration_s": 0.2, "solver.output_interval_s": 1e-4,
            "solver.rtol": 1e-8, "solver.atol": 1e-9,
        }),
        "preset servo, 0.5 s, 20 us rows": edmsim.lee2016(),
    }


def variants(base: edmsim.SystemParams, n: int) -> list[edmsim.SystemParams]:
    """``n`` copies of ``base`` with Kp spread over +-10 %."""
    kp = base.controller.kp_v_per_m
    return [base.with_values({"controller.kp_v_per_m": k}) for k in np.linspace(0.9 * kp, 1.1 * kp, n)]


def one_run_s(params: edmsim.SystemParams, repeats: int = 7) -> float:
    """Least CPU time of one run's integration (only ``time_s`` recorded), after a warm-up."""
    system = system_of(params, "servo")
    p = system.pack(params)
    duration = params.experiment.servo_duration_s
    system.run(p, duration, params.solver, signals=["time_s"])
    best = np.inf
    for _ in range(repeats):
        t0 = time.process_time()
        system.run(p, duration, params.solver, signals=["time_s"])
        best = min(best, time.process_time() - t0)
    return float(best)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", type=int, default=2000, help="variants per batch")
    args = parser.parse_args()
    cores = len(os.sched_getaffinity(0))
    print(f"simulate_batch, {args.variants} variants, {cores} cores, wall time after a warm-up batch")
    print(f"{'workload':<40}{'wall':>9}{'variants/s':>12}{'per run per core':>18}{'CPU per run':>13}"
          f"{'one run alone':>15}")
    for name, base in workloads().items():
        batch = variants(base, args.variants)
        simulate_batch(batch[:cores * 2], "servo")
        t0, c0 = time.perf_counter(), time.process_time()
        table = simulate_batch(batch, "servo")
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        assert (table["status"] == "success").all()
        alone = one_run_s(base)
        print(f"{name:<40}{wall:>8.3f}s{args.variants / wall:>12.0f}{cores * wall / args.variants * 1e3:>15.3f} ms"
              f"{cpu / args.variants * 1e3:>10.3f} ms{alone * 1e3:>12.3f} ms")


if __name__ == "__main__":
    main()
