"""Figures of the pulse-level process: the gap-voltage waveform coloured by gap state, the
state ratios and the depth against time, and the ignition-delay histogram against its law.
matplotlib is imported on use (:func:`edmsim.reporting.plotting._pyplot`)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from edmsim.parameters.units import display
from edmsim.reporting.plotting import _pyplot

if TYPE_CHECKING:  # pragma: no cover
    from collections.abc import Sequence

    from matplotlib.axes import Axes

    from edmsim.config.blocks import SystemParams
    from edmsim.studies.pulse_analysis import DelayHistogram, DepthBand

__all__ = ["STATE_COLOURS", "plot_delay_histogram", "plot_depth", "plot_state_ratios", "plot_waveform"]

STATE_COLOURS = {"open": "tab:gray", "normal": "tab:green", "arc": "tab:orange", "short": "tab:red"}
"""The colour of each gap state in every pulse figure."""


def _axes(ax: Axes | None, size: tuple[float, float] = (7.5, 4.0)) -> Axes:
    if ax is not None:
        return ax
    _, ax = _pyplot().subplots(figsize=size, layout="constrained")
    return ax


def plot_waveform(log: pd.DataFrame, params: SystemParams, start_s: float, stop_s: float,
                  ax: Axes | None = None) -> Axes:
    """The gap-voltage waveform of the pulses in ``[start_s, stop_s]`` (from
    :func:`~edmsim.studies.pulse_analysis.pulse_log`): the open-circuit voltage until ignition, the
    discharge voltage for the on-time, zero in the off-time, each pulse in its state's colour."""
    pr = params.process
    ax = _axes(ax, (9.0, 3.8))
    shown = log[(log["end_s"] >= start_s) & (log["start_s"] <= stop_s)]
    scale = display("time_s", [stop_s - start_s]).scale
    unit = display("time_s", [stop_s - start_s]).unit
    for state, group in shown.groupby("state", observed=True):
        xs: list[float] = []
        ys: list[float] = []
        burn = 0.0 if state == "open" else pr.pulse_on_time_s
        v_dis = pr.short_circuit_voltage_v if state == "short" else pr.arc_voltage_v
        starts = group["start_s"].to_numpy(dtype=float)
        ends = group["end_s"].to_numpy(dtype=float)
        for start, ignition, end in zip(starts, starts + group["ignition_delay_s"].to_numpy(dtype=float), ends,
                                        strict=True):
            xs += [start, start, ignition, ignition, ignition + burn, ignition + burn, end, math.nan]
            ys += [0.0, pr.open_circuit_voltage_v, pr.open_circuit_voltage_v, v_dis, v_dis, 0.0, 0.0, math.nan]
        ax.plot(np.array(xs) * scale, ys, color=STATE_COLOURS[str(state)], lw=1.0, label=str(state))
    ax.set_xlim(start_s * scale, stop_s * scale)
    ax.set_xlabel(f"time ({unit})")
    ax.set_ylabel("gap voltage (V)")
    ax.set_title("Gap voltage, each pulse coloured by its gap state")
    ax.legend(loc="upper right", ncols=4)
    ax.grid(True, alpha=0.3)
    return ax


def plot_state_ratios(table: pd.DataFrame, ax: Axes | None = None) -> Axes:
    """The share of each gap state per window (from :func:`~edmsim.studies.pulse_analysis.window_table`)."""
    ax = _axes(ax)
    time = display("time_s", table["end_s"].to_numpy())
    t = 0.5 * (table["start_s"] + table["end_s"]).to_numpy() * time.scale
    for state, colour in STATE_COLOURS.items():
        ax.plot(t, 100.0 * table[f"{state}_ratio"].to_numpy(), color=colour, lw=1.3, label=state)
    ax.set_xlabel(time.axis_label)
    ax.set_ylabel("pulses in the state (%)")
    ax.set_ylim(0.0, 100.0)
    ax.set_title("Gap-state ratios per window")
    ax.legend()
    ax.grid(True, alpha=0.3)
    return ax


def plot_depth(traces: Sequence[tuple[np.ndarray, np.ndarray]], ax: Axes | None = None,
               labels: list[str] | None = None, band: DepthBand | None = None) -> Axes:
    """Machined depth against time: one line per ``(time_s, depth_m)`` trace
    (:func:`~edmsim.studies.pulse_analysis.depth_trace`), and with ``band`` the range and the mean
    of all its runs."""
    ax = _axes(ax)
    times = [t for t, _ in traces] + ([band.time_s] if band is not None else [])
    depths = [d for _, d in traces] + ([band.low_m, band.high_m] if band is not None else [])
    time = display("time_s", np.concatenate(times))
    depth = display("depth_m", np.concatenate(depths))
    if band is not None:
        t = band.time_s * time.scale
        ax.fill_between(t, band.low_m * depth.scale, band.high_m * depth.scale, color="tab:blue", alpha=0.2, lw=0,
                        label=f"range of {band.runs} runs")
        ax.plot(t, band.mean_m * depth.scale, color="k", lw=1.5, label=f"mean of {band.runs} runs")
    for k, (t_s, d_m) in enumerate(traces):
        ax.plot(t_s * time.scale, d_m * depth.scale, lw=1.0 if band is not None else 1.2,
                label=labels[k] if labels else None)
    ax.set_xlabel(time.axis_label)
    ax.set_ylabel(depth.axis_label)
    ax.set_title("Machined depth")
    if labels or band is not None:
        ax.legend()
    ax.grid(True, alpha=0.3)
    return ax


def plot_delay_histogram(histogram: DelayHistogram, ax: Axes | None = None) -> Axes:
    """The drawn ignition delays over their law's mean (a
    :class:`~edmsim.studies.pulse_analysis.DelayHistogram`, summed over runs) against the law's
    density with mean 1."""
    ax = _axes(ax)
    edges = histogram.edges
    ax.stairs(histogram.density, edges, fill=True, color="tab:blue", alpha=0.6,
              label=f"{histogram.total} drawn delays")
    x = np.linspace(0.0, edges[-1], 300)
    if histogram.law is not None:  # the Weibull mixture's shape over its mean changes with the gap
        ax.plot(x, histogram.law.pdf(x), color="k", lw=1.5, label=f"law: {histogram.law_name}, mean 1")
    ax.set_xlabel("ignition delay / mean of eq. (6) at the pulse's gap and debris")
    ax.set_ylabel("density")
    ax.set_title("Ignition-delay distribution against its law")
    ax.legend()
    ax.grid(True, alpha=0.3)
    return ax
