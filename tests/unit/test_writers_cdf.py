"""The streaming CDF writer: each chunk written once, the same variables and attributes as one cdflib call
per variable, optional gzip compression, atomic."""

from __future__ import annotations

from pathlib import Path

import cdflib
import numpy as np
import pytest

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
    with CDFWriter(tmp_path / "s.cdf", {}) as w:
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

    assert run("--out", tmp_path / "plain.cdf")[0] == 0
    assert run("--out", tmp_path / "gz.cdf", "--compress", "6")[0] == 0
    assert (tmp_path / "gz.cdf").stat().st_size < 0.9 * (tmp_path / "plain.cdf").stat().st_size
    a, b = cdflib.CDF(str(tmp_path / "plain.cdf")), cdflib.CDF(str(tmp_path / "gz.cdf"))
    assert b.varinq("B_sc").Compress == 6
    for v in ("Epoch", "B_sensor", "B_sc", "B_sc_sigma", "B_sc_sigma_total", "quality", "range", "calibration_set"):
        np.testing.assert_array_equal(a.varget(v), b.varget(v), err_msg=v)
    for extra, msg in ((("--out", tmp_path / "x.cdf", "--compress", "12"), "gzip level 0-9"),
                       (("--out", tmp_path / "x.csv", "--compress", "3"), "a CDF output")):
        code, err = run(*extra)
        assert code == 2 and msg in err and len(err.splitlines()) == 1
        assert not Path(extra[1]).exists()
