"""The benchmarks keep working and stay fair (no timings asserted: those are the benchmarks' own output).

* the I/O floor writes exactly the L1 variables fluxcal's CDF writer writes, and imports nothing of
  fluxcal (the pipeline's import, numba included, is fluxcal's cost, not the floor's);
* the L0 builders of ``bench_io`` and ``pipeline_memory`` still match the simulator's API (a renamed
  keyword broke them once, silently: ``benchmarks/run.py`` reports a failed area and goes on).
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import cdflib
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "benchmarks"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, BENCH / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


def test_floor_writes_the_writers_variables():
    """The floor's copies of the writer's variables (their float32 sigmas), default gzip level, the
    spacecraft-frame block an IMAP L1B leaves out and the blocks written once (IMAP's epoch)."""
    from fluxcal.pipeline import writers
    from fluxcal.pipeline.writers import CDFWriter

    floor = _load("io_floor")
    assert floor.L1_VARIABLES == CDFWriter._VARS
    assert floor.DEFAULT_COMPRESSION == writers.DEFAULT_COMPRESSION
    assert floor.SC_KEYS == writers.SC_KEYS and floor.SHARED == CDFWriter._SHARED


def test_floor_writes_what_apply_writes_by_default(tmp_path):
    """The floor's L1 CDF has apply's record variables with their CDF types and gzip level (an IMAP L1A:
    apply's L1B without the spacecraft frame, epoch written once); ``--compress 0`` writes none."""
    from fluxcal.cli.main import main

    floor, table = _load("io_floor"), _load("readme_table")

    def record_vars(path):
        x = cdflib.CDF(str(path))
        return {v: (x.varinq(v).Data_Type_Description, x.varinq(v).Compress) for v in x.cdf_info().zVariables
                if x.varinq(v).Rec_Vary}

    l1a, cal = table.write_imap(tmp_path, 3000)
    assert main(["apply", str(l1a), "--calibration", str(cal), "--out", str(tmp_path / "a.cdf"),
                 "--no-progress"]) == 0
    assert floor.main([str(l1a), str(tmp_path / "f.cdf")]) == 0
    got, want = record_vars(tmp_path / "f.cdf"), record_vars(tmp_path / "a.cdf")
    assert want.pop("epoch") == want["Epoch"]  # fluxcal's epoch: Epoch's blocks, not written again
    assert got == want
    assert floor.main(["--compress", "0", str(l1a), str(tmp_path / "f0.cdf")]) == 0
    assert {c for _t, c in record_vars(tmp_path / "f0.cdf").values()} == {0}


def test_floor_imports_nothing_of_fluxcal(tmp_path):
    bench_io = _load("bench_io")
    for fmt in ("cdf", "csv"):
        l0 = bench_io._l0(tmp_path, 3000, fmt)
        out = tmp_path / f"floor_{fmt}.cdf"
        code = ("import runpy, sys\n"
                f"floor = runpy.run_path({str(BENCH / 'io_floor.py')!r})\n"
                "assert floor['main'](sys.argv[1:]) == 0\n"
                "print(sorted(m for m in sys.modules if m.split('.')[0] in ('fluxcal', 'numba', 'scipy')))")
        res = subprocess.run([sys.executable, "-c", code, str(l0), str(out)], capture_output=True, text=True,
                             check=True, cwd=tmp_path)
        assert res.stdout.strip() == "[]", res.stdout
        cdf = cdflib.CDF(str(out))
        assert cdf.varget("B_sensor").shape == (3000, 3)
        assert np.asarray(cdf.varget("Epoch")).shape == (3000,)


def test_l0_builders_match_the_simulator(tmp_path):
    from fluxcal.pipeline import iter_l0

    bench_io = _load("bench_io")
    for fmt in ("cdf", "csv"):
        path = bench_io._l0(tmp_path, 2500, fmt)
        assert sum(len(ch) for ch in iter_l0(path)) == 2500
    n = _load("pipeline_memory").build_l0(tmp_path / "mem.cdf", 29 * 2000)
    assert sum(len(ch) for ch in iter_l0(tmp_path / "mem.cdf")) == n == 2000


def test_floor_writes_imap_and_netcdf_variables_of_the_writers(tmp_path):
    """The IMAP L1B extras and the NetCDF writer's record variables, as fluxcal's writers write them."""
    import h5netcdf

    from fluxcal.pipeline.writers import CDFWriter, open_writer

    floor = _load("io_floor")
    assert floor.IMAP_VARIABLES == CDFWriter._IMAP_VARS
    n = 10
    chunk = {"time_ns": np.arange(n, dtype=np.int64) + 1_500_000_000_000_000_000, "quality": np.zeros(n, np.uint16),
             "range": np.zeros(n), **{k: np.zeros((n, 3)) for k in ("b_sensor", "b_sc", "sigma_sensor", "sigma_sc")}}
    with open_writer(tmp_path / "w.nc") as w:
        w.write(chunk)
    with h5netcdf.File(tmp_path / "w.nc", "r") as f:
        record = {k: (v.dtype.str.replace("|", "<"), v.shape[1] if v.ndim > 1 else 1)
                  for k, v in f.variables.items() if v.dimensions[:1] == ("time",)}
    assert record == {name: (dt, nval) for name, dt, nval in floor.NC_VARIABLES}


def test_durable_floor_publishes_like_apply(tmp_path):
    """``--durable`` leaves the output in place and no temporary file; the NetCDF and IMAP floors write
    every variable at the input's length."""
    import h5netcdf

    floor, table = _load("io_floor"), _load("readme_table")
    l0 = table.write_l0(tmp_path / "l0.cdf", 70_000)  # two blocks of the builder
    for out in (tmp_path / "f.cdf", tmp_path / "f.nc"):
        assert floor.main(["--durable", str(l0), str(out)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.cdf", "f.nc", "l0.cdf"]
    with h5netcdf.File(tmp_path / "f.nc", "r") as f:
        assert {k: f.variables[k].shape[0] for k, *_ in floor.NC_VARIABLES} == dict.fromkeys(
            (k for k, *_ in floor.NC_VARIABLES), 70_000)
    l1a, _cal = table.write_imap(tmp_path, 5000)
    assert floor.main(["--durable", str(l1a), str(tmp_path / "b.cdf")]) == 0
    cdf = cdflib.CDF(str(tmp_path / "b.cdf"))
    assert cdf.varget("vectors").shape == (5000, 4) and cdf.varget("compression_flags").shape == (5000, 2)


def test_table_inputs_are_read_by_the_pipeline(tmp_path):
    """The README table's inputs: every record of the CSV/CDF builder, and an IMAP L1A the pipeline reads."""
    from fluxcal.pipeline import iter_l0
    from fluxcal.pipeline.imap_l1a import iter_imap_l1a

    table = _load("readme_table")
    for fmt in ("csv", "cdf"):
        path = table.write_l0(tmp_path / f"l0.{fmt}", 66_000)
        t = np.concatenate([ch.time_ns for ch in iter_l0(path)])
        assert t.size == 66_000 and np.all(np.diff(t) == 31_250_000)
    l1a, _ = table.write_imap(tmp_path, 30_000)  # blocks of 4096: block 3 compressed
    chunks = list(iter_imap_l1a(l1a))
    assert sum(len(ch) for ch in chunks) == 30_000
    assert np.any(np.concatenate([ch.rescale for ch in chunks]) == 2.0 ** (16 - 18))


def test_scaling_benchmark_runs_on_a_short_record(tmp_path):
    """bench_scaling's rows still match the spin and scalar APIs (a renamed keyword would only show as a
    failed area in benchmarks/run.py); no timing is asserted, only the rows' shape and sample counts."""
    scaling = _load("bench_scaling")
    spin = scaling.spin_row(0.1, tmp_path, repeat=1)
    scalar = scaling.scalar_row(0.1, repeat=1)
    assert "samples" in spin["name"] and spin["seconds"] > 0 and spin["baseline_seconds"] > 0
    assert "(360 samples)" in scalar["name"] and scalar["ratio"] > 0
    assert list(tmp_path.iterdir()) == []


def test_imap_benchmark_compares_the_same_work(tmp_path):
    """bench_imap's two sides on one small L1A written by imap-processing: its mag_l1b and fluxcal's
    apply (the default L1B CDF) give the same vectors and epochs, so the timed commands do the same work;
    fluxcal's default file is compressed and has no spacecraft-frame block (IMAP has none)."""
    import pytest

    pytest.importorskip("imap_processing")
    from fluxcal.cli.main import main

    bench = _load("bench_imap")
    l1a = bench.write_imap_l1a(tmp_path / "l1a.cdf", 3000)
    cal = bench.calibration_path()
    bench.imap_l1b(l1a, cal, tmp_path / "imap.cdf")
    assert main(["apply", str(l1a), "--calibration", str(cal), "--out", str(tmp_path / "fx.cdf"), "--no-progress"]) == 0
    a, b = cdflib.CDF(str(tmp_path / "imap.cdf")), cdflib.CDF(str(tmp_path / "fx.cdf"))
    np.testing.assert_array_equal(a.varget("epoch"), b.varget("epoch"))
    va, vb = np.asarray(a.varget("vectors")), np.asarray(b.varget("vectors"))
    assert va.shape == vb.shape == (3000, 4) and np.abs(va - vb).max() <= 1.5e-11 * np.abs(va).max()
    names = b.cdf_info().zVariables
    assert "B_sc" not in names and "B_sensor" not in names and b.varinq("vectors").Compress >= 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fx.cdf", "imap.cdf", "l1a.cdf"]
