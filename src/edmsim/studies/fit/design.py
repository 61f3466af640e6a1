"""Experiment design for ``edmsim fit``: which experiment to record next when a parameter is
not identifiable from the data at hand.

The candidates are slow triangles of the drive's voltage command with the controller off
(the ``command`` experiment, :mod:`edmsim.components.external_command` as the drive's
input): ``0 → +A → −A → 0`` with legs of ``LEG_TIME_CONSTANTS`` mechanical time constants
``τ_m = J_eq R / (K_t K_e + R B_eq)`` (eqs. (1)-(2) at the estimate), so that the shaft
passes quasi-statically through breakaway, the Stribeck region and Coulomb sliding in both
directions and reverses through the backlash. The amplitude ``A`` is a multiple
(``AMPLITUDES``) of the voltage at which a stalled motor breaks away, ``U_s = d + R T_s /
K_t`` (dead band ``d``, breakaway torque ``T_s``), held below the amplifier's input range.

Each candidate is judged by its Fisher information at a design point: the estimate with
every parameter that is not identifiable moved to the middle of its profile interval (at
the estimate itself such a parameter may sit where another hides it: with breakaway equal
to Coulomb the Stribeck velocity changes nothing). The candidate's Jacobian there (weighted
by the noise of the same signal in the fitted data, else 1 % of the signal's spread in the
candidate run) stacked under the data's gives the linearised standard errors the fit would
reach with it added; the candidate that lowers the sum of ``log`` standard errors of the
parameters that are not identifiable most is suggested, for those of them whose error it
would at least halve (``GAIN``); if it helps none, nothing is suggested. These predictions are linearised
at a point that may be off: they rank experiments, they do not promise intervals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from edmsim.components.friction import FRICTION_LAWS
from edmsim.config.blocks import SystemParams
from edmsim.studies.fit.spec import COMMAND, DataSet, FitSpec, _signal_names

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.studies.fit.problem import _Problem

__all__ = ["AMPLITUDES", "LEG_TIME_CONSTANTS", "GAIN", "Suggestion", "mechanical_time_constant_s",
           "breakaway_voltage_v", "triangle_command"]

AMPLITUDES = (1.5, 3.0, 6.0)
"""Candidate amplitudes of the triangle, in multiples of the breakaway voltage."""
LEG_TIME_CONSTANTS = 5.0
"""Duration of each leg of the triangle, in mechanical time constants."""
GAIN = 0.5
"""A command is suggested for the parameters whose linearised standard error it would at least halve."""
_MAX_ROWS = 20_000
"""Most rows of a suggested command (its row interval is the data's)."""
_DEFAULT_SIGNALS = ("motor_speed_rad_s", "current_a")
"""What the suggestion records if the data record none of the drive's signals."""


def mechanical_time_constant_s(params: SystemParams) -> float:
    """``τ_m = J_eq R / (K_t K_e + R B_eq)`` of eqs. (1)-(2), with ``J_eq`` and ``B_eq`` at the motor shaft."""
    m, d = params.motor, params.drivetrain
    screw = d.lead_m / (2.0 * math.pi)
    inertia = m.rotor_inertia_kg_m2 + (d.screw_inertia_kg_m2 + d.ram_mass_kg * screw**2) / d.gear_ratio**2
    damping = m.viscous_friction_nm_s_per_rad + d.screw_viscous_friction_nm_s_per_rad / d.gear_ratio**2
    r, kt, ke = m.armature_resistance_ohm, m.torque_constant_nm_per_a, m.back_emf_constant_v_s_per_rad
    return inertia * r / (kt * ke + r * damping)


def breakaway_voltage_v(params: SystemParams) -> float:
    """``U_s = d + R T_s / K_t``: the drive input at which a stalled motor breaks away."""
    f = params.friction
    torque = FRICTION_LAWS[f.kind].steady_state(f).breakaway_torque_nm if f.enabled else 0.0
    dead = params.dead_zone.half_width_v if params.dead_zone.enabled else 0.0
    return dead + params.motor.armature_resistance_ohm * torque / params.motor.torque_constant_nm_per_a


def triangle_command(amplitude_v: float, leg_s: float, interval_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Times and command of ``0 → +A → −A → 0`` with legs of ``leg_s`` at rows ``interval_s`` apart."""
    rows = round(4.0 * leg_s / interval_s) + 1
    time = np.arange(rows) * interval_s
    phase = time / leg_s  # 0..4
    command = amplitude_v * np.where(phase <= 1.0, phase, np.where(phase <= 3.0, 2.0 - phase, phase - 4.0))
    return time, command


@dataclass(frozen=True)
class Suggestion:
    """An experiment to record: the command (``time_s``, ``command_v``), the signals to
    record and the noise assumed for them, the parameters it is meant for, and the
    linearised standard errors (SI) now and with it added, at the estimate."""

    parameters: tuple[str, ...]
    time_s: np.ndarray = field(repr=False)
    command_v: np.ndarray = field(repr=False)
    signals: tuple[str, ...]
    sigma: dict[str, float]
    amplitude_v: float
    breakaway_voltage_v: float
    time_constant_s: float
    standard_errors_now: dict[str, float]
    standard_errors_with: dict[str, float]

    @property
    def description(self) -> str:
        """One sentence on what the command is and why."""
        return (
            f"A slow triangle of the drive command with the controller off, 0 → +{self.amplitude_v:.3g} → "
            f"−{self.amplitude_v:.3g} → 0 V over {self.time_s[-1]:.3g} s (legs of {LEG_TIME_CONSTANTS:g} mechanical "
            f"time constants of {self.time_constant_s * 1e3:.3g} ms, amplitude "
            f"{self.amplitude_v / self.breakaway_voltage_v:.3g} × the breakaway voltage "
            f"{self.breakaway_voltage_v:.3g} V "
            "at the design point): the shaft breaks away, crosses the Stribeck region and reverses through the "
            "backlash in both directions."
        )

    def spec_snippet(self, command_file: str, measured_file: str) -> str:
        """The ``[[data]]`` table (TOML) that adds the recorded experiment to a fit spec."""
        sigma = ", ".join(f"{s} = {v:.3g}" for s, v in self.sigma.items())
        lines = [
            f"# Suggested by edmsim fit for: {', '.join(self.parameters)}.",
            f"# {self.description}",
            f"# Play {command_file} (time_s, voltage_cmd_v; hold each value until the next row) on the drive's",
            "# input with the position controller off, record the signals below at the same rows, save them with",
            f"# the time_s and voltage_cmd_v columns as {measured_file}, and add this table to the fit spec:",
            "[[data]]",
            f'file = "{measured_file}"',
            f'experiment = "{COMMAND}"',
            "signals = [" + ", ".join(f'"{s}"' for s in self.signals) + "]",
            f"sigma = {{ {sigma} }}   # your sensors' noise (SI); these are the levels assumed below",
            "# Linearised standard errors at the design point (see fit.md), now -> with this experiment added:",
            *[
                f"#   {p}: {_shown(self.standard_errors_now[p])} -> {_shown(self.standard_errors_with[p])}"
                for p in self.standard_errors_now
            ],
        ]
        return "\n".join(lines) + "\n"


def _shown(value: float) -> str:
    return "unseen" if not math.isfinite(value) else f"{value:.3g}"


def suggest(problem: _Problem, u: np.ndarray, scale: float, spec: FitSpec, targets: list[str]) -> Suggestion | None:
    """The candidate command that best informs ``targets`` (see the module docstring), for
    the fit's ``problem`` with noise scale ``scale``, at the design point ``u``; ``None`` if
    it would inform none of them."""
    from edmsim.studies.fit.problem import JACOBIAN_STEP, _covariance, _Problem, _slope

    estimate = spec.candidate(problem.search(u))
    tau = mechanical_time_constant_s(estimate)
    breakaway = breakaway_voltage_v(estimate)
    sat = estimate.saturation
    limit = (sat.voltage_limit_v if sat.enabled else math.inf) + (
        estimate.dead_zone.half_width_v if estimate.dead_zone.enabled else 0.0
    )
    interval = float(f"{min(float(np.median(np.diff(d.time_s))) for d in spec.data):.9g}")  # no CSV round-off
    leg = max(LEG_TIME_CONSTANTS * tau, interval)
    leg = min(leg, _MAX_ROWS * interval / 4.0)
    available = set(_signal_names(COMMAND, estimate.controller.kind))
    signals = tuple(dict.fromkeys(s for d in spec.data for s in d.signals if s in available)) or _DEFAULT_SIGNALS
    noise: dict[str, float] = {}
    for k, d in enumerate(spec.data):
        for s in d.signals:
            if s in signals:
                noise[s] = max(noise.get(s, 0.0), problem.scales[k][s])
    values = {b.path: b.from_search(float(x)) for b, x in zip(spec.parameters, problem.search(u), strict=True)}
    slopes = np.array([abs(_slope(spec, problem, k, values[b.path])) for k, b in enumerate(spec.parameters)])
    weighted_now = problem.jacobian(u, JACOBIAN_STEP, central=True) / math.sqrt(scale)
    now, _ = _covariance(weighted_now, 1.0)
    index = [k for k, b in enumerate(spec.parameters) if b.path in targets]
    best: tuple[float, Suggestion] | None = None
    for factor in AMPLITUDES:
        amplitude = min(factor * breakaway, 0.95 * limit)
        time, command = triangle_command(amplitude, leg, interval)
        draft = DataSet("suggested", COMMAND, time, {s: np.zeros(time.size) for s in signals},
                        dict.fromkeys(signals), {}, command)
        candidate = _Problem(spec, [draft], [dict.fromkeys(signals, 1.0)], problem.budget, problem.pool)
        response = candidate.differences([u])[0]  # the model's values: the draft's data are zeros
        sigma = {s: noise.get(s) or 0.01 * float(np.std(response[sl])) or 1.0 for _, s, sl in candidate.slices}
        candidate.set_scales([sigma])
        added = candidate.jacobian(u, JACOBIAN_STEP, central=True)
        cov, _ = _covariance(np.vstack([weighted_now, added]), 1.0)
        score = float(sum(math.log(cov[k, k]) if math.isfinite(cov[k, k]) and cov[k, k] > 0 else 1e3 for k in index))
        if best is None or score < best[0]:
            best = (score, Suggestion(
                parameters=(),
                time_s=time,
                command_v=command,
                signals=signals,
                sigma=sigma,
                amplitude_v=amplitude,
                breakaway_voltage_v=breakaway,
                time_constant_s=tau,
                standard_errors_now={
                    b.path: float(math.sqrt(now[k, k]) * slopes[k]) for k, b in enumerate(spec.parameters)
                },
                standard_errors_with={
                    b.path: float(math.sqrt(cov[k, k]) * slopes[k]) for k, b in enumerate(spec.parameters)
                },
            ))
    if best is None:
        return None
    chosen = best[1]
    helped = tuple(p for p in targets if chosen.standard_errors_with[p] < GAIN * chosen.standard_errors_now[p])
    return replace(chosen, parameters=helped) if helped else None
