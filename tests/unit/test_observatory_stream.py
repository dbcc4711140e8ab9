"""``fluxcal apply`` on IAGA-2002 in blocks (observatory.apply, io.iaga2002.IagaBlocks): the same bytes, summary and
refusals as the whole file at once, in memory bounded by the block."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from fluxcal.errors import InputError
from fluxcal.io.geomag import GeomagSeries
from fluxcal.io.iaga2002 import IagaBlocks, read_iaga2002, write_iaga2002
from fluxcal.observatory import apply as obs_apply
from fluxcal.observatory.apply import apply_adjusted_file
from tests.catalogue.harness import run_cli

DATA = Path(__file__).resolve().parents[1] / "data" / "observatory"
BOU = DATA / "usgs-bou"
BOU16 = DATA / "usgs-bou-2016"


def _series(n: int, step_s: float = 1.0, seed: int = 0, codes: str = "HEZF",
            start: str = "2020-12-31T23:58:00") -> GeomagSeries:
    """A variometer series over a year's end (the date and day of year change), missing values and a long gap."""
    rng = np.random.default_rng(seed)
    t = np.datetime64(start, "ns") + (np.arange(n) * step_s * 1e9).astype("timedelta64[ns]")
    base = {"H": 20800.0, "E": -80.0, "Z": 47000.0, "F": 52000.0}
    el = {c: np.round(base[c] + np.cumsum(rng.normal(0, 0.3, n)), 2) for c in codes}
    el[codes[0]][rng.choice(n, max(1, n // 50), replace=False)] = np.nan
    el[codes[-1]][n // 3:n // 3 + n // 10] = np.nan  # a gap of F across several blocks
    for c in codes[:3]:
        el[c][n // 2:n // 2 + 9] = np.nan  # a gap of the vector
    header = {"Format": "IAGA-2002", "Source of Data": "fluxcal test", "Station Name": "Nowhere",
              "IAGA Code": "NOW", "Geodetic Latitude": "40.0", "Geodetic Longitude": "255.0", "Elevation": "1600",
              "Reported": codes, "Sensor Orientation": "HDZF", "Digital Sampling": "0.1 second",
              "Data Interval Type": "1-second" if step_s == 1 else "1-minute", "Data Type": "variation"}
    return GeomagSeries(t, el, header, ("a comment line",), tuple(codes))


def _vario(tmp: Path, n: int, name: str = "vario.sec", **kw) -> Path:
    p = tmp / name
    write_iaga2002(p, _series(n, **kw))
    return p


def _adjusted(tmp: Path, t0: np.datetime64 | None = None, t1: np.datetime64 | None = None,
              t2: np.datetime64 | None = None) -> Path:
    """ADJUSTED.json with a covariance; with times, a schedule of two matrices [t0, t1), [t1, t2) and a gap after."""
    m = np.eye(4)
    m[0, :] = [0.99, -0.15, 0.02, -1200.0]
    m[1, 3] = 3.0
    cov = np.diag(np.linspace(1e-12, 1e-10, 12))
    cov[3, 3] = cov[7, 7] = cov[11, 11] = 0.04
    cov[0, 3] = cov[3, 0] = 1e-7
    doc = {"kind": "observatory-adjusted", "fluxcal_version": "test", "instrument": "NOW", "matrix": m.tolist(),
           "pier_correction": 1.5, "covariance": cov.tolist()}
    if t0 is not None:
        b = m.copy()
        b[2, 3] = 7.25
        iso = [str(t)[:23] + "Z" for t in (t0, t1, t2)]
        doc["schedule"] = [
            {"starttime": iso[0], "endtime": iso[1], "matrix": m.tolist(), "pier_correction": 1.5,
             "covariance": cov.tolist()},
            {"starttime": iso[1], "endtime": iso[2], "matrix": b.tolist(), "pier_correction": -2.0,
             "covariance": (cov * 4.0).tolist()},
            {"starttime": iso[2], "endtime": None, "matrix": None}]
    p = tmp / "ADJUSTED.json"
    p.write_text(json.dumps(doc))
    return p


def _both(vario: Path, cal: Path, tmp: Path, block_rows: int, suffix: str = ".sec") -> tuple[dict, dict]:
    """Apply in blocks and whole; assert identical bytes and summaries (but the output names)."""
    whole, blocks = tmp / f"whole{suffix}", tmp / f"blocks{suffix}"
    for p in (whole, blocks):
        p.unlink(missing_ok=True)
    a = apply_adjusted_file(vario, cal, whole, "9.9", block_rows=0)
    b = apply_adjusted_file(vario, cal, blocks, "9.9", block_rows=block_rows)
    assert whole.read_bytes() == blocks.read_bytes()
    assert {**a, "output": ""} == {**b, "output": ""}
    return a, b


@pytest.mark.parametrize("block_rows", [1, 7, 64, 1000, 5000])
def test_second_file_blocks_equal_whole(tmp_path, block_rows):
    """1 s data over a year's end with missing values and gaps (block boundaries inside them), the last block
    short; a USGS state without covariance (the header written first)."""
    vario = _vario(tmp_path, 2003)
    a, _ = _both(vario, BOU / "adjbou_state_.json", tmp_path, block_rows)
    assert a["records"] == 2003 and a["missing"]["X"] > 40 and a["missing"]["F"] >= 200


def test_minute_file_with_covariance_and_schedule(tmp_path):
    """A schedule of two matrices with their covariances and an interval with none (samples outside): the same
    bytes, the same outside count and the same median 1-sigma (its number is in the header's note)."""
    s = _series(3000, step_s=60.0, seed=3)
    vario = tmp_path / "vario.min"
    write_iaga2002(vario, s)
    cal = _adjusted(tmp_path, s.time[100], s.time[1700], s.time[2950])
    for block_rows in (1, 13, 256, 2999, 3000, 4096):
        a, _ = _both(vario, cal, tmp_path, block_rows, ".min")
    assert a["outside_schedule"] == 150 and set(a["sigma_nT"]) == {"X", "Y", "Z"}
    whole = read_iaga2002(tmp_path / "whole.min")
    assert any("Median 1-sigma" in c for c in whole.comments)


def test_covariance_without_schedule_every_sample(tmp_path):
    vario = _vario(tmp_path, 1501, seed=5)
    a, _ = _both(vario, _adjusted(tmp_path), tmp_path, 100)
    assert a["outside_schedule"] == 0 and all(v is not None for v in a["sigma_nT"].values())


def test_horizontal_state_on_usgs_files(tmp_path):
    """USGS's reverse-polarity 3x3 state on BOU's variation minutes (H, E only; the file's own column order) and
    the HEZ state on the 2016 head file: blocks equal whole."""
    for block_rows in (1, 50, 777):
        _both(BOU / "BOU202005vmin.min", BOU / "adjbou_state_HE_.json", tmp_path, block_rows, ".min")
        _both(BOU16 / "BOU201601vmin_head.min", BOU / "adjbou_state_.json", tmp_path, block_rows, ".min")
    s = _series(900, codes="HEZF", seed=9)
    write_iaga2002(tmp_path / "hez.sec", s)
    _both(tmp_path / "hez.sec", BOU / "adjbou_state_HE_.json", tmp_path, 64)


def test_other_spacing_blank_lines_and_crlf(tmp_path):
    """A file the fixed-width reader does not take (single spaces, blank lines, CR LF line ends): every block
    goes through the tokenizer and gives the same values, bytes and line numbers."""
    vario = _vario(tmp_path, 600, seed=2)
    lines = vario.read_bytes().split(b"\n")
    start = next(i for i, ln in enumerate(lines) if ln.startswith(b"DATE")) + 1
    body = [b" ".join(ln.split()) for ln in lines[start:]]
    body[40:40] = [b"", b"   "]  # blank lines inside a block
    body[301:301] = [b""]
    odd = tmp_path / "odd.sec"
    odd.write_bytes(b"\r\n".join(lines[:start] + body))
    for block_rows in (1, 41, 42, 300):
        _both(odd, BOU / "adjbou_state_.json", tmp_path, block_rows)
    bad = tmp_path / "odd_bad.sec"
    body[500] = body[500].replace(b".", b",", 1)
    bad.write_bytes(b"\r\n".join(lines[:start] + body))
    with pytest.raises(InputError) as whole:
        read_iaga2002(bad)
    with pytest.raises(InputError) as blocks, IagaBlocks(bad, 37) as r:
        list(r)
    assert str(blocks.value) == str(whole.value) and "line" in str(whole.value)


def test_blocks_concatenate_to_the_whole_series(tmp_path):
    vario = _vario(tmp_path, 1234)
    whole = read_iaga2002(vario)
    with IagaBlocks(vario, 100) as r:
        parts = list(r)
        assert r.head.layout == whole.layout and r.head.header == whole.header and r.head.time.size == 0
    assert [p.time.size for p in parts] == [100] * 12 + [34]
    np.testing.assert_array_equal(np.concatenate([p.time for p in parts]), whole.time)
    for k, v in whole.elements.items():
        np.testing.assert_array_equal(np.concatenate([p.elements[k] for p in parts]), v)


def _corrupt(path: Path, row: int, field: str, new: bytes) -> tuple[Path, int]:
    """A copy of ``path`` with data row ``row`` (0-based) changed: its TIME's first ':' or its last value's
    decimal point replaced by ``new``; and that row's line number."""
    lines = path.read_bytes().split(b"\n")
    start = next(i for i, ln in enumerate(lines) if ln.startswith(b"DATE")) + 1
    ln = lines[start + row]
    at = ln.index(b":") if field == "TIME" else ln.rindex(b".")
    lines[start + row] = ln[:at] + new + ln[at + 1:]
    out = path.with_name("bad_" + path.name)
    out.write_bytes(b"\n".join(lines))
    return out, start + row + 1


@pytest.mark.parametrize(("field", "new", "what"), [
    ("value", b"x", "a decimal number"),
    ("TIME", b"-", "a time hh:mm:ss.sss"),
])
def test_a_bad_row_in_a_later_block_is_the_same_refusal_and_no_output(tmp_path, field, new, what):
    """A bad field in block 7 of 64-row blocks: the same one-line refusal (file, line, column) as when the file is
    read whole, and no output file (nor a temporary) left; with and without the spooled header."""
    bad, line = _corrupt(_vario(tmp_path, 1000), 7 * 64 + 5, field, new)
    with pytest.raises(InputError) as whole:
        read_iaga2002(bad)
    assert what in str(whole.value) and f"line {line}," in str(whole.value)
    for cal in (BOU / "adjbou_state_.json", _adjusted(tmp_path)):
        out = tmp_path / "out" / "adj.sec"
        out.parent.mkdir(exist_ok=True)
        with pytest.raises(InputError) as blocks:
            apply_adjusted_file(bad, cal, out, "9.9", block_rows=64)
        assert str(blocks.value) == str(whole.value)
        assert list(out.parent.iterdir()) == []


def test_times_not_increasing_across_a_block_boundary(tmp_path):
    s = _series(300)
    t = s.time.copy()
    t[128] = t[127]  # the first row of the third 64-row block repeats the last of the second
    vario = tmp_path / "rep.sec"
    write_iaga2002(vario, GeomagSeries(t, s.elements, s.header, s.comments, s.layout))
    with pytest.raises(InputError) as whole:
        read_iaga2002(vario)
    with pytest.raises(InputError) as blocks:
        apply_adjusted_file(vario, BOU / "adjbou_state_.json", tmp_path / "o.sec", "9.9", block_rows=64)
    assert str(blocks.value) == str(whole.value) and "strictly increasing" in str(whole.value)
    assert not (tmp_path / "o.sec").exists()


def test_the_data_fault_before_a_missing_element_as_whole(tmp_path):
    """A file of H, E only with a bad row in a later block and a HEZ state: both paths name the bad row (the data are
    read before the matrix's elements are looked for)."""
    s = _series(400, codes="HEF")
    write_iaga2002(tmp_path / "he.sec", s)
    bad, line = _corrupt(tmp_path / "he.sec", 300, "value", b"x")
    msgs = []
    for block_rows in (0, 50):
        with pytest.raises(InputError) as exc:
            apply_adjusted_file(bad, BOU / "adjbou_state_.json", tmp_path / "o.sec", "9.9", block_rows=block_rows)
        msgs.append(str(exc.value))
    assert msgs[0] == msgs[1] and f"line {line}," in msgs[0]
    with pytest.raises(InputError, match="expected variometer elements H, E, Z"):
        apply_adjusted_file(tmp_path / "he.sec", BOU / "adjbou_state_.json", tmp_path / "o.sec", "9.9", block_rows=50)


def test_a_value_too_wide_to_write_is_refused_after_the_data(tmp_path):
    """An adjusted value that does not fit the format's ten columns: the same refusal as whole, no output."""
    s = _series(300)
    s.elements["H"][250], s.elements["E"][250] = -88_000.0, 85_000.0  # X = 0.99 H - 0.15 E + ... < -1e5
    write_iaga2002(tmp_path / "wide.sec", s)
    msgs = []
    for block_rows in (0, 64):
        with pytest.raises(InputError) as exc:
            apply_adjusted_file(tmp_path / "wide.sec", _adjusted(tmp_path), tmp_path / "o.sec", "9.9",
                                block_rows=block_rows)
        msgs.append(str(exc.value))
    assert msgs[0] == msgs[1] and "10 columns" in msgs[0]
    assert not (tmp_path / "o.sec").exists()


def test_cli_bad_row_beyond_the_first_default_block(tmp_path):
    """``fluxcal apply`` (default block, 2^16 lines) on 70,000 rows with a bad value at row 69,000: exit 2, one line
    naming the file and line, no output."""
    bad, line = _corrupt(_vario(tmp_path, 70_000), 69_000, "value", b"x")
    out = tmp_path / "adj.sec"
    res = run_cli(["apply", bad, "--calibration", BOU / "adjbou_state_.json", "--out", out])
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.code == 2 and len(lines) == 1 and f"line {line}," in lines[0] and bad.name in lines[0]
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["bad_vario.sec", "vario.sec"]


@pytest.mark.parametrize("seed", range(6))
def test_spooled_median_is_nanmedian(tmp_path, monkeypatch, seed):
    """The radix selection from a spool file gives numpy's median bit for bit (odd and even counts, ties, a tiny
    budget that forces every 16-bit pass)."""
    rng = np.random.default_rng(seed)
    monkeypatch.setattr(obs_apply, "_SELECT_BUDGET", [1, 3, 50, 1 << 20, 2, 7][seed])
    for n in (1, 2, 3, 10, 599, 600, 1001, 4000):
        v = rng.gamma(2.0, 0.1, n)
        if seed % 2:
            v = np.round(v, 2)  # many ties
        if seed == 4:
            v[:] = 0.125  # all equal
        with open(tmp_path / "spool", "w+b") as fh:
            fh.write(v.tobytes())
            got = obs_apply._spooled_median(fh, n)
        with_nan = np.concatenate([v, [np.nan] * (n % 3)])
        assert got == float(np.nanmedian(with_nan)), (n, seed)


_CHILD = textwrap.dedent("""
    import sys
    from fluxcal.observatory.apply import apply_adjusted_file
    apply_adjusted_file(sys.argv[1], sys.argv[2], sys.argv[3], "9.9", block_rows=int(sys.argv[4]))
    print(next(ln.split()[1] for ln in open("/proc/self/status") if ln.startswith("VmHWM")))
""")


def _peak_kb(vario: Path, cal: Path, out: Path, block_rows: int) -> int:
    out.unlink(missing_ok=True)
    res = subprocess.run([sys.executable, "-c", _CHILD, str(vario), str(cal), str(out), str(block_rows)],
                         capture_output=True, text=True, check=True)
    return int(res.stdout.split()[-1])


def test_peak_rss_flat_in_the_file_size(tmp_path):
    """Peak RSS of a fresh process applying 2e4 and 2e5 rows in blocks of 2^12, less the same process on 10 rows:
    the growth stays far below the 10x of the sizes (the whole file at once grows with it), with a covariance (the
    rows and sigmas spooled) and without. Measured: +1.1/+1.0 MB (USGS state), +1.5/+2.8 MB (covariance: the
    median's selection passes hold ~2 MB from 2^16 values on), the whole file +5.2/+58.9 MB."""
    files = {n: _vario(tmp_path, n, f"v{n}.sec", seed=1) for n in (10, 20_000, 200_000)}
    for cal in (BOU / "adjbou_state_.json", _adjusted(tmp_path)):
        peaks = {n: min(_peak_kb(p, cal, tmp_path / "o.sec", 1 << 12) for _ in range(2)) for n, p in files.items()}
        base = peaks[10]
        small, big = peaks[20_000] - base, peaks[200_000] - base
        assert big <= 3.0 * max(small, 2048), (cal.name, peaks)
    whole = {n: _peak_kb(p, BOU / "adjbou_state_.json", tmp_path / "o.sec", 0) for n, p in files.items()}
    assert whole[200_000] - whole[10] > 4 * max(whole[20_000] - whole[10], 2048), whole  # the test can fail


def test_header_only_and_trailing_blank_lines(tmp_path):
    """No data rows: the same refusal and no output; blank lines after the last row (a last block of blanks
    only): the same bytes."""
    vario = _vario(tmp_path, 300)
    raw = vario.read_bytes()
    head = raw[:raw.index(b"\n", raw.index(b"DATE")) + 1]
    (tmp_path / "head.sec").write_bytes(head + b"\n  \n")
    msgs = []
    for block_rows in (0, 2):
        with pytest.raises(InputError) as exc:
            apply_adjusted_file(tmp_path / "head.sec", BOU / "adjbou_state_.json", tmp_path / "o.sec", "9.9",
                                block_rows=block_rows)
        msgs.append(str(exc.value))
    assert msgs[0] == msgs[1] and "data rows after the column line" in msgs[0]
    assert not (tmp_path / "o.sec").exists()
    (tmp_path / "tail.sec").write_bytes(raw + b"\n\n   \n\n")
    for block_rows in (3, 300, 301):
        _both(tmp_path / "tail.sec", BOU / "adjbou_state_.json", tmp_path, block_rows)


def test_leap_second_row_in_a_later_block(tmp_path):
    """2016-12-31 23:59:60 (a day that ends with a leap second) first in the third 50-row block: written back as
    read."""
    s = _series(200, start="2016-12-31T23:58:20")
    vario = tmp_path / "leap.sec"
    write_iaga2002(vario, s)
    text = vario.read_bytes()
    rows = text.split(b"\n")
    start = next(i for i, ln in enumerate(rows) if ln.startswith(b"DATE")) + 1
    # 23:59:60 inserted after 23:59:59 (data row 100), the last row dropped
    at = next(i for i in range(start, len(rows)) if rows[i].startswith(b"2016-12-31 23:59:59"))
    leap = rows[at].replace(b"23:59:59.000", b"23:59:60.000")
    (tmp_path / "leap2.sec").write_bytes(b"\n".join([*rows[:at + 1], leap, *rows[at + 1:-2]]) + b"\n")
    _both(tmp_path / "leap2.sec", BOU / "adjbou_state_.json", tmp_path, 50)
    assert b"2016-12-31 23:59:60.000" in (tmp_path / "blocks.sec").read_bytes()


# ------------------------------------------------------------------------------------------------ ImagCDF


def _imagcdf(tmp: Path, n: int, name: str = "vario.cdf", compression: int | None = None, **kw) -> Path:
    from fluxcal.io.imagcdf import write_imagcdf

    p = tmp / name
    write_imagcdf(p, _series(n, **kw), compression=compression)
    return p


@pytest.mark.parametrize("block_rows", [1, 7, 64, 5000])
def test_imagcdf_blocks_equal_whole(tmp_path, block_rows):
    """ImagCDF in and out (F on GeomagneticScalarTimes holding the vector's times): the same bytes and summary, with
    a USGS state, a covariance, a schedule with an uncovered interval, and a horizontal state."""
    from fluxcal.io.imagcdf import ImagcdfBlocks

    vario = _imagcdf(tmp_path, 2003)
    with ImagcdfBlocks.open(vario, block_rows) as r:  # the block reader takes it
        assert r.records == 2003
    s = _series(2003)
    for cal in (BOU / "adjbou_state_.json", _adjusted(tmp_path), BOU / "adjbou_state_HE_.json",
                _adjusted(tmp_path, s.time[10], s.time[900], s.time[1990])):
        a, _ = _both(vario, cal, tmp_path, block_rows, ".cdf")
    assert a["outside_schedule"] == 10 + 13 and a["sigma_nT"]["X"] is not None


def test_imagcdf_blocks_concatenate_to_read_imagcdf(tmp_path):
    from fluxcal.io.imagcdf import ImagcdfBlocks, read_imagcdf

    vario = _imagcdf(tmp_path, 1234, seed=4)
    whole = read_imagcdf(vario)
    with ImagcdfBlocks.open(vario, 100) as r:
        parts = list(r)
        assert r.head.header == whole.header and r.head.layout == whole.layout
    np.testing.assert_array_equal(np.concatenate([p.time for p in parts]), whole.time)
    for k, v in whole.elements.items():
        np.testing.assert_array_equal(np.concatenate([p.elements[k] for p in parts]), v)


def test_imagcdf_the_whole_file_where_blocks_do_not_serve(tmp_path):
    """A compressed ImagCDF and one with F on times of its own are read whole (the block reader declines):
    the same results as block_rows=0."""
    from fluxcal.io.imagcdf import ImagcdfBlocks, write_imagcdf

    packed = _imagcdf(tmp_path, 500, "packed.cdf", compression=6)
    s = _series(500)
    own = GeomagSeries(s.time, {**s.elements, "F": s.elements["F"][::2]}, s.header, s.comments, s.layout,
                       scalar_time=s.time[::2])
    write_imagcdf(tmp_path / "own.cdf", own)
    for p in (packed, tmp_path / "own.cdf"):
        assert ImagcdfBlocks.open(p, 64) is None
        _both(p, BOU / "adjbou_state_.json", tmp_path, 64, ".cdf")


def test_imagcdf_times_not_increasing_in_a_later_block(tmp_path):
    from fluxcal.io.imagcdf import read_imagcdf, write_imagcdf

    s = _series(300)
    t = s.time.copy()
    t[200] = t[150]
    write_imagcdf(tmp_path / "rep.cdf", GeomagSeries(t, s.elements, s.header, s.comments, s.layout))
    with pytest.raises(InputError) as whole:
        read_imagcdf(tmp_path / "rep.cdf")
    for cal in (BOU / "adjbou_state_.json", _adjusted(tmp_path)):
        with pytest.raises(InputError) as blocks:
            apply_adjusted_file(tmp_path / "rep.cdf", cal, tmp_path / "o.cdf", "9.9", block_rows=64)
        assert str(blocks.value) == str(whole.value) and "record 200" in str(whole.value)
        assert not (tmp_path / "o.cdf").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ADJUSTED.json", "rep.cdf"]


def test_imagcdf_peak_rss_flat_in_the_file_size(tmp_path):
    """As for IAGA-2002: 2e4 and 2e5 records in blocks of 2^12, less a 10-record baseline, against the whole file."""
    files = {n: _imagcdf(tmp_path, n, f"v{n}.cdf", seed=1) for n in (10, 20_000, 200_000)}
    for cal in (BOU / "adjbou_state_.json", _adjusted(tmp_path)):
        peaks = {n: min(_peak_kb(p, cal, tmp_path / "o.cdf", 1 << 12) for _ in range(2)) for n, p in files.items()}
        small, big = peaks[20_000] - peaks[10], peaks[200_000] - peaks[10]
        assert big <= 3.0 * max(small, 2048), (cal.name, peaks)
    whole = {n: _peak_kb(p, BOU / "adjbou_state_.json", tmp_path / "o.cdf", 0) for n, p in files.items()}
    assert whole[200_000] - whole[10] > 4 * max(whole[20_000] - whole[10], 2048), whole


def test_iaga_to_imagcdf_blocks_equal_whole(tmp_path):
    """IAGA-2002 in, ImagCDF out (the attributes from the IAGA-2002 header, 'adjusted' as PublicationLevel 2): the
    same bytes in blocks; a bad row in a later block refused as whole, no output."""
    vario = _vario(tmp_path, 1500, seed=6)
    for cal in (BOU / "adjbou_state_.json", _adjusted(tmp_path)):
        for block_rows in (1, 100, 2000):
            _both(vario, cal, tmp_path, block_rows, ".cdf")
    bad, line = _corrupt(vario, 1200, "value", b"x")
    with pytest.raises(InputError) as exc:
        apply_adjusted_file(bad, BOU / "adjbou_state_.json", tmp_path / "o.cdf", "9.9", block_rows=100)
    assert f"line {line}," in str(exc.value) and not (tmp_path / "o.cdf").exists()


@pytest.mark.parametrize("step_s", [1.0, 60.0])
def test_imagcdf_to_iaga_blocks_equal_whole(tmp_path, step_s):
    """ImagCDF in, IAGA-2002 out: the header from the global attributes, its Data Interval Type from the median
    sample interval (selected from the spooled intervals): the same bytes in blocks, with and without a
    covariance, with odd and even record counts."""
    for n in (1501, 1502):
        vario = _imagcdf(tmp_path, n, f"v{n}.cdf", step_s=step_s, seed=8)
        for cal in (BOU / "adjbou_state_.json", _adjusted(tmp_path)):
            for block_rows in (1, 100, 2000):
                _both(vario, cal, tmp_path, block_rows, ".min")
        want = "1-second" if step_s == 1 else "1-minute"
        assert read_iaga2002(tmp_path / "blocks.min").header["Data Interval Type"] == want
