"""The LuGre friction law (``friction.kind = "lugre"``, Canudas de Wit et al. 1995): its
steady state is the Stribeck map, below breakaway the shaft deflects like a spring and does
not slide, a reversing torque traces the analytic presliding hysteresis loop, the
compensated PID reads the law's curve, and the TOML block loads with one-sentence errors."""

from __future__ import annotations

import dataclasses
import math
import tomllib
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import edmsim
from edmsim import ParameterError, PlausibilityWarning, SystemParams
from edmsim.components.controllers import compensated_pid
from edmsim.components.friction import lugre
from edmsim.components.friction.lugre import bristle_rate_rad_s, friction_torque_nm
from edmsim.config.blocks import parameter_info


@pytest.fixture(scope="module")
def params() -> SystemParams:
    """lee2016 with the LuGre law at its defaults."""
    return edmsim.lee2016().with_values({"friction.kind": "lugre"})


def _slots(params: SystemParams) -> np.ndarray:
    return np.array(lugre.COMPONENT.packed(params), dtype=float)


def _stribeck_nm(fr: lugre.LuGreParams, speed: float) -> float:
    """``sgn(w) g(w) + sigma_2 w``, written out here from the paper."""
    g = fr.coulomb_torque_nm + (fr.breakaway_torque_nm - fr.coulomb_torque_nm) * math.exp(
        -((speed / fr.stribeck_velocity_rad_s) ** 2)
    )
    return math.copysign(g, speed) + fr.viscous_friction_nm_s_per_rad * speed


@pytest.mark.parametrize("speed", [-40.0, -3.0, 0.5, 2.0, 5.0, 12.0, 300.0])
def test_steady_state_friction_at_constant_speed_is_the_stribeck_map(params: SystemParams, speed: float) -> None:
    fr = params.with_values({"friction.viscous_friction_nm_s_per_rad": 2e-6}).friction
    assert isinstance(fr, lugre.LuGreParams)
    p = _slots(params.with_values({"friction.viscous_friction_nm_s_per_rad": 2e-6}))
    settle_s = fr.breakaway_torque_nm / (fr.bristle_stiffness_nm_per_rad * abs(speed))  # the slowest time constant
    sol = solve_ivp(lambda t, z: [bristle_rate_rad_s(z[0], speed, p)], (0.0, 60.0 * settle_s), [0.0],
                    method="LSODA", rtol=1e-12, atol=1e-16)
    assert sol.success
    torque = friction_torque_nm(sol.y[0, -1], speed, p)
    assert torque == pytest.approx(_stribeck_nm(fr, speed), rel=1e-9)


def test_the_drive_in_steady_open_loop_motion_feels_the_stribeck_map(params: SystemParams) -> None:
    """In the whole drive at a steady speed the LuGre torque is the map, and the motor's torque
    balance ``K_t i = (B_m + B_s / n^2) w + T_f`` closes with it: the law is wired to the shaft."""
    m, d = params.motor, params.drivetrain
    b_eq = m.viscous_friction_nm_s_per_rad + d.screw_viscous_friction_nm_s_per_rad / d.gear_ratio**2
    for volts in (1.0, 1.5, 6.0):  # 0.5 s: 30 mechanical time constants, the transient gone to 1e-13
        steady = params.with_values({"experiment.open_loop_voltage_v": volts, "experiment.open_loop_duration_s": 0.5})
        run = edmsim.simulate(steady, "open-loop")
        speed, current, torque = run["motor_speed_rad_s"][-1], run["current_a"][-1], run["friction_torque_nm"][-1]
        assert torque == pytest.approx(_stribeck_nm(params.friction, speed), rel=1e-6), volts  # type: ignore[arg-type]
        assert m.torque_constant_nm_per_a * current == pytest.approx(b_eq * speed + torque, rel=1e-5), volts


def _held_open_loop(params: SystemParams, torque_nm: float) -> edmsim.SimulationResult:
    """The open loop under the voltage whose stalled current gives ``torque_nm`` on the shaft
    (below the typical range of the step voltage, which warns)."""
    m = params.motor
    volts = params.dead_zone.half_width_v + torque_nm * m.armature_resistance_ohm / m.torque_constant_nm_per_a
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlausibilityWarning)
        return edmsim.simulate(params.with_values({"experiment.open_loop_voltage_v": volts}), "open-loop")


def test_below_breakaway_the_shaft_deflects_like_a_spring_and_does_not_slide(params: SystemParams) -> None:
    """At rest the bristles hold the torque, ``sigma_0 z = T``; the shaft's displacement tends to
    the spring's ``T / sigma_0`` as ``T / T_S`` goes to 0 (its excess is first order in it), the
    shaft stays put below breakaway and slides above it."""
    fr = params.friction
    assert isinstance(fr, lugre.LuGreParams)
    sigma0 = fr.bristle_stiffness_nm_per_rad
    excess = {}
    for fraction in (0.01, 0.05):
        torque = fraction * fr.breakaway_torque_nm
        run = _held_open_loop(params, torque)
        angle = run["motor_angle_rad"]
        assert run["bristle_deflection_rad"][-1] == pytest.approx(torque / sigma0, rel=1e-6)
        assert abs(run["motor_speed_rad_s"][-1]) < 1e-9
        assert np.max(np.abs(angle)) < 2.0 * torque / sigma0  # bounded: an underdamped spring overshoots < 100 %
        excess[fraction] = angle[-1] / (torque / sigma0) - 1.0
        assert 0.0 < excess[fraction] < 2.0 * fraction
    assert excess[0.01] / excess[0.05] == pytest.approx(0.2, abs=0.03)
    held = _held_open_loop(params, 0.9 * fr.coulomb_torque_nm)  # still below breakaway: held, not sliding
    angle = held["motor_angle_rad"]
    half = len(angle) // 2
    assert angle[-1] == pytest.approx(angle[half], rel=1e-6)
    assert 0.0 < angle[-1] < 3.0 * fr.breakaway_torque_nm / sigma0
    slid = _held_open_loop(params, 1.5 * fr.breakaway_torque_nm)  # above breakaway: it slides
    assert slid["motor_angle_rad"][-1] > 100.0 * fr.breakaway_torque_nm / sigma0


def _loop_work_j(params: SystemParams, amplitude_nm: float, frequency_hz: float) -> float:
    """``oint T_f dtheta`` over the third period of a rotor of the motor's inertia under
    ``A sin(2 pi f t)``, the LuGre torque its only friction."""
    p = _slots(params)
    inertia = params.motor.rotor_inertia_kg_m2
    omega_f = 2.0 * math.pi * frequency_hz

    def rhs(t: float, y: np.ndarray) -> list[float]:
        _, speed, z, _ = y
        torque = friction_torque_nm(z, speed, p)
        return [speed, (amplitude_nm * math.sin(omega_f * t) - torque) / inertia, bristle_rate_rad_s(z, speed, p),
                torque * speed]

    period = 1.0 / frequency_hz
    sol = solve_ivp(rhs, (0.0, 3.0 * period), [0.0, 0.0, 0.0, 0.0], method="LSODA", rtol=1e-9,
                    atol=[1e-14, 1e-12, 1e-14, 1e-16], dense_output=True)
    assert sol.success
    return float(sol.sol(3.0 * period)[3] - sol.sol(2.0 * period)[3])


def test_a_reversing_torque_traces_the_dissipative_presliding_hysteresis_loop(params: SystemParams) -> None:
    """Quasi-static (``g = T_S`` at these speeds), ``dz/dtheta = 1 -+ u`` with ``u = sigma_0 z /
    T_S`` gives the loop's work ``4 (T_S^2 / sigma_0) (atanh(a) - a)`` for a torque amplitude
    ``a T_S``: positive (the friction takes energy: the loop runs in the dissipative sense)
    and rate-independent, where a linear spring-damper's would vanish with the rate. The
    damping ``sigma_1`` adds work in proportion to the frequency, so the two slow loops,
    extrapolated to zero frequency, give the quasi-static work."""
    fr = params.friction
    assert isinstance(fr, lugre.LuGreParams)
    amplitude = 0.8 * fr.coulomb_torque_nm
    a = amplitude / fr.breakaway_torque_nm
    analytic = 4.0 * fr.breakaway_torque_nm**2 / fr.bristle_stiffness_nm_per_rad * (math.atanh(a) - a)
    slow, slower = _loop_work_j(params, amplitude, 1.0), _loop_work_j(params, amplitude, 0.5)
    assert slow > slower > 0.0
    assert slower == pytest.approx(slow, rel=0.02)  # rate-independent to 1 %: halving the rate keeps the loop
    assert 2.0 * slower - slow == pytest.approx(analytic, rel=1e-3)


def test_compensated_pid_reads_the_lugre_curve_and_its_servo_settles(params: SystemParams) -> None:
    changed = params.with_values({
        "controller.kind": "compensated_pid", "friction.coulomb_torque_nm": 1.5e-3,
        "friction.breakaway_torque_nm": 4e-3, "friction.stribeck_velocity_rad_s": 2.0,
    })
    slots = compensated_pid.pack(changed)  # by name
    assert (slots["coulomb_nm"], slots["breakaway_nm"], slots["stribeck_rad_s"]) == (1.5e-3, 4e-3, 2.0)
    run = edmsim.simulate(changed, "servo")
    assert run.status == "success"
    assert all(np.all(np.isfinite(v)) for v in run.signals.values())
    metrics = run.metrics
    assert metrics["settling_time_s"] is not None
    assert abs(metrics["steady_state_error_m"]) < 1e-6  # type: ignore[arg-type]
    assert np.any(run["compensation_v"] != 0.0)  # the feed-forward acted


def test_a_friction_block_of_kind_lugre_loads_and_round_trips() -> None:
    doc = tomllib.loads('[friction]\nkind = "lugre"\nbristle_stiffness_nm_per_rad = 20.0\n')
    loaded = edmsim.parse_config(doc)
    assert isinstance(loaded.friction, lugre.LuGreParams)
    assert loaded.friction.bristle_stiffness_nm_per_rad == 20.0
    assert edmsim.parse_config(tomllib.loads(edmsim.to_toml(loaded))) == loaded
    assert "kind" not in edmsim.lee2016().to_dict()["friction"]  # the default law's files are unchanged


@pytest.mark.parametrize(
    ("toml", "words"),
    [
        ('kind = "dahl"', ["friction.kind", "'dahl'", "'karnopp', 'lugre'"]),
        ('kind = "lugre"\nbristle_stiffness_nm_per_rad = 0.0', ["friction.bristle_stiffness_nm_per_rad", "> 0"]),
        ('kind = "lugre"\nbristle_damping_nm_s_per_rad = -1e-3', ["friction.bristle_damping_nm_s_per_rad", ">= 0"]),
        ('kind = "lugre"\nbreakaway_torque_nm = 1e-3', ["friction.breakaway_torque_nm", "coulomb"]),
        ('kind = "lugre"\nstiction_enabled = true', ["friction.stiction_enabled", "kind = 'karnopp'"]),
    ],
)
def test_a_bad_lugre_block_is_refused_in_one_sentence(toml: str, words: list[str]) -> None:
    with pytest.raises(ParameterError) as err:
        edmsim.parse_config(tomllib.loads(f"[friction]\n{toml}\n"))
    message = str(err.value)
    assert "\n" not in message and message.endswith("."), message
    for word in words:
        assert word in message, message


def test_every_lugre_default_lies_inside_its_typical_range() -> None:
    for name, value in dataclasses.asdict(lugre.LuGreParams()).items():
        typical = parameter_info(f"friction.{name}").typical
        if typical is not None and value != 0:
            assert typical[0] <= value <= typical[1], f"friction.{name} = {value}"


def test_switching_the_law_back_to_karnopp_starts_from_its_defaults_the_presets(params: SystemParams) -> None:
    back = params.with_values({"friction.kind": "karnopp"})
    assert back.friction == edmsim.lee2016().friction
