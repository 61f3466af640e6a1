"""EDM process models: the averaged process of eqs. (5)-(7) (``average``) and the
pulse-level process (``pulse``). Each is its own module with its ``KIND`` and its component
(``COMPONENT``), registered here by naming the module once."""

from __future__ import annotations

from types import ModuleType

from edmsim.components.base import registry
from edmsim.components.process import average, pulse

PROCESS_MODELS: dict[str, ModuleType] = registry(average, pulse)
"""The EDM process models (``process.model``) and their modules."""
