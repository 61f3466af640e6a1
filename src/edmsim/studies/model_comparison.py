"""Compare runs in Python: several models, parameter sets or controllers on one experiment,
overlaid, with their metrics as one table."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from edmsim.config.blocks import SystemParams
from edmsim.errors import ParameterError
from edmsim.parameters.units import display
from edmsim.simulation.experiments import Model, simulate
from edmsim.simulation.result import SimulationResult

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = ["Comparison", "compare"]


@dataclass(frozen=True)
class Comparison:
    """Labelled runs of one experiment: ``metrics`` (a DataFrame, one row per label) and ``plot()``."""

    results: dict[str, SimulationResult]

    @property
    def metrics(self) -> pd.DataFrame:
        """Every run's metrics (:attr:`SimulationResult.reported_metrics`), one row per label,
        SI with the unit in the column names (``steady_state_error_m``); to read them, see
        :attr:`display_metrics`."""
        import pandas as pd

        return pd.DataFrame({label: r.reported_metrics for label, r in self.results.items()}).T

    @property
    def display_metrics(self) -> pd.DataFrame:
        """:attr:`metrics` in display units, as the report shows them: one column per metric,
        named ``"label (unit)"`` (``"steady state error (µm)"``, ``"settling time (ms)"``),
        each in its metric's one display unit; flags stay ``True``/``False``, a time never
        reached is NaN."""
        import pandas as pd

        si = self.metrics
        shown: dict[str, pd.Series[Any]] = {}
        for name in si.columns:
            column = si[name]
            if all(isinstance(v, (bool, np.bool_)) for v in column):
                shown[display(name).label] = column.astype(bool)
            else:
                d = display(name)
                shown[d.axis_label] = pd.to_numeric(column, errors="coerce").astype(float) * d.scale
        return pd.DataFrame(shown, index=si.index)

    def plot(self, *signals: str, window_ms: tuple[float, float] | None = None) -> Figure:
        """The runs overlaid: the tracked signal by default, or any ``signals`` on stacked
        axes (see :meth:`SimulationResult.plot`); returns the figure."""
        from edmsim.reporting.plotting import plot_signals

        runs = list(self.results.values())
        names = signals or (runs[0].experiment.tracked,)
        axes = plot_signals(runs, names, labels=list(self.results), window_ms=window_ms)
        figure = axes[0].get_figure(root=True)
        assert figure is not None  # axes made by plt.subplots have their figure
        return figure


def compare(
    runs: Mapping[str, SystemParams | tuple[SystemParams, Model]] | Sequence[SystemParams],
    experiment: str = "edm",
    model: Model = "nonlinear",
) -> Comparison:
    """Run each entry on ``experiment`` and return the :class:`Comparison`.

    ``runs`` maps labels to parameter sets, or to ``(parameter set, model)`` pairs (a set
    alone runs on ``model``); a plain sequence is labelled ``run 0``, ``run 1``, ...

    >>> import edmsim
    >>> p = edmsim.lee2016()
    >>> c = edmsim.compare({"linear": (p, "linear"), "nonlinear": p}, "servo")
    >>> list(c.metrics.index)
    ['linear', 'nonlinear']
    """
    if isinstance(runs, Mapping):
        entries = dict(runs)
    elif isinstance(runs, Sequence) and not isinstance(runs, (str, bytes)):
        entries = {f"run {k}": v for k, v in enumerate(runs)}
    else:
        raise ParameterError(f"runs = {runs!r:.80} has the wrong type: expected a dict of label -> SystemParams.")
    if not entries:
        raise ParameterError("runs = {} is not allowed: give at least one parameter set.")
    runs_by_label: dict[str, tuple[SystemParams, Model]] = {}
    for label, entry in entries.items():
        if isinstance(entry, tuple) and len(entry) != 2:
            raise ParameterError(f"runs[{label!r}] is a tuple of {len(entry)} items: give a SystemParams or a "
                                 "(SystemParams, model) pair.")
        params, run_model = entry if isinstance(entry, tuple) else (entry, model)
        if not isinstance(params, SystemParams):
            raise ParameterError(f"runs[{label!r}] = {params!r:.80} has the wrong type: expected SystemParams.")
        if str(label) in runs_by_label:
            raise ParameterError(f"runs has two labels that read {str(label)!r}: give each run its own label.")
        runs_by_label[str(label)] = (params, run_model)
    results = {label: simulate(params, experiment, run_model) for label, (params, run_model) in runs_by_label.items()}
    return Comparison(results)
