"""Batch runs: many parameter variants of one experiment in one compiled call, parallel
over the cores.

Each variant goes through the same compiled integrator and metrics function as
:func:`edmsim.simulate`: a run of up to :data:`TRACE_ROWS` output rows is integrated into a
whole trace and measured by :func:`edmsim.solver.metrics.step_metrics_kernel`, as a single run is;
a longer one is integrated twice, :data:`CHUNK_ROWS` rows at a time, feeding the same two
metric passes row by row, so that memory does not grow with the trace length. Only the
metrics are kept. ``tests/test_batch_equals_single.py`` holds every metric of both paths
equal to a single run's.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np
import pandas as pd
from numba import get_num_threads

from edmsim.config.blocks import SystemParams
from edmsim.errors import ParameterError
from edmsim.simulation.experiments import Model, experiment_spec, system_of
from edmsim.solver import status as S
from edmsim.solver.metrics import FLAG_METRICS, N_METRICS, SETTLING_BAND, metric_names

__all__ = ["simulate_batch", "STATS_COLUMNS"]

STATS_COLUMNS = S.STATS_NAMES
"""The solver statistics columns of a batch table, one count per variant."""
TRACE_ROWS = 1 << 16
"""A variant of at most this many output rows holds its whole trace (the five signals the metrics need: 2.6 MB
per core)."""
CHUNK_ROWS = 4096
"""A longer variant holds this many output rows at a time (plus one step's worth)."""


def _metric_signals(tracked: str, velocity: str) -> tuple[str, ...]:
    """The signals a batch records, in the kernel's order: time, the three the metrics read, the peak's."""
    return ("time_s", tracked, velocity, "short_circuit_time_s", "voltage_cmd_v")


def simulate_batch(
    variants: Sequence[SystemParams], experiment: str = "servo", model: Model = "nonlinear"
) -> pd.DataFrame:
    """Run every variant; one row per variant, in order: metrics, ``peak_voltage_cmd_v``
    (the largest command magnitude), solver statistics and ``status`` ("success" or the
    solver's message). All variants share one solver setting and controller kind."""
    if isinstance(variants, (SystemParams, str, bytes, Mapping)) or not isinstance(variants, Iterable):
        raise ParameterError(f"variants = {variants!r:.80} has the wrong type: expected a list of SystemParams.")
    variants = list(variants)
    for i, v in enumerate(variants):
        if not isinstance(v, SystemParams):
            raise ParameterError(f"variants[{i}] = {v!r:.80} has the wrong type: expected a SystemParams.")
    if not isinstance(experiment, str):
        raise ParameterError(f"experiment = {experiment!r} has the wrong type: expected a name such as 'servo'.")
    spec = experiment_spec(experiment)
    runs = [v.model(model) for v in variants]
    if not runs:
        raise ParameterError("variants = [] is not allowed: give at least one parameter set.")
    solver = runs[0].solver
    if any(r.solver != solver for r in runs):
        raise ParameterError("solver settings differ between variants: a batch shares one [solver] block.")
    kinds = {r.controller.kind for r in runs}
    if len(kinds) > 1:
        raise ParameterError(
            f"controller kinds {sorted(kinds)} differ between variants: a batch shares one controller kind."
        )
    laws = {r.friction.kind for r in runs}
    if len(laws) > 1:
        raise ParameterError(
            f"friction laws {sorted(laws)} differ between variants: a batch shares one friction.kind."
        )
    compositions = {(r.process.model, r.motions.any_enabled) for r in runs}
    if len(compositions) > 1:
        raise ParameterError(
            f"process models and servo motions {sorted(compositions)} differ between variants: a batch shares one "
            "process.model and one set of motions switched on."
        )
    system = system_of(runs[0], experiment)
    p = np.stack([system.pack(r) for r in runs])
    x0 = np.stack([system.initial_state(row) for row in p])
    n = len(runs)
    metrics = np.empty((n, N_METRICS))
    peaks = np.empty(n)
    stats = np.zeros((n, S.N_STATS), dtype=np.int64)
    status = np.zeros(n, dtype=np.int64)
    system.module.integrate_batch(
        p,
        x0,
        np.array([spec.duration_s(r) for r in runs]),
        solver.output_interval_s,
        solver.rtol,
        system.atol(solver),
        solver.max_step_s,
        int(solver.max_steps),
        S.METHODS[solver.method],
        np.array([system.signal_index(name) for name in _metric_signals(spec.tracked, spec.velocity)]),
        np.array([spec.initial(r) for r in runs]),
        np.array([spec.reference(r) for r in runs]),
        np.array([SETTLING_BAND * spec.scale(r) for r in runs]),
        np.array([np.nan if spec.level is None else spec.level(r) for r in runs]),
        0.25,
        TRACE_ROWS,
        CHUNK_ROWS,
        get_num_threads(),
        metrics,
        peaks,
        stats,
        status,
    )
    names = list(metric_names(spec.tracked_unit, spec.velocity_unit))
    table = pd.DataFrame(metrics, columns=names)
    for flag in FLAG_METRICS:
        column = pd.array(table[flag].to_numpy() > 0.5, dtype="boolean")
        column[status != S.STATUS_OK] = pd.NA  # a failed run has no verdict
        table[flag] = column
    table["peak_voltage_cmd_v"] = peaks
    for k, name in enumerate(STATS_COLUMNS):
        table[name] = stats[:, k]
    messages = [S.STATUS_MESSAGES[int(s)] for s in status]
    for row in np.flatnonzero((status == S.STATUS_OK) & np.isinf(metrics).any(axis=1)):
        bad = [f"{names[k]} = {metrics[row, k]:g}" for k in np.flatnonzero(np.isinf(metrics[row]))]
        messages[row] = (
            f"non-finite result: {', '.join(bad)} (a run must end with finite metrics; check the parameters)"
        )
    table["status"] = messages
    return table if spec.level is not None else table.drop(columns="time_to_level_s")
