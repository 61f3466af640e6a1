"""What every controller shares: its ports (the control error in, the drive command
``voltage_cmd_v`` out, a sample clock as its time event) and its command limit, the
amplifier's input range."""

from __future__ import annotations

from typing import TYPE_CHECKING

from edmsim.components.amplifier import input_range_v
from edmsim.components.base import Component, Guard, Input, Mode, Signal, State

if TYPE_CHECKING:  # pragma: no cover
    from collections.abc import Callable, Mapping

    from edmsim.config.blocks import SystemParams

COMMAND_LIMIT = ("saturation_on", "command_limit_v")
"""The last two parameter slots of every controller: the limit on, and its value (V)."""


def command_limit(params: SystemParams) -> dict[str, float]:
    """The slots of :data:`COMMAND_LIMIT`: on while the amplifier's rail is, at its input
    range (rail plus dead band), the largest command that still changes the motor voltage."""
    return {"saturation_on": float(params.saturation.enabled), "command_limit_v": input_range_v(params)}


def controller_component(
    module: str,
    *,
    params: tuple[str, ...],
    pack: Callable[[SystemParams], Mapping[str, float]],
    memory: tuple[str, ...],
    inputs: tuple[str, ...] = ("control_error_m",),
    feedthrough: tuple[str, ...] | None = None,
    states: tuple[State, ...] = (),
    modes: tuple[Mode, ...] = (),
    guards: tuple[Guard, ...] = (),
    signals: tuple[Signal, ...] = (),
) -> Component:
    """The component of the controller in ``module`` (named as the module): the wires
    ``inputs`` in (each fed through unless ``feedthrough`` names fewer), ``voltage_cmd_v``
    out, and the sample clock's time event (``memory`` starts with ``next_event_s``)."""
    return Component(
        name=module.rpartition(".")[2], module=module, params=params,
        pack=pack, states=states, modes=modes, guards=guards, memory=memory, time_event=True,
        inputs=tuple(Input(wire) for wire in inputs), feedthrough=inputs if feedthrough is None else feedthrough,
        outputs=("voltage_cmd_v",), signals=signals,
    )
