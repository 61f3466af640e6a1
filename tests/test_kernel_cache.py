"""The compile cache of generated kernels (``edmsim.compiler.kernel_cache``, issue 21 A): a damaged
module is rewritten, the fallback folder is private or refused, a full disk costs only the
caching, a read-only cache is read and nothing is written anywhere, and ``edmsim cache``
shows and clears entries (stale ones pruned), never outside the folder nor through a link."""

from __future__ import annotations

import errno
import json
import os
import shutil
import stat
import subprocess
import sys
import tempfile
import time
import uuid
import warnings
from collections.abc import Iterator
from pathlib import Path

import pytest
from click.testing import CliRunner

from edmsim import ParameterError
from edmsim.cli import main
from edmsim.compiler import cache_folder as cf
from edmsim.compiler import kernel_cache as kc
from edmsim.compiler.cache_folder import CacheFolder, CacheWarning, cache_folder, sources_digest
from edmsim.compiler.kernel_cache import load_module, module_name

pytestmark = pytest.mark.robustness


def tiny(tag: str = "") -> str:
    """A small generated module: one compiled function (quick to compile), unique per call."""
    return (f'"""A test kernel ({tag or uuid.uuid4().hex})."""\n\nfrom edmsim.compiler.jit import jit\n\n\n'
            "@jit\ndef plus_one(x):\n    return x + 1.0\n")


@pytest.fixture
def cache_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A fresh configured cache folder (and $TMPDIR for the fallback); the folder decision,
    the once-only warnings and the prune marks start afresh."""
    folder = tmp_path / "cache"
    (tmp_path / "tmp").mkdir()
    monkeypatch.setenv("EDMSIM_CACHE_DIR", str(folder))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    for name in ("_WARNED", "_UNWRITABLE"):
        monkeypatch.setattr(cf, name, set())
    monkeypatch.setattr(kc, "_MARKED", set())
    cf._folder_for.cache_clear()
    yield folder
    cf._folder_for.cache_clear()


def fresh(module_file: str) -> None:
    """Forget the imported module, as a new process would."""
    del sys.modules[Path(module_file).stem]


def one_sentence(err: pytest.ExceptionInfo[BaseException], *words: str) -> None:
    text = str(err.value)
    assert "\n" not in text and text.endswith("."), text
    for word in words:
        assert word in text, text


# ------------------------------------------------------------------------- 1. damaged modules


@pytest.mark.parametrize("damage", ["truncated", "empty", "planted"])
def test_a_damaged_generated_module_is_rewritten_and_runs(cache_dir: Path, damage: str) -> None:
    text = tiny()
    module = load_module(text)
    assert module.plus_one(1.0) == 2.0
    path = Path(module.__file__)
    fresh(module.__file__)
    path.write_text({"truncated": text[: len(text) // 2], "empty": "",
                     "planted": "raise SystemExit('planted code ran')\n"}[damage], encoding="utf-8")
    again = load_module(text)  # before: a SyntaxError or AttributeError in every later run
    assert again.plus_one(1.0) == 2.0
    assert path.read_text(encoding="utf-8") == text
    assert not list(cache_dir.glob(".*.tmp"))


# --------------------------------------------------------------------- 2. the fallback folder


def test_an_uncreatable_cache_falls_back_to_a_private_folder_said_once(cache_dir: Path, tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder", encoding="utf-8")
    monkeypatch.setenv("EDMSIM_CACHE_DIR", str(blocker / "cache"))  # under a regular file
    private = tmp_path / "tmp" / f"edmsim-kernels-{os.getuid()}"
    with pytest.warns(CacheWarning) as seen:
        assert cache_folder() == CacheFolder(private, True, fallback=True)
        module = load_module(tiny())
    assert [str(w.message) for w in seen] == [
        f"the kernel cache {blocker / 'cache'} cannot be created (not a directory): kernels are cached in the "
        f"private folder {private} instead."
    ]
    assert Path(module.__file__).parent == private and module.plus_one(2.0) == 3.0
    info = os.lstat(private)
    assert stat.S_ISDIR(info.st_mode) and stat.S_IMODE(info.st_mode) == 0o700 and info.st_uid == os.getuid()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # said once
        assert cache_folder().fallback and load_module(tiny()).plus_one(0.0) == 1.0


@pytest.mark.parametrize("planted", ["open_to_all", "another_users", "a_link"])
def test_a_fallback_folder_that_is_not_private_is_refused_and_its_module_never_runs(
    cache_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, planted: str
) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder", encoding="utf-8")
    monkeypatch.setenv("EDMSIM_CACHE_DIR", str(blocker / "cache"))
    private = tmp_path / "tmp" / f"edmsim-kernels-{os.getuid()}"
    inside = private
    if planted == "open_to_all":
        private.mkdir()
        private.chmod(0o777)
        words = "others may open it (mode 0777, not 0700)"
    elif planted == "another_users":
        if os.getuid() != 0:
            pytest.skip("handing a folder to another user needs root")
        private.mkdir(mode=0o700)
        os.chown(private, 65534, 65534)
        words = "it belongs to user 65534"
    else:
        inside = tmp_path / "elsewhere"
        inside.mkdir(mode=0o700)
        private.symlink_to(inside)
        words = "it is not a folder"
    text = tiny()
    (inside / f"{module_name(text)}.py").write_text("raise SystemExit('planted code ran')\n", encoding="utf-8")
    with pytest.raises(ParameterError) as err:
        load_module(text)
    one_sentence(err, str(private), "is not private", words, "EDMSIM_CACHE_DIR")


# ------------------------------------------------------------------------------ 3. a full disk


def _full(*args: object, **kwargs: object) -> None:
    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_full_disk_under_numbas_save_costs_only_the_caching(cache_dir: Path,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    import numba.core.caching

    monkeypatch.setattr(numba.core.caching.IndexDataCacheFile, "_save_index", _full)
    with pytest.warns(CacheWarning) as seen:
        module = load_module(tiny())
        assert module.plus_one(1.0) == 2.0  # compiled; its save failed
    assert [str(w.message) for w in seen] == [
        f"cannot write the kernel cache {cache_dir} (no space left on device): the run goes on uncached."
    ]
    assert not list((cache_dir / "__pycache__").glob("*.nbi"))


def test_a_full_disk_under_the_module_write_runs_the_kernel_from_memory(cache_dir: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    text = tiny()
    with monkeypatch.context() as full, pytest.warns(CacheWarning, match="no space left on device"):
        full.setattr(os, "replace", _full)  # the rename that would publish the module
        module = load_module(text)
    assert module.plus_one(1.0) == 2.0 and getattr(module, "__file__", None) is None
    assert not [p.name for p in cache_dir.iterdir() if p.name.startswith((".edmsim", "edmsim_system"))]  # no part
    fresh(f"{module.__name__}.py")
    assert Path(load_module(text).__file__).read_text(encoding="utf-8") == text  # room again: cached


FULL_DISK_RUN = """
import errno, sys
import numba.core.caching

def full(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")

numba.core.caching.IndexDataCacheFile._save_index = full  # every numba save finds the disk full
from edmsim.cli import main
main(sys.argv[1:])
"""


def test_simulate_goes_on_uncached_when_the_cache_disk_is_full(tmp_path: Path) -> None:
    """Before, the run died with "cannot write the output", although the output had room."""
    out = tmp_path / "out"
    env = {**os.environ, "EDMSIM_CACHE_DIR": str(tmp_path / "cache"), "MPLBACKEND": "Agg"}
    done = subprocess.run([sys.executable, "-c", FULL_DISK_RUN, "simulate", "--experiment", "open-loop", "--model",
                           "linear", "--out", str(out), "--no-trace"], capture_output=True, text=True, env=env,
                          timeout=900)
    assert done.returncode == 0, done.stderr
    assert done.stderr.splitlines() == [f"Warning: cannot write the kernel cache {tmp_path / 'cache'} (no space left "
                                        "on device): the run goes on uncached."], done.stderr
    assert json.loads((out / "metrics.json").read_text())["open-loop"]["linear"]["peak_velocity_rad_s"] > 0


# --------------------------------------------------------------------------- 4. read-only cache


READ_ONLY_RUN = """
import json, sys, warnings
from edmsim.compiler.kernel_cache import load_module

with warnings.catch_warnings(record=True) as seen:
    warnings.simplefilter("always")
    warm = load_module(sys.argv[1])
    value = warm.plus_one(1.0)
    cold = load_module(sys.argv[2])
    other = cold.plus_one(2.0)
stats = warm.plus_one.stats
print(json.dumps({"value": value, "other": other, "hits": sum(stats.cache_hits.values()),
                  "misses": sum(stats.cache_misses.values()), "warnings": [str(w.message) for w in seen]}))
"""


def _bound_by_file_modes(argv: list[str]) -> list[str]:
    """``argv`` run so that file modes bind it: as root (whom ``chmod a-w`` does not stop),
    under setpriv with every capability dropped (root without CAP_DAC_OVERRIDE)."""
    if os.getuid() != 0:
        return argv
    setpriv = shutil.which("setpriv")
    wrapped = [setpriv, "--bounding-set=-all", "--inh-caps=-all"] if setpriv else []
    if not wrapped or subprocess.run([*wrapped, "true"], capture_output=True).returncode != 0:
        pytest.skip("as root, a read-only folder needs setpriv (util-linux) able to drop root's capabilities")
    return [*wrapped, *argv]


def test_a_read_only_cache_is_read_and_nothing_is_written_anywhere(cache_dir: Path, tmp_path: Path) -> None:
    warm_text, cold_text = tiny(), tiny()
    module = load_module(warm_text)
    assert module.plus_one(0.0) == 1.0  # compiled and saved into the cache
    for root, dirs, files in os.walk(cache_dir):
        for name in [*dirs, *files]:
            os.chmod(os.path.join(root, name), 0o555 if name in dirs else 0o444)
    cache_dir.chmod(0o555)
    before = sorted(p.relative_to(cache_dir) for p in cache_dir.rglob("*"))
    home = tmp_path / "home"
    home.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("XDG_CACHE_HOME", "NUMBA_CACHE_DIR")}
    env.update(EDMSIM_CACHE_DIR=str(cache_dir), HOME=str(home))
    try:
        done = subprocess.run(_bound_by_file_modes([sys.executable, "-c", READ_ONLY_RUN, warm_text, cold_text]),
                              capture_output=True, text=True, env=env, cwd=home, timeout=600)
    finally:
        for root, dirs, _ in os.walk(cache_dir):
            for name in dirs:
                os.chmod(os.path.join(root, name), 0o755)
        cache_dir.chmod(0o755)
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout)
    assert seen["value"] == 2.0 and seen["other"] == 3.0
    assert (seen["hits"], seen["misses"]) == (1, 0)  # loaded, not compiled again
    assert seen["warnings"] == [
        f"the kernel cache {cache_dir} is read-only: what it holds loads, other kernels compile uncached, and nothing "
        "is written.",
        f"the read-only kernel cache {cache_dir} lacks a kernel: it compiles uncached (this can take minutes).",
    ]
    assert sorted(p.relative_to(cache_dir) for p in cache_dir.rglob("*")) == before
    assert not list(home.rglob("*"))  # numba's user-wide cache (~/.cache/numba) was not used


# ------------------------------------------------------------------- 5. edmsim cache, pruning


def _stock(folder: Path, outside: Path) -> dict[str, Path]:
    """A cache folder with current, stale and earlier-edmsim entries, the user's own files,
    and links named like entries that point outside."""
    current, stale = sources_digest()[:12], "0123456789ab"
    paths = {
        "current module": folder / f"edmsim_system_{current}_{'a' * 16}.py",
        "current index": folder / "__pycache__" / f"edmsim_system_{current}_{'a' * 16}.rhs-31.py311.nbi",
        "current data": folder / "__pycache__" / f"edmsim_system_{current}_{'a' * 16}.rhs-31.py311.1.nbc",
        "current numba": folder / "edmsim-numba" / current / "components_x" / "f-10.py311.nbi",
        "stale module": folder / f"edmsim_system_{stale}_{'b' * 16}.py",
        "stale index": folder / "__pycache__" / f"edmsim_system_{stale}_{'b' * 16}.rhs-31.py311.nbi",
        "stale numba": folder / "edmsim-numba" / stale / "components_y" / "g-12.py311.1.nbc",
        "stale temporary": folder / f".edmsim_system_{stale}_{'e' * 16}.x1y2z3.tmp",
        "earlier module": folder / f"edmsim_system_{'c' * 20}.py",
        "earlier data": folder / "__pycache__" / f"edmsim_system_{'c' * 20}.rhs-31.py311.1.nbc",
        "user notes": folder / "notes.txt",
        "user bytecode": folder / "__pycache__" / "mine.cpython-311.pyc",
        "user numba note": folder / "edmsim-numba" / "README",
        "outside file": outside / "victim.py",
        "outside folder file": outside / "victim" / "keep.nbi",
    }
    for path in paths.values():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"x" * 1000)
    links = {
        "link module": folder / f"edmsim_system_{stale}_{'d' * 16}.py",
        "link numba": folder / "edmsim-numba" / "fedcba987654",
    }
    links["link module"].symlink_to(paths["outside file"])
    links["link numba"].symlink_to(paths["outside folder file"].parent)
    return {**paths, **links}


def cache_command(*args: str) -> str:
    result = CliRunner().invoke(main, ["cache", *args])
    assert result.exit_code == 0, result.output
    return result.output


def test_cache_info_and_clear_touch_only_edmsims_entries_and_follow_no_link(cache_dir: Path, tmp_path: Path) -> None:
    paths = _stock(cache_dir, tmp_path / "outside")
    info = cache_command("info").splitlines()
    assert info[0] == f"Kernel cache: {cache_dir} (writable)"
    assert info[1] == f"  current (sources {sources_digest()[:12]}): 1 kernels, 4 entries, 4.0 kB"
    assert info[2] == "  stale: 2 kernels, 6 entries, 6.0 kB (sources 0123456789ab, an earlier edmsim)"
    assert "edmsim cache clear --stale" in info[3]

    assert cache_command("clear", "--stale") == f"Removed 6 stale entries from {cache_dir}.\n"
    gone = {k for k, p in paths.items() if not (p.exists() or p.is_symlink())}
    assert gone == {"stale module", "stale index", "stale numba", "stale temporary", "earlier module", "earlier data"}

    assert cache_command("clear") == f"Removed 4 entries from {cache_dir}.\n"
    kept = {k for k, p in paths.items() if p.exists() or p.is_symlink()}
    assert kept == {"user notes", "user bytecode", "user numba note", "outside file", "outside folder file",
                    "link module", "link numba"}
    assert paths["link numba"].is_symlink() and paths["outside folder file"].read_bytes() == b"x" * 1000
    assert "0 kernels, 0 entries" in cache_command("info")


def test_stale_entries_unused_for_a_day_are_pruned_when_a_kernel_is_written(cache_dir: Path, tmp_path: Path) -> None:
    paths = _stock(cache_dir, tmp_path / "outside")
    recent = cache_dir / "edmsim-numba" / "0123456789ab" / ".last-used"  # another version, still in use
    recent.touch()
    old = time.time() - 2 * cf.PRUNE_AFTER_S
    for key in ("earlier module", "earlier data", "stale module", "stale index", "stale temporary"):
        os.utime(paths[key], (old, old))
    numba_folder = cache_dir / "edmsim-numba" / "0123456789ab"
    for path in [*numba_folder.rglob("*"), numba_folder]:
        if path.name != ".last-used":
            os.utime(path, (old, old))
    load_module(tiny())  # writes a kernel, so it prunes
    assert not paths["earlier module"].exists() and not paths["earlier data"].exists()  # unused for two days
    assert paths["stale module"].exists() and paths["stale numba"].exists()  # its version was used just now
    assert paths["current module"].exists() and paths["user notes"].exists() and paths["outside file"].exists()
    os.utime(recent, (old, old))
    kc._MARKED.clear()
    load_module(tiny())
    assert not paths["stale module"].exists() and not paths["stale numba"].exists()
    assert not paths["stale temporary"].exists() and paths["current numba"].exists()


def test_clear_refuses_a_read_only_cache_in_one_sentence(cache_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(kc, "cache_folder", lambda: CacheFolder(cache_dir, False))
    result = CliRunner().invoke(main, ["cache", "clear"])
    assert result.exit_code == 1
    assert result.output.strip() == f"Error: the kernel cache {cache_dir} is read-only: nothing can be removed from it."


def test_a_read_only_folder_is_said_once_and_a_kernel_it_lacks_runs_from_memory(
    cache_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cache_dir.mkdir()
    monkeypatch.setattr(cf, "_can_write", lambda folder: False)  # as a folder without write permission
    with pytest.warns(CacheWarning) as seen:
        assert cache_folder() == CacheFolder(cache_dir, False)
        module = load_module(tiny())
        assert module.plus_one(1.0) == 2.0 and module.plus_one.stats.cache_path is None
        assert load_module(tiny()).plus_one(2.0) == 3.0
    assert [str(w.message).split(":")[0] for w in seen] == [
        f"the kernel cache {cache_dir} is read-only", f"the read-only kernel cache {cache_dir} lacks a kernel"]
    assert not list(cache_dir.iterdir())  # nothing written


def test_a_recompiled_kernel_refreshes_its_cache_entry(cache_dir: Path) -> None:
    module = load_module(tiny())
    assert module.plus_one(1.0) == 2.0
    assert Path(module.plus_one.stats.cache_path) == cache_dir / "__pycache__"
    module.plus_one.recompile()  # flushes numba's index, then saves anew
    assert module.plus_one(3.0) == 4.0 and list((cache_dir / "__pycache__").glob("*.nbi"))


def test_the_cache_folder_follows_xdg_cache_home_then_home(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("EDMSIM_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cf.kernel_cache_dir() == tmp_path / "xdg" / "edmsim"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cf.kernel_cache_dir() == tmp_path / "home" / ".cache" / "edmsim"


def test_a_fallback_folder_that_cannot_be_made_is_one_sentence(cache_dir: Path, tmp_path: Path,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder", encoding="utf-8")
    monkeypatch.setenv("EDMSIM_CACHE_DIR", str(blocker / "cache"))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "no-such-tmp"))
    with pytest.raises(ParameterError) as err:
        cache_folder()
    one_sentence(err, "fallback folder", "cannot be created (no such file or directory)", "EDMSIM_CACHE_DIR")


def test_a_linked_numba_folder_is_never_entered(cache_dir: Path, tmp_path: Path) -> None:
    outside = tmp_path / "outside" / "0123456789ab"
    outside.mkdir(parents=True)
    (outside / "keep.nbi").write_bytes(b"x")
    cache_dir.mkdir()
    (cache_dir / "edmsim-numba").symlink_to(outside.parent)
    assert cache_command("clear") == f"Removed 0 entries from {cache_dir}.\n"
    assert (outside / "keep.nbi").read_bytes() == b"x"
