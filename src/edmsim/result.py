"""The one result type: named signals with units, the parameters that made them, solver
statistics, metrics, ``to_pandas()``, ``to_csv()`` and ``plot()``."""

from __future__ import annotations

import errno
import json
import math
import os
import re
import stat
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .metrics import step_metrics
from .params import SolverParams, SystemParams

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .experiments import Experiment

__all__ = [
    "OutputPathError",
    "SimulationError",
    "SimulationResult",
    "output_target",
    "remove_stale_temp_files",
    "write_atomic",
    "write_json",
]


class SimulationError(RuntimeError):
    """The solver could not finish a run; the message says what to change."""


_UMASK = os.umask(0o022)
os.umask(_UMASK)


TEMP_SUFFIX = ".tmp"
"""edmsim's temporary files are named ``.NAME.edmsim-PID-XXXXXXXX.tmp`` (see :func:`write_atomic`)."""
_TEMP_PATTERN = re.compile(r"^\..+\.edmsim-(\d+)-[A-Za-z0-9_]{8}\.tmp$")


class OutputPathError(OSError):
    """An output path that edmsim will not write: it exists and is not a regular file."""


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return pid > 0  # exists but belongs to someone else (or is no pid at all)
    return True


def is_own_temp_file(path: Path) -> bool:
    """Whether ``path``'s name follows edmsim's temporary-file pattern."""
    return _TEMP_PATTERN.match(Path(path).name) is not None


def remove_stale_temp_files(folder: Path, name: str | None = None) -> list[Path]:
    """Remove edmsim's own temporary files in ``folder`` (only those of target ``name`` if
    given) whose writing process is gone, i.e. left by a killed run; files of another
    naming pattern, and those of a process still running, are kept. Returns the removed."""
    removed: list[Path] = []
    try:
        entries = list(Path(folder).iterdir())
    except OSError:
        return removed
    for entry in entries:
        match = _TEMP_PATTERN.match(entry.name)
        if match is None or (name is not None and not entry.name.startswith(f".{name}.edmsim-")):
            continue
        if _pid_alive(int(match.group(1))) or not entry.is_file() or entry.is_symlink():
            continue
        try:
            entry.unlink()
            removed.append(entry)
        except OSError:
            pass
    return removed


def output_target(path: str | Path) -> Path:
    """Where writing ``path`` lands: a symbolic link is followed to its target. Anything
    that exists there and is not a regular file (a folder, a device, a FIFO, a socket) is
    refused with one sentence, so that an output never replaces it."""
    path = Path(path)
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        return target
    except OSError:
        return target  # let the write itself say what is wrong
    if not stat.S_ISREG(mode):
        kind = "a folder" if stat.S_ISDIR(mode) else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else (
            "a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "not a regular file"
        )
        shown = str(path) if target == path else f"{path} (a link to {target})"
        raise OutputPathError(
            errno.EEXIST,
            f"it is {kind}, and edmsim only replaces regular files; give the path of a file",
            shown,
        )
    return target


def write_atomic(path: Path, write: Any) -> None:
    """Write a file through a temporary file in the same folder, then rename it into place,
    so that an interrupted run never leaves a half-written result. ``write(tmp_path)``.

    A symbolic link is written through (its target is replaced, the link stays); a path
    that exists and is not a regular file is refused (:class:`OutputPathError`). The
    temporary file is ``.NAME.edmsim-PID-XXXXXXXX.tmp``; :func:`remove_stale_temp_files`
    removes those a killed process left (the commands call it once per output folder)."""
    target = output_target(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.edmsim-{os.getpid()}-", suffix=TEMP_SUFFIX)
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual mode of a new file
        write(Path(tmp))
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _json_safe(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``None`` (JSON has no NaN)."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, doc: Any) -> None:
    """Write ``doc`` as JSON (non-finite numbers as null), atomically."""
    text = json.dumps(_json_safe(doc), indent=2, allow_nan=False) + "\n"
    write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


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
        """Step metrics of the experiment's tracked signal (see :func:`edmsim.metrics.step_metrics`)."""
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
        from .plotting import plot_signals, plot_tracked

        if signals:
            axes = plot_signals([self], signals, window_ms=window_ms)
        else:
            axes = [plot_tracked([self], ax=ax, **kwargs)]
            if window_ms is not None:
                axes[0].set_xlim(*window_ms)
        figure = axes[0].get_figure(root=True)
        assert figure is not None  # axes made by plt.subplots, or the caller's, have their figure
        return figure
