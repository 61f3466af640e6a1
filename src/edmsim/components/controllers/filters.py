"""The derivative filter the controllers share: a first-order lag ``T_f`` on ``de/dt``."""

from __future__ import annotations

from edmsim.compiler.jit import jit


@jit
def filtered_difference(previous, e, e_previous, filter_time_s, period_s):
    """The sampled filtered derivative, a backward difference through the lag:
    ``D_k = (T_f D_{k-1} + e_k - e_{k-1}) / (T_f + T_s)``."""
    return (filter_time_s * previous + (e - e_previous)) / (filter_time_s + period_s)
