"""The fast compiled solver against the independent SciPy DOP853 reference path (a different
integrator, step control, dense output and root finder on the same physics), and convergence
of the fast solver as its tolerance shrinks."""

from __future__ import annotations

import numpy as np
import pytest
from _support import column, run, touching_start

from edmsim import SystemParams
from edmsim.components.servo_drive import ST_BLOCKED
from edmsim.simulation.experiments import system_for
from edmsim.solver.reference import solve_reference

INTERVAL_S = 1e-4
DURATION_S = {"open-loop": 0.1, "servo": 0.2, "edm": 0.2}
REFERENCE_RTOL = (
    1e-11  # solve_reference's default: 1000x below the tightest fast run here
)
CASES = [(e, m) for e in DURATION_S for m in ("linear", "nonlinear")]


def _columns(experiment: str) -> dict[str, int]:
    return {name: k for k, name in enumerate(system_for(experiment).signal_names)}


def _reference(params: SystemParams, experiment: str, duration_s: float, **kwargs) -> np.ndarray:
    system = system_for(experiment)
    return solve_reference(system, system.pack(params), duration_s, INTERVAL_S, rtol=REFERENCE_RTOL, **kwargs)


@pytest.fixture(scope="module")
def references(preset: SystemParams) -> dict[tuple[str, str], np.ndarray]:
    refs = {}
    for experiment, model in CASES:
        refs[(experiment, model)] = _reference(preset.model(model), experiment, DURATION_S[experiment])
    return refs


def _relative_error(fast, ref: np.ndarray, name: str) -> float:
    """Largest error relative to the signal's excursion from its start."""
    k = fast.system.signal_index(name)
    truth = ref[:, k]
    scale = np.max(np.abs(truth - truth[0]))
    if (
        scale == 0.0
    ):  # a signal that never moves (the gap voltage filter off the EDM loop)
        return float(np.max(np.abs(column(fast, name) - truth)))
    err = np.abs(column(fast, name) - truth)
    return float(np.max(err) / scale)


def _after_backlash_impacts(ref: np.ndarray, params: SystemParams) -> np.ndarray:
    """Output times within 5 J_l / c after a backlash contact change (and one interval before)."""
    d = params.drivetrain
    j_load = d.screw_inertia_kg_m2 + d.ram_mass_kg * (d.lead_m / (2 * np.pi)) ** 2
    window = 5 * j_load / params.backlash.contact_damping_nm_s_per_rad
    t = ref[:, 0]
    near = np.zeros(t.shape, dtype=bool)
    for tc in t[np.flatnonzero(np.diff(ref[:, _columns("servo")["backlash_mode"]])) + 1]:
        near |= (t >= tc - INTERVAL_S) & (t <= tc + window)
    return near


@pytest.mark.parametrize(("experiment", "model"), CASES, ids=[f"{e}-{m}" for e, m in CASES])
def test_fast_solver_agrees_with_the_reference_within_its_tolerance(
    preset: SystemParams, references: dict, experiment: str, model: str
) -> None:
    """Error relative to each signal's excursion, in units of rtol = 1e-6:

    * positions, angles, gap, measured gap voltage: <= 10 rtol everywhere;
    * speeds (motor, electrode): <= 30 rtol everywhere, within 5 J_l / c of a backlash
      impact too. There the damping torque c dphi/dt switches on at once, so the screw
      acceleration jumps, and an impact instant off by dt leaves a speed error of the jump
      times dt that the contact damping wipes out only with time constant J_l / c. The
      instant is therefore refined on true steps, not left where a long step's interpolant
      put it. (The electrode speed after a contact onset erred 230 rtol here, and did not
      follow rtol, while the contact's pushing-only clip was a kink inside the contact mode;
      with the clip a mode change it is within the bound.)
    """
    rtol = 1e-6
    params = preset.model(model)
    fast = run(
        params,
        experiment,
        DURATION_S[experiment],
        rtol=rtol,
        atol=rtol * 1e-3,
        output_interval_s=INTERVAL_S,
    )
    ref = references[(experiment, model)]
    signals = system_for(experiment).signal_names
    assert not np.isnan(ref).any()
    near_impacts = _after_backlash_impacts(ref, params)
    assert near_impacts.any() == (model == "nonlinear"), "precondition: the nonlinear runs have backlash impacts"
    positions = [
        name
        for name in ("motor_angle_rad", "electrode_position_m", "gap_m", "measured_gap_voltage_v")
        if name in signals
    ]
    for name in positions:
        assert _relative_error(fast, ref, name) <= 10 * rtol, name
    for name in ("motor_speed_rad_s", "electrode_velocity_m_s"):
        assert _relative_error(fast, ref, name) <= 30 * rtol, name
    # the modes (stick/slip, backlash side, contact) agree at almost every output time
    for name in ("friction_mode", "backlash_mode", "stop_mode"):
        k = _columns(experiment)[name]
        assert np.mean(column(fast, name) != ref[:, k]) <= 0.001, name


@pytest.mark.parametrize("experiment", ["servo", "edm"])
def test_sampled_controller_agrees_with_the_reference(
    preset: SystemParams, experiment: str
) -> None:
    params = preset.with_values({"controller.sample_period_s": 2e-4})
    rtol, duration = 1e-6, 0.1
    ref = _reference(params, experiment, duration)
    fast = run(
        params,
        experiment,
        duration,
        rtol=rtol,
        atol=rtol * 1e-3,
        output_interval_s=INTERVAL_S,
    )
    assert _relative_error(fast, ref, "electrode_position_m") <= 10 * rtol


def test_error_against_the_reference_falls_with_the_tolerance(
    preset: SystemParams, references: dict
) -> None:
    """Nonlinear EDM run (friction, stiction, Stribeck, backlash, saturation, dead zone):
    the error falls monotonically, stays within 10 rtol, and roughly in proportion to rtol
    (log-log slope between 0.5 and 1.5 over four decades)."""
    ref = references[("edm", "nonlinear")]
    rtols = [1e-4, 1e-6, 1e-8]
    errors = []
    for rtol in rtols:
        fast = run(
            preset,
            "edm",
            DURATION_S["edm"],
            rtol=rtol,
            atol=rtol * 1e-3,
            output_interval_s=INTERVAL_S,
        )
        errors.append(_relative_error(fast, ref, "electrode_position_m"))
    assert errors[0] > errors[1] > errors[2], errors
    for rtol, err in zip(rtols, errors, strict=True):
        assert err <= 10 * rtol, (rtol, err)
    slope = np.log10(errors[0] / errors[-1]) / np.log10(rtols[0] / rtols[-1])
    assert 0.5 <= slope <= 1.5, (slope, errors)


# --- runs where the electrode touches the workpiece -------------------------------------------
class NoProgress(RuntimeError):
    """The reference solver keeps restarting without advancing in time."""


@pytest.fixture()
def budgeted_solve_ivp(monkeypatch: pytest.MonkeyPatch):
    """Wrap the reference's solve_ivp with a call budget, so a loop that never advances fails
    fast instead of hanging (a 5-100 ms run needs one call per event or sample: < 200)."""
    from edmsim.solver import reference

    real = reference.solve_ivp
    calls = {"n": 0}

    def budgeted(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] > 500:
            raise NoProgress(
                f"500 solve_ivp restarts, the last at t = {args[1][0]!r} s"
            )
        return real(*args, **kwargs)

    monkeypatch.setattr(reference, "solve_ivp", budgeted)
    return calls


# Switching semantics: the reference must follow the kernel's "a guard strictly below zero
# leaves the mode", also where solve_ivp sees no sign change or a guard sits at exactly 0.
def test_reference_lets_go_of_the_electrode_when_the_motor_pulls_back(
    preset: SystemParams, budgeted_solve_ivp
) -> None:
    """A workpiece can only push: with a rigid gear the electrode may rest on it only while
    the motor torque Kt i pushes down (i >= 0). No derivative action: the electrode overshoots."""
    params = preset.with_values({"controller.kd_v_s_per_m": 0.0}).linear()
    ref = _reference(params, "edm", 0.1)
    fast = run(params, "edm", 0.1, rtol=1e-8, atol=1e-11, output_interval_s=INTERVAL_S)
    assert column(fast, "impact_loss_j")[-1] > 0.0, (
        "precondition: the electrode must hit the workpiece"
    )
    fast_held = column(fast, "stop_mode") == ST_BLOCKED
    assert np.all(
        column(fast, "current_a")[fast_held] >= 0.0
    )  # the fast solver obeys it
    k = _columns("edm")
    held = ref[:, k["stop_mode"]] == ST_BLOCKED
    assert np.all(ref[held, k["current_a"]] >= 0.0), (
        f"{held.sum()} samples held with the motor pulling back"
    )


@pytest.mark.parametrize("model", ["linear", "nonlinear"])
def test_fast_solver_agrees_with_the_reference_on_a_run_with_electrode_impacts(
    preset: SystemParams, model: str, budgeted_solve_ivp
) -> None:
    params = preset.with_values({"controller.kd_v_s_per_m": 0.0}).model(model)
    rtol = 1e-7
    ref = _reference(params, "edm", 0.1)
    fast = run(
        params, "edm", 0.1, rtol=rtol, atol=rtol * 1e-3, output_interval_s=INTERVAL_S
    )
    assert column(fast, "impact_loss_j")[-1] > 0.0, (
        "precondition: the electrode must hit the workpiece"
    )
    assert _relative_error(fast, ref, "electrode_position_m") <= 10 * rtol


def test_reference_retracts_an_electrode_that_starts_on_the_workpiece(
    preset: SystemParams, budgeted_solve_ivp
) -> None:
    params = preset.linear()
    ref = _reference(params, "edm", 5e-3, x0=touching_start(params))  # gap exactly 0
    gap = _columns("edm")["gap_m"]
    assert ref[0, gap] == 0.0
    assert (
        ref[-1, gap] > 0.0
    )  # short circuit: the servo backs off (the fast solver does)
