"""Figures. Signals are SI inside; axes show what people read (ms, um, mm/s).

matplotlib is imported lazily, inside the functions, with the non-interactive backend when
no display is set.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from edmsim.io.files import write_atomic
from edmsim.parameters.units import display
from edmsim.solver.metrics import SETTLING_BAND

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from edmsim.simulation.result import SimulationResult

__all__ = ["note_beyond_supply", "plot_signal", "plot_signals", "plot_tracked", "save_figure"]

_STYLE: dict[str, dict[str, Any]] = {
    "linear": {"color": "tab:blue", "ls": "--"}, "nonlinear": {"color": "tab:red", "ls": "-"},
}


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
    labels: Sequence[str] | None = None,
) -> Axes:
    """Overlay ``signal`` of several results against time, labelled by model (or by
    ``labels``), both axes in the units :func:`~edmsim.parameters.units.display` picks from the values."""
    plt = _pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(7.0, 4.2), layout="constrained")
    time = display("time_s", np.concatenate([res.time_s for res in results]))
    shown = display(signal, np.concatenate([res[signal] for res in results]))
    for k, res in enumerate(results):
        style = _STYLE.get(res.model, {}) if labels is None else {}
        name = res.model if labels is None else labels[k]
        ax.plot(res.time_s * time.scale, res[signal] * shown.scale, label=name, lw=1.6, **style)
    if reference is not None:
        ax.axhline(reference * shown.scale, color="0.4", lw=0.9, ls=":", label="reference")
    ax.set_xlabel(time.axis_label)
    ax.set_ylabel(shown._replace(label=label or shown.label).axis_label)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return ax


def plot_signals(
    results: Sequence[SimulationResult],
    signals: Sequence[str],
    *,
    labels: Sequence[str] | None = None,
    window_ms: tuple[float, float] | None = None,
) -> list[Axes]:
    """Any signals of several results on stacked axes sharing time, each in its display
    unit, optionally only ``window_ms = (start, stop)``. The experiment's tracked signal gets
    its reference and the settling band of the first result (2 % of the experiment's scale
    around its final value)."""
    plt = _pyplot()
    if not signals:
        raise ValueError("signals = () is not allowed: name at least one signal, e.g. 'gap_m'.")
    for name in signals:
        for res in results:
            res[name]  # a KeyError that lists the available signals
    fig, axes = plt.subplots(len(signals), 1, sharex=True, squeeze=False, layout="constrained",
                             figsize=(7.5, 1.2 + 2.2 * len(signals)))
    spec = results[0].experiment
    for ax, name in zip(axes[:, 0], signals, strict=True):
        reference = spec.reference(results[0].params) if name == spec.tracked else None
        plot_signal(results, name, ax, reference=reference, labels=labels)
        if name == spec.tracked:
            first = results[0]
            shown = display(name, np.concatenate([r[name] for r in results]))
            final, band = first[name][-1], SETTLING_BAND * spec.scale(first.params)
            ax.axhspan((final - band) * shown.scale, (final + band) * shown.scale, color="0.85", alpha=0.6, lw=0,
                       label=f"settling band ({labels[0] if labels else first.model})")
            ax.legend()
        if ax is not axes[-1, 0]:
            ax.set_xlabel("")
    if window_ms is not None:
        time = display("time_s", np.concatenate([res.time_s for res in results]))
        start, stop = (w * 1e-3 * time.scale for w in window_ms)
        axes[-1, 0].set_xlim(start, stop)
        for ax, name in zip(axes[:, 0], signals, strict=True):
            shown = display(name, np.concatenate([r[name] for r in results]))
            inside = [r[name][(r.time_s >= window_ms[0] * 1e-3) & (r.time_s <= window_ms[1] * 1e-3)] for r in results]
            inside = [v for v in inside if v.size]
            if inside:
                low, high = min(v.min() for v in inside), max(v.max() for v in inside)
                pad = 0.1 * (high - low) or 0.05 * max(abs(high), 1e-30)
                ax.set_ylim((low - pad) * shown.scale, (high + pad) * shown.scale)
    one = {(r.params.controller.kind, r.params.experiment.initial_electrode_position_m) for r in results}
    fig.suptitle(spec.title(results[0].params) if len(one) == 1 else spec.title())
    note_beyond_supply(axes[-1, 0], results, labels)
    return list(axes[:, 0])


def plot_tracked(results: Sequence[SimulationResult], ax: Axes | None = None, **kwargs: Any) -> Axes:
    """The experiment's tracked signal (speed, position or gap) with its reference."""
    from edmsim.config.presets import lee2016

    spec, first = results[0].experiment, results[0]
    ax = plot_signal(results, spec.tracked, ax, reference=spec.reference(first.params), **kwargs)
    paper = all(r.params == lee2016().model(r.model) for r in results)  # type: ignore[arg-type]  # a result's model is a Model
    titles = {spec.title(r.params) for r in results}  # one controller and start: named; several: the plain title
    title = titles.pop() if len(titles) == 1 else spec.title()
    ax.set_title(f"{title}\n({spec.figure} of Lee et al. 2016)" if paper else f"{title}\n(edited parameters)")
    note_beyond_supply(ax, results)
    return ax


def note_beyond_supply(ax: Axes, results: Sequence[SimulationResult], labels: Sequence[str] | None = None) -> None:
    """Write on ``ax`` which runs put more than the amplifier's supply on the motor (none: nothing)."""
    from edmsim.reporting.report import significant

    notes = []
    for k, res in enumerate(results):
        beyond = res.beyond_supply()
        if beyond is not None:
            name = res.model if labels is None else labels[k]
            notes.append(f"{name}: {significant(beyond[0])} V on the motor at {significant(1e3 * beyond[1])} ms, "
                         f"beyond the {res.params.saturation.voltage_limit_v:g} V supply")
    if notes:
        ax.text(0.99, 0.5, "\n".join(notes), transform=ax.transAxes, ha="right", va="center", fontsize="small",
                color="tab:purple", bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})


def save_figure(ax: Axes | Figure, path: str | Path, dpi: int = 150) -> Path:
    """Save ``ax``'s figure (or the figure ``ax``) as PNG, atomically, and close it."""
    plt = _pyplot()
    path = Path(path)
    fig = ax.get_figure(root=True)
    assert fig is not None  # an axes made by plt.subplots has its figure
    write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))
    plt.close(fig)
    return path
