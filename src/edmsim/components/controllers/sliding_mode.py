"""Sliding-mode controller with a boundary layer (Slotine & Li, *Applied Nonlinear
Control*, 1991, sec. 7.1-7.2; Utkin, IEEE TAC 22(2), 1977).

Sliding surface on the error in metres, with the derivative through the same first-order
filter as the PID (``T_f``):

.. math:: s = \\dot e + \\lambda e, \\qquad u = K\\, \\mathrm{sat}(s / \\phi)

Outside the boundary layer ``|s| > phi`` the command is the full switching gain ``±K`` (a
relay, which drives ``s`` towards the surface); inside it the law is the linear
``(K / phi)(de/dt + lambda e)``, a PD, so chattering stays bounded and shrinks as ``phi``
grows. Positive voltage feeds the electrode down, which lowers ``e``, hence ``u`` has the
sign of ``s``. The output is limited to the amplifier's range; sampled, it is held between
samples (zero-order hold) with a filtered backward difference for ``de/dt``. The layer's
edges are kinks of the law, so the side of the layer is a mode (continuous only): no step
straddles an edge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from edmsim.compiler.jit import inline, jit
from edmsim.components.base import Guard, Mode, Signal, State, slots
from edmsim.components.controllers.common import COMMAND_LIMIT, command_limit, controller_component
from edmsim.components.controllers.filters import DERIVATIVE_FILTER_TIME, filtered_difference
from edmsim.components.nonlinearities import (
    saturation,
    unit_saturation_across,
    unit_saturation_held,
    unit_saturation_margin,
    unit_saturation_region,
)
from edmsim.parameters.block import SAMPLE_PERIOD, ControllerParams, controller_kind, number

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SystemParams

KIND = "sliding_mode"
"""The controller's ``controller.kind``: its name in the registry and in parameter files."""
LABEL = "sliding-mode"
"""The controller's name in titles and tables."""


@dataclass(frozen=True, kw_only=True)
class SlidingModeParams(ControllerParams):
    """Sliding-mode controller with a boundary layer. Defaults: chosen to match the
    ``lee2016`` PID inside the layer, ``lambda = Kp / Kd = 50 /s`` and ``K / phi = Kd``,
    with ``K`` the 24 V amplifier limit."""

    kind: str = controller_kind(KIND)
    surface_slope_per_s: float = number(
        gt=0, default=50.0, unit="1/s", typical=(1.0, 1e3),
        meaning="Sliding surface slope λ of s = de/dt + λ e",
        source="chosen: below the bandwidth the drive can follow (Slotine & Li 1991, sec. 7.2), around lee2016's "
               "K_p/K_d",
    )
    switching_gain_v: float = number(
        gt=0, default=24.0, unit="V", typical=(1.0, 200.0),
        meaning="Sliding-mode switching gain K: the command ±K outside the boundary layer",
        source="chosen: up to the amplifier limit (its typical range)",
    )
    boundary_layer_m_per_s: float = number(
        gt=0, default=6.0e-3, unit="m/s", typical=(6e-5, 0.6),
        meaning="Sliding-mode boundary layer φ: linear law while the sliding variable's magnitude is below φ",
        source="chosen: two decades either side of the default, which matches lee2016's K_d inside the layer",
    )
    derivative_filter_time_s: float = number(gt=0, default=5.0e-4, **DERIVATIVE_FILTER_TIME)
    sample_period_s: float = number(ge=0, default=0.0, **SAMPLE_PERIOD)


Params = SlidingModeParams

PARAMS = ("lambda_per_s", "gain_v", "boundary_m_per_s", "filter_time_s", "sample_period_s", *COMMAND_LIMIT)
LAMBDA, GAIN, PHI, TF, TSAMP, SAT_ON, VLIM = slots(PARAMS, *PARAMS)
STATES = (State("smc_derivative_filter_m", "sliding-mode derivative filter state", scale=1e-6),)
X_DF = slots(STATES, "smc_derivative_filter_m")
MEMORY = ("next_event_s", "output_v", "surface_m_s", "derivative_m_s", "previous_error_m")
C_NEXT, C_U, C_S, C_DER, C_EPREV = slots(MEMORY, *MEMORY)
MODES = (Mode("boundary_layer", ("below", "inside", "above")),)
GUARDS = (Guard("boundary_layer", "the sliding variable inside its side of the boundary layer", same_surface=True,
                kink=True),)


def pack(params: SystemParams) -> dict[str, float]:
    c = params.controller
    assert isinstance(c, SlidingModeParams)
    return {
        "lambda_per_s": c.surface_slope_per_s,
        "gain_v": c.switching_gain_v,
        "boundary_m_per_s": c.boundary_layer_m_per_s,
        "filter_time_s": c.derivative_filter_time_s,
        "sample_period_s": c.sample_period_s,
        **command_limit(params),
    }


COMPONENT = controller_component(
    __name__, params=PARAMS, pack=pack, memory=MEMORY, states=STATES, modes=MODES, guards=GUARDS,
    signals=(Signal("sliding_surface_m_s", "sliding variable s = de/dt + lambda e"),),
)


@jit
def _law(s, p, side):
    """``K sat(s / phi)`` on ``side`` of the layer, limited to the amplifier's input range."""
    u = p[GAIN] * unit_saturation_held(s, p[PHI], side)
    return saturation(u, p[VLIM]) if p[SAT_ON] > 0.5 else u


@jit
def law(s, p):
    """``K sat(s / phi)``, limited to the amplifier's input range (the static law)."""
    return _law(s, p, unit_saturation_region(s, p[PHI]))


@jit
def surface(x, c, p, e):
    """``s = de/dt + lambda e`` (the held value when sampled)."""
    if p[TSAMP] > 0.0:
        return c[C_S]
    return (e - x[X_DF]) / p[TF] + p[LAMBDA] * e


@jit
def outputs(t, x, m, c, p, e):
    if p[TSAMP] > 0.0:
        return (c[C_U],)
    return (_law(surface(x, c, p, e), p, m[0]),)


@jit
def derivatives(t, x, m, c, p, e, dx):
    dx[X_DF] = (e - x[X_DF]) / p[TF] if p[TSAMP] == 0.0 else 0.0


@jit
def guards(t, x, m, c, p, e, g):
    """Continuous: how far ``s`` is inside its side of the layer."""
    g[0] = 1.0 if p[TSAMP] > 0.0 else unit_saturation_margin(surface(x, c, p, e), p[PHI], m[0])


@jit
def transition(k, t, x, m, c, p, e):
    m[0] = unit_saturation_across(surface(x, c, p, e), p[PHI], m[0])


@jit
def sample(t, x, m, c, p, e):
    """One period: filtered backward difference for de/dt, then the law, held."""
    c[C_DER] = filtered_difference(c[C_DER], e, c[C_EPREV], p[TF], p[TSAMP])
    c[C_S] = c[C_DER] + p[LAMBDA] * e
    c[C_U] = law(c[C_S], p)
    c[C_EPREV] = e
    c[C_NEXT] = t + p[TSAMP]


@jit
def start(x, p, e):
    """No derivative kick: the filter starts on the initial error."""
    x[X_DF] = e


@jit
def initialise(t, x, m, c, p, e):
    m[0] = unit_saturation_region(surface(x, c, p, e), p[PHI])
    if p[TSAMP] > 0.0:
        c[C_EPREV] = e
        sample(t, x, m, c, p, e)
    else:
        c[C_NEXT] = math.inf


@inline
def record(t, x, m, c, p, e, row):
    row[0] = surface(x, c, p, e)
