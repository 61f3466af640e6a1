"""The one compilation setting for all compiled code.

* cached on disk (:class:`~edmsim.compiler.numba_cache.KernelFunctionCache`, numba's cache in
  edmsim's cache folder), so a second run does not compile again.
* ``error_model="numpy"``: IEEE division, no Python ZeroDivisionError checks in the loop.
* ``nogil=True``: threads run kernels in parallel (the batch API).
* ``_nrt=False``: no reference counting. The kernel allocates nothing (the driver passes
  every buffer in), and without this numba's atomic reference counting of the array
  arguments costs more than the arithmetic of a right-hand side.
* ``no_cfunc_wrapper=True``: no C-callable wrapper of each function (numba builds one for
  calls by address, which nothing here makes): about 3 s less of the 35-39 s of CPU a
  composition takes to compile, the compiled code itself unchanged.

numba is imported when it is first needed, not when a module that defines compiled functions
is imported (``edmsim --help`` and ``edmsim params`` never need it): until then :func:`jit`
returns a :class:`Deferred` stand-in. :func:`compile_all` (run before a generated system
module is imported, and by the first call of any stand-in) makes every stand-in a numba
dispatcher and puts the dispatcher in its place in every edmsim module (and in the module that
defined it, a component of one's own), so that numba, which
resolves the functions a compiled function calls through its module's globals, sees only
dispatchers.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any, TypeVar, cast

_Function = TypeVar("_Function", bound=Callable[..., Any])
_OPTIONS: dict[str, Any] = {
    "nogil": True, "error_model": "numpy", "_nrt": False, "fastmath": {"contract"}, "no_cfunc_wrapper": True,
}


class Deferred:
    """A compiled function before numba is loaded: called, it compiles every stand-in
    (:func:`compile_all`) and runs its dispatcher."""

    def __init__(self, function: Callable[..., Any], options: dict[str, Any]) -> None:
        self.py_func = function
        self.options = options
        self.dispatcher: Any = None
        self.__doc__ = function.__doc__
        self.__name__ = function.__name__
        self.__module__ = function.__module__
        self.__qualname__ = function.__qualname__
        self.__wrapped__ = function

    def __call__(self, *args: Any) -> Any:
        compile_all()
        return self.dispatcher(*args)

    def __repr__(self) -> str:
        return f"<deferred compiled function {self.__module__}.{self.__qualname__}>"


_DEFERRED: list[Deferred] = []
_LOADED = False


def _dispatcher(function: Callable[..., Any], options: dict[str, Any]) -> Any:
    from numba import njit

    from edmsim.compiler.numba_cache import KernelFunctionCache

    dispatcher = njit(function, **options)
    # what numba's cache=True does (Dispatcher.enable_caching), with edmsim's cache in its place
    dispatcher._cache = KernelFunctionCache(dispatcher.py_func)
    return dispatcher


def compile_all() -> None:
    """Import numba, make every :class:`Deferred` a dispatcher, and put each dispatcher in
    the place of its stand-in in every loaded edmsim module and in the modules that defined
    them (once per process)."""
    global _LOADED
    if _LOADED:
        return
    for deferred in _DEFERRED:
        deferred.dispatcher = _dispatcher(deferred.py_func, deferred.options)
    _LOADED = True
    homes = {deferred.__module__ for deferred in _DEFERRED}  # a component of one's own, outside edmsim
    for name, module in list(sys.modules.items()):
        if module is None or not (name == "edmsim" or name.startswith("edmsim.") or name in homes):
            continue
        namespace = vars(module)
        for key, value in list(namespace.items()):
            if isinstance(value, Deferred):
                namespace[key] = value.dispatcher


def _compiled(function: Callable[..., Any], options: dict[str, Any]) -> Any:
    if _LOADED:
        return _dispatcher(function, options)
    deferred = Deferred(function, options)
    _DEFERRED.append(deferred)
    return deferred


def python_function(function: _Function, /) -> _Function:
    """The Python function behind a compiled one, for Python callers that should not load
    numba (the parameter checks: ``edmsim params`` needs no compiler)."""
    return cast("_Function", getattr(function, "py_func", function))


def jit(function: _Function, /) -> _Function:
    """Compile ``function`` with the settings above. Typed as the function itself: the
    compiled dispatcher is called like the Python function, so mypy checks its calls."""
    return cast("_Function", _compiled(function, _OPTIONS))


def inline(function: _Function, /) -> _Function:
    """:func:`jit`, and inlined into its callers by numba."""
    return cast("_Function", _compiled(function, {**_OPTIONS, "inline": "always"}))
