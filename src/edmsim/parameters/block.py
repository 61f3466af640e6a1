"""The base of every parameter block: typed, frozen, validated fields whose metadata carries
the rule (``gt``, ``ge``, ``le``, ``choices``) and the field's documentation (its SI unit,
meaning, typical range and the range's source); the controller block's base.

A field is declared with :func:`number`, :func:`switch` or :func:`choice`, so that the
documentation stands next to the rule; :mod:`edmsim.parameters.info` reads it from there for
``help()``, the TOML comments, ``--explain`` and the documentation. A bad value raises
:class:`~edmsim.errors.ParameterError` with one sentence naming the field, the value and what
is allowed; a value outside its typical range warns (:class:`~edmsim.errors.PlausibilityWarning`).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import numbers
from collections.abc import Mapping
from dataclasses import field
from typing import Any, ClassVar, Self, TypedDict

import numpy as np

from edmsim.errors import ParameterError
from edmsim.parameters.info import block_doc, check_plausible, field_info, unknown_path

__all__ = [
    "SAMPLE_PERIOD", "ControllerParams", "FrictionLawParams", "GearLawParams", "NumberDoc", "assumed", "choice",
    "controller_kind", "number", "switch",
]


class NumberDoc(TypedDict):
    """The documentation of a number field, for fields that several blocks share (``number(**doc)``)."""

    unit: str
    meaning: str
    typical: tuple[float, float]
    source: str


def assumed(doc: NumberDoc, path: str, meaning: str) -> NumberDoc:
    """The documentation of a field that stands in for the value of the field at ``path``
    (documented by ``doc``): its unit and typical range, its own ``meaning``, the source ``as path``."""
    return NumberDoc(unit=doc["unit"], meaning=meaning, typical=doc["typical"], source=f"as {path}")


def number(
    *,
    unit: str,
    meaning: str,
    typical: tuple[float, float],
    source: str,
    gt: float | None = None,
    ge: float | None = None,
    le: float | None = None,
    default: Any = dataclasses.MISSING,
) -> Any:
    """A number field: its rule (``gt``, ``ge``, ``le``), its SI ``unit`` as shown (``""`` for a
    dimensionless number), its ``meaning``, its ``typical`` range in SI (inside the rule) and
    the range's ``source`` (a kind of reference, or ``"chosen: why"``)."""
    doc = {"unit": unit, "meaning": meaning, "typical": typical, "source": source}
    return field(default=default, metadata={"gt": gt, "ge": ge, "le": le, "choices": None, **doc})


def switch(*, default: bool, meaning: str, source: str = "a switch, on or off") -> Any:
    """An on/off field (a ``bool``): what it switches on, and where its default comes from."""
    return field(default=default, metadata={"unit": "", "meaning": meaning, "typical": None, "source": source})


def choice(
    *, choices: tuple[str, ...], meaning: str, source: str = "a choice", default: Any = dataclasses.MISSING
) -> Any:
    """A field that takes one of ``choices`` (strings); its ``meaning`` says what each is."""
    return field(default=default, metadata={"choices": choices, "unit": "", "meaning": meaning, "typical": None,
                                            "source": source})


def _describe(meta: Mapping[str, Any]) -> str:
    parts = []
    if meta.get("gt") is not None:
        parts.append(f"> {meta['gt']:g}")
    if meta.get("ge") is not None:
        parts.append(f">= {meta['ge']:g}")
    if meta.get("le") is not None:
        parts.append(f"<= {meta['le']:g}")
    return "a finite number " + " and ".join(parts) if parts else "a finite number"


class _Block:
    """Validation shared by all parameter blocks: types, finiteness and ranges; a value
    outside its typical range (declared with the field) warns, once per field."""

    section: ClassVar[str]
    __dataclass_fields__: ClassVar[dict[str, dataclasses.Field[Any]]]  # every block is a dataclass

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Append each field's meaning, unit, typical range and source (its metadata) to the block's docstring."""
        super().__init_subclass__(**kwargs)
        declared = {  # the dataclass decorator has not run yet: each field is still its Field in the class body
            name: (str(kind), getattr(vars(cls).get(name), "metadata", {}))
            for name, kind in inspect.get_annotations(cls).items()
            if "ClassVar" not in str(kind)
        }
        cls.__doc__ = inspect.cleandoc(cls.__doc__ or "") + block_doc(cls.section, declared)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            name = f"{self.section}.{f.name}"
            meta = f.metadata
            if f.type in ("bool", bool):
                if not isinstance(value, bool):
                    raise ParameterError(f"{name} = {value!r} has the wrong type: expected true or false.")
                continue
            if meta.get("choices") is not None:
                if value not in meta["choices"]:
                    allowed = ", ".join(repr(c) for c in meta["choices"])
                    raise ParameterError(f"{name} = {value!r} is not allowed: choose one of {allowed}.")
                continue
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
                raise ParameterError(f"{name} = {value!r} has the wrong type: expected {_describe(meta)}.")
            whole = f.type in ("int", int)
            try:
                value = float(value)
            except OverflowError:  # an integer beyond the float range
                value = math.inf
            if whole and math.isfinite(value) and value != int(value):
                raise ParameterError(f"{name} = {value!r} is not allowed: it must be a whole number.")
            object.__setattr__(self, f.name, int(value) if whole and math.isfinite(value) else value)
            ok = math.isfinite(value)
            ok = ok and (meta.get("gt") is None or value > meta["gt"])
            ok = ok and (meta.get("ge") is None or value >= meta["ge"])
            ok = ok and (meta.get("le") is None or value <= meta["le"])
            if not ok:
                raise ParameterError(f"{name} = {value!r} is not allowed: it must be {_describe(meta)}.")
        self._check()
        for f in dataclasses.fields(self):
            info = field_info(f"{self.section}.{f.name}", f.metadata)
            if info is not None:
                check_plausible(info, getattr(self, f.name))

    def _check(self) -> None:
        """Cross-field checks of a block (override where needed)."""

    def replace(self, **changes: Any) -> Self:
        """A copy with some fields changed (validated again)."""
        names = [f.name for f in dataclasses.fields(self)]
        for key in changes:
            if key not in names:
                raise unknown_path(f"{self.section}.{key}", [f"{self.section}.{name}" for name in names])
        return dataclasses.replace(self, **changes)


class ControllerParams(_Block):  # not a dataclass: each kind's subclass declares its fields
    """The ``[controller]`` block: each controller kind (``kind = "pid"``, ...) has its own
    block, a subclass defined beside its component in :mod:`edmsim.components.controllers`.

    Every controller acts on an error in metres: ``e = z - z_ref`` in the servo experiment,
    ``e = Kc (Vg - Vref)`` in the EDM loop (``Kc`` in m/V), so one controller tuned on the
    position loop serves both; ``sample_period_s = 0`` runs it continuously, > 0 sampled
    with a zero-order hold.
    """

    section: ClassVar[str] = "controller"
    kind: str
    sample_period_s: float


def controller_kind(kind: str) -> Any:
    """The ``kind`` field of controller ``kind``'s block: the only value it takes is its own."""
    return choice(choices=(kind,), default=kind, meaning="Controller kind; each has its own block of fields")


SAMPLE_PERIOD: NumberDoc = {
    "unit": "s",
    "meaning": "Control period T_s with a zero-order hold; 0 runs the controller continuously",
    "typical": (1e-5, 1e-2),
    "source": "digital servo drives and CNC position loops: 10 µs to 10 ms",
}
"""The documentation of every controller's ``sample_period_s`` (each kind chooses its rule and default)."""


class FrictionLawParams(_Block):  # not a dataclass: each law's subclass declares its fields
    """The ``[friction]`` block: each shaft friction law (``kind = "karnopp"``, the default,
    or ``"lugre"``) has its own block, a subclass defined beside the law in
    :mod:`edmsim.components.friction`. Every law has the switch ``enabled`` (off in the
    linear model) and the steady-state (Stribeck) curve it reaches at constant speed."""

    section: ClassVar[str] = "friction"
    kind: str
    enabled: bool


class GearLawParams(_Block):  # not a dataclass: each law's subclass declares its fields
    """The ``[backlash]`` block: each gear contact law (``kind = "elastic"``, the default, or
    ``"ideal"``) has its own block, a subclass defined beside the law in
    :mod:`edmsim.components.gear`. Every law has the switch ``enabled`` (off: the rigid gear,
    and off in the linear model) and the play's half width ``half_width_rad``."""

    section: ClassVar[str] = "backlash"
    kind: str
    enabled: bool
    half_width_rad: float
