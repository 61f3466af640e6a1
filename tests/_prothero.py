"""A component that is not part of edmsim: the Prothero-Robinson test equation
``y' = lam (y - sin t) + cos t`` (Prothero & Robinson 1974), whose solution from
``y(0) = 0`` is ``sin t`` for every ``lam``; stiff for ``lam << -1``."""

from __future__ import annotations

import math

from edmsim.compiler.jit import jit
from edmsim.components.base import Component, Signal, State

LAMBDA_PER_S = -1.0e5

COMPONENT = Component(
    name="prothero",
    module=__name__,
    params=("lambda_per_s",),
    pack=lambda params: {"lambda_per_s": LAMBDA_PER_S},
    states=(State("y", "solution"),),
    outputs=("y",),
    signals=(Signal("y", "solution"),),
)


@jit
def outputs(t, x, m, c, p):
    return (x[0],)


@jit
def derivatives(t, x, m, c, p, dx):
    dx[0] = p[0] * (x[0] - math.sin(t)) + math.cos(t)


@jit
def record(t, x, m, c, p, row):
    row[0] = x[0]
