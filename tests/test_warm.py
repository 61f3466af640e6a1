"""The parallel cold start (:mod:`edmsim.simulation.warm`): the kernels compiled in worker
processes are the ones a later process loads, without compiling anything."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from edmsim import SystemParams
from edmsim.compiler import cache_folder as cf
from edmsim.simulation import warm
from edmsim.simulation.experiments import system_for

RUNS = [("open-loop", "nonlinear"), ("servo", "nonlinear")]

# a new process: the runs of RUNS as `edmsim reproduce` makes them, then numba's own account of
# every kernel function they called: the signatures it loaded from the cache and those it compiled
LOAD_RUN = r"""
import json, sys
from edmsim import lee2016
from edmsim.simulation.experiments import simulate, system_for
from edmsim.simulation.warm import kernel_functions

stats = {}
for experiment in sys.argv[1:]:
    simulate(lee2016(), experiment, "nonlinear", progress=True).metrics
    module = system_for(experiment).module
    for name in kernel_functions(progress=True):
        s = getattr(module, name).stats
        stats[f"{experiment}.{name}"] = {"hits": sum(s.cache_hits.values()), "misses": sum(s.cache_misses.values())}
print(json.dumps(stats))
"""


@pytest.fixture
def empty_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A fresh, empty cache folder for this process and its children."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("EDMSIM_CACHE_DIR", str(folder))
    cf._folder_for.cache_clear()
    return folder


def test_kernels_warmed_in_processes_load_in_a_new_process_without_compiling(
    empty_cache: Path, preset: SystemParams
) -> None:
    assert not any(warm.is_cached(system_for(e), progress=True) for e, _ in RUNS)
    assert warm.warm_kernels(preset, RUNS, progress=True, workers=2) == 2
    assert all(warm.is_cached(system_for(e), progress=True) for e, _ in RUNS)
    done = subprocess.run([sys.executable, "-c", LOAD_RUN, *(e for e, _ in RUNS)], capture_output=True, text=True,
                          env={**os.environ, "MPLBACKEND": "Agg"}, check=True)
    stats = json.loads(done.stdout)
    assert len(stats) == len(RUNS) * len(warm.kernel_functions(progress=True))
    compiled = {name: s for name, s in stats.items() if s["misses"] or not s["hits"]}
    assert not compiled, f"compiled, not loaded from the warmed cache: {compiled}"
    # and a second warm-up finds nothing to do
    assert warm.warm_kernels(preset, RUNS, progress=True, workers=2) == 0


def _no_processes(*args: object, **kwargs: object) -> None:
    raise OSError(11, "Resource temporarily unavailable")


def test_one_core_no_processes_or_a_read_only_cache_compiles_nothing_ahead(
    empty_cache: Path, preset: SystemParams, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert warm.warm_kernels(preset, RUNS, workers=1) == 0
    with monkeypatch.context() as patch:
        patch.setattr(warm, "ProcessPoolExecutor", _no_processes)
        assert warm.warm_kernels(preset, RUNS, workers=2) == 0
    monkeypatch.setattr(warm, "cache_folder", lambda: cf.CacheFolder(empty_cache, writable=False))
    assert warm.warm_kernels(preset, RUNS, workers=2) == 0
    assert not empty_cache.exists() or not any(empty_cache.glob("*.py"))
