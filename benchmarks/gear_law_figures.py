"""The figures of ``docs/components/gear-and-amplifier.md``: how close the elastic gear contact
comes to the ideal law as its stiffness grows, the ideal law without play against the rigid
gear, and the default servo and EDM runs' steps and losses with each law.

Run: ``python benchmarks/gear_law_figures.py`` (a few minutes on a cold kernel cache).
"""

from __future__ import annotations

import math

import numpy as np

import edmsim

IDEAL = {"backlash.kind": "ideal"}
SOLVER = {"solver.rtol": 1e-9, "solver.atol": 1e-12, "solver.output_interval_s": 1e-5,
          "experiment.servo_duration_s": 0.1}


def electrode_m(params: edmsim.SystemParams) -> np.ndarray:
    return np.asarray(edmsim.simulate(params.with_values(SOLVER), "servo")["electrode_position_m"])


def main() -> None:
    preset = edmsim.lee2016()
    d = preset.drivetrain
    jm = preset.motor.rotor_inertia_kg_m2
    jl = d.screw_inertia_kg_m2 + d.ram_mass_kg * (d.lead_m / (2 * math.pi)) ** 2
    mu = jm * jl / (jm * d.gear_ratio**2 + jl)  # the mesh's reduced inertia at the screw
    z_ideal = electrode_m(preset.with_values(IDEAL))
    stiffness = np.array([1e4, 1e5, 1e6, 1e7])
    gaps = []
    for k in stiffness:
        zeta = 2.0 * (k / 1e4) ** 0.25  # impacts ever more inelastic, relaxation c / k ever shorter
        elastic = preset.with_values({"backlash.contact_stiffness_nm_per_rad": k,
                                      "backlash.contact_damping_nm_s_per_rad": 2.0 * zeta * math.sqrt(k * mu)})
        gaps.append(float(np.max(np.abs(electrode_m(elastic) - z_ideal))))
        print(f"k = {k:.0e} N m/rad: max |z_elastic - z_ideal| = {gaps[-1] * 1e6:.4g} um")
    order = -np.polyfit(np.log10(stiffness[1:]), np.log10(gaps[1:]), 1)[0]
    print(f"order of convergence over 1e5-1e7 N m/rad: {order:.3g}")
    exact = {"solver.rtol": 1e-10, "solver.atol": 1e-13, "solver.output_interval_s": 1e-4,
             "experiment.servo_duration_s": 0.1}
    rigid, no_play = (edmsim.simulate(preset.with_values({**changes, **exact}), "servo") for changes in (
        {"backlash.enabled": False}, {**IDEAL, "backlash.half_width_rad": 0.0}))
    z_rigid = np.asarray(rigid["electrode_position_m"])
    off = np.max(np.abs(no_play["electrode_position_m"] - z_rigid)) / np.ptp(z_rigid)
    print(f"no play against the rigid gear: {off:.2g} of the travel, impact loss "
          f"{no_play['impact_loss_j'][-1]:.3g} J (rigid: {rigid['impact_loss_j'][-1]:.3g} J)")
    for experiment in ("servo", "edm"):
        elastic, ideal = edmsim.simulate(preset, experiment), edmsim.simulate(preset.with_values(IDEAL), experiment)
        print(f"{experiment}: steps elastic {elastic.stats['steps']}, ideal {ideal.stats['steps']}; ideal impact "
              f"loss {ideal['impact_loss_j'][-1] * 1e3:.3g} mJ, elastic contact loss "
              f"{elastic['contact_loss_j'][-1] * 1e3:.3g} mJ")


if __name__ == "__main__":
    main()
