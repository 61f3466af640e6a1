"""Write the measured numbers of the docs from the commands that measure them.

Every number that ``docs/guide/tuning.md`` (tune, compare), ``docs/guide/calibration.md``
and ``docs/findings_calibration.md`` quote sits in a marked block::

    <!-- numbers:NAME -->
    *Written by `python scripts/write_numbers.py` from `edmsim ...`.*
    ...
    <!-- /numbers:NAME -->

This script runs those commands (through ``edmsim.cli.main``, into a work folder), computes
every number of each block from the files the commands wrote (``tune.json``,
``compare.json``, ``fit.json``, ``history.parquet``, ``metrics.json`` and the traces) or from
the ``lee2016`` preset (the analytic constants), and rewrites the blocks. Prose outside the
blocks carries no measured number, so rerunning the script regenerates them all::

    PYTHONPATH=src python scripts/write_numbers.py                     # every block (tens of minutes)
    PYTHONPATH=src python scripts/write_numbers.py --work numbers1     # keep the outputs there
    PYTHONPATH=src python scripts/write_numbers.py --reuse numbers1    # render again, run nothing
    PYTHONPATH=src python scripts/write_numbers.py --only tune-example # one block and its commands

A failed command leaves every document as it was: the script names the command in one
sentence and exits with status 1. Each document is written atomically.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import shutil
import sys
import tempfile
import time
import tomllib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = (ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")))
MARKER = ".write_numbers.json"
"""The file in each output folder this script wrote (its command, wall time and load), so
that a rerun replaces only folders of its own."""
BLOCK = re.compile(r"^<!-- numbers:([a-z0-9-]+) -->\n(.*?)^<!-- /numbers:\1 -->$", re.MULTILINE | re.DOTALL)
WIDTH = 92
"""The documents' line width."""
OPENING = re.compile(r"^<!-- (/?)numbers:([a-z0-9-]+) -->$", re.MULTILINE)

FINDINGS_SPEC = "examples/fit_lee2016_findings.toml"
FINDINGS_WIDE_SPEC = "examples/fit_lee2016_findings_wide.toml"
OPEN_LOOP_FINDING, EDM_FINDING = "F2", "F6"
"""The two findings the calibration page explains (the spec's group names)."""


class NumbersError(Exception):
    """A command failed, or an output lacks what a block needs: one sentence."""


# --- commands -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Run:
    """A command (or a set of them) whose outputs go to ``WORK/name``: ``shown`` is how the
    docs quote it (``note`` says on what, for a command run on several inputs),
    ``commands(work)`` the argument lists of ``edmsim`` (it may first write input files from
    the outputs of the runs in ``needs``)."""

    name: str
    shown: str
    commands: Callable[[Path], list[list[str]]]
    needs: tuple[str, ...] = ()
    note: str = ""


def _cli(name: str, *args: str) -> Run:
    """``edmsim ARGS --out WORK/name``; paths in ``args`` are relative to the repository."""
    shown = " ".join(("edmsim", *args, "--out", name))

    def commands(work: Path) -> list[list[str]]:
        return [[str(ROOT / a) if a.startswith("examples/") else a for a in args] + ["--out", str(work / name)]]

    return Run(name, shown, commands)


def run_command(args: Sequence[str], log: Path) -> None:
    """``edmsim ARGS`` in this process, its output into ``log``; a failure raises
    :class:`NumbersError` with the command's own one-sentence message."""
    import click

    from edmsim.cli import main

    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("a", encoding="utf-8") as stream, contextlib.redirect_stdout(stream), \
            contextlib.redirect_stderr(stream):
        try:
            main.main(args=list(args), prog_name="edmsim", standalone_mode=False)
            failure = None
        except click.ClickException as err:
            failure = err.format_message()
        except click.exceptions.Exit as err:
            failure = None if err.exit_code == 0 else f"exit status {err.exit_code}"
        except Exception as err:  # a fault the command does not turn into its own sentence
            failure = f"{type(err).__name__}: {err}"
    if failure is not None:
        raise NumbersError(f"`edmsim {' '.join(args)}` failed: {failure.rstrip('.')} (log: {log}).")


def timed(work: Path, name: str, action: Callable[[], object], shown: str) -> None:
    """Run ``action`` into ``WORK/name`` (replacing a folder this script wrote before) and
    record its wall time and the load average before and after in the folder's marker."""
    out = work / name
    if out.exists():
        if not (out / MARKER).is_file():
            raise NumbersError(f"{out} exists and was not written by this script: choose another --work folder.")
        shutil.rmtree(out)
    out.mkdir(parents=True)
    load = os.getloadavg()[0]
    record: dict[str, Any] = {"command": shown, "wall_s": None, "load": [load, None]}
    _write_text(out / MARKER, json.dumps(record, indent=2) + "\n")  # the folder is ours, even if the run fails
    start = time.perf_counter()
    action()
    record |= {"wall_s": time.perf_counter() - start, "load": [load, os.getloadavg()[0]]}
    _write_text(out / MARKER, json.dumps(record, indent=2) + "\n")


def execute(run: Run, work: Path) -> None:
    """Run every command of ``run`` (its outputs and log in ``WORK/run.name``)."""
    def action() -> None:
        for args in run.commands(work):
            run_command(args, work / run.name / "commands.log")

    timed(work, run.name, action, run.shown)


def timing(work: Path, name: str) -> dict[str, Any]:
    """The recorded wall time and load of run ``name``."""
    path = work / name / MARKER
    if not path.is_file():
        raise NumbersError(f"{work / name} has no outputs of this script: run it without --reuse first.")
    record: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    if record["wall_s"] is None:
        raise NumbersError(f"the run into {work / name} did not finish: run it again without --reuse.")
    return record


def _write_text(path: Path, text: str) -> None:
    from edmsim.io.files import write_atomic

    write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


# --- formatting ---------------------------------------------------------------------------------------
def num(value: float, spec: str = ".3g") -> str:
    """``value`` as the docs print numbers: a typographic minus, exponents without padding (1.7e-7)."""
    if math.isnan(value):
        return "—"
    if math.isinf(value):
        return "∞" if value > 0 else "−∞"
    text = format(value, spec)
    mantissa, _, exponent = text.partition("e")
    if exponent:
        mantissa += f"e{int(exponent)}"
    return "−" + mantissa[1:] if mantissa.startswith("-") else mantissa


def duration(seconds: float) -> str:
    """A wall time: 38 s, 2 min 57 s."""
    whole = round(seconds)
    return f"{whole} s" if whole < 60 else f"{whole // 60} min {whole % 60:02d} s"


def load(record: dict[str, Any]) -> str:
    """The load average before and after a run."""
    before, after = record["load"]
    return f"load average {before:.1f} before, {after:.1f} after"


def wall(record: dict[str, Any]) -> str:
    """A run's wall time with the load average before and after it."""
    return f"{duration(record['wall_s'])} ({load(record)})"


def table(head: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A markdown table."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def listing(items: Sequence[str]) -> str:
    """a; a and b; a, b and c."""
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _read_json(path: Path) -> Any:
    if not path.is_file():
        raise NumbersError(f"{path} is missing: its command did not write it.")
    return json.loads(path.read_text(encoding="utf-8"))


# --- edmsim tune --------------------------------------------------------------------------------------
def render_tune_example(work: Path) -> str:
    """The tune example (docs/guide/tuning.md): candidates, cost, steady-state error, ITAE, settling."""
    doc = _read_json(work / "tune1" / "tune.json")
    before, after = doc["metrics_before"], doc["metrics_after"]
    plants = f" on {doc['robust_samples']} plants" if doc["robust_samples"] > 1 else ""
    outcome = "" if doc["feasible"] else " (no candidate met the constraints: the start is kept)"
    return (
        f"Measured with the example, {doc['evaluations']} candidates{plants}, the whole command in "
        f"{wall(timing(work, 'tune1'))}: cost {num(doc['start_cost'], '.2g')} → {num(doc['best_cost'], '.2g')}"
        f"{outcome}; the EDM loop's steady-state error goes from "
        f"{num(before['steady_state_error_m'] * 1e6, '+.2g')} µm to "
        f"{num(after['steady_state_error_m'] * 1e6, '+.2g')} µm, ITAE from {num(before['itae_m_s2'], '.2g')} to "
        f"{num(after['itae_m_s2'], '.2g')} m s², settling {num(before['settling_time_s'] * 1e3, '.0f')} → "
        f"{num(after['settling_time_s'] * 1e3, '.0f')} ms."
    )


# --- edmsim compare -----------------------------------------------------------------------------------
_LOOPS = {"servo": "servo", "edm": "EDM loop"}


def _compare(work: Path, name: str) -> dict[str, Any]:
    doc: dict[str, Any] = _read_json(work / name / "compare.json")
    return doc


def _span(values: Sequence[float], spec: str) -> str:
    low, high = min(values), max(values)
    return num(low, spec) if num(low, spec) == num(high, spec) else f"{num(low, spec)}-{num(high, spec)}"


def _nominal_failures(entry: dict[str, Any], limit_m: float) -> str:
    """What the failing nominal runs break, seeds that break the same constraints together."""
    groups: dict[tuple[str, ...], list[dict[str, Any]]] = {}
    seeds: dict[tuple[str, ...], list[int]] = {}
    for s in entry["seeds"]:
        run = next(r for r in s["runs"] if r["plant"] == 0)
        if run["feasible"]:
            continue
        if run["status"] != "success":
            kinds: tuple[str, ...] = ("failed",)
        else:
            cycle = bool(run["limit_cycle"])
            kinds = tuple(k for k, broken in (("short", run["short_circuit_time_s"] > 0.0), ("cycle", cycle),
                                              ("swing", not cycle and run["tail_peak_to_peak_m"] > limit_m))
                          if broken) or ("command",)
        groups.setdefault(kinds, []).append(run)
        seeds.setdefault(kinds, []).append(s["seed"])
    parts = []
    for kinds, runs in groups.items():
        phrases = {
            "failed": "the run fails",
            "short": f"touches the workpiece ({_span([r['short_circuit_time_s'] * 1e3 for r in runs], '.3g')} ms)",
            "cycle": "ends in a limit cycle",
            "swing": f"ends with a {_span([r['tail_peak_to_peak_m'] * 1e6 for r in runs], '.3g')} µm swing "
                     f"(limit {num(limit_m * 1e6, 'g')} µm)",
            "command": "commands beyond the input range",
        }
        who = ("every seed" if len(runs) == len(entry["seeds"]) else
               f"seed{'s' if len(runs) > 1 else ''} {listing([str(k) for k in seeds[kinds]])}")
        parts.append(f"from {who} it {listing([phrases[k] for k in kinds])}")
    return "; ".join(parts)


def cost(value: float) -> str:
    """A cost or a robust score: three significant digits, whole numbers from 1000."""
    return num(value, ".3g" if abs(value) < 1000 else ".0f")


def _cost_spread(entry: dict[str, Any]) -> str:
    """min / median / max over the seeds of the nominal cost, an infeasible run as inf."""
    costs = [r["cost"] if r["feasible"] else math.inf for s in entry["seeds"] for r in s["runs"] if r["plant"] == 0]
    return " / ".join("inf." if math.isinf(v) else cost(v) for v in (min(costs), float(np.median(costs)), max(costs)))


def _ranked(loop: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """The contenders, admissible first, each part by robust score (compare.md's order)."""
    return sorted(loop["contenders"].items(), key=lambda kv: (not kv[1]["admissible"], kv[1]["robust_score"]))


def render_compare_loop(work: Path, experiment: str) -> str:
    """Verdict sentences and a compact ranking table of one loop of ``edmsim compare``."""
    doc = _compare(work, "compare1")
    loop, where = doc[experiment], _LOOPS[experiment]
    ranked = _ranked(loop)
    admissible = [(label, e) for label, e in ranked if e["admissible"]]
    plants = doc["settings"]["plants"]
    sentences = []
    if experiment == "servo":
        sentences.append(f"The defaults took {wall(timing(work, 'compare1'))} for both loops.")
    winner = loop["winner"]
    if winner is None:
        sentences.append(f"On the {where} no controller is admissible, so the comparison names no winner.")
    else:
        score = loop["contenders"][winner]["robust_score"]
        if len(admissible) == 1:
            sentences.append(f"On the {where} **{winner}** wins, the only admissible controller "
                             f"(robust score {cost(score)}).")
        else:
            runner_up, second = admissible[1]
            sentences.append(f"On the {where} **{winner}** wins: the lowest robust score of the {len(admissible)} "
                             f"admissible controllers, {cost(score)} (next {runner_up}, "
                             f"{cost(second['robust_score'])}).")
    failing = [(label, e) for label, e in ranked if not e["admissible"]]
    if failing:
        sentences.append("Not admissible (a nominal run breaks a constraint): "
                         + "; ".join(f"{label}, {_nominal_failures(e, doc['settings']['max_tail_swing_m'])}"
                                     for label, e in failing) + ".")
    tests = {label: e["test_against_winner"] for label, e in ranked if e["test_against_winner"] is not None}
    if tests:
        worse = [label for label, t in tests.items()
                 if t["significant"] and t["winner_lower_on"] > t["winner_higher_on"]]
        differ = [label for label, t in tests.items()
                  if t["significant"] and t["winner_lower_on"] <= t["winner_higher_on"]]
        same = [label for label, t in tests.items() if not t["significant"]]
        parts = []
        if worse:
            parts.append(f"{winner} costs significantly less than {listing(worse)}")
        if differ:
            parts.append(f"it differs significantly from {listing(differ)}, which is cheaper on more plants")
        if same:
            parts.append(f"its ranking against {listing(same)} is not established (no significant difference)")
        sentences.append(f"Over the {plants} perturbed plants (Wilcoxon signed-rank of the per-plant costs, "
                         f"Holm-corrected, {num(doc['settings']['alpha'] * 100, 'g')} % level) " + "; ".join(parts)
                         + ".")
    head = ["controller", "admissible", "robust score", "feasible perturbed runs",
            "nominal cost over seeds (min / median / max)", "steady error (µm)", "end swing (µm)",
            "short circuit (ms)", "p (Holm) against the winner"]
    rows = []
    for label, e in ranked:
        m, test = e["metrics"], e["test_against_winner"]
        p = "winner" if label == winner else ("" if test is None else num(test["p_holm"], ".2g"))
        rows.append([label, "yes" if e["admissible"] else "no", cost(e["robust_score"]),
                     f"{e['feasible_perturbed_runs']}/{e['perturbed_runs']}", _cost_spread(e),
                     num(m["steady_state_error_m"] * 1e6, "+.2f"), num(m["tail_peak_to_peak_m"] * 1e6, ".2f"),
                     num(m["short_circuit_time_s"] * 1e3, ".1f"), p])
    return " ".join(sentences) + "\n\n" + table(head, rows)


def render_compare_budget(work: Path) -> str:
    """The smaller budget's winners against the defaults'."""
    defaults, smaller = _compare(work, "compare1"), _compare(work, "compare2")
    names = {e: smaller[e]["winner"] or "no winner (none admissible)" for e in _LOOPS}
    same = all(smaller[e]["winner"] == defaults[e]["winner"] for e in _LOOPS)
    s = smaller["settings"]
    verdict = ("the same winners as the defaults'" if same else
               "other winners than the defaults': the ranking depends on the budget, and the tests say which "
               "differences hold")
    record = timing(work, "compare2")
    return (f"A smaller budget ({s['generations']} generations of {s['population']} candidates per tuned parameter, "
            f"seeds {s['seeds'][0]}-{s['seeds'][-1]}; {duration(record['wall_s'])}, {load(record)}) names "
            f"{names['servo']} on the servo and {names['edm']} in the EDM loop, {verdict}.")


# --- edmsim fit (targets) -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Target:
    """A ``[[target]]`` of a fit spec, as the spec states it."""

    claim: str
    groups: tuple[str, ...]
    constraint: bool
    low: float | None
    high: float | None
    near: float | None

    def violation(self, value: float) -> float:
        """How far ``value`` lies outside the bounds, in decades (infinite if undefined or never reached)."""
        if math.isnan(value) or (self.low is not None and value <= 0.0) or math.isinf(value):
            return math.inf
        if self.low is not None and value < self.low:
            return math.log10(self.low / value)
        if self.high is not None and value > self.high:
            return math.log10(value / self.high)
        return 0.0


@dataclass(frozen=True)
class Search:
    """One ``edmsim fit`` targets run: its spec's targets and parameters, ``fit.json`` and ``history.parquet``."""

    spec: str
    targets: tuple[Target, ...]
    times: dict[str, str]
    doc: dict[str, Any]
    history: pd.DataFrame
    record: dict[str, Any] = field(default_factory=dict)

    def value(self, k: int) -> np.ndarray:
        """Target ``k``'s value per candidate."""
        return self.history[f"value_{k}"].to_numpy(dtype=float)

    def holds(self, k: int) -> np.ndarray:
        """Whether target ``k`` held, per candidate."""
        return self.history[f"holds_{k}"].to_numpy(dtype=bool)

    @property
    def findings(self) -> dict[str, list[int]]:
        """Each finding (a group of no constraint) and its targets, in the spec's order."""
        groups: dict[str, list[int]] = {}
        for k, t in enumerate(self.targets):
            for g in t.groups:
                groups.setdefault(g, []).append(k)
        return {g: ks for g, ks in groups.items() if not any(self.targets[k].constraint for k in ks)}

    def held(self, group: str) -> np.ndarray:
        """Whether every target of ``group`` held, per candidate."""
        return np.asarray(np.logical_and.reduce([self.holds(k) for k in self.findings[group]]), dtype=bool)

    @property
    def tuned(self) -> np.ndarray:
        """The candidates that meet every constraint (adequately tuned)."""
        ks = [k for k, t in enumerate(self.targets) if t.constraint]
        if not ks:
            return np.ones(len(self.history), dtype=bool)
        return np.asarray(np.logical_and.reduce([self.holds(k) for k in ks]), dtype=bool)

    def count(self) -> np.ndarray:
        """How many findings each candidate holds."""
        return np.asarray(np.sum([self.held(g) for g in self.findings], axis=0), dtype=int)

    def target(self, prefix: str) -> int:
        """The first target whose claim starts with ``prefix`` (a word: "F6", "T4")."""
        for k, t in enumerate(self.targets):
            if t.claim.split()[0] == prefix:
                return k
        raise NumbersError(f"{self.spec} has no target whose claim starts with {prefix!r}.")

    def label(self, group: str) -> str:
        """A finding in the spec's words: its first target's claim, then its other parts'
        (F3 servo: linear faster to the target; linear has no steady-state error)."""
        claims = [self.targets[k].claim for k in self.findings[group]]
        first, *others = [c for c in claims if re.match(rf"{re.escape(group)}[a-z]?\s", c)] or claims[:1]
        text = first.split(None, 1)[-1]
        context = text.split(":")[0] + ": " if ":" in text else ""
        parts = [first]
        for claim in others:
            rest = claim.split(None, 1)[-1]
            parts.append(rest[len(context):] if context and rest.startswith(context) else rest)
        return "; ".join(parts)

    def misses(self, row: int) -> list[str]:
        """The findings candidate ``row`` misses."""
        return [g for g in self.findings if not self.held(g)[row]]

    def failed_constraints(self, row: int) -> list[str]:
        """The constraints (by their first word) candidate ``row`` breaks."""
        return [t.claim.split()[0] for k, t in enumerate(self.targets) if t.constraint and not self.holds(k)[row]]

    @property
    def best(self) -> int:
        """The lowest-cost candidate (``fitted.toml``)."""
        return int(np.argmin(self.history["cost"].to_numpy()))

    def values(self, row: int) -> dict[str, float]:
        """The parameter values of candidate ``row`` (a ``times`` factor multiplied out)."""
        searched = {p: float(self.history[p].to_numpy()[row]) for p in self.doc["ranges"]}
        return {p: v * searched[self.times[p]] if p in self.times else v for p, v in searched.items()}

    def spearman(self, k: int, path: str) -> float:
        """Spearman's rank correlation of target ``k``'s value with parameter ``path`` over
        the candidates where the value is finite (as ``fit.md``'s sensitivity table)."""
        from scipy.stats import spearmanr

        values = self.value(k)
        ok = np.isfinite(values)
        if ok.sum() <= 2 or np.ptp(values[ok]) == 0:
            return math.nan
        return float(spearmanr(self.history[path].to_numpy(dtype=float)[ok], values[ok]).statistic)


def load_search(work: Path, name: str, spec: str) -> Search:
    """The outputs of ``edmsim fit SPEC --out WORK/name`` and the spec's targets."""
    doc = _read_json(work / name / "fit.json")
    history_path = work / name / "history.parquet"
    if not history_path.is_file():
        raise NumbersError(f"{history_path} is missing: its command did not write it.")
    raw = tomllib.loads((ROOT / spec).read_text(encoding="utf-8"))
    targets = tuple(
        Target(claim=t.get("claim", t["value"]),
               groups=tuple([t["group"]] if isinstance(t.get("group"), str) else t.get("group", [t.get("claim")])),
               constraint=bool(t.get("constraint", False)), low=t.get("low"), high=t.get("high"), near=t.get("near"))
        for t in raw["target"]
    )
    times = {p: e["times"] for p, e in raw["parameters"].items() if isinstance(e, dict) and "times" in e}
    record = timing(work, name)
    return Search(spec, targets, times, doc, pd.read_parquet(history_path), record)


def _searches(work: Path) -> tuple[Search, Search]:
    return load_search(work, "findings1", FINDINGS_SPEC), load_search(work, "findings2", FINDINGS_WIDE_SPEC)


_PARAMETERS = {  # path: (label in the tables, label in a sentence, scale, unit)
    "friction.coulomb_torque_nm": ("Coulomb", "Coulomb", 1e3, "mN·m"),
    "friction.breakaway_torque_nm": ("breakaway ratio", "breakaway", 1.0, "× Coulomb"),
    "friction.stribeck_velocity_rad_s": ("Stribeck", "Stribeck", 1.0, "rad/s"),
    "dead_zone.half_width_v": ("dead band", "dead band", 1.0, "V"),
    "backlash.half_width_rad": ("backlash", "backlash", 1e3, "mrad"),
    "controller.kp_v_per_m": ("Kp", "Kp", 1.0, ""),
    "controller.ki_v_per_m_s": ("Ki", "Ki", 1.0, ""),
    "controller.kd_v_s_per_m": ("Kd", "Kd", 1.0, ""),
    "experiment.open_loop_voltage_v": ("step", "step", 1.0, "V"),
}
_SENTENCE_NAMES = {
    "friction.coulomb_torque_nm": "the Coulomb torque", "friction.breakaway_torque_nm": "the breakaway ratio",
    "friction.stribeck_velocity_rad_s": "the Stribeck velocity", "dead_zone.half_width_v": "the dead band",
    "backlash.half_width_rad": "the backlash", "controller.kp_v_per_m": "Kp", "controller.ki_v_per_m_s": "Ki",
    "controller.kd_v_s_per_m": "Kd", "experiment.open_loop_voltage_v": "the step voltage",
}


def _parameter(path: str) -> tuple[str, str, float, str]:
    return _PARAMETERS.get(path, (path, path, 1.0, ""))


def candidate_text(search: Search, row: int) -> str:
    """A candidate's parameter values in display units (breakaway as its ratio to Coulomb)."""
    searched = {p: float(search.history[p].to_numpy()[row]) for p in search.doc["ranges"]}
    parts = []
    for path, value in searched.items():
        _, label, scale, unit = _parameter(path)
        parts.append(f"{label} {num(value * scale, '.3g')}" + (f" {unit}" if unit else ""))
    return ", ".join(parts)


def _range(low: float, high: float) -> str:
    return f"{num(low, '.1g')}-{num(high, '.1g')}"


def _findings_held(work: Path) -> tuple[Search, Search, list[str], np.ndarray, list[str], int]:
    """The two searches, search 1's findings, its candidates that make all hold, the findings
    that held in no candidate of either search, and the most any adequately tuned set holds."""
    first, wide = _searches(work)
    findings = list(first.findings)
    every = np.logical_and.reduce([first.held(g) for g in findings])
    never = [g for g in findings if not first.held(g).any() and not wide.held(g).any()]
    most = max(int(s.count()[s.tuned].max(initial=0)) for s in (first, wide))
    return first, wide, findings, every, never, most


def render_findings_summary(work: Path) -> str:
    """The findings sentence (docs/guide/calibration.md): what held within the cited ranges and beyond."""
    first, wide, findings, every, never, most = _findings_held(work)
    candidates = len(first.history) + len(wide.history)
    if every.any():
        opening = (f"Within those ranges {int(every.sum())} of search 1's {len(first.history)} candidates make all "
                   f"{len(findings)} hold.")
    else:
        opening = (f"Within those ranges no set makes all {len(findings)} hold (search 1, "
                   f"{len(first.history)} candidates).")
    named = listing([f"\"{first.label(g).split(None, 1)[-1]}\" ({g})" for g in never])
    rest = len(findings) - len(never)
    tail = f"the other {rest}" if most == rest else f"{most}"
    held = (f"{named} never held in the {candidates} candidates of either search (search 2 with wider gain ranges); "
            if never else "Every finding held in some candidate; ")
    return f"{opening} {held}the best adequately tuned set holds {tail}."


def render_findings_answer(work: Path) -> str:
    """The calibration page's answer: which findings never held, how many the best sets hold."""
    first, _, findings, every, never, most = _findings_held(work)
    answer = (f"**Answer: no set within the ranges makes all {len(findings)} hold.**" if not every.any() else
              f"**Answer: {int(every.sum())} candidates within the ranges make all {len(findings)} hold.**")
    named = listing([f"{g} ({first.label(g).split(None, 1)[-1]})" for g in never])
    counts = {1: "One finding", 2: "Two findings", 3: "Three findings"}
    lead = counts.get(len(never), f"{len(never)} findings")
    never_text = f" {lead} never held in any candidate of either search: {named}." if never else ""
    return f"{answer}{never_text} The best adequately tuned sets hold {most} of the {len(findings)}."


def render_findings_searches(work: Path) -> str:
    """The two searches: spec, budget, candidates, wall time."""
    first, wide = _searches(work)
    changed = [p for p, r in wide.doc["ranges"].items()
               if (r["low"], r["high"]) != (first.doc["ranges"][p]["low"], first.doc["ranges"][p]["high"])]
    widened = ", ".join(f"{_parameter(p)[1]} {_range(wide.doc['ranges'][p]['low'], wide.doc['ranges'][p]['high'])}"
                        for p in changed)
    rows = []
    for k, s in enumerate((first, wide), start=1):
        what = f"`{s.spec}`" + (f" (search 1 with {widened})" if k == 2 else "")
        budget = f"{s.doc['generations']} generations, population {s.doc['population']}, seed {s.doc['seed']}"
        rows.append([str(k), f"{what}; {budget}", str(s.doc["evaluations"]), str(int(s.tuned.sum())), wall(s.record)])
    return table(["search", "spec", "candidates", "adequately tuned", "wall time"], rows)


def _percent(x: np.ndarray) -> str:
    return "—" if x.size == 0 else f"{100.0 * float(np.mean(x)):.1f}"


def render_findings_feasibility(work: Path, k: int) -> str:
    """Search ``k``'s group table: how often each finding held, among all and among the tuned."""
    search = _searches(work)[k - 1]
    ok = search.tuned
    findings = list(search.findings)
    rows = []
    for g in findings:
        never = [h for h in findings if h != g and not (search.held(g)[ok] & search.held(h)[ok]).any()]
        together = "all" if len(never) == len(findings) - 1 else (", ".join(never) or "—")
        rows.append([search.label(g), _percent(search.held(g)), _percent(search.held(g)[ok]), together])
    intro = f"Search {k}: {len(search.history)} candidates, {int(ok.sum())} adequately tuned."
    return intro + "\n\n" + table(["finding", "held, all (%)", "held, tuned (%)", "never together with (tuned)"], rows)


def _f6_ratio(value: float) -> str:
    if math.isinf(value):
        return "infinite"
    return num(value) if not math.isnan(value) else "undefined"


def render_findings_held(work: Path, k: int) -> str:
    """How many findings search ``k``'s tuned candidates hold at once, the best of them
    against F6, and the lowest-cost candidate."""
    search = _searches(work)[k - 1]
    ok = np.flatnonzero(search.tuned)
    if ok.size == 0:
        return f"Search {k}: no candidate meets the tuning constraints."
    counts = search.count()
    held = counts[ok]
    spread = ", ".join(f"{n} by {int(np.sum(held == n))}" for n in range(int(held.max()) + 1) if np.any(held == n))
    most = int(held.max())
    top = [int(r) for r in ok[held == most]]
    misses = {tuple(search.misses(r)) for r in top}
    f6 = search.target(EDM_FINDING)
    target = search.targets[f6]
    sentences = [f"Number of findings held at once by the {ok.size} tuned candidates: {spread}."]
    missed = sorted(misses)[0]
    which = "that holds" if len(top) == 1 else "that hold"
    if len(misses) > 1:
        sentences.append(f"The {len(top)} {which} {most} miss different findings.")
    elif missed:
        sentences.append(f"The {len(top)} {which} {most} {'all ' if len(top) > 1 else ''}miss"
                         f"{'' if len(top) > 1 else 'es'} exactly {listing(list(missed))}.")
    ratios = search.value(f6)
    finite = [r for r in top if math.isfinite(ratios[r]) and ratios[r] > 0]
    if finite and len(top) > 1:
        closest = min(finite, key=lambda r: target.violation(float(ratios[r])))
        infinite = sum(1 for r in top if math.isinf(ratios[r]))
        undefined = sum(1 for r in top if math.isnan(ratios[r]))
        zero = sum(1 for r in top if ratios[r] == 0.0)
        others = []
        if infinite:
            others.append(f"in {infinite} of the others the nonlinear run never reaches 17.5 µm")
        if zero:
            others.append(f"in {zero} the linear run never does")
        if undefined:
            others.append(f"in {undefined} neither run does")
        sentences.append(f"Of those the one closest to {EDM_FINDING} ({candidate_text(search, closest)}) has an "
                         f"{EDM_FINDING} ratio of {num(ratios[closest])}"
                         + ("; " + listing(others) if others else "") + ".")
    best = search.best
    best_missed = search.misses(best)
    tuned_text = "tuned" if search.tuned[best] else f"it fails {listing(search.failed_constraints(best))}"
    among = "one of them" if best in top else "not one of them"
    sentences.append(f"The search's lowest-cost candidate (`fitted.toml`; {tuned_text}) is {among}: it holds "
                     f"{int(counts[best])} findings (it misses {listing(best_missed) if best_missed else 'none'}), "
                     f"and its {EDM_FINDING} ratio is {_f6_ratio(ratios[best])}.")
    return " ".join(sentences)


# --- the analytic constants and the F2 argument ---------------------------------------------------------
@dataclass(frozen=True)
class Preset:
    """Constants of the ``lee2016`` preset the calibration page derives (SI)."""

    electrical_time_constant_s: float
    mechanical_time_constant_s: float
    reflected_inertia_share: float
    gear_ratio: float
    saturated_error_m: float
    saturated_gap_m: float
    approach_command_v: float
    input_range_v: float
    supply_v: float
    reference_gap_m: float
    level_m: float
    start_m: float


def preset() -> Preset:
    """The constants, from the preset's values by the model's equations (docs/guide/model.md)."""
    import edmsim
    from edmsim.components.amplifier import input_range_v
    from edmsim.components.controllers.pid import PIDParams
    from edmsim.components.process.equations import reference_gap_m
    from edmsim.simulation.experiments import FIG12_LEVEL_M

    p = edmsim.lee2016()
    m, d, pr, pid = p.motor, p.drivetrain, p.process, p.controller
    if not isinstance(pid, PIDParams):
        raise NumbersError(f"the lee2016 preset's controller is {pid.kind!r}; the calibration page assumes its PID.")
    load = d.screw_inertia_kg_m2 + d.ram_mass_kg * (d.lead_m / (2 * math.pi)) ** 2  # at the screw
    inertia = m.rotor_inertia_kg_m2 + load / d.gear_ratio**2
    damping = m.viscous_friction_nm_s_per_rad + d.screw_viscous_friction_nm_s_per_rad / d.gear_ratio**2
    r = m.armature_resistance_ohm
    tau_m = inertia * r / (m.torque_constant_nm_per_a * m.back_emf_constant_v_s_per_rad + r * damping)
    t_on, t_off, v_max, v_arc = pr.pulse_on_time_s, pr.pulse_off_time_s, pr.open_circuit_voltage_v, pr.arc_voltage_v
    t_ref = pr.reference_ignition_delay_s
    v_ref = (v_max * t_ref + v_arc * t_on) / (t_on + t_off + t_ref)  # eq. (7) at the reference delay
    error = pr.control_gain_m_per_v * (v_max - v_ref)
    t_95 = (0.95 * v_max * (t_on + t_off) - v_arc * t_on) / (0.05 * v_max)  # eq. (7) = 95 % of V_max
    gap_95 = (t_95 / pr.breakdown_coefficient) ** (1.0 / pr.breakdown_exponent)  # eq. (6) inverted
    return Preset(
        electrical_time_constant_s=m.armature_inductance_h / r, mechanical_time_constant_s=tau_m,
        reflected_inertia_share=load / d.gear_ratio**2 / m.rotor_inertia_kg_m2, gear_ratio=d.gear_ratio,
        saturated_error_m=error, saturated_gap_m=gap_95,
        approach_command_v=pid.kp_v_per_m * error, input_range_v=input_range_v(p),
        supply_v=p.saturation.voltage_limit_v, reference_gap_m=reference_gap_m(p), level_m=FIG12_LEVEL_M,
        start_m=p.experiment.initial_electrode_position_m,
    )


def render_findings_time_constants(work: Path) -> str:
    """Why F2 cannot hold, the open loop's time constants and what friction does to ω_f."""
    first, _ = _searches(work)
    c = preset()
    f1 = first.target("F1")
    ratio = first.value(f1)
    ratio = ratio[np.isfinite(ratio)]
    stribeck = first.doc["ranges"].get("friction.stribeck_velocity_rad_s")
    below = f"below 3 ω_s ≤ {num(3 * stribeck['high'], '.3g')} rad/s" if stribeck else "at low speed"
    lr = num(c.electrical_time_constant_s * 1e6, ".2g")
    return (
        f"The open-loop motor is a first-order system. Its electrical time constant is L/R = {lr} µs; its mechanical "
        f"one is J_eq R / (Kt Ke + R B_eq) = {num(c.mechanical_time_constant_s * 1e3, '.3g')} ms, where the load "
        f"reflected through the {num(c.gear_ratio, 'g')}:1 gear adds only about "
        f"{num(100 * c.reflected_inertia_share, '.0f')} % to the rotor inertia. Coulomb friction and the dead band "
        "do not change that time constant. They subtract a constant torque and a constant voltage, which lowers the "
        f"final speed ω_f below the ideal linear one ω_i (F1 holds in {_percent(first.held('F1'))} % of search 1's "
        f"candidates; ω_f/ω_i is {num(ratio.min(), '.2f')} to {num(ratio.max(), '.2f')} over search 1). Stribeck "
        f"friction, stiction and backlash act only in the first millisecond or so: {below}, while the current builds "
        f"up over {lr} µs, and until the gear takes up its play."
    )


def _strongest(search: Search, k: int, count: int) -> list[tuple[str, float]]:
    """The ``count`` parameters with the largest absolute rank correlation with target ``k``."""
    rho = {p: search.spearman(k, p) for p in search.doc["ranges"]}
    ranked = sorted((p for p in rho if math.isfinite(rho[p])), key=lambda p: -abs(rho[p]))
    return [(p, rho[p]) for p in ranked[:count]]


def _correlations(pairs: Sequence[tuple[str, float]]) -> str:
    return listing([f"{num(r, '+.2f')} with {_SENTENCE_NAMES.get(p, p)}" for p, r in pairs])


def render_findings_f2_ratio(work: Path) -> str:
    """The measured open-loop settling ratio against its first-order prediction."""
    first, _ = _searches(work)
    f1, f2 = first.target("F1"), first.target(OPEN_LOOP_FINDING)
    ratio = first.value(f2)
    finite = ratio[np.isfinite(ratio)]
    best = first.best
    speed = float(first.value(f1)[best])
    predicted = 1.0 + math.log(speed) / math.log(50.0)
    low = first.targets[f2].low
    return (
        f"Measured, the ratio is {num(finite.min(), '#.4g')} to {num(finite.max(), '#.4g')} over search 1's "
        f"{len(first.history)} candidates (at its lowest-cost candidate, ω_f/ω_i = {num(speed, '.3f')} predicts "
        f"{num(predicted, '.3f')}, measured {num(float(ratio[best]), '.3f')}), and its largest rank correlations "
        f"(Spearman) are {_correlations(_strongest(first, f2, 3))}: those of ω_f. \"Later\" needs more than "
        f"{num(low, 'g') if low is not None else 'one'}."
    )


def render_findings_f6_approach(work: Path) -> str:
    """The EDM approach: the saturated error and command, and where search 1 came closest to F6."""
    first, wide = _searches(work)
    c = preset()
    f6 = first.target(EDM_FINDING)
    ratios = first.value(f6)
    top = _largest_ratio(first)
    kp = float(first.history["controller.kp_v_per_m"].to_numpy()[top])
    kp_limit = c.input_range_v / c.saturated_error_m
    trace = _preset_traces(work)
    measured = {m: float(t["voltage_cmd_v"].to_numpy()[0]) for m, t in trace.items()}
    both = ("in both models" if abs(measured["linear"] - measured["nonlinear"]) < 1e-3 * abs(measured["linear"])
            else f"{num(measured['linear'], '.3g')} V linear, {num(measured['nonlinear'], '.3g')} V nonlinear")
    wide_kp = wide.spearman(wide.target(EDM_FINDING), "controller.kp_v_per_m")
    return (
        "In the EDM loop both models approach the workpiece with the same saturated error. Beyond about "
        f"{num(c.saturated_gap_m * 1e6, '.2g')} µm the gap voltage is within 5 % of V_max (eqs. 6-7), so the error "
        f"Kc (V_max − V_ref) is {num(c.saturated_error_m * 1e6, '.3g')} µm, and the approach command is Kp × "
        f"{num(c.saturated_error_m * 1e6, '.3g')} µm: {num(c.approach_command_v, '.3g')} V for the preset "
        f"(measured at the start of its run: {num(measured['linear'], '.3g')} V, {both}). The amplifier limits the "
        f"approach only above Kp = {num(c.input_range_v, '.3g')} V / {num(c.saturated_error_m * 1e6, '.3g')} µm ≈ "
        f"{num(kp_limit, '.2g')} V/m. Below that the nonlinear run approaches like the linear one, less what the dead "
        f"band and friction take from a small command, and is slower to 17.5 µm only by that; this is where search 1 "
        f"came closest. Above it (search 2's gains) the nonlinear run is slower by roughly the ratio of the linear "
        f"approach command to {num(c.supply_v, 'g')} V. Search 1's largest finite {EDM_FINDING} ratio, "
        f"{num(float(ratios[top]))}, is at Kp {num(kp, '.3g')} (approach command "
        f"{num(kp * c.saturated_error_m, '.2g')} V), and the ratio's largest rank correlations (Spearman) are "
        f"{_correlations(_strongest(first, f6, 3))}; in search 2, beyond saturation, {num(wide_kp, '+.2f')} with Kp. "
        f"{num(c.level_m * 1e6, '.3g')} µm lies {num((c.reference_gap_m - c.level_m) * 1e6, '.2g')} µm below the "
        f"{num(c.reference_gap_m * 1e6, '.4g')} µm reference gap, so a run reaches it only by overshooting."
    )


# --- the F6 cases: candidates re-run with edmsim simulate ------------------------------------------------
def _largest_ratio(search: Search) -> int:
    """The candidate with the largest finite F6 ratio (the lowest-cost one if none is finite)."""
    ratios = search.value(search.target(EDM_FINDING))
    finite = np.flatnonzero(np.isfinite(ratios))
    return int(finite[np.argmax(ratios[finite])]) if finite.size else search.best


def _case_rows(work: Path) -> list[tuple[str, str, Search | None, int]]:
    """The F6 table's cases: (folder, label, search, candidate row); the preset has no search."""
    first, wide = _searches(work)
    largest = _largest_ratio(first)
    tuned = np.flatnonzero(wide.tuned)
    pool = tuned if tuned.size else np.arange(len(wide.history))
    wide_f6 = wide.target(EDM_FINDING)
    closest = int(min(pool, key=lambda r: (wide.targets[wide_f6].violation(float(wide.value(wide_f6)[r])), r)))

    def status(search: Search, row: int) -> str:
        failed = search.failed_constraints(row)
        return "tuned" if not failed else "fails " + ", ".join(failed)

    def kp(search: Search, row: int) -> str:
        return f"Kp {num(float(search.history['controller.kp_v_per_m'].to_numpy()[row]), '.3g')}"

    return [
        ("search1_lowest_cost", f"search 1, lowest cost, {status(first, first.best)} ({kp(first, first.best)})", first,
         first.best),
        ("search1_largest_ratio", f"search 1, largest finite ratio ({kp(first, largest)}, {status(first, largest)})",
         first, largest),
        ("search2_closest", f"search 2, {'tuned, ' if tuned.size else ''}closest to the band "
         f"({kp(wide, closest)}{'' if tuned.size else ', ' + status(wide, closest)})", wide, closest),
    ]


def _candidate_toml(search: Search, work: Path, row: int) -> str:
    """A candidate of ``search`` as a parameter file: its run's ``fitted.toml`` with the candidate's values."""
    from edmsim.config.toml import load_config, to_toml

    folder = "findings1" if search.spec == FINDINGS_SPEC else "findings2"
    base = load_config(work / folder / "fitted.toml")
    return to_toml(base.with_values(search.values(row)))


def _case_commands(work: Path) -> list[list[str]]:
    """Write each F6 case's parameter file; the commands: its EDM run on both models."""
    commands = []
    for name, _, search, row in _case_rows(work):
        path = work / "f6_cases" / f"{name}.toml"
        assert search is not None
        _write_text(path, _candidate_toml(search, work, row))
        commands += [["simulate", "--config", str(path), "--experiment", "edm", "--model", model,
                      "--trace-format", "parquet", "--out", str(work / "f6_cases" / name)]
                     for model in ("linear", "nonlinear")]
    return commands


def _stuck_rows(work: Path) -> list[int]:
    """Search 1's candidates where the linear run reaches 17.5 µm and the nonlinear one never does."""
    first, _ = _searches(work)
    return [int(r) for r in np.flatnonzero(np.isinf(first.value(first.target(EDM_FINDING))))]


def _stuck_commands(work: Path) -> list[list[str]]:
    """Write each such candidate's parameter file; the commands: its nonlinear EDM run."""
    first, _ = _searches(work)
    commands = []
    for row in _stuck_rows(work):
        path = work / "stuck" / f"candidate_{row}.toml"
        _write_text(path, _candidate_toml(first, work, row))
        commands.append(["simulate", "--config", str(path), "--experiment", "edm", "--model", "nonlinear",
                         "--trace-format", "parquet", "--out", str(work / "stuck" / path.stem)])
    return commands


def _edm_run(folder: Path, model: str) -> tuple[dict[str, Any], pd.DataFrame]:
    metrics = _read_json(folder / "metrics.json")["edm"][model]
    trace = folder / "traces" / f"edm_{model}.parquet"
    if not trace.is_file():
        raise NumbersError(f"{trace} is missing: its command did not write it.")
    return metrics, pd.read_parquet(trace)


def _preset_traces(work: Path) -> dict[str, pd.DataFrame]:
    return {m: _edm_run(work / "preset_edm", m)[1] for m in ("linear", "nonlinear")}


def volts(value: float) -> str:
    """A command in volts: three significant digits, whole volts from 100 V."""
    return num(value, "#.3g" if abs(value) < 100 else ".0f")


def _kick(trace: pd.DataFrame) -> tuple[float, float]:
    """The braking kick: the most negative command and its time."""
    u = trace["voltage_cmd_v"].to_numpy()
    k = int(np.argmin(u))
    return float(u[k]), float(trace["time_s"].to_numpy()[k])


def _level_ratio(linear: dict[str, Any], nonlinear: dict[str, Any]) -> str:
    a, b = linear["time_to_level_s"], nonlinear["time_to_level_s"]
    if a is None and b is None:
        return "— (neither run reaches 17.5 µm)"
    if a is None:
        return "0 (the linear run never reaches 17.5 µm)"
    if b is None:
        return "∞ (the nonlinear run never reaches 17.5 µm)"
    return num(b / a)


def _cases(work: Path) -> list[tuple[str, dict[str, Any], dict[str, Any], pd.DataFrame, pd.DataFrame]]:
    """Each case: label, linear and nonlinear metrics, linear and nonlinear traces (the preset last)."""
    rows = []
    for name, label, _, _ in _case_rows(work):
        (lin, lin_trace), (nl, nl_trace) = (_edm_run(work / "f6_cases" / name, m) for m in ("linear", "nonlinear"))
        rows.append((label, lin, nl, lin_trace, nl_trace))
    (lin, lin_trace), (nl, nl_trace) = (_edm_run(work / "preset_edm", m) for m in ("linear", "nonlinear"))
    rows.append(("the `lee2016` preset", lin, nl, lin_trace, nl_trace))
    return rows


def render_findings_f6_kick(work: Path) -> str:
    """The preset's braking kick against the input limit, and its effect on the overshoot."""
    c = preset()
    (_, lin, nl, lin_trace, nl_trace) = _cases(work)[-1]
    (u_lin, t_lin), (u_nl, t_nl) = _kick(lin_trace), _kick(nl_trace)
    searched = _cases(work)[:2]
    kicks = [abs(_kick(case[3])[0]) for case in searched]
    less = all(case[2]["overshoot_pct"] < case[1]["overshoot_pct"] for case in searched)
    clipped = abs(u_lin) > c.input_range_v
    more = nl["overshoot_pct"] > lin["overshoot_pct"]
    preset_text = (
        f"Where that kick exceeds the input limit, as for the preset, the rail clips the nonlinear run's braking and "
        f"it overshoots {'more' if more else 'less'} ({num(nl['overshoot_pct'], '.2g')} % against "
        f"{num(lin['overshoot_pct'], '.2g')} %)" + (", which brings it to 17.5 µm sooner, not later." if more else ".")
        if clipped else "For the preset the kick stays within the input limit.")
    below = (f"Below the limit (search 1's rows, {num(min(kicks), '.2g')}-{num(max(kicks), '.2g')} V) the dead band "
             f"and friction make the nonlinear run overshoot {'less' if less else 'less in some rows only'}.")
    return (
        "The \"braking kick\" in the table below is a different moment: the derivative kick that brakes the electrode "
        "when the gap voltage falls as the gap closes (for the preset, "
        f"{volts(u_lin)} V at {num(t_lin * 1e3, '.3g')} ms in the linear run; {volts(u_nl)} V at "
        f"{num(t_nl * 1e3, '.3g')} ms in the nonlinear one, whose input limit is "
        f"{num(c.input_range_v, '.3g')} V). {preset_text} {below}"
    )


def render_findings_f6_cases(work: Path) -> str:
    """The F6 table: each case's ratio, the linear run's braking kick and both overshoots."""
    rows = []
    for label, lin, nl, lin_trace, _ in _cases(work):
        rows.append([label, _level_ratio(lin, nl), f"{volts(_kick(lin_trace)[0])} V",
                     f"{num(lin['overshoot_pct'], '#.3g')} % / {num(nl['overshoot_pct'], '#.3g')} %"])
    return table(["case", "F6 ratio", "linear braking kick (most negative command)",
                  "overshoot, linear / nonlinear"], rows)


def render_findings_f6_saturated(work: Path) -> str:
    """Beyond saturation: how far search 2's closest candidate gets, and what 9x would take."""
    c = preset()
    first, wide = _searches(work)
    f6 = wide.targets[wide.target(EDM_FINDING)]
    low, high, near = f6.low or 0.0, f6.high or math.inf, f6.near or f6.low or 1.0
    plausible = first.value(first.target(EDM_FINDING))
    plausible = plausible[np.isfinite(plausible)]
    _, lin, nl, lin_trace, _ = _cases(work)[2]
    row = _case_rows(work)[2][3]
    kp = num(float(wide.history["controller.kp_v_per_m"].to_numpy()[row]), ".3g")
    which = "tuned candidate" if wide.tuned.any() else "candidate"
    kick = _kick(lin_trace)[0]
    a, b = lin["time_to_level_s"], nl["time_to_level_s"]
    ratio = math.inf if a is None or b is None else b / a
    within = low <= ratio <= high
    sentences = []
    if plausible.size and plausible.max() < low:
        sentences.append(f"Neither regime comes near {num(low, 'g')} with plausible gains (search 1's largest finite "
                         f"ratio: {num(float(plausible.max()))}).")
    sentences.append(
        f"In search 2 the {which} closest to the band (Kp {kp}) has a braking kick of {volts(kick)} V in its "
        f"linear run, {num(abs(kick) / c.supply_v, '.3g')} times the {num(c.supply_v, 'g')} V supply, and its ratio, "
        f"{_f6_ratio(ratio)}, "
        + ("is within the band" if within else f"is still short of {num(low, 'g')}" if ratio < low else
           f"is beyond {num(high, 'g')}") + ".")
    more = nl["overshoot_pct"] > lin["overshoot_pct"]
    sentences.append(f"Its nonlinear run overshoots {'more' if more else 'less'} than the linear one "
                     f"({num(nl['overshoot_pct'], '#.3g')} % against {num(lin['overshoot_pct'], '#.3g')} %), so F7 "
                     f"{'fails' if more else 'holds'} there.")
    if b is not None:
        travel = c.start_m - c.level_m
        sentences.append(f"A {num(near, 'g')}× slowdown would need the linear electrode to cover "
                         f"{num(travel * 1e6, '.4g')} µm in about {num(b / near * 1e3, '.2g')} ms (its nonlinear run "
                         f"takes {num(b * 1e3, '.3g')} ms to 17.5 µm).")
    return " ".join(sentences)


def render_findings_stuck(work: Path) -> str:
    """Search 1's candidates whose nonlinear run never reaches 17.5 µm: how short it stuck."""
    first, _ = _searches(work)
    c = preset()
    rows = _stuck_rows(work)
    if not rows:
        return "No candidate of search 1 had the linear run reach 17.5 µm and the nonlinear one not."
    short, grew = [], []
    for row in rows:
        _, trace = _edm_run(work / "stuck" / f"candidate_{row}", "nonlinear")
        gap = trace["gap_m"].to_numpy()
        short.append(float(gap.min()) - c.level_m)
        grew.append(float(gap[-1] - gap.min()))
    tuned = int(first.tuned[rows].sum())
    return (
        f"In the {len(rows)} candidates of search 1 ({tuned} of them tuned) where the linear run reached 17.5 µm and "
        f"the nonlinear one never did, the nonlinear electrode stopped {num(min(short) * 1e6, '.2g')} to "
        f"{num(max(short) * 1e6, '.3g')} µm short. Its gap then *grew* again as the workpiece eroded under it (each "
        f"run ended {num(min(grew) * 1e6, '.2g')} to {num(max(grew) * 1e6, '.2g')} µm above its minimum)."
    )


_SENSITIVITY_ROWS = ("F2", "F6", "F7", "F5")


def render_findings_sensitivity(work: Path) -> str:
    """An excerpt of search 1's sensitivity table: the Spearman correlations of four targets."""
    first, _ = _searches(work)
    paths = list(first.doc["ranges"])
    rows = []
    for prefix in _SENSITIVITY_ROWS:
        k = first.target(prefix)
        rows.append([first.targets[k].claim, *(num(first.spearman(k, p), ".2f") for p in paths)])
    return table(["target", *(_parameter(p)[0] for p in paths)], rows)


# --- the blocks ---------------------------------------------------------------------------------------
RUNS = {run.name: run for run in (
    _cli("tune1", "tune", "examples/tune_pid_edm.toml"),
    _cli("compare1", "compare"),
    _cli("compare2", "compare", "--generations", "6", "--population", "4", "--seed", "3"),
    _cli("findings1", "fit", FINDINGS_SPEC),
    _cli("findings2", "fit", FINDINGS_WIDE_SPEC),
    Run("preset_edm", "edmsim simulate --preset lee2016 --experiment edm --model linear|nonlinear --out preset_edm",
        lambda work: [["simulate", "--preset", "lee2016", "--experiment", "edm", "--model", model, "--trace-format",
                       "parquet", "--out", str(work / "preset_edm")] for model in ("linear", "nonlinear")]),
    Run("f6_cases", "edmsim simulate --config CASE.toml --experiment edm --model linear|nonlinear --out CASE",
        _case_commands, ("findings1", "findings2"), "on each case (its search's `fitted.toml` with the case's values)"),
    Run("stuck", "edmsim simulate --config CANDIDATE.toml --experiment edm --model nonlinear --out CANDIDATE",
        _stuck_commands, ("findings1", "findings2"),
        "on each such candidate (`findings1/fitted.toml` with its values)"),
)}
"""Every command the blocks quote, by its output folder."""


@dataclass(frozen=True)
class Block:
    """A marked block: the document it sits in, the runs it is computed from, how it is rendered."""

    name: str
    document: str
    runs: tuple[str, ...]
    render: Callable[[Path], str]
    preset: bool = False


_FINDINGS = ("findings1", "findings2")
_CALIBRATION = "docs/findings_calibration.md"
_TUNING = "docs/guide/tuning.md"
BLOCKS = {block.name: block for block in (
    Block("tune-example", _TUNING, ("tune1",), render_tune_example),
    Block("findings-summary", "docs/guide/calibration.md", _FINDINGS, render_findings_summary),
    Block("compare-servo", _TUNING, ("compare1",), lambda w: render_compare_loop(w, "servo")),
    Block("compare-edm", _TUNING, ("compare1",), lambda w: render_compare_loop(w, "edm")),
    Block("compare-budget", _TUNING, ("compare1", "compare2"), render_compare_budget),
    Block("findings-answer", _CALIBRATION, _FINDINGS, render_findings_answer),
    Block("findings-searches", _CALIBRATION, _FINDINGS, render_findings_searches),
    Block("findings-feasibility-1", _CALIBRATION, ("findings1",), lambda w: render_findings_feasibility(w, 1)),
    Block("findings-held-1", _CALIBRATION, ("findings1",), lambda w: render_findings_held(w, 1)),
    Block("findings-feasibility-2", _CALIBRATION, ("findings2",), lambda w: render_findings_feasibility(w, 2)),
    Block("findings-held-2", _CALIBRATION, ("findings2",), lambda w: render_findings_held(w, 2)),
    Block("findings-time-constants", _CALIBRATION, ("findings1",), render_findings_time_constants, preset=True),
    Block("findings-f2-ratio", _CALIBRATION, ("findings1",), render_findings_f2_ratio),
    Block("findings-f6-approach", _CALIBRATION, (*_FINDINGS, "preset_edm"), render_findings_f6_approach, preset=True),
    Block("findings-f6-kick", _CALIBRATION, (*_FINDINGS, "preset_edm", "f6_cases"), render_findings_f6_kick,
          preset=True),
    Block("findings-f6-cases", _CALIBRATION, (*_FINDINGS, "preset_edm", "f6_cases"), render_findings_f6_cases),
    Block("findings-f6-saturated", _CALIBRATION, (*_FINDINGS, "preset_edm", "f6_cases"),
          render_findings_f6_saturated, preset=True),
    Block("findings-stuck", _CALIBRATION, (*_FINDINGS, "stuck"), render_findings_stuck, preset=True),
    Block("findings-sensitivity", _CALIBRATION, ("findings1",), render_findings_sensitivity),
)}
"""Every marked block of the documents, by name."""


def source_line(block: Block) -> str:
    """The block's first line: which commands wrote it."""
    shown = [f"`{RUNS[name].shown}`" + (f" {RUNS[name].note}" if RUNS[name].note else "") for name in block.runs]
    if block.preset:
        shown.append("the `lee2016` preset's values")
    return f"*Written by `python scripts/write_numbers.py` from {listing(shown)}.*"


def render_block(name: str, work: Path) -> str:
    """The whole text between a block's markers: its first line, then its numbers."""
    block = BLOCKS[name]
    try:
        body = block.render(work)
    except NumbersError:
        raise
    except Exception as err:  # an output that lacks what the block reads: one sentence, no document touched
        raise NumbersError(f"the block {name} could not be rendered from {work}: {type(err).__name__}: {err}.") from err
    paragraphs = [source_line(block), *body.split("\n\n")]
    return "\n\n".join(p if p.startswith("|") else wrap(p) for p in paragraphs) + "\n"


def wrap(paragraph: str) -> str:
    """A paragraph in lines of at most :data:`WIDTH` characters, as the documents' prose."""
    import textwrap

    return textwrap.fill(paragraph, WIDTH, break_long_words=False, break_on_hyphens=False)


def blocks_in(text: str) -> list[str]:
    """The names of the blocks ``text`` opens, in order (for the tests)."""
    return [m.group(2) for m in OPENING.finditer(text) if not m.group(1)]


def replace_blocks(text: str, rendered: dict[str, str]) -> str:
    """``text`` with the blocks named in ``rendered`` rewritten."""
    def replace(match: re.Match[str]) -> str:
        name = match.group(1)
        inner = rendered.get(name, match.group(2))
        return f"<!-- numbers:{name} -->\n{inner}<!-- /numbers:{name} -->"

    return BLOCK.sub(replace, text)


def needed(names: Iterable[str]) -> list[str]:
    """The runs the blocks ``names`` need, each after the runs it needs."""
    order: list[str] = []

    def visit(run: str) -> None:
        for dep in RUNS[run].needs:
            visit(dep)
        if run not in order:
            order.append(run)

    for name in names:
        for run in BLOCKS[name].runs:
            visit(run)
    return order


def write_numbers(work: Path, names: Sequence[str], *, reuse: bool) -> list[Path]:
    """Run what ``names`` need into ``work`` (unless ``reuse``), render them and rewrite the
    documents that hold them; return the documents written."""
    missing = [n for n in names if not any(n in blocks_in(p.read_text(encoding="utf-8")) for p in DOCUMENTS)]
    if missing:
        raise NumbersError(f"no document has the block {listing(missing)}: add its markers first.")
    if not reuse:
        for run in needed(names):
            print(f"write_numbers: {RUNS[run].shown}", flush=True)
            execute(RUNS[run], work)
    rendered = {name: render_block(name, work) for name in names}
    changed: list[tuple[Path, str]] = []
    for path in DOCUMENTS:
        text = path.read_text(encoding="utf-8")
        new = replace_blocks(text, rendered)
        if new != text:
            changed.append((path, new))
    for path, new in changed:
        _write_text(path, new)
    return [path for path, _ in changed]


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--work", type=Path, help="run the commands into this folder (default: a temporary one)")
    where.add_argument("--reuse", type=Path, help="render from the outputs already in this folder; run nothing")
    parser.add_argument("--only", choices=sorted(BLOCKS), action="append",
                        help="only this block (and the commands it needs); may be repeated")
    args = parser.parse_args(argv)
    names = args.only or list(BLOCKS)
    try:
        if args.reuse is not None:
            written = write_numbers(args.reuse, names, reuse=True)
        elif args.work is not None:
            written = write_numbers(args.work, names, reuse=False)
        else:
            with tempfile.TemporaryDirectory(prefix="write_numbers-") as tmp:
                written = write_numbers(Path(tmp), names, reuse=False)
    except NumbersError as err:
        print(f"write_numbers: {str(err).rstrip('.')}; the documents are unchanged.", file=sys.stderr)
        return 1
    files = ", ".join(str(p.relative_to(ROOT)) for p in written) or "nothing (no change)"
    print(f"write_numbers: {len(names)} blocks; rewrote {files}.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
