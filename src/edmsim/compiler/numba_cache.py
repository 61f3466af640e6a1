"""numba's disk cache of edmsim's compiled functions, in the kernel cache folder
(:func:`edmsim.compiler.kernel_cache.cache_folder`). Apart from :mod:`edmsim.compiler.kernel_cache`, so that
the cache folder's bookkeeping (``edmsim cache``) needs no numba."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

from numba.core.caching import (
    CompileResultCacheImpl,
    FunctionCache,
    _Cache,
    _CacheLocator,
    _SourceFileBackedLocatorMixin,
)

from edmsim.compiler.cache_folder import (
    _DIGEST,
    _MODULE,
    _NUMBA,
    _UNWRITABLE,
    _cannot_write,
    cache_folder,
    sources_digest,
)

__all__ = ["KernelFunctionCache"]


class _Locator(_SourceFileBackedLocatorMixin, _CacheLocator):
    """numba's files of one source file, in the cache folder in use: a generated module's in
    ``__pycache__`` beside it, an edmsim module's in ``edmsim-numba/<sources digest>/``."""

    def __init__(self, py_func: Any, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        source = Path(py_file).resolve()
        if _MODULE.fullmatch(source.stem):  # a generated module: beside it, as numba's in-tree locator
            self._cache_path = str(source.parent / "__pycache__")
        else:  # edmsim's own module: its folder's name and the hash of its path, as numba's user-wide locator
            subfolder = f"{source.parent.name}_{hashlib.sha1(str(source.parent).encode()).hexdigest()}"
            self._cache_path = str(cache_folder().path / _NUMBA / sources_digest()[:_DIGEST] / subfolder)

    def get_cache_path(self) -> str:
        return self._cache_path

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> _Locator | None:
        # unlike numba's locators, no write test here: a read-only folder is still read
        return cls(py_func, py_file) if os.path.exists(py_file) else None


class _Impl(CompileResultCacheImpl):
    _locator_classes = [_Locator]  # noqa: RUF012 - numba's class attribute


class _FunctionCache(FunctionCache):
    _impl_class = _Impl


class KernelFunctionCache(_Cache):
    """numba's disk cache of one of edmsim's compiled functions (:func:`edmsim.compiler.jit.jit`),
    in :func:`cache_folder`: chosen on the first compile or load (not at import), read from
    a read-only folder, saved only into a writable one, and a failed save (a full disk) is
    skipped with one :class:`~edmsim.compiler.kernel_cache.CacheWarning`."""

    def __init__(self, py_func: Any) -> None:
        self._py_func = py_func
        self._cache: Any = None  # numba's FunctionCache (unannotated)
        self._ready = False
        self._enabled = True

    def _get(self) -> Any:
        if not self._ready:
            self._ready = True
            if os.path.exists(self._py_func.__code__.co_filename):  # not a kernel compiled from memory
                make: Any = _FunctionCache
                self._cache = make(self._py_func)
        return self._cache

    @property
    def cache_path(self) -> str | None:
        """The folder of this function's cached files (None when it cannot be cached)."""
        found = self._get()
        return None if found is None else found.cache_path

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        found = self._get() if self._enabled else None
        if found is None:
            return None
        try:
            return found.load_overload(sig, target_context)
        except OSError:  # unreadable files: compile instead
            return None

    def save_overload(self, sig: Any, data: Any) -> None:
        folder = cache_folder()
        found = self._get() if self._enabled and folder.writable else None
        if found is None or folder.path in _UNWRITABLE:
            return
        try:
            found.save_overload(sig, data)
        except OSError as err:  # a full or unwritable cache costs the caching only
            _UNWRITABLE.add(folder.path)
            _cannot_write(folder.path, err)

    def enable(self) -> None:
        self._enabled = True

    def disable(self) -> None:
        self._enabled = False

    def flush(self) -> None:
        found = self._get()
        if found is not None and cache_folder().writable:
            found.flush()

