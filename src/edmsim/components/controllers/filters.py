"""The derivative filter the controllers share: a first-order lag ``T_f`` on ``de/dt``."""

from __future__ import annotations

from edmsim.compiler.jit import jit
from edmsim.parameters.block import NumberDoc

DERIVATIVE_FILTER_TIME: NumberDoc = {
    "unit": "s",
    "meaning": "Time constant T_f of the first-order filter on de/dt",
    "typical": (1e-5, 5e-2),
    "source": "Åström & Hägglund, Advanced PID Control (2006): T_f = T_d / N with N = 2-20, widened to 10 µs-50 ms",
}
"""The documentation of every controller's ``derivative_filter_time_s``."""


@jit
def filtered_difference(previous, e, e_previous, filter_time_s, period_s):
    """The sampled filtered derivative, a backward difference through the lag:
    ``D_k = (T_f D_{k-1} + e_k - e_{k-1}) / (T_f + T_s)``."""
    return (filter_time_s * previous + (e - e_previous)) / (filter_time_s + period_s)
