"""The pulse-level process against the averaged one (eqs. 5-7) over the same simulated time.

Side by side in one run, interleaved (CPU time of this process, median of the repeats):

* the complete nonlinear EDM experiment, 0.5 s (output every 0.1 ms);
* a machining-scale run, 20 s (output every 1 ms);

each with ``process.model = "average"`` and ``"pulse"``, at the preset's rtol (1e-8) and at
1e-6. It prints the cost ratio pulse / average (the issue's target: at most 10x), the ODE
step attempts of each (and the pulse model's per pulse window, and its mode changes), and the
pulses simulated per CPU second; ``pulse_step_causes.py`` says where the steps go. Kernels are compiled (or loaded)
before the clock starts.

Run: ``python benchmarks/bench_pulse.py`` (``--quick``: the 0.5 s runs only; ``name=value``
arguments change the preset for both models, e.g. ``pulse.window_s=1e-3``).
"""

from __future__ import annotations

import statistics
import sys
import time

import edmsim
from edmsim.config.blocks import SystemParams


def cpu_time(params: SystemParams) -> tuple[float, edmsim.SimulationResult]:
    t0 = time.process_time()
    result = edmsim.simulate(params, "edm")
    return time.process_time() - t0, result


def compare(label: str, base: SystemParams, repeats: int) -> None:
    models = {name: base.with_values({"process.model": name}) for name in ("average", "pulse")}
    for params in models.values():
        edmsim.simulate(params.with_values({"experiment.edm_duration_s": params.solver.output_interval_s}), "edm")
    times: dict[str, list[float]] = {name: [] for name in models}
    results: dict[str, edmsim.SimulationResult] = {}
    for _ in range(repeats):  # interleaved, so that a change of machine load hits both
        for name, params in models.items():
            elapsed, results[name] = cpu_time(params)
            times[name].append(elapsed)
    cost = {name: statistics.median(values) for name, values in times.items()}
    pulses = sum(results["pulse"][f"pulses_{s}"][-1] for s in ("open", "normal", "arc", "short"))
    steps = {name: r.stats["steps"] + r.stats["rejected_steps"] for name, r in results.items()}
    windows = base.experiment.edm_duration_s / base.pulse.window_s
    print(f"{label:<34} pulse/average {cost['pulse'] / cost['average']:6.1f}x   "
          f"steps {steps['average']:>8} / {steps['pulse']:>8} ({steps['pulse'] / windows:4.1f} per window, "
          f"{results['pulse'].stats['events']} mode changes)   {pulses / cost['pulse']:>9.3g} pulses per CPU second")


def main() -> None:
    overrides = {}
    for key, _, value in (arg.partition("=") for arg in sys.argv[1:] if "=" in arg):
        try:
            overrides[key] = float(value)
        except ValueError:
            sys.exit(f"{key} = {value!r} is not allowed: a change of the preset takes a number "
                     "(e.g. pulse.window_s=1e-3).")
    preset = edmsim.lee2016().with_values(overrides)
    quick = "--quick" in sys.argv
    cases = [("edm, 0.5 s", {"experiment.edm_duration_s": 0.5, "solver.output_interval_s": 1e-4}, 3)]
    if not quick:
        cases.append(("machining, 20 s", {"experiment.edm_duration_s": 20.0, "solver.output_interval_s": 1e-3}, 1))
    print("cost of the pulse-level process over the averaged one, same simulated time (CPU time)")
    for rtol in (1e-8, 1e-6):
        for label, changes, repeats in cases:
            params = preset.with_values(changes)
            params = params.with_solver(params.solver.replace(rtol=rtol, max_steps=10**9))  # 20 s: millions
            compare(f"{label}, rtol {rtol:g}", params, repeats)


if __name__ == "__main__":
    main()
