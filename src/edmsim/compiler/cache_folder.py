"""Where the compile cache lives (:func:`kernel_cache_dir`), which folder a process uses
(:func:`cache_folder`: the configured one, read-only, or a private fallback) and the
digest of the sources every cached name carries (:func:`sources_digest`).
:mod:`edmsim.compiler.kernel_cache` says what the folder holds."""

from __future__ import annotations

import hashlib
import os
import re
import stat
import tempfile
import warnings
from dataclasses import dataclass
from functools import cache
from pathlib import Path

__all__ = [
    "PRUNE_AFTER_S",
    "CacheFolder",
    "CacheWarning",
    "cache_folder",
    "kernel_cache_dir",
    "sources_digest",
]

_PACKAGE = Path(__file__).resolve().parent.parent
PRUNE_AFTER_S = 24 * 3600.0
"""Stale entries unused for this long are pruned when a kernel is written."""
_DIGEST = 12
"""Hex digits of the sources digest in every name."""
_MODULE = re.compile(r"edmsim_system_(?:([0-9a-f]{12})_)?[0-9a-f]{16,20}")
"""A generated module's name: the sources digest, then the digest of its text (an earlier
edmsim wrote the text's digest alone)."""
_NUMBA = "edmsim-numba"
"""The subfolder of numba's files of edmsim's own modules, one folder per sources digest."""
_USED = ".last-used"
"""Touched in a sources digest's numba folder by each process that loads one of its kernels."""


class CacheWarning(UserWarning):
    """The kernel cache is not used as configured (read-only, full, or a fallback folder);
    the run goes on."""


def kernel_cache_dir() -> Path:
    """Where generated system modules (and numba's cache of them) live, as configured."""
    configured = os.environ.get("EDMSIM_CACHE_DIR")
    if configured:
        return Path(configured)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "edmsim"


@cache
def sources_digest() -> str:
    """Hash of every source the generated modules compile (the components, the integrator,
    the metrics, the solver status and the compile settings)."""
    files = [
        *sorted((_PACKAGE / "components").rglob("*.py")),
        _PACKAGE / "compiler" / "jit.py", _PACKAGE / "compiler" / "numba_cache.py", _PACKAGE / "solver" / "metrics.py",
        _PACKAGE / "solver" / "status.py", _PACKAGE / "solver" / "hybrid.py",
    ]
    digest = hashlib.sha256()
    for f in files:
        digest.update(str(f.relative_to(_PACKAGE)).encode())
        digest.update(f.read_bytes())
    return digest.hexdigest()


# --- the folder in use -------------------------------------------------------------------------------
@dataclass(frozen=True)
class CacheFolder:
    """The folder a process caches in: ``writable`` or read as it is; ``fallback`` if it is
    the private temporary folder in place of the configured one."""

    path: Path
    writable: bool
    fallback: bool = False


def cache_folder() -> CacheFolder:
    """The folder this process uses for the configured :func:`kernel_cache_dir`."""
    return _folder_for(kernel_cache_dir())


@cache
def _folder_for(configured: Path) -> CacheFolder:
    try:
        configured.mkdir(parents=True, exist_ok=True)
    except OSError as err:  # no permission, or a regular file on the path
        private = _private_folder()
        _warn(f"the kernel cache {configured} cannot be created ({_reason(err)}): kernels are cached in the private "
              f"folder {private} instead.")
        return CacheFolder(private, True, fallback=True)
    if _can_write(configured):
        return CacheFolder(configured, True)
    _warn(f"the kernel cache {configured} is read-only: what it holds loads, other kernels compile uncached, and "
          "nothing is written.")
    return CacheFolder(configured, False)


def _private_folder() -> Path:
    """``$TMPDIR/edmsim-kernels-<uid>``, a folder only this user can open, or a refusal."""
    from edmsim.errors import ParameterError
    path = Path(tempfile.gettempdir()) / f"edmsim-kernels-{os.getuid()}"
    try:
        os.mkdir(path, 0o700)
        os.chmod(path, 0o700)  # whatever the umask
    except FileExistsError:
        pass
    except OSError as err:
        raise ParameterError(f"the kernel cache's fallback folder {path} cannot be created ({_reason(err)}): set "
                             "EDMSIM_CACHE_DIR to a folder you can write.") from None
    info = os.lstat(path)  # the link itself, never what it points to
    problem = (
        "it is not a folder" if not stat.S_ISDIR(info.st_mode)
        else f"it belongs to user {info.st_uid}, not to you ({os.getuid()})" if info.st_uid != os.getuid()
        else f"others may open it (mode {stat.S_IMODE(info.st_mode):04o}, not 0700)" if info.st_mode & 0o077
        else None
    )
    if problem:
        raise ParameterError(f"the kernel cache's fallback folder {path} is not private: {problem}; remove it, or set "
                             "EDMSIM_CACHE_DIR to a folder you can write.")
    return path


def _can_write(folder: Path) -> bool:
    try:
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def _reason(err: OSError) -> str:
    return (err.strerror or str(err)).lower()


_WARNED: set[str] = set()


def _warn(message: str) -> None:
    """A :class:`CacheWarning`, once per process."""
    if message not in _WARNED:
        _WARNED.add(message)
        warnings.warn(message, CacheWarning, stacklevel=3)


def _cannot_write(folder: Path, err: OSError) -> None:
    _warn(f"cannot write the kernel cache {folder} ({_reason(err)}): the run goes on uncached.")


_UNWRITABLE: set[Path] = set()
"""Folders a save of numba's files failed in: this process saves no more there."""
