"""The streaming CDF writer: each chunk written once, the same variables and attributes as one cdflib call
per variable, gzip compression by default (level DEFAULT_COMPRESSION; 0 uncompressed), sigmas stored as
float32, no spacecraft-frame block where there is no spacecraft frame, atomic."""

from __future__ import annotations

from pathlib import Path

import cdflib
import numpy as np
import pytest

from fluxcal.io import cdfwriter
from fluxcal.io.tt2000 import datetime64_to_tt2000
from fluxcal.pipeline import writers
from fluxcal.pipeline.writers import CDFWriter, open_writer

T0 = np.datetime64("2008-01-01T00:00:00", "ns").astype(np.int64)


def _chunk(g: np.random.Generator, lo: int, n: int, smooth: bool = False) -> dict[str, np.ndarray]:
    t = T0 + (lo + np.arange(n)) * 31_250_000
    if smooth:  # compressible: a slow field
        b = np.repeat(np.round(np.sin((lo + np.arange(n))[:, None] / 500.0 + np.arange(3)), 2), 1, axis=0)
        c = {"b_sensor": b, "b_sc": b + 1, "sigma_sensor": np.full((n, 3), 0.1), "sigma_sc": np.full((n, 3), 0.2)}
    else:
        c = {"b_sensor": g.normal(size=(n, 3)), "b_sc": g.normal(size=(n, 3)), "sigma_sensor": g.random((n, 3)),
             "sigma_sc": g.random((n, 3))}
    c.update(time_ns=t, quality=g.integers(0, 300, n).astype(np.uint16), range=g.integers(0, 4, n).astype(float))
    if n > 5:
        c["b_sc"][3] = np.nan
        c["range"][5] = np.nan
    return c


def _expected(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """The record data the L1 CDF must hold, computed from the chunks directly."""
    whole = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    r = whole["range"]
    ok = np.isfinite(r)
    out = {"Epoch": datetime64_to_tt2000(whole["time_ns"].astype("datetime64[ns]")), "quality": whole["quality"],
           "range": np.where(ok, np.where(ok, r, 0), writers.FILL_I1).astype(np.int8)}
    for k, name in (("b_sensor", "B_sensor"), ("b_sc", "B_sc"), ("sigma_sensor", "B_sensor_sigma"),
                    ("sigma_sc", "B_sc_sigma")):
        out[name] = np.where(np.isfinite(whole[k]), whole[k], writers.FILL_F8)
        if k.startswith("sigma"):  # stored as float32 (CDF_FLOAT): the storage precision, 6e-8 relative
            out[name] = out[name].astype(np.float32)
    return out


def _one_call_copy(src: Path, dst: Path) -> None:
    """``src`` rewritten the plain way: every variable with its attributes and all its records in one
    cdflib ``write_var`` call (one data block per variable)."""
    x = cdflib.CDF(str(src))
    cdf = cdflib.cdfwrite.CDF(str(dst), cdf_spec={"Majority": "Row_major", "Compressed": False}, delete=True)
    try:
        cdf.write_globalattrs({k: dict(enumerate(v if isinstance(v, list) else [v]))
                               for k, v in x.globalattsget().items()})
        for v in x.cdf_info().zVariables:
            q = x.varinq(v)
            atts = {k: [a, q.Data_Type_Description] if k in ("FILLVAL", "VALIDMIN", "VALIDMAX") else a
                    for k, a in x.varattsget(v).items()}
            cdf.write_var({"Variable": v, "Var_Type": "zVariable", "Data_Type": q.Data_Type,
                           "Num_Elements": q.Num_Elements, "Rec_Vary": q.Rec_Vary, "Dim_Sizes": q.Dim_Sizes,
                           "Compress": 0}, atts, x.varget(v))
    finally:
        cdf.close()


def _assert_same_content(a: Path, b: Path) -> None:
    x, y = cdflib.CDF(str(a)), cdflib.CDF(str(b))
    assert x.cdf_info().zVariables == y.cdf_info().zVariables
    gx, gy = x.globalattsget(), y.globalattsget()
    for g in (gx, gy):
        g.pop("Generation_date")
    assert gx == gy
    for v in x.cdf_info().zVariables:
        qa, qb = x.varinq(v), y.varinq(v)
        assert (qa.Data_Type_Description, qa.Last_Rec, qa.Dim_Sizes) == (qb.Data_Type_Description, qb.Last_Rec,
                                                                         qb.Dim_Sizes), v
        np.testing.assert_array_equal(np.asarray(x.varget(v)), np.asarray(y.varget(v)), err_msg=v)
        ax, ay = ({k: np.asarray(a).tolist() for k, a in z.varattsget(v).items()} for z in (x, y))
        assert ax == ay, v


@pytest.mark.parametrize("sizes", [[1], [1, 1, 1], [7, 13, 256], [1000, 7, 500]])
def test_streamed_file_equals_one_call_per_variable(tmp_path, sizes) -> None:
    g = np.random.default_rng(len(sizes))
    lo, parts = 0, []
    for n in sizes:
        parts.append(_chunk(g, lo, n))
        lo += n
    with CDFWriter(tmp_path / "s.cdf", {}, compression=0) as w:  # uncompressed: the fast block reader below
        for p in parts:
            w.write(p)
    x = cdflib.CDF(str(tmp_path / "s.cdf"))
    for name, want in _expected(parts).items():
        np.testing.assert_array_equal(np.asarray(x.varget(name)).reshape(want.shape), want, err_msg=name)
        assert x.varinq(name).Last_Rec == lo - 1
    ep = x.varattsget("Epoch")
    vmin, vmax = (int(np.asarray(ep[k]).ravel()[0]) for k in ("VALIDMIN", "VALIDMAX"))
    assert (vmin, vmax) == (int(_expected(parts)["Epoch"].min()), int(_expected(parts)["Epoch"].max()))
    assert x.varattsget("B_sc")["DEPEND_0"] == "Epoch" and x.varattsget("B_sc")["UNITS"] == "nT"
    _one_call_copy(tmp_path / "s.cdf", tmp_path / "ref.cdf")
    _assert_same_content(tmp_path / "s.cdf", tmp_path / "ref.cdf")
    # one data block per chunk and variable, read back block by block by our own reader
    from fluxcal.pipeline.readers import _RecordReader

    rr = _RecordReader(cdflib.CDF(str(tmp_path / "s.cdf")), "B_sc")
    assert rr.fast and len(rr.blocks) == len(sizes)
    np.testing.assert_array_equal(rr.read(0, lo - 1), cdflib.CDF(str(tmp_path / "s.cdf")).varget("B_sc"))


def test_compression_same_data_smaller_file(tmp_path) -> None:
    g = np.random.default_rng(3)
    parts = [_chunk(g, 0, 3000, smooth=True), _chunk(g, 3000, 2000, smooth=True)]
    for name, level in (("plain.cdf", 0), ("z.cdf", 6)):
        w = open_writer(tmp_path / name, {}, compression=level)
        for p in parts:
            w.write(p)
        w.close()
    _assert_same_content(tmp_path / "plain.cdf", tmp_path / "z.cdf")
    assert (tmp_path / "z.cdf").stat().st_size < 0.7 * (tmp_path / "plain.cdf").stat().st_size
    assert cdflib.CDF(str(tmp_path / "z.cdf")).varinq("B_sc").Compress == 6
    from cdflib.xarray import cdf_to_xarray

    ds = cdf_to_xarray(str(tmp_path / "z.cdf"), to_datetime=True)
    assert ds.sizes["Epoch"] == 5000 and ds["B_sc"].attrs["UNITS"] == "nT"


def test_bad_compression_level_is_refused(tmp_path) -> None:
    from fluxcal.errors import InputError

    with pytest.raises(InputError, match="gzip level 0-9"):
        CDFWriter(tmp_path / "x.cdf", {}, compression=12)
    assert list(tmp_path.iterdir()) == []


def test_failure_mid_stream_leaves_nothing(tmp_path) -> None:
    g = np.random.default_rng(4)
    with pytest.raises(KeyError), CDFWriter(tmp_path / "x.cdf", {}) as w:
        w.write(_chunk(g, 0, 100))
        bad = _chunk(g, 100, 10)
        del bad["quality"]
        w.write(bad)
    assert list(tmp_path.iterdir()) == []


def test_no_spool_and_one_temporary_file_while_writing(tmp_path) -> None:
    """The chunks go straight into the temporary CDF: no spool folder beside it."""
    g = np.random.default_rng(5)
    w = CDFWriter(tmp_path / "x.cdf", {})
    w.write(_chunk(g, 0, 500))
    assert [p.name.endswith(".part.cdf") for p in tmp_path.iterdir()] == [True]
    w.close()
    assert [p.name for p in tmp_path.iterdir()] == ["x.cdf"]


def test_cli_compress_same_values_smaller_file_and_refusals(tmp_path) -> None:
    """``fluxcal apply --compress LEVEL``: the same records as uncompressed in a smaller file; a level
    outside 0-9 or a non-CDF output is refused with exit 2 and one line, and no output is left."""
    import contextlib
    import io

    from fluxcal.cli.main import main
    from fluxcal.simulate.telemetry import simulate_telemetry, true_calibration, write_calibration_files, write_l0_cdf

    files = write_calibration_files(tmp_path, true_calibration())
    l0 = write_l0_cdf(tmp_path / "l0.cdf", simulate_telemetry(20_000, seed=4))
    cal = ["--ground", files["ground"], "--offsets", files["offsets"], "--alignment", files["alignment"],
           "--no-progress"]

    def run(*extra):
        err = io.StringIO()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            code = main([str(a) for a in ("apply", l0, *cal, *extra)])
        return code, err.getvalue().strip()

    assert run("--out", tmp_path / "plain.cdf", "--compress", "0")[0] == 0
    assert run("--out", tmp_path / "default.cdf")[0] == 0
    assert run("--out", tmp_path / "gz.cdf", "--compress", "6")[0] == 0
    for name in ("default.cdf", "gz.cdf"):
        assert (tmp_path / name).stat().st_size < 0.9 * (tmp_path / "plain.cdf").stat().st_size
    a = cdflib.CDF(str(tmp_path / "plain.cdf"))
    assert a.varinq("B_sc").Compress == 0
    for name, level in (("default.cdf", writers.DEFAULT_COMPRESSION), ("gz.cdf", 6)):
        b = cdflib.CDF(str(tmp_path / name))
        assert b.varinq("B_sc").Compress == level
        for v in ("Epoch", "B_sensor", "B_sc", "B_sc_sigma", "B_sc_sigma_total", "quality", "range",
                  "calibration_set"):
            np.testing.assert_array_equal(a.varget(v), b.varget(v), err_msg=v)
    for extra, msg in ((("--out", tmp_path / "x.cdf", "--compress", "12"), "gzip level 0-9"),
                       (("--out", tmp_path / "x.csv", "--compress", "3"), "a CDF output")):
        code, err = run(*extra)
        assert code == 2 and msg in err and len(err.splitlines()) == 1
        assert not Path(extra[1]).exists()


def test_default_is_compressed_and_level_0_is_not(tmp_path) -> None:
    """No level given: every record block deflated at DEFAULT_COMPRESSION (each chunk a CVVR where it
    shrinks); ``compression=0``: plain VVRs; the same records either way."""
    g = np.random.default_rng(6)
    parts = [_chunk(g, 0, 3000, smooth=True), _chunk(g, 3000, 2000, smooth=True)]
    for name, kw in (("d.cdf", {}), ("p.cdf", {"compression": 0})):
        with open_writer(tmp_path / name, {}, **kw) as w:
            for p in parts:
                w.write(p)
    d, p = cdflib.CDF(str(tmp_path / "d.cdf")), cdflib.CDF(str(tmp_path / "p.cdf"))
    assert writers.DEFAULT_COMPRESSION >= 1
    assert d.varinq("B_sensor").Compress == writers.DEFAULT_COMPRESSION and p.varinq("B_sensor").Compress == 0
    _assert_same_content(tmp_path / "d.cdf", tmp_path / "p.cdf")
    assert (tmp_path / "d.cdf").stat().st_size < 0.5 * (tmp_path / "p.cdf").stat().st_size


def test_compressed_bytes_are_reproducible(tmp_path) -> None:
    """The deflated blocks carry no time stamp: the same chunks give the same file, byte for byte (gzip's
    default header holds the clock time; the L1 of a rerun must not differ)."""
    import time

    g = np.random.default_rng(7)
    parts = [_chunk(g, 0, 1500, smooth=True), _chunk(g, 1500, 900)]
    meta = {"generation_date": "2020-01-01T00:00:00Z"}
    for name in ("a.cdf", "b.cdf"):
        with open_writer(tmp_path / name, meta, compression=6) as w:
            for p in parts:
                w.write(p)
        time.sleep(1.1)  # a gzip header with the clock's mtime would differ
    assert (tmp_path / "a.cdf").read_bytes() == (tmp_path / "b.cdf").read_bytes()
    raw = np.arange(4096, dtype=np.float64).tobytes()
    import gzip

    assert gzip.decompress(writers.deflate_block(raw, 1)) == raw


def test_sigmas_float32_and_out_of_range_sigmas_are_fill(tmp_path) -> None:
    """Sigmas are CDF_FLOAT with float32 attributes; a sigma beyond float32's range (or non-finite) is the
    fill value, never inf; the fields stay CDF_DOUBLE to the last bit; read_l1 gives NaN for the fill."""
    from fluxcal.pipeline.l1 import read_l1

    g = np.random.default_rng(8)
    c = _chunk(g, 0, 50)
    c["sigma_sensor"][1] = [1e300, -np.inf, np.nan]
    with CDFWriter(tmp_path / "s.cdf", {}) as w:
        w.write(c)
    x = cdflib.CDF(str(tmp_path / "s.cdf"))
    assert x.varinq("B_sensor_sigma").Data_Type_Description == "CDF_FLOAT"
    assert x.varinq("B_sensor").Data_Type_Description == "CDF_DOUBLE"
    s = np.asarray(x.varget("B_sensor_sigma"))
    assert s.dtype == np.float32 and np.all(s[1] == np.float32(writers.FILL_F8))
    fill = x.varattsget("B_sensor_sigma")["FILLVAL"]
    assert np.asarray(fill).dtype == np.float32 and np.float32(np.ravel(fill)[0]) == np.float32(writers.FILL_F8)
    np.testing.assert_array_equal(x.varget("B_sensor"), c["b_sensor"])
    d = read_l1(tmp_path / "s.cdf")
    assert np.all(np.isnan(d.sigma_sensor[1]))
    np.testing.assert_array_equal(d.sigma_sensor[2:], c["sigma_sensor"][2:].astype(np.float32))
    # float32 rounding only: within half an ulp of float32 of the float64 sigma
    np.testing.assert_allclose(d.sigma_sensor[2:], c["sigma_sensor"][2:], rtol=np.finfo(np.float32).eps / 2, atol=0)


def test_no_spacecraft_frame_leaves_out_the_sc_block(tmp_path) -> None:
    """``meta["spacecraft_frame"]`` False: no B_sc, B_sc_sigma, B_sc_sigma_total (nor their labels) in the
    CDF, the rest as with a spacecraft frame; read_l1 gives NaN for the spacecraft frame; a CSV keeps the
    contract's columns."""
    from fluxcal.pipeline.l1 import read_l1

    g = np.random.default_rng(9)
    parts = [_chunk(g, 0, 700), _chunk(g, 700, 300)]
    for p in parts:
        p["sigma_total_sensor"] = p["sigma_sensor"] * 2
        p["sigma_total_sc"] = p["sigma_sc"] * 2
    for name, meta in (("sc.cdf", {}), ("nosc.cdf", {"spacecraft_frame": False}), ("nosc.csv",
                                                                                  {"spacecraft_frame": False})):
        with open_writer(tmp_path / name, meta) as w:
            for p in parts:
                w.write(p)
    a, b = cdflib.CDF(str(tmp_path / "sc.cdf")), cdflib.CDF(str(tmp_path / "nosc.cdf"))
    gone = {"B_sc", "B_sc_sigma", "B_sc_sigma_total", "B_sc_labl", "B_sc_sigma_labl", "B_sc_sigma_total_labl"}
    assert set(a.cdf_info().zVariables) - set(b.cdf_info().zVariables) == gone
    assert not set(b.cdf_info().zVariables) - set(a.cdf_info().zVariables)
    for v in b.cdf_info().zVariables:
        np.testing.assert_array_equal(np.asarray(a.varget(v)), np.asarray(b.varget(v)), err_msg=v)
    d, ref = read_l1(tmp_path / "nosc.cdf"), read_l1(tmp_path / "sc.cdf")
    assert d.b_sc.shape == (1000, 3) and np.all(np.isnan(d.b_sc)) and np.all(np.isnan(d.sigma_sc))
    assert d.sigma_total_sc is not None and np.all(np.isnan(d.sigma_total_sc))
    np.testing.assert_array_equal(d.b_sensor, ref.b_sensor)
    np.testing.assert_array_equal(d.sigma_total_sensor, ref.sigma_total_sensor)
    head = (tmp_path / "nosc.csv").read_text().splitlines()[0].split(",")
    assert head == list(writers.CSV_COLUMNS)


def test_imap_epoch_shares_the_epoch_blocks(tmp_path) -> None:
    """IMAP's ``epoch`` (= Epoch) is indexed onto Epoch's data blocks: written once, read back equal."""
    g = np.random.default_rng(10)
    meta = {"imap_l1b": {"logical_source": "imap_mag_l1b_norm-mago", "sensor": "MAGo", "mode": "norm"},
            "spacecraft_frame": False}
    parts = [_chunk(g, 0, 4000), _chunk(g, 4000, 123)]
    for p in parts:
        p["compression_flags"] = np.zeros((len(p["time_ns"]), 2))
    sizes = {}
    for level in (0, 1):
        out = tmp_path / f"i{level}.cdf"
        with open_writer(out, meta, compression=level) as w:
            for p in parts:
                w.write(p)
        x = cdflib.CDF(str(out))
        np.testing.assert_array_equal(x.varget("epoch"), x.varget("Epoch"))
        assert np.asarray(x.varget("vectors")).shape == (4123, 4)
        assert "B_sc" not in x.cdf_info().zVariables and "B_sensor" not in x.cdf_info().zVariables
        v, b = x.varget("vectors"), np.concatenate([p["b_sensor"] for p in parts])  # B stored once: vectors
        ok = np.isfinite(np.concatenate([p["range"] for p in parts]))  # a row without a range is IMAP's fill
        np.testing.assert_array_equal(v[ok, :3], b[ok])
        assert (v[~ok] == writers.CDFWriter.IMAP_FILL_F8).all() and (~ok).sum() == 2
        sizes[level] = out.stat().st_size
    # uncompressed: 8 (Epoch) + 2 x 12 (float32 sigmas) + 5 (quality, range, set) + 32 + 2 (IMAP's vectors,
    # compression_flags) bytes per record, plus headers: epoch adds nothing, B_sensor is vectors[:, :3]
    assert 71 * 4123 < sizes[0] < 71 * 4123 + 40_000


def test_parallel_deflate_gives_the_bytes_of_one_thread(tmp_path, monkeypatch) -> None:
    """The chunk's large blocks deflated on the writer's thread pool: the file is byte-identical to the
    one written with every block deflated in turn (one core: no pool)."""
    g = np.random.default_rng(11)
    parts = [_chunk(g, 0, 9000), _chunk(g, 9000, 5000, smooth=True)]
    meta = {"generation_date": "2020-01-01T00:00:00Z"}
    monkeypatch.setattr(writers.os, "cpu_count", lambda: 4)  # a pool whatever this machine has
    with open_writer(tmp_path / "pool.cdf", meta) as w:
        for p in parts:
            assert len(w._deflate_in_parallel({k: memoryview(np.zeros(20000)).cast("B") for k in "ab"})) == 2
            w.write(p)
    monkeypatch.setattr(writers.os, "cpu_count", lambda: 1)
    with open_writer(tmp_path / "one.cdf", meta) as w:
        for p in parts:
            w.write(p)
        assert w._pool is None
    assert (tmp_path / "pool.cdf").read_bytes() == (tmp_path / "one.cdf").read_bytes()


def test_deflate_block_uses_isal_at_its_levels_and_inflates_with_zlib():
    """Levels 1-3 deflate with ISA-L (the default level's cost), the others with zlib; every block is a
    gzip stream with a constant header that the standard library inflates to the same bytes."""
    import gzip
    import zlib

    from fluxcal.pipeline.writers import ISAL_LEVELS, _deflater, deflate_block

    isal_zlib = pytest.importorskip("isal.isal_zlib")
    raw = (np.random.default_rng(3).integers(-20000, 20000, (50_000, 3)) * 0.0301).tobytes()
    for level in range(1, 10):
        assert _deflater(level) is (isal_zlib if level in ISAL_LEVELS else zlib)
        c = deflate_block(raw, level)
        assert c[:10] == deflate_block(raw, level)[:10] and c[4:8] == b"\0\0\0\0"  # no time stamp
        assert gzip.decompress(c) == raw and len(c) < len(raw)


def test_the_constant_time_attribute_links_write_cdflib_s_bytes(tmp_path, monkeypatch) -> None:
    """The writer's AEDR linking (``fluxcal.io.cdfwriter.linking_cdf_class``) gives byte for byte the file of cdflib's
    own chain walk, for fluxcal's variables in order and for entries that cdflib must insert mid-chain."""
    g = np.random.default_rng(12)
    parts = [_chunk(g, 0, 3000), _chunk(g, 3000, 77)]
    meta = {"generation_date": "2020-01-01T00:00:00Z"}
    out = {}
    for name, cls in (("fast", None), ("cdflib", cdflib.cdfwrite.CDF)):
        monkeypatch.setattr(cdfwriter, "LINKING_CDF", cls)
        with open_writer(tmp_path / f"{name}.cdf", meta, compression=1) as w:
            for p in parts:
                w.write(p)
        out[name] = (tmp_path / f"{name}.cdf").read_bytes()
    assert out["fast"] == out["cdflib"]
    monkeypatch.setattr(cdfwriter, "LINKING_CDF", None)
    for order in ((0, 1, 2), (2, 0, 1)):  # out of order: the later entries go to cdflib's walk
        files = []
        for cls in (cdfwriter.linking_cdf_class(), cdflib.cdfwrite.CDF):
            p = tmp_path / f"o{order}{cls.__name__}.cdf"
            c = cls(str(p), cdf_spec={"Majority": "Row_major"}, delete=True)
            for k in range(3):
                c.write_var({"Variable": f"v{k}", "Var_Type": "zVariable", "Data_Type": c.CDF_DOUBLE,
                             "Num_Elements": 1, "Rec_Vary": True, "Dim_Sizes": []}, None, np.arange(3.0) + k)
            c.write_variableattrs({"FIELDNAM": {f"v{k}": f"var {k}" for k in order},
                                   "UNITS": {f"v{k}": "nT" for k in order}})
            c.close()
            files.append(p)
        assert files[0].read_bytes() == files[1].read_bytes()
        r = cdflib.CDF(str(files[0]))
        assert [r.varattsget(f"v{k}")["FIELDNAM"] for k in range(3)] == ["var 0", "var 1", "var 2"]


def test_the_cdf_writer_starts_no_uname_process(tmp_path) -> None:
    """cdflib's writer asks ``platform.uname()[5]`` (a ``uname -p`` child process on Linux, 6 ms) only to
    spot SunOS sparc; fluxcal's writer answers it without one, and writes IBM PC encoding as before."""
    import subprocess
    import sys

    code = ("import sys, numpy as np\nfrom fluxcal.pipeline.writers import open_writer\n"
            f"with open_writer({str(tmp_path / 'a.cdf')!r}, {{'generation_date': '2020-01-01T00:00:00Z'}}) as w:\n"
            "    pass\nprint('subprocess' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split()[-1] == "False", out.stdout
    assert cdflib.CDF(str(tmp_path / "a.cdf")).cdf_info().Encoding == 6  # IBMPC
    p = cdfwriter.CdflibPlatform()
    import platform

    assert p.system() == platform.system() and len(p.uname()) == 6
    if platform.system() != "SunOS":
        assert p.uname()[5] == "" and p.uname()[:5] == tuple(platform.uname())[:5]
