"""Counter-based random numbers for the pulse process: SplitMix64 (Steele, Lea & Flood,
"Fast splittable pseudorandom number generators", OOPSLA 2014; Vigna's reference
``splitmix64.c``, https://prng.di.unimi.it/splitmix64.c).

Output ``n`` of SplitMix64 started from state ``s`` is ``mix(s + (n + 1) gamma)``, a pure
function of ``(s, n)``. So draw ``n`` of seed ``s`` needs no generator state: the pulse
process keys every draw by its seed and a counter (pulse number times draws per pulse plus
the draw's slot), and a run is reproducible to the bit from its seed alone, wherever it runs
(one run, a batch thread, a Dask worker).
"""

from __future__ import annotations

import numpy as np

from edmsim.compiler.jit import jit

__all__ = ["splitmix64", "uniform"]

_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_ONE = np.uint64(1)
_TWO_POW_MINUS_53 = 1.0 / 9007199254740992.0


@jit
def splitmix64(seed: np.uint64, n: np.uint64) -> np.uint64:
    """Output number ``n`` (from 0) of SplitMix64 started from state ``seed``.

    >>> [int(splitmix64(np.uint64(1234567), np.uint64(k))) for k in range(2)]
    [6457827717110365317, 3203168211198807973]
    """
    z = seed + (n + _ONE) * _GAMMA
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@jit
def uniform(seed: float, counter: float) -> float:
    """A uniform number in [0, 1) with 53 random bits: draw ``counter`` of seed ``seed``
    (both whole numbers below 2**53, as the parameter vector holds them)."""
    z = splitmix64(np.uint64(seed), np.uint64(counter))
    return float(z >> _S11) * _TWO_POW_MINUS_53
