"""A component that is not part of edmsim: a ball bouncing on a floor, with a time event
that counts samples. It exercises the generic integrator on a hybrid system with a known
answer (free fall between impacts, v -> -e v at each impact)."""

from __future__ import annotations

from edmsim.compiler.jit import jit
from edmsim.components.base import Component, Guard, Mode, Signal, State

GRAVITY_M_S2 = 9.81

COMPONENT = Component(
    name="ball",
    module=__name__,
    params=("initial_height_m", "restitution", "sample_period_s"),
    pack=lambda params: {"initial_height_m": 1.0, "restitution": 0.8, "sample_period_s": 0.01},
    states=(State("height_m", "height"), State("velocity_m_s", "velocity")),
    modes=(Mode("impacts", ("count",)),),
    guards=(Guard("floor", "height above the floor"),),
    memory=("next_event_s", "samples"),
    time_event=True,
    outputs=("height_m",),
    signals=(Signal("height_m", "height"), Signal("velocity_m_s", "velocity"), Signal("samples", "samples taken")),
)


@jit
def outputs(t, x, m, c, p):
    return (x[0],)


@jit
def derivatives(t, x, m, c, p, dx):
    dx[0] = x[1]
    dx[1] = -GRAVITY_M_S2


@jit
def guards(t, x, m, c, p, g):
    g[0] = x[0] if x[1] < 0.0 else 1.0  # only a falling ball meets the floor


@jit
def transition(k, t, x, m, c, p):
    x[0] = 0.0
    x[1] = -p[1] * x[1]
    m[0] += 1


@jit
def sample(t, x, m, c, p):
    c[1] += 1.0
    c[0] = t + p[2]


@jit
def start(x, p):
    x[0] = p[0]


@jit
def initialise(t, x, m, c, p):
    c[0] = 0.0


@jit
def record(t, x, m, c, p, row):
    row[0] = x[0]
    row[1] = x[1]
    row[2] = c[1]
