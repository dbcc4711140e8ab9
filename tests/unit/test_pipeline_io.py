"""Pipeline I/O: readers, ISTP CDF / NetCDF / CSV writers, atomicity, kill-and-rerun, dask directory mode."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fluxcal.errors import InputError
from fluxcal.io.tt2000 import datetime64_to_tt2000, tt2000_to_datetime64
from fluxcal.pipeline import apply_directory, apply_file, calibrate_l0, iter_l0
from fluxcal.simulate.telemetry import simulate_telemetry, write_l0_cdf, write_l0_csv
from tests.strategies_pipeline import calibration, good_rows, write_fixtures, write_l0_csv_rows

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def sim():
    return simulate_telemetry(1500, seed=11)


@pytest.fixture(scope="module")
def cal():
    return calibration()


def test_cdf_output_is_istp_and_loads_with_cdf_to_xarray(sim, cal, tmp_path):
    from cdflib.xarray import cdf_to_xarray

    l0 = write_l0_cdf(tmp_path / "l0.cdf", sim)
    apply_file(l0, tmp_path / "l1.cdf", [cal])
    ds = cdf_to_xarray(str(tmp_path / "l1.cdf"), to_datetime=True)
    assert ds.sizes["Epoch"] == 1500
    for v in ("B_sensor", "B_sc", "B_sensor_sigma", "B_sc_sigma"):
        a = ds[v].attrs
        assert a["UNITS"] == "nT" and ds[v].dims == ("Epoch", "component")
        for key in ("FIELDNAM", "CATDESC", "VAR_TYPE", "DEPEND_0", "LABL_PTR_1", "FILLVAL", "VALIDMIN", "VALIDMAX",
                    "FORMAT", "COORDINATE_SYSTEM", "DISPLAY_TYPE"):
            assert key in a, (v, key)
    labels = [s.strip() for s in ds["B_sc_labl"].values]
    assert labels == ["Bx_sc", "By_sc", "Bz_sc"]
    assert "B_sc_labl" in ds.coords
    assert ds["B_sc"].attrs["COORDINATE_SYSTEM"] == "SC"
    for g in ("Project", "Source_name", "Discipline", "Data_type", "Descriptor", "Data_version", "Logical_file_id",
              "PI_name", "PI_affiliation", "TEXT", "Instrument_type", "Mission_group", "Logical_source",
              "Logical_source_description"):
        assert g in ds.attrs, g
    ref = calibrate_l0(l0, [cal])
    b = ds["B_sc"].values
    ok = ref["quality"] == 0
    np.testing.assert_array_equal(b[ok], ref["b_sc"][ok])
    np.testing.assert_array_equal(ds["quality"].values, ref["quality"])
    np.testing.assert_array_equal(ds["Epoch"].values.astype("datetime64[ns]").astype(np.int64), sim.time_ns)


def test_netcdf_and_csv_outputs(sim, cal, tmp_path):
    import xarray as xr

    l0 = write_l0_csv(tmp_path / "l0.csv", sim)
    apply_file(l0, tmp_path / "l1.nc", [cal])
    apply_file(l0, tmp_path / "l1.csv", [cal])
    ref = calibrate_l0(l0, [cal])
    with xr.open_dataset(tmp_path / "l1.nc", engine="h5netcdf") as ds:
        assert ds["b_sc"].attrs["units"] == "nT"
        np.testing.assert_array_equal(ds["b_sc"].values, ref["b_sc"])
        np.testing.assert_array_equal(ds["time"].values.astype("datetime64[ns]").astype(np.int64), sim.time_ns)
    with open(tmp_path / "l1.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 1500
    assert list(rows[0])[:8] == ["time", "bx_sensor", "by_sensor", "bz_sensor", "bx_sc", "by_sc", "bz_sc", "quality"]
    bx = np.array([float(r["bx_sc"]) for r in rows])
    np.testing.assert_allclose(bx, ref["b_sc"][:, 0], atol=1e-6, equal_nan=True)
    assert [int(r["quality"]) for r in rows] == ref["quality"].tolist()


def test_tt2000_round_trip_across_leap_second():
    t = np.array(["2008-12-31T23:59:59.9", "2009-01-01T00:00:00.1", "2016-12-31T23:59:59", "2017-01-01T00:00:01"],
                 dtype="datetime64[ns]")
    tt = datetime64_to_tt2000(t)
    assert tt[1] - tt[0] == 1_200_000_000  # the leap second 2008-12-31T23:59:60 lies between
    np.testing.assert_array_equal(tt2000_to_datetime64(tt), t)


@pytest.mark.parametrize("fmt", ["csv", "cdf"])
def test_unsorted_and_duplicate_times_refused(tmp_path, fmt, cal):
    rows = good_rows(20)
    rows[10], rows[11] = rows[11], rows[10]
    dup = good_rows(20)
    dup[5] = dup[4]
    for name, rr in (("uns", rows), ("dup", dup)):
        f = write_l0_csv_rows(tmp_path / f"{name}.csv", rr)
        if fmt == "cdf":
            d = calibrate_l0_raw(f)
            f = write_l0_cdf(tmp_path / f"{name}.cdf", time_ns=d[0], range_index=d[1], digits=d[2])
        with pytest.raises(InputError, match="strictly increasing"):
            apply_file(f, tmp_path / f"{name}_out.cdf", [cal])
        assert not (tmp_path / f"{name}_out.cdf").exists()
        assert not list(tmp_path.glob(".*part*"))


def calibrate_l0_raw(csv_path):
    import pandas as pd

    df = pd.read_csv(csv_path)
    t = pd.to_datetime(df["time"].str.rstrip("Z"), format="ISO8601").to_numpy()
    t = t.astype("datetime64[ns]").astype(np.int64)
    return t, df["range"].to_numpy(), df[["mx", "my", "mz"]].to_numpy()


def test_bad_samples_in_sound_csv_are_kept_in_order(tmp_path, cal):
    rows = good_rows(8)
    rows[1] = (rows[1][0], 0, 70000, 1, 1)       # beyond 16 bits
    rows[2] = (rows[2][0], 7, 1, 1, 1)           # range outside 0-3
    rows[3] = (rows[3][0], 0, "", 1, 1)          # fill
    rows[4] = (rows[4][0], 0, "abc", 1, 1)       # not a number
    rows[5] = (rows[5][0], 0, 32767, 1, 1)       # saturated
    f = write_l0_csv_rows(tmp_path / "l0.csv", rows)
    out = calibrate_l0(f, [cal])
    from fluxcal.pipeline import quality as Q

    q = out["quality"]
    assert len(q) == 8
    assert q[1] & Q.INVALID_DIGITS and q[2] & Q.INVALID_RANGE and q[3] & Q.FILL and q[4] & Q.INVALID_DIGITS | Q.FILL
    assert q[5] & Q.SATURATED and np.isfinite(out["b_sc"][5]).all()
    assert np.isnan(out["b_sc"][1:5]).all()
    assert (q[[0, 6, 7]] & ~np.uint16(Q.RANGE_SWITCH | Q.TEMPERATURE_BAD) == 0).all()


def test_truncated_cdf_refused_without_output(tmp_path, sim, cal):
    l0 = write_l0_cdf(tmp_path / "l0.cdf", sim)
    data = l0.read_bytes()
    for cut in (200, len(data) // 2, len(data) - 100):
        f = tmp_path / f"cut{cut}.cdf"
        f.write_bytes(data[:cut])
        with pytest.raises(InputError, match=r"truncated|corrupt"):
            apply_file(f, tmp_path / "out.cdf", [cal])
        assert not (tmp_path / "out.cdf").exists()


@settings(max_examples=25)
@given(st.binary(min_size=0, max_size=600))
def test_fuzz_readers_only_clean_errors(tmp_path_factory, blob):
    d = tmp_path_factory.mktemp("fuzz")
    for name in ("x.cdf", "x.csv"):
        f = d / name
        f.write_bytes(blob)
        try:
            for _ in iter_l0(f, 64):
                pass
        except InputError:
            pass


@pytest.mark.slow
def test_kill_mid_run_then_rerun_completes(tmp_path):
    """A run killed half-way leaves no output; a rerun writes the complete result."""
    sim = simulate_telemetry(60000, seed=3)
    l0 = write_l0_csv(tmp_path / "l0.csv", sim)
    files = write_fixtures(tmp_path)
    out = tmp_path / "l1.csv"
    argv = [sys.executable, "-m", "fluxcal", "apply", str(l0), "--ground", str(files["ground"]), "--offsets",
            str(files["offsets"]), "--out", str(out), "--chunk-size", "500"]
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    p = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline:
        parts = list(tmp_path.glob(".l1.csv.*.part"))
        if parts and parts[0].stat().st_size > 200_000:
            break
        if p.poll() is not None:
            break
        time.sleep(0.02)
    assert p.poll() is None, "the run finished before it could be killed; make the input larger"
    p.send_signal(signal.SIGKILL)
    p.wait()
    assert not out.exists()
    assert list(tmp_path.glob(".l1.csv.*.part"))  # the killed run's temporary file
    r = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    with open(out) as fh:
        assert sum(1 for _ in fh) == 60001
    assert not list(tmp_path.glob(".l1.csv.*.part"))  # stale temporary file removed


@pytest.mark.slow
def test_directory_mode_with_dask(tmp_path, cal):
    src = tmp_path / "l0"
    src.mkdir()
    dst = tmp_path / "l1"
    dst.mkdir()
    sims = [simulate_telemetry(700, seed=s, start=f"2008-01-0{s + 1}T00:00:00") for s in range(3)]
    for i, s in enumerate(sims):
        (write_l0_cdf if i % 2 else write_l0_csv)(src / f"day{i}.{'cdf' if i % 2 else 'csv'}", s)
    res = apply_directory(src, dst, [cal], out_format="nc", n_workers=2, progress=False)
    assert [r["records"] for r in res] == [700, 700, 700]
    import xarray as xr

    for i in range(len(sims)):
        with xr.open_dataset(dst / f"day{i}_l1.nc", engine="h5netcdf") as ds:
            ref = calibrate_l0(src / f"day{i}.{'cdf' if i % 2 else 'csv'}", [cal])
            np.testing.assert_array_equal(ds["b_sc"].values, ref["b_sc"])


def test_disk_full_is_a_clean_error(tmp_path, sim, cal, monkeypatch):
    """A write failure (e.g. ENOSPC) becomes the contract's InputError and leaves nothing behind."""
    import errno

    from fluxcal.pipeline import writers

    l0 = write_l0_cdf(tmp_path / "l0.cdf", sim)

    def full(self, chunk):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(writers.CSVWriter, "write", full)
    with pytest.raises(InputError, match="No space left"):
        apply_file(l0, tmp_path / "l1.csv", [cal])
    assert not (tmp_path / "l1.csv").exists()
    assert not list(tmp_path.glob(".l1.csv*"))


@settings(max_examples=30)
@given(st.lists(st.tuples(st.integers(1, 10 ** 9), st.integers(-3, 6),
                          st.lists(st.integers(-40000, 40000), min_size=3, max_size=3),
                          st.floats(-60, 60, allow_nan=False)), min_size=1, max_size=40))
def test_csv_reader_property_every_row_in_order(tmp_path_factory, rows):
    """Property: the L0 CSV reader returns every row, in order, with the values written (any chunking)."""
    d = tmp_path_factory.mktemp("prop")
    t0 = np.datetime64("2008-01-01T00:00:00", "ns")
    t = t0 + np.cumsum([r[0] for r in rows]).astype("timedelta64[ns]")
    lines = [f"{np.datetime_as_string(ti, unit='ns')}Z,{r[1]},{r[2][0]},{r[2][1]},{r[2][2]},{r[3]!r}"
             for ti, r in zip(t, rows)]
    f = d / "l0.csv"
    f.write_text("time,range,mx,my,mz,temperature_C\n" + "\n".join(lines) + "\n")
    for cs in (1, 7, 1000):
        chunks = list(iter_l0(f, cs))
        np.testing.assert_array_equal(np.concatenate([c.time_ns for c in chunks]), t.astype(np.int64))
        np.testing.assert_array_equal(np.concatenate([c.range for c in chunks]), [r[1] for r in rows])
        np.testing.assert_array_equal(np.concatenate([c.digits for c in chunks]), [r[2] for r in rows])
        np.testing.assert_array_equal(np.concatenate([c.temperature_C for c in chunks]), [r[3] for r in rows])


def test_directory_mode_falls_back_to_one_process_and_says_so(tmp_path, cal, capsys):
    """Small folders on a small machine: calibrated in this process (same files as dask), one stderr line."""
    from fluxcal.pipeline import run as run_mod

    src, dst = tmp_path / "l0", tmp_path / "l1"
    src.mkdir()
    dst.mkdir()
    for s in range(2):
        write_l0_cdf(src / f"d{s}.cdf", simulate_telemetry(300, seed=s, start=f"2008-01-0{s + 1}T00:00:00"))
    nw, why = run_mod._local_plan(run_mod.l0_files(src), None)
    assert nw == 0 and why
    res = apply_directory(src, dst, [cal], out_format="cdf", progress=False)
    assert [r["records"] for r in res] == [300, 300]
    err = capsys.readouterr().err
    assert "calibrated in this process" in err and "--workers" in err
    ref = calibrate_l0(src / "d1.cdf", [cal])
    import cdflib

    np.testing.assert_array_equal(cdflib.CDF(str(dst / "d1_l1.cdf")).varget("quality"), ref["quality"])
    assert run_mod._local_plan(run_mod.l0_files(src), 1)[0] == 0
    assert run_mod._local_plan(run_mod.l0_files(src), 2)[0] == 2


@pytest.mark.slow
def test_directory_mode_cli_leaves_no_process_behind(tmp_path):
    """A local cluster started by the CLI is shut down: no worker of it outlives the command."""
    psutil = pytest.importorskip("psutil")
    src, dst = tmp_path / "l0", tmp_path / "l1"
    src.mkdir()
    dst.mkdir()
    for s in range(2):
        write_l0_csv(src / f"d{s}.csv", simulate_telemetry(200, seed=s, start=f"2008-01-0{s + 1}T00:00:00"))
    files = write_fixtures(tmp_path)
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    p = subprocess.Popen([sys.executable, "-m", "fluxcal", "apply", str(src), "--ground", str(files["ground"]),
                          "--offsets", str(files["offsets"]), "--out", str(dst), "--workers", "2", "--no-progress"],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    kids: set[int] = set()
    while p.poll() is None:
        try:
            kids |= {c.pid for c in psutil.Process(p.pid).children(recursive=True)}
        except psutil.Error:
            pass
        time.sleep(0.05)
    _, err = p.communicate()
    assert p.returncode == 0, err
    assert sorted(f.name for f in dst.iterdir()) == ["d0_l1.cdf", "d1_l1.cdf"]
    deadline = time.time() + 10
    while time.time() < deadline and any(psutil.pid_exists(k) and psutil.Process(k).status() != "zombie"
                                         for k in kids):
        time.sleep(0.1)
    alive = [k for k in kids if psutil.pid_exists(k) and psutil.Process(k).status() != "zombie"]
    assert kids and not alive, alive


@pytest.mark.parametrize(("n", "block", "noise"), [(5000, 777, 0.0), (4096, 1000, 0.5), (64, 7, 0.1)])
def test_streamed_simulation_is_the_in_memory_one(tmp_path, n, block, noise):
    """simulate telemetry block by block: the same samples, and byte-identical CSV (and equal CDF) files."""
    import cdflib

    from fluxcal.simulate.telemetry import iter_telemetry, write_l0_stream

    a = simulate_telemetry(n, seed=n, noise_nT=noise, saturation_spikes=5)
    blocks = list(iter_telemetry(n, seed=n, noise_nT=noise, saturation_spikes=5, block=block))
    for k in ("time_ns", "range", "digits", "temperature_C", "b_sc", "b_mirror", "saturated"):
        np.testing.assert_array_equal(np.concatenate([getattr(b, k) for b in blocks]), getattr(a, k), err_msg=k)
    write_l0_csv(tmp_path / "a.csv", a)
    s = write_l0_stream(tmp_path / "b.csv", iter(blocks), truth=tmp_path / "truth.csv")
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    assert s == {"samples": n, "ranges": sorted(set(a.range.tolist())), "saturated": int(a.saturated.sum())}
    with open(tmp_path / "truth.csv") as fh:
        rows = list(csv.reader(fh))
    assert len(rows) == n + 1 and float(rows[-1][1]) == pytest.approx(a.b_sc[-1, 0], rel=1e-8)
    write_l0_cdf(tmp_path / "a.cdf", a)
    write_l0_stream(tmp_path / "b.cdf", iter(blocks))
    x, y = cdflib.CDF(str(tmp_path / "a.cdf")), cdflib.CDF(str(tmp_path / "b.cdf"))
    for v in x.cdf_info().zVariables:
        np.testing.assert_array_equal(x.varget(v), y.varget(v), err_msg=v)
        assert str(x.varattsget(v)) == str(y.varattsget(v))
    assert not list(tmp_path.glob(".*part*"))
