"""INTERMAGNET formats (IAGA-2002, ImagCDF) and adjusted data (contract section 9; issue 23, items 1 and 4).

Reference data: USGS geomag-algorithms' Boulder files (CC0, ``tests/data/observatory/``):
``BOU202005vmin.min`` -> ``BOU202005adj.min`` (made by USGS with the reverse-polarity state
``adjbou_state_HE_.json``: USGS's ``test_process_reverse_polarity_statefile``) and the first 30 minutes
of ``BOU201601vmin.min`` -> ``BOU201601adj.min`` (made with ``adjbou_state_.json``:
``test_process_XYZF_statefile``; USGS compares with ``decimal=2``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fluxcal.errors import InputError
from fluxcal.io.geomag import GeomagSeries, read_geomag, sniff
from fluxcal.io.iaga2002 import read_iaga2002, write_iaga2002
from fluxcal.io.imagcdf import read_imagcdf, write_imagcdf
from fluxcal.observatory.apply import AdjustedState, adjust, apply_adjusted_file
from tests.catalogue.harness import run_cli

DATA = Path(__file__).resolve().parents[1] / "data" / "observatory"
BOU = DATA / "usgs-bou"
BOU16 = DATA / "usgs-bou-2016"


def _series(n: int = 500, seed: int = 0, step_s: float = 1.0, codes: str = "HEZF") -> GeomagSeries:
    rng = np.random.default_rng(seed)
    t = np.datetime64("2020-12-31T23:50:00", "ns") + (np.arange(n) * step_s * 1e9).astype("timedelta64[ns]")
    base = {"H": 20800.0, "E": -80.0, "Z": 47000.0, "F": 52000.0, "X": 20400.0, "Y": 3100.0, "D": 9.5}
    el = {c: np.round(base[c] + np.cumsum(rng.normal(0, 0.3, n)), 2) for c in codes}
    if "D" in el:  # degrees, whole hundredths of a minute of arc in the file
        el["D"] = np.round(el["D"] * 60.0, 2) / 60.0
    el[codes[0]][3] = np.nan
    el[codes[-1]][7:9] = np.nan
    header = {"Format": "IAGA-2002", "Source of Data": "fluxcal test", "Station Name": "Nowhere",
              "IAGA Code": "NOW", "Geodetic Latitude": "40.0", "Geodetic Longitude": "255.0", "Elevation": "1600",
              "Reported": codes, "Sensor Orientation": "HDZF", "Digital Sampling": "0.1 second",
              "Data Interval Type": "1-second", "Data Type": "variation"}
    return GeomagSeries(t, el, header, ("a comment line", "another one"), tuple(codes))


# ------------------------------------------------------------------------------------------ IAGA-2002


def test_usgs_file_is_read_with_header_comments_and_missing():
    s = read_iaga2002(BOU / "BOU202005vmin.min")
    assert s.station == "BOU" and s.layout == ("H", "E", "NUL", "NUL") and set(s.elements) == {"H", "E"}
    assert s.header["IAGA CODE"] == "BOU" and s.header["Data Type"] == "variation"
    assert s.header["Data Interval Type"] == "filtered 1-minute (00:15-01:45)"
    assert s.comments[0].startswith("DECBAS               5527") and len(s.comments) == 9
    assert s.time[0] == np.datetime64("2020-05-20T16:15:00") and s.time.shape == (61,)
    assert s.interval_s == 60.0
    assert s.elements["H"][0] == 20799.04 and s.elements["E"][0] == -80.92
    assert s.missing() == {"H": 1, "E": 1} and np.isnan(s.elements["H"][-1])


@pytest.mark.parametrize("name", ["BOU202005vmin.min", "BOU202005adj.min"])
def test_usgs_files_round_trip_byte_for_byte(name, tmp_path):
    s = read_iaga2002(BOU / name)
    write_iaga2002(tmp_path / "out.min", s)
    assert (tmp_path / "out.min").read_bytes() == (BOU / name).read_bytes()


def test_fluxcal_file_round_trips_bytes_and_values(tmp_path):
    s = _series(codes="HDZF")
    write_iaga2002(tmp_path / "a.sec", s)
    r = read_iaga2002(tmp_path / "a.sec")
    write_iaga2002(tmp_path / "b.sec", r)
    assert (tmp_path / "a.sec").read_bytes() == (tmp_path / "b.sec").read_bytes()
    assert np.array_equal(r.time, s.time) and r.layout == ("H", "D", "Z", "F")
    for c in "HZF":
        np.testing.assert_array_equal(r.elements[c], s.elements[c])
    # D: degrees in memory, minutes of arc with two decimals in the file
    np.testing.assert_allclose(r.elements["D"], s.elements["D"], rtol=0, atol=0.005 / 60)
    assert r.header == {**s.header, "Reported": "HDZF"} and r.comments == s.comments
    text = (tmp_path / "a.sec").read_text().splitlines()
    row = text[len(s.header) + len(s.comments) + 1 + 3]
    assert row.split()[3] == "99999.00" and len(row) == 70


def test_88888_is_missing_and_written_back_as_99999(tmp_path):
    s = read_iaga2002(BOU / "BOU202005vmin.min")
    text = (BOU / "BOU202005vmin.min").read_text().replace("20799.04", "88888.00", 1)
    (tmp_path / "m.min").write_text(text)
    r = read_iaga2002(tmp_path / "m.min")
    assert np.isnan(r.elements["H"][0]) and r.missing()["H"] == s.missing()["H"] + 1
    write_iaga2002(tmp_path / "w.min", r)
    assert "  99999.00    -80.92" in (tmp_path / "w.min").read_text()


def test_any_spacing_reads_the_same_as_float(tmp_path):
    """A layout other than the format's fixed columns (tabs, three decimals, no bar) goes through the
    tokenizer and reads exactly what ``float`` reads."""
    lines = [" Format IAGA-2002", " IAGA Code  XYZ", " Reported HEZF", "DATE TIME DOY XYZH XYZE XYZZ XYZF"]
    rng = np.random.default_rng(3)
    vals = rng.uniform(-8e4, 8e4, (50, 4))
    rows = []
    for i, v in enumerate(vals):
        txt = [f"{v[0]:.3f}", f"{v[1]:+.1f}", f"{v[2]:.0f}", f"{v[3]:.4f}"]
        rows.append(f"2021-03-01 00:00:{i:02d}.000\t060  " + "\t ".join(txt))
        vals[i] = [float(x) for x in txt]
    (tmp_path / "odd.txt").write_text("\r\n".join(lines + rows) + "\r\n\r\n")
    s = read_geomag(tmp_path / "odd.txt")
    for j, c in enumerate("HEZF"):
        np.testing.assert_array_equal(s.elements[c], vals[:, j])
    assert s.time[-1] == np.datetime64("2021-03-01T00:00:49")


def test_content_not_extension_decides(tmp_path):
    (tmp_path / "vario.dat").write_bytes((BOU / "BOU202005vmin.min").read_bytes())
    write_imagcdf(tmp_path / "vario.bin", read_iaga2002(BOU / "BOU202005vmin.min"))
    assert sniff(tmp_path / "vario.dat") == "IAGA-2002" and sniff(tmp_path / "vario.bin") == "ImagCDF"
    (tmp_path / "x.min").write_text("time,bx,by,bz\n")
    assert sniff(tmp_path / "x.min") is None
    with pytest.raises(InputError, match=r"x.min: line 1: expected an IAGA-2002 file"):
        read_geomag(tmp_path / "x.min")


def _lie(tmp_path: Path, old: str, new: str, count: int = 1) -> Path:
    text = (BOU / "BOU202005vmin.min").read_text()
    assert old in text
    p = tmp_path / "lie.min"
    p.write_text(text.replace(old, new, count))
    return p


@pytest.mark.parametrize(("old", "new", "message"), [
    (" Reported               HENULNUL", " Reported               HEZF    ",
     r"lie.min: line 8, 'Reported': expected the elements of the column line \(HENULNUL\), found 'HEZF'"),
    ("2020-05-20 16:17:00.000 141     20799.43    -81.22  99999.00  99999.00",
     "2020-05-20 16:17:00.000 141     20799.43    -81.22  99999.00",
     r"lie.min: line 25: expected 7 fields \(DATE TIME DOY and the 4 columns of line 22\), found 6 fields"),
    ("2020-05-20 16:18:00.000 141", "2020-02-30 16:18:00.000 141",
     r"lie.min: line 26, column 'DATE': expected a date YYYY-MM-DD, found '2020-02-30'"),
    ("2020-05-20 16:18:00.000 141", "2020-05-20 16:18:00.000 142",
     r"lie.min: line 26, column 'DOY': expected the day of year of 2020-05-20 \(141\), found '142'"),
    ("2020-05-20 16:18:00.000", "2020-05-20 16:61:00.000",
     r"lie.min: line 26, column 'TIME': expected a time hh:mm:ss.sss"),
    ("20799.30", "2O799.30", r"lie.min: line 26, column 'BOUH': expected a decimal number .*found '2O799.30'"),
    ("2020-05-20 16:19:00.000", "2020-05-20 16:17:00.000",
     r"lie.min: line 27, column 'TIME': expected strictly increasing times, found an earlier time"),
    ("BOUE      BOUNUL", "BOUQ      BOUNUL", r"lie.min: line 22, column 'BOUQ': expected a column named IAGA code"),
    (" Format                 IAGA-2002", " Format                 IAGA-2003", r"lie.min: line 1: expected"),
])
def test_a_header_that_lies_is_refused_with_line_and_field(tmp_path, old, new, message):
    with pytest.raises(InputError, match=message):
        read_iaga2002(_lie(tmp_path, old, new))


# ------------------------------------------------------------------------------------------- ImagCDF


def test_imagcdf_round_trip_values_and_header(tmp_path):
    s = _series(codes="XYZF")
    write_imagcdf(tmp_path / "a.cdf", s)
    r = read_imagcdf(tmp_path / "a.cdf")
    assert r.format == "ImagCDF" and r.layout == ("X", "Y", "Z", "F") and r.station == "NOW"
    assert np.array_equal(r.time, s.time) and r.scalar_time is None
    for c in "XYZF":
        np.testing.assert_array_equal(r.elements[c], s.elements[c])
    assert r.header["FormatDescription"] == "INTERMAGNET CDF Format" and r.header["ElementsRecorded"] == "XYZF"
    assert r.header["Latitude"] == 40.0 and r.header["ObservatoryName"] == "Nowhere"
    write_imagcdf(tmp_path / "b.cdf", r)
    again = read_imagcdf(tmp_path / "b.cdf")
    assert again.header == r.header
    for c in "XYZF":
        np.testing.assert_array_equal(again.elements[c], s.elements[c])


def test_imagcdf_scalar_times_of_their_own(tmp_path):
    s = _series(n=120, codes="HEZF")
    slow = s.time[::60]
    s2 = GeomagSeries(s.time, {**s.elements, "F": s.elements["F"][::60]}, s.header, (), s.layout, scalar_time=slow)
    write_imagcdf(tmp_path / "s.cdf", s2)
    r = read_imagcdf(tmp_path / "s.cdf")
    assert np.array_equal(r.scalar_time, slow) and r.elements["F"].shape == (2,)
    with pytest.raises(InputError, match=r"F .*on the vector's times"):
        from fluxcal.natural._data import read_natural

        read_natural(tmp_path / "s.cdf", need_scalar=True)


def test_iaga_to_imagcdf_to_iaga_keeps_values(tmp_path):
    s = read_iaga2002(BOU16 / "BOU201601vmin_head.min")
    write_imagcdf(tmp_path / "v.cdf", s)
    c = read_imagcdf(tmp_path / "v.cdf")
    assert c.header["IagaCode"] == "BOU" and c.header["ElementsRecorded"] == "HEZF"
    write_iaga2002(tmp_path / "v.min", c)
    back = read_iaga2002(tmp_path / "v.min")
    for k in "HEZF":
        np.testing.assert_array_equal(back.elements[k], s.elements[k])


# ------------------------------------------------------------------------------------------ adjusted


def test_bou202005adj_is_reproduced_with_usgs_reverse_polarity_state(tmp_path):
    """USGS made BOU202005adj.min from BOU202005vmin.min with adjbou_state_HE_.json (a legacy 3x3 state
    on H, E: H -> -H, E -> -E); the file holds no Z or F, so adjbou_state_.json (HEZ) cannot have made it."""
    out = tmp_path / "adj.min"
    summary = apply_adjusted_file(BOU / "BOU202005vmin.min", BOU / "adjbou_state_HE_.json", out, "9.9")
    want = read_iaga2002(BOU / "BOU202005adj.min")
    got = read_iaga2002(out)
    assert summary["calibration_kind"] == "usgs-legacy" and summary["missing"] == {"H": 1, "E": 1}
    for k in ("H", "E"):  # to the file's rounding: identical digits
        np.testing.assert_array_equal(got.elements[k], want.elements[k])
    assert got.layout == want.layout and got.header["Data Type"] == "adjusted"
    assert any("adjbou_state_HE_.json" in c for c in got.comments) and any("fluxcal 9.9" in c for c in got.comments)
    rows = [ln for ln in out.read_text().splitlines() if ln.startswith("2020-")]
    assert rows == [ln for ln in (BOU / "BOU202005adj.min").read_text().splitlines() if ln.startswith("2020-")]
    with pytest.raises(InputError, match=r"expected variometer elements H, E, Z .* found H, E"):
        apply_adjusted_file(BOU / "BOU202005vmin.min", BOU / "adjbou_state_.json", tmp_path / "no.min", "9.9")
    assert not (tmp_path / "no.min").exists()


def test_bou201601adj_with_usgs_state_to_the_rounding(tmp_path):
    """X, Y, Z = M [H, E, Z, 1] and F + pier correction (-22 nT), as USGS's AdjustedMatrix.process. The
    inputs are rounded to 0.005 nT and so are the outputs: |Δ_r| <= 0.005 (Σ_c |M_rc| + 1) per element r."""
    out = tmp_path / "adj.min"
    apply_adjusted_file(BOU16 / "BOU201601vmin_head.min", BOU / "adjbou_state_.json", out, "9.9")
    got, want = read_iaga2002(out), read_iaga2002(BOU16 / "BOU201601adj_head.min")
    m = np.array(json.loads((BOU / "adjbou_state_.json").read_text())["matrix"])
    assert got.layout == ("X", "Y", "Z", "F") and got.header["Reported"] == "XYZF"
    for r, k in enumerate("XYZ"):
        bound = 0.005 * (np.abs(m[r, :3]).sum() + 1.0) + 1e-9
        assert np.max(np.abs(got.elements[k] - want.elements[k])) <= bound, k
    np.testing.assert_array_equal(got.elements["F"], want.elements["F"])
    np.testing.assert_allclose(got.elements["F"], read_iaga2002(BOU16 / "BOU201601vmin_head.min").elements["F"] - 22,
                               atol=1e-9)


def _adjusted_json(tmp_path: Path, matrix: np.ndarray, cov: np.ndarray | None = None, schedule=None) -> Path:
    doc = {"kind": "observatory-adjusted", "fluxcal_version": "test", "instrument": "NOW",
           "matrix": matrix.tolist(), "pier_correction": 1.5, "covariance": None if cov is None else cov.tolist(),
           "parameters": [f"M{r}{c}" for r in (1, 2, 3) for c in (1, 2, 3, 4)]}
    if schedule is not None:
        doc["schedule"] = schedule
    p = tmp_path / "ADJUSTED.json"
    p.write_text(json.dumps(doc))
    return p


def test_missing_in_is_missing_out_and_sigma_from_the_covariance(tmp_path):
    s = _series(n=50)
    m = np.eye(4)
    m[0, :] = [0.99, -0.15, 0.02, -1200.0]
    m[1, 3] = 3.0
    cov = np.diag(np.linspace(1e-12, 1e-10, 12))
    cov[3, 3] = cov[7, 7] = cov[11, 11] = 0.04  # translations: 0.2 nT
    state = AdjustedState.from_json(_adjusted_json(tmp_path, m, cov))
    out, info = adjust(s, state)
    v = np.vstack([s.elements["H"], s.elements["E"], s.elements["Z"], np.ones(50)])
    np.testing.assert_allclose(np.vstack([out.elements[k] for k in "XYZ"]), (m @ v)[:3], rtol=0, atol=1e-9)
    assert np.isnan(out.elements["X"][3]) and np.isnan(out.elements["Z"][3])  # H missing: every output missing
    np.testing.assert_array_equal(np.isnan(out.elements["F"]), np.isnan(s.elements["F"]))
    np.testing.assert_allclose(out.elements["F"], s.elements["F"] + 1.5)
    good = np.isfinite(v).all(axis=0)
    want = [np.median(np.sqrt(np.einsum("in,ij,jn->n", v[:, good], cov[4 * r:4 * r + 4, 4 * r:4 * r + 4],
                                        v[:, good]))) for r in range(3)]
    np.testing.assert_allclose([info["sigma_nT"][k] for k in "XYZ"], want, rtol=1e-12)
    assert info["sigma_nT"]["X"] > 0.2


def test_a_schedule_applies_each_matrix_in_its_interval(tmp_path):
    s = _series(n=600)
    a, b = np.eye(4), np.eye(4)
    b[0, 3] = 10.0
    t0 = str(s.time[0])[:19] + "Z"
    mid = str(s.time[300])[:19] + "Z"
    sched = [{"starttime": t0, "endtime": mid, "matrix": a.tolist(), "pier_correction": 0.0},
             {"starttime": mid, "endtime": str(s.time[500])[:19] + "Z", "matrix": b.tolist(), "pier_correction": 2.0}]
    out, info = adjust(s, AdjustedState.from_json(_adjusted_json(tmp_path, b, schedule=sched)))
    np.testing.assert_allclose(out.elements["X"][:300], s.elements["H"][:300])
    np.testing.assert_allclose(out.elements["X"][300:500], s.elements["H"][300:500] + 10.0)
    assert np.isnan(out.elements["X"][500:]).all() and info["outside"] == 100
    np.testing.assert_allclose(out.elements["F"][300:500], s.elements["F"][300:500] + 2.0)


@pytest.mark.parametrize(("doc", "message"), [
    ({"matrix": [[1, 0], [0, 1]], "pier_correction": 0}, r"key 'matrix': expected 4x4 or 3x3"),
    ({"matrix": np.eye(4).tolist(), "pier_correction": "x"}, r"key 'pier_correction': expected a finite number"),
    ({"matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]], "pier_correction": 0},
     r"expected an affine matrix, last row \[0, 0, 0, 1\]"),
    ({"PC": -22, "M11": 1, "M12": 0}, r"key 'M13': expected every M11 .. M33"),
    ({"offsets": 1}, r"expected an adjusted matrix"),
])
def test_bad_calibrations_are_refused(tmp_path, doc, message):
    p = tmp_path / "state.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(InputError, match=message):
        AdjustedState.from_json(p)


def test_cli_apply_info_and_scalar_fit(tmp_path):
    out = tmp_path / "sub" / "adj.cdf"
    res = run_cli(["apply", BOU16 / "BOU201601vmin_head.min", "--calibration", BOU / "adjbou_state_.json",
                   "--out", out])
    assert res.code == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["records"] == 30 and summary["elements"] == ["X", "Y", "Z", "F"]
    c = read_imagcdf(out)
    assert c.header["PublicationLevel"] == "2" and "adjbou_state_.json" in c.header["Comments"]
    again = run_cli(["apply", BOU16 / "BOU201601vmin_head.min", "--calibration", BOU / "adjbou_state_.json",
                     "--out", out])
    assert again.code == 2 and "--overwrite" in again.stderr
    info = run_cli(["info", "--json", BOU / "BOU202005vmin.min"])
    assert info.code == 0, info.stderr
    d = json.loads(info.stdout)
    assert d["kind"] == "IAGA-2002 observatory data" and d["station"] == "BOU" and d["interval_s"] == 60.0
    assert d["missing"] == {"H": 1, "E": 1} and d["time_span"][0] == "2020-05-20T16:15:00.000Z"
    info = run_cli(["info", out])
    assert info.code == 0 and "ImagCDF observatory data" in info.stdout and "station: BOU" in info.stdout
    from fluxcal.natural._data import read_natural

    d = read_natural(BOU16 / "BOU201601vmin_head.min", need_scalar=True)
    assert d.field_names == ("BOUH", "BOUE", "BOUZ") and d.f.shape == (30,) and d.dropped == 0


# ------------------------------------------------------------------------------------ properties

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_cents = st.integers(min_value=-9_999_999, max_value=8_888_799)  # values in cents below the missing markers


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cents=st.lists(st.tuples(_cents, _cents, _cents, st.one_of(st.none(), _cents)), min_size=1, max_size=40),
       start_s=st.integers(min_value=0, max_value=2_000_000_000), step_ms=st.sampled_from([1, 500, 1000, 60000]))
def test_write_then_read_returns_the_series_and_the_same_bytes(tmp_path, cents, start_s, step_ms):
    """Any values with two decimals (NaN for a missing F), any start and sampling: written, read back
    equal, rewritten byte for byte; the tokenizer reads the same as the fixed-column reader."""
    a = np.array([[c[0], c[1], c[2], np.nan if c[3] is None else c[3]] for c in cents], dtype=np.float64) / 100.0
    t = (np.datetime64(start_s, "s").astype("datetime64[ns]")
         + np.arange(len(cents)) * np.timedelta64(step_ms, "ms"))
    s = GeomagSeries(t, dict(zip("XYZF", a.T, strict=True)), {"Format": "IAGA-2002", "IAGA Code": "ABC"}, (),
                     ("X", "Y", "Z", "F"))
    p = tmp_path / "p.sec"
    p.unlink(missing_ok=True)
    write_iaga2002(p, s)
    r = read_iaga2002(p)
    assert np.array_equal(r.time, t)
    for j, c in enumerate("XYZF"):
        np.testing.assert_array_equal(r.elements[c], a[:, j])
    q = tmp_path / "q.sec"
    q.unlink(missing_ok=True)
    write_iaga2002(q, r)
    assert q.read_bytes() == p.read_bytes()
    loose = tmp_path / "loose.sec"  # the same rows with one more blank before each value: tokenizer path
    lines = p.read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith("DATE"))
    loose.write_text("\n".join(lines[:k + 1] + [ln[:30] + " ".join(" " + ln[30 + 10 * i:40 + 10 * i]
                                                                    for i in range(4)) for ln in lines[k + 1:]]) + "\n")
    lr = read_iaga2002(loose)
    for c in "XYZF":
        np.testing.assert_array_equal(lr.elements[c], r.elements[c])


def test_series_as_dataset():
    s = read_iaga2002(BOU16 / "BOU201601vmin_head.min")
    ds = s.to_dataset()
    assert list(ds.data_vars) == ["H", "E", "Z", "F"] and ds["H"].attrs["units"] == "nT"
    np.testing.assert_array_equal(ds["Z"].values, s.elements["Z"])
    assert ds.attrs["station"] == "BOU" and ds.attrs["header:Reported"] == "HEZF"
    assert np.array_equal(ds["time"].values, s.time)


def _cdf(path: Path, attrs: dict, variables: dict) -> Path:
    import cdflib

    from fluxcal.io.tt2000 import datetime64_to_tt2000

    c = cdflib.cdfwrite.CDF(str(path), cdf_spec={"Majority": "Row_major"}, delete=True)
    c.write_globalattrs({k: {0: v} for k, v in attrs.items()})
    for name, (dtype, data, vattrs) in variables.items():
        if dtype == 33:
            data = datetime64_to_tt2000(data)
        c.write_var({"Variable": name, "Var_Type": "zVariable", "Data_Type": dtype, "Num_Elements": 1,
                     "Rec_Vary": True, "Dim_Sizes": []}, vattrs, data)
    c.close()
    return path


@pytest.mark.parametrize(("attrs", "drop", "message"), [
    ({"FormatDescription": "INTERMAGNET CDF Format", "ElementsRecorded": "XYZF"}, "GeomagneticFieldF",
     r"variable 'GeomagneticFieldF': expected the variable of element F \(ElementsRecorded 'XYZF'\), found none"),
    ({"FormatDescription": "INTERMAGNET CDF Format", "ElementsRecorded": "XYQ"}, None,
     r"global attribute 'ElementsRecorded': expected distinct element letters"),
    ({"FormatDescription": "INTERMAGNET CDF Format", "ElementsRecorded": "XYZF"}, "times",
     r"variable 'GeomagneticFieldX': expected a time variable"),
])
def test_an_imagcdf_that_lies_is_refused(tmp_path, attrs, drop, message):
    t = np.datetime64("2021-01-01", "ns") + np.arange(5) * np.timedelta64(60, "s")
    v = {"GeomagneticVectorTimes": (33, t, {})}
    for c in "XYZF":
        v[f"GeomagneticField{c}"] = (45, np.arange(5.0) + 100, {"FILLVAL": [99999.0, "CDF_DOUBLE"]})
    if drop == "times":
        v.pop("GeomagneticVectorTimes")
    elif drop:
        v.pop(drop)
    p = _cdf(tmp_path / "lie.cdf", {"IagaCode": "ABC", **attrs}, v)
    with pytest.raises(InputError, match=message):
        read_geomag(p)
