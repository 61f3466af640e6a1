"""The perturbed plants ``edmsim compare`` and the machining benchmark judge their
controllers on: which plant values are scattered and by how much (:class:`Scatter`,
:data:`DRIVE_SCATTER`, :data:`PLANT_SCATTER`), and the seeded draw (:func:`perturbed_plants`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from edmsim.config.blocks import SystemParams

__all__ = ["DRIVE_SCATTER", "PLANT_SCATTER", "Scatter", "perturbed_plants"]


@dataclass(frozen=True)
class Scatter:
    """A perturbed plant parameter: its value is the base's times a factor uniform in ``[low, high]``."""

    path: str
    low: float
    high: float


DRIVE_SCATTER: tuple[Scatter, ...] = (
    Scatter("friction.coulomb_torque_nm", 0.7, 1.3),
    Scatter("friction.breakaway_torque_nm", 0.7, 1.3),  # then raised to the Coulomb torque if below it
    Scatter("motor.viscous_friction_nm_s_per_rad", 0.7, 1.3),
    Scatter("drivetrain.screw_viscous_friction_nm_s_per_rad", 0.7, 1.3),
    Scatter("backlash.half_width_rad", 1.0, 3.0),
)
"""The drive's friction ±30 % (Coulomb, breakaway, the motor's and the screw's viscous) and
its backlash 1-3 times: what the machining benchmark scatters."""

PLANT_SCATTER: tuple[Scatter, ...] = (
    *DRIVE_SCATTER,
    Scatter("dead_zone.half_width_v", 0.7, 1.3),
    Scatter("saturation.voltage_limit_v", 0.8, 1.2),
)
"""The perturbed plants: friction ±30 % (Coulomb, breakaway, the motor's and the screw's
viscous), backlash 1-3 times, the dead band ±30 %, the supply rail ±20 % (a 24 V supply's
tolerance and the amplifier's drop; the controllers' command limit follows it, as a drive
configured for its amplifier would). Each factor independent and uniform."""


def perturbed_plants(
    base: SystemParams, count: int, seed: int, scatter: Sequence[Scatter] = PLANT_SCATTER
) -> list[dict[str, float]]:
    """``count`` perturbed plants (changed plant values, ``scatter``: by default
    :data:`PLANT_SCATTER`), the same for a given ``seed``; the breakaway torque is kept at or
    above the Coulomb torque."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,)))
    values = {s.path: float(getattr(getattr(base, s.path.split(".")[0]), s.path.split(".")[1])) for s in scatter}
    plants = []
    for _ in range(count):
        plant = {s.path: values[s.path] * rng.uniform(s.low, s.high) for s in scatter}
        if "friction.breakaway_torque_nm" in plant and "friction.coulomb_torque_nm" in plant:
            plant["friction.breakaway_torque_nm"] = max(plant["friction.breakaway_torque_nm"],
                                                        plant["friction.coulomb_torque_nm"])
        plants.append(plant)
    return plants
