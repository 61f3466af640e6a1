"""Fuzzy-logic gap controller: a fuzzy PD on the error and its rate, compiled.

Inference is zero-order Sugeno (Takagi & Sugeno, *IEEE SMC* 15(1), 1985), which is Mamdani
inference with singleton output sets and centre-of-gravity defuzzification: the firing
strength of each rule is the *minimum* of its two memberships, and the output is the
strength-weighted mean of the rules' singletons. This is the structure of the fuzzy EDM
gap controllers of Kaneko & Onodera (*CIRP Annals* 39(1), 1990) and Boccadoro & Dauw
(*CIRP Annals* 44(1), 1995): error and change of error in, feed command out.

* Inputs, normalised: ``E = e / error_scale_m`` and ``dE = (de/dt) / rate_scale_m_per_s``,
  with ``de/dt`` through the PID's first-order filter (``T_f``).
* Membership functions: five triangles NB, NS, ZE, PS, PB centred at -1, -1/2, 0, 1/2, 1,
  each reaching 0 at its neighbours' centres; NB and PB are shoulders (1 beyond -1 and 1).
  Any input belongs to at most two sets, with memberships summing to 1.
* Rule base (Mac Vicar-Whelan's diagonal table): IF E is set i AND dE is set j THEN
  ``U = c[clip(i + j - 2, 0, 4)]`` with singletons ``c = (-1, -1/2, 0, 1/2, 1)``, i.e.

  ====== ==== ==== ==== ==== ====
  E \\ dE  NB   NS   ZE   PS   PB
  ====== ==== ==== ==== ==== ====
  NB      NB   NB   NB   NS   ZE
  NS      NB   NB   NS   ZE   PS
  ZE      NB   NS   ZE   PS   PB
  PS      NS   ZE   PS   PB   PB
  PB      ZE   PS   PB   PB   PB
  ====== ==== ==== ==== ==== ====

* Output ``u = output_scale_v * U``, limited to the amplifier's range. A wide gap (positive
  error) feeds the electrode down; approaching fast (negative rate) brakes.

Defaults: chosen so that the small-signal gains match the ``lee2016`` PID's proportional
and derivative gains (``output_scale_v / error_scale_m = Kp``, ``/ rate_scale = Kd``).
There is no integral action, as in the cited EDM controllers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from edmsim.compiler.jit import inline, jit
from edmsim.components.base import Signal, State, slots
from edmsim.components.controllers.common import COMMAND_LIMIT, command_limit, controller_component
from edmsim.components.controllers.filters import DERIVATIVE_FILTER_TIME, filtered_difference
from edmsim.components.nonlinearities import saturation
from edmsim.parameters.block import SAMPLE_PERIOD, ControllerParams, controller_kind, number

if TYPE_CHECKING:  # pragma: no cover
    from edmsim.config.blocks import SystemParams

KIND = "fuzzy"
"""The controller's ``controller.kind``: its name in the registry and in parameter files."""
LABEL = "fuzzy"
"""The controller's name in titles and tables."""


@dataclass(frozen=True, kw_only=True)
class FuzzyParams(ControllerParams):
    """Fuzzy PD gap controller (see the module docstring for the rule base)."""

    kind: str = controller_kind(KIND)
    error_scale_m: float = number(
        gt=0, default=1.2e-4, unit="m", typical=(1e-6, 1e-3),
        meaning="Fuzzy input scale: the error that is 'positive big'",
        source="chosen: from a few µm to the 280 µm approach (EDM working gaps 10-50 µm)",
    )
    rate_scale_m_per_s: float = number(
        gt=0, default=6.0e-3, unit="m/s", typical=(1e-4, 0.1),
        meaning="Fuzzy input scale: the error rate that is 'positive big'",
        source="chosen: EDM axes move at up to tens of mm/s (MODEL.md)",
    )
    output_scale_v: float = number(
        gt=0, default=24.0, unit="V", typical=(1.0, 200.0),
        meaning="Fuzzy output scale: the command of the singleton 'positive big'",
        source="chosen: up to the amplifier limit (its typical range)",
    )
    derivative_filter_time_s: float = number(gt=0, default=5.0e-4, **DERIVATIVE_FILTER_TIME)
    sample_period_s: float = number(ge=0, default=0.0, **SAMPLE_PERIOD)


Params = FuzzyParams

PARAMS = ("error_scale_m", "rate_scale_m_per_s", "output_scale_v", "filter_time_s", "sample_period_s",
          *COMMAND_LIMIT)
E_SCALE, R_SCALE, U_SCALE, TF, TSAMP, SAT_ON, VLIM = slots(PARAMS, *PARAMS)
STATES = (State("fuzzy_derivative_filter_m", "fuzzy controller derivative filter state", scale=1e-6),)
X_DF = slots(STATES, "fuzzy_derivative_filter_m")
MEMORY = ("next_event_s", "output_v", "derivative_m_s", "previous_error_m")
C_NEXT, C_U, C_DER, C_EPREV = slots(MEMORY, *MEMORY)
N_SETS = 5


def pack(params: SystemParams) -> dict[str, float]:
    c = params.controller
    assert isinstance(c, FuzzyParams)
    return {
        "error_scale_m": c.error_scale_m,
        "rate_scale_m_per_s": c.rate_scale_m_per_s,
        "output_scale_v": c.output_scale_v,
        "filter_time_s": c.derivative_filter_time_s,
        "sample_period_s": c.sample_period_s,
        **command_limit(params),
    }


COMPONENT = controller_component(
    __name__, params=PARAMS, pack=pack, memory=MEMORY, states=STATES,
    signals=(Signal("fuzzy_output", "normalised fuzzy output U in [-1, 1]"),),
)


@jit
def membership(x, k):
    """Membership of ``x`` in set ``k`` (0 NB ... 4 PB): triangles of half width 1/2 centred
    at ``(k - 2) / 2``, the outer two extended as shoulders."""
    centre = 0.5 * (k - 2)
    if (k == 0 and x <= centre) or (k == N_SETS - 1 and x >= centre):
        return 1.0
    return max(0.0, 1.0 - 2.0 * abs(x - centre))


@jit
def infer(e_norm, de_norm):
    """The rule base's output ``U`` for normalised inputs (min AND, weighted mean)."""
    num = 0.0
    den = 0.0
    for i in range(N_SETS):
        mu_e = membership(e_norm, i)
        if mu_e == 0.0:
            continue
        for j in range(N_SETS):
            w = min(mu_e, membership(de_norm, j))
            if w > 0.0:
                num += w * 0.5 * (min(max(i + j - 2, 0), N_SETS - 1) - 2)
                den += w
    return num / den


@jit
def law(e, rate, p):
    u = p[U_SCALE] * infer(e / p[E_SCALE], rate / p[R_SCALE])
    return saturation(u, p[VLIM]) if p[SAT_ON] > 0.5 else u


@jit
def rate_of(x, p, e):
    return (e - x[X_DF]) / p[TF]


@jit
def outputs(t, x, m, c, p, e):
    if p[TSAMP] > 0.0:
        return (c[C_U],)
    return (law(e, rate_of(x, p, e), p),)


@jit
def derivatives(t, x, m, c, p, e, dx):
    dx[X_DF] = (e - x[X_DF]) / p[TF] if p[TSAMP] == 0.0 else 0.0


@jit
def sample(t, x, m, c, p, e):
    """One period: filtered backward difference for the rate, then the inference, held."""
    c[C_DER] = filtered_difference(c[C_DER], e, c[C_EPREV], p[TF], p[TSAMP])
    c[C_U] = law(e, c[C_DER], p)
    c[C_EPREV] = e
    c[C_NEXT] = t + p[TSAMP]


@jit
def start(x, p, e):
    x[X_DF] = e


@jit
def initialise(t, x, m, c, p, e):
    if p[TSAMP] > 0.0:
        c[C_EPREV] = e
        sample(t, x, m, c, p, e)
    else:
        c[C_NEXT] = math.inf


@inline
def record(t, x, m, c, p, e, row):
    rate = c[C_DER] if p[TSAMP] > 0.0 else rate_of(x, p, e)
    row[0] = infer(e / p[E_SCALE], rate / p[R_SCALE])
