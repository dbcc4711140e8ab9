"""UTC with leap seconds through TT2000 (issue 21 item 3): fluxcal.io.tt2000 against cdflib's own
per-element routines (compute_tt2000 / encode_tt2000 / breakdown_tt2000, an independent computation) and
its leap-second table, and the readers and writers that use it."""

from __future__ import annotations

import datetime as dt
import itertools
from pathlib import Path

import cdflib
import numpy as np
import pytest

from fluxcal.errors import InputError
from fluxcal.io.tables import parse_times
from fluxcal.io.tt2000 import (
    TimeError,
    datetime64_to_tt2000,
    leap_second_days,
    parse_iso,
    parse_iso_array,
    tt2000_to_datetime64,
    tt2000_to_iso,
)

SEC = 1_000_000_000


def _tt(*c: int) -> int:
    """cdflib's TT2000 of UTC components (year, month, day, hour, minute, second, ms, us, ns)."""
    return int(cdflib.cdfepoch.compute_tt2000(list(c) + [0] * (9 - len(c))))


def _table_leap_days() -> list[str]:
    """The days before each 1-s step of cdflib's leap-second table (LTS) since 1972."""
    out = []
    rows = cdflib.cdfepoch.LTS
    for prev, row in itertools.pairwise(rows):
        if row[0] >= 1972 and row[3] - prev[3] == 1.0:
            out.append((dt.date(row[0], row[1], row[2]) - dt.timedelta(days=1)).isoformat())
    return out


def test_leap_second_days_are_cdflibs_table():
    days = leap_second_days(1972, 2030)
    assert days == _table_leap_days()
    assert len(days) == 27 and "2008-12-31" in days and "2016-12-31" in days


def _texts_and_tt(day: str) -> tuple[list[str], np.ndarray]:
    """23:59:58.000 to 00:00:01.875 every 0.125 s across the leap second at the end of ``day``: the UTC
    text built by hand (second 60 included) and cdflib's compute_tt2000 of the same components."""
    y, m, d = (int(x) for x in day.split("-"))
    nxt = dt.date(y, m, d) + dt.timedelta(days=1)
    texts, tt = [], []
    for k in range(40):
        sec, ms = divmod(k * 125, 1000)
        if sec < 3:
            comp, text = (y, m, d, 23, 59, 58 + sec, ms), f"{day}T23:59:{58 + sec}.{ms:03d}000000"
        else:
            comp, text = (nxt.year, nxt.month, nxt.day, 0, 0, sec - 3, ms), f"{nxt}T00:00:0{sec - 3}.{ms:03d}000000"
        texts.append(text)
        tt.append(_tt(*comp))
    return texts, np.array(tt, np.int64)


@pytest.mark.parametrize("day", _table_leap_days())
def test_every_leap_second_as_cdflib_computes_it(day):
    """Across each leap second the ISO text of cdflib's TT2000 is the text it was computed from (:60
    included), parse_iso gives the same TT2000 back, UTC ns never decrease and are exact outside."""
    texts, tt = _texts_and_tt(day)
    assert (np.diff(tt) == 125_000_000).all()  # the reference itself: 5 s of SI time, one of them :60
    inside = np.array([":60." in w for w in texts])
    assert inside.sum() == 8
    assert tt2000_to_iso(tt).tolist() == texts
    assert tt2000_to_iso(tt, unit="ms").tolist() == [w[:23] for w in texts]
    assert [parse_iso(w + "Z")[1] for w in texts if ":60." in w] == tt[inside].tolist()
    ns = tt2000_to_datetime64(tt).astype(np.int64)
    assert (np.diff(ns) >= 0).all()
    exact = np.array([np.datetime64(w, "ns") for w, i in zip(texts, inside, strict=True) if not i]).astype(np.int64)
    assert (ns[~inside] == exact).all()
    assert (datetime64_to_tt2000(ns[~inside].astype("datetime64[ns]")) == tt[~inside]).all()
    end = np.datetime64(f"{day}T23:59:59.999999999", "ns").astype(np.int64)
    assert (ns[inside] == end).all()  # inside: the day's last ns


def test_iso_text_is_cdflibs_encoding_since_1973():
    """cdflib's encode_tt2000 agrees wherever it is right (it misplaces 1972-06-30's leap second)."""
    for day in _table_leap_days()[1:]:
        _, tt = _texts_and_tt(day)
        assert tt2000_to_iso(tt).tolist() == [str(cdflib.cdfepoch.encode_tt2000(int(v))) for v in tt]


def test_parse_leap_second_equals_cdflib():
    ns, tt = parse_iso("2016-12-31T23:59:60.5Z")
    assert tt == _tt(2016, 12, 31, 23, 59, 60, 500)
    assert ns == np.datetime64("2016-12-31T23:59:59.999999999", "ns").astype(np.int64)
    # the same instant written with an offset (the leap second falls at 18:59:60 in UTC-5)
    assert parse_iso("2016-12-31T18:59:60.5-05:00") == (ns, tt)
    assert parse_iso("2009-01-01T08:59:60.25+09:00")[1] == _tt(2008, 12, 31, 23, 59, 60, 250)


@pytest.mark.parametrize("text", ["2016-12-30T23:59:60Z", "2016-12-31T23:58:60Z", "2016-12-31T23:59:60+01:00",
                                  "2017-06-30T23:59:60Z", "2016-12-31T23:59:61Z"])
def test_second_60_without_a_leap_second_refused(text):
    with pytest.raises(TimeError):
        parse_iso(text)


@pytest.mark.parametrize("text", ["2007-12-31T19:00:20-05:00", "2008-01-01T05:30:20+05:30", "2008-01-01T00:00:20+00:00",
                                  "2007-12-31T12:00:20-1200", "2008-01-01T14:00:20+14", "2008-01-01 00:00:20Z"])
def test_offsets_converted_as_python_does(text):
    """Every spelling of 2008-01-01T00:00:20Z; Python's datetime.fromisoformat is the independent reference."""
    ns, tt = parse_iso(text)
    assert tt is None
    ref = dt.datetime.fromisoformat(text.replace("Z", "+00:00")).astimezone(dt.UTC)
    assert ref == dt.datetime(2008, 1, 1, 0, 0, 20, tzinfo=dt.UTC)
    assert ns == np.datetime64("2008-01-01T00:00:20", "ns").astype(np.int64)
    assert int(datetime64_to_tt2000(np.array([ns], "datetime64[ns]"))[0]) == _tt(2008, 1, 1, 0, 0, 20)


@pytest.mark.parametrize("text", ["2008-01-01T00:00:00+25:00", "2008-01-01T00:00:00-05:60", "2008-01-01T00:00:00+5",
                                  "2008-01-01T00:00:00+05:00:00", "2008-01-01T00:00:00 UTC",
                                  "2008-01-01T00:00:00+18:01"])
def test_malformed_offsets_refused(text):
    with pytest.raises(TimeError, match=r"offset|ISO 8601"):
        parse_iso(text)


@pytest.mark.parametrize("text, ok", [("2261-12-31T23:59:59Z", True), ("2262-01-01T00:00:00Z", False),
                                      ("2300-01-01T00:00:00Z", False), ("1678-01-01T00:00:00Z", True),
                                      ("1677-12-31T23:59:59Z", False), ("1677-12-31T23:00:00-02:00", True),
                                      ("2261-12-31T23:00:00-02:00", False), ("3000-01-01", False)])
def test_year_span_by_the_utc_year(text, ok):
    """The span is that of UTC ns (1678-2261), judged after the offset; nothing wraps (numpy would)."""
    if ok:
        ns, _ = parse_iso(text)
        ref = dt.datetime.fromisoformat(text.replace("Z", "+00:00"))
        ref = ref.astimezone(dt.UTC) if ref.tzinfo else ref.replace(tzinfo=dt.UTC)
        assert np.datetime64(ns, "ns").astype("datetime64[Y]").astype(int) + 1970 == ref.year
    else:
        with pytest.raises(TimeError, match="between 1678 and 2261"):
            parse_iso(text)


@pytest.mark.parametrize("year", [2262, 2270, 2291])
def test_tt2000_past_2261_refused_not_wrapped(year):
    """A TT2000 epoch after 2261 would wrap to 1706 in UTC ns: refused before any arithmetic."""
    v = _tt(year, 6, 1)
    with pytest.raises(TimeError, match="between 1708 and 2261") as exc:
        tt2000_to_datetime64(np.array([_tt(2020, 1, 1), v], np.int64))
    assert exc.value.index == 1 and str(year) in exc.value.shown


def test_before_tt2000_span_refused():
    with pytest.raises(TimeError, match="1708"):
        datetime64_to_tt2000(np.array(["1700-01-01T00:00:00"], "datetime64[ns]"))
    with pytest.raises(TimeError, match="1708"):
        tt2000_to_datetime64(np.array([np.iinfo(np.int64).min + 1], np.int64))  # CDF's pad value


def test_parse_iso_array_and_tables_parse_times():
    raw = ["2016-12-31T23:59:59.5Z", "2016-12-31T23:59:60Z", "2016-12-31T23:59:60.5Z", "2016-12-31T19:00:00-05:00"]
    ns, tt = parse_iso_array(raw)
    assert tt is not None
    assert tt.tolist() == [_tt(2016, 12, 31, 23, 59, 59, 500), _tt(2016, 12, 31, 23, 59, 60),
                           _tt(2016, 12, 31, 23, 59, 60, 500), _tt(2017, 1, 1)]
    assert (np.diff(tt) > 0).all() and (np.diff(ns) >= 0).all()
    assert (parse_times(raw).astype(np.int64) == ns).all()
    plain = parse_times(["2008-01-01T00:00:00Z", "2008-01-01T00:00:01"])
    assert np.diff(plain.astype(np.int64)).tolist() == [SEC]
    with pytest.raises(InputError, match=r"f\.csv: line 3, column 'utc'.*leap second"):
        parse_times(["2016-12-31T23:59:59Z", "2016-12-30T23:59:60Z"], "f.csv", "utc")
    with pytest.raises(InputError, match="between 1678 and 2261"):
        parse_times(["2008-01-01T00:00:00Z", "2300-01-01T00:00:00Z"], "f.csv")


def test_documents_parse_time_offsets_and_span():
    from fluxcal.calibration.documents import parse_time

    assert parse_time("2007-12-31T19:00:20-05:00", "X.json", "valid_from") == parse_time("2008-01-01T00:00:20Z",
                                                                                         "X.json", "valid_from")
    assert parse_time("2016-12-31T23:59:60Z", "X.json", "valid_to") == np.datetime64(
        "2016-12-31T23:59:59.999999999", "ns").astype(np.int64)
    for bad, what in (("2300-01-01T00:00:00Z", "between 1678 and 2261"), ("2008-01-01T00:00:00+24:00", "offset"),
                      ("2008-12-30T23:59:60Z", "leap second")):
        with pytest.raises(InputError, match=what):
            parse_time(bad, "X.json", "valid_from")


# --------------------------------------------------------------------------- readers and writers


def _l0_cdf(path: Path, tt: np.ndarray, digits: np.ndarray) -> Path:
    C = cdflib.cdfwrite.CDF
    c = C(str(path), cdf_spec={"Majority": "Row_major", "Compressed": False, "rDim_sizes": []})
    c.write_globalattrs({"Logical_source": {0: "selene_lmag_l0"}})
    for name, dtype, dims, data in (("Epoch", C.CDF_TIME_TT2000, [], tt), ("digits", C.CDF_INT4, [3], digits),
                                    ("range", C.CDF_INT1, [], np.zeros(tt.size, np.int8))):
        c.write_var({"Variable": name, "Var_Type": "zVariable", "Data_Type": dtype, "Num_Elements": 1,
                     "Rec_Vary": True, "Dim_Sizes": dims, "Compress": 0, "Sparse": "no_sparse"}, {}, data)
    c.close()
    return path


def _leap_l0(n: int = 96) -> tuple[np.ndarray, np.ndarray]:
    tt = _tt(2008, 12, 31, 23, 59, 59) + np.arange(n, dtype=np.int64) * 31_250_000  # 32 Hz, 1 s of :60
    dig = np.column_stack([1000 + np.arange(n), -2000 + np.arange(n), 3000 - np.arange(n)]).astype(np.int32)
    return tt, dig


@pytest.mark.parametrize("chunk", [7, 1 << 18])
def test_l0_cdf_across_leap_second_read_exactly(tmp_path, chunk):
    from fluxcal.pipeline.readers import iter_l0

    tt, dig = _leap_l0()
    chunks = list(iter_l0(_l0_cdf(tmp_path / "l0.cdf", tt, dig), chunk))
    got = np.concatenate([c.epoch_tt2000 for c in chunks])
    assert (got == tt).all()
    assert (np.concatenate([c.digits for c in chunks]) == dig).all()


def test_l0_csv_with_leap_second_equals_cdf(tmp_path):
    """The same records as CSV text (cdflib's encoding, :60 included) and as CDF give the same epochs."""
    from fluxcal.pipeline.readers import iter_l0

    tt, dig = _leap_l0()
    rows = [f"{cdflib.cdfepoch.encode_tt2000(int(v))}Z,0,{a},{b},{c}" for v, (a, b, c) in zip(tt, dig, strict=True)]
    p = tmp_path / "l0.csv"
    p.write_text("time,range,mx,my,mz\n" + "\n".join(rows) + "\n")
    for chunk in (5, 64, 1 << 18):
        chunks = list(iter_l0(p, chunk))
        got = np.concatenate([c.epoch_tt2000 if c.epoch_tt2000 is not None
                              else datetime64_to_tt2000(c.time_ns.astype("datetime64[ns]")) for c in chunks])
        assert (got == tt).all(), chunk


def test_l0_csv_leap_out_of_order_refused(tmp_path):
    from fluxcal.pipeline.readers import iter_l0

    p = tmp_path / "l0.csv"
    p.write_text("time,range,mx,my,mz\n2016-12-31T23:59:60.5Z,0,1,2,3\n2016-12-31T23:59:60.25Z,0,1,2,3\n")
    with pytest.raises(InputError, match=r"line 3, column 'time'.*23:59:60\.25.*after.*23:59:60\.5"):
        list(iter_l0(p))


def test_writers_keep_the_leap_second(tmp_path):
    """apply of the leap-second L0 CDF: the L1 CDF's Epoch and the NetCDF's epoch_tt2000 equal the input's
    (the NetCDF's UTC ``time`` holds the leap second's 32 samples at the day's last ns), the CSV's text is
    cdflib's."""
    import h5netcdf

    from fluxcal.pipeline.run import apply_file
    from tests.strategies_pipeline import calibration

    tt, dig = _leap_l0()
    l0 = _l0_cdf(tmp_path / "l0.cdf", tt, dig)
    apply_file(l0, tmp_path / "l1.cdf", [calibration()])
    apply_file(l0, tmp_path / "l1.csv", [calibration()])
    apply_file(l0, tmp_path / "l1.nc", [calibration()], chunk_size=7)
    epoch = np.asarray(cdflib.CDF(str(tmp_path / "l1.cdf")).varget("Epoch"), np.int64)
    assert (epoch == tt).all()
    with h5netcdf.File(tmp_path / "l1.nc", "r") as f:
        nc_tt, nc_utc = np.asarray(f["epoch_tt2000"][:]), np.asarray(f["time"][:])
        assert f["sigma_sensor"].dtype == np.float32 and f["b_sensor"].dtype == np.float64
    assert (nc_tt == tt).all() and (np.diff(nc_tt) > 0).all()
    last_ns = np.datetime64("2008-12-31T23:59:59.999999999", "ns").astype(np.int64)
    assert np.count_nonzero(nc_utc == last_ns) == 32 and (np.diff(nc_utc) >= 0).all()
    assert (nc_utc == tt2000_to_datetime64(tt).astype(np.int64)).all()
    times = [ln.split(",", 1)[0] for ln in (tmp_path / "l1.csv").read_text().splitlines()[1:]]
    assert times == [f"{cdflib.cdfepoch.encode_tt2000(int(v))}Z" for v in tt]
    assert sum(":60." in t for t in times) == 32


def test_leap_second_stand_in_round_trip():
    """The last ns of a leap-second day (what a leap second's sample becomes in UTC ns) goes back to
    23:59:60.000000000, one ns after 23:59:59.999999999 of TT2000; on other days it stays that ns."""
    leap = np.array(["2016-12-31T23:59:59.999999999", "2016-12-30T23:59:59.999999999"], "datetime64[ns]")
    tt = datetime64_to_tt2000(leap)
    assert tt[0] == _tt(2016, 12, 31, 23, 59, 60) and tt[1] == _tt(2016, 12, 30, 23, 59, 59, 999, 999, 999)
    assert tt2000_to_iso(tt).tolist() == ["2016-12-31T23:59:60.000000000", "2016-12-30T23:59:59.999999999"]


@pytest.mark.parametrize(("suffix", "variable"), [(".nc", "epoch_tt2000"), (".cdf", "Epoch")])
def test_a_time_tt2000_cannot_hold_is_refused_by_the_time_writers(tmp_path, suffix, variable):
    """An L0 CSV of 1700 (UTC, which fluxcal reads from 1678) cannot be written as TT2000 (from 1708): the L1
    CDF's Epoch and the NetCDF's epoch_tt2000 refuse it, naming the variable, and leave no output."""
    from fluxcal.pipeline.run import apply_file
    from tests.strategies_pipeline import calibration

    p = tmp_path / "l0.csv"
    p.write_text("time,range,mx,my,mz\n1700-06-01T00:00:00Z,0,1,2,3\n1700-06-01T00:00:01Z,0,1,2,3\n")
    out = tmp_path / f"l1{suffix}"
    with pytest.raises(InputError, match=rf"variable '{variable}'.*1708"):
        apply_file(p, out, [calibration()])
    assert sorted(x.name for x in tmp_path.iterdir()) == ["l0.csv"]
