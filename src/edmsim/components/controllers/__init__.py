"""Controllers: each is its own module with its ``KIND``, its parameter block (``Params``)
and its component (``COMPONENT``), registered here by naming the module once."""

from __future__ import annotations

from types import ModuleType

from edmsim.components.base import registry
from edmsim.components.controllers import compensated_pid, fuzzy, pid, self_tuning, sliding_mode

CONTROLLERS: dict[str, ModuleType] = registry(pid, sliding_mode, compensated_pid, fuzzy, self_tuning)
"""The controller kinds (``controller.kind``) and their modules, in the order of choices and tables."""


def controller_label(kind: str) -> str:
    """The name of controller ``kind`` in titles and tables: its module's ``LABEL``, else the kind in words."""
    return str(getattr(CONTROLLERS.get(kind), "LABEL", kind.replace("_", " ")))
