"""Static servo nonlinearities: dead zone (Fig. 5), saturation, friction (eq. 3) and the
ideal backlash play (Fig. 6b). Scalar compiled functions, used by the solver and by tests.
"""

from __future__ import annotations

import math

from .._jit import jit

__all__ = ["dead_zone", "saturation", "kinetic_friction_nm", "backlash_play"]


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
