"""Sweep throughput and peak memory: a Kp x Coulomb grid on the 0.2 s nonlinear servo.

Side by side in one run: the raw batch API on the first chunk's variants, and the whole
sweep (chunks, parquet, NetCDF, figure) through ``edmsim.studies.sweep.run_sweep``; peak resident
memory is read from the operating system after each phase, to show that it does not grow
with the number of variants (metrics stream out chunk by chunk).

Run: ``python benchmarks/bench_sweep.py --variants 100000`` (1e6 takes about ten minutes
on two cores).
"""

from __future__ import annotations

import argparse
import math
import resource
import tempfile
import time
from pathlib import Path

import edmsim
from edmsim.simulation.batch import simulate_batch
from edmsim.studies.sweep import load_sweep_spec, run_chunk, run_sweep

SPEC = """
[sweep]
experiment = "servo"
model = "nonlinear"
preset = "lee2016"
method = "grid"
chunk_size = {chunk}

[base]
"solver.output_interval_s" = 1e-4
"experiment.servo_duration_s" = 0.2

[parameters]
"controller.kp_v_per_m" = {{ start = 1.5e5, stop = 3e5, num = {nx} }}
"friction.coulomb_torque_nm" = {{ start = 0.0, stop = 2.8e-3, num = {ny} }}
"""


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", type=int, default=100_000, help="about this many variants (a square-ish grid)")
    parser.add_argument("--chunk", type=int, default=2000, help="variants per chunk")
    args = parser.parse_args()
    ny = 100
    nx = max(1, math.ceil(args.variants / ny))
    with tempfile.TemporaryDirectory() as tmp:
        spec_path = Path(tmp) / "spec.toml"
        spec_path.write_text(SPEC.format(chunk=args.chunk, nx=nx, ny=ny), encoding="utf-8")
        spec = load_sweep_spec(spec_path)
        run_chunk(spec, 0)  # compile / load the cache
        base = edmsim.lee2016().with_values({"solver.output_interval_s": 1e-4, "experiment.servo_duration_s": 0.2})
        variants = [base.with_values({"controller.kp_v_per_m": 1.5e5 + k}) for k in range(args.chunk)]
        t0 = time.perf_counter()
        simulate_batch(variants, "servo")
        batch_rate = args.chunk / (time.perf_counter() - t0)
        rss_batch = peak_rss_mib()
        t0 = time.perf_counter()
        run_sweep(spec_path, Path(tmp) / "out", progress=False)
        wall = time.perf_counter() - t0
        n = nx * ny
    print(f"\nSweep of {n} variants (0.2 s nonlinear servo, chunks of {args.chunk})")
    print(f"  simulate_batch, one chunk : {batch_rate:8.0f} variants/s   peak RSS {rss_batch:6.0f} MiB")
    print(f"  run_sweep, whole sweep    : {n / wall:8.0f} variants/s   peak RSS {peak_rss_mib():6.0f} MiB")
    print(f"  sweep overhead over the batch API: {batch_rate / (n / wall):.2f}x")


if __name__ == "__main__":
    main()
