"""The position loop's error, electrode position minus its target (Figs. 10-11)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from edmsim.compiler.jit import inline, jit
from edmsim.components.base import Component, Input, Signal

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SystemParams


def pack(params: SystemParams) -> dict[str, float]:
    return {"servo_target_position_m": params.experiment.servo_target_position_m}


COMPONENT = Component(
    name="position_reference",
    module=__name__,
    params=("servo_target_position_m",),
    pack=pack,
    inputs=(Input("electrode_position_m"),),
    feedthrough=("electrode_position_m",),
    outputs=("control_error_m",),
    signals=(Signal("control_error_m", "controller input error z - z_ref"),),
)


@jit
def outputs(t, x, m, c, p, z):
    """``e = z - z_ref`` in metres."""
    return (z - p[0],)


@inline
def record(t, x, m, c, p, z, row):
    row[0] = z - p[0]
