"""Static servo nonlinearities: dead zone (Fig. 5), saturation, friction (eq. 3) and the
ideal backlash play (Fig. 6b). Scalar compiled functions, used by the solver and by tests.
"""

from __future__ import annotations

import math

from edmsim.compiler.jit import jit

__all__ = [
    "dead_zone", "saturation", "kinetic_friction_nm", "backlash_play", "SAT_BELOW", "SAT_LINEAR", "SAT_ABOVE",
    "unit_saturation_region", "unit_saturation_held", "unit_saturation_margin", "unit_saturation_across",
]


@jit
def dead_zone(x: float, half_width: float) -> float:
    """Dead zone, Fig. 5: ``0`` for ``|x| <= d``, else ``x - d sgn(x)``.

    >>> dead_zone(1.5, 0.5), dead_zone(-0.2, 0.5)
    (1.0, 0.0)
    """
    if x > half_width:
        return x - half_width
    if x < -half_width:
        return x + half_width
    return 0.0


@jit
def saturation(x: float, limit: float) -> float:
    """Symmetric saturation: ``x`` clipped to ``[-limit, limit]``.

    >>> saturation(30.0, 24.0)
    24.0
    """
    return min(max(x, -limit), limit)


# The regions of the unit saturation sat(v / band, 1), for a component that holds one as a mode
# (so that a step never straddles its kinks at v = -band and v = +band).
SAT_BELOW = 0
"""Region of ``sat(v / band, 1)`` below ``-band``: the value -1."""
SAT_LINEAR = 1
"""Region of ``sat(v / band, 1)`` from ``-band`` to ``band``: the value ``v / band``."""
SAT_ABOVE = 2
"""Region of ``sat(v / band, 1)`` above ``band``: the value +1."""


@jit
def unit_saturation_region(v: float, band: float) -> int:
    """The region of ``sat(v / band, 1)`` that holds ``v`` (an edge belongs to the linear one)."""
    if v > band:
        return SAT_ABOVE
    if v < -band:
        return SAT_BELOW
    return SAT_LINEAR


@jit
def unit_saturation_held(v: float, band: float, region: int) -> float:
    """``sat(v / band, 1)`` with its region held: -1, ``v / band`` or +1, smooth in ``v``."""
    if region == SAT_ABOVE:
        return 1.0
    if region == SAT_BELOW:
        return -1.0
    return v / band


@jit
def unit_saturation_margin(v: float, band: float, region: int) -> float:
    """How far ``v`` is inside ``region`` (a guard: below zero once it has left)."""
    if region == SAT_ABOVE:
        return v - band
    if region == SAT_BELOW:
        return -band - v
    return band - abs(v)


@jit
def unit_saturation_across(v: float, band: float, region: int) -> int:
    """The region ``v`` has left ``region`` for: the one that holds it, or, if it sits a
    rounding error short of the edge it is crossing, the one beyond that edge."""
    holding = unit_saturation_region(v, band)
    if holding != region:
        return holding
    if region == SAT_LINEAR:
        return SAT_ABOVE if v > 0.0 else SAT_BELOW
    return SAT_LINEAR


@jit
def kinetic_friction_nm(
    speed_rad_s: float,
    direction: float,
    coulomb_nm: float,
    breakaway_nm: float,
    stribeck: bool,
    stribeck_speed_rad_s: float,
) -> float:
    """Sliding friction torque of eq. (3) without its viscous part, with a Stribeck curve.

    .. math:: T_f = s \\left[T_C + (T_S - T_C)\\, e^{-(\\omega/\\omega_s)^2}\\right]

    ``direction`` ``s`` is the sign of the slip (+1 or -1), fixed while the shaft slides so
    that a step never straddles a sign change (the solver switches it at the zero crossing).
    """
    if stribeck:
        r = speed_rad_s / stribeck_speed_rad_s
        return direction * (coulomb_nm + (breakaway_nm - coulomb_nm) * math.exp(-r * r))
    return direction * coulomb_nm


@jit
def backlash_play(x: float, y_previous: float, half_width: float) -> float:
    """Ideal (massless) backlash, Fig. 6b: the output follows the input only in contact.

    The output stays at ``y_previous`` while ``|x - y_previous| <= b``, and is dragged
    along at ``x -+ b`` otherwise: a hysteresis loop of width ``2 b``.

    >>> backlash_play(1.0, 0.0, 0.25)
    0.75
    """
    if x - y_previous > half_width:
        return x - half_width
    if x - y_previous < -half_width:
        return x + half_width
    return y_previous
