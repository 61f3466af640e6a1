"""Controllers: each is its own module with its parameter block (``Params``) and its
component (``COMPONENT``), registered here under its ``kind`` with one line."""

from __future__ import annotations

from types import ModuleType

from edmsim.components.controllers import compensated_pid, fuzzy, pid, self_tuning, sliding_mode

CONTROLLERS: dict[str, ModuleType] = {
    "pid": pid,
    "sliding_mode": sliding_mode,
    "compensated_pid": compensated_pid,
    "fuzzy": fuzzy,
    "self_tuning": self_tuning,
}


def controller_label(kind: str) -> str:
    """The name of controller ``kind`` in titles and tables: its module's ``LABEL``, else the kind in words."""
    return str(getattr(CONTROLLERS.get(kind), "LABEL", kind.replace("_", " ")))
