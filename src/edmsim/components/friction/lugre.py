"""The LuGre friction law (Canudas de Wit, Olsson, Åström & Lischinsky, "A new model for
control of systems with friction", *IEEE Trans. Automatic Control* 40(3), 419-425, 1995):
the contact as elastic bristles of mean deflection ``z`` at the motor shaft, a continuous
state with no stuck mode.

.. math::

    \\frac{dz}{dt} = \\omega - \\sigma_0 \\frac{|\\omega|}{g(\\omega)} z, \\qquad
    T_f = \\sigma_0 z + \\sigma_1 \\frac{dz}{dt} + \\sigma_2 \\omega, \\qquad
    g(\\omega) = T_C + (T_S - T_C) e^{-(\\omega / \\omega_s)^2}

At constant speed ``z`` settles at ``sgn(omega) g(omega) / sigma_0``, so the steady-state
friction is the Stribeck map ``sgn(omega) g(omega) + sigma_2 omega``. Below breakaway the
bristles act as a spring of stiffness ``sigma_0`` (presliding: a displacement ``T / sigma_0``
under a torque ``T``, without sliding), and under a reversing torque the friction traces a
hysteresis loop in the displacement. The shaft's viscous friction stays the motor block's
``B``; ``sigma_2`` adds to it. The torque ``T_f`` goes to the servo drive on the wire
``friction_torque_nm``; switched off (the linear model) the law gives none.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from edmsim.compiler.jit import jit
from edmsim.components.base import Component, Input, Signal, State, fields_of, slots
from edmsim.components.friction.stribeck import (
    BREAKAWAY_TORQUE,
    COULOMB_TORQUE,
    ENABLED,
    STRIBECK_VELOCITY,
    StribeckMap,
    check_breakaway,
    law_kind,
    stribeck_torque_nm,
)
from edmsim.parameters.block import FrictionLawParams, number, switch

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SystemParams

__all__ = ["COMPONENT", "KIND", "LuGreParams", "Params", "body_friction", "steady_state"]

KIND = "lugre"
"""The law's name, the value of ``friction.kind``."""


@dataclass(frozen=True, kw_only=True)
class LuGreParams(FrictionLawParams):
    """LuGre friction at the motor shaft (``kind = "lugre"``): the Stribeck curve's Coulomb
    and breakaway torques and velocity, the bristles' stiffness ``sigma_0`` and damping
    ``sigma_1``, and a viscous ``sigma_2`` on top of the motor's ``B``.

    Defaults at the ``lee2016`` scale: the Stribeck curve of its Karnopp friction (2 and 3
    mN m, 5 rad/s), so the two laws share their steady state; ``sigma_0 = 10`` N m/rad, a
    presliding displacement ``T_S / sigma_0 = 0.3`` mrad at breakaway (the micrometre
    presliding of steel contacts, Armstrong-Hélouvry et al. 1994, at a 5 mm contact radius);
    ``sigma_1 = 5e-3`` N m s/rad, a presliding mode of the rotor alone (281 Hz) damped at
    0.44, near the ``sigma_1 = sqrt(sigma_0 m)`` (0.5) of Canudas de Wit et al.'s example;
    ``sigma_2 = 0``: the motor block's ``B`` is the viscous friction.
    """

    kind: str = law_kind(KIND)
    enabled: bool = switch(default=True, meaning=ENABLED)
    coulomb_torque_nm: float = number(gt=0, default=2.0e-3, **COULOMB_TORQUE)
    breakaway_torque_nm: float = number(gt=0, default=3.0e-3, **BREAKAWAY_TORQUE)
    stribeck_velocity_rad_s: float = number(gt=0, default=5.0, **STRIBECK_VELOCITY)
    bristle_stiffness_nm_per_rad: float = number(
        gt=0, default=10.0, unit="N·m/rad", typical=(1.0, 1e3),
        meaning="LuGre bristle stiffness sigma_0: the presliding torque per rad of bristle deflection z (kind 'lugre')",
        source="chosen: presliding displacements T_S / sigma_0 of 3 µrad to 3 mrad at 3 mN·m, the micrometre "
               "presliding of steel contacts (Armstrong-Hélouvry et al. 1994) at contact radii of mm",
    )
    bristle_damping_nm_s_per_rad: float = number(
        ge=0, default=5.0e-3, unit="N·m·s/rad", typical=(3e-5, 0.1),
        meaning="LuGre bristle damping sigma_1 on dz/dt (kind 'lugre')",
        source="chosen: presliding damping ratios sigma_1 / (2 sqrt(sigma_0 J)) of 0.01 to 1 for the rotor over "
               "sigma_0's range (Canudas de Wit et al. 1995 take sigma_1 = sqrt(sigma_0 m), a ratio of 0.5)",
    )
    viscous_friction_nm_s_per_rad: float = number(
        ge=0, default=0.0, unit="N·m·s/rad", typical=(1e-8, 1e-3),
        meaning="LuGre viscous friction sigma_2 ω, added to the motor's B (kind 'lugre')",
        source="as motor.viscous_friction_nm_s_per_rad",
    )

    def _check(self) -> None:
        check_breakaway(self.section, self.coulomb_torque_nm, self.breakaway_torque_nm)


Params = LuGreParams

PARAMS = (
    "lugre_on", "coulomb_torque_nm", "breakaway_torque_nm", "stribeck_velocity_rad_s",
    "bristle_stiffness_nm_per_rad", "bristle_damping_nm_s_per_rad", "viscous_friction_nm_s_per_rad",
)
ON, TC, TS, WS, SIGMA0, SIGMA1, SIGMA2 = slots(PARAMS, *PARAMS)
STATES = (State("bristle_deflection_rad", "LuGre bristle deflection z", scale=1e-3),)
Z = 0
SIGNALS = (
    Signal("bristle_deflection_rad", "LuGre bristle deflection z"),
    Signal("friction_torque_nm", "LuGre friction torque on the motor shaft"),
    Signal("bristle_energy_j", "elastic energy of the bristles, sigma_0 z^2 / 2"),
)
S_Z, S_TF, S_EBR = slots(SIGNALS, *(s.name for s in SIGNALS))


def pack(params: SystemParams) -> dict[str, float]:
    """Parameter slots of the ``[friction]`` block (a LuGre block): its switch, then its fields by name."""
    fr = params.friction
    assert isinstance(fr, LuGreParams)
    return {"lugre_on": float(fr.enabled), **fields_of(fr, PARAMS[1:])}


COMPONENT = Component(
    name="lugre_friction",
    module=__name__,
    params=PARAMS,
    pack=pack,
    states=STATES,
    inputs=(Input("motor_speed_rad_s"),),
    feedthrough=("motor_speed_rad_s",),
    outputs=("friction_torque_nm",),
    signals=SIGNALS,
)
"""The LuGre component, wired beside the servo drive: motor speed in, friction torque out."""


def body_friction(block: LuGreParams) -> tuple[float, float, float, float]:
    """No dry friction for the drive's stick-slip modes: the bristle state carries it all."""
    return 0.0, 0.0, 0.0, block.stribeck_velocity_rad_s


def steady_state(block: LuGreParams) -> StribeckMap:
    """The Stribeck curve ``g`` the bristles settle on at constant speed (``sigma_2`` aside)."""
    return StribeckMap(block.coulomb_torque_nm, block.breakaway_torque_nm, block.stribeck_velocity_rad_s)


@jit
def bristle_rate_rad_s(z, speed, p):
    """LuGre's bristle dynamics, ``dz/dt = omega - sigma_0 |omega| z / g(omega)`` (Canudas de Wit
    et al. 1995); none while the law is off."""
    if p[ON] < 0.5:
        return 0.0
    return speed - p[SIGMA0] * abs(speed) * z / stribeck_torque_nm(speed, p[TC], p[TS], p[WS])


@jit
def friction_torque_nm(z, speed, p):
    """LuGre's friction torque, ``T_f = sigma_0 z + sigma_1 dz/dt + sigma_2 omega`` (Canudas de
    Wit et al. 1995); none while the law is off."""
    if p[ON] < 0.5:
        return 0.0
    return p[SIGMA0] * z + p[SIGMA1] * bristle_rate_rad_s(z, speed, p) + p[SIGMA2] * speed


@jit
def outputs(t, x, m, c, p, speed):
    """The friction torque on the motor shaft."""
    return (friction_torque_nm(x[Z], speed, p),)


@jit
def derivatives(t, x, m, c, p, speed, dx):
    """The bristle deflection's rate."""
    dx[Z] = bristle_rate_rad_s(x[Z], speed, p)


@jit
def record(t, x, m, c, p, speed, row):
    """The signals of :data:`SIGNALS`."""
    row[S_Z] = x[Z]
    row[S_TF] = friction_torque_nm(x[Z], speed, p)
    row[S_EBR] = 0.5 * p[SIGMA0] * x[Z] * x[Z]
