"""The machining benchmark (``edmsim.studies.benchmark``): its measures agree with the
pulse analysis and with each other (MRR = depth rate x electrode area); its confidence
ellipse covers the true mean as often as it says; a controller equal to the PID is never
declared different, and over many null benchmarks the Holm-corrected family errs at most
at its level; the verdict names only Holm-significant differences; the process pool gives
the runs of one process; and a tiny benchmark records its seeds and plants, keeps every
mean inside its interval and never tunes the PID below its preset."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from matplotlib.path import Path as Polygon

from edmsim import SystemParams, simulate
from edmsim.cli import main
from edmsim.errors import ParameterError
from edmsim.studies.benchmark import (
    BASELINE,
    MACHINING_SCATTER,
    MEASURES,
    REFERENCE,
    Benchmark,
    _statistics,
    benchmark,
    confidence_ellipse,
    machining_measures,
    run_benchmark,
    runner,
    verdict,
)
from edmsim.studies.pulse_analysis import run_metrics

_PULSE = {"process.model": "pulse", "solver.output_interval_s": 1e-4, "experiment.edm_duration_s": 0.3,
          "pulse.seed": 4}


@pytest.fixture(scope="module")
def pulse_run(preset: SystemParams) -> object:
    return simulate(preset.with_values(_PULSE), "edm")


def test_mrr_is_the_depth_rate_times_the_electrode_area(pulse_run: object, preset: SystemParams) -> None:
    """With no electrode wear every removed cubic millimetre lowers the surface under the
    electrode's area: MRR (mm³/min) = depth rate (mm/min) x area (mm²)."""
    m = machining_measures(pulse_run, 0.1)  # type: ignore[arg-type]
    area_mm2 = preset.process.electrode_area_m2 * 1e6
    assert m["mrr_mm3_per_min"] > 1.0  # it machines
    assert m["mrr_mm3_per_min"] == pytest.approx(m["depth_rate_mm_per_min"] * area_mm2, rel=1e-9)


def test_measured_from_the_start_the_measures_are_the_pulse_analysis_run_metrics(pulse_run: object) -> None:
    m = machining_measures(pulse_run, 0.0)  # type: ignore[arg-type]
    whole = run_metrics(pulse_run)  # type: ignore[arg-type]
    duration_s = 0.3
    assert m["mrr_mm3_per_min"] == pytest.approx(whole["mrr_mm3_per_min"], rel=1e-12)
    assert m["short_ratio"] == pytest.approx(whole["short_ratio"], rel=1e-12)
    assert m["arc_ratio"] == pytest.approx(whole["arc_ratio"], rel=1e-12)
    assert m["electrode_travel_mm_per_min"] == pytest.approx(whole["electrode_travel_m"] / duration_s * 6e4, rel=1e-9)
    assert m["reversals_per_s"] == pytest.approx(whole["direction_reversals"] / duration_s, rel=1e-12)


def test_the_gap_after_the_approach_sits_near_the_reference_and_varies_less_than_with_it(pulse_run: object) -> None:
    """From the 280 µm start the approach dominates the gap's spread; after it, machining
    holds the gap within micrometres of the 21 µm reference."""
    after, whole = machining_measures(pulse_run, 0.1), machining_measures(pulse_run, 0.0)  # type: ignore[arg-type]
    assert 10e-6 < after["gap_mean_m"] < 40e-6
    assert after["gap_std_m"] < 0.1 * whole["gap_std_m"]


def test_a_start_past_the_end_is_one_sentence(pulse_run: object) -> None:
    with pytest.raises(ParameterError, match=r"start_s = 0\.5 is not allowed: the run ends at 0\.3 s"):
        machining_measures(pulse_run, 0.5)  # type: ignore[arg-type]


def test_the_confidence_ellipse_covers_the_true_mean_in_95_percent_of_samples() -> None:
    """Hotelling's T² region is exact for normal samples: of 600 samples of 8 correlated
    points, 95 % +- 2.7 binomial standard deviations hold the true mean (a chi-square
    region, which ignores that the covariance is estimated, would cover about 84 %)."""
    rng = np.random.default_rng(7)
    truth = np.array([9.3, 1.1])
    covariance = np.array([[0.04, -0.006], [-0.006, 0.0025]])
    covered = 0
    for _ in range(600):
        sample = rng.multivariate_normal(truth, covariance, size=8)
        mean, boundary = confidence_ellipse(sample[:, 0], sample[:, 1], points=400)
        assert np.allclose(mean, sample.mean(axis=0))
        covered += Polygon(boundary).contains_point(truth)
    assert 0.95 - 2.7 * 0.0089 <= covered / 600 <= 0.95 + 2.7 * 0.0089


def _runs(values: dict[str, dict[str, np.ndarray]]) -> dict[str, pd.DataFrame]:
    return {label: pd.DataFrame({m.key: columns.get(m.key, columns["base"]) for m in MEASURES})
            for label, columns in values.items()}


def _bench(runs: dict[str, pd.DataFrame], alpha: float = 0.05) -> Benchmark:
    units = np.arange(len(next(iter(runs.values()))))
    intervals, differences = _statistics(runs, units, alpha)
    settings = {"alpha": alpha, "seeds": list(range(len(units))), "plant_seed": 0, "duration_s": 2.0}
    return Benchmark(settings, [], 0.01, 9.0, dict.fromkeys(runs), runs, units, intervals, differences)


def test_a_controller_equal_to_the_pid_is_never_declared_different_and_a_clear_gain_is() -> None:
    rng = np.random.default_rng(3)
    pid = rng.normal(9.0, 0.3, 30)
    runs = _runs({REFERENCE: {"base": pid}, "twin": {"base": pid.copy()},
                  "faster": {"base": pid, "mrr_mm3_per_min": pid + 0.5 + rng.normal(0.0, 0.05, 30)}})
    bench = _bench(runs)
    twin = bench.differences["twin"]
    assert all(d.p_value == 1.0 and not d.significant and d.mean == 0.0 for d in twin.values())
    faster = bench.differences["faster"]
    assert faster["mrr_mm3_per_min"].significant
    assert faster["mrr_mm3_per_min"].ci_low < 0.5 < faster["mrr_mm3_per_min"].ci_high
    assert faster["mrr_mm3_per_min"].p_holm == pytest.approx(2 * 8 * 2.0**-29)  # exact: all 30 pairs one way
    assert not any(d.significant for k, d in faster.items() if k != "mrr_mm3_per_min")
    for label, intervals in bench.intervals.items():
        for low_mean_high in intervals.values():
            assert low_mean_high[1] <= low_mean_high[0] <= low_mean_high[2], label


def test_over_100_null_benchmarks_the_holm_family_errs_at_most_at_its_level() -> None:
    """Four controllers that are the PID plus independent symmetric heavy-tailed noise in
    each of the eight measures: 32 tests a benchmark. Uncorrected, 81 % of such benchmarks
    would name a difference; with Holm at most 5 % may (plus 2.5 binomial standard
    deviations of 100 repeats)."""
    rng = np.random.default_rng(11)
    wrong = 0
    for _ in range(100):
        pid = rng.normal(9.0, 0.3, 30)
        runs = _runs({REFERENCE: {"base": pid},
                      **{f"c{k}": {m.key: pid + rng.standard_t(3, 30) * 0.1 for m in MEASURES} | {"base": pid}
                         for k in range(4)}})
        bench = _bench(runs)
        wrong += any(d.significant for tests in bench.differences.values() for d in tests.values())
    assert wrong / 100 <= 0.05 + 2.5 * np.sqrt(0.05 * 0.95 / 100)


def test_the_verdict_names_only_holm_significant_differences() -> None:
    """A shift whose raw p passes 5 % but whose Holm p does not is not named; a clear one is."""
    rng = np.random.default_rng(5)
    pid = rng.normal(9.0, 0.3, 30)
    noise = rng.normal(0.0, 0.1, 30)
    runs = _runs({REFERENCE: {"base": pid},
                  "weak": {"base": pid, "arc_ratio": pid + noise - noise.mean() + 0.045},
                  "strong": {"base": pid, "mrr_mm3_per_min": pid + 1.0 + noise}})
    bench = _bench(runs)
    weak = bench.differences["weak"]["arc_ratio"]
    assert weak.p_value < 0.05 < weak.p_holm  # raw-significant only
    text = "\n".join(verdict(bench))
    assert "**weak**: no significant difference" in text
    assert re.search(r"\*\*strong\*\* differs significantly in 1 of 8 measures: MRR \+0\.9\d\d \[", text)
    assert "(better)" in text and "arc" not in text


def test_the_process_pool_gives_the_runs_of_one_process(preset: SystemParams) -> None:
    variants = [preset.with_values({**_PULSE, "experiment.edm_duration_s": 0.12, "pulse.seed": s}) for s in (1, 2)]
    with runner(1, progress=False) as here, runner(2, progress=False) as pool:
        assert pool(variants, 0.06, "pool") == here(variants, 0.06, "here")


def test_a_dask_cluster_gives_the_runs_of_one_process(preset: SystemParams) -> None:
    from distributed import LocalCluster

    variants = [preset.with_values({**_PULSE, "experiment.edm_duration_s": 0.12, "pulse.seed": s}) for s in (1, 2)]
    with (LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster,
          runner(scheduler=cluster.scheduler_address, progress=False) as dask, runner(1, progress=False) as here):
        assert dask(variants, 0.06, "dask") == here(variants, 0.06, "here")


def test_too_few_seeds_is_one_sentence(preset: SystemParams) -> None:
    with runner(1, progress=False) as run, pytest.raises(ParameterError, match="seeds = 2 is not allowed"):
        benchmark(preset, run, seeds=2)
    result = CliRunner().invoke(main, ["benchmark", "--seeds", "2"])
    assert result.exit_code == 2 and "--seeds" in result.output and "Traceback" not in result.output


def test_a_tiny_benchmark_records_its_seeds_and_plants_and_every_mean_lies_in_its_interval(
    preset: SystemParams, tmp_path: Path
) -> None:
    """Five controller kinds tuned (1 generation) and four units of 0.15 s each: the seeds,
    the tuning seeds (none of them a unit's) and every unit's plant (inside the scatter) are
    in benchmark.json and the runs' CSV; every mean lies in its interval; the tuned PID's
    tuning MRR is at least the preset's (its start is in the first generation)."""
    bench = run_benchmark(preset, tmp_path, "lee2016", workers=1, progress=False, seeds=4, seed=10,
                          duration_s=0.15, lead_in_s=0.08, tuning_seeds=1, tuning_duration_s=0.05, generations=1,
                          population=2)
    doc = json.loads((tmp_path / "benchmark.json").read_text(encoding="utf-8"))
    assert doc["settings"]["seeds"] == [10, 11, 12, 13]
    assert doc["settings"]["tuning_seeds"] == [14]
    assert [u["seed"] for u in doc["units"]] == [10, 11, 12, 13]
    nominal = {s.path: float(getattr(getattr(preset, s.path.split(".")[0]), s.path.split(".")[1]))
               for s in MACHINING_SCATTER}
    for unit in doc["units"]:
        for s in MACHINING_SCATTER:
            if s.path != "friction.breakaway_torque_nm":  # raised to the Coulomb torque where it fell below
                assert s.low <= unit[s.path] / nominal[s.path] <= s.high
    assert list(doc["controllers"]) == [BASELINE, REFERENCE, "compensated PID", "fuzzy", "sliding-mode",
                                        "self-tuning regulator"]
    for label, entry in doc["controllers"].items():
        assert [r["seed"] for r in entry["runs"]] == [10, 11, 12, 13], label
        for measure, ci in entry["confidence_95"].items():
            assert ci["ci_low"] <= ci["mean"] <= ci["ci_high"], (label, measure)
    pid = bench.tuned[REFERENCE]
    assert pid is not None and pid.cost <= -1.0 and pid.feasible
    assert pid.evaluations == 1 + 2 * 3 * 2  # the start, then an initial population and one generation
    runs = pd.read_csv(tmp_path / "benchmark_runs.csv")
    assert sorted(set(runs["seed"])) == [10, 11, 12, 13] and len(runs) == 6 * 4
    text = (tmp_path / "benchmark.md").read_text(encoding="utf-8")
    assert "## Verdict" in text and "its own pulse seed (10-13)" in text and "drawn from seed 10" in text
    assert (tmp_path / "benchmark.png").stat().st_size > 10_000
    assert (tmp_path / "tuned" / "self_tuning.toml").is_file()


def test_the_command_writes_every_output_with_its_options_in_benchmark_json(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    result = CliRunner().invoke(main, ["benchmark", "--out", str(out), "--seeds", "3", "--duration", "0.1",
                                       "--generations", "1", "--population", "2", "--tuning-seeds", "1",
                                       "--tuning-duration", "0.05", "--seed", "7", "--workers", "1"])
    assert result.exit_code == 0, result.output
    settings = json.loads((out / "benchmark.json").read_text(encoding="utf-8"))["settings"]
    assert (settings["seeds"], settings["tuning_seeds"], settings["duration_s"], settings["tuning_duration_s"]) == (
        [7, 8, 9], [10], 0.1, 0.05)
    for name in ("benchmark.md", "benchmark.png", "benchmark_runs.csv", "params.toml", "provenance.json"):
        assert (out / name).is_file(), name
