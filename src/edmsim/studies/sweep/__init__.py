"""Parameter sweeps: a TOML spec, variants built lazily per chunk, resumable output, run
locally or on a Dask cluster.

A sweep is a :class:`SweepSpec`: one experiment and model, a base parameter set, and the
swept parameters, either a full grid (:class:`GridAxis`) or samples of distributions
(:class:`Uniform`, :class:`Normal`; plain random or Latin hypercube). Variant ``i`` belongs
to chunk ``i // chunk_size``; :meth:`SweepSpec.chunk_values` builds one chunk's parameter
values from the spec and the chunk index alone, so nothing holds every variant at once,
and a rerun gives the same variants to the bit.

:func:`run_sweep` writes, in the output directory:

* ``chunks/chunk_000123.parquet``: one per chunk, written atomically as it finishes;
* ``manifest.json``: the spec hash, ``n_variants``, ``chunk_size`` and the finished chunks;
* ``spec.toml``: a copy of the spec;
* with ``pulse.seed`` swept, ``monte_carlo.csv``: each metric's mean and confidence
  interval over the seeds (:func:`seed_confidence`);
* at the end ``metrics.parquet`` (every chunk, streamed), ``metrics.nc`` (grid: one
  dimension per swept parameter; random/lhs: a ``variant`` dimension) and a figure.

A run that is killed and started again skips every chunk file that exists. With a
``scheduler`` address each chunk is one Dask task; only this process writes files.
"""

from edmsim.studies.sweep.run import chunk_path, figure_path, run_chunk, run_sweep, seed_confidence
from edmsim.studies.sweep.spec import (
    MAX_CHUNK_SIZE,
    MAX_VARIANTS,
    GridAxis,
    Normal,
    SweepSpec,
    Uniform,
    check_run_count,
    load_sweep_spec,
    parse_parameter,
    parse_sweep_spec,
)

__all__ = [
    "GridAxis",
    "Normal",
    "SweepSpec",
    "Uniform",
    "MAX_CHUNK_SIZE",
    "MAX_VARIANTS",
    "check_run_count",
    "chunk_path",
    "figure_path",
    "load_sweep_spec",
    "parse_parameter",
    "parse_sweep_spec",
    "run_chunk",
    "run_sweep",
    "seed_confidence",
]
