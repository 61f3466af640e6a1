"""A voltage step on the drive at t = 0: the input of the open-loop experiment (Fig. 9)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from edmsim.compiler.jit import jit
from edmsim.components.base import Component

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SystemParams


def pack(params: SystemParams) -> dict[str, float]:
    return {"open_loop_voltage_v": params.experiment.open_loop_voltage_v}


COMPONENT = Component(
    name="voltage_step",
    module=__name__,
    params=("open_loop_voltage_v",),
    pack=pack,
    outputs=("voltage_cmd_v",),
)


@jit
def outputs(t, x, m, c, p):
    """The step voltage, at every t >= 0."""
    return (p[0],)
