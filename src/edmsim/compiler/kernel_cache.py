"""The on-disk compile cache: the generated system modules (:mod:`edmsim.engine.system`), numba's
compiled files of them, and numba's compiled files of edmsim's own modules, all in one folder.

Where (:func:`kernel_cache_dir`): ``$EDMSIM_CACHE_DIR``, else ``$XDG_CACHE_HOME/edmsim`` or
``~/.cache/edmsim``. Which folder a process uses (:func:`cache_folder`, decided on its first
compile or load):

* that folder, created if need be, when it can be written;
* that folder *read-only* when it exists but cannot be written: what it holds loads as it
  is, a kernel it lacks compiles in memory, and nothing is written, there or anywhere else;
* when it cannot be created (no permission, a regular file on its path), the private
  folder ``$TMPDIR/edmsim-kernels-<uid>``: created with mode 0700, and refused unless it is
  a folder of this user's that nobody else can open. A :class:`CacheWarning` says so once.

A full or unwritable cache costs only the caching: a kernel that cannot be written runs
from memory, and a failed save of numba's files is skipped (a :class:`CacheWarning` once).

Every name carries the digest of the sources it compiles (:func:`sources_digest`): an entry
of other sources (an earlier edmsim, an edited component) is *stale*. Stale entries that no
process has used for :data:`PRUNE_AFTER_S` are removed when a new kernel is written (a
version still in use elsewhere keeps its own); :func:`clear_cache` removes them, or all,
at once. Removal stays inside the folder, touches only edmsim's own names and never follows
a symbolic link.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import importlib.util
import linecache
import os
import re
import shutil
import stat
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from edmsim.compiler.cache_folder import (
    _DIGEST,
    _MODULE,
    _NUMBA,
    _USED,
    PRUNE_AFTER_S,
    CacheFolder,
    _cannot_write,
    _reason,
    _warn,
    cache_folder,
    sources_digest,
)

__all__ = [
    "CacheInfo",
    "cache_info",
    "clear_cache",
    "load_module",
]

# --- generated modules -------------------------------------------------------------------------------
def module_name(text: str) -> str:
    """The name of the generated module of ``text``: the sources digest, then the text's."""
    sources = sources_digest()
    return f"edmsim_system_{sources[:_DIGEST]}_{hashlib.sha256((text + sources).encode()).hexdigest()[:16]}"


def load_module(text: str) -> ModuleType:
    """The module of ``text`` (a generated system), imported once per process: from the
    cache folder when it holds exactly ``text`` (rewritten atomically if it holds anything
    else, a file truncated by a crash for one), else compiled from memory, uncached."""
    name = module_name(text)
    if name in sys.modules:
        return sys.modules[name]
    folder = cache_folder()
    path = folder.path / f"{name}.py"
    holds = _holds(path, text)
    if folder.writable and not holds:
        try:
            _write_atomic(path, text)
            holds = True
            _prune(folder.path)
        except OSError as err:
            _cannot_write(folder.path, err)
    elif not holds:
        _warn(f"the read-only kernel cache {folder.path} lacks a kernel: it compiles uncached (this can take minutes).")
    if holds:
        _mark_used(folder)
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            with _edmsim_caching():
                spec.loader.exec_module(module)
            return module
        except OSError:  # removed meanwhile (a cache cleared by another process): from memory
            del sys.modules[name]
    return _from_memory(name, text)


@contextlib.contextmanager
def _edmsim_caching() -> Iterator[None]:
    """While a generated module runs its definitions, numba's ``cache=True`` (the
    integrator's parallel batch functions use it) means
    :class:`~edmsim.compiler.numba_cache.KernelFunctionCache` too, so that nothing is cached outside
    the cache folder, nor fails without a file. Every compiled function of edmsim's own
    modules is made a numba dispatcher first (:func:`edmsim.compiler.jit.compile_all`)."""
    from numba.core.dispatcher import Dispatcher

    from edmsim.compiler.jit import compile_all
    from edmsim.compiler.numba_cache import KernelFunctionCache

    compile_all()

    def enable_caching(dispatcher: Any) -> None:
        dispatcher._cache = KernelFunctionCache(dispatcher.py_func)

    patched: Any = Dispatcher
    original = patched.enable_caching
    patched.enable_caching = enable_caching
    try:
        yield
    finally:
        patched.enable_caching = original


def _holds(path: Path, text: str) -> bool:
    try:
        return path.read_bytes() == text.encode("utf-8")
    except OSError:
        return False


def _write_atomic(path: Path, text: str) -> None:
    """``path`` holding ``text``, through a temporary file and a rename, so that a reader
    sees the old file or the whole new one, never a part."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _from_memory(name: str, text: str) -> ModuleType:
    """The module compiled from ``text`` with no file (numba caches nothing of it)."""
    filename = f"<edmsim kernel {name}>"
    linecache.cache[filename] = (len(text), None, text.splitlines(True), filename)  # for tracebacks
    module = ModuleType(name)
    sys.modules[name] = module
    with _edmsim_caching():
        exec(compile(text, filename, "exec"), module.__dict__)
    return module


def _mark_used(folder: CacheFolder) -> None:
    """Stamp the current sources as in use (once per process), so no other version prunes them."""
    if not folder.writable or (folder.path, "used") in _MARKED:
        return
    _MARKED.add((folder.path, "used"))
    marker = folder.path / _NUMBA / sources_digest()[:_DIGEST] / _USED
    try:
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.touch()
    except OSError:
        pass  # a marker is only a courtesy to pruning


_MARKED: set[tuple[Path, str]] = set()


# --- what the cache holds, and clearing it -------------------------------------------------------------
@dataclass(frozen=True)
class _Entry:
    path: Path
    digest: str | None
    """The sources digest the entry belongs to (``None``: an earlier edmsim's, always stale)."""
    module: str
    """The generated module it belongs to (a numba folder of edmsim's modules: the digest)."""
    size: int
    is_dir: bool = False


@dataclass(frozen=True)
class CacheInfo:
    """What the cache folder holds: its ``current`` and ``stale`` entries (generated modules,
    numba files, numba folders of edmsim's modules)."""

    folder: CacheFolder
    current: tuple[_Entry, ...]
    stale: tuple[_Entry, ...]

    @staticmethod
    def _size(entries: tuple[_Entry, ...]) -> str:
        size = sum(e.size for e in entries)
        return f"{size / 1e6:.1f} MB" if size >= 1e5 else f"{size / 1e3:.1f} kB"

    @staticmethod
    def _kernels(entries: tuple[_Entry, ...]) -> int:
        return sum(1 for e in entries if e.path.suffix == ".py")

    def describe(self) -> str:
        """A few lines for ``edmsim cache info``."""
        f = self.folder
        how = "writable" if f.writable else "read-only"
        lines = [f"Kernel cache: {f.path} ({how}{', the private fallback folder' if f.fallback else ''})"]
        digest = sources_digest()[:_DIGEST]
        lines.append(f"  current (sources {digest}): {self._kernels(self.current)} kernels, {len(self.current)} "
                     f"entries, {self._size(self.current)}")
        digests = sorted({e.digest or "an earlier edmsim" for e in self.stale})
        lines.append(f"  stale: {self._kernels(self.stale)} kernels, {len(self.stale)} entries, "
                     f"{self._size(self.stale)}" + (f" (sources {', '.join(digests)})" if digests else ""))
        if self.stale:
            lines.append(f"  `edmsim cache clear --stale` removes them now; entries unused for "
                         f"{PRUNE_AFTER_S / 3600:g} h go when a kernel is next written")
        return "\n".join(lines)


def cache_info() -> CacheInfo:
    """The entries of the cache folder in use, current and stale."""
    folder = cache_folder()
    entries = _entries(folder.path)
    current = sources_digest()[:_DIGEST]
    return CacheInfo(folder, tuple(e for e in entries if e.digest == current),
                     tuple(e for e in entries if e.digest != current))


def clear_cache(*, stale_only: bool = False) -> int:
    """Remove every entry of the cache folder in use (or only the stale ones); returns how
    many. Only edmsim's own names go, symbolic links are never followed, and a read-only
    folder is refused in one sentence."""
    from edmsim.errors import ParameterError

    folder = cache_folder()
    if not folder.writable:
        raise ParameterError(f"the kernel cache {folder.path} is read-only: nothing can be removed from it.")
    info = cache_info()
    return _remove(info.stale if stale_only else info.current + info.stale)


def _prune(folder: Path) -> None:
    """Remove the stale entries that no process has used for :data:`PRUNE_AFTER_S`: those
    of one sources digest (or, of an earlier edmsim, of one module) go together once the
    newest of them, and the digest's last-used stamp, are that old."""
    if (folder, "pruned") in _MARKED:
        return
    _MARKED.add((folder, "pruned"))
    current = sources_digest()[:_DIGEST]
    groups: dict[str, list[_Entry]] = {}
    for e in _entries(folder):
        if e.digest != current:
            groups.setdefault(e.digest or e.module, []).append(e)
    for key, entries in groups.items():
        marker = folder / _NUMBA / key / _USED if entries[0].digest else None
        last = max([_mtime(e.path) for e in entries] + ([_mtime(marker)] if marker else []))
        if time.time() - last > PRUNE_AFTER_S:
            _remove(tuple(entries))


def _mtime(path: Path) -> float:
    try:
        return os.lstat(path).st_mtime
    except OSError:
        return 0.0


def _entries(folder: Path) -> list[_Entry]:
    """edmsim's entries in ``folder``: generated modules (and their temporary files), their
    numba files in ``__pycache__``, and the numba folders of edmsim's modules. Nothing behind
    a symbolic link is listed."""
    found: list[_Entry] = []
    for entry in _scan(folder):
        name = entry.name
        if name.endswith(".py"):
            m = _MODULE.fullmatch(name.removesuffix(".py"))
        elif name.startswith(".") and name.endswith(".tmp"):  # a module being written, or left by a crash
            m = _MODULE.fullmatch(name[1:].split(".", 1)[0])
        else:
            m = None
        if m and entry.is_file(follow_symlinks=False):
            found.append(_Entry(Path(entry.path), m.group(1), m.group(0), entry.stat(follow_symlinks=False).st_size))
    for entry in _scan(folder / "__pycache__"):  # numba's files: <module>.<function>-<line>.py311.nbi, .nbc, .tmp.*
        name = entry.name
        numba = name.endswith((".nbi", ".nbc")) or ".nbi.tmp." in name or ".nbc.tmp." in name
        m = _MODULE.fullmatch(name.split(".", 1)[0])
        if numba and m and entry.is_file(follow_symlinks=False):
            found.append(_Entry(Path(entry.path), m.group(1), m.group(0), entry.stat(follow_symlinks=False).st_size))
    for entry in _scan(folder / _NUMBA):
        if entry.is_dir(follow_symlinks=False) and re.fullmatch(r"[0-9a-f]{12}", entry.name):
            found.append(_Entry(Path(entry.path), entry.name, entry.name, _tree_size(Path(entry.path)), is_dir=True))
    return found


def _scan(folder: Path) -> list[os.DirEntry[str]]:
    """The entries of ``folder``, none if it is missing or a symbolic link."""
    try:
        if stat.S_ISLNK(os.lstat(folder).st_mode):
            return []
        with os.scandir(folder) as it:
            return list(it)
    except OSError:
        return []


def _tree_size(folder: Path) -> int:
    size = 0
    for root, _, files in os.walk(folder):  # os.walk does not follow links to folders
        for name in files:
            with contextlib.suppress(OSError):
                size += os.lstat(os.path.join(root, name)).st_size
    return size


def _remove(entries: tuple[_Entry, ...]) -> int:
    removed = 0
    for e in entries:
        try:
            if e.is_dir:
                shutil.rmtree(e.path)  # refuses a link, and removes links inside without following them
            else:
                e.path.unlink()
            removed += 1
        except FileNotFoundError:
            pass  # removed meanwhile
        except OSError as err:
            if err.errno not in (errno.ENOENT,):
                _warn(f"cannot remove {e.path} from the kernel cache ({_reason(err)}).")
    return removed
