"""Sweeps: the spec is checked at the boundary, variants are built lazily and reproducibly
per chunk, the outputs match direct batch runs, a killed sweep resumes without
recomputing anything, and the figures show what they claim."""

from __future__ import annotations

import itertools
import signal
import subprocess
import sys
import textwrap
import time
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from _support import GRID_SPEC

import edmsim.studies.sweep
from edmsim import ParameterError, lee2016
from edmsim.reporting.sweep_plots import plot_sweep_distribution, plot_sweep_heatmap
from edmsim.simulation.batch import simulate_batch
from edmsim.studies.sweep import (
    GridAxis,
    Normal,
    SweepSpec,
    Uniform,
    chunk_path,
    load_sweep_spec,
    parse_sweep_spec,
    run_sweep,
)

EXAMPLE = Path(__file__).parents[1] / "examples" / "sweep_kp_coulomb.toml"
SHORT_SERVO = {"solver.output_interval_s": 1e-4, "experiment.servo_duration_s": 0.05}
KP, COULOMB = "controller.kp_v_per_m", "friction.coulomb_torque_nm"


RANDOM_SPEC = """
[sweep]
experiment = "servo"
method = "random"
samples = 23
seed = 7
chunk_size = 10
[base]
"solver.output_interval_s" = 1e-4
"experiment.servo_duration_s" = 0.05
[parameters]
"controller.kp_v_per_m" = { low = 1e5, high = 4e5, scale = "log" }
"friction.coulomb_torque_nm" = { mean = 2e-3, std = 0.5e-3 }
"""


def write_spec(folder: Path, text: str, name: str = "spec.toml") -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def spec_of(text: str, **changes: object) -> SweepSpec:
    doc = tomllib.loads(textwrap.dedent(text))
    for key, value in changes.items():
        doc["sweep"][key] = value
    return parse_sweep_spec(doc)


def all_values(spec: SweepSpec) -> dict[str, np.ndarray]:
    chunks = [spec.chunk_values(k) for k in range(spec.n_chunks)]
    return {name: np.concatenate([c[name] for c in chunks]) for name in spec.names}


# ----------------------------------------------------------------------- variants


def test_grid_variants_are_the_full_product_first_parameter_slowest() -> None:
    spec = spec_of(GRID_SPEC)
    values = all_values(spec)
    expected = list(itertools.product([1e5, 2e5, 4e5, 8e5], [0.0, 1e-3, 2e-3]))
    assert spec.n_variants == 12 and spec.n_chunks == 3
    assert list(zip(values[KP], values[COULOMB], strict=True)) == expected
    assert [len(spec.chunk_range(k)) for k in range(3)] == [5, 5, 2]


def test_random_chunk_k_comes_from_its_own_spawned_seed_sequence() -> None:
    spec = spec_of(RANDOM_SPEC)
    rng = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(2,)))
    u = rng.random(3)
    expected_kp = np.exp(np.log(1e5) + u * (np.log(4e5) - np.log(1e5)))
    expected_coulomb = rng.normal(2e-3, 0.5e-3, 3)
    chunk = spec.chunk_values(2)
    assert np.array_equal(chunk[KP], expected_kp)
    assert np.array_equal(chunk[COULOMB], expected_coulomb)


def test_random_and_lhs_variants_are_reproducible_to_the_bit() -> None:
    for text in (
        RANDOM_SPEC,
        RANDOM_SPEC.replace('"random"', '"lhs"').replace("{ mean = 2e-3, std = 0.5e-3 }", "{ low = 0.0, high = 2e-3 }"),
    ):
        first, second = all_values(spec_of(text)), all_values(spec_of(text))
        assert all(first[name].tobytes() == second[name].tobytes() for name in first)


def test_lhs_puts_exactly_one_variant_in_each_stratum_of_each_parameter() -> None:
    text = RANDOM_SPEC.replace('"random"', '"lhs"').replace(
        "{ mean = 2e-3, std = 0.5e-3 }", "{ low = 0.0, high = 2e-3 }"
    )
    spec = spec_of(text)
    values = all_values(spec)
    n = spec.n_variants
    kp_strata = np.floor(n * np.log(values[KP] / 1e5) / np.log(4e5 / 1e5)).astype(int)
    coulomb_strata = np.floor(n * values[COULOMB] / 2e-3).astype(int)
    assert sorted(kp_strata) == list(range(n))
    assert sorted(coulomb_strata) == list(range(n))


def test_a_million_variant_grid_builds_any_chunk_alone() -> None:
    kp = GridAxis(KP, tuple(np.linspace(1e5, 1e6, 1000)))
    coulomb = GridAxis(COULOMB, tuple(np.linspace(0.0, 2e-3, 1000)))
    spec = SweepSpec(experiment="servo", model="nonlinear", base=lee2016(), method="grid", parameters=(kp, coulomb))
    assert spec.n_variants == 1_000_000 and spec.n_chunks == 2000
    last = spec.chunk_values(spec.n_chunks - 1)
    assert len(last[KP]) == 500
    assert last[KP][-1] == 1e6 and last[COULOMB][-1] == 2e-3 and last[COULOMB][0] == coulomb.values[500]


def test_spec_hash_follows_the_results_not_the_text(tmp_path: Path) -> None:
    plain = load_sweep_spec(write_spec(tmp_path, GRID_SPEC, "a.toml"))
    commented = load_sweep_spec(write_spec(tmp_path, "# a comment\n" + GRID_SPEC, "b.toml"))
    other_base = load_sweep_spec(write_spec(tmp_path, GRID_SPEC.replace("0.05", "0.06"), "c.toml"))
    assert plain.digest == commented.digest != other_base.digest


def test_config_path_is_relative_to_the_spec_file(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "my.toml").write_text("[controller]\nkd_v_s_per_m = 1234.0\n", encoding="utf-8")
    spec = load_sweep_spec(
        write_spec(tmp_path / "sub", GRID_SPEC.replace('method = "grid"', 'method = "grid"\nconfig = "my.toml"'))
    )
    assert spec.base.controller.kd_v_s_per_m == 1234.0
    assert spec.base.solver.output_interval_s == 1e-4


BAD_SPECS = [
    ("[sweep]\nmethod = 'grid'\n[extra]\n", "unknown key 'extra'"),
    (
        "[sweep]\nmethd = 'grid'\n[parameters]\n'controller.kp_v_per_m' = { values = [1.0] }",
        "unknown key 'sweep.methd'",
    ),
    ("[sweep]\n[parameters]\n'controller.kp_v' = { values = [1.0] }", "parameters.controller.kp_v is unknown"),
    ("[sweep]\n[parameters]\n'solver.rtol' = { values = [1e-6] }", "set it in [base]"),
    ("[sweep]\n[parameters]\n'friction.enabled' = { values = [1.0] }", "switch or a choice"),
    (
        "[sweep]\nmethod = 'sobol'\n[parameters]\n'controller.kp_v_per_m' = { values = [1.0] }",
        "choose one of 'grid', 'random', 'lhs'",
    ),
    (
        "[sweep]\nmethod = 'random'\nsamples = 10\n[parameters]\n'controller.kp_v_per_m' = { low = 1.0, high = 2.0 }",
        "sweep.seed is missing",
    ),
    (
        "[sweep]\nmethod = 'lhs'\nseed = 1\n[parameters]\n'controller.kp_v_per_m' = { low = 1.0, high = 2.0 }",
        "sweep.samples is missing",
    ),
    (
        "[sweep]\nseed = 1\n[parameters]\n'controller.kp_v_per_m' = { values = [1.0] }",
        "sweep.seed = 1 is not allowed with method = 'grid'",
    ),
    (
        "[sweep]\nmethod = 'random'\nsamples = 10\nseed = -1\n"
        "[parameters]\n'controller.kp_v_per_m' = { low = 1.0, high = 2.0 }",
        "sweep.seed = -1 is not allowed: it must be an integer >= 0",
    ),
    (
        "[sweep]\nmethod = 'random'\nsamples = 10\nseed = 1\n"
        "[parameters]\n'controller.kp_v_per_m' = { low = 3.0, high = 2.0 }",
        "parameters.controller.kp_v_per_m.high = 2.0 is not allowed: it must be > low (3.0)",
    ),
    (
        "[sweep]\nmethod = 'lhs'\nsamples = 10\nseed = 1\n"
        "[parameters]\n'controller.kp_v_per_m' = { mean = 3.0, std = 2.0 }",
        "not allowed with method = 'lhs': give { low = .., high = .. }",
    ),
    (
        "[sweep]\nmethod = 'random'\nsamples = 10\nseed = 1\n"
        "[parameters]\n'controller.kp_v_per_m' = { low = 0.0, high = 2.0, scale = 'log' }",
        "scale = 'log' needs low > 0",
    ),
    (
        "[sweep]\n[parameters]\n'controller.kp_v_per_m' = { start = 1.0, stop = 2.0, num = 3, scale = 'ln' }",
        "choose 'linear' or 'log'",
    ),
    (
        "[sweep]\n[parameters]\n'controller.kp_v_per_m' = { low = 1.0, high = 2.0 }",
        "not allowed with method = 'grid': give { values = [...] }",
    ),
    ("[sweep]\n[parameters]\n'controller.kp_v_per_m' = { values = [1.0, 1.0] }", "the values must differ"),
    (
        "[sweep]\n[parameters]\n'controller.kp_v_per_m' = { values = [1.0, -1.0] }",
        "parameters.controller.kp_v_per_m = -1.0 does not fit the base parameters: "
        "controller.kp_v_per_m = -1.0 is not allowed: it must be a finite number >= 0",
    ),
    (
        "[sweep]\n[parameters]\n'friction.coulomb_torque_nm' = { values = [1e-3, 5e-3] }",
        "friction.breakaway_torque_nm = 0.003 is not allowed",
    ),
    (
        "[sweep]\n[parameters]\n'controller.kp_v_per_m' = { values = [1.0, 'a'] }",
        "parameters.controller.kp_v_per_m.values = 'a' is not allowed: it must be a finite number",
    ),
    (
        "[sweep]\n[base]\n'controller.kp_v_per_m' = 1.0\n[parameters]\n'controller.kp_v_per_m' = { values = [1.0] }",
        "both fixed in [base] and swept",
    ),
    (
        "[sweep]\n[base]\n'controller.kp' = 1.0\n[parameters]\n'controller.ki_v_per_m_s' = { values = [1.0] }",
        "[base]: parameter path 'controller.kp' is unknown",
    ),
    (
        "[sweep]\npreset = 'lee2016'\nconfig = 'x.toml'\n[parameters]\n'controller.kp_v_per_m' = { values = [1.0] }",
        "exclude each other",
    ),
    (
        "[sweep]\nchunk_size = 0\n[parameters]\n'controller.kp_v_per_m' = { values = [1.0] }",
        "sweep.chunk_size = 0 is not allowed: it must be an integer >= 1",
    ),
    (
        "[sweep]\nexperiment = 'edm2'\n[parameters]\n'controller.kp_v_per_m' = { values = [1.0] }",
        "sweep.experiment = 'edm2' is unknown",
    ),
    (
        "[sweep]\nplot_metric = 'speed'\n[parameters]\n'controller.kp_v_per_m' = { values = [1.0] }",
        "sweep.plot_metric = 'speed' is unknown: choose one of rise_time_s",
    ),
    ("[sweep]\n", "[parameters] is missing"),
]


@pytest.mark.parametrize(("text", "message"), BAD_SPECS, ids=[m for _, m in BAD_SPECS])
def test_bad_spec_is_one_sentence_naming_the_key(tmp_path: Path, text: str, message: str) -> None:
    path = write_spec(tmp_path, text)
    with pytest.raises(ParameterError) as err:
        load_sweep_spec(path)
    assert str(err.value).startswith(f"{path}: ")
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_spec_objects_check_themselves_where_they_are_built() -> None:
    with pytest.raises(ParameterError, match=r"std = 0\.0 is not allowed"):
        Normal(KP, 1.0, 0.0)
    with pytest.raises(ParameterError, match="is a Normal axis, which method = 'lhs' does not take"):
        SweepSpec(
            experiment="servo",
            model="nonlinear",
            base=lee2016(),
            method="lhs",
            samples=3,
            seed=1,
            parameters=(Normal(KP, 2e5, 1e4),),
        )
    assert Uniform(KP, 1, 2).high == 2.0


# ----------------------------------------------------------------------- outputs


@pytest.fixture(scope="module")
def grid_sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("grid")
    return run_sweep(write_spec(folder, GRID_SPEC), folder / "out", progress=False)


def test_sweep_metrics_equal_a_direct_batch_run_bit_for_bit(grid_sweep: Path) -> None:
    base = lee2016().with_values(SHORT_SERVO)
    combos = list(itertools.product([1e5, 2e5, 4e5, 8e5], [0.0, 1e-3, 2e-3]))
    direct = simulate_batch([base.with_values({KP: kp, COULOMB: c}) for kp, c in combos], "servo", "nonlinear")
    table = pd.read_parquet(grid_sweep / "metrics.parquet")
    assert list(table["variant"]) == list(range(12))
    assert list(zip(table[KP], table[COULOMB], strict=True)) == combos
    pd.testing.assert_frame_equal(table[list(direct.columns)], direct, check_exact=True)


def test_sweep_directory_holds_chunks_manifest_spec_table_dataset_and_heatmap(grid_sweep: Path) -> None:
    import json

    assert sorted(p.name for p in (grid_sweep / "chunks").iterdir()) == [f"chunk_00000{k}.parquet" for k in range(3)]
    manifest = json.loads((grid_sweep / "manifest.json").read_text())
    spec = load_sweep_spec(grid_sweep / "spec.toml")
    assert manifest["spec_hash"] == spec.digest
    assert (manifest["n_variants"], manifest["chunk_size"], manifest["finished_chunks"], manifest["complete"]) == (
        12,
        5,
        [0, 1, 2],
        True,
    )
    assert (grid_sweep / "spec.toml").read_text() == textwrap.dedent(GRID_SPEC)
    assert (grid_sweep / "heatmap_settling_time_s.png").stat().st_size > 10_000
    assert not list(grid_sweep.rglob("*.tmp"))


def test_grid_dataset_dimensions_are_the_swept_parameters(grid_sweep: Path) -> None:
    ds = xr.load_dataset(grid_sweep / "metrics.nc", engine="h5netcdf")
    table = pd.read_parquet(grid_sweep / "metrics.parquet")
    assert ds["settling_time_s"].dims == (KP, COULOMB)
    assert list(ds[KP].values) == [1e5, 2e5, 4e5, 8e5] and list(ds[COULOMB].values) == [0.0, 1e-3, 2e-3]
    row = table.iloc[7]  # kp = 4e5, coulomb = 1e-3
    cell = ds.sel({KP: 4e5, COULOMB: 1e-3})
    for name in ("settling_time_s", "overshoot_pct", "steady_state_error_m", "steps"):
        assert cell[name].item() == row[name]
    assert cell["status"].item() == row["status"]
    assert cell["limit_cycle"].item() == float(row["limit_cycle"])


def test_random_sweep_dataset_has_a_variant_dimension_and_a_distribution_figure(tmp_path: Path) -> None:
    out = run_sweep(write_spec(tmp_path, RANDOM_SPEC), tmp_path / "out", progress=False)
    ds = xr.load_dataset(out / "metrics.nc", engine="h5netcdf")
    table = pd.read_parquet(out / "metrics.parquet")
    assert ds["settling_time_s"].dims == ("variant",) and ds.sizes["variant"] == 23
    assert np.array_equal(ds[KP].values, table[KP].to_numpy())
    assert np.array_equal(ds["settling_time_s"].values, table["settling_time_s"].to_numpy(), equal_nan=True)
    assert (out / "distribution_settling_time_s.png").stat().st_size > 10_000


def test_invalid_combination_gets_a_status_row_and_the_rest_still_runs(tmp_path: Path) -> None:
    text = """
    [sweep]
    [base]
    "solver.output_interval_s" = 1e-4
    "experiment.servo_duration_s" = 0.05
    [parameters]
    "friction.coulomb_torque_nm" = { values = [1e-3, 2e-3] }
    "friction.breakaway_torque_nm" = { values = [1.5e-3, 3e-3] }
    """  # breakaway 1.5e-3 is allowed with Coulomb 1e-3 only
    table = pd.read_parquet(run_sweep(write_spec(tmp_path, text), tmp_path / "out", progress=False) / "metrics.parquet")
    bad = table[(table[COULOMB] == 2e-3) & (table["friction.breakaway_torque_nm"] == 1.5e-3)].iloc[0]
    assert bad["status"].startswith("invalid parameters: friction.breakaway_torque_nm = 0.0015 is not allowed")
    assert np.isnan(bad["settling_time_s"]) and pd.isna(bad["limit_cycle"]) and bad["steps"] == 0
    assert (table["status"] == "success").sum() == 3


def test_different_spec_in_the_same_directory_is_refused(grid_sweep: Path, tmp_path: Path) -> None:
    other = write_spec(tmp_path, GRID_SPEC.replace("num = 3", "num = 4"))
    with pytest.raises(ParameterError, match=r"holds a different sweep .*use another output directory"):
        run_sweep(other, grid_sweep, progress=False)


# ----------------------------------------------------------------------- resuming


RESUME_SPEC = GRID_SPEC.replace("chunk_size = 5", "chunk_size = 2").replace(
    "{ start = 0.0, stop = 2e-3, num = 3 }", "{ start = 0.0, stop = 2e-3, num = 6 }"
)  # 24 variants, 12 chunks

SLOW_RUN = """
import sys, time
import edmsim.studies.sweep.run as sweep
run_chunk = sweep.run_chunk
def slow_chunk(spec, index):
    time.sleep(0.3)
    return run_chunk(spec, index)
sweep.run_chunk = slow_chunk
sweep.run_sweep(sys.argv[1], sys.argv[2], progress=False)
"""


def chunk_stamps(out: Path) -> dict[str, tuple[int, int]]:
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in (out / "chunks").glob("chunk_*.parquet")}


def test_killed_sweep_resumes_without_recomputing_and_equals_an_uninterrupted_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = write_spec(tmp_path, RESUME_SPEC)
    out = tmp_path / "resumed"
    child = subprocess.Popen([sys.executable, "-c", SLOW_RUN, str(spec), str(out)])
    try:
        deadline = time.monotonic() + 60
        while len(chunk_stamps(out) if (out / "chunks").exists() else {}) < 3:
            assert child.poll() is None and time.monotonic() < deadline, "the sweep ended before it could be killed"
            time.sleep(0.01)
        child.send_signal(signal.SIGKILL)
    finally:
        child.wait()
    assert child.returncode == -signal.SIGKILL
    before = chunk_stamps(out)
    assert 3 <= len(before) < 12

    computed: list[int] = []
    run_chunk = edmsim.studies.sweep.run.run_chunk
    monkeypatch.setattr(edmsim.studies.sweep.run, "run_chunk", lambda s, k: computed.append(k) or run_chunk(s, k))
    run_sweep(spec, out, progress=False)
    finished_before = {int(name[6:12]) for name in before}
    assert sorted(computed) == sorted(set(range(12)) - finished_before)
    after = chunk_stamps(out)
    assert all(after[name] == stamp for name, stamp in before.items())

    monkeypatch.setattr(edmsim.studies.sweep.run, "run_chunk", run_chunk)
    fresh = run_sweep(spec, tmp_path / "fresh", progress=False)
    assert (out / "metrics.parquet").read_bytes() == (fresh / "metrics.parquet").read_bytes()
    assert xr.load_dataset(out / "metrics.nc", engine="h5netcdf").identical(
        xr.load_dataset(fresh / "metrics.nc", engine="h5netcdf")
    )


def test_rerun_of_a_finished_sweep_recomputes_nothing(grid_sweep: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    before = chunk_stamps(grid_sweep)
    table = (grid_sweep / "metrics.parquet").read_bytes()
    monkeypatch.setattr(edmsim.studies.sweep.run, "run_chunk", lambda s, k: pytest.fail(f"chunk {k} was recomputed"))
    run_sweep(grid_sweep / "spec.toml", grid_sweep, progress=False)
    assert chunk_stamps(grid_sweep) == before
    assert (grid_sweep / "metrics.parquet").read_bytes() == table


def test_chunk_file_is_written_atomically_by_name(tmp_path: Path) -> None:
    spec = spec_of(GRID_SPEC)
    path = chunk_path(tmp_path, 2)
    edmsim.studies.sweep.run._write_chunk(path, edmsim.studies.sweep.run.run_chunk(spec, 2))
    assert path.name == "chunk_000002.parquet" and list(pd.read_parquet(path)["variant"]) == [10, 11]
    assert [p.name for p in path.parent.iterdir()] == [path.name]


# ----------------------------------------------------------------------- figures


@pytest.mark.parametrize(("low_s", "high_s", "unit"), [(2e-6, 9e-6, "µs"), (0.02, 0.19, "ms"), (0.5, 2.5, "s")])
def test_distribution_shows_the_metric_in_the_unit_its_values_read_best(low_s: float, high_s: float, unit: str) -> None:
    values = pd.DataFrame({"settling_time_s": np.linspace(low_s, high_s, 20)})
    ax = plot_sweep_distribution(values, "settling_time_s")
    assert ax.get_xlabel() == f"settling time ({unit})"


def synthetic_grid() -> xr.Dataset:
    """Settling time over a 4 x 3 grid with a limit cycle in the two lowest-Kp columns."""
    kp, coulomb = np.array([1e5, 2e5, 4e5, 8e5]), np.array([0.0, 1e-3, 2e-3])
    settling = np.outer(1.0 / kp, np.ones(3)) * 1e4
    settling[3, 2] = np.nan
    limit = np.zeros((4, 3), dtype=float)
    limit[:2, :] = 1.0
    return xr.Dataset(
        {"settling_time_s": ((KP, COULOMB), settling), "limit_cycle": ((KP, COULOMB), limit)},
        coords={KP: kp, COULOMB: coulomb},
    )


def test_heatmap_hatches_and_labels_the_limit_cycle_region_and_shows_units(tmp_path: Path) -> None:
    from matplotlib.contour import ContourSet

    from edmsim.reporting.plotting import save_figure

    ax = plot_sweep_heatmap(synthetic_grid(), "settling_time_s", x=KP, y=COULOMB)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["limit cycle", "no value (run failed)"]
    assert ax.get_xlabel() == "controller: kp (V/m)" and ax.get_ylabel() == "friction: coulomb torque (mN·m)"
    assert ax.figure.axes[1].get_ylabel() == "settling time (ms)"
    hatched = [c for c in ax.collections if isinstance(c, ContourSet) and c.hatches and c.hatches[0]]
    assert len(hatched) == 1
    # the hatched region spans the two lowest Kp cells: edges at 0.75e5 .. 3e5 on a geometric grid
    xs = np.concatenate([p.vertices[:, 0] for p in hatched[0].get_paths()])
    assert xs.min() == pytest.approx(1e5 / np.sqrt(2), rel=1e-2) and xs.max() == pytest.approx(
        np.sqrt(2) * 2e5, rel=1e-2
    )
    assert ax.get_xscale() == "log" and ax.get_yscale() == "linear"
    assert save_figure(ax, tmp_path / "h.png").stat().st_size > 10_000


def test_heatmap_refuses_a_parameter_that_is_not_on_the_grid() -> None:
    with pytest.raises(ValueError, match=r"'motor\.x' is not a swept grid parameter"):
        plot_sweep_heatmap(synthetic_grid(), "settling_time_s", x=KP, y="motor.x")


def test_distribution_marks_mean_and_percentiles_and_its_cdf_reaches_one() -> None:
    values = np.r_[np.linspace(0.01, 0.02, 99), np.nan]
    ax = plot_sweep_distribution(pd.DataFrame({"settling_time_s": values}), "settling_time_s")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[1:5] == ["mean = 15 ms", "P5 = 10.5 ms", "P50 (median) = 15 ms", "P95 = 19.5 ms"]
    cdf = ax.figure.axes[1].get_lines()[0]
    assert cdf.get_ydata()[-1] == 1.0 and len(cdf.get_ydata()) == 99
    assert "1 without a value" in ax.texts[0].get_text()


def test_example_spec_runs_and_draws_its_heatmap(tmp_path: Path) -> None:
    out = run_sweep(EXAMPLE, tmp_path / "example", progress=False)
    ds = xr.load_dataset(out / "metrics.nc", engine="h5netcdf")
    assert ds["settling_time_s"].shape == (8, 8)
    assert (ds["status"] == "success").all()
    assert (out / "heatmap_settling_time_s.png").stat().st_size > 10_000


def test_no_progress_bar_when_progress_is_off(tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    run_sweep(write_spec(tmp_path, GRID_SPEC), tmp_path / "quiet", progress=False)
    assert capfd.readouterr().err == ""
    run_sweep(write_spec(tmp_path, GRID_SPEC), tmp_path / "loud", progress=True)
    assert "12/12" in capfd.readouterr().err
