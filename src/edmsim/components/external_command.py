"""A voltage command set from outside the model (a Python controller or an RL agent), held
between calls of :class:`edmsim.Stepper`: the input of the stepping API."""

from __future__ import annotations

from typing import TYPE_CHECKING

from edmsim.compiler.jit import jit
from edmsim.components.base import Component

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SystemParams


def pack(params: SystemParams) -> dict[str, float]:
    return {"command_v": 0.0}


COMPONENT = Component(
    name="external_command",
    module=__name__,
    params=("command_v",),
    pack=pack,
    outputs=("voltage_cmd_v",),
)


@jit
def outputs(t, x, m, c, p):
    """The command the caller set, held (zero-order hold)."""
    return (p[0],)
