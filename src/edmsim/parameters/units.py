"""How to show a quantity whose name ends in its SI unit: the one place that turns a signal
name (``gap_m``), a metric name (``settling_time_s``, ``iae_m_s``) or a dotted parameter
path (``controller.kp_v_per_m``) into a scale, a display unit and a label.

Everything inside edmsim is SI with the unit in the name; figures, the report and the CLI
show ``value * scale`` in ``unit``.

>>> display("gap_m", [2.8e-4, 2.1e-5])
Display(scale=1000000.0, unit='µm', label='gap')
>>> display("controller.kd_v_s_per_m")
Display(scale=1.0, unit='V·s/m', label='controller: kd')
>>> display("itae_m_s2").axis_label
'ITAE (µm·s²)'
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["Display", "display", "si_unit"]


class Display(NamedTuple):
    """Show ``value * scale`` in ``unit``, named ``label``."""

    scale: float
    unit: str
    label: str

    @property
    def axis_label(self) -> str:
        """``"label (unit)"``, or the label alone for a quantity without a unit."""
        return f"{self.label} ({self.unit})" if self.unit else self.label


_Choices = tuple[tuple[float, str], ...]
"""Display units of one SI unit, smallest first: (scale from SI, unit)."""


def _prefixed(units: tuple[str, ...], scales: tuple[float, ...], default: str) -> tuple[_Choices, str]:
    return tuple(zip(scales, units, strict=True)), default


def _fixed(unit: str) -> tuple[_Choices, str]:
    return ((1.0, unit),), unit


_MICRO_TO_ONE = (1e6, 1e3, 1.0)

# unit suffix of a name -> the display units to choose from and the one shown without values
_UNITS: dict[str, tuple[_Choices, str]] = {
    "s": _prefixed(("µs", "ms", "s"), _MICRO_TO_ONE, default="ms"),
    "m": _prefixed(("nm", "µm", "mm", "m"), (1e9, *_MICRO_TO_ONE), default="µm"),
    "m_s": _prefixed(("µm/s", "mm/s", "m/s"), _MICRO_TO_ONE, default="mm/s"),
    "m_per_s": _prefixed(("µm/s", "mm/s", "m/s"), _MICRO_TO_ONE, default="mm/s"),
    "m2": _prefixed(("mm²", "cm²", "m²"), (1e6, 1e4, 1.0), default="cm²"),
    "m_per_v": _prefixed(("nm/V", "µm/V", "mm/V", "m/V"), (1e9, *_MICRO_TO_ONE), default="µm/V"),
    "nm": _prefixed(("µN·m", "mN·m", "N·m"), _MICRO_TO_ONE, default="mN·m"),  # newton metre
    "h": _prefixed(("µH", "mH", "H"), _MICRO_TO_ONE, default="mH"),
    "j": _prefixed(("µJ", "mJ", "J"), _MICRO_TO_ONE, default="J"),
    "v": _prefixed(("mV", "V"), (1e3, 1.0), default="V"),
    "a": _prefixed(("mA", "A"), (1e3, 1.0), default="A"),
    "rad": _prefixed(("mrad", "rad"), (1e3, 1.0), default="rad"),
    "hz": _prefixed(("Hz", "kHz", "MHz"), (1.0, 1e-3, 1e-6), default="Hz"),
    "rad_s": _fixed("rad/s"),
    "rad_s_s": _fixed("rad/s²"),
    "m_s2": _fixed("m/s²"),
    "n": _prefixed(("mN", "N", "kN"), (1e3, 1.0, 1e-3), default="N"),  # newton
    "per_s": _fixed("1/s"),
    "v_per_s": _fixed("V/s"),
    "pct": _fixed("%"),
    "ohm": _fixed("Ω"),
    "kg": _fixed("kg"),
    "kg_m2": _fixed("kg·m²"),
    "m3_per_j": _fixed("m³/J"),
    "v_per_m": _fixed("V/m"),
    "v_per_m_s": _fixed("V/(m·s)"),
    "v_s_per_m": _fixed("V·s/m"),
    "v_s_per_rad": _fixed("V·s/rad"),
    "nm_per_a": _fixed("N·m/A"),
    "nm_per_rad": _fixed("N·m/rad"),
    "nm_s_per_rad": _fixed("N·m·s/rad"),
}
_LONGEST_FIRST = sorted(_UNITS, key=len, reverse=True)

_LABELS = {"overshoot_pct": "stepinfo overshoot"}
"""Labels that say more than the name: ``overshoot_pct`` is MATLAB's ``stepinfo`` overshoot,
relative to the travel to the final value (``overshoot_past_reference_pct`` is the one
relative to the reference)."""

# integral criteria: name prefix -> (name suffix after the tracked unit, label, time factor)
_CRITERIA = {"iae_": ("_s", "IAE", "s"), "itae_": ("_s2", "ITAE", "s²")}


def _criterion(field: str) -> tuple[_Choices, str, str] | None:
    """_Choices, default and label of ``iae_<u>_s`` or ``itae_<u>_s2`` (<u> times s or s²)."""
    for prefix, (suffix, label, time) in _CRITERIA.items():
        tracked = field.removeprefix(prefix).removesuffix(suffix)
        if field.startswith(prefix) and field.endswith(suffix) and tracked in _UNITS:
            choices, default = _UNITS[tracked]
            times = {unit: f"({unit})·{time}" if "/" in unit else f"{unit}·{time}" for _, unit in choices}
            return tuple((scale, times[unit]) for scale, unit in choices), times[default], label
    return None


def _choose(choices: _Choices, default: str, values: ArrayLike | None) -> tuple[float, str]:
    """The largest unit in which the largest finite |value| is still at least 1 (the smallest
    unit if none); ``default`` without values or when all are zero or non-finite."""
    peak = 0.0
    if values is not None:
        magnitude = np.abs(np.asarray(values, dtype=float)).ravel()
        magnitude = magnitude[np.isfinite(magnitude)]
        peak = float(magnitude.max()) if magnitude.size else 0.0
    if peak == 0.0:
        return next(choice for choice in choices if choice[1] == default)
    fitting = [choice for choice in choices if peak * choice[0] >= 1.0 - 1e-9]
    return fitting[-1] if fitting else choices[0]


def display(name: str, values: ArrayLike | None = None) -> Display:
    """Scale, unit and label to show the SI quantity ``name`` in, read from its unit suffix.

    ``name`` is a signal or metric name, or a parameter path (``dead_zone.half_width_v``,
    labelled ``"dead zone: half width"``). The longest known unit suffix wins, so
    ``kp_v_per_m`` is V/m and ``ki_v_per_m_s`` V/(m·s), not mm/s; ``_nm`` is the newton
    metre. The integral criteria ``iae_<u>_s`` and ``itae_<u>_s2`` are shown in the unit of
    ``<u>`` times s or s². With ``values`` (SI) the unit is the largest one in which the
    largest finite |value| is at least 1, so 0.2 s shows as 200 ms, 3e-4 m as 300 µm and
    2e-6 s as 2 µs; without, s shows in ms, m in µm, m/s in mm/s. A name without a known
    unit suffix is shown as it is, scale 1 and no unit.

    >>> display("settling_time_s")
    Display(scale=1000.0, unit='ms', label='settling time')
    >>> display("settling_time_s", [0.02, 0.19]).unit
    'ms'
    >>> display("ignition_delay_s", [2e-6, 1.5e-6]).unit
    'µs'
    >>> display("electrode_velocity_m_s", [-0.011, 0.0]).unit
    'mm/s'
    >>> display("friction.coulomb_torque_nm")
    Display(scale=1000.0, unit='mN·m', label='friction: coulomb torque')
    >>> display("motor.torque_constant_nm_per_a").unit
    'N·m/A'
    >>> display("iae_m_s")
    Display(scale=1000000.0, unit='µm·s', label='IAE')
    >>> display("iae_rad_s_s").unit
    '(rad/s)·s'
    >>> display("overshoot_pct").label
    'stepinfo overshoot'
    >>> display("limit_cycle")
    Display(scale=1.0, unit='', label='limit cycle')
    """
    section, _, field = name.rpartition(".")
    criterion = _criterion(field)
    if criterion is not None:
        choices, default, label = criterion
    else:
        suffix = next((s for s in _LONGEST_FIRST if field.endswith(f"_{s}")), None)
        if suffix is None:
            choices, default, label = ((1.0, ""),), "", field.replace("_", " ")
        else:
            (choices, default), label = _UNITS[suffix], field.removesuffix(f"_{suffix}").replace("_", " ")
    label = _LABELS.get(field, label)
    scale, unit = _choose(choices, default, values)
    return Display(scale, unit, f"{section.replace('_', ' ')}: {label}" if section else label)


def si_unit(name: str) -> str:
    """The SI unit of the quantity ``name`` as it is shown (``""`` without a known unit suffix).

    >>> si_unit("motor.torque_constant_nm_per_a")
    'N·m/A'
    >>> si_unit("process.control_gain_m_per_v")
    'm/V'
    >>> si_unit("drivetrain.gear_ratio")
    ''
    """
    field = name.rpartition(".")[2]
    criterion = _criterion(field)
    suffix = next((s for s in _LONGEST_FIRST if field.endswith(f"_{s}")), None)
    if criterion is not None:
        choices = criterion[0]
    elif suffix is not None:
        choices = _UNITS[suffix][0]
    else:
        return ""
    return next(unit for scale, unit in choices if scale == 1.0)
