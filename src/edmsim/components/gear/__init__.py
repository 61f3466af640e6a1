"""Gear contact laws: each is its own module, registered here under its ``kind`` with one
line naming the module (its ``KIND``), as the friction laws are. ``[backlash] kind`` picks one
(default ``"elastic"``); ``backlash.enabled = false`` is the rigid gear (no play).

A law module declares

* ``Params``: its ``[backlash]`` block (a :class:`~edmsim.parameters.block.GearLawParams`
  subclass: its fields with their rules, ``kind``, ``enabled`` and ``half_width_rad`` among them);
* ``body_contact(block)``: the gear slots of the servo drive, ``(backlash on, b, k, c, rigid
  contact)``. Both laws' modes (the gap, a loaded or unloaded flank) are the drive's: a contact
  couples the motor's and the screw's states, and the rigid one resets both speeds at an
  impact and holds them equal, which only the mechanical body can do (see
  :mod:`edmsim.components.gear.ideal`).
"""

from __future__ import annotations

from types import ModuleType

from edmsim.components.base import registry
from edmsim.components.gear import elastic, ideal

GEAR_LAWS: dict[str, ModuleType] = registry(elastic, ideal)
"""The gear contact laws by ``backlash.kind``; the first is the default."""
