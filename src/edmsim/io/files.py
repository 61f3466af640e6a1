"""Files edmsim writes: atomically (a temporary file renamed into place, so that an
interrupted run never leaves a half-written result), never over a folder or a device, and
the temporary files a killed run left are cleaned up."""

from __future__ import annotations

import errno
import json
import math
import os
import re
import stat
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["OutputPathError", "output_target", "remove_stale_temp_files", "write_atomic", "write_json"]


_UMASK = os.umask(0o022)
os.umask(_UMASK)


TEMP_SUFFIX = ".tmp"
"""edmsim's temporary files are named ``.NAME.edmsim-PID-XXXXXXXX.tmp`` (see :func:`write_atomic`)."""
_TEMP_PATTERN = re.compile(r"^\..+\.edmsim-(\d+)-[A-Za-z0-9_]{8}\.tmp$")


class OutputPathError(OSError):
    """An output path that edmsim will not write: it exists and is not a regular file."""


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return pid > 0  # exists but belongs to someone else (or is no pid at all)
    return True


def is_own_temp_file(path: Path) -> bool:
    """Whether ``path``'s name follows edmsim's temporary-file pattern."""
    return _TEMP_PATTERN.match(Path(path).name) is not None


def remove_stale_temp_files(folder: Path, name: str | None = None) -> list[Path]:
    """Remove edmsim's own temporary files in ``folder`` (only those of target ``name`` if
    given) whose writing process is gone, i.e. left by a killed run; files of another
    naming pattern, and those of a process still running, are kept. Returns the removed."""
    removed: list[Path] = []
    try:
        entries = list(Path(folder).iterdir())
    except OSError:
        return removed
    for entry in entries:
        match = _TEMP_PATTERN.match(entry.name)
        if match is None or (name is not None and not entry.name.startswith(f".{name}.edmsim-")):
            continue
        if _pid_alive(int(match.group(1))) or not entry.is_file() or entry.is_symlink():
            continue
        try:
            entry.unlink()
            removed.append(entry)
        except OSError:
            pass
    return removed


def output_target(path: str | Path) -> Path:
    """Where writing ``path`` lands: a symbolic link is followed to its target. Anything
    that exists there and is not a regular file (a folder, a device, a FIFO, a socket) is
    refused with one sentence, so that an output never replaces it."""
    path = Path(path)
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        return target
    except OSError:
        return target  # let the write itself say what is wrong
    if not stat.S_ISREG(mode):
        kind = "a folder" if stat.S_ISDIR(mode) else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else (
            "a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "not a regular file"
        )
        shown = str(path) if target == path else f"{path} (a link to {target})"
        raise OutputPathError(
            errno.EEXIST,
            f"it is {kind}, and edmsim only replaces regular files; give the path of a file",
            shown,
        )
    return target


def write_atomic(path: Path, write: Any) -> None:
    """Write a file through a temporary file in the same folder, then rename it into place,
    so that an interrupted run never leaves a half-written result. ``write(tmp_path)``.

    A symbolic link is written through (its target is replaced, the link stays); a path
    that exists and is not a regular file is refused (:class:`OutputPathError`). The
    temporary file is ``.NAME.edmsim-PID-XXXXXXXX.tmp``; :func:`remove_stale_temp_files`
    removes those a killed process left (the commands call it once per output folder)."""
    target = output_target(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.edmsim-{os.getpid()}-", suffix=TEMP_SUFFIX)
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual mode of a new file
        write(Path(tmp))
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _json_safe(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``None`` (JSON has no NaN)."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, doc: Any) -> None:
    """Write ``doc`` as JSON (non-finite numbers as null), atomically."""
    text = json.dumps(_json_safe(doc), indent=2, allow_nan=False) + "\n"
    write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
