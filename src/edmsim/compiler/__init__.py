"""The compile tools, the lowest layer under the model: the ``@jit``/``@inline`` stand-ins that
become numba functions on first use (``jit``), numba's cache of them (``numba_cache``) and the
on-disk compile cache of generated kernels (``cache_folder``, ``kernel_cache``)."""
