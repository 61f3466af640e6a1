"""The one result type: named signals with units, the parameters that made them, solver
statistics, metrics, ``to_pandas()``, ``to_csv()`` and ``plot()``."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from edmsim.config.blocks import SolverParams, SystemParams
from edmsim.io.files import write_atomic
from edmsim.solver.metrics import step_metrics

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from edmsim.simulation.experiments import Experiment

__all__ = ["SimulationResult"]


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Signals of one run, SI with the unit in the name: ``result["gap_m"]``."""

    experiment: Experiment
    model: str
    params: SystemParams
    solver: SolverParams
    signals: dict[str, np.ndarray] = field(repr=False)
    stats: dict[str, int]
    status: str = "success"

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no signal {name!r}; available: {', '.join(self.signals)}") from None

    @property
    def time_s(self) -> np.ndarray:
        """The output times (s), from 0 to the end of the run."""
        return self.signals["time_s"]

    @cached_property
    def metrics(self) -> dict[str, float | bool | None]:
        """Step metrics of the experiment's tracked signal (see :func:`edmsim.solver.metrics.step_metrics`)."""
        spec = self.experiment
        return step_metrics(
            self.time_s,
            self[spec.tracked],
            initial=spec.initial(self.params),
            reference=spec.reference(self.params),
            unit=spec.tracked_unit,
            velocity=self[spec.velocity],
            short_circuit_time_s=self["short_circuit_time_s"],
            velocity_unit=spec.velocity_unit,
            scale=spec.scale(self.params),
            level=None if spec.level is None else spec.level(self.params),
        )

    @property
    def overshoot_past_reference_pct(self) -> float:
        """How far the tracked signal went beyond the reference (``past_reference_<unit>``),
        in % of the experiment's scale: the reference gap in the EDM run, the commanded move
        in the servo, the ideal speed in the open loop (the scale of the 2 % settling band).
        This is the overshoot a reader of the paper means; ``metrics["overshoot_pct"]``
        (MATLAB's ``stepinfo``) is relative to the travel to the final value instead, which
        in the EDM run from 280 µm is about twelve times the reference gap."""
        spec = self.experiment
        past = self.metrics[f"past_reference_{spec.tracked_unit}"]
        assert isinstance(past, float)  # a distance, never None
        return 100.0 * past / abs(spec.scale(self.params))

    @property
    def reported_metrics(self) -> dict[str, float | bool | None]:
        """The metrics as edmsim reports them (the CLI's printout, ``metrics.json``,
        ``report.md``, the playground): :attr:`metrics` led, where ``stepinfo``'s
        ``overshoot_pct`` was, by :attr:`overshoot_past_reference_pct` and
        ``past_reference_<unit>``, then ``overshoot_pct``."""
        past = f"past_reference_{self.experiment.tracked_unit}"
        reported: dict[str, float | bool | None] = {}
        for name, value in self.metrics.items():
            if name == "overshoot_pct":
                reported["overshoot_past_reference_pct"] = self.overshoot_past_reference_pct
                reported[past] = self.metrics[past]
            reported.setdefault(name, value)
        return reported

    def beyond_supply(self) -> tuple[float, float] | None:
        """``(peak |motor terminal voltage|, its time)`` when the motor gets more than the
        amplifier's supply ``saturation.voltage_limit_v`` (a linear model has no rail), else None."""
        volts = np.abs(self["motor_voltage_v"])
        k = int(np.argmax(volts))
        supply = self.params.saturation.voltage_limit_v
        return (float(volts[k]), float(self.time_s[k])) if volts[k] > supply * (1.0 + 1e-12) else None

    def to_pandas(self) -> pd.DataFrame:
        """All signals as a DataFrame indexed by ``time_s``."""
        import pandas as pd

        return pd.DataFrame(self.signals).set_index("time_s")

    def _columns(self, signals: Sequence[str] | None) -> list[str]:
        """``time_s`` and ``signals``, or by default the experiment's CSV columns that this run recorded."""
        if signals is None:
            return [name for name in self.experiment.csv_columns if name in self.signals]
        for name in signals:
            self[name]  # a one-sentence KeyError for a signal not recorded
        return list(dict.fromkeys(["time_s", *signals]))

    def to_csv(self, path: str | Path, signals: Sequence[str] | None = None) -> Path:
        """Write ``time_s`` and ``signals`` (default: the experiment's CSV columns this run
        recorded, see :func:`edmsim.simulate`'s ``signals``; SI, unit in the name), atomically."""
        path = Path(path)
        frame = self.to_pandas().reset_index()[self._columns(signals)]
        write_atomic(path, lambda tmp: frame.to_csv(tmp, index=False, float_format="%.10g"))
        return path

    def to_parquet(self, path: str | Path, signals: Sequence[str] | None = None) -> Path:
        """Write the trace columns (as :meth:`to_csv`) as Parquet, atomically."""
        path = Path(path)
        frame = self.to_pandas().reset_index()[self._columns(signals)]
        write_atomic(path, lambda tmp: frame.to_parquet(tmp, index=False))
        return path

    def plot(
        self, *signals: str, window_ms: tuple[float, float] | None = None, ax: Axes | None = None, **kwargs: Any
    ) -> Figure:
        """Without ``signals``: the tracked signal against time with its reference (on ``ax``
        if given). With signals (``result.plot("current_a", "motor_voltage_v")``): each on
        its own stacked axes in its display unit, with the reference and settling band on the
        tracked one. Optionally for ``window_ms = (start, stop)``. Returns the figure either
        way (``.savefig(...)``; its axes are ``.axes``), so one call works for any number of
        signals."""
        from edmsim.reporting.plotting import plot_signals, plot_tracked

        if signals:
            axes = plot_signals([self], signals, window_ms=window_ms)
        else:
            axes = [plot_tracked([self], ax=ax, **kwargs)]
            if window_ms is not None:
                axes[0].set_xlim(*window_ms)
        figure = axes[0].get_figure(root=True)
        assert figure is not None  # axes made by plt.subplots, or the caller's, have their figure
        return figure
