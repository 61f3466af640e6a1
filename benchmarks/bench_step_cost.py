"""The per-step cost of the compiled kernel: nanoseconds per right-hand-side evaluation and
per accepted step, for this tree and for others (version 0.2.0, the main branch), side by side.

The workload is the 0.2 s nonlinear servo of ``bench_peers.py`` (PID, dead band off, rtol
1e-8, atol 1e-9, a row of every signal each 0.1 ms). Each tree runs in a subprocess of its
own (``PYTHONPATH`` set to its ``src``), and the trees take turns, round after round, so that
the machine's load falls on all of them alike. Each subprocess measures, after a warm-up:

* ``rhs``: the right-hand side alone, called in a compiled loop over 200 states of the run's
  trajectory (with their modes and memory), in ns per call (the least of many short timings);
* ``guards`` and ``record``: the same loop over the guard functions and the recording of one
  row of every signal;
* ``run``: the kernel's whole ``integrate`` (every signal recorded), the least time of
  repeated calls, per right-hand-side evaluation and per accepted step, and, for trees that
  can record a selection, ``run, time only``: the same run recording only the time.

Run: ``python benchmarks/bench_step_cost.py`` (this tree alone), or name the trees side by
side, ``--tree before=OLD/src --tree after=src --tree 0.2.0=V020/src`` (version 0.2.0:
``git worktree add --detach V020 e8d8f93``). Quote the ratios of one run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

DURATION_S = 0.2
GRID_S = 1e-4
RTOL, ATOL = 1e-8, 1e-9
SNAPSHOT_S = 1e-3  # the states of the rhs loop: one every millisecond of the run
LOOP_CALLS = 2_000  # per timing, short enough to fall between the scheduler's preemptions; the least of many
LOOP_TIMINGS = 100


def _params() -> Any:
    import edmsim

    return edmsim.lee2016().with_values({
        "dead_zone.enabled": False, "experiment.servo_duration_s": DURATION_S, "solver.output_interval_s": GRID_S,
        "solver.rtol": RTOL, "solver.atol": ATOL,
    })


def _loops() -> tuple[Any, Any]:
    """Compiled loops that call a model function (``rhs`` or ``guards``, then ``record``) over the
    snapshots: ns per call is their time / calls."""
    from numba import njit

    @njit(cache=False)
    def model_loop(f, reps, ts, xs, modes, mems, p, dx):  # type: ignore[no-untyped-def]
        total = 0.0
        for _ in range(reps):
            for k in range(ts.shape[0]):
                f(ts[k], xs[k], modes[k], mems[k], p, dx)
                total += dx[0]
        return total

    @njit(cache=False)
    def record_loop(f, reps, ts, xs, modes, mems, p, row):  # type: ignore[no-untyped-def]
        total = 0.0
        for _ in range(reps):
            for k in range(ts.shape[0]):
                f(ts[k], xs[k], modes[k], mems[k], p, row, 0)
                total += row[0, 1]
        return total

    return model_loop, record_loop


def probe(rounds: int) -> dict[str, float]:
    """The measurements of this process's edmsim (see the module docstring)."""
    import edmsim

    params = _params()
    solver = params.solver
    try:  # this version's layout
        from edmsim.simulation.experiments import system_of

        system = system_of(params, "servo")
        new_api = True
    except ImportError:  # 0.2.0's
        from edmsim.experiments import system_for  # type: ignore[import-not-found,no-redef]

        system = system_for("servo", params.controller.kind)
        new_api = False
    from edmsim.solver import status as S

    mod = system.module
    p = system.pack(params)
    x0 = system.initial_state(p)
    atol = system.atol(solver)
    ns, n_modes, n_mem = system.n_states, max(system.n_modes, 1), max(system.n_memory, 1)
    n_rows = int(mod.output_rows(DURATION_S, GRID_S))
    n_guard_rows = int(getattr(mod, "N_GUARD_ROWS", 2))

    def buffers() -> tuple[np.ndarray, ...]:
        return (np.zeros(S.N_STATS, np.int64), np.zeros((mod.N_WORK, ns)), np.zeros(n_modes, np.int64),
                np.zeros(n_mem), np.zeros((n_guard_rows, max(system.n_guards, 1))))

    method = S.METHODS[solver.method] if new_api else 0
    sel_all = np.arange(system.n_signals)
    sel_time = np.zeros(1, np.int64)
    sig = np.empty((1, system.n_signals))

    def integrate(sel: np.ndarray) -> tuple[float, np.ndarray]:
        stats, work, mode, mem, g = buffers()
        if new_api:
            out = np.empty((sel.size, n_rows))
            t0 = time.perf_counter()
            status = mod.integrate(p, x0, DURATION_S, GRID_S, solver.rtol, atol, solver.max_step_s,
                                   int(solver.max_steps), method, out, sel, sig, stats, work, mode, mem, g)
        else:
            out = np.empty((n_rows, system.n_signals))
            t0 = time.perf_counter()
            status = mod.integrate(p, x0, DURATION_S, GRID_S, solver.rtol, atol, solver.max_step_s,
                                   int(solver.max_steps), out, stats, work, mode, mem, g)
        elapsed = time.perf_counter() - t0
        assert status == S.STATUS_OK, status
        return elapsed, stats

    # the trajectory's states, modes and memory every SNAPSHOT_S, by advance() from one to the next
    stats, work, mode, mem, g = buffers()
    work[0] = x0
    assert mod.start(work[0], mode, mem, p, g[1])
    work[mod.H_ROW, 0] = 1e-7
    if new_api:
        mod.fresh_solver(work, 1e-7)
    n_snap = round(DURATION_S / SNAPSHOT_S)
    ts, xs = np.empty(n_snap), np.empty((n_snap, ns))
    modes, mems = np.empty((n_snap, n_modes), np.int64), np.empty((n_snap, n_mem))
    t = 0.0
    for k in range(n_snap):
        t_next = (k + 1) * SNAPSHOT_S
        if new_api:
            one = np.empty((system.n_signals, 1))
            status, _, t = mod.advance(p, t, t_next, SNAPSHOT_S, k + 1, solver.rtol, atol, solver.max_step_s,
                                       int(solver.max_steps), method, one, 0, 1, sel_all, sig, stats, work, mode,
                                       mem, g, -1, k == 0)
        else:
            one = np.empty((1, system.n_signals))
            status, _, t = mod.advance(p, t, t_next, SNAPSHOT_S, k + 1, solver.rtol, atol, solver.max_step_s,
                                       int(solver.max_steps), one, stats, work, mode, mem, g, -1, k == 0)
        assert status == S.STATUS_OK
        ts[k], xs[k], modes[k], mems[k] = t, work[0], mode, mem
    model_loop, record_loop = _loops()
    reps = max(1, LOOP_CALLS // n_snap)
    dx, gv, row = np.empty(ns), np.empty(max(system.n_guards, 1)), np.empty((1, system.n_signals))
    loops = {
        "rhs": (model_loop, mod.rhs, dx), "guards": (model_loop, mod.guards, gv),
        "record": (record_loop, mod.record, row),
    }
    for loop, f, scratch in loops.values():
        loop(f, 1, ts, xs, modes, mems, p, scratch)  # compile
    integrate(sel_all)
    integrate(sel_time)
    best: dict[str, float] = {}

    def keep(name: str, seconds: float) -> None:
        best[name] = min(best.get(name, np.inf), seconds)

    steps, evaluations = 0, 0
    for _ in range(rounds):
        for name, (loop, f, scratch) in loops.items():
            for _ in range(LOOP_TIMINGS):
                t0 = time.perf_counter()
                loop(f, reps, ts, xs, modes, mems, p, scratch)
                keep(name, (time.perf_counter() - t0) / (reps * n_snap))
        for _ in range(10):
            elapsed, stats = integrate(sel_all)
            keep("run", elapsed)
            if new_api:
                keep("run, time only", integrate(sel_time)[0])
        steps, evaluations = int(stats[S.ST_STEPS]), int(stats[S.ST_RHS])
    result = {"version": edmsim.__version__, "file": edmsim.__file__, "steps": steps, "rhs evaluations": evaluations,
              "rejected": int(stats[S.ST_REJECTED]), "events": int(stats[S.ST_EVENTS])}
    result.update({f"{k} ns": v * 1e9 for k, v in best.items()})
    return result  # type: ignore[return-value]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = Path(__file__).resolve().parent.parent / "src"
    parser.add_argument("--tree", action="append", metavar="LABEL=SRC",
                        help="a tree to measure: its label and its src folder (repeatable)")
    parser.add_argument("--rounds", type=int, default=4, help="turns each tree takes")
    parser.add_argument("--repeats", type=int, default=3, help="measurement rounds inside each turn")
    parser.add_argument("--probe", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.probe:
        print(json.dumps(probe(args.repeats)))
        return
    for tree in args.tree or ():
        if "=" not in tree or not Path(tree.split("=", 1)[1], "edmsim").is_dir():
            parser.error(f"--tree {tree!r} is not allowed: give LABEL=SRC, SRC a folder holding the edmsim package.")
    trees = dict(t.split("=", 1) for t in args.tree) if args.tree else {"this tree": str(here)}
    results: dict[str, list[dict[str, float]]] = {label: [] for label in trees}
    for turn in range(args.rounds):
        for label, src in trees.items():
            env = {**os.environ, "PYTHONPATH": str(Path(src).resolve()), "MPLBACKEND": "Agg"}
            done = subprocess.run([sys.executable, __file__, "--probe", "--repeats", str(args.repeats)], env=env,
                                  check=True, capture_output=True, text=True)
            results[label].append(json.loads(done.stdout.strip().splitlines()[-1]))
            print(f"turn {turn + 1}: {label} done", file=sys.stderr)
    print(f"0.2 s nonlinear servo, rtol {RTOL:g}, atol {ATOL:g}, rows every {GRID_S * 1e3:g} ms; "
          f"the least of {args.rounds} turns x {args.repeats} rounds")
    columns = ["rhs ns", "guards ns", "record ns", "run ns", "run, time only ns"]
    print(f"{'tree':<12}{'steps':>7}{'rhs':>7}" + "".join(f"{c[:-3]:>20}" for c in columns)
          + f"{'run / rhs':>12}{'run / step':>12}")
    best: dict[str, dict[str, float]] = {}
    for label, runs in results.items():
        first = runs[0]
        for r in runs:
            assert (r["steps"], r["rhs evaluations"]) == (first["steps"], first["rhs evaluations"])
        best[label] = {c: min(r.get(c, np.nan) for r in runs) for c in columns}
        b = best[label]
        print(f"{label:<12}{first['steps']:>7}{first['rhs evaluations']:>7}"
              + "".join(f"{b[c]:>17.0f} ns" if c != "run ns" and c != "run, time only ns" else f"{b[c] / 1e3:>17.1f} us"
                        for c in columns)
              + f"{b['run ns'] / first['rhs evaluations']:>9.1f} ns{b['run ns'] / first['steps']:>9.0f} ns")
    labels = list(best)
    for other in labels[1:]:
        ratios = ", ".join(f"{c[:-3]} {best[labels[0]][c] / best[other][c]:.2f}" for c in columns
                           if np.isfinite(best[labels[0]][c] / best[other][c]))
        print(f"{labels[0]} / {other}: {ratios}")


if __name__ == "__main__":
    main()
