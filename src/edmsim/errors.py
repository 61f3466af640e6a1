"""The errors and warnings edmsim raises: a leaf that every layer may import.

Each message is one sentence that names the field or the run, the value and what is allowed.
"""

from __future__ import annotations

__all__ = ["ParameterError", "PlausibilityWarning", "SimulationError"]


class ParameterError(ValueError):
    """A parameter value, type or key that is not allowed (one sentence, names the field)."""


class PlausibilityWarning(UserWarning):
    """A parameter value outside its typical range: allowed, and the run goes on.

    Each field warns at most once per process (the first implausible value it gets), so a
    sweep or a tuning run over a wide range prints one line per field, not one per point.
    Silence it with ``warnings.simplefilter("ignore", PlausibilityWarning)``.
    """


class SimulationError(RuntimeError):
    """The solver could not finish a run; the message says what to change."""
