"""Recovery check of ``edmsim fit`` on traces (issue 17): does the fit find the optimum, and
do its intervals and its χ² test mean what they say?

Each seed draws a secret plant: the five parameters of the issue's report (armature
resistance, Coulomb torque, breakaway as a factor of Coulomb, Stribeck velocity, backlash
half width), uniform in the unit cube of the ranges a user would pick (log scales where
the range spans decades). edmsim's own ``simulate`` makes the data from it, with Gaussian
noise of a known sigma (1 % of each signal's spread) given to the fit: the open-loop 12 V
step (current and speed) and the servo step (electrode position), as in the report. The
runs are short (40 and 60 ms at 0.1 ms rows) so that 20 seeds fit in minutes. Each fit
starts from the preset's values with the default global stage and budget. From these two
steps the breakaway and the Stribeck velocity are rarely identifiable (their profiles stay
open), so the tally is mostly of the resistance, Coulomb friction and backlash; that the
fit's suggested command makes the breakaway identifiable is ``tests/test_fit.py``'s.

What is asserted, and why the bounds are statistically justified (level 95 %):

* **Coverage.** If the intervals are right, an identifiable parameter's interval misses
  the truth with probability 0.05 or less (the profile likelihood is asymptotically exact;
  with this much data the asymptotics hold unless the model is badly nonlinear, which is
  what we test). The seeds are independent, so for each parameter the misses over the
  ``n_j`` seeds where it was identifiable are at most Binomial(``n_j``, 0.05) (identifiability
  depends on the data, so it is a selection; a selection that favoured misses would show).
  The intervals of one seed are correlated, so the seeds, not the intervals, are the
  independent trials: each parameter is tallied on its own, with the bound ``k_j`` such that
  ``P(Binomial(n_j, 0.05) > k_j) <= 0.01 / 5``; by the union bound over the five parameters a
  correct method fails this check with probability at most 1 %.
* **No miss far outside.** A missed truth more than ``FAR`` half-widths beyond the estimate
  (on the side it missed) is a failure of the method, not chance: for a Gaussian profile
  that is beyond 2.5 × 1.96 = 4.9 standard errors, probability 1e-6 per interval.
* **χ²/dof.** With the model right and sigma known, χ²/dof lies in its 95 % range
  for each seed with probability 0.95 (χ² of m - n degrees of freedom, m in the thousands);
  the seeds outside are at most Binomial(20, 0.05), bounded as above at 1 %. And none may
  lie beyond the (1 - 1e-6) quantile: that is a missed optimum (the issue's report had
  χ²/dof = 105), not noise.

Run ``PYTHONPATH=src python3 benchmarks/fit_recovery.py [--seeds 20] [--workers 2]``;
``tests/test_fit_recovery.py`` runs it with 20 seeds and asserts what it asserts.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

LEVEL = 0.95
ALPHA = 0.01
"""Probability that a correct method fails the coverage tally (and, separately, the χ² tally)."""
FAR = 2.5
"""A miss more than this many half-widths beyond the estimate fails the check."""
FAR_CHI2_QUANTILE = 1.0 - 1e-6
"""χ²/dof beyond this quantile is a missed optimum."""
NOISE = 0.01
"""Noise sigma, as a fraction of each signal's spread."""
RANGES: dict[str, dict[str, Any]] = {
    "motor.armature_resistance_ohm": {"low": 0.5, "high": 20.0, "scale": "log"},
    "friction.coulomb_torque_nm": {"low": 1e-5, "high": 1e-2, "scale": "log"},
    "friction.breakaway_torque_nm": {"low": 1.0, "high": 3.0, "times": "friction.coulomb_torque_nm"},
    "friction.stribeck_velocity_rad_s": {"low": 0.01, "high": 30.0, "scale": "log"},
    "backlash.half_width_rad": {"low": 1e-4, "high": 1e-2, "scale": "log"},
}
BASE = {
    "experiment.open_loop_duration_s": 0.04,
    "experiment.servo_duration_s": 0.06,
    "solver.output_interval_s": 1e-4,
}
SIGNALS = {
    "open-loop": ["current_a", "motor_speed_rad_s"],
    "servo": ["electrode_position_m"],
}


def secret(seed: int) -> dict[str, float]:
    """The plant of ``seed``: each parameter uniform in the unit cube of its range (the
    breakaway as its factor of Coulomb)."""
    u = np.random.default_rng([17, seed]).uniform(size=len(RANGES))
    values = {}
    for ui, (path, r) in zip(u, RANGES.items(), strict=True):
        low, high = (math.log10(r["low"]), math.log10(r["high"])) if r.get("scale") == "log" else (r["low"], r["high"])
        x = low + ui * (high - low)
        values[path] = 10.0**x if r.get("scale") == "log" else x
    return values


def write_data(seed: int, folder: Path) -> dict[str, Any]:
    """Noisy traces of the secret plant as CSV files in ``folder``; returns the fit spec."""
    from edmsim import lee2016, simulate

    truth = secret(seed)
    values = dict(truth)
    values["friction.breakaway_torque_nm"] *= truth["friction.coulomb_torque_nm"]
    plant = lee2016().with_values(BASE).with_values(values)
    rng = np.random.default_rng([17, seed, 1])
    data = []
    for experiment, signals in SIGNALS.items():
        run = simulate(plant, experiment, "nonlinear")
        clean = {s: run[s] for s in signals}
        table = pd.DataFrame({"time_s": run.time_s})
        sigma = {s: NOISE * float(np.std(clean[s])) for s in signals}
        for s in signals:
            table[s] = clean[s] + rng.normal(0.0, sigma[s], clean[s].size)
        table.to_csv(folder / f"{experiment}.csv", index=False)
        data.append({"file": f"{experiment}.csv", "experiment": experiment, "signals": signals, "sigma": sigma})
    return {"fit": {"preset": "lee2016", "seed": seed}, "base": BASE, "parameters": RANGES, "data": data}


def run_seed(seed: int) -> dict[str, Any]:
    """Fit seed ``seed``'s data from the preset; the truth, the estimates and intervals, χ²/dof."""
    from edmsim.studies.fit import fit_traces, parse_fit_spec

    with tempfile.TemporaryDirectory() as tmp:
        doc = write_data(seed, Path(tmp))
        start = time.perf_counter()
        fit = fit_traces(parse_fit_spec(doc, root=tmp), workers=1)
        seconds = time.perf_counter() - start
    g = fit.goodness
    assert g.expected is not None  # every sigma is given
    from scipy.stats import chi2

    return {
        "seed": seed,
        "truth": secret(seed),
        "values": fit.values,
        "intervals": fit.intervals,
        "identifiable": fit.identifiable,
        "reduced_chi2": g.reduced_chi2,
        "expected": g.expected,
        "far_chi2": float(chi2.ppf(FAR_CHI2_QUANTILE, g.dof) / g.dof),
        "starts": f"{fit.starts_agreeing}/{len(fit.starts)}",
        "evaluations": fit.evaluations,
        "seconds": seconds,
    }


@dataclass
class Tally:
    """Per parameter: identifiable intervals, misses and the allowed misses; the χ² tally;
    each miss and every failure, one sentence each."""

    intervals: dict[str, int]
    misses: dict[str, int]
    allowed: dict[str, int]
    chi2_outside: int
    chi2_allowed: int
    missed: list[str]
    failures: list[str]


def allowed_misses(trials: int, share: float) -> int:
    """The smallest ``k`` with ``P(Binomial(trials, 1 - LEVEL) > k) <= share``."""
    from scipy.stats import binom

    return int(binom.isf(share, trials, 1.0 - LEVEL)) if trials else 0


def tally(results: list[dict[str, Any]]) -> Tally:
    """The checks of the module docstring over ``results``."""
    intervals = dict.fromkeys(RANGES, 0)
    misses = dict.fromkeys(RANGES, 0)
    failures, missed = [], []
    for r in results:
        for path in RANGES:
            if not r["identifiable"][path]:
                continue
            intervals[path] += 1
            low, high = r["intervals"][path]
            truth, value = r["truth"][path], r["values"][path]
            if low <= truth <= high:
                continue
            misses[path] += 1
            end, half = (low, value - low) if truth < low else (high, high - value)
            missed.append(f"seed {r['seed']}: {path} misses the truth by {abs(truth - end) / half:.2g} half-widths.")
            if abs(truth - value) > FAR * half:
                failures.append(
                    f"seed {r['seed']}: {path} = {value:.5g} in [{low:.5g}, {high:.5g}] misses the truth "
                    f"{truth:.5g} by {abs(truth - end) / half:.2g} half-widths beyond its end."
                )
        if r["reduced_chi2"] > r["far_chi2"]:
            failures.append(f"seed {r['seed']}: χ²/dof = {r['reduced_chi2']:.4g} beyond {r['far_chi2']:.4g}: "
                            "the optimum was missed.")
    allowed = {p: allowed_misses(n, ALPHA / len(RANGES)) for p, n in intervals.items()}
    for path in RANGES:
        if misses[path] > allowed[path]:
            failures.append(f"{path}: {misses[path]} of {intervals[path]} intervals miss the truth, more than the "
                            f"{allowed[path]} a {LEVEL:.0%} interval allows at {ALPHA:.0%}.")
    outside = sum(not (r["expected"][0] <= r["reduced_chi2"] <= r["expected"][1]) for r in results)
    chi2_allowed = allowed_misses(len(results), ALPHA)
    if outside > chi2_allowed:
        failures.append(f"χ²/dof lies outside its {LEVEL:.0%} range on {outside} of {len(results)} seeds, more than "
                        f"{chi2_allowed}.")
    return Tally(intervals, misses, allowed, outside, chi2_allowed, missed, failures)


def recover(seeds: int = 20, workers: int = 2) -> tuple[list[dict[str, Any]], Tally]:
    """Fit ``seeds`` seeds on ``workers`` processes; the results and their tally."""
    with ProcessPoolExecutor(workers) as pool:
        results = list(pool.map(run_seed, range(seeds)))
    return results, tally(results)


def main(argv: list[str] | None = None) -> int:
    """Print every seed's fit and the tally; exit status 1 if a check fails."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    results, t = recover(args.seeds, args.workers)
    for r in results:
        cells = []
        for path in RANGES:
            low, high = r["intervals"][path] or (math.nan, math.nan)
            mark = "id" if r["identifiable"][path] else "--"
            inside = "in" if low <= r["truth"][path] <= high else "OUT"
            cells.append(f"{path.split('.')[1][:10]} {mark} {inside}")
        print(f"seed {r['seed']:2d}: χ²/dof {r['reduced_chi2']:.4f} [{r['expected'][0]:.4f}, {r['expected'][1]:.4f}] "
              f"starts {r['starts']} evals {r['evaluations']} {r['seconds']:.0f} s | " + "; ".join(cells))
    for path in RANGES:
        print(f"{path}: {t.intervals[path]} identifiable intervals, {t.misses[path]} misses "
              f"(allowed {t.allowed[path]})")
    print(f"χ²/dof outside its range: {t.chi2_outside} of {len(results)} (allowed {t.chi2_allowed})")
    for m in t.missed:
        print("miss:", m)
    print(f"wall time {time.perf_counter() - start:.0f} s")
    for f in t.failures:
        print("FAIL:", f)
    return 1 if t.failures else 0


if __name__ == "__main__":
    sys.exit(main())
