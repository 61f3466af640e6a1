"""Figures of a sweep: a heatmap over two grid parameters with the limit-cycle region
hatched, and the distribution of a Monte Carlo metric (histogram and empirical CDF).

Values are SI inside and shown in the units people read (:func:`edmsim.parameters.units.display`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from edmsim.parameters.units import display
from edmsim.reporting.plotting import _pyplot

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    import xarray as xr
    from matplotlib.axes import Axes

__all__ = ["plot_sweep_distribution", "plot_sweep_heatmap"]

def _open_dataset(source: xr.Dataset | str | Path) -> xr.Dataset:
    """A sweep's dataset: as given, or ``metrics.nc`` of a sweep directory, or a ``.nc`` file."""
    import xarray as xr

    if isinstance(source, xr.Dataset):
        return source
    path = Path(source)
    return xr.load_dataset(path / "metrics.nc" if path.is_dir() else path, engine="h5netcdf")


def _edges(values: np.ndarray) -> tuple[np.ndarray, str]:
    """Cell edges around sorted grid ``values``, and ``"log"`` for geometric spacing."""
    v = np.asarray(values, dtype=float)
    steps = np.diff(v)
    log = v.size > 2 and bool(np.all(v > 0)) and np.allclose(np.diff(np.log(v)), np.log(v[1] / v[0]))
    log = log and not np.allclose(steps, steps[0])
    w = np.log(v) if log else v
    if w.size == 1:
        half = 0.05 * abs(w[0]) or 0.5
        edges = np.array([w[0] - half, w[0] + half])
    else:
        middle = 0.5 * (w[1:] + w[:-1])
        edges = np.concatenate([[2 * w[0] - middle[0]], middle, [2 * w[-1] - middle[-1]]])
    return (np.exp(edges) if log else edges), ("log" if log else "linear")


def _inset_cells(edges: np.ndarray, scale: str) -> np.ndarray:
    """Two points just inside each cell, so that contours of cell values run on the edges."""
    w = np.log(edges) if scale == "log" else edges
    inset = 1e-3 * np.diff(w)
    points = np.column_stack([w[:-1] + inset, w[1:] - inset]).ravel()
    return np.exp(points) if scale == "log" else points


def plot_sweep_heatmap(
    dataset_or_dir: xr.Dataset | str | Path, metric: str, x: str, y: str, ax: Axes | None = None
) -> Axes:
    """Heatmap of ``metric`` over the grid parameters ``x`` and ``y``; cells where
    ``limit_cycle`` is true are hatched, outlined and labelled "limit cycle", cells
    without a value are grey. Takes a dataset, a sweep directory or its ``metrics.nc``."""
    from matplotlib.patches import Patch

    plt = _pyplot()
    ds = _open_dataset(dataset_or_dir)
    for name in (x, y):
        if name not in ds.dims:
            raise ValueError(
                f"{name!r} is not a swept grid parameter of this sweep: choose one of {', '.join(map(str, ds.dims))}."
            )
    extra = [d for d in ds.dims if d not in (x, y) and ds.sizes[d] > 1]
    if extra:
        raise ValueError(
            f"the sweep also varies {', '.join(map(str, extra))}: select one value of each first (ds.isel(...))."
        )
    ds = ds.squeeze([d for d in ds.dims if d not in (x, y)], drop=True).sortby([x, y]).transpose(y, x)
    if ax is None:
        _, ax = plt.subplots(figsize=(7.6, 5.6), layout="constrained")
    coloured = display(metric, ds[metric].values)
    shown = ds[metric].values * coloured.scale
    xd, yd = display(x, ds[x].values), display(y, ds[y].values)
    xs, ys = xd.scale, yd.scale
    xe, xscale = _edges(ds[x].values)
    ye, yscale = _edges(ds[y].values)
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.82")
    mesh = ax.pcolormesh(xe * xs, ye * ys, np.ma.masked_invalid(shown), cmap=cmap, shading="flat")
    ax.set_xscale(xscale)
    ax.set_yscale(yscale)
    _grid_ticks(ax.xaxis, ds[x].values * xs)
    _grid_ticks(ax.yaxis, ds[y].values * ys)
    ax.figure.colorbar(mesh, ax=ax, label=coloured.axis_label)
    if ds[x].size * ds[y].size <= 144:
        _annotate(ax, ds[x].values * xs, ds[y].values * ys, shown, mesh)
    handles = []
    limit = ds["limit_cycle"].values == 1 if "limit_cycle" in ds else np.zeros(shown.shape, dtype=bool)
    if limit.any():
        px, py = _inset_cells(xe, xscale) * xs, _inset_cells(ye, yscale) * ys
        cells = np.repeat(np.repeat(limit.astype(float), 2, axis=0), 2, axis=1)
        ink, halo = ("black", "white") if _is_light(mesh.to_rgba(shown[limit]).mean(axis=0)) else ("white", "black")
        with plt.rc_context({"hatch.color": ink, "hatch.linewidth": 1.2}):
            ax.contourf(px, py, cells, levels=[0.5, 1.5], colors="none", hatches=["//"])
        ax.contour(px, py, cells, levels=[0.5], colors=halo, linewidths=3.2)
        ax.contour(px, py, cells, levels=[0.5], colors=ink, linewidths=1.4)
        handles.append(Patch(facecolor=halo, edgecolor=ink, hatch="//", label="limit cycle"))
    if np.isnan(shown).any():
        handles.append(Patch(facecolor="0.82", label="no value (run failed)"))
    if handles:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.0, -0.13), ncols=len(handles), frameon=False)
    ax.set_xlabel(xd.axis_label)
    ax.set_ylabel(yd.axis_label)
    where = f"{ds.attrs['experiment']} experiment, {ds.attrs['model']} model" if "experiment" in ds.attrs else ""
    ax.set_title(
        f"{coloured.label.capitalize()} over {xd.label.split(': ')[-1]} × {yd.label.split(': ')[-1]}"
        + (f"\n{where}" if where else "")
    )
    return ax


def _grid_ticks(axis: Any, values: np.ndarray) -> None:
    """Ticks on the grid values themselves (cell centres) when there are few of them."""
    from matplotlib.ticker import NullLocator

    if values.size <= 12:
        axis.set_ticks(values, labels=[f"{v:.3g}".replace("e+0", "e").replace("e-0", "e-") for v in values])
        axis.set_minor_locator(NullLocator())


def _is_light(rgba: np.ndarray) -> bool:
    """Whether a colour is light (luma above one half), so that black shows on it."""
    return float(np.dot(rgba[:3], (0.299, 0.587, 0.114))) > 0.5


def _annotate(ax: Axes, xs: np.ndarray, ys: np.ndarray, values: np.ndarray, mesh: Any) -> None:
    """Write each cell's value in it, dark on light cells and light on dark ones, on a
    patch of the cell's colour so that hatching does not cross it."""
    colours = mesh.to_rgba(values)
    for i, yv in enumerate(ys):
        for j, xv in enumerate(xs):
            if np.isfinite(values[i, j]):
                ax.text(
                    xv,
                    yv,
                    f"{values[i, j]:.3g}",
                    ha="center",
                    va="center",
                    fontsize="x-small",
                    zorder=4,
                    color="black" if _is_light(colours[i, j]) else "white",
                    bbox={"boxstyle": "square,pad=0.15", "facecolor": colours[i, j], "edgecolor": "none"},
                )


def _metric_values(table: pd.DataFrame | pd.Series | str | Path, metric: str) -> np.ndarray:
    """The ``metric`` column of a table, a sweep directory or its ``metrics.parquet``."""
    import pandas as pd

    if isinstance(table, pd.Series):
        return table.to_numpy(dtype=float, na_value=np.nan)
    if isinstance(table, pd.DataFrame):
        return table[metric].to_numpy(dtype=float, na_value=np.nan)
    import pyarrow.parquet as pq

    path = Path(table)
    column = pq.read_table(path / "metrics.parquet" if path.is_dir() else path, columns=[metric]).column(0)
    return column.to_numpy().astype(float)


def plot_sweep_distribution(table: pd.DataFrame | str | Path, metric: str, ax: Axes | None = None) -> Axes:
    """Histogram and empirical CDF of ``metric`` over the variants of a random or lhs
    sweep, with the mean and the 5th, 50th and 95th percentiles marked. Takes a table, a
    sweep directory or its ``metrics.parquet`` (only that column is read)."""
    plt = _pyplot()
    raw = _metric_values(table, metric)
    finite = raw[np.isfinite(raw)]
    if finite.size == 0:
        raise ValueError(f"{metric} has no finite value in this sweep: nothing to plot.")
    shown = display(metric, finite)
    data, unit = np.sort(finite * shown.scale), shown.unit
    if ax is None:
        _, ax = plt.subplots(figsize=(7.6, 4.8), layout="constrained")
    ax.hist(data, bins=min(60, max(10, int(np.sqrt(data.size)))), color="tab:blue", alpha=0.55, label="histogram")
    ax.set_ylabel("variants per bin")
    cdf = ax.twinx()
    cdf.plot(
        data,
        np.arange(1, data.size + 1) / data.size,
        color="tab:red",
        lw=1.6,
        drawstyle="steps-post",
        label="empirical CDF",
    )
    cdf.set_ylim(0.0, 1.02)
    cdf.set_ylabel("empirical CDF")
    mean = float(data.mean())
    p5, p50, p95 = np.percentile(data, [5, 50, 95])
    marks = [(mean, "mean", "-"), (p5, "P5", ":"), (p50, "P50 (median)", "--"), (p95, "P95", ":")]
    for value, name, style in marks:
        ax.axvline(value, color="black", ls=style, lw=1.1, label=f"{name} = {value:.4g} {unit}".rstrip())
    std = data.std(ddof=1) if data.size > 1 else 0.0
    text = f"n = {data.size}\nmean = {mean:.4g} {unit}\nstd = {std:.3g} {unit}"
    if raw.size > data.size:
        text += f"\n{raw.size - data.size} without a value"
    ax.text(
        0.98,
        0.5,
        text,
        transform=ax.transAxes,
        ha="right",
        va="center",
        fontsize="small",
        bbox={"boxstyle": "round", "facecolor": "white", "alpha": 0.85},
    )
    handles, labels = ax.get_legend_handles_labels()
    more_handles, more_labels = cdf.get_legend_handles_labels()
    ax.legend(
        handles + more_handles,
        labels + more_labels,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.14),
        ncols=3,
        fontsize="small",
        frameon=False,
    )
    ax.set_xlabel(shown.axis_label)
    ax.grid(True, alpha=0.3)
    return ax
