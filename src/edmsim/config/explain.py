"""``--explain``: what a parameter or a block means (as its fields declare it), with its value in a preset."""

from __future__ import annotations

import dataclasses

from edmsim.config.blocks import SystemParams, all_parameter_info, kinds
from edmsim.errors import ParameterError
from edmsim.parameters.info import did_you_mean, format_value

__all__ = ["explain"]

_KIND_NAMES = {"controller": "Controller kinds", "friction": "Friction laws", "backlash": "Gear contact laws"}


def explain(name: str, params: SystemParams | None = None, preset: str = "these parameters") -> str:
    """What a field or a whole block (``"motor"``) means, as text, with the value in
    ``params`` (named ``preset``) where it has the field; an unknown name is one
    :class:`~edmsim.config.blocks.ParameterError` sentence with the closest match.

    >>> from edmsim import lee2016
    >>> print(explain("saturation.enabled", lee2016(), "lee2016"), end="")
    saturation.enabled
        Amplifier output voltage limit on: a switch, on or off.
        In lee2016: True.
    """
    known = all_parameter_info()
    paths = [name] if name in known else [p for p in known if p.startswith(f"{name}.")]
    if not paths:
        hint = did_you_mean(name, [*sorted({p.partition(".")[0] for p in known}), *known])
        raise ParameterError(f"{name!r} is neither a parameter path nor a block: {hint}")
    lines = []
    for path in paths:
        section, _, field = path.partition(".")
        lines += [path, f"    {known[path].describe()}"]
        registry = kinds(section)
        if registry:
            owners = [kind for kind, module in registry.items() if field in module.Params.__dataclass_fields__]
            lines.append(f"    {_KIND_NAMES[section]}: {', '.join(owners)}.")
            defaults = [f"{kind} {_shown(path, module.Params.__dataclass_fields__[field].default)}"
                        for kind, module in registry.items()
                        if field in module.Params.__dataclass_fields__ and field != "kind"
                        and module.Params.__dataclass_fields__[field].default is not dataclasses.MISSING]
            if defaults and section == "controller":
                lines.append(f"    Default: {', '.join(defaults)} (`edmsim params --kind KIND` prints a kind's block).")
            elif defaults:
                lines.append(f"    Default: {', '.join(defaults)}.")
        block = getattr(params, section, None)
        if block is not None and hasattr(block, field):
            lines.append(f"    In {preset}: {_shown(path, getattr(block, field))}.")
    return "\n".join(lines) + "\n"


def _shown(path: str, value: object) -> str:
    """A value as :func:`explain` prints it: a float in display units, anything else as its repr."""
    return format_value(path, value) if isinstance(value, float) else repr(value)
