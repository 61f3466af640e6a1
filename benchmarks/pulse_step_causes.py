"""Where the ODE steps of the pulse-level process go (issue 19, target 5), on the preset's
0.5 s EDM run at rtol 1e-8, seed 0. Step counts are deterministic, so unlike CPU times they
need no repeats and are the same on any machine.

It prints:

1. **the noise the servo sees**: pulses per window, the standard deviation of the window
   means of the gap voltage against the renewal estimate from the delay law alone
   (:math:`V_{max} \\bar t_d \\sqrt{n} / T`, exponential delays of mean ``t_d`` and ``n``
   pulses per window ``T``), of the filtered voltage, of the armature current, and the
   current's variance by frequency band (Welch, from a 0.2 s run recorded every 10 µs);
   and the power spectral density of the simulated waveform (sampled every 0.1 µs, at the
   reference gap) against that of its window means, which is what the servo sees;
2. **which states hold the step size**: the steps and rejections when a group of states is
   left out of the error norm (its absolute tolerance set to 1e30; a diagnosis only, the
   run is then not accurate in those states). With every state left out, what remains is
   the floor that the window events, the mode changes and the output rows force;
3. **the steps against the pulse window and the sensor's filter**, with the averaged model's
   steps on the same settings;
4. **what a smooth signal costs**: SciPy's ``RK45`` (the same Dormand-Prince 5(4) pair and RMS
   error norm) on the armature equation :math:`L\\,di/dt = u - R i` driven by a sinusoid that
   gives the current the amplitude of its measured 1-3 kHz band at 2 kHz, with the
   tolerances widened by :math:`\\sqrt{n}` for the run's ``n`` states (the kernel's norm is
   the RMS over all of them): the steps per window that no interpolation of the window means
   can avoid while the current keeps that band.

Run: ``python benchmarks/pulse_step_causes.py``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from unittest import mock

import numpy as np
from scipy import signal
from scipy.integrate import solve_ivp

import edmsim
from edmsim.components.process.equations import reference_gap_m
from edmsim.config.blocks import SystemParams
from edmsim.engine.system import System
from edmsim.simulation.experiments import system_of
from edmsim.studies.pulse_analysis import pulse_train

FAST = ("current_a",)
SPEEDS = ("motor_speed_rad_s", "screw_speed_rad_s")


@contextmanager
def left_out_of_the_error_norm(states: tuple[str, ...]) -> Iterator[None]:
    """Runs in this block measure no local error in ``states`` (``"*"``: in any state)."""
    atol = System.atol

    def loose(system: System, solver: edmsim.SolverParams) -> np.ndarray:
        tolerance = atol(system, solver).copy()
        for k, name in enumerate(system.state_names):
            if states == ("*",) or name in states:
                tolerance[k] = 1e30
        return tolerance

    with mock.patch.object(System, "atol", loose):
        yield


def steps(params: SystemParams) -> str:
    r = edmsim.simulate(params, "edm")
    windows = params.experiment.edm_duration_s / params.pulse.window_s
    per_window = f"{r.stats['steps'] / windows:5.1f} per window" if params.process.model == "pulse" else ""
    counts = f"steps {r.stats['steps']:>7} rejected {r.stats['rejected_steps']:>6} events {r.stats['events']:>6}"
    return f"{counts} {per_window}"


def noise(base: SystemParams) -> float:
    """Prints the noise statistics; returns the current's standard deviation in 1-3 kHz."""
    params = base.with_values({"experiment.edm_duration_s": 0.2, "solver.output_interval_s": 1e-5})
    r = edmsim.simulate(params, "edm")
    pr, window = params.process, params.pulse.window_s
    settled = slice(len(r["time_s"]) // 5, None)  # after the first 40 ms
    rows = round(window / params.solver.output_interval_s)
    means = np.asarray(r["gap_voltage_v"][settled][::rows])
    pulses = sum(np.asarray(r[f"pulses_{s}"]) for s in ("open", "normal", "arc", "short"))
    per_window = (pulses[-1] - pulses[len(pulses) // 5]) / (0.8 * params.experiment.edm_duration_s / window)
    renewal = pr.open_circuit_voltage_v * pr.reference_ignition_delay_s * math.sqrt(per_window) / window
    print(f"  pulses per {window * 1e3:g} ms window {per_window:.2f}; window-mean gap voltage sd {means.std():.2f} V "
          f"(renewal estimate from the delays alone {renewal:.2f} V)")
    band_sd = 0.0
    for name in ("measured_gap_voltage_v", "voltage_cmd_v", "current_a", "motor_speed_rad_s"):
        x = np.asarray(r[name][settled])
        f, psd = signal.welch(x - x.mean(), fs=1.0 / params.solver.output_interval_s, nperseg=4096)
        bands = [(0.0, 300.0), (300.0, 1e3), (1e3, 3e3), (3e3, 1e4), (1e4, math.inf)]
        shares = "  ".join(f"{psd[(f >= a) & (f < b)].sum() / psd.sum():.2f}" for a, b in bands)
        print(f"  {name:<24} sd {x.std():9.3g}   variance share <0.3 | 0.3-1 | 1-3 | 3-10 | >10 kHz: {shares}")
        if name == "current_a":
            band_sd = float(x.std() * math.sqrt(psd[(f >= 1e3) & (f < 3e3)].sum() / psd.sum()))
    return band_sd


def waveform_spectrum(params: SystemParams, duration_s: float = 0.2, dt_s: float = 1e-7) -> None:
    """Prints the PSD of the pulse waveform and of its window means at the reference gap."""
    pr, window = params.process, params.pulse.window_s
    table = pulse_train(params, reference_gap_m(params), duration_s)
    waveform = np.zeros(round(duration_s / dt_s))
    for start, delay, state in zip(table["start_s"], table["ignition_delay_s"], table["state"], strict=True):
        ignition = round((start + delay) / dt_s)
        waveform[round(start / dt_s):ignition] = pr.open_circuit_voltage_v
        if state != "open":
            level = pr.short_circuit_voltage_v if state == "short" else pr.arc_voltage_v
            waveform[ignition:round((start + delay + pr.pulse_on_time_s) / dt_s)] = level
    per_window = round(window / dt_s)
    windows = waveform.size // per_window
    waveform = waveform[: windows * per_window]
    means = np.repeat(waveform.reshape(windows, per_window).mean(axis=1), per_window)
    bands = [(300.0, 1e3), (1e3, 3e3), (3e3, 1e4)]
    for label, x in (("waveform", waveform), ("window means", means)):
        f, psd = signal.welch(x - x.mean(), fs=1.0 / dt_s, nperseg=2**16)
        levels = "  ".join(f"{psd[(f >= a) & (f < b)].mean():.3g}" for a, b in bands)
        print(f"  {label:<13} PSD in 0.3-1 | 1-3 | 3-10 kHz: {levels} V²/Hz")


def smooth_band_steps_per_window(params: SystemParams, amplitude_a: float, frequency_hz: float) -> float:
    """DP5 steps per pulse window on ``L di/dt = u - R i`` with ``i`` a sinusoid of ``amplitude_a``."""
    motor, solver = params.motor, params.solver
    resistance, inductance = motor.armature_resistance_ohm, motor.armature_inductance_h
    omega = 2.0 * math.pi * frequency_hz
    lag = math.atan(omega * inductance / resistance)
    drive_v = amplitude_a * math.hypot(resistance, omega * inductance)
    widen = math.sqrt(len(system_of(params, "edm").state_names))
    duration_s = 200 * params.pulse.window_s
    sol = solve_ivp(lambda t, i: (drive_v * np.sin(omega * t) - resistance * i) / inductance, (0.0, duration_s),
                    [-amplitude_a * math.sin(lag)], method="RK45", rtol=solver.rtol * widen, atol=solver.atol * widen)
    return (sol.t.size - 1) / 200


def main() -> None:
    warnings.simplefilter("ignore", edmsim.PlausibilityWarning)
    base = edmsim.lee2016().with_values(
        {"process.model": "pulse", "experiment.edm_duration_s": 0.5, "solver.output_interval_s": 1e-4}
    )
    base = base.with_solver(base.solver.replace(rtol=1e-8, max_steps=10**9))
    print("1. the noise the servo sees (seed 0, 0.2 s)")
    band_sd = noise(base)
    waveform_spectrum(base)
    print("   with pulse.window_s = 1 ms")
    noise(base.with_values({"pulse.window_s": 1e-3}))
    print("2. states left out of the error norm (0.5 s, rtol 1e-8)")
    for label, states in (("none", ()), ("the sensor's filter", ("measured_gap_voltage_v",)), ("the current", FAST),
                          ("the current and the speeds", FAST + SPEEDS), ("every state", ("*",))):
        with left_out_of_the_error_norm(states):
            print(f"  {label:<28} {steps(base)}")
    print("3. pulse window and sensor filter (0.5 s, rtol 1e-8): pulse model | average model")
    for changes in (
        {}, {"pulse.window_s": 1e-5, "solver.output_interval_s": 1e-5}, {"pulse.window_s": 1e-3},
        {"process.voltage_filter_time_s": 0.0}, {"process.voltage_filter_time_s": 1e-3},
        {"process.voltage_filter_time_s": 5e-3},
    ):
        params = base.with_values(changes)
        average = params.with_values({"process.model": "average"})
        label = ", ".join(f"{k.split('.')[1]} {v:g}" for k, v in changes.items() if k != "solver.output_interval_s")
        print(f"  {label or 'preset':<28} {steps(params)} | {steps(average)}")
    amplitude = math.sqrt(2.0) * band_sd
    print(f"4. a smooth 2 kHz current of amplitude {amplitude:.2f} A (the 1-3 kHz band's): DP5 needs "
          f"{smooth_band_steps_per_window(base, amplitude, 2e3):.1f} steps per window")


if __name__ == "__main__":
    main()
