"""Helpers shared by the tests.

Every test that runs the solver states its own :class:`edmsim.SolverParams` (the preset's
solver settings may change), so each tolerance is derived from the solver tolerance the test
actually used.
"""

from __future__ import annotations

import math

import numpy as np

from edmsim import SystemParams
from edmsim.engine.system import KernelRun
from edmsim.simulation.experiments import system_for
from edmsim.solver.status import STATUS_OK


def solver(params: SystemParams, **changes: float):
    """``params.solver`` with some fields changed."""
    return params.solver.replace(**changes)


def run(
    params: SystemParams,
    experiment: str,
    duration_s: float,
    *,
    param_changes: dict[str, float] | None = None,
    x0: np.ndarray | None = None,
    **solver_changes: float,
) -> KernelRun:
    """Pack ``params`` for ``experiment``'s system, optionally edit packed slots by name
    (``"voltage_step.open_loop_voltage_v"``), and run the kernel from ``x0`` (default start)."""
    system = system_for(experiment)
    p = system.pack(params)
    for name, value in (param_changes or {}).items():
        p[system.param_index(name)] = value
    result = system.run(p, duration_s, solver(params, **solver_changes), x0=x0)
    assert result.status == STATUS_OK, result.message
    return result


def column(result: KernelRun, name: str) -> np.ndarray:
    """One named signal of a kernel run."""
    return result.column(name)


def screw_radius_m(params: SystemParams) -> float:
    """Lead-screw transmission radius ``p / 2 pi`` (m per rad)."""
    return params.drivetrain.lead_m / (2.0 * math.pi)


def equivalent_inertia_kg_m2(params: SystemParams) -> float:
    """``J_eq = J_m + (J_screw + m (p / 2 pi)^2) / n^2`` (MODEL.md, lead screw and ram)."""
    d = params.drivetrain
    return (
        params.motor.rotor_inertia_kg_m2
        + (d.screw_inertia_kg_m2 + d.ram_mass_kg * screw_radius_m(params) ** 2)
        / d.gear_ratio**2
    )


def equivalent_damping_nm_s(params: SystemParams) -> float:
    """``B_eq = B_m + B_screw / n^2``."""
    d = params.drivetrain
    return (
        params.motor.viscous_friction_nm_s_per_rad
        + d.screw_viscous_friction_nm_s_per_rad / d.gear_ratio**2
    )


ENERGY_TERMS = (
    "copper_loss_j",
    "friction_loss_j",
    "contact_loss_j",
    "impact_loss_j",
    "kinetic_energy_j",
    "magnetic_energy_j",
    "elastic_energy_j",
    "potential_energy_j",
)


def touching_start(params: SystemParams, overlap_m: float = 0.0) -> np.ndarray:
    """The EDM system's start with the workpiece surface ``overlap_m`` above the electrode
    (0: gap exactly 0), the sensor reading the short circuit and no derivative kick."""
    system = system_for("edm")
    p = system.pack(params)
    x0 = system.initial_state(p)
    z0 = params.experiment.initial_electrode_position_m
    v_short = params.process.short_circuit_voltage_v
    x0[system.state_index("workpiece_position_m")] = z0 + overlap_m
    x0[system.state_index("measured_gap_voltage_v")] = v_short
    x0[system.state_index("pid_derivative_filter_m")] = (
        p[system.param_index("gap_sensor.control_gain_m_per_v")]
        * (v_short - p[system.param_index("gap_sensor.reference_voltage_v")])
    )
    return x0


def servo_grid_spec(parameters: str) -> str:
    """A sweep spec of 0.05 s servo runs on a grid, in chunks of 5, over the ``[parameters]`` lines given."""
    return (
        '\n[sweep]\nexperiment = "servo"\nmethod = "grid"\nchunk_size = 5\n[base]\n'
        '"solver.output_interval_s" = 1e-4\n"experiment.servo_duration_s" = 0.05\n[parameters]\n' + parameters
    )


GRID_SPEC = servo_grid_spec(
    '"controller.kp_v_per_m" = { values = [1e5, 2e5, 4e5, 8e5] }\n'
    '"friction.coulomb_torque_nm" = { start = 0.0, stop = 2e-3, num = 3 }\n'
)
"""The sweep spec of 12 servo variants (Kp 4 values x Coulomb torque 3 values) in 3 chunks."""
