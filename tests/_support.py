"""Helpers shared by the tests.

Every test that runs the solver states its own :class:`edmsim.SolverParams` (the preset's
solver settings may change), so each tolerance is derived from the solver tolerance the test
actually used.
"""

from __future__ import annotations

import math

import numpy as np

from edmsim import SystemParams
from edmsim.solver import layout as L
from edmsim.solver.driver import KernelRun, pack, run_kernel


def solver(params: SystemParams, **changes: float):
    """``params.solver`` with some fields changed."""
    return params.solver.replace(**changes)


def run(
    params: SystemParams,
    experiment: str,
    duration_s: float,
    *,
    vector_changes: dict[int, float] | None = None,
    **solver_changes: float,
) -> KernelRun:
    """Pack ``params`` for ``experiment``, optionally edit packed slots, and run the kernel."""
    p = pack(params, experiment)
    for slot, value in (vector_changes or {}).items():
        p[slot] = value
    result = run_kernel(p, duration_s, solver(params, **solver_changes))
    assert result.status == L.STATUS_OK, result.message
    return result


def column(result: KernelRun, name: str) -> np.ndarray:
    """One named signal of a kernel run."""
    index = {n: k for k, (n, _) in enumerate(L.SIGNALS)}[name]
    return result.out[:, index]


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
)
