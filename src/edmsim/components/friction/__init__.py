"""Shaft friction laws: each is its own module, registered here under its ``kind`` with one
line naming the module (its ``KIND``), as the controllers are. ``[friction] kind`` picks one (default ``"karnopp"``).

A law module declares

* ``Params``: its ``[friction]`` block (a :class:`~edmsim.parameters.block.FrictionLawParams`
  subclass: its fields with their rules, ``kind`` and ``enabled`` among them);
* ``COMPONENT``: the component wired beside the servo drive when the law has parts of its
  own (states, modes, guards, signals), whose output wire ``friction_torque_nm`` the drive
  adds to the motor shaft's friction; ``None`` for a law the drive's stick-slip modes carry;
* ``body_friction(block)``: the dry friction those stick-slip modes hold, ``(T_C, T_S,
  Stribeck on, omega_s)`` (zeros for a law of its own state: the shaft then has no stuck mode);
* ``steady_state(block)``: its steady-state (Stribeck) curve, which the compensated PID's
  feed-forward and the fits read.
"""

from __future__ import annotations

from types import ModuleType

from edmsim.components.base import Component, registry
from edmsim.components.friction import karnopp, lugre

FRICTION_LAWS: dict[str, ModuleType] = registry(karnopp, lugre)
"""The friction laws by ``friction.kind``; the first is the default."""


def friction_components(kind: str) -> tuple[Component, ...]:
    """The components law ``kind`` adds beside the servo drive (none for Karnopp)."""
    component = FRICTION_LAWS[kind].COMPONENT
    return () if component is None else (component,)
