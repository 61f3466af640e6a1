"""A cold start in parallel: compile the kernels a command will run, one composition per
process, before it runs them.

numba compiles a composition's kernel on its first call, and a command that runs several
compositions (``edmsim reproduce``: the open loop, the servo and the EDM system) would
compile them one after the other on one core. :func:`warm_kernels` compiles each
composition that the kernel cache lacks in a process of its own, by a run of two output
rows of it (the very functions, with the very argument types, that the full run calls),
which writes numba's files into the shared cache folder; the command then loads them from
there. It is only a head start: when processes cannot be started, on one core, with a
read-only cache, or when a process fails, nothing is compiled ahead and the command
compiles lazily as it always did.
"""

from __future__ import annotations

import multiprocessing
import os
import warnings
from collections.abc import Iterable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from edmsim.compiler.cache_folder import cache_folder
from edmsim.compiler.kernel_cache import module_name
from edmsim.config.blocks import SystemParams
from edmsim.engine.system import System
from edmsim.simulation.experiments import DURATION_FIELDS, Model, simulate, system_of

__all__ = ["available_cores", "is_cached", "kernel_functions", "warm_kernels"]


def kernel_functions(progress: bool) -> tuple[str, ...]:
    """The generated functions a :func:`~edmsim.simulation.experiments.simulate` call
    calls from Python (what it inlines or calls from them compiles with them): in one call,
    or with ``progress`` in pieces behind the progress bar."""
    run = ("start", "emit", "fresh_solver", "advance") if progress else ("integrate",)
    return ("output_rows", "initial_state", *run)


def is_cached(system: System, progress: bool) -> bool:
    """Whether the cache folder holds numba's files of every function of ``system`` that a
    run calls (:func:`kernel_functions`), so that a run loads its kernel without compiling."""
    folder = cache_folder().path
    name = module_name(system.source())
    if not (folder / f"{name}.py").is_file():
        return False
    numba_files = folder / "__pycache__"
    return all(any(numba_files.glob(f"{name}.{function}-*.nbi")) for function in kernel_functions(progress))


def available_cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count() or 1


def warm_kernels(params: SystemParams, runs: Iterable[tuple[str, Model]], *, progress: bool = False,
                 workers: int | None = None) -> int:
    """Compile the kernels of ``runs`` (``(experiment, model)`` pairs of ``params``) that the
    cache lacks, each composition in a process of its own, on ``workers`` cores (default:
    the available ones); returns how many compositions were compiled so.

    The processes run at once, up to two per core: the three compositions of ``edmsim
    reproduce`` then share two cores evenly, where one process per core would leave one core
    compiling two of them while the other idles.

    ``progress`` says how the runs will be made (:func:`kernel_functions`). Nothing is
    compiled ahead (0) when fewer than two compositions are missing or two processes cannot
    run at once, when the cache folder is read-only, or when the processes cannot be started;
    a composition whose process fails is left to compile on its first run.
    """
    folder = cache_folder()
    workers = available_cores() if workers is None else workers
    if not folder.writable or workers < 2:
        return 0
    missing: dict[int, tuple[System, SystemParams, str, Model]] = {}
    for experiment, model in runs:
        system = system_of(params.model(model), experiment)
        if id(system) not in missing and not is_cached(system, progress):
            missing[id(system)] = (system, params, experiment, model)
    if len(missing) < 2:
        return 0
    largest_first = sorted(missing.values(), key=lambda job: -len(job[0].components))
    try:
        with ProcessPoolExecutor(
            max_workers=min(2 * workers, len(missing)), mp_context=multiprocessing.get_context("spawn"),
            initializer=_use_folder, initargs=(folder.path,),
        ) as pool:
            futures = [pool.submit(_compile, job_params, experiment, model, progress, k == len(largest_first) - 1)
                       for k, (_, job_params, experiment, model) in enumerate(largest_first)]
            return sum(1 for future in futures if future.exception() is None)
    except (OSError, RuntimeError, NotImplementedError):  # no processes here (a sandbox, a frozen program)
        return 0


def _use_folder(path: Path) -> None:
    """A worker caches in its parent's folder (its fallback folder included), and says nothing:
    its warnings are the parent's to give, on the full run."""
    os.environ["EDMSIM_CACHE_DIR"] = str(path)
    warnings.simplefilter("ignore")


def _compile(params: SystemParams, experiment: str, model: Model, progress: bool, metrics: bool) -> None:
    """A run of two output rows of ``experiment``, which compiles (and caches) every function
    of its kernel the full run calls, and with ``metrics`` its metrics (edmsim's own compiled
    functions, the same for every composition: one process compiles them, the smallest
    composition's, while the others compile theirs)."""
    short = params.with_values({DURATION_FIELDS[experiment]: 2 * params.solver.output_interval_s})
    result = simulate(short, experiment, model, progress=progress)
    if metrics:
        _ = result.metrics
