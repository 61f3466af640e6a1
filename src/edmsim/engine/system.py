"""Assemble components into one system: wire them by name, generate the flat array layout
from their declarations, and build one specialised compiled kernel per combination.

For each combination :class:`System` writes a Python module into the kernel cache folder
(:mod:`edmsim.compiler.kernel_cache`: ``$EDMSIM_CACHE_DIR``, else ``$XDG_CACHE_HOME/edmsim`` or
``~/.cache/edmsim``): the model functions of :mod:`edmsim.solver.model` as straight-line
calls into the components, each on its own slices of the arrays, followed by the source of
the generic integrator :mod:`edmsim.solver.hybrid`. Its name is the hash of every source
file it compiles (the components, the integrator, the metrics) and of its text, so numba's
disk cache serves a warm start and an edited component gets a fresh kernel, never a stale one.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from edmsim.compiler.cache_folder import kernel_cache_dir
from edmsim.compiler.kernel_cache import load_module
from edmsim.components.base import Component, Guard
from edmsim.engine.session import RunSession
from edmsim.solver import status as S

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SolverParams, SystemParams

__all__ = ["System", "KernelRun", "WiringError", "instance", "kernel_cache_dir"]

_PACKAGE = Path(__file__).resolve().parent.parent
_TEMPLATE = _PACKAGE / "solver" / "hybrid.py"


class WiringError(ValueError):
    """Components that cannot be wired into one system (a missing or doubled wire, a loop)."""


def _template_source() -> str:
    """The integrator's source without its placeholder model import."""
    lines, keep = [], True
    for line in _TEMPLATE.read_text(encoding="utf-8").splitlines():
        if line.strip() == "# <model>":
            keep = False
        elif line.strip() == "# </model>":
            keep = True
        elif keep:
            if line.startswith(("from .", "from __future__")):
                continue
            lines.append(line)
    return "\n".join(lines) + "\n"


def _literal(value: float) -> str:
    if math.isinf(value):
        return "math.inf" if value > 0 else "-math.inf"
    return repr(float(value))


@dataclass(frozen=True)
class _Slices:
    """Where one component's parts sit in the system's flat arrays."""

    x: tuple[int, int]
    mode: tuple[int, int]
    mem: tuple[int, int]
    p: tuple[int, int]
    guards: tuple[int, int]
    signals: tuple[int, int]


@dataclass(frozen=True)
class KernelRun:
    """Raw kernel output: the recorded signals ``names``, final state, statistics and status.

    ``out`` (rows, len(names)) is stored column-major, so that :meth:`column` is a
    contiguous view."""

    system: System
    names: tuple[str, ...]
    out: np.ndarray
    x_end: np.ndarray
    stats: dict[str, int]
    status: int

    @property
    def message(self) -> str:
        """The solver status in words (what went wrong and what to try)."""
        return S.STATUS_MESSAGES[self.status]

    def column(self, name: str) -> np.ndarray:
        """One recorded signal (a view)."""
        if name not in self.names:
            raise KeyError(f"no signal {name!r} was recorded; recorded: {', '.join(self.names)}")
        return self.out[:, self.names.index(name)]


def _index(names: tuple[str, ...], name: str, what: str) -> int:
    """The position of ``name`` in ``names``, or a KeyError that names ``what`` it is and the choices."""
    try:
        return names.index(name)
    except ValueError:
        raise KeyError(f"no {what} {name!r}; available: {', '.join(names)}") from None


class System:
    """Components wired by the names of their wires, in evaluation order.

    Every output wire has one provider; every input without a default needs one. Outputs
    are evaluated in the order of their direct feedthrough, so a loop of feedthrough
    (an algebraic loop) is refused.
    """

    def __init__(self, components: Sequence[Component]) -> None:
        self.components: tuple[Component, ...] = self._ordered(tuple(components))
        self.slices: dict[str, _Slices] = {}
        counts = dict.fromkeys(("x", "mode", "mem", "p", "guards", "signals"), 0)
        counts["signals"] = 1  # column 0 is time
        for c in self.components:
            sizes = {
                "x": len(c.states), "mode": len(c.modes), "mem": len(c.memory), "p": len(c.params),
                "guards": len(c.guards), "signals": len(c.signals),
            }
            self.slices[c.name] = _Slices(**{k: (counts[k], counts[k] + n) for k, n in sizes.items()})
            for k, n in sizes.items():
                counts[k] += n
        self.n_states, self.n_modes, self.n_memory = counts["x"], counts["mode"], counts["mem"]
        self.n_params, self.n_guards, self.n_signals = counts["p"], counts["guards"], counts["signals"]
        self.wires = tuple(w for c in self.components for w in c.outputs)
        self.state_names = tuple(s.name for c in self.components for s in c.states)
        self.state_scales = np.array([s.scale for c in self.components for s in c.states])
        self.signal_names = ("time_s", *(s.name for c in self.components for s in c.signals))
        self.signal_descriptions = ("time", *(s.description for c in self.components for s in c.signals))
        self.param_names = tuple(f"{c.name}.{name}" for c in self.components for name in c.params)
        self.guard_list: tuple[Guard, ...] = tuple(g for c in self.components for g in c.guards)
        self.mode_names = tuple(m.name for c in self.components for m in c.modes)
        for kind, names in (("state", self.state_names), ("signal", self.signal_names), ("mode", self.mode_names)):
            if len(set(names)) != len(names):
                doubled = sorted({n for n in names if names.count(n) > 1})
                raise WiringError(f"two components declare the {kind} names {doubled}.")

    def __repr__(self) -> str:
        return f"System({', '.join(c.name for c in self.components)})"

    @staticmethod
    def _ordered(components: tuple[Component, ...]) -> tuple[Component, ...]:
        providers: dict[str, Component] = {}
        for c in components:
            for wire in c.outputs:
                if wire in providers:
                    raise WiringError(f"wire {wire!r} is an output of both {providers[wire].name!r} and {c.name!r}.")
                providers[wire] = c
        for c in components:
            for i in c.inputs:
                if i.name not in providers and i.default is None:
                    raise WiringError(f"component {c.name!r} needs the wire {i.name!r}, which no component provides.")
        ordered: list[Component] = []
        pending = list(components)
        while pending:
            ready = [
                c for c in pending
                if all(providers[w] in ordered or providers[w] is c for w in c.feedthrough if w in providers)
            ]
            if not ready:
                names = ", ".join(c.name for c in pending)
                raise WiringError(f"the feedthrough of {names} forms an algebraic loop.")
            ordered.append(ready[0])
            pending.remove(ready[0])
        return tuple(ordered)

    # --- names to indices -------------------------------------------------------------------------
    def signal_index(self, name: str) -> int:
        """Column of signal ``name`` in the output rows."""
        return _index(self.signal_names, name, "signal")

    def state_index(self, name: str) -> int:
        """Slot of state ``name``."""
        return _index(self.state_names, name, "state")

    def param_index(self, name: str) -> int:
        """Slot of parameter ``component.name``."""
        return _index(self.param_names, name, "parameter")

    def mode_index(self, name: str) -> int:
        """Slot of mode variable ``name``."""
        return _index(self.mode_names, name, "mode")

    def guard_index(self, name: str) -> int:
        """Slot of guard ``name``."""
        return _index(tuple(g.name for g in self.guard_list), name, "guard")

    # --- parameters and start ---------------------------------------------------------------------
    def pack(self, params: SystemParams) -> np.ndarray:
        """The system's parameter vector (every component's slots, in order)."""
        return np.array([v for c in self.components for v in c.packed(params)], dtype=float)

    def initial_state(self, p: np.ndarray) -> np.ndarray:
        """The state at t = 0: zeros, then each component's ``start`` in evaluation order."""
        x = np.zeros(self.n_states)
        self.module.initial_state(x, np.zeros(max(self.n_modes, 1), np.int64), np.zeros(max(self.n_memory, 1)), p)
        return x

    def atol(self, solver: SolverParams) -> np.ndarray:
        """Absolute tolerance per state: ``solver.atol`` times the state's declared scale."""
        return solver.atol * self.state_scales

    # --- running ----------------------------------------------------------------------------------
    def run(
        self, p: np.ndarray, duration_s: float, solver: SolverParams, x0: np.ndarray | None = None, *,
        signals: Sequence[str] | None = None, progress: bool = False,
    ) -> KernelRun:
        """Integrate from ``x0`` (default :meth:`initial_state`) for ``duration_s``, recording
        ``signals`` (default: all, in the order of :attr:`signal_names`), in a
        :class:`~edmsim.engine.session.RunSession`. With ``progress`` a bar on stderr shows
        the simulated time once the run has taken 2 s; the run goes in pieces of output rows
        then, with exactly the steps of one call."""
        session = RunSession(self, p, solver, signals=signals)
        x0 = self.initial_state(p) if x0 is None else np.asarray(x0, dtype=float)
        # a row per signal (the kernel writes every column, NaN if failed): transposed, a column-major table
        out = np.empty((session.sel.size, self.module.output_rows(duration_s, solver.output_interval_s)))
        if progress:
            status = _run_in_pieces(session, x0, duration_s, out)
        else:
            status = session.integrate(duration_s, out, x0)
        stats_by_name = dict(zip(S.STATS_NAMES, (int(s) for s in session.stats), strict=True))
        return KernelRun(self, session.signal_names, out.T, session.work[0].copy(), stats_by_name, status)

    # --- the generated module ---------------------------------------------------------------------
    @cached_property
    def module(self) -> ModuleType:
        """The compiled system: the generated module, written into the kernel cache (see
        :func:`~edmsim.compiler.kernel_cache.load_module`) and imported."""
        return load_module(self.source())

    def source(self) -> str:
        """The generated module's text (model functions, then the integrator)."""
        return _generate(self) + "\n\n# --- the generic integrator, edmsim/solver/hybrid.py ---\n" + _template_source()


def _identifier(wire: str) -> str:
    """The Python name of ``wire`` in the generated code (an instance's ``x.`` prefix as ``x__``)."""
    return wire.replace(".", "__")


def instance(component: Component, namespace: str, *, connect: Mapping[str, str] | None = None,
             pack: Callable[[SystemParams], Mapping[str, float]] | None = None) -> Component:
    """``component`` as the instance ``namespace`` of it, so that one component can appear
    more than once in a system (two axes from the same parts).

    The instance is named ``namespace.name``; each of its wires, states, modes, guards and
    signals is ``namespace.`` + its own name, so that the instances of one namespace wire to
    each other as the plain components do, and never to another namespace's. ``connect``
    binds an input to a wire outside the namespace instead (input name -> wire name);
    ``pack`` gives the instance its own parameter values (default: the component's).

    >>> from edmsim.components import servo_drive
    >>> x = instance(servo_drive.COMPONENT, "x")
    >>> x.name, x.inputs[0].name, x.outputs[0]
    ('x.servo_drive', 'x.motor_voltage_v', 'x.electrode_position_m')
    """
    if not namespace.isidentifier():
        raise WiringError(f"namespace = {namespace!r} is not allowed: it must be a Python identifier such as 'x_axis'.")
    connect = dict(connect or {})
    unknown = sorted(set(connect) - {i.name for i in component.inputs})
    if unknown:
        raise WiringError(f"connect names {unknown}, which are not inputs of {component.name!r}: "
                          f"{[i.name for i in component.inputs]}.")

    def wire(name: str) -> str:
        return connect.get(name, f"{namespace}.{name}")

    def local(name: str) -> str:
        return f"{namespace}.{name}"

    return dataclasses.replace(
        component,
        name=local(component.name),
        pack=component.pack if pack is None else pack,
        states=tuple(dataclasses.replace(s, name=local(s.name)) for s in component.states),
        modes=tuple(dataclasses.replace(m, name=local(m.name)) for m in component.modes),
        guards=tuple(dataclasses.replace(g, name=local(g.name)) for g in component.guards),
        inputs=tuple(dataclasses.replace(i, name=wire(i.name)) for i in component.inputs),
        feedthrough=tuple(wire(name) for name in component.feedthrough),
        outputs=tuple(local(name) for name in component.outputs),
        signals=tuple(dataclasses.replace(s, name=local(s.name), state=s.state and local(s.state))
                      for s in component.signals),
    )


def _generate(system: System) -> str:
    """The model functions of :mod:`edmsim.solver.model` for ``system``."""
    comps = system.components
    alias = {c.name: f"c{k}" for k, c in enumerate(comps)}
    wires = list(system.wires)
    for c in comps:
        missing = [f for f in c.required_functions() if not hasattr(c.compiled, f)]
        if missing:
            raise WiringError(f"component {c.name!r} declares parts whose functions {missing} {c.module} lacks.")

    def sl(c: Component, part: str, array: str) -> str:
        a, b = getattr(system.slices[c.name], part)
        return f"{array}[{a}:{b}]"

    def head(c: Component) -> str:
        return f"t, {sl(c, 'x', 'x')}, {sl(c, 'mode', 'mode')}, {sl(c, 'mem', 'mem')}, {sl(c, 'p', 'p')}"

    def value(c: Component, wire: str) -> str:
        i = next(i for i in c.inputs if i.name == wire)
        if wire in wires:
            return _identifier(wire)
        assert i.default is not None  # an unwired input without a default is refused at wiring
        return _literal(i.default)

    def inputs(c: Component) -> str:
        return "".join(f", {value(c, i.name)}" for i in c.inputs)

    def state_slot(c: Component, k: int) -> int:
        local = c.signal_states()[k]
        return -1 if local < 0 else system.slices[c.name].x[0] + local

    unpack = f"    {', '.join(map(_identifier, wires))}, = _wires(t, x, mode, mem, p)"
    L: list[str] = [
        f'"""Generated by edmsim.engine.system for {system!r}; do not edit (it is rebuilt from its sources)."""',
        "",
        "import math",
        "",
        "from edmsim.compiler.jit import inline, jit",
    ]
    L += [f"import {c.module} as {alias[c.name]}" for c in comps]
    L += [
        "",
        f"N_STATES = {system.n_states}",
        f"N_MODES = {system.n_modes}",
        f"N_MEMORY = {system.n_memory}",
        f"N_GUARDS = {system.n_guards}",
        f"N_SIGNALS = {system.n_signals}",
        f"N_PARAMS = {system.n_params}",
        f"GUARD_KINK = ({''.join(f'{int(g.kink)}, ' for g in system.guard_list) or '0,'})",
        f"QUADRATURE = ({''.join(f'{int(s.quadrature)}, ' for c in comps for s in c.states) or '0,'})",
        f"N_QUADRATURES = {sum(s.quadrature for c in comps for s in c.states)}",
        f"STATE_SIGNAL = (1, {''.join(f'{int(bool(s.state))}, ' for c in comps for s in c.signals)})",
        f"SIGNAL_STATE = (-1, {''.join(f'{state_slot(c, k)}, ' for c in comps for k in range(len(c.signals)))})",
        "",
    ]
    for c in comps:
        s = system.slices[c.name]
        L.append(f"# {c.name}: x{list(s.x)} mode{list(s.mode)} mem{list(s.mem)} p{list(s.p)} "
                 f"guards{list(s.guards)} signals{list(s.signals)}")
    # wires
    L += ["", "", "@inline", "def _wires(t, x, mode, mem, p):", '    """Every output wire, in evaluation order."""']
    for c in comps:
        if c.outputs:
            feed = "".join(f", {value(c, w)}" for w in (i.name for i in c.inputs) if w in c.feedthrough)
            L.append(f"    {', '.join(map(_identifier, c.outputs))}, = {alias[c.name]}.outputs({head(c)}{feed})")
    L.append(f"    return ({', '.join(map(_identifier, wires))},)")
    # derivatives, guards, and both at one point (the end of every step) on one evaluation of the wires
    derivatives = [
        f"    {alias[c.name]}.derivatives({head(c)}{inputs(c)}, {sl(c, 'x', 'dx')})" for c in comps if c.states
    ]
    guards = [f"    {alias[c.name]}.guards({head(c)}{inputs(c)}, {sl(c, 'guards', 'g')})" for c in comps if c.guards]
    L += ["", "", "@jit", "def rhs(t, x, mode, mem, p, dx):", unpack, *derivatives]
    L += ["", "", "@jit", "def guards(t, x, mode, mem, p, g):", unpack, *guards]
    L += ["", "", "@jit", "def rhs_guards(t, x, mode, mem, p, dx, g):", unpack, *derivatives, *guards]
    # transitions
    L += ["", "", "@jit", "def transition(k, t, x, mode, mem, p):", unpack]
    first = True
    for c in comps:
        if c.guards:
            a, b = system.slices[c.name].guards
            L.append(f"    {'if' if first else 'elif'} k < {b}:")
            L.append(f"        {alias[c.name]}.transition(k - {a}, {head(c)}{inputs(c)})")
            first = False
    if first:
        L.append("    pass")
    # time events
    timed = [c for c in comps if c.time_event]
    L += ["", "", "@jit", "def next_event_s(mem):"]
    L.append(f"    return min(math.inf{''.join(f', mem[{system.slices[c.name].mem[0]}]' for c in timed)})")
    L += ["", "", "@jit", "def sample(t, x, mode, mem, p):", unpack]
    for c in timed:
        L.append(f"    if t >= mem[{system.slices[c.name].mem[0]}] * (1.0 - 1e-13):")
        L.append(f"        {alias[c.name]}.sample({head(c)}{inputs(c)})")
    if not timed:
        L.append("    pass")
    # start: states, then modes and memory
    L += ["", "", "@jit", "def initial_state(x, mode, mem, p):", "    t = 0.0"]
    for c in comps:
        if hasattr(c.compiled, "start"):
            L.append(unpack)
            L.append(f"    {alias[c.name]}.start({sl(c, 'x', 'x')}, {sl(c, 'p', 'p')}{inputs(c)})")
    L += ["", "", "@jit", "def initialise(t, x, mode, mem, p):"]
    body = []
    for c in comps:
        if hasattr(c.compiled, "initialise"):
            body += [unpack, f"    {alias[c.name]}.initialise({head(c)}{inputs(c)})"]
    L += body or ["    pass"]
    # recorded signals
    L += ["", "", "@inline", "def record(t, x, mode, mem, p, out, row):", unpack, "    out[row, 0] = t"]
    for c in comps:
        if c.signals:
            a, b = system.slices[c.name].signals
            L.append(f"    {alias[c.name]}.record({head(c)}{inputs(c)}, out[row, {a}:{b}])")
    L += ["", "", "@inline", "def state_signal(k, v, p):",
          '    """Signal column k, one of STATE_SIGNAL, from the value v of the state SIGNAL_STATE[k] (time: t)."""',
          "    if k == 0:", "        return v"]
    for c in comps:
        if any(s.state for s in c.signals):
            a, b = system.slices[c.name].signals
            L.append(f"    if k < {b}:")
            L.append(f"        return {alias[c.name]}.state_signal(k - {a}, v, {sl(c, 'p', 'p')})")
    L.append("    return math.nan  # not reached: STATE_SIGNAL[k] is 0")
    return "\n".join(L) + "\n"


def _run_in_pieces(session: RunSession, x0: np.ndarray, duration_s: float, out: np.ndarray) -> int:
    """:meth:`System.run` in pieces of output rows behind a progress bar; the status code."""
    from tqdm import tqdm

    if not session.start(x0, first_step_s=min(1e-7, duration_s)):
        out[:] = np.nan
        return S.STATUS_TOO_MANY_EVENTS
    session.emit(out, 0)
    n_out = out.shape[1]
    piece = max(4096, n_out // 200)
    bar = None  # started after the first piece, so that compiling the kernel is not counted
    try:
        while session.rows < n_out:
            t = session.time_s
            status, _ = session.advance(duration_s, out, session.rows, n_out - session.rows, row_budget=piece)
            if status != S.STATUS_OK:
                return status
            if bar is None:
                bar = tqdm(total=duration_s, unit="s", unit_scale=True, desc="simulated", delay=2.0, leave=False)
            bar.update(session.time_s - t)
    finally:
        if bar is not None:
            bar.close()
    return S.STATUS_OK
