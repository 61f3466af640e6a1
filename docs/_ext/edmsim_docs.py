"""Sphinx extension: the pages that are generated from edmsim's code at build time.

* ``.. edmsim-component:: MODULE`` - a component's page: its module docstring (the
  equations), its wires, declared states, modes, guards, memory and signals, the parameters
  it reads (found by probing its ``pack`` on the ``lee2016`` preset, so the list cannot drift
  from the code) and its functions' docstrings.
* ``.. edmsim-parameters::`` - every parameter block and field: meaning, SI unit, typical
  range and its source, and the allowed values (all declared in each field's metadata, read
  by :func:`edmsim.parameters.info.field_info`), the ``lee2016`` value and the components that read it.
* ``.. edmsim-api::`` - the API reference of every name in ``edmsim.__all__``.

A component module without a page is a warning, and a page for a module that is no
component an error, so with ``-W`` the build fails until the documentation follows the code.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import importlib
import importlib.util
import inspect
import math
import pkgutil
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.environment import BuildEnvironment
from sphinx.ext.napoleon.docstring import NumpyDocstring
from sphinx.pycode import ModuleAnalyzer
from sphinx.util import logging
from sphinx.util.docstrings import prepare_docstring
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

import edmsim
from edmsim.components.base import Component
from edmsim.components.controllers import CONTROLLERS
from edmsim.config.blocks import BLOCKS, SystemParams, kinds
from edmsim.errors import ParameterError
from edmsim.parameters.block import _describe
from edmsim.parameters.info import ParameterInfo, field_info, format_range
from edmsim.parameters.units import si_unit

logger = logging.getLogger(__name__)

PRESET = "lee2016"


# --- what the code declares --------------------------------------------------------------------
def component_modules() -> dict[str, ModuleType]:
    """Every module under :mod:`edmsim.components` that declares a ``COMPONENT``."""
    import edmsim.components as package

    found = {}
    for info in pkgutil.walk_packages(package.__path__, f"{package.__name__}."):
        module = importlib.import_module(info.name)
        if isinstance(getattr(module, "COMPONENT", None), Component):
            found[info.name] = module
    return found


def controller_kind(module: ModuleType) -> str | None:
    """The ``controller.kind`` a module is registered under, or None for other components."""
    return next((kind for kind, registered in CONTROLLERS.items() if registered is module), None)


def friction_law(module: ModuleType) -> str | None:
    """The ``friction.kind`` a module is registered under, or None for other components."""
    return next((kind for kind, registered in kinds("friction").items() if registered is module), None)


def preset_for(module: ModuleType) -> SystemParams:
    """The preset, with the module's controller kind when it is a controller, its friction law when it is one."""
    params = edmsim.get_preset(PRESET)
    for section, kind in (("controller", controller_kind(module)), ("friction", friction_law(module))):
        if kind is not None and kind != getattr(params, section).kind:
            params = params.with_values({f"{section}.kind": kind})
    return params


def field_paths(params: SystemParams) -> Iterator[tuple[str, dataclasses.Field[Any]]]:
    """Every ``section.field`` of ``params`` (the controller's fields are those of its kind)."""
    for section in BLOCKS:
        for f in dataclasses.fields(getattr(params, section)):
            yield f"{section}.{f.name}", f


def declared(path: str, f: dataclasses.Field[Any]) -> ParameterInfo:
    """What field ``f`` (at ``path``) declares it means: its unit, meaning, typical range and source."""
    info = field_info(path, f.metadata)
    if info is None:
        raise ValueError(f"{path} declares no documentation: declare it with number(), switch() or choice()")
    return info


def _candidates(path: str, value: Any, f: dataclasses.Field[Any]) -> list[Any]:
    """Other values of a field to probe with: the other switch position or choices, or
    numbers between the value and the ends of its typical range (so that no probe is
    implausible and warns)."""
    if isinstance(value, bool):
        return [not value]
    if f.metadata.get("choices") is not None:
        return [c for c in f.metadata["choices"] if c != value]
    typical = declared(path, f).typical
    low, high = typical if typical is not None else (0.5 * value, 1.5 * value)
    numbers = [0.5 * (value + high), 0.5 * (value + low)] if value != 0.0 else [low, high]
    found = [round(n) for n in numbers] if isinstance(value, int) else numbers
    return [n for n in found if n != value]


def reads(component: Component, params: SystemParams) -> list[str]:
    """The parameter paths whose change changes what ``component`` packs from ``params``.

    Each field is changed alone to a few valid other values (a value the parameter checks
    refuse is skipped); a ``kind`` (of the controller, of the friction law) is left alone, a
    kind is a different block.
    """
    base = component.packed(params)
    found = []
    for path, f in field_paths(params):
        if path.endswith(".kind"):
            continue
        value = getattr(getattr(params, path.split(".")[0]), f.name)
        for candidate in _candidates(path, value, f):
            try:
                changed = params.with_values({path: candidate})
            except ParameterError:
                continue
            if component.packed(changed) != base:
                found.append(path)
                break
    return found


@functools.cache
def readers() -> dict[str, list[str]]:
    """Component module -> the parameter paths it reads: those :func:`reads` finds, and for
    a controller its whole block (a value it uses only in some settings is still its own)."""
    found = {}
    for name, module in component_modules().items():
        params = preset_for(module)
        paths = reads(module.COMPONENT, params)
        if controller_kind(module) is not None:
            own = [f"controller.{f.name}" for f in dataclasses.fields(params.controller)]
            paths = own + [p for p in paths if p not in own]
        found[name] = paths
    return found


# --- what a parameter is ------------------------------------------------------------------------
def allowed(f: dataclasses.Field[Any], value: Any) -> str:
    """The values a field accepts, as its validation says (the words of its error message)."""
    choices = f.metadata.get("choices")
    if choices is not None:
        return "one of " + ", ".join(f"``{c}``" for c in choices)
    if isinstance(value, bool):
        return "true or false"
    text = _describe(dict(f.metadata))
    return text.replace("a finite number", "a whole number", 1) if isinstance(value, int) else text


def quantity(value: float, unit: str) -> str:
    """``value`` with its unit, e.g. ``4 Ω``."""
    return f"{value:.6g} {unit}".strip()


def shown(value: Any, unit: str) -> str:
    """A parameter value as written in a TOML file, with its unit."""
    if isinstance(value, bool):
        return f"``{str(value).lower()}``"
    if isinstance(value, str):
        return f"``{value}``"
    return quantity(float(value), unit) if math.isfinite(value) else str(value)


def anchor(path: str, params: SystemParams) -> str:
    """The label of a parameter's entry on the Parameters page (a field of a section with kinds,
    the controller's or the friction law's, has one per kind: that of ``params``)."""
    section = path.split(".", 1)[0]
    return f"parameter-{getattr(params, section).kind}-{path}" if kinds(section) else f"parameter-{path}"


def parameter_entries(
    params: SystemParams, paths: list[str], read_by: dict[str, list[str]] | None = None
) -> list[str]:
    """One entry per parameter: its meaning, value in ``params`` (SI, as a parameter file
    writes it), allowed values, typical range and its source. With ``read_by`` (the
    Parameters page) each entry gets its label and the components that read it; without,
    each path links to that entry."""
    fields = dict(field_paths(params))
    lines: list[str] = []
    for path in paths:
        section, name = path.split(".", 1)
        value = getattr(getattr(params, section), name)
        info = declared(path, fields[path])
        facts = [f"**{PRESET}:** {shown(value, info.unit)}", f"**allowed:** {allowed(fields[path], value)}"]
        if info.typical is not None:  # None: a switch or a choice, which "allowed" says
            facts.append(f"**typical:** {format_range(path, info.typical)} (source: {text(info.source)})")
        if read_by is None:
            term = f":ref:`{path} <{anchor(path, params)}>`"
        else:
            lines += [f".. _{anchor(path, params)}:", ""]
            term = f"``{path}``"
            readers_ = ", ".join(f":doc:`{doc}`" for doc in read_by.get(path, []))
            facts.append(f"**read by:** {readers_ or 'the experiment set-up (durations) and the solver'}")
        lines += [term, f"   {text(info.meaning)}.", "", f"   {'; '.join(facts)}.", ""]
    return lines


# --- rst helpers -------------------------------------------------------------------------------
def docstring_lines(obj: Any, env: BuildEnvironment, what: str = "function") -> list[str]:
    """``obj``'s docstring as rst (numpydoc sections converted), or no lines."""
    doc = inspect.getdoc(obj)
    if not doc:
        return []
    return str(NumpyDocstring(prepare_docstring(doc), env.app.config, what=what)).splitlines()


def text(plain: str) -> str:
    """Plain text (a declaration's description, a parameter's meaning) safe inside rst."""
    for char in "\\*`|_":
        plain = plain.replace(char, f"\\{char}")
    return plain


def block_lines(cls: type, env: BuildEnvironment) -> list[str]:
    """A parameter block's docstring without the per-field section that
    :func:`edmsim.parameters.info.block_doc` appends to it (the table shows those fields)."""
    doc = (inspect.getdoc(cls) or "").split("\n\nParameters\n----------\n")[0]
    return [*NumpyDocstring(prepare_docstring(doc), env.app.config, what="class").lines(), ""]


def heading(title: str, char: str = "-") -> list[str]:
    return [title, char * len(title), ""]


def _functions(module: ModuleType) -> list[tuple[str, Any, bool]]:
    """(name, function, defined here) of the compiled and Python functions a component module
    defines, and of the helpers it uses from other component modules."""
    found = []
    for name, obj in vars(module).items():
        func = getattr(obj, "py_func", obj)
        home = getattr(func, "__module__", "")
        if name.startswith("_") or not inspect.isfunction(func) or not home.startswith("edmsim.components."):
            continue
        if home.endswith(".base") or name == "pack":
            continue
        found.append((name, func, home == module.__name__))
    return sorted(found, key=lambda item: (not item[2], item[1].__module__, item[1].__code__.co_firstlineno))


# --- directives --------------------------------------------------------------------------------
class GeneratedDirective(SphinxDirective):
    """A directive whose content is rst generated from the code."""

    def parse(self, lines: list[str]) -> list[nodes.Node]:
        """The nodes of the generated ``lines`` (sections allowed)."""
        node = nodes.section()
        node.document = self.state.document
        nested_parse_with_titles(self.state, StringList(lines, source=f"<{self.name}>"), node)
        return node.children


class ComponentDirective(GeneratedDirective):
    """``.. edmsim-component:: edmsim.components.servo_drive``: the page of one component."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        name = self.arguments[0]
        modules = component_modules()
        if name not in modules:
            raise self.error(f"{name} is no component module; those are: {', '.join(modules)}.")
        self.env.edmsim_component_pages[name] = self.env.docname  # type: ignore[attr-defined]
        return self.parse(component_page(modules[name], self.env))


def component_page(module: ModuleType, env: BuildEnvironment) -> list[str]:
    """The rst of a component's page."""
    component: Component = module.COMPONENT
    lines = [f"Component ``{component.name}``, module :mod:`{module.__name__}`.", ""]
    lines += [*docstring_lines(module, env, what="module"), ""]
    lines += _wires(component) + _declarations(component)
    lines += _parameters(module) + _function_docs(module, env)
    return lines


def _names(names: tuple[str, ...]) -> str:
    return ", ".join(f"``{n}``" for n in names) or "none"


def _wires(component: Component) -> list[str]:
    inputs = [
        f"``{i.name}``" + (" (required)" if i.default is None else f" (default {i.default:g} when unconnected)")
        for i in component.inputs
    ]
    lines = [*heading("Wires"), f"* inputs: {', '.join(inputs) or 'none'}"]
    if component.feedthrough:
        lines.append(f"* direct feedthrough to the outputs: {_names(component.feedthrough)}")
    lines.append(f"* outputs: {_names(component.outputs)}")
    event = "yes (the time of the next one is memory slot ``next_event_s``)" if component.time_event else "none"
    return [*lines, f"* time event: {event}", ""]


def _declarations(component: Component) -> list[str]:
    """States, modes, guards, memory and signals, as declared."""
    lines = heading("States")
    if component.states:
        rows = [[f"``{s.name}``", si_unit(s.name), text(s.description), f"{s.scale:g}"] for s in component.states]
        lines += _table(["state", "unit", "meaning", "absolute tolerance scale"], rows)
    else:
        lines += ["None: the component is static.", ""]
    lines += heading("Modes")
    if component.modes:
        rows = [[f"``{m.name}``", ", ".join(f"{k}: {text(v)}" for k, v in enumerate(m.values))]
                for m in component.modes]
        lines += _table(["mode", "values (0, 1, ...)"], rows)
    else:
        lines += ["None.", ""]
    lines += heading("Guards")
    if component.guards:
        lines += ["A guard is > 0 inside the current mode; its crossing below 0 is located and leaves the mode "
                  "(``same surface``: after the switch the state sits on that surface).", ""]
        rows = [[f"``{g.name}``", text(g.description), "yes" if g.same_surface else "no"] for g in component.guards]
        lines += _table(["guard", "switching function", "same surface"], rows)
    else:
        lines += ["None.", ""]
    if component.memory:
        lines += [*heading("Memory"), f"Memory slots, held between time events: {_names(component.memory)}.", ""]
    lines += heading("Signals")
    if component.signals:
        rows = [[f"``{s.name}``", si_unit(s.name), text(s.description)] for s in component.signals]
        lines += ["Recorded in every result (``result[name]``).", "", *_table(["signal", "unit", "meaning"], rows)]
    else:
        lines += ["None of its own.", ""]
    return lines


def _parameters(module: ModuleType) -> list[str]:
    """The parameters a component reads, and its packed slots."""
    component: Component = module.COMPONENT
    params = preset_for(module)
    kind = controller_kind(module)
    lines = heading("Parameters")
    if kind is not None:
        lines += [f"``[controller] kind = \"{kind}\"``: first the fields of its own block (values: the kind's "
                  f"defaults in the ``{PRESET}`` preset), then what it reads from the plant's blocks, each found by "
                  "changing the path alone. Every block is on the :doc:`/parameters` page.", ""]
    else:
        lines += ["The parameter paths whose change changes what this component computes, each found by changing "
                  f"the path alone on the ``{PRESET}`` preset (values SI). Every block is on the :doc:`/parameters` "
                  "page.", ""]
    paths = readers()[module.__name__]
    lines += parameter_entries(params, paths) if paths else ["None: its inputs come from outside the model.", ""]
    slots = ", ".join(f"``{n}`` = {v:.6g}" for n, v in zip(component.params, component.packed(params), strict=True))
    return [*lines, f"Its packed parameter slots (the array its compiled functions index), in the preset: {slots}.", ""]


def _function_docs(module: ModuleType, env: BuildEnvironment) -> list[str]:
    functions = _functions(module)
    if not functions:
        return []
    lines = heading("Functions")
    for name, func, here in functions:
        lines.append(f".. py:function:: {func.__module__}.{name}{inspect.signature(func)}")
        if not here:  # documented on its own module's page too
            lines.append("   :no-index:")
        lines += ["", *(f"   {line}" if line else "" for line in docstring_lines(func, env)), ""]
    return lines


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = [".. list-table::", "   :header-rows: 1", ""]
    for row in [header, *rows]:
        lines.append(f"   * - {row[0]}")
        lines.extend(f"     - {cell}" if cell else "     -" for cell in row[1:])
    return [*lines, ""]


class ParametersDirective(GeneratedDirective):
    """``.. edmsim-parameters::``: every block and field, and the components that read them."""

    def run(self) -> list[nodes.Node]:
        read_by: dict[str, list[str]] = {}
        for name, paths in readers().items():
            for path in paths:
                read_by.setdefault(path, []).append(f"/components/{name.rsplit('.', 1)[-1]}")
        preset = edmsim.get_preset(PRESET)
        lines: list[str] = []
        for section, cls in BLOCKS.items():
            if not kinds(section):
                lines += heading(f"[{section}]")
                lines += block_lines(cls, self.env)
                lines += parameter_entries(preset, [f"{section}.{f.name}" for f in dataclasses.fields(cls)], read_by)
            for kind, module in kinds(section).items():  # a block per kind (controller kinds, friction laws)
                params = preset.with_values({f"{section}.kind": kind})
                lines += heading(f"[{section}] kind = \"{kind}\"")
                lines += block_lines(module.Params, self.env)
                fields = [f"{section}.{f.name}" for f in dataclasses.fields(module.Params)]
                lines += parameter_entries(params, fields, read_by)
        return self.parse(lines)


class APIDirective(GeneratedDirective):
    """``.. edmsim-api::``: a summary of ``edmsim.__all__``, then each name, grouped by the
    module that defines it."""

    def run(self) -> list[nodes.Node]:
        groups: dict[str, list[str]] = {}
        for name in edmsim.__all__:
            obj = getattr(edmsim, name)
            home = obj.__name__ if isinstance(obj, ModuleType) else getattr(obj, "__module__", None)
            if not isinstance(home, str) or not home.startswith("edmsim"):
                home = imported_from(name)
            groups.setdefault(home, []).append(name)
        summaries = [[f":py:obj:`edmsim.{name}`", summary(name, groups)] for name in edmsim.__all__]
        lines = _table(["name", "what it is"], summaries)
        for home, names in sorted(groups.items()):
            module = importlib.import_module(home)
            lines += heading(f"From ``{home}``")
            lines += [(inspect.getdoc(module) or "").split("\n\n")[0].replace("\n", " "), ""]
            for name in names:
                obj = getattr(edmsim, name)
                if isinstance(obj, ModuleType):
                    lines += [f".. automodule:: edmsim.{name}", "   :members:", "", ".. py:currentmodule:: None", ""]
                elif inspect.isclass(obj):
                    lines += [f".. autoclass:: edmsim.{name}", "   :members:", ""]
                elif callable(obj):
                    lines += [f".. autofunction:: edmsim.{name}", ""]
                else:
                    lines += [f".. py:data:: edmsim.{name}", ""]
                    lines += [f"   {line}" if line else "" for line in attribute_doc(home, name)] + [""]
        return self.parse(lines)


def summary(name: str, groups: dict[str, list[str]]) -> str:
    """The first paragraph of the docstring of ``edmsim.name``."""
    obj = getattr(edmsim, name)
    if isinstance(obj, ModuleType) or callable(obj):
        doc = inspect.getdoc(obj) or ""
    else:
        doc = "\n".join(attribute_doc(next(h for h, names in groups.items() if name in names), name))
    return doc.split("\n\n")[0].replace("\n", " ")


def attribute_doc(module: str, name: str) -> list[str]:
    """The docstring of the module attribute ``name`` (the string after its assignment)."""
    docs = ModuleAnalyzer.for_module(module).find_attr_docs()
    if ("", name) not in docs:
        logger.warning("%s.%s has no docstring: put one in a string right after its assignment", module, name)
        return []
    return list(docs["", name])


def imported_from(name: str) -> str:
    """The module ``edmsim/__init__.py`` imports ``name`` from (for data, which has no
    ``__module__``)."""
    tree = ast.parse(Path(edmsim.__file__).read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and any(alias.name == name for alias in node.names):
            return importlib.util.resolve_name("." * node.level + (node.module or ""), "edmsim")
    raise ValueError(f"edmsim.{name} is not imported in edmsim/__init__.py")


# --- the documentation follows the code ---------------------------------------------------------
def _init_env(app: Sphinx, env: BuildEnvironment, docnames: list[str]) -> None:
    if not hasattr(env, "edmsim_component_pages"):
        env.edmsim_component_pages = {}  # type: ignore[attr-defined]


def _purge(app: Sphinx, env: BuildEnvironment, docname: str) -> None:
    pages = getattr(env, "edmsim_component_pages", {})
    for name in [n for n, doc in pages.items() if doc == docname]:
        del pages[name]


def _check(app: Sphinx, env: BuildEnvironment) -> None:
    """Every component module has its page."""
    pages = getattr(env, "edmsim_component_pages", {})
    for name in component_modules():
        if name not in pages:
            logger.warning("component module %s has no page: add docs/components/%s.rst with "
                           "'.. edmsim-component:: %s'", name, name.rsplit(".", 1)[-1], name)


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("edmsim-component", ComponentDirective)
    app.add_directive("edmsim-parameters", ParametersDirective)
    app.add_directive("edmsim-api", APIDirective)
    app.connect("env-before-read-docs", _init_env)
    app.connect("env-purge-doc", _purge)
    app.connect("env-check-consistency", _check)
    return {"version": "1", "parallel_read_safe": False, "parallel_write_safe": True}
