"""A component that is not part of edmsim, with a known answer: a probe on the harmonic path
``z = A sin(w t)`` against a stop at ``c`` just below ``A``. It touches the stop from
``asin(c/A)/w`` to ``(pi - asin(c/A))/w``, a contact far shorter than the solver's steps on
so smooth a path. Touching only switches a mode (the instants of the first touch and
release are kept), so the path, and every step up to the touch, is the free oscillator's."""

from __future__ import annotations

from edmsim.compiler.jit import jit
from edmsim.components.base import Component, Guard, Mode, Signal, State

AMPLITUDE_M = 1.0
ANGULAR_FREQUENCY_RAD_S = 1.0
STOP_M = 0.999

TOUCH = Component(
    name="touch",
    module=__name__,
    params=("amplitude_m", "angular_frequency_rad_s", "stop_m"),
    pack=lambda params: {
        "amplitude_m": AMPLITUDE_M, "angular_frequency_rad_s": ANGULAR_FREQUENCY_RAD_S, "stop_m": STOP_M,
    },
    states=(State("position_m", "position"), State("velocity_m_s", "velocity")),
    modes=(Mode("touching", ("free", "touching")),),
    guards=(Guard("stop", "distance to the stop, or into it while touching"),),
    memory=("touched_s", "left_s"),
    outputs=("position_m",),
    signals=(Signal("position_m", "position"), Signal("touching", "touching the stop"),
             Signal("touched_s", "first touch"), Signal("left_s", "first release")),
)

@jit
def outputs(t, x, m, c, p):
    return (x[0],)


@jit
def derivatives(t, x, m, c, p, dx):
    dx[0] = x[1]
    dx[1] = -p[1] * p[1] * x[0]


@jit
def guards(t, x, m, c, p, g):
    g[0] = x[0] - p[2] if m[0] == 1 else p[2] - x[0]


@jit
def transition(k, t, x, m, c, p):
    if m[0] == 0 and c[0] < 0.0:
        c[0] = t
    if m[0] == 1 and c[1] < 0.0:
        c[1] = t
    m[0] = 1 - m[0]


@jit
def start(x, p):
    x[1] = p[0] * p[1]


@jit
def initialise(t, x, m, c, p):
    c[0] = -1.0
    c[1] = -1.0


@jit
def record(t, x, m, c, p, row):
    row[0] = x[0]
    row[1] = m[0]
    row[2] = c[0]
    row[3] = c[1]
