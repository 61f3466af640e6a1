"""The controller comparison (``edmsim.studies.compare``): effort and chattering measure
what they say on a known waveform; a contender is judged on its runs on the nonlinear
plant only, so one that short-circuits there never wins whatever its tuning said; with no
admissible contender the verdict names no winner; the paired test gives the exact
signed-rank p-value, finds no difference between identical controllers and finds a clear
one; the perturbed plants are seeded and in range; and a small comparison tunes every
contender from every seed and reports the spread."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from edmsim import SystemParams
from edmsim.simulation.batch import simulate_batch
from edmsim.studies.compare import (
    CONTENDERS,
    Entry,
    Ranking,
    Tuned,
    control_costs,
    evaluate,
    paired_tests,
    rank,
    reference_metrics,
    run_compare,
)
from edmsim.studies.compare.report import _significance, _verdict
from edmsim.studies.plants import PLANT_SCATTER, perturbed_plants
from edmsim.studies.tune import violations


class _Trace:
    def __init__(self, t: np.ndarray, u: np.ndarray) -> None:
        self.time_s, self._u = t, u

    def __getitem__(self, name: str) -> np.ndarray:
        assert name == "voltage_cmd_v"
        return self._u


def test_a_500_hz_relay_of_24_v_has_24_v_rms_and_48_kv_per_s_of_chattering() -> None:
    t = np.linspace(0.0, 1.0, 200_001)
    u = 24.0 * np.sign(np.sin(2 * np.pi * 500.0 * t + 0.1))
    costs = control_costs(_Trace(t, u))  # type: ignore[arg-type]
    assert costs["voltage_effort_v_rms"] == pytest.approx(24.0, rel=1e-3)
    assert costs["chattering_v_per_s"] == pytest.approx(1000 * 48.0, rel=2e-3)  # 1000 flips of 48 V a second
    flat = control_costs(_Trace(t, np.full_like(t, 3.0)))  # type: ignore[arg-type]
    assert flat == {"voltage_effort_v_rms": pytest.approx(3.0), "chattering_v_per_s": 0.0}


# --- admissibility, on real runs of the EDM loop (0.3 s, so that the test stays cheap) ------------------
_EDM = {"experiment.edm_duration_s": 0.3, "solver.output_interval_s": 1e-4}
_FAST_GAINS = {"controller.kp_v_per_m": 3.5e5, "controller.ki_v_per_m_s": 2e4, "controller.kd_v_s_per_m": 350.0}
"""A PID that meets every constraint on the linear model but hits the workpiece on the nonlinear one."""


def _tuned(params: SystemParams, seed: int = 0) -> Tuned:
    """A set as tuning would hand it over, feasible by tuning's verdict."""
    return Tuned(seed, params, {}, 0.5, 1, True, 0)


def _entries(preset: SystemParams, sets: dict[int, SystemParams]) -> tuple[list[Entry], dict[str, float]]:
    base = preset.with_values(_EDM)
    reference = reference_metrics(base, "edm")
    plants = perturbed_plants(base, 2, seed=0)
    return [evaluate(CONTENDERS[k], [_tuned(p)], "edm", plants, reference, 0.3) for k, p in sets.items()], reference


def test_a_contender_that_short_circuits_on_the_nonlinear_plant_never_wins(preset: SystemParams) -> None:
    """The fast PID's tuning was feasible (on the linear model), and its ITAE and settling
    time on the nonlinear plant beat the preset PID's; but it touches the workpiece there,
    so the preset PID wins and the verdict says why the fast one is out."""
    fast = preset.with_values({**_EDM, **_FAST_GAINS})
    linear = simulate_batch([fast], "edm", "linear").iloc[0]
    assert not violations(linear, max_tail_swing_m=1e-6, voltage_limit_v=24.0)  # tuning's verdict on the linear model
    entries, reference = _entries(preset, {0: fast, 1: preset.with_values(_EDM)})
    fast_run, slow_run = (e.nominal.iloc[0] for e in entries)
    assert fast_run["short_circuit_time_s"] > 0.0 and not fast_run["feasible"]
    raw = {e.label: e.nominal.iloc[0]["itae_m_s2"] / reference["itae_m_s2"]
           + 0.5 * e.nominal.iloc[0]["settling_time_s"] / reference["settling_time_s"] for e in entries}
    assert raw["linear-tuned PID"] < raw["PID re-tuned"], "precondition: without admissibility the fast PID would win"
    assert slow_run["feasible"]
    ranking = rank("edm", 0.3, perturbed_plants(preset.with_values(_EDM), 2, seed=0), reference, entries)
    assert ranking.winner is not None and ranking.winner.label == "PID re-tuned"
    text = " ".join(_verdict(ranking))
    assert "**PID re-tuned** is the only admissible controller" in text
    assert "linear-tuned PID (seed 0: a " in text and "ms short circuit" in text


def test_with_no_admissible_contender_the_verdict_names_no_winner(preset: SystemParams) -> None:
    fast = preset.with_values({**_EDM, **_FAST_GAINS})
    entries, reference = _entries(preset, {0: fast, 1: fast})
    ranking = rank("edm", 0.3, perturbed_plants(preset.with_values(_EDM), 2, seed=0), reference, entries)
    assert ranking.winner is None and ranking.tests == {}
    lines = _verdict(ranking)
    assert lines[0].startswith("**No controller is admissible** on the nonlinear EDM loop")
    assert "names no winner" in lines[0]
    assert all("short circuit" in line for line in lines[1:]) and len(lines) == 3
    assert not any("lowest robust score" in line for line in lines)


# --- the test of significance -------------------------------------------------------------------------
def test_identical_controllers_differ_not_and_a_clear_difference_gets_the_exact_signed_rank_p() -> None:
    """16 plants: a copy of the best has every difference zero (p = 1); a contender dearer
    on every plant has the smallest two-sided exact p, 2 / 2^16, and Holm over the two
    comparisons doubles it."""
    rng = np.random.default_rng(4)
    best = rng.uniform(1.0, 3.0, 16)
    tests = paired_tests({"best": best, "copy": best.copy(), "worse": best + rng.uniform(0.05, 0.5, 16)}, "best")
    assert tests["copy"].p_value == 1.0 and not tests["copy"].significant
    assert tests["worse"].p_value == pytest.approx(2.0 / 2**16, rel=1e-9)
    assert tests["worse"].p_holm == pytest.approx(2 * 2.0 / 2**16, rel=1e-9)
    assert tests["worse"].significant and (tests["worse"].lower, tests["worse"].higher) == (16, 0)
    ranking = Ranking("servo", 2.0, [{}] * 16, {}, [], SimpleNamespace(label="best"), tests)  # type: ignore[arg-type]
    text = " ".join(_significance(ranking))
    assert "best costs significantly less than worse (on 16 of 16 plants, p = 6.1e-05)" in text
    assert "no significant difference from copy (p = 1)" in text


# --- the perturbed plants -----------------------------------------------------------------------------
def test_the_perturbed_plants_are_seeded_in_range_and_keep_breakaway_above_coulomb(preset: SystemParams) -> None:
    plants = perturbed_plants(preset, 64, seed=5)
    assert plants == perturbed_plants(preset, 64, seed=5) and plants != perturbed_plants(preset, 64, seed=6)
    for s in PLANT_SCATTER:
        base = float(getattr(getattr(preset, s.path.split(".")[0]), s.path.split(".")[1]))
        factors = np.array([p[s.path] for p in plants]) / base
        if s.path != "friction.breakaway_torque_nm":  # raised to the Coulomb torque where it was drawn below it
            assert factors.min() >= s.low and factors.max() <= s.high
            assert factors.max() - factors.min() > 0.5 * (s.high - s.low)  # spread over the range, not one value
    assert all(p["friction.breakaway_torque_nm"] >= p["friction.coulomb_torque_nm"] for p in plants)
    for p in plants[:3]:
        preset.with_values(p)  # every plant is a valid parameter set


# --- a whole small comparison -------------------------------------------------------------------------
def test_a_small_comparison_tunes_every_contender_from_every_seed_and_reports_the_spread(
    preset: SystemParams, tmp_path: Path
) -> None:
    base = preset.with_values({"experiment.servo_duration_s": 0.2})
    results = run_compare(base, tmp_path, "test", generations=1, population=2, seeds=3, plants=3, seed=1,
                          experiments=("servo",), horizons_s={"servo": 0.4}, progress=False)
    ranking = results["servo"]
    assert [e.label for e in ranking.entries] == [c.label for c in CONTENDERS]
    assert ranking.horizon_s == 0.4 and len(ranking.plants) == 3
    e0 = base.experiment.initial_electrode_position_m - base.experiment.servo_target_position_m
    for e in ranking.entries:
        assert [t.seed for t in e.tuned] == [1, 2, 3]
        assert all(t.evaluations == 1 + 2 * 2 * len(e.contender.bounds) for t in e.tuned)  # start, 2 generations
        assert len(e.runs) == 3 * 4 and e.result.model == "nonlinear" and e.result.time_s[-1] == pytest.approx(0.4)
        if e.contender.tuned_on == "linear":  # held to the amplifier's limit there: its initial command fits 24 V
            assert all(t.values["controller.kp_v_per_m"] * e0 <= 24.0 * (1 + 1e-9) for t in e.tuned)
    assert any(len({tuple(t.values.values()) for t in e.tuned}) == 3 for e in ranking.entries)  # independent seeds
    doc = json.loads((tmp_path / "compare.json").read_text(encoding="utf-8"))
    assert doc["settings"]["seeds"] == [1, 2, 3]
    for label, c in doc["servo"]["contenders"].items():
        nominal = [next(r["cost"] for r in s["runs"] if r["plant"] == 0) for s in c["seeds"]]
        assert len(nominal) == 3 and all(len(s["runs"]) == 4 for s in c["seeds"])
        assert c["nominal_cost"] == {"min": min(nominal), "median": float(np.median(nominal)), "max": max(nominal)}
        assert c["robust_score"] == pytest.approx(np.mean(c["plant_costs"]))
        if doc["servo"]["winner"] not in (None, label):
            assert c["test_against_winner"]["p_holm"] >= c["test_against_winner"]["p_value"]
    winner = doc["servo"]["winner"]
    if winner is not None:  # admissible on the runs it is judged on: every seed's nominal run
        for s in doc["servo"]["contenders"][winner]["seeds"]:
            run = next(r for r in s["runs"] if r["plant"] == 0)
            assert run["feasible"] and run["short_circuit_time_s"] == 0.0 and not run["limit_cycle"]
            assert run["tail_peak_to_peak_m"] <= 1e-6
    report = (tmp_path / "compare.md").read_text(encoding="utf-8")
    assert "min / median / max" in report and "Wilcoxon" in report
    assert report.count("\n| ") == (1 + 5) + (1 + 15) + (1 + 5)  # heads and rows: ranking, every seed, the runs
    assert (tmp_path / "compare_servo.png").stat().st_size > 0
    assert len(list((tmp_path / "tuned").glob("servo_*.toml"))) == 5
