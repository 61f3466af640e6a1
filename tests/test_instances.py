"""Component instances (issue 18, item 5): one component can appear twice, and two axes of
an X-Y table are wired from the same parts. Two uncoupled axes must each move exactly as
the single-axis servo does, to within the solver's tolerance."""

from __future__ import annotations

import numpy as np
import pytest

from edmsim import lee2016
from edmsim.components import position_reference
from edmsim.engine.system import System, WiringError, instance
from edmsim.simulation.experiments import experiment_spec, simulate

TIGHT = {"solver.rtol": 1e-10, "solver.atol": 1e-12, "experiment.servo_duration_s": 0.1,
         "solver.output_interval_s": 1e-4}


def _axis_parts() -> tuple:
    """The servo experiment's components: the servo drive, its position reference and a PID."""
    return experiment_spec("servo").components("pid", "average", False)


def test_two_uncoupled_axes_each_move_as_the_single_axis_servo_to_within_the_tolerance() -> None:
    params = lee2016().with_values(TIGHT)
    start = params.experiment.initial_electrode_position_m
    y_params = params.with_values({"experiment.servo_target_position_m": start - 60e-6})  # another target for y
    parts = _axis_parts()
    y_parts = [instance(c, "y", pack=(lambda p, c=c: c.pack(y_params)) if c.name == "position_reference" else None)
               for c in parts]
    table = System([*(instance(c, "x") for c in parts), *y_parts])
    run = table.run(table.pack(params), params.experiment.servo_duration_s, params.solver)
    assert run.status == 0
    travel = start - params.experiment.servo_target_position_m
    for axis, own in (("x", params), ("y", y_params)):
        single = simulate(own, "servo").signals["electrode_position_m"]
        both = run.column(f"{axis}.electrode_position_m")
        assert both.shape == single.shape
        # each run is within ~rtol x travel of the truth; the shared step control moves them apart by no more
        assert np.max(np.abs(both - single)) < 100 * 1e-10 * travel
    x_end, y_end = run.column("x.electrode_position_m")[-1], run.column("y.electrode_position_m")[-1]
    assert abs(x_end - y_end) > 30e-6  # the axes went to their own targets


def test_an_instance_names_every_port_state_and_signal_in_its_namespace() -> None:
    x = instance(position_reference.COMPONENT, "x", connect={"electrode_position_m": "table.x_m"})
    assert x.name == "x.position_reference"
    assert [i.name for i in x.inputs] == ["table.x_m"]
    assert x.feedthrough == ("table.x_m",)
    assert x.outputs == ("x.control_error_m",)


def test_one_component_twice_in_one_namespace_is_refused() -> None:
    parts = _axis_parts()
    with pytest.raises(WiringError, match="output of both"):
        System([instance(c, "x") for c in parts] + [instance(parts[0], "x")])


@pytest.mark.parametrize(("namespace", "connect", "message"), [
    ("x axis", None, "must be a Python identifier"),
    ("x", {"no_such_input": "w"}, "not inputs of 'position_reference'"),
])
def test_bad_instances_are_refused_in_one_sentence(namespace: str, connect: dict[str, str] | None,
                                                   message: str) -> None:
    with pytest.raises(WiringError, match=message):
        instance(position_reference.COMPONENT, namespace, connect=connect)
