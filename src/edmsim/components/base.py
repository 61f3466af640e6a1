"""What a component declares: its parameters, states, modes, guards, memory, time event,
input and output wires and recorded signals, all in one place (like a Drake ``LeafSystem``).

A component is a module of small compiled array functions plus one :class:`Component`
declaration. :mod:`edmsim.engine.system` wires components together by the names of their wires,
generates the flat array layout from the declarations and one specialised kernel per
combination. Each compiled function sees only its own slices of the arrays (``x``, ``m``,
``c``, ``p``: states, modes, memory and parameters, indexed from 0 in declaration order),
then its inputs as scalars in declaration order, then an output array where it has one:

=====================================================  ============================================
``outputs(t, x, m, c, p, *feedthrough) -> tuple``      the output wires (``feedthrough``: the inputs
                                                       they depend on directly, in input order)
``derivatives(t, x, m, c, p, *inputs, dx)``            ``dx/dt`` of every state, in the current modes
``guards(t, x, m, c, p, *inputs, g)``                  switching functions: > 0 inside the mode,
                                                       a crossing below 0 leaves it
``transition(k, t, x, m, c, p, *inputs)``              the mode change (and state resets) of guard k
``sample(t, x, m, c, p, *inputs)``                     the time event; sets the next one in ``c[0]``
``start(x, p, *inputs)``                               the initial state (default: zeros)
``initialise(t, x, m, c, p, *inputs)``                 modes and memory at the start
``record(t, x, m, c, p, *inputs, row)``                the recorded signals, into ``row``
``state_signal(k, v, p) -> float``                     signal k, one that declares its ``state``,
                                                       from that state's value v, as ``record`` does
=====================================================  ============================================

Only the functions a declaration implies are required (``derivatives`` with states,
``guards`` and ``transition`` with guards, ``sample`` with a time event, ``record`` with
signals, ``state_signal`` with a signal that declares its ``state``, ``outputs`` with output
wires); ``start`` and ``initialise`` are optional.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING, Any, overload

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SystemParams

__all__ = ["State", "Mode", "Guard", "Signal", "Input", "Component", "fields_of", "registry", "slots"]


@dataclass(frozen=True)
class State:
    """A continuous state: SI name with its unit, and the scale of its absolute tolerance.
    ``quadrature``: an integral that no derivative reads (an energy account), so that the
    stiff solver's Jacobian leaves its column out (as CVODES treats quadrature variables)."""

    name: str
    description: str
    scale: float = 1.0
    quadrature: bool = False


@dataclass(frozen=True)
class Mode:
    """A discrete mode variable and the names of its values (0, 1, ...)."""

    name: str
    values: tuple[str, ...]


@dataclass(frozen=True)
class Guard:
    """A switching function. ``same_surface``: after its switch the state sits on the same
    surface (a backlash flank, the integrator clamp), so it reads 0 there within rounding.
    ``kink``: the right-hand side is continuous across it (only its slope jumps, as at the
    dead band's edge), so a switch late by dt changes the state by O(dt^2) only, and the
    first true step that crosses it ends the search for its instant."""

    name: str
    description: str
    same_surface: bool = False
    kink: bool = False


@dataclass(frozen=True)
class Signal:
    """A recorded output signal: SI name with its unit, and what it is. ``state``: the one
    state of its component that it reads, in every mode, with the parameters and nothing
    else (no mode, memory, input or other state; empty if it reads more), so that a run
    recording only such signals interpolates only their states and skips ``record`` for
    the component's ``state_signal``."""

    name: str
    description: str
    state: str = ""


@dataclass(frozen=True)
class Input:
    """An input wire. ``default``: its value when no component provides it (None: required)."""

    name: str
    default: float | None = None


@dataclass(frozen=True)
class Component:
    """The declaration of one component (see the module docstring for its functions).

    ``pack(params)`` gives the component's parameter slots by name, ``{name: value}``, with
    the names of ``params`` in their order; :meth:`packed` refuses any other names or order."""

    name: str
    module: str
    params: tuple[str, ...] = ()
    pack: Callable[[SystemParams], Mapping[str, float]] = field(default=lambda params: {}, repr=False)
    states: tuple[State, ...] = ()
    modes: tuple[Mode, ...] = ()
    guards: tuple[Guard, ...] = ()
    memory: tuple[str, ...] = ()
    time_event: bool = False
    inputs: tuple[Input, ...] = ()
    feedthrough: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    signals: tuple[Signal, ...] = ()

    def __post_init__(self) -> None:
        inputs = [i.name for i in self.inputs]
        unknown = [name for name in self.feedthrough if name not in inputs]
        if unknown:
            raise ValueError(f"component {self.name!r}: feedthrough {unknown} are not among its inputs {inputs}.")
        for kind, names in (
            ("params", self.params), ("states", [s.name for s in self.states]), ("modes", [m.name for m in self.modes]),
            ("guards", [g.name for g in self.guards]), ("memory", self.memory), ("inputs", inputs),
            ("outputs", self.outputs), ("signals", [s.name for s in self.signals]),
        ):
            if len(set(names)) != len(names):
                raise ValueError(f"component {self.name!r}: its {kind} repeat a name: {list(names)}.")
        states = [s.name for s in self.states]
        stray = next((s for s in self.signals if s.state and s.state not in states), None)
        if stray is not None:
            raise ValueError(f"component {self.name!r}: signal {stray.name!r} reads state {stray.state!r}, "
                             f"which is not among its states {states}.")
        if self.time_event and (not self.memory or self.memory[0] != "next_event_s"):
            raise ValueError(f"component {self.name!r}: a time event keeps its time in memory slot 0, 'next_event_s'.")

    @property
    def compiled(self) -> ModuleType:
        """The module holding the component's compiled functions."""
        return importlib.import_module(self.module)

    def required_functions(self) -> tuple[str, ...]:
        """The compiled functions this declaration implies."""
        needed = []
        if self.outputs:
            needed.append("outputs")
        if self.states:
            needed.append("derivatives")
        if self.guards:
            needed += ["guards", "transition"]
        if self.time_event:
            needed.append("sample")
        if self.signals:
            needed.append("record")
        if any(s.state for s in self.signals):
            needed.append("state_signal")
        return tuple(needed)

    def signal_states(self) -> tuple[int, ...]:
        """The slot, among the component's states, of the state each signal reads alone (-1
        where it reads more)."""
        states = [s.name for s in self.states]
        return tuple(states.index(s.state) if s.state else -1 for s in self.signals)

    def packed(self, params: SystemParams) -> list[float]:
        """The component's parameter slots for ``params``: the values its ``pack`` gives by
        name, checked name by name against ``self.params`` (the same names, in the same order)."""
        values = self.pack(params)
        names = tuple(values)
        if names != self.params:
            raise ValueError(_pack_mismatch(self.name, names, self.params))
        return [float(v) for v in values.values()]


def _pack_mismatch(component: str, names: tuple[str, ...], declared: tuple[str, ...]) -> str:
    """The one sentence saying how a component's pack (``names``) departs from its ``params``."""
    missing = [n for n in declared if n not in names]
    if missing:
        return f"component {component!r}: its pack gives no value for its param {missing[0]!r}."
    extra = [n for n in names if n not in declared]
    if extra:
        return f"component {component!r}: its pack gives {extra[0]!r}, which is not among its params {list(declared)}."
    slot, name = next((i, n) for i, n in enumerate(names) if n != declared[i])
    return (f"component {component!r}: its pack gives {name!r} in slot {slot}, where its params declare "
            f"{declared[slot]!r}: give the values in the declared order.")


def fields_of(block: object, names: Sequence[str]) -> dict[str, float]:
    """The parameter slots ``names`` of a component whose slots are fields of ``block`` under
    the same names, in that order.

    >>> from types import SimpleNamespace
    >>> fields_of(SimpleNamespace(a_m=1.0, b_s=2.0), ("b_s", "a_m"))
    {'b_s': 2.0, 'a_m': 1.0}
    """
    return {name: getattr(block, name) for name in names}


@overload
def slots(declared: Sequence[Any], name: str, /) -> int: ...
@overload
def slots(declared: Sequence[Any], first: str, second: str, /, *names: str) -> tuple[int, ...]: ...
def slots(declared: Sequence[Any], *names: str) -> tuple[int, ...] | int:
    """Local indices of ``names`` in a declaration (states, signals, params, ...), by name,
    so that a component's index constants can never drift from its declaration.

    >>> slots((State("a_m", "a"), State("b_m", "b")), "b_m", "a_m")
    (1, 0)
    """
    order = [d if isinstance(d, str) else d.name for d in declared]
    missing = [n for n in names if n not in order]
    if missing:
        raise ValueError(f"{missing} are not declared; declared: {order}.")
    indices = tuple(order.index(n) for n in names)
    return indices[0] if len(indices) == 1 else indices


def registry(*modules: ModuleType) -> dict[str, ModuleType]:
    """The modules of one family of plug-ins (controller kinds, process models) by the name
    each declares as its ``KIND``, in the order given: the one list that the configuration,
    the CLI, the app, the docs and the tests read.

    >>> from edmsim.components.process import average, pulse
    >>> list(registry(average, pulse))
    ['average', 'pulse']
    """
    found: dict[str, ModuleType] = {}
    for module in modules:
        kind = getattr(module, "KIND", None)
        if not isinstance(kind, str) or not kind:
            raise ValueError(f"module {module.__name__!r} declares no KIND (its name in the registry).")
        if kind in found:
            raise ValueError(f"modules {found[kind].__name__!r} and {module.__name__!r} both declare KIND = {kind!r}.")
        found[kind] = module
    return found
