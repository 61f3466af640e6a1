"""The one compilation setting for all compiled code.

* ``cache=True``: compiled code is cached on disk, so a second run does not compile again.
* ``error_model="numpy"``: IEEE division, no Python ZeroDivisionError checks in the loop.
* ``nogil=True``: threads run kernels in parallel (the batch API).
* ``_nrt=False``: no reference counting. The kernel allocates nothing (the driver passes
  every buffer in), and without this numba's atomic reference counting of the array
  arguments costs more than the arithmetic of a right-hand side.
"""

from __future__ import annotations

from functools import partial

from numba import njit

jit = partial(njit, cache=True, nogil=True, error_model="numpy", _nrt=False, fastmath={"contract"})
inline = partial(jit, inline="always")
