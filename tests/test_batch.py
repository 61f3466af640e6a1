"""The batch API: each variant equals a single run to the bit; failures are a status."""

from __future__ import annotations

import math

import numpy as np
import pytest

import edmsim
from edmsim import batch
from edmsim.simulation.batch import simulate_batch


def _same(single: float | bool | None, batch: object) -> bool:
    if single is None:
        return bool(np.isnan(batch))  # type: ignore[arg-type]
    return single == batch


@pytest.mark.parametrize("experiment", ["open-loop", "servo", "edm"])
@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_every_batch_variant_is_bitwise_identical_to_a_single_run(experiment: str, model: str) -> None:
    base = edmsim.lee2016().with_values(
        {"experiment.servo_duration_s": 0.1, "experiment.edm_duration_s": 0.1, "solver.output_interval_s": 1e-4}
    )
    variants = [
        base.with_values({"controller.kp_v_per_m": kp, "friction.coulomb_torque_nm": tc})
        for kp, tc in [(1.5e5, 1e-3), (2e5, 2e-3), (3e5, 0.0)]
    ]
    table = simulate_batch(variants, experiment, model)
    for k, params in enumerate(variants):
        single = edmsim.simulate(params, experiment, model)
        assert table.loc[k, "status"] == "success"
        for name, value in single.metrics.items():
            assert _same(value, table.loc[k, name]), (k, name, value, table.loc[k, name])
        assert table.loc[k, "events"] == single.stats["events"]


def test_a_failed_variant_keeps_its_solver_message_and_no_metrics() -> None:
    base = edmsim.lee2016().with_values({"experiment.servo_duration_s": 0.05, "solver.output_interval_s": 1e-4})
    starved = base.with_values({"solver.max_steps": 20})
    table = simulate_batch([starved, starved], "servo")
    assert (table["status"].str.contains("max_steps")).all()
    assert math.isnan(table.loc[0, "settling_time_s"])


def test_variants_must_share_one_solver_block() -> None:
    base = edmsim.lee2016()
    with pytest.raises(edmsim.ParameterError, match="solver"):
        simulate_batch([base, base.with_values({"solver.rtol": 1e-5})], "servo")


def test_a_run_in_many_chunks_takes_the_steps_of_a_single_run_and_its_metrics_to_the_bit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """25 001 output rows streamed (no trace held), so a batch variant is integrated in 7
    pieces of the shipped chunk (twice): the same steps, evaluations and metrics as one single run."""
    monkeypatch.setattr(batch, "TRACE_ROWS", 0)
    params = edmsim.lee2016().with_values({"solver.output_interval_s": 2e-5})
    single = edmsim.simulate(params, "servo")
    assert len(single.time_s) > 6 * batch.CHUNK_ROWS, "precondition: several chunks"
    table = simulate_batch([params], "servo")
    for name, value in single.metrics.items():
        assert _same(value, table.loc[0, name]), name
    for name in ("steps", "rejected_steps", "rhs_evaluations", "events"):
        assert table.loc[0, name] == single.stats[name], name
    assert table.loc[0, "peak_voltage_cmd_v"] == np.max(np.abs(single["voltage_cmd_v"]))


def test_batch_memory_does_not_grow_with_the_trace_length() -> None:
    """Peak resident memory of a fresh process running two variants with 20 thousand and
    with 2 million output rows each: a full trace would be 2 x 2e6 rows x 8 bytes x the
    system's signals (about 0.7 GB more); the chunked batch holds 4096 rows a variant."""
    import subprocess
    import sys

    code = (
        "import resource, edmsim\n"
        "from edmsim.simulation.batch import simulate_batch\n"
        "p = edmsim.lee2016().with_values({'experiment.servo_duration_s': 2.0, 'solver.output_interval_s': %r})\n"
        "simulate_batch([p, p], 'servo')\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
    )
    peaks = [int(subprocess.run([sys.executable, "-c", code % interval], capture_output=True, text=True, check=True)
                 .stdout.split()[-1]) for interval in (1e-4, 1e-6)]
    assert peaks[1] - peaks[0] < 50_000, peaks  # kB: less than 50 MB more for 100x the rows
