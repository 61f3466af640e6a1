"""One metric path: every metric of a batch variant equals a single run's, bitwise, for every
experiment, model, controller kind and process model, at any duration and output interval,
on both batch paths (the whole trace, and the two streaming passes a run too long to hold
takes), and at one row either side of every multiple of the streaming chunk.

The regression this holds off: servo runs of 4 098 to 5 098 rows (the preset's own 0.5 s
servo among them) had their batch rise and settling times read 0, because the second
streamed piece overwrote the start of a chunk that was then read as the whole trace.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import edmsim
from edmsim import batch
from edmsim.components.controllers import CONTROLLERS
from edmsim.components.process import PROCESS_MODELS
from edmsim.solver.metrics import FLAG_METRICS

COMPOSITIONS = [
    ("open-loop", "pid", "average"),
    *(("servo", kind, "average") for kind in CONTROLLERS),
    *(("edm", kind, process) for kind in CONTROLLERS for process in PROCESS_MODELS),
]
"""Every compiled composition a batch can run: (experiment, controller kind, process model)."""
DURATION_FIELD = {"open-loop": "open_loop_duration_s", "servo": "servo_duration_s", "edm": "edm_duration_s"}


def _params(experiment: str, kind: str, process: str, rows: int, interval_s: float) -> edmsim.SystemParams:
    """The preset with ``rows`` output rows of ``interval_s`` in ``experiment``."""
    return edmsim.lee2016().with_values({
        "controller.kind": kind,
        "process.model": process,
        f"experiment.{DURATION_FIELD[experiment]}": (rows - 1) * interval_s,
        "solver.output_interval_s": interval_s,
    })


def _assert_batch_equals_single(params: edmsim.SystemParams, experiment: str, model: str) -> None:
    """Every metric, the peak command and the step counts of the batch variant are the single run's, to the bit."""
    single = edmsim.simulate(params, experiment, model)
    row = batch.simulate_batch([params], experiment, model).iloc[0]
    assert row["status"] == "success"
    for name, value in single.metrics.items():
        got = row[name]
        if name in FLAG_METRICS:
            assert bool(got) is value, (name, value, got)
        elif value is None:
            assert math.isnan(got), (name, value, got)
        else:
            assert got == value, (name, value, got)  # bitwise: the same float
    assert row["peak_voltage_cmd_v"] == np.max(np.abs(single["voltage_cmd_v"]))
    for name in ("steps", "rejected_steps", "rhs_evaluations", "events"):
        assert row[name] == single.stats[name], name


@pytest.mark.parametrize(("experiment", "kind", "process"), COMPOSITIONS)
@settings(max_examples=6, derandomize=True)
@given(
    model=st.sampled_from(["linear", "nonlinear"]),
    interval_s=st.sampled_from([5e-5, 1e-4, 2e-4]),
    chunk=st.integers(8, 96),
    multiple=st.integers(1, 5),
    offset=st.sampled_from([-1, 0, 1]),
    stream=st.booleans(),
)
def test_batch_metrics_equal_the_single_run_on_both_paths_around_every_chunk_multiple(
    experiment: str, kind: str, process: str, model: str, interval_s: float, chunk: int, multiple: int, offset: int,
    stream: bool,
) -> None:
    """``stream`` forces the two streaming passes (no run holds its trace); the run has one
    row more, one fewer or exactly a multiple of the chunk (plus the row at t = 0)."""
    rows = multiple * chunk + offset + 1
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(batch, "CHUNK_ROWS", chunk)
        patch.setattr(batch, "TRACE_ROWS", 0 if stream else batch.TRACE_ROWS)
        _assert_batch_equals_single(_params(experiment, kind, process, rows, interval_s), experiment, model)


@pytest.mark.parametrize("rows", [4097, 5001, 5099])
def test_the_preset_servo_rows_that_read_zero_rise_time_now_equal_the_single_run(rows: int) -> None:
    """The reported window (4 501 to 5 001 rows at 0.1 ms) and its edges, with the shipped chunk sizes."""
    params = _params("servo", "pid", "average", rows, 1e-4)
    _assert_batch_equals_single(params, "servo", "nonlinear")
    assert batch.simulate_batch([params], "servo").loc[0, "rise_time_s"] > 0.0


@pytest.mark.parametrize("offset", [-1, 0, 1])
def test_a_run_longer_than_a_trace_streams_with_the_shipped_chunk_and_equals_the_single_run(offset: int) -> None:
    """Past ``TRACE_ROWS`` a variant streams in ``CHUNK_ROWS`` pieces: one row around the 17th multiple."""
    rows = 17 * batch.CHUNK_ROWS + offset + 1
    assert rows > batch.TRACE_ROWS, "precondition: the streaming path"
    _assert_batch_equals_single(_params("servo", "pid", "average", rows, 5e-6), "servo", "nonlinear")
