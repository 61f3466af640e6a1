"""The gear contact laws (``backlash.kind``): the ideal law's inelastic impact, its energy
balance, its limits (the stiff elastic contact, no play) and the dead travel of a reversal."""

from __future__ import annotations

import numpy as np
import pytest
from _support import ENERGY_TERMS, column, run, screw_radius_m

from edmsim import ParameterError, SystemParams
from edmsim.components.gear import GEAR_LAWS
from edmsim.components.servo_drive import BL_GAP, BL_NEG, BL_POS, FR_POS
from edmsim.config.blocks import kinds
from edmsim.simulation.experiments import system_for

IDEAL = {"backlash.kind": "ideal"}


def _inertias(params: SystemParams) -> tuple[float, float, float]:
    """``J_m``, ``J_L = J_s + m (p / 2 pi)^2`` and the ratio ``n``."""
    d = params.drivetrain
    return params.motor.rotor_inertia_kg_m2, d.screw_inertia_kg_m2 + d.ram_mass_kg * screw_radius_m(params) ** 2, \
        d.gear_ratio


def _deflection_rad(out, params: SystemParams) -> np.ndarray:
    """The gear's deflection ``phi = theta_m / n - theta_s`` from the recorded motor angle and
    electrode position (``theta_s = (z0 - z) / (p / 2 pi)``)."""
    z0 = params.experiment.initial_electrode_position_m
    screw = (z0 - column(out, "electrode_position_m")) / screw_radius_m(params)
    return column(out, "motor_angle_rad") / params.drivetrain.gear_ratio - screw


def test_the_gear_laws_are_registered_with_the_elastic_law_first_and_a_default_file_names_no_kind(
    preset: SystemParams,
) -> None:
    """``kinds("backlash")`` is the registry, elastic first (the default), and the default law
    writes no ``kind`` (so every digest of a default file stays what it was)."""
    assert list(kinds("backlash")) == ["elastic", "ideal"] == list(GEAR_LAWS)
    assert "kind" not in preset.to_dict()["backlash"]
    assert preset.with_values(IDEAL).to_dict()["backlash"]["kind"] == "ideal"


def test_the_ideal_law_refuses_a_guideway_friction(preset: SystemParams) -> None:
    with pytest.raises(ParameterError, match=r"drivetrain\.guideway_friction_n = 10\.0 is not allowed"):
        preset.with_values({**IDEAL, "drivetrain.guideway_friction_n": 10.0})


@pytest.mark.parametrize("relative_speed_rad_s", [40.0, -25.0])
def test_the_impact_conserves_momentum_and_loses_exactly_the_reduced_inertia_energy(
    preset: SystemParams, relative_speed_rad_s: float
) -> None:
    """At a closing flank the reflected angular momentum ``J_m w_m + (J_L / n) w_s`` is kept,
    both leave at ``w_m = n w_s``, and the loss is ``mu (w_m - n w_s)^2 / 2`` with the reduced
    inertia ``mu = J_m J_L/n^2 / (J_m + J_L/n^2)`` (the two-body impact's textbook result)."""
    params = preset.with_values(IDEAL)
    system = system_for("servo")
    p = system.pack(params)
    x = system.initial_state(p)
    mode, mem = np.zeros(system.n_modes, np.int64), np.zeros(max(system.n_memory, 1))
    assert system.module.start(x, mode, mem, p, np.zeros(system.n_guards))
    jm, jl, n = _inertias(params)
    wm, ws = 30.0, (30.0 - relative_speed_rad_s) / n
    x[system.state_index("motor_speed_rad_s")], x[system.state_index("screw_speed_rad_s")] = wm, ws
    mode[system.mode_index("friction")] = FR_POS
    flank = "backlash_pos" if relative_speed_rad_s > 0 else "backlash_neg"
    system.module.transition(system.guard_index(flank), 0.0, x, mode, mem, p)
    wm1, ws1 = x[system.state_index("motor_speed_rad_s")], x[system.state_index("screw_speed_rad_s")]
    assert mode[system.mode_index("backlash")] == (BL_POS if relative_speed_rad_s > 0 else BL_NEG)
    assert jm * wm1 + jl / n * ws1 == pytest.approx(jm * wm + jl / n * ws, rel=1e-14)
    assert wm1 == pytest.approx(n * ws1, rel=1e-14)
    mu = jm * (jl / n**2) / (jm + jl / n**2)
    lost = x[system.state_index("impact_loss_j")]
    assert lost == pytest.approx(0.5 * mu * (wm - n * ws) ** 2, rel=1e-10)


ENERGY_CASES = {
    "servo": ("servo", {}),
    "edm-with-impacts": ("edm", {"controller.kd_v_s_per_m": 0.0}),
    "edm-vertical-axis": ("edm", {"drivetrain.gravity_acceleration_m_s2": 9.81}),
}


@pytest.mark.parametrize("case", list(ENERGY_CASES))
def test_energy_balance_closes_with_the_ideal_gear_law(preset: SystemParams, case: str) -> None:
    """E_in = the losses (the gear's impacts in ``impact_loss_j``) + the stored energies, within
    10 rtol max(E_in), and 1000x tighter at 1000x tighter rtol (a wrong or missing term would
    not shrink), as on the elastic law (test_solver)."""
    experiment, changes = ENERGY_CASES[case]
    params = preset.with_values({**IDEAL, **changes})
    for rtol in (1e-6, 1e-9):
        out = run(params, experiment, 0.1, rtol=rtol, atol=rtol * 1e-3, output_interval_s=1e-4)
        e_in = column(out, "electrical_energy_j")
        residual = e_in - sum(column(out, name) for name in ENERGY_TERMS)
        assert np.max(np.abs(residual)) <= 10 * rtol * np.max(np.abs(e_in)), (rtol, np.max(np.abs(residual)))
    modes = column(out, "backlash_mode")
    assert np.any(modes == BL_GAP) and np.any(modes >= BL_POS), "precondition: the gear opens and closes"
    assert column(out, "impact_loss_j")[-1] > 0.0
    assert np.all(column(out, "contact_loss_j") == 0.0) and np.all(column(out, "elastic_energy_j") == 0.0)
    assert np.all(np.diff(column(out, "impact_loss_j")) >= 0.0)


def test_in_rigid_contact_the_deflection_is_the_half_width_and_a_reversal_travels_2b(preset: SystemParams) -> None:
    """The servo's approach overshoots, so the motor reverses: while a flank is in rigid
    contact the deflection stays at +b or -b, and in the gap between the two it crosses the
    whole play: the motor travels 2 b (referred to the screw) more than the screw."""
    params = preset.with_values(IDEAL)
    out = run(params, "servo", 0.15, rtol=1e-9, atol=1e-12, output_interval_s=1e-5)
    modes, phi = column(out, "backlash_mode"), _deflection_rad(out, params)
    b = params.backlash.half_width_rad
    assert np.any(modes == BL_POS) and np.any(modes == BL_NEG), "precondition: a reversal"
    np.testing.assert_allclose(phi[modes == BL_POS], b, rtol=0, atol=1e-9 * b)
    np.testing.assert_allclose(phi[modes == BL_NEG], -b, rtol=0, atol=1e-9 * b)
    assert np.all(np.abs(phi[modes == BL_GAP]) <= b * (1 + 1e-9))


def test_without_play_the_ideal_law_is_the_rigid_gear(preset: SystemParams) -> None:
    """``b = 0``: the flank that stops pushing hands over to the other one, so the electrode
    moves as on the rigid gear (``backlash.enabled = false``) to within the solver's error,
    with no impact loss (every contact closes at zero relative speed)."""
    rigid = preset.with_values({"backlash.enabled": False})
    no_play = preset.with_values({**IDEAL, "backlash.half_width_rad": 0.0})
    outs = [run(p, "servo", 0.1, rtol=1e-10, atol=1e-13, output_interval_s=1e-4) for p in (rigid, no_play)]
    z_rigid, z_ideal = (column(o, "electrode_position_m") for o in outs)
    travel = np.ptp(z_rigid)
    assert np.max(np.abs(z_ideal - z_rigid)) <= 100 * 1e-10 * travel
    impact = [column(o, "impact_loss_j")[-1] for o in outs]  # the shaft's sticking resets, nothing of the gear
    assert impact[1] == pytest.approx(impact[0], rel=1e-6, abs=1e-12 * column(outs[1], "electrical_energy_j")[-1])


def test_the_ideal_law_is_the_limit_of_the_elastic_one_as_the_stiffness_grows(preset: SystemParams) -> None:
    """An elastic contact of stiffness k and a damping ratio that grows as k^(1/4) (so that its
    impacts become perfectly inelastic and its relaxation time c / k vanishes) tends to the
    ideal law: the electrode's largest distance from the ideal law's path falls with k from
    1e5 N m/rad on (at 1e4 the contact still rebounds), at first order, as a penalty contact's
    penetration ``T / k`` does (measured 1.09; asserted at least 0.8)."""
    jm, jl, n = _inertias(preset)
    mu = jm * jl / (jm * n**2 + jl)  # the mesh's reduced inertia at the screw
    ideal = run(preset.with_values(IDEAL), "servo", 0.1, rtol=1e-9, atol=1e-12, output_interval_s=1e-5)
    z_ideal = column(ideal, "electrode_position_m")
    stiffness = np.array([1e5, 1e6, 1e7])
    errors = []
    for k in stiffness:
        zeta = 2.0 * (k / 1e4) ** 0.25
        elastic = preset.with_values({"backlash.contact_stiffness_nm_per_rad": k,
                                      "backlash.contact_damping_nm_s_per_rad": 2.0 * zeta * np.sqrt(k * mu)})
        out = run(elastic, "servo", 0.1, rtol=1e-9, atol=1e-12, output_interval_s=1e-5)
        errors.append(np.max(np.abs(column(out, "electrode_position_m") - z_ideal)))
    errors = np.array(errors)
    assert np.all(np.diff(errors) < 0), errors
    order = -np.polyfit(np.log10(stiffness), np.log10(errors), 1)[0]
    assert order >= 0.8, (order, errors)
