"""The complete nonlinear EDM system, 0.2 s, in-process after compilation, and the on-disk
compile cache across processes.

Side by side in one run:

* ``edmsim.simulate``: the whole call, with the preset's output rows (every 20 us);
* the compiled kernel alone with 0.1 ms output;
* SciPy ``solve_ivp`` (DOP853, the same rtol and atol) with event location on the same
  compiled right-hand side and guards (edmsim's reference path).

Then two fresh processes, sharing a new empty ``EDMSIM_CACHE_DIR``, each import edmsim and
run the experiment once: the first compiles and fills the cache, the second must not
compile again.

Run: ``python benchmarks/bench_edm.py``.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

import edmsim
from edmsim.simulation.experiments import system_for
from edmsim.solver.reference import solve_reference

_FRESH = (
    "import time; t=time.perf_counter(); import edmsim; edmsim.simulate(edmsim.lee2016(), 'edm'); "
    "print(time.perf_counter()-t)"
)


def median_time(fn: Callable[[], object], repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    params = edmsim.lee2016().with_values({"experiment.edm_duration_s": 0.2})
    system = system_for("edm")
    p = system.pack(params)
    coarse = params.solver.replace(output_interval_s=1e-4)
    duration = params.experiment.edm_duration_s
    rows = [
        (
            f"edmsim.simulate ({params.solver.output_interval_s * 1e6:g} us output)",
            median_time(lambda: edmsim.simulate(params, "edm"), 20),
        ),
        ("edmsim kernel (0.1 ms output)", median_time(lambda: system.run(p, duration, coarse), 20)),
        (
            "SciPy DOP853 + events, same RHS",
            median_time(
                lambda: solve_reference(system, p, duration, 1e-4, rtol=params.solver.rtol, atol=params.solver.atol), 3
            ),
        ),
    ]
    base = rows[0][1]
    print(f"\nNonlinear EDM system, {duration} s simulated (median wall after a warm-up)")
    for name, wall in rows:
        print(f"{name:<34}{wall * 1e3:>10.2f} ms{wall / base:>10.1f}x")
    print("\nFresh processes (import + one edm run) sharing a new, empty compile cache:")
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "EDMSIM_CACHE_DIR": cache}  # numba's files of edmsim live there too
        for label in ("first (compiles)", "second (cached)"):
            out = subprocess.run([sys.executable, "-c", _FRESH], capture_output=True, text=True, check=True, env=env)
            print(f"  {label:<18}{float(out.stdout):6.2f} s")


if __name__ == "__main__":
    main()
