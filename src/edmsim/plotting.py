"""Figures. Signals are SI inside; axes show what people read (ms, um, mm/s).

matplotlib is imported lazily, inside the functions, with the non-interactive backend when
no display is set.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .result import write_atomic

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

    from .result import SimulationResult

__all__ = ["DISPLAY_UNITS", "display_unit", "plot_signal", "plot_tracked", "save_figure"]

# SI suffix of a signal name -> (scale to display, display unit)
DISPLAY_UNITS: dict[str, tuple[float, str]] = {
    "_m_s": (1e3, "mm/s"),
    "_rad_s": (1.0, "rad/s"),
    "_m": (1e6, "µm"),
    "_s": (1e6, "µs"),
    "_v": (1.0, "V"),
    "_a": (1.0, "A"),
    "_rad": (1.0, "rad"),
    "_j": (1.0, "J"),
}
_STYLE = {"linear": {"color": "tab:blue", "ls": "--"}, "nonlinear": {"color": "tab:red", "ls": "-"}}


def display_unit(signal: str) -> tuple[float, str]:
    """Scale and unit to display ``signal`` in, from its SI suffix (longest suffix first)."""
    for suffix in sorted(DISPLAY_UNITS, key=len, reverse=True):
        if signal.endswith(suffix):
            return DISPLAY_UNITS[suffix]
    return 1.0, ""


def _pyplot() -> Any:
    import matplotlib

    if not os.environ.get("DISPLAY") and not os.environ.get("MPLBACKEND"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_signal(
    results: Sequence[SimulationResult],
    signal: str,
    ax: Axes | None = None,
    *,
    reference: float | None = None,
    label: str | None = None,
) -> Axes:
    """Overlay ``signal`` of several results against time in ms, labelled by model."""
    plt = _pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(7.0, 4.2), layout="constrained")
    scale, unit = display_unit(signal)
    for res in results:
        style = _STYLE.get(res.model, {})
        ax.plot(res.time_s * 1e3, res[signal] * scale, label=res.model, lw=1.6, **style)
    if reference is not None:
        ax.axhline(reference * scale, color="0.4", lw=0.9, ls=":", label="reference")
    name = label or signal.rsplit("_", 1)[0].replace("_", " ")
    ax.set_xlabel("time (ms)")
    ax.set_ylabel(f"{name} ({unit})" if unit else name)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return ax


def plot_tracked(results: Sequence[SimulationResult], ax: Axes | None = None, **kwargs: Any) -> Axes:
    """The experiment's tracked signal (speed, position or gap) with its reference."""
    spec = results[0].experiment
    ax = plot_signal(results, spec.tracked, ax, reference=spec.reference(results[0].params), **kwargs)
    ax.set_title(f"{spec.title} ({spec.figure} of Lee et al. 2016)")
    return ax


def save_figure(ax: Axes, path: str | Path, dpi: int = 150) -> Path:
    """Save the figure of ``ax`` as PNG, atomically, and close it."""
    plt = _pyplot()
    path = Path(path)
    fig = ax.figure
    write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))
    plt.close(fig)
    return path
