"""PID of eq. (4) of Lee et al. 2016, corrected: ``u = Kp e + Ki int(e) + Kd de/dt`` on an
error in metres, with a first-order derivative filter and conditional-clamping anti-windup
at the amplifier's input range (rail plus dead band); continuous, or sampled with a
zero-order hold.

Continuous: ``u = Kp e + I + Kd (e - x_f) / T_f``, ``dI/dt = Ki e``, ``dx_f/dt = (e - x_f) / T_f``.
Sampled every ``T_s``: forward-Euler integral and a filtered backward difference,
``D_k = (T_f D_{k-1} + Kd (e_k - e_{k-1})) / (T_f + T_s)``. The integrator holds while the
output is limited *and* integrating would push it further into the limit (conditional
clamping).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from edmsim.compiler.jit import jit
from edmsim.components.base import Guard, Mode, State, fields_of, slots
from edmsim.components.controllers.common import COMMAND_LIMIT, command_limit, controller_component
from edmsim.components.controllers.filters import DERIVATIVE_FILTER_TIME
from edmsim.components.nonlinearities import saturation
from edmsim.parameters.block import SAMPLE_PERIOD, ControllerParams, NumberDoc, controller_kind, number

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SystemParams

KIND = "pid"
"""The controller's ``controller.kind``: its name in the registry and in parameter files."""
LABEL = "PID"
"""The controller's name in titles and tables."""

_PID_TUNING = "chosen: two decades either side of the lee2016 tuning (the preset docstring says how it was tuned)"

PROPORTIONAL_GAIN: NumberDoc = {
    "unit": "V/m",
    "meaning": "PID proportional gain K_p on the error in metres, eq. (4)",
    "typical": (2e3, 2e7),
    "source": _PID_TUNING,
}
INTEGRAL_GAIN: NumberDoc = {
    "unit": "V/(m·s)",
    "meaning": "PID integral gain K_i, eq. (4)",
    "typical": (2e2, 2e6),
    "source": _PID_TUNING,
}
DERIVATIVE_GAIN: NumberDoc = {
    "unit": "V·s/m",
    "meaning": "PID derivative gain K_d, eq. (4)",
    "typical": (40.0, 4e5),
    "source": _PID_TUNING,
}
"""The documentation of the PID's gains, which the compensated PID shares."""


@dataclass(frozen=True, kw_only=True)
class PIDParams(ControllerParams):
    """PID of eq. (4), corrected: ``u = Kp e + Ki int(e) + Kd de/dt``, on an error in metres.

    The derivative is filtered with a first-order lag ``derivative_filter_time_s``.
    Anti-windup is conditional clamping: the integrator holds while the output is at the
    amplifier's input limit *and* integrating would push it further into the limit. Defaults are
    the ``lee2016`` preset's gains (see its docstring for their source).
    """

    kind: str = controller_kind(KIND)
    kp_v_per_m: float = number(ge=0, default=2.0e5, **PROPORTIONAL_GAIN)
    ki_v_per_m_s: float = number(ge=0, default=2.0e4, **INTEGRAL_GAIN)
    kd_v_s_per_m: float = number(ge=0, default=4.0e3, **DERIVATIVE_GAIN)
    derivative_filter_time_s: float = number(gt=0, default=5.0e-4, **DERIVATIVE_FILTER_TIME)
    sample_period_s: float = number(ge=0, default=0.0, **SAMPLE_PERIOD)


Params = PIDParams

GAINS = ("kp_v_per_m", "ki_v_per_m_s", "kd_v_s_per_m", "derivative_filter_time_s", "sample_period_s")
"""The PID's slots that are its block's fields of the same names."""
PARAMS = (*GAINS, *COMMAND_LIMIT)
KP, KI, KD, TF, TSAMP, SAT_ON, VLIM = slots(PARAMS, *PARAMS)
STATES = (
    State("pid_integral_v", "PID integral term"),
    State("pid_derivative_filter_m", "PID derivative filter state", scale=1e-6),
)
X_INT, X_DF = slots(STATES, "pid_integral_v", "pid_derivative_filter_m")
MODES = (Mode("integrator", ("running", "held")),)
IN_RUN, IN_HOLD = 0, 1
MEMORY = ("next_event_s", "output_v", "integral_v", "derivative_v", "previous_error_m")
C_NEXT, C_U, C_INT, C_DER, C_EPREV = slots(MEMORY, *MEMORY)


def pack(params: SystemParams) -> dict[str, float]:
    assert isinstance(params.controller, PIDParams)
    return pack_gains(params.controller, params)


def pack_gains(c: Any, params: SystemParams) -> dict[str, float]:
    """The PID slots from any block with the PID's gain fields, and the amplifier's input range."""
    return {**fields_of(c, GAINS), **command_limit(params)}


COMPONENT = controller_component(
    __name__, params=PARAMS, pack=pack, memory=MEMORY, states=STATES, modes=MODES,
    guards=(Guard("integrator", "clamp margin: limit minus |u|, or the error pushing u back", same_surface=True),),
)


@jit
def limit(u, p):
    """The controller output limit (the amplifier's input range), when saturation is on."""
    return saturation(u, p[VLIM]) if p[SAT_ON] > 0.5 else u


@jit
def unlimited(x, c, p, e):
    """The PID sum before the limit (the held output when sampled)."""
    if p[TSAMP] > 0.0:
        return c[C_U]
    return p[KP] * e + x[X_INT] + p[KD] * (e - x[X_DF]) / p[TF]


@jit
def outputs(t, x, m, c, p, e):
    """The limited voltage command."""
    return (limit(unlimited(x, c, p, e), p),)


@jit
def derivatives(t, x, m, c, p, e, dx):
    """Integral (held by the clamp) and derivative filter; frozen when sampled."""
    if p[TSAMP] == 0.0:
        dx[X_INT] = 0.0 if m[0] == IN_HOLD else p[KI] * e
        dx[X_DF] = (e - x[X_DF]) / p[TF]
    else:
        dx[X_INT] = 0.0
        dx[X_DF] = 0.0


@jit
def guards(t, x, m, c, p, e, g):
    """Clamp: hold while the output is at its limit and integrating would push it further."""
    clamp_guard(x, m, c, p, e, unlimited(x, c, p, e), g)


@jit
def clamp_guard(x, m, c, p, e, u, g):
    """The clamp's switching function for the unlimited command ``u``."""
    g[0] = 1.0
    if p[SAT_ON] > 0.5 and p[TSAMP] == 0.0:
        running = max(p[VLIM] - abs(u), -e * u)
        g[0] = running if m[0] == IN_RUN else -running


@jit
def transition(k, t, x, m, c, p, e):
    m[0] = IN_HOLD if m[0] == IN_RUN else IN_RUN


@jit
def sample(t, x, m, c, p, e):
    """One period of the sampled PID (zero-order hold until the next sample)."""
    sample_with(t, c, p, e, 0.0)


@jit
def sample_with(t, c, p, e, extra):
    """One sampled period with ``extra`` volts added to the PID sum before the limit."""
    ts = p[TSAMP]
    der = (p[TF] * c[C_DER] + p[KD] * (e - c[C_EPREV])) / (p[TF] + ts)
    u = p[KP] * e + c[C_INT] + der + extra
    c[C_U] = limit(u, p)
    c[C_DER] = der
    c[C_EPREV] = e
    if c[C_U] == u or e * u < 0.0:  # clamping: hold while limited and pushing further
        c[C_INT] += ts * p[KI] * e
    c[C_NEXT] = t + ts


@jit
def start(x, p, e):
    """No derivative kick: the filter starts on the initial error."""
    x[X_DF] = e


@jit
def initialise(t, x, m, c, p, e):
    """The integrator running; a sampled controller takes its first sample at t."""
    initialise_with(t, m, c, p, e, 0.0)


@jit
def initialise_with(t, m, c, p, e, extra):
    """:func:`initialise` with ``extra`` volts added to the first sampled command."""
    m[0] = IN_RUN
    if p[TSAMP] > 0.0:
        c[C_EPREV] = e
        sample_with(t, c, p, e, extra)
    else:
        c[C_NEXT] = math.inf
