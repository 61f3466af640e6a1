"""edmsim against the tools a user would otherwise pick, side by side in one run.

The model is the closed-loop nonlinear servo of the ``lee2016`` preset: DC motor, Stribeck
friction with stiction, elastic backlash, lead screw and ram, +-24 V saturation and a
filtered PID (clamping anti-windup) on the electrode position. The drive dead band is off,
as the issue's model list has none. It runs for 0.2 s, 2 s and 20 s (the motor sticks at
about 0.57 s and rests), at rtol 1e-6 and 1e-8 for every tool, atol 1e-9 (edmsim's atol is
relative to each state's scale, the peers' is absolute on the same SI states).

* edmsim: the compiled kernel, ``solver.method = "auto"`` (Dormand-Prince 5(4), Rodas4 in
  stiff phases; the default) and ``"dopri5"``, guards located inside every step; and the
  whole public call ``edmsim.simulate(params, "servo", signals=[...])``, parameters in,
  result out, recording the electrode position (what the peers record) or every signal
  (*all signals*). The *matched error* row is ``simulate()`` at the loosest of rtol 1e-6,
  1e-7 and 1e-8 whose error is no worse than the careful LSODA peer's at the row's rtol.
* SciPy ``solve_ivp`` with LSODA, two right-hand sides of the same equations:
  *careful*, as a careful user writes it (the state unpacked to Python floats, constants in
  local variables, a list returned), and *NumPy scalars* (indexing the state array, a dict of
  constants, ``np.array`` returned), as the peer was first written here.
* python-control: ``nlsys`` plant + ``nlsys`` PID, ``interconnect``,
  ``input_output_response`` with LSODA (like for like) and RK45, at 0.2 s (and 2 s without
  ``--quick``; 20 s is out of its reach in a benchmark's time).

The peers run the same equations as a user writes them for a memoryless right-hand side:
the stuck state as a Karnopp band (``|omega| < 1e-3 rad/s`` with the applied torque below
breakaway holds the shaft, pulling its speed to zero with a 10 us time constant), the
contact, saturation and clamp as state functions. The reference is edmsim's independent
reference path (SciPy DOP853 at rtol 1e-11 with event location on the mode-switched model);
each tool's error is its largest electrode-position error against it on a common 0.1 ms grid.

Times are CPU seconds of this process (``time.process_time``), the least of repeated runs
after a warm-up (the least is the run that the machine's other work disturbed least; every
tool is timed the same way), so compilation is excluded; it is measured apart, in fresh
processes: cold (empty kernel and numba caches) and warm (the caches the cold one filled).

Every tool writes the electrode position on the common 0.1 ms grid (edmsim writes its 23
signals there). The *end state only* rows time edmsim (a row every 0.1 s) and the careful
LSODA peer (no ``t_eval``) once more without that grid: the cost of the integration alone,
which is what grows with simulated time in a settled phase; their error is at the end. The
*grid alone* row times compiled code that only allocates edmsim's output array (the grid's
rows by the 24 columns, float64) and writes it once: a floor under edmsim's time with the
grid, whatever its integrator, so careful LSODA / grid alone bounds the ratio it can reach.

Run: ``python benchmarks/bench_peers.py`` (``--quick``: fewer repetitions, python-control at
0.2 s only, no batch scaling). Ratios are what to quote: these machines are shared and noisy.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

import control as ct
import numpy as np
from numba import njit
from scipy.integrate import solve_ivp

import edmsim
from edmsim.simulation.batch import simulate_batch
from edmsim.simulation.experiments import system_for
from edmsim.solver.reference import solve_reference

DURATIONS_S = (0.2, 2.0, 20.0)
RTOLS = (1e-6, 1e-8)
ATOL = 1e-9
GRID_S = 1e-4
END_GRID_S = 0.1  # the "end state only" runs: a row every 0.1 s (3 to 201 rows), next to 2 001 to 200 001
KARNOPP_BAND_RAD_S = 1e-3
HOLD_TIME_S = 1e-5  # the Karnopp band pulls a held shaft's speed to zero with this time constant (with 1e-4,
# LSODA stalls at the sticking instant: the speed decays slowly at the band's edge and its finite-difference
# Jacobian straddles the edge; measured 5e5 evaluations for 1e-7 s there)


def benchmark_params(duration_s: float, rtol: float = 1e-8, method: str = "auto") -> edmsim.SystemParams:
    """The preset with the dead band off, the servo duration, tolerances and method set."""
    return edmsim.lee2016().with_values(
        {
            "dead_zone.enabled": False,
            "experiment.servo_duration_s": duration_s,
            "solver.output_interval_s": GRID_S,
            "solver.rtol": rtol,
            "solver.atol": ATOL,
            "solver.method": method,
        }
    )


def _constants(params: edmsim.SystemParams) -> dict[str, float]:
    m, f, b, d, c, s, e = (
        params.motor, params.friction, params.backlash, params.drivetrain, params.controller,
        params.saturation, params.experiment,
    )
    r = d.lead_m / (2 * math.pi)
    return {
        "R": m.armature_resistance_ohm, "L": m.armature_inductance_h, "Kt": m.torque_constant_nm_per_a,
        "Ke": m.back_emf_constant_v_s_per_rad, "Jm": m.rotor_inertia_kg_m2, "Bm": m.viscous_friction_nm_s_per_rad,
        "Tc": f.coulomb_torque_nm, "Ts": f.breakaway_torque_nm, "ws": f.stribeck_velocity_rad_s,
        "b": b.half_width_rad, "k": b.contact_stiffness_nm_per_rad, "c": b.contact_damping_nm_s_per_rad,
        "n": d.gear_ratio, "JL": d.screw_inertia_kg_m2 + d.ram_mass_kg * r * r,
        "Bs": d.screw_viscous_friction_nm_s_per_rad, "r": r, "kp": c.kp_v_per_m, "ki": c.ki_v_per_m_s,
        "kd": c.kd_v_s_per_m, "Tf": c.derivative_filter_time_s, "Vlim": s.voltage_limit_v,
        "z0": e.initial_electrode_position_m, "zref": e.servo_target_position_m,
    }


def initial_state(k: dict[str, float]) -> np.ndarray:
    return np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, k["z0"] - k["zref"]])


# --- the NumPy-scalar peer: indexing arrays, a dict of constants, np.array returned -------------
def plant_derivative(x: np.ndarray, u: float, k: dict[str, float]) -> np.ndarray:
    """Motor (eq. 1-2), Stribeck friction with a Karnopp stick band (eq. 3), elastic backlash."""
    i, wm, thm, ws, ths = x
    v = min(max(u, -k["Vlim"]), k["Vlim"])
    phi, dphi = thm / k["n"] - ths, wm / k["n"] - ws
    if phi > k["b"]:
        tc = max(k["k"] * (phi - k["b"]) + k["c"] * dphi, 0.0)
    elif phi < -k["b"]:
        tc = min(k["k"] * (phi + k["b"]) + k["c"] * dphi, 0.0)
    else:
        tc = 0.0
    applied = k["Kt"] * i - tc / k["n"]
    if abs(wm) < KARNOPP_BAND_RAD_S and abs(applied) <= k["Ts"]:
        dwm = -wm / HOLD_TIME_S  # held: the band's speed is pulled to zero
    else:
        sgn = math.copysign(1.0, wm if abs(wm) >= KARNOPP_BAND_RAD_S else applied)
        tf = sgn * (k["Tc"] + (k["Ts"] - k["Tc"]) * math.exp(-((wm / k["ws"]) ** 2)))
        dwm = (applied - k["Bm"] * wm - tf) / k["Jm"]
    return np.array([(v - k["R"] * i - k["Ke"] * wm) / k["L"], dwm, wm, (tc - k["Bs"] * ws) / k["JL"], ws])


def pid_output(e: float, xi: float, xf: float, k: dict[str, float]) -> float:
    return k["kp"] * e + xi + k["kd"] * (e - xf) / k["Tf"]


def pid_derivative(e: float, xi: float, xf: float, k: dict[str, float]) -> tuple[float, float]:
    held = abs(pid_output(e, xi, xf, k)) >= k["Vlim"]
    return (0.0 if held else k["ki"] * e), (e - xf) / k["Tf"]


def numpy_scalar_rhs(params: edmsim.SystemParams) -> Callable[[float, np.ndarray], np.ndarray]:
    k = _constants(params)

    def f(t: float, x: np.ndarray) -> np.ndarray:
        e = k["z0"] - k["r"] * x[4] - k["zref"]
        u = pid_output(e, x[5], x[6], k)
        return np.concatenate([plant_derivative(x[:5], u, k), pid_derivative(e, x[5], x[6], k)])

    return f


# --- the careful peer: Python floats and local constants ----------------------------------------
def careful_rhs(params: edmsim.SystemParams) -> Callable[[float, np.ndarray], list[float]]:
    """The same equations on Python floats: one ``tolist()``, locals, a list returned."""
    k = _constants(params)
    R, L, Kt, Ke, Jm, Bm = k["R"], k["L"], k["Kt"], k["Ke"], k["Jm"], k["Bm"]
    Tc, dTs, ws_s, Ts = k["Tc"], k["Ts"] - k["Tc"], k["ws"], k["Ts"]
    b, kc, cc, n, JL, Bs, r = k["b"], k["k"], k["c"], k["n"], k["JL"], k["Bs"], k["r"]
    kp, ki, kd_tf, Tf, Vlim, offset = k["kp"], k["ki"], k["kd"] / k["Tf"], k["Tf"], k["Vlim"], k["z0"] - k["zref"]
    band, exp, copysign = KARNOPP_BAND_RAD_S, math.exp, math.copysign

    def f(t: float, x: np.ndarray) -> list[float]:
        i, wm, thm, ws, ths, xi, xf = x.tolist()
        e = offset - r * ths
        u = kp * e + xi + kd_tf * (e - xf)
        dxi = 0.0 if abs(u) >= Vlim else ki * e
        v = Vlim if u > Vlim else (-Vlim if u < -Vlim else u)
        phi, dphi = thm / n - ths, wm / n - ws
        if phi > b:
            tc = max(kc * (phi - b) + cc * dphi, 0.0)
        elif phi < -b:
            tc = min(kc * (phi + b) + cc * dphi, 0.0)
        else:
            tc = 0.0
        applied = Kt * i - tc / n
        if -band < wm < band and abs(applied) <= Ts:
            dwm = -wm / HOLD_TIME_S
        else:
            slip = wm if abs(wm) >= band else applied
            tf = copysign(Tc + dTs * exp(-((wm / ws_s) ** 2)), slip)
            dwm = (applied - Bm * wm - tf) / Jm
        return [(v - R * i - Ke * wm) / L, dwm, wm, (tc - Bs * ws) / JL, ws, dxi, (e - xf) / Tf]

    return f


def scipy_run(rhs: Callable[..., Any], params: edmsim.SystemParams, grid: np.ndarray, rtol: float) -> np.ndarray:
    k = _constants(params)
    sol = solve_ivp(rhs, (0.0, grid[-1]), initial_state(k), method="LSODA", rtol=rtol, atol=ATOL, t_eval=grid)
    return k["z0"] - k["r"] * sol.y[4]


def control_system(params: edmsim.SystemParams) -> ct.InterconnectedSystem:
    k = _constants(params)
    plant = ct.nlsys(
        lambda t, x, u, p: plant_derivative(x, u[0], k),
        lambda t, x, u, p: np.array([k["z0"] - k["r"] * x[4]]),
        inputs=["u"], outputs=["z"], states=["i", "wm", "thm", "ws", "ths"], name="plant",
    )
    pid = ct.nlsys(
        lambda t, x, u, p: np.array(pid_derivative(u[0] - k["zref"], x[0], x[1], k)),
        lambda t, x, u, p: np.array([pid_output(u[0] - k["zref"], x[0], x[1], k)]),
        inputs=["z"], outputs=["u"], states=["xi", "xf"], name="pid",
    )
    return ct.interconnect([plant, pid], connections=[["plant.u", "pid.u"], ["pid.z", "plant.z"]], outlist=["plant.z"])


def control_run(system: ct.InterconnectedSystem, params: edmsim.SystemParams, grid: np.ndarray, method: str,
                rtol: float) -> np.ndarray:
    resp = ct.input_output_response(
        system, grid, 0.0, initial_state(_constants(params)), solve_ivp_method=method,
        solve_ivp_kwargs={"rtol": rtol, "atol": ATOL},
    )
    return np.asarray(resp.outputs).ravel()


def simulate_call(params: edmsim.SystemParams, signals: list[str] | None) -> tuple[np.ndarray, dict[str, int]]:
    """Electrode position and solver statistics of one whole ``edmsim.simulate`` call."""
    result = edmsim.simulate(params, "servo", signals=signals)
    return result["electrode_position_m"], result.stats


def edmsim_run(params: edmsim.SystemParams) -> tuple[np.ndarray, dict[str, int]]:
    """Electrode position of one kernel run on its output grid, and the solver statistics."""
    system = system_for("servo")
    run = system.run(system.pack(params), params.experiment.servo_duration_s, params.solver)
    return run.column("electrode_position_m"), run.stats


def scipy_end(rhs: Callable[..., Any], params: edmsim.SystemParams, duration_s: float, rtol: float) -> float:
    """The careful peer without an output grid: the electrode position at the end."""
    k = _constants(params)
    sol = solve_ivp(rhs, (0.0, duration_s), initial_state(k), method="LSODA", rtol=rtol, atol=ATOL)
    return float(k["z0"] - k["r"] * sol.y[4, -1])


@njit
def _write_once(out: np.ndarray) -> None:
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            out[i, j] = i + j


def grid_alone(rows: int, columns: int, repeats: int) -> float:
    """Least CPU time to allocate an output array of ``rows`` by ``columns`` and write it once."""
    _write_once(np.empty((2, columns)))
    return cpu(lambda: _write_once(np.empty((rows, columns))), repeats)[0]


def cpu(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """Least CPU time of ``repeats`` runs after a warm-up, and the last value."""
    value = fn()
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        value = fn()
        times.append(time.process_time() - t0)
    return min(times), value


_CHILD = """
import time
t0, w0 = time.process_time(), time.perf_counter()
import edmsim
from edmsim.simulation.experiments import system_for
p = edmsim.lee2016()
s = system_for("servo")
s.run(s.pack(p), 0.2, p.solver)
print(time.process_time() - t0, time.perf_counter() - w0)
"""


def compile_times() -> tuple[tuple[float, float], tuple[float, float]]:
    """(CPU, wall) seconds of a fresh process that imports edmsim and runs the 0.2 s servo once:
    with empty kernel and numba caches, then again with the caches the first one filled."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, EDMSIM_CACHE_DIR=cache, NUMBA_CACHE_DIR=cache)
        measured = []
        for _ in range(2):
            out = subprocess.run([sys.executable, "-c", _CHILD], env=env, capture_output=True, text=True, check=True)
            cpu_s, wall_s = map(float, out.stdout.split()[-2:])
            measured.append((cpu_s, wall_s))
    return measured[0], measured[1]


def _line(rtol: float, name: str, secs: float, base: float, err: float, steps: str) -> None:
    print(f"{rtol:>6g}  {name:<34}{secs * 1e3:>8.2f} ms{secs / base:>14.1f}x{err * 1e9:>9.3g} nm{steps:>9}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="3 repetitions, python-control at 0.2 s only, no batch scaling")
    args = parser.parse_args()
    repeats = 3 if args.quick else 7
    servo = system_for("servo")
    print("Closed-loop nonlinear servo; CPU time, the least of the repeats after a warm-up (compilation "
          f"excluded); atol {ATOL:g}; error = largest electrode-position error against the reference (end "
          "only: at the end)")
    for duration in DURATIONS_S:
        grid = np.arange(round(duration / GRID_S) + 1) * GRID_S
        p_ref = benchmark_params(duration)
        t0 = time.perf_counter()
        reference = solve_reference(servo, servo.pack(p_ref), duration, GRID_S)[:, servo.signal_index(
            "electrode_position_m")]
        print(f"\n=== {duration:g} s simulated (reference: {time.perf_counter() - t0:.0f} s of wall time) ===")
        print(f"{'rtol':>6}  {'tool':<34}{'CPU':>11}{'time / edmsim':>15}{'error':>12}{'steps':>9}")
        control = control_system(p_ref) if duration <= (0.2 if args.quick else 2.0) else None
        grid_secs = grid_alone(grid.size, servo.n_signals, repeats)
        for rtol in RTOLS:
            rows: list[tuple[str, float, float, str]] = []
            for method in ("auto", "dopri5"):
                p = benchmark_params(duration, rtol, method)
                secs, (z, stats) = cpu(lambda p=p: edmsim_run(p), repeats)
                rows.append((f"edmsim {method}", secs, float(np.max(np.abs(z - reference))), str(stats["steps"])))
            p = benchmark_params(duration, rtol)
            for name, signals in (("edmsim.simulate(), position", ["electrode_position_m"]),
                                  ("edmsim.simulate(), all signals", None)):
                secs, (z, stats) = cpu(lambda p=p, s=signals: simulate_call(p, s), repeats)
                rows.append((name, secs, float(np.max(np.abs(z - reference))), str(stats["steps"])))
            peer_reps = max(1, repeats // 2) if duration >= 20.0 else repeats
            for name, make in (("SciPy LSODA, careful (floats)", careful_rhs),
                               ("SciPy LSODA, NumPy scalars", numpy_scalar_rhs)):
                rhs = make(p_ref)
                secs, z = cpu(lambda rhs=rhs, q=p_ref, g=grid, r=rtol: scipy_run(rhs, q, g, r), peer_reps)
                rows.append((name, secs, float(np.max(np.abs(z - reference))), ""))
            if control is not None:
                for method in ("LSODA", "RK45"):
                    secs, z = cpu(lambda m=method, c=control, q=p_ref, g=grid, r=rtol: control_run(c, q, g, m, r), 1)
                    rows.append((f"python-control {method}", secs, float(np.max(np.abs(z - reference))), ""))
            careful_secs, careful_err = next((secs, err) for name, secs, err, _ in rows if "careful" in name)
            for loose in (1e-6, 1e-7, 1e-8):
                p = benchmark_params(duration, loose)
                secs, (z, stats) = cpu(lambda p=p: simulate_call(p, ["electrode_position_m"]), repeats)
                err = float(np.max(np.abs(z - reference)))
                if err <= careful_err:
                    rows.append((f"simulate(), matched error ({loose:g})", secs, err, str(stats["steps"])))
                    break
            for name, secs, err, steps in rows:
                _line(rtol, name, secs, rows[0][1], err, steps)
            for name, secs, _, _ in rows[2:4]:
                print(f"{rtol:>6g}  careful LSODA / {name}: {careful_secs / secs:.1f}x")
            if rows[-1][0].startswith("simulate(), matched"):
                print(f"{rtol:>6g}  careful LSODA / {rows[-1][0]}: {careful_secs / rows[-1][1]:.1f}x")
            p_end = benchmark_params(duration, rtol).with_values({"solver.output_interval_s": END_GRID_S})
            end_secs, (z_end, stats) = cpu(lambda p=p_end: edmsim_run(p), repeats)
            rhs = careful_rhs(p_ref)
            peer_secs, peer_z = cpu(lambda rhs=rhs, q=p_ref, d=duration, r=rtol: scipy_end(rhs, q, d, r), peer_reps)
            _line(rtol, "edmsim auto, end state only", end_secs, end_secs, abs(z_end[-1] - reference[-1]),
                  str(stats["steps"]))
            _line(rtol, "SciPy LSODA careful, end only", peer_secs, end_secs, abs(peer_z - reference[-1]), "")
            print(f"{rtol:>6g}  {f'the grid alone ({grid.size} x {servo.n_signals})':<34}{grid_secs * 1e3:>8.2f} ms"
                  f"   careful LSODA / grid alone {careful_secs / grid_secs:.1f}x")

    (cold_cpu, cold_wall), (warm_cpu, warm_wall) = compile_times()
    print("\nCompile (excluded above), a fresh process importing edmsim and running the 0.2 s servo once:")
    print(f"  cold (empty caches): {cold_cpu:.1f} s CPU, {cold_wall:.1f} s wall")
    print(f"  warm (cached):       {warm_cpu:.2f} s CPU, {warm_wall:.2f} s wall")

    if not args.quick:
        params = benchmark_params(0.2)
        print("\nBatch throughput (simulate_batch, all cores, wall time; Kp varied +-10 %, 0.2 s each)")
        print(f"{'variants':>9}{'wall':>10}{'variants/s':>12}")
        for n in (10, 100, 1000):
            variants = [params.with_values({"controller.kp_v_per_m": kp}) for kp in np.linspace(1.8e5, 2.2e5, n)]
            simulate_batch(variants, "servo")
            t0 = time.perf_counter()
            simulate_batch(variants, "servo")
            wall = time.perf_counter() - t0
            print(f"{n:>9}{wall:>9.3f}s{n / wall:>12.0f}")


if __name__ == "__main__":
    main()
