"""The batch API: each variant equals a single run to the bit; failures are a status."""

from __future__ import annotations

import math

import numpy as np
import pytest

import edmsim
from edmsim.batch import simulate_batch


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
