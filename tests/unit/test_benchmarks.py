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


def test_imap_archive_benchmark_compares_the_same_work(tmp_path):
    """bench_imap --archive: imap-processing looping over a folder and fluxcal's ``apply FOLDER`` write one L1B
    per L1A with the same vectors and epochs."""
    import shutil

    import pytest

    pytest.importorskip("imap_processing")
    from fluxcal.cli.main import main

    bench = _load("bench_imap")
    folder, fx, im = tmp_path / "l1a", tmp_path / "fx", tmp_path / "im"
    folder.mkdir()
    fx.mkdir()
    l1a = bench.write_imap_l1a(folder / "imap_mag_l1a_norm-mago_20240615_v001.cdf", 2000)
    shutil.copyfile(l1a, folder / "imap_mag_l1a_norm-mago_20240616_v001.cdf")
    cal = bench.calibration_path()
    bench.imap_l1b_many(folder, cal, im)
    assert main(["apply", str(folder), "--calibration", str(cal), "--out", str(fx), "--no-progress"]) == 0
    for f in sorted(folder.iterdir()):
        a, b = cdflib.CDF(str(im / f"{f.stem}_l1b.cdf")), cdflib.CDF(str(fx / f"{f.stem}_l1.cdf"))
        np.testing.assert_array_equal(a.varget("epoch"), b.varget("epoch"))
        va, vb = np.asarray(a.varget("vectors")), np.asarray(b.varget("vectors"))
        assert va.shape == vb.shape == (2000, 4) and np.abs(va - vb).max() <= 1.5e-11 * np.abs(va).max()
    assert len(list(im.iterdir())) == len(list(fx.iterdir())) == 2


def test_observatory_inputs_hold_the_same_series(tmp_path):
    """The README table's observatory inputs: the IAGA-2002 and the ImagCDF file hold the same HEZF series
    (to the IAGA-2002 cent), one sample a second, with the generator's gaps (NaN) where it puts them."""
    from fluxcal.io.geomag import read_geomag

    table = _load("readme_table")
    n = 70_000  # two blocks of the generator
    a = read_geomag(table.write_iaga(tmp_path / "v.sec", n))
    b = read_geomag(table.write_imagcdf_input(tmp_path / "v.cdf", n))
    assert (a.format, b.format) == ("IAGA-2002", "ImagCDF") and a.layout == b.layout == ("H", "E", "Z", "F")
    np.testing.assert_array_equal(a.time, b.time)
    assert np.all(np.diff(a.time.astype(np.int64)) == 1_000_000_000) and a.time.shape == (n,)
    for k in "HEZF":
        np.testing.assert_array_equal(np.isnan(a.elements[k]), np.isnan(b.elements[k]))
        assert np.nanmax(np.abs(a.elements[k] - b.elements[k])) <= 0.005 + 1e-9
    assert a.missing() == {"H": 5, "E": 5, "Z": 7, "F": 8}
    assert np.isnan(a.elements["H"][n // 4:n // 4 + 5]).all() and np.isnan(a.elements["Z"][3 * n // 4 + 1])
    assert 20_700 < np.nanmin(a.elements["H"]) and np.nanmax(a.elements["F"]) < 52_100


def test_observatory_floor_writes_what_apply_writes(tmp_path):
    """The IAGA-2002 and ImagCDF floors write apply's records: the same record count and bytes per record
    (within 2 %: apply's header and attributes are its own), the ImagCDF with apply's variables and types;
    the floor's values are the multiply-add of the input, missing kept missing."""
    from fluxcal.cli.main import main

    floor, table = _load("io_floor"), _load("readme_table")
    n = 20_000
    cal = str(table.OBS_CALIBRATION)
    for kind, suffix in (("iaga", "sec"), ("imagcdf", "cdf")):
        vario = table.observatory_input(tmp_path, kind, n)
        out, fl = tmp_path / f"apply.{suffix}", tmp_path / f"floor.{suffix}"
        assert main(["apply", str(vario), "--calibration", cal, "--out", str(out), "--no-progress"]) == 0
        assert floor.main(["--durable", str(vario), str(fl)]) == 0
        if kind == "iaga":
            counts = [sum(1 for ln in p.read_bytes().splitlines() if ln[:2] == b"20") for p in (out, fl)]
            got = floor.read_iaga(fl)
            src = floor.read_iaga(vario)
            np.testing.assert_allclose(got["values"][:, 0], src["values"][:, 0], atol=0.005 + 1e-9)
            np.testing.assert_array_equal(np.isnan(got["values"]), np.isnan(src["values"]))
        else:
            a, f = cdflib.CDF(str(out)), cdflib.CDF(str(fl))
            counts = [x.varinq("GeomagneticVectorTimes").Last_Rec + 1 for x in (a, f)]
            kinds = [{v: x.varinq(v).Data_Type_Description for v in x.cdf_info().zVariables} for x in (a, f)]
            assert kinds[0] == kinds[1] and list(kinds[0]) == list(kinds[1])
            np.testing.assert_array_equal(f.varget("GeomagneticScalarTimes"), a.varget("GeomagneticScalarTimes"))
            np.testing.assert_array_equal(f.varget("GeomagneticFieldZ") == 99999.0,
                                          a.varget("GeomagneticFieldZ") == 99999.0)
        assert counts == [n, n], kind
        per_record = [p.stat().st_size / n for p in (out, fl)]
        assert abs(per_record[1] / per_record[0] - 1) < 0.02, (kind, per_record)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["apply.cdf", "apply.sec", "floor.cdf", "floor.sec",
                                                          f"vario_{n}.cdf", f"vario_{n}.sec"]


def test_observatory_floor_formats_like_python_and_imports_nothing_of_fluxcal(tmp_path):
    """The floor's ``%10.2f`` is Python's (bar exact half cents) and reads back what it wrote; its
    observatory paths import nothing of fluxcal."""
    floor, table = _load("io_floor"), _load("readme_table")
    rng = np.random.default_rng(3)
    v = np.concatenate([rng.normal(0.0, 3e4, 20_000), rng.normal(0.0, 1.0, 2000),
                        [np.nan, 0.0, -0.0, -0.004, 99999.0, -99999.99, 9_999_999.99]])
    got = np.array([bytes(r) for r in floor.format_fixed(v)])
    want = np.array([f"{99999.0 if np.isnan(x) else x:10.2f}".encode() for x in v])
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(floor.parse_fixed(floor.format_fixed(v)), np.round(np.nan_to_num(v, nan=99999.0), 2))
    code = ("import runpy, sys\n"
            f"floor = runpy.run_path({str(BENCH / 'io_floor.py')!r})\n"
            "assert floor['main'](sys.argv[1:]) == 0\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('fluxcal', 'numba', 'scipy')))")
    for kind, suffix in (("iaga", "sec"), ("imagcdf", "cdf")):
        vario = table.observatory_input(tmp_path, kind, 3000)
        res = subprocess.run([sys.executable, "-c", code, str(vario), str(tmp_path / f"f.{suffix}")],
                             capture_output=True, text=True, check=True, cwd=tmp_path)
        assert res.stdout.strip() == "[]", res.stdout
