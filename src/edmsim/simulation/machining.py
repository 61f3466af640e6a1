"""Machining-scale runs: sink the electrode of the complete EDM system to a target depth
over minutes of simulated time, in pieces, with a progress bar in depth, and stop there.

The depth is in workpiece coordinates: an electrode that wears (``process.wear_ratio``)
travels its worn length further to reach it, since the gap is measured from its worn tip.
The run integrates the same compiled system as :func:`edmsim.simulate` (the solver's
resumable ``advance``, one piece of output rows at a time, the step limit ``max_steps``
counted per piece); after each piece it reads the depth (the workpiece surface's recession)
and ends at the first output row at or beyond the target. The result is an ordinary
:class:`~edmsim.simulation.result.SimulationResult` whose ``experiment.edm_duration_s`` is the time
the depth was reached.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from dataclasses import dataclass

import numpy as np

from edmsim.config.blocks import SystemParams
from edmsim.engine.session import RunSession
from edmsim.engine.system import System
from edmsim.errors import ParameterError, PlausibilityWarning, SimulationError
from edmsim.simulation.experiments import experiment_spec, system_of
from edmsim.simulation.result import SimulationResult
from edmsim.solver import status as S

__all__ = ["MAX_DEPTH_M", "MAX_ROWS", "TYPICAL_DEPTH_M", "MachiningRun", "machine"]

MAX_DEPTH_M = 1.0
"""The deepest target allowed: no die-sinking EDM machine sinks an electrode a metre deep."""
TYPICAL_DEPTH_M = (1e-7, 0.05)
"""Targets outside 0.1 µm to 50 mm warn (the unit is metres: 50 µm is 5e-05)."""
MAX_ROWS = 10_000_000
"""The most output rows a machining run may record within ``max_duration_s`` (the limit of
one experiment's run; 45 signals of 8 bytes make 3.6 GB)."""


@dataclass(frozen=True)
class MachiningRun:
    """A machining run: its result, whether it reached the depth, and what it cost.

    ``pulses_per_wall_s``: the pulses simulated per wall second of integration (the kernel
    is compiled or loaded before the clock starts; NaN for the average process).
    """

    result: SimulationResult
    target_depth_m: float
    reached: bool
    wall_s: float
    pulses_per_wall_s: float

    @property
    def depth_m(self) -> float:
        """The depth machined at the end of the run (workpiece coordinates: the surface's recession)."""
        return -float(self.result["workpiece_position_m"][-1])

    @property
    def electrode_wear_m(self) -> float:
        """The electrode length worn off the tip at the end of the run (``process.wear_ratio``)."""
        return float(self.result["electrode_wear_m"][-1])


def _positive(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
        raise ParameterError(f"{name} = {value!r} is not allowed: it must be a finite number > 0.")
    return float(value)


def machine(params: SystemParams, depth_m: float, *, max_duration_s: float = 3600.0, piece_s: float = 1.0,
            output_interval_s: float | None = None, progress: bool = True) -> MachiningRun:
    """Sink to ``depth_m`` (metres below the starting surface) with ``params``' EDM system,
    for at most ``max_duration_s`` of simulated time, in pieces of ``piece_s``, one output
    row every ``output_interval_s`` (default ``solver.output_interval_s``; a whole multiple
    of ``pulse.window_s`` keeps the pulse analysis available)."""
    depth_m = _positive("depth_m", depth_m)
    if depth_m > MAX_DEPTH_M:
        raise ParameterError(f"depth_m = {depth_m!r} is not allowed: it must be at most {MAX_DEPTH_M:g} m (the unit "
                             "is metres: 50 µm is 5e-05).")
    low, high = TYPICAL_DEPTH_M
    if not low <= depth_m <= high:
        warnings.warn(f"depth_m = {depth_m:g} m is outside the typical range of 0.1 µm to 50 mm (the unit is metres: "
                      "50 µm is 5e-05); the run goes on.", PlausibilityWarning, stacklevel=2)
    max_duration_s = _positive("max_duration_s", max_duration_s)
    piece_s = _positive("piece_s", piece_s)
    dt = params.solver.output_interval_s if output_interval_s is None else _positive("output_interval_s",
                                                                                    output_interval_s)
    if max_duration_s / dt > MAX_ROWS:
        raise ParameterError(
            f"output_interval_s = {dt!r} is not allowed with max_duration_s = {max_duration_s!r}: the run could "
            f"record {max_duration_s / dt:.3g} rows, at most {MAX_ROWS / 1e6:g} million (an interval of at least "
            f"{max_duration_s / MAX_ROWS:.3g} s, or a shorter max_duration_s)."
        )
    solver = params.solver.replace(output_interval_s=dt)
    params.with_solver(solver)  # the other experiments' durations must fit the output interval too: say so now
    system = system_of(params, "edm")
    session = RunSession(system, system.pack(params), solver)
    n_max = system.module.output_rows(max_duration_s, dt)
    per_piece = max(1, round(piece_s / dt))
    margin = int(solver.max_step_s / dt) + 2
    w_col = system.signal_index("workpiece_position_m")
    is_pulse = params.process.model == "pulse"
    first = np.full((system.n_signals, 1), np.nan)  # a row per signal, as the kernel writes them
    if not session.start():
        raise SimulationError(f"machining failed at the start: {S.STATUS_MESSAGES[S.STATUS_TOO_MANY_EVENTS]}.")
    session.emit(first, 0)
    pieces = [first]
    totals = np.zeros(S.N_STATS, dtype=np.int64)
    reached = False
    session.warm_up()  # compile (or load) advance before the clock starts
    from tqdm import tqdm

    bar = tqdm(total=depth_m * 1e6, unit="µm", desc="depth", disable=not progress, leave=False,
               bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} µm [{elapsed}<{remaining}]")
    wall_start = time.perf_counter()
    try:
        while session.rows < n_max and not reached:
            budget = min(per_piece, n_max - session.rows)
            out = np.full((system.n_signals, budget + margin), np.nan)
            session.stats[:] = 0  # solver.max_steps bounds each piece
            status, written = session.advance(max_duration_s, out, 0, budget + margin, row_budget=budget)
            if status != S.STATUS_OK:
                raise SimulationError(f"machining failed at the solver after {session.time_s:.4g} s: "
                                      f"{S.STATUS_MESSAGES[status]}.")
            totals += session.stats
            piece = out[:, :written]
            depth = -piece[w_col]
            hit = np.flatnonzero(depth >= depth_m)
            if hit.size:
                piece, reached = piece[:, : hit[0] + 1], True
            bar.update(min(float(depth[-1 if not hit.size else hit[0]]), depth_m) * 1e6 - bar.n)
            pieces.append(piece)
    finally:
        bar.close()
    wall_s = time.perf_counter() - wall_start
    table = np.concatenate(pieces, axis=1)  # a row per signal
    duration = (table.shape[1] - 1) * dt
    run_params = dataclasses.replace(params, experiment=params.experiment.replace(edm_duration_s=duration),
                                     solver=solver)  # both at once: the duration fits the new output interval
    signals = dict(zip(system.signal_names, table, strict=True))
    stats_doc = dict(zip(S.STATS_NAMES, (int(s) for s in totals), strict=True))
    result = SimulationResult(experiment=experiment_spec("edm"), model="nonlinear", params=run_params, solver=solver,
                              signals=signals, stats=stats_doc)
    rate = _pulses_drawn(system, session.mem) / wall_s if is_pulse and wall_s > 0 else math.nan
    return MachiningRun(result, depth_m, reached, wall_s, rate)


def _pulses_drawn(system: System, mem: np.ndarray) -> float:
    """The pulses the pulse process has drawn, from the system's memory."""
    from edmsim.components.process import pulse

    first = system.slices[pulse.COMPONENT.name].mem[0]
    return float(mem[first + pulse.C_DRAWN])

