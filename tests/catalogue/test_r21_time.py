"""Catalogue, issue 21 item 3 (family ``time-``): UTC with leap seconds through TT2000.

Accepted: a leap second is a valid, increasing sample (IMAP L1A across 2016-12-31, a SELENE L0 CDF
and CSV across 2008-12-31, IAGA-2002 second data across 2016-12-31) and keeps its exact epoch and its
field values; an ISO time with an offset is converted (L0 CSV, store validity, OFFSETS.json validity,
observatory readings).  BadInput: a second 60 where no leap second is, years outside what the times
hold (a CSV year, a TT2000 epoch past 2261 that once wrapped to 1706), malformed offsets, a leap
second out of order.  The reference times come from cdflib's ``compute_tt2000``/``encode_tt2000``.
"""

from __future__ import annotations

import copy
import datetime as dt
import json
from pathlib import Path

import cdflib
import numpy as np
import pytest

from fluxcal.calibration.imap import builtin_calibration_path
from fluxcal.pipeline.quality import OUTSIDE_VALIDITY
from tests.catalogue.harness import Accepted, BadInput, CliRun, run_case, run_cli
from tests.catalogue.test_inflight import _events
from tests.imap_fixtures import write_imap_l1a
from tests.strategies_pipeline import write_fixtures

OBS = Path(__file__).resolve().parents[1] / "data" / "observatory" / "usgs-bou"
_TT_STEP = 31_250_000  # 32 Hz


def _tt(*c: int) -> int:
    return int(cdflib.cdfepoch.compute_tt2000(list(c) + [0] * (9 - len(c))))


def _text(tt: np.ndarray) -> list[str]:
    return [str(cdflib.cdfepoch.encode_tt2000(int(v))) for v in tt]


def _digits(n: int) -> np.ndarray:
    k = np.arange(n)
    return np.column_stack([1000 + 3 * k, -2000 + 5 * k, 3000 - 7 * k]).astype(np.int32)


def _leap_tt(day: tuple[int, int, int] = (2008, 12, 31), n: int = 96, step: int = _TT_STEP) -> np.ndarray:
    """``n`` epochs from 23:59:59 of ``day`` on: with 32 Hz, 32 of 96 inside the leap second."""
    return _tt(*day, 23, 59, 59) + np.arange(n, dtype=np.int64) * step


# --------------------------------------------------------------------------- writers of the inputs
def _l0_cdf(path: Path, tt: np.ndarray, digits: np.ndarray | None = None) -> Path:
    """An L0 CDF of SELENE's LMAG (Epoch TT2000 as given, digits (N, 3), range 0)."""
    digits = _digits(tt.size) if digits is None else digits
    C = cdflib.cdfwrite.CDF
    c = C(str(path), cdf_spec={"Majority": "Row_major", "Compressed": False, "rDim_sizes": []})
    c.write_globalattrs({"Logical_source": {0: "selene_lmag_l0"}})
    for name, dtype, dims, data in (("Epoch", C.CDF_TIME_TT2000, [], np.asarray(tt, np.int64)),
                                    ("digits", C.CDF_INT4, [3], digits),
                                    ("range", C.CDF_INT1, [], np.zeros(tt.size, np.int8))):
        c.write_var({"Variable": name, "Var_Type": "zVariable", "Data_Type": dtype, "Num_Elements": 1,
                     "Rec_Vary": True, "Dim_Sizes": dims, "Compress": 0, "Sparse": "no_sparse"}, {}, data)
    c.close()
    return path


def _l0_csv(path: Path, times: list[str], digits: np.ndarray | None = None) -> Path:
    digits = _digits(len(times)) if digits is None else digits
    rows = [f"{t},0,{a},{b},{c}" for t, (a, b, c) in zip(times, digits.tolist(), strict=True)]
    path.write_text("time,range,mx,my,mz\n" + "\n".join(rows) + "\n")
    return path


def _apply(tmp: Path, l0: Path, out: str, files: dict[str, Path] | None = None,
           extra: tuple[str, ...] = ()) -> tuple[list[str], list[Path]]:
    files = files or write_fixtures(tmp)
    o = tmp / out
    return (["apply", str(l0), "--ground", str(files["ground"]), "--offsets", str(files["offsets"]),
             "--alignment", str(files["alignment"]), "--out", str(o), *extra], [o])


def _imap_vectors(n: int) -> np.ndarray:
    k = np.arange(n)
    return np.column_stack([10 * k - 150, 500 - 7 * k, np.full(n, 900), np.zeros(n, int)])


# --------------------------------------------------------------------------- readers of the outputs
def _cdf_epoch(path: Path, name: str = "Epoch") -> np.ndarray:
    return np.asarray(cdflib.CDF(str(path)).varget(name), np.int64)


def _cdf_b(path: Path, name: str = "B_sensor") -> np.ndarray:
    return np.asarray(cdflib.CDF(str(path)).varget(name), np.float64)


def _csv_table(path: Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Times (text), b_sensor (N, 3) and quality (N,) of an L1 CSV."""
    lines = path.read_text().splitlines()
    head = lines[0].split(",")
    rows = [ln.split(",") for ln in lines[1:]]
    ib, iq = head.index("bx_sensor"), head.index("quality")
    b = np.array([[float(r[ib + j]) for j in range(3)] for r in rows])
    return [r[0] for r in rows], b, np.array([int(r[iq]) for r in rows])


def _reference(tmp: Path, l0_name: str, tt: np.ndarray, out: str) -> Path:
    """The same digits at the same times of a day without a leap second (one day earlier): the values
    every record must keep (the calibration does not depend on the time)."""
    ref = tmp / "ref"
    ref.mkdir(exist_ok=True)
    files = write_fixtures(ref)
    l0 = _l0_cdf(ref / l0_name, tt - 86_400 * 1_000_000_000)
    argv, outs = _apply(ref, l0, out, files)
    res = run_cli(argv)
    assert res.code == 0, res.stderr
    return outs[0]


# --------------------------------------------------------------------------- accepted: leap seconds
def _selene_leap(out: str):
    def build(tmp: Path):
        return _apply(tmp, _l0_cdf(tmp / "l0.cdf", _leap_tt()), out)
    return build


def _check_selene_cdf(tmp: Path, run: CliRun) -> str:
    tt = _leap_tt()
    epoch = _cdf_epoch(tmp / "l1.cdf")
    assert epoch.size == tt.size and (epoch == tt).all()
    assert (np.diff(epoch) == _TT_STEP).all()
    ref = _cdf_b(_reference(tmp, "l0.cdf", tt, "l1.cdf"))
    b = _cdf_b(tmp / "l1.cdf")
    assert np.isfinite(b).all() and np.array_equal(b, ref)
    inside = sum(":60." in s for s in _text(epoch))
    assert inside == 32
    return (f"{epoch.size} epochs equal to the input's, strictly increasing by 31.25 ms, {inside} in 23:59:60, "
            "B as off the leap day")


def _check_selene_csv(tmp: Path, run: CliRun) -> str:
    tt = _leap_tt()
    times, b, q = _csv_table(tmp / "l1.csv")
    assert times == [s + "Z" for s in _text(tt)]
    _, ref, qref = _csv_table(_reference(tmp, "l0.cdf", tt, "l1.csv"))
    assert np.array_equal(b, ref) and np.array_equal(q, qref)
    n60 = sum(":60." in s for s in times)
    assert n60 == 32
    return f"{len(times)} rows, times cdflib's text of the input epochs ({n60} at 23:59:60.xxx), B, quality unchanged"


def _csv_leap(times_of, out: str):
    def build(tmp: Path):
        return _apply(tmp, _l0_csv(tmp / "l0.csv", times_of(_leap_tt())), out)
    return build


def _z_times(tt: np.ndarray) -> list[str]:
    return [s + "Z" for s in _text(tt)]


def _minus5_times(tt: np.ndarray) -> list[str]:
    """The same instants written in UTC-5: the leap second is 18:59:60."""
    out = []
    for s in _text(tt):
        day, clock = s.split("T")
        hh = int(clock[:2]) - 5
        d = dt.date.fromisoformat(day)
        if hh < 0:
            hh += 24
            d -= dt.timedelta(days=1)
        out.append(f"{d.isoformat()}T{hh:02d}{clock[2:]}-05:00")
    return out


def _check_csv_leap_cdf(tmp: Path, run: CliRun) -> str:
    tt = _leap_tt()
    epoch = _cdf_epoch(tmp / "l1.cdf")
    assert (epoch == tt).all()
    ref = _cdf_b(_reference(tmp, "l0.cdf", tt, "l1.cdf"))
    assert np.array_equal(_cdf_b(tmp / "l1.cdf"), ref)
    return f"{epoch.size} epochs equal to cdflib's compute_tt2000 of the text (32 in the leap second), B unchanged"


def _check_csv_leap_csv(tmp: Path, run: CliRun) -> str:
    tt = _leap_tt()
    times, b, q = _csv_table(tmp / "l1.csv")
    assert times == _z_times(tt)
    _, ref, qref = _csv_table(_reference(tmp, "l0.cdf", tt, "l1.csv"))
    assert np.array_equal(b, ref) and np.array_equal(q, qref)
    return f"{len(times)} rows written back in UTC with 23:59:60 (32 rows), B and quality unchanged"


def _imap_leap(out: str):
    def build(tmp: Path):
        tt = _leap_tt((2016, 12, 31), 32, 125_000_000)
        l1a = write_imap_l1a(tmp / "l1a.cdf", _imap_vectors(tt.size), epoch=tt)
        o = tmp / out
        return ["apply", str(l1a), "--calibration", str(builtin_calibration_path()), "--out", str(o)], [o]
    return build


def _imap_reference(tmp: Path, out: str) -> Path:
    ref = tmp / "ref"
    ref.mkdir(exist_ok=True)
    tt = _leap_tt((2016, 12, 30), 32, 125_000_000)
    l1a = write_imap_l1a(ref / "l1a.cdf", _imap_vectors(tt.size), epoch=tt)
    res = run_cli(["apply", str(l1a), "--calibration", str(builtin_calibration_path()), "--out", str(ref / out)])
    assert res.code == 0, res.stderr
    return ref / out


def _check_imap_cdf(tmp: Path, run: CliRun) -> str:
    tt = _leap_tt((2016, 12, 31), 32, 125_000_000)
    f = cdflib.CDF(str(tmp / "l1b.cdf"))
    shift = int(f.varget("epoch")[0] - tt[0])  # the calibration's time shift, the same for every vector
    for name in ("epoch", "Epoch"):
        e = np.asarray(f.varget(name), np.int64)
        assert e.size == 32 and (e - tt == shift).all() and (np.diff(e) == 125_000_000).all(), name
    ref = np.asarray(cdflib.CDF(str(_imap_reference(tmp, "l1b.cdf"))).varget("vectors"))
    assert np.array_equal(np.asarray(f.varget("vectors")), ref)
    n60 = sum(":60." in s for s in _text(np.asarray(f.varget("epoch"), np.int64) - shift))
    assert n60 == 8
    return (f"32 epochs = input + {shift} ns shift, strictly increasing by 125 ms, the 8 of 23:59:60 kept; "
            "vectors unchanged")


def _check_imap_csv(tmp: Path, run: CliRun) -> str:
    times, b, _ = _csv_table(tmp / "l1b.csv")
    n60 = sum("T23:59:60." in s for s in times)
    assert len(times) == 32 and n60 == 8 and times[8].startswith("2016-12-31T23:59:60")
    assert times == sorted(times)  # ISO text of one day and the next sorts as time
    _, ref, _ = _csv_table(_imap_reference(tmp, "l1b.csv"))
    assert np.array_equal(b, ref)
    assert times[0].startswith("2016-12-31T23:59:59.") and times[-1].startswith("2017-01-01T00:00:01.875")
    return "32 rows, 8 at 2016-12-31T23:59:60.xxx in order, B equal to the same vectors a day earlier"


# --------------------------------------------------------------------------- accepted: offsets
def _offset_new_year(tmp: Path):
    base = np.datetime64("2007-12-31T19:00:20", "ns")
    times = [f"{np.datetime_as_string(base + np.timedelta64(i * _TT_STEP, 'ns'))}-05:00" for i in range(64)]
    return _apply(tmp, _l0_csv(tmp / "l0.csv", times), "l1.csv")


def _check_offset_new_year(tmp: Path, run: CliRun) -> str:
    times, b, q = _csv_table(tmp / "l1.csv")
    want = [np.datetime_as_string(np.datetime64("2008-01-01T00:00:20", "ns") + np.timedelta64(i * _TT_STEP, "ns"))
            + "Z" for i in range(64)]
    assert times == want and np.isfinite(b).all() and not (q & OUTSIDE_VALIDITY).any()
    return "64 rows from 2007-12-31T19:00:20-05:00 written from 2008-01-01T00:00:20.000000000Z, none outside validity"


def _mixed_offsets(tmp: Path):
    """The same 32 Hz series, rows alternately in Z, +09:00 (JST) and -03:30."""
    base = np.datetime64("2008-06-01T12:00:00", "ns")
    times = []
    for i in range(48):
        t = base + np.timedelta64(i * _TT_STEP, "ns")
        off = (0, 9 * 60, -210)[i % 3]
        local = np.datetime_as_string(t + np.timedelta64(off, "m"))
        sign = "+" if off > 0 else "-"
        times.append(local + ("Z" if off == 0 else f"{sign}{abs(off) // 60:02d}:{abs(off) % 60:02d}"))
    return _apply(tmp, _l0_csv(tmp / "l0.csv", times), "l1.cdf")


def _check_mixed_offsets(tmp: Path, run: CliRun) -> str:
    epoch = _cdf_epoch(tmp / "l1.cdf")
    want = _tt(2008, 6, 1, 12) + np.arange(48, dtype=np.int64) * _TT_STEP
    assert (epoch == want).all()
    return "48 epochs equal to cdflib's of 2008-06-01T12:00:00Z + k * 31.25 ms whatever each row's offset"


def _store_offset_validity(tmp: Path):
    """A store set valid from 2007-12-31T19:00:20-05:00 (= 2008-01-01T00:00:20Z) over 40 s of data from
    2008-01-01T00:00:00Z: the first 20 s lie before the validity."""
    files = write_fixtures(tmp)
    db = tmp / "s.sqlite"
    res = run_cli(["store", "import", "--store", str(db), "--ground", str(files["ground"]), "--offsets",
                   str(files["offsets"]), "--alignment", str(files["alignment"]), "--valid-from",
                   "2007-12-31T19:00:20-05:00", "--valid-to", "2008-01-01T05:00:30+05:00"])
    assert res.code == 0, res.stderr
    base = np.datetime64("2008-01-01T00:00:00", "ns")
    times = [np.datetime_as_string(base + np.timedelta64(i * 250_000_000, "ns")) + "Z" for i in range(160)]
    o = tmp / "l1.csv"
    return ["apply", str(_l0_csv(tmp / "l0.csv", times)), "--store", str(db), "--out", str(o)], [o]


def _check_store_offset_validity(tmp: Path, run: CliRun) -> str:
    times, _, q = _csv_table(tmp / "l1.csv")
    out = (q & OUTSIDE_VALIDITY) != 0
    t_s = np.array([(np.datetime64(s.rstrip("Z"), "ns") - np.datetime64("2008-01-01", "ns")) / np.timedelta64(1, "s")
                    for s in times])
    assert (out == ((t_s < 20.0) | (t_s >= 30.0))).all(), np.flatnonzero(out)
    return (f"{int((~out).sum())} of {len(times)} rows inside [00:00:20Z, 00:00:30Z) (the -05:00/+05:00 validity), "
            "the rest OUTSIDE_VALIDITY")


def _offsets_json_offset_validity(tmp: Path):
    files = write_fixtures(tmp)
    d = json.loads(files["offsets"].read_text())
    d["valid_from"] = "2007-12-31T19:00:10-05:00"  # = 2008-01-01T00:00:10Z (the year changes)
    files["offsets"].write_text(json.dumps(d))
    base = np.datetime64("2008-01-01T00:00:00", "ns")
    times = [np.datetime_as_string(base + np.timedelta64(i * 250_000_000, "ns")) + "Z" for i in range(80)]
    return _apply(tmp, _l0_csv(tmp / "l0.csv", times), "l1.csv", files)


def _check_offsets_json_offset_validity(tmp: Path, run: CliRun) -> str:
    times, _, q = _csv_table(tmp / "l1.csv")
    out = (q & OUTSIDE_VALIDITY) != 0
    assert len(times) == 80 and out[:40].all() and not out[40:].any(), np.flatnonzero(out)
    return ("OFFSETS.json valid_from 2007-12-31T19:00:10-05:00: the 40 rows before 00:00:10Z flagged OUTSIDE_VALIDITY, "
            "the 40 after not")


def _readings_offset(tmp: Path):
    """BOU20190702 readings with every time written in Boulder's local time (-06:00)."""
    doc = json.loads((OBS / "BOU20190702.json").read_text())
    for r in doc:
        for m in r["measurements"]:
            if m.get("time"):
                t = dt.datetime.fromisoformat(m["time"].replace("Z", "+00:00"))
                m["time"] = t.astimezone(dt.timezone(dt.timedelta(hours=-6))).isoformat()
    p = tmp / "readings.json"
    p.write_text(json.dumps(doc))
    out = tmp / "abs.json"
    return ["observatory", "absolutes", str(p), "--out", str(out), "--ibfv", str(tmp / "BOU2019.blv")], [out]


def _check_readings_offset(tmp: Path, run: CliRun) -> str:
    ref = tmp / "ref"
    ref.mkdir()
    res = run_cli(["observatory", "absolutes", str(OBS / "BOU20190702.json"), "--out", str(ref / "abs.json"),
                   "--ibfv", str(ref / "BOU2019.blv")])
    assert res.code == 0, res.stderr
    got, want = json.loads((tmp / "abs.json").read_text()), json.loads((ref / "abs.json").read_text())
    ga = [a for r in got for a in r["absolutes"]]
    wa = [a for r in want for a in r["absolutes"]]
    assert len(ga) == len(wa) == 12
    for a, b in zip(ga, wa, strict=True):
        assert (a["element"], a["starttime"], a["endtime"]) == (b["element"], b["starttime"], b["endtime"])
        assert a["baseline"] == b["baseline"] and a["absolute"] == b["absolute"]
    return "12 absolutes from -06:00 times equal to those of the Z times (baselines, absolutes, start/end in Z)"


def _iaga_rows(rows: list[tuple[str, str, str]]) -> str:
    head = (OBS / "BOU202005vmin.min").read_text().splitlines()[:22]
    data = [f"{d} {t} {y}     {20799.04 + i:8.2f}  {-80.92 - i:8.2f}  99999.00  99999.00"
            for i, (d, t, y) in enumerate(rows)]
    return "\n".join(head + data) + "\n"


_IAGA_LEAP = [("2016-12-31", "23:59:58.000", "366"), ("2016-12-31", "23:59:59.000", "366"),
              ("2016-12-31", "23:59:60.000", "366"), ("2017-01-01", "00:00:00.000", "001"),
              ("2017-01-01", "00:00:01.000", "001")]


def _iaga(rows: list[tuple[str, str, str]], out: str = "adj.sec"):
    def build(tmp: Path):
        p = tmp / "vario.sec"
        p.write_text(_iaga_rows(rows))
        s = tmp / "state.json"
        s.write_text((OBS / "adjbou_state_HE_.json").read_text())
        return ["apply", str(p), "--calibration", str(s), "--out", str(tmp / out)], [tmp / out]
    return build


def _check_iaga_leap(tmp: Path, run: CliRun) -> str:
    lines = (tmp / "adj.sec").read_text().splitlines()
    data = [ln for ln in lines if ln[:4].isdigit()]
    assert [ln[:23] for ln in data] == [f"{d} {t}" for d, t, _ in _IAGA_LEAP]
    ref = tmp / "ref"
    ref.mkdir()
    rows = [(d, "23:59:59.500" if t == "23:59:60.000" else t, y) for d, t, y in _IAGA_LEAP]  # off the leap second
    argv, outs = _iaga(rows)(ref)
    res = run_cli(argv)
    assert res.code == 0, res.stderr
    want = [ln for ln in outs[0].read_text().splitlines() if ln[:4].isdigit()]
    assert [ln[23:] for ln in data] == [ln[23:] for ln in want]
    h = [float(ln.split()[3]) for ln in data]
    assert len(set(h)) == 5 and all(np.isfinite(h))
    return ("5 rows written back with 2016-12-31 23:59:60.000 between 23:59:59 and 00:00:00, values as off the "
            "leap second")


def _events_in(hours: float | None, edit_row: int | None = None, text: str = ""):
    """EVENTS.csv of ``inflight fit`` with every ``utc`` written at the offset ``hours`` (None: as simulated,
    in Z), or row ``edit_row``'s replaced by ``text``."""
    def edit(rows):
        if hours is not None:
            tz = dt.timezone(dt.timedelta(hours=hours))
            for r in rows:
                t = dt.datetime.fromisoformat(r["utc"].replace("Z", "+00:00"))
                r["utc"] = t.astimezone(tz).isoformat(timespec="milliseconds")
        if edit_row is not None:
            rows[edit_row]["utc"] = text
        return rows

    def build(tmp: Path):
        ev = _events(tmp, edit)
        out = tmp / "ALIGNMENT.json"
        return ["inflight", "fit", str(ev), "--out", str(out)], [out]
    return build


def _check_events_offset(tmp: Path, run: CliRun) -> str:
    ref = tmp / "ref"
    ref.mkdir()
    argv, outs = _events_in(None)(ref)
    res = run_cli(argv)
    assert res.code == 0, res.stderr
    got, want = json.loads((tmp / "ALIGNMENT.json").read_text()), json.loads(outs[0].read_text())
    assert [e["time"] for e in got["series"]] == [e["time"] for e in want["series"]]
    assert all(e["time"].endswith("Z") for e in got["series"])
    assert got == want
    return f"ALIGNMENT.json equal to that of the Z times ({len(got['series'])} events, times in Z)"


def _copy_cdf(src: Path, dst: Path, var: str, data: np.ndarray) -> Path:
    """``src`` rewritten as ``dst`` with variable ``var``'s records replaced by ``data`` (attributes kept)."""
    f = cdflib.CDF(str(src))
    C = cdflib.cdfwrite.CDF
    out = C(str(dst), cdf_spec={"Majority": "Row_major", "Compressed": False, "rDim_sizes": []})
    out.write_globalattrs({k: dict(enumerate(v if isinstance(v, list) else [v]))
                           for k, v in f.globalattsget().items()})
    for name in f.cdf_info().zVariables:
        vi = f.varinq(name)
        out.write_var({"Variable": name, "Var_Type": "zVariable", "Data_Type": vi.Data_Type, "Num_Elements": 1,
                       "Rec_Vary": vi.Rec_Vary, "Dim_Sizes": list(vi.Dim_Sizes), "Compress": 0,
                       "Sparse": "no_sparse"}, f.varattsget(name), np.asarray(data) if name == var else f.varget(name))
    out.close()
    return dst


def _imagcdf(times_of, out: str):
    """BOU202005vmin.min as ImagCDF (61 records) with its GeomagneticVectorTimes replaced, adjusted."""
    def build(tmp: Path):
        s = tmp / "state.json"
        s.write_text((OBS / "adjbou_state_HE_.json").read_text())
        src = tmp / "src"
        src.mkdir()
        (src / "v.min").write_text((OBS / "BOU202005vmin.min").read_text())
        res = run_cli(["apply", str(src / "v.min"), "--calibration", str(s), "--out", str(src / "v.cdf")])
        assert res.code == 0, res.stderr
        v = _copy_cdf(src / "v.cdf", tmp / "vario.cdf", "GeomagneticVectorTimes", times_of())
        return ["apply", str(v), "--calibration", str(s), "--out", str(tmp / out)], [tmp / out]
    return build


def _imag_leap_tt() -> np.ndarray:
    return _tt(2016, 12, 31, 23, 59, 30) + np.arange(61, dtype=np.int64) * 1_000_000_000  # 1 Hz, 23:59:60 the 31st


def _imag_late_tt() -> np.ndarray:
    tt = _imag_leap_tt()
    tt[40:] = _T2270 + np.arange(21, dtype=np.int64) * 1_000_000_000
    return tt


def _check_imagcdf_leap(tmp: Path, run: CliRun) -> str:
    e = _cdf_epoch(tmp / "adj.cdf", "GeomagneticVectorTimes")
    assert (e == _imag_leap_tt()).all()
    ref = tmp / "ref.cdf"
    res = run_cli(["apply", str(tmp / "src" / "v.cdf"), "--calibration", str(tmp / "state.json"), "--out", str(ref)])
    assert res.code == 0, res.stderr
    for name in ("GeomagneticFieldH", "GeomagneticFieldE"):
        assert np.array_equal(_cdf_b(tmp / "adj.cdf", name), _cdf_b(ref, name)), name
    return "61 epochs at 1 Hz equal to the input's (2016-12-31T23:59:60 the 31st), H and E as of the same rows in 2020"


# --------------------------------------------------------------------------- bad inputs
def _csv_bad(edit_row: int, text: str, out: str = "l1.cdf"):
    """The leap-second CSV with row ``edit_row`` replaced by ``text`` (the file's line ``edit_row + 2``)."""
    def build(tmp: Path):
        times = _z_times(_leap_tt())
        times[edit_row] = text
        return _apply(tmp, _l0_csv(tmp / "l0.csv", times), out)
    return build


def _cdf_bad(index: int, value: int, out: str = "l1.cdf"):
    def build(tmp: Path):
        tt = _leap_tt()
        tt[index] = value
        return _apply(tmp, _l0_cdf(tmp / "l0.cdf", tt), out)
    return build


def _cdf_from(values: list[int], out: str = "l1.cdf"):
    def build(tmp: Path):
        return _apply(tmp, _l0_cdf(tmp / "l0.cdf", np.array(values, np.int64)), out)
    return build


def _imap_bad(index: int, value: int, out: str = "l1b.cdf"):
    def build(tmp: Path):
        tt = _leap_tt((2016, 12, 31), 32, 125_000_000)
        tt[index:] = value + np.arange(tt.size - index, dtype=np.int64) * 125_000_000
        l1a = write_imap_l1a(tmp / "l1a.cdf", _imap_vectors(tt.size), epoch=tt)
        o = tmp / out
        return ["apply", str(l1a), "--calibration", str(builtin_calibration_path()), "--out", str(o)], [o]
    return build


def _store_import(valid_from: str, valid_to: str | None = None):
    def build(tmp: Path):
        files = write_fixtures(tmp)
        db = tmp / "s.sqlite"
        extra = ["--valid-to", valid_to] if valid_to else []
        return (["store", "import", "--store", str(db), "--ground", str(files["ground"]), "--offsets",
                 str(files["offsets"]), "--alignment", str(files["alignment"]), "--valid-from", valid_from, *extra],
                [db])
    return build


def _offsets_json(key: str, value: str):
    def build(tmp: Path):
        files = write_fixtures(tmp)
        d = json.loads(files["offsets"].read_text())
        d[key] = value
        files["offsets"].write_text(json.dumps(d))
        return _apply(tmp, _l0_cdf(tmp / "l0.cdf", _leap_tt()), "l1.cdf", files)
    return build


def _readings_time(value: str):
    def build(tmp: Path):
        doc = copy.deepcopy(json.loads((OBS / "BOU20190702.json").read_text()))
        doc[0]["measurements"][4]["time"] = value
        p = tmp / "readings.json"
        p.write_text(json.dumps(doc))
        out = tmp / "abs.json"
        return ["observatory", "absolutes", str(p), "--out", str(out), "--ibfv", str(tmp / "BOU2019.blv")], [out]
    return build


_T2270 = _tt(2270, 1, 1)
_T2262 = _tt(2262, 3, 1)
_LEAP0 = _tt(2008, 12, 31, 23, 59, 60)

CASES = [
    # accepted: a leap second is a valid, increasing sample, exact in every output
    Accepted("time-selene-l0-cdf-leap-to-cdf", "apply",
             "a SELENE L0 CDF at 32 Hz across the 2008-12-31 leap second, written as an L1 CDF",
             _selene_leap("l1.cdf"), _check_selene_cdf),
    Accepted("time-selene-l0-cdf-leap-to-csv", "apply",
             "a SELENE L0 CDF across the 2008-12-31 leap second, written as an L1 CSV",
             _selene_leap("l1.csv"), _check_selene_csv),
    Accepted("time-l0-csv-leap-z-to-cdf", "apply",
             "an L0 CSV whose times include 2008-12-31T23:59:60.xxxZ, written as an L1 CDF",
             _csv_leap(_z_times, "l1.cdf"), _check_csv_leap_cdf),
    Accepted("time-l0-csv-leap-z-to-csv", "apply",
             "an L0 CSV whose times include 2008-12-31T23:59:60.xxxZ, written as an L1 CSV",
             _csv_leap(_z_times, "l1.csv"), _check_csv_leap_csv),
    Accepted("time-l0-csv-leap-minus5-to-cdf", "apply",
             "an L0 CSV across the 2008-12-31 leap second written in UTC-5 (the leap second is 18:59:60-05:00)",
             _csv_leap(_minus5_times, "l1.cdf"), _check_csv_leap_cdf),
    Accepted("time-imap-l1a-leap-to-cdf", "apply",
             "an IMAP MAG L1A at 8 Hz across the 2016-12-31 leap second, written as an L1B CDF",
             _imap_leap("l1b.cdf"), _check_imap_cdf),
    Accepted("time-imap-l1a-leap-to-csv", "apply",
             "an IMAP MAG L1A across the 2016-12-31 leap second, written as an L1B CSV",
             _imap_leap("l1b.csv"), _check_imap_csv),
    Accepted("time-iaga-sec-leap", "apply",
             "IAGA-2002 second data with a row at 2016-12-31 23:59:60.000, adjusted to IAGA-2002",
             _iaga(_IAGA_LEAP), _check_iaga_leap),
    Accepted("time-imagcdf-leap-to-imagcdf", "apply",
             "ImagCDF second data across the 2016-12-31 leap second (a record at 23:59:60), adjusted to ImagCDF",
             _imagcdf(_imag_leap_tt, "adj.cdf"), _check_imagcdf_leap),
    # accepted: ISO times with offsets converted
    Accepted("time-l0-csv-offset-new-year", "apply",
             "an L0 CSV from 2007-12-31T19:00:20-05:00 (2008-01-01T00:00:20Z: once refused as outside 1678-2261)",
             _offset_new_year, _check_offset_new_year),
    Accepted("time-l0-csv-mixed-offsets", "apply",
             "an L0 CSV whose rows alternate Z, +09:00 and -03:30 offsets of one increasing UTC series",
             _mixed_offsets, _check_mixed_offsets),
    Accepted("time-store-validity-offsets", "apply",
             "a store set valid from 2007-12-31T19:00:20-05:00 to 2008-01-01T05:00:30+05:00 (UTC 00:00:20-00:00:30)",
             _store_offset_validity, _check_store_offset_validity),
    Accepted("time-offsets-json-valid-from-offset", "apply",
             "an OFFSETS.json valid_from written 2007-12-31T19:00:10-05:00 (2008-01-01T00:00:10Z, another year)",
             _offsets_json_offset_validity, _check_offsets_json_offset_validity),
    Accepted("time-observatory-readings-local-offset", "observatory absolutes",
             "DI readings whose times are written in the observatory's local time (-06:00)",
             _readings_offset, _check_readings_offset),
    Accepted("time-events-csv-utc-offset-jst", "inflight fit",
             "an EVENTS.csv whose utc column is written in +09:00 (JST; 2008-01-01T09:00:00.000+09:00)",
             _events_in(9.0), _check_events_offset),
    Accepted("time-events-csv-utc-offset-negative", "inflight fit",
             "an EVENTS.csv whose utc column is written in -03:30 (the previous day's evening)",
             _events_in(-3.5), _check_events_offset),
    # refused: a second 60 that is no leap second
    BadInput("time-events-csv-utc-second-60", "inflight fit",
             "an EVENTS.csv utc of 2008-01-01T00:00:60Z (a second 60 on a day without a leap second)",
             _events_in(None, 4, "2008-01-01T00:00:60Z"), ("EVENTS.csv", "line 6", "'utc'", "leap second")),
    BadInput("time-events-csv-utc-year-2300", "inflight fit", "an EVENTS.csv utc in the year 2300",
             _events_in(None, 4, "2300-01-01T00:00:00Z"), ("EVENTS.csv", "line 6", "between 1678 and 2261")),
    BadInput("time-l0-csv-second-60-no-leap-day", "apply",
             "an L0 CSV time 23:59:60Z on 2008-12-30 (a day without a leap second)",
             _csv_bad(40, "2008-12-30T23:59:60.25Z"), ("l0.csv", "line 42", "'time'", "leap second")),
    BadInput("time-l0-csv-second-60-wrong-minute", "apply",
             "an L0 CSV time 23:58:60Z on the leap-second day 2008-12-31 (not its last minute)",
             _csv_bad(3, "2008-12-31T23:58:60Z"), ("line 5", "leap second")),
    BadInput("time-l0-csv-second-60-2017-06-30", "apply",
             "an L0 CSV time 2017-06-30T23:59:60Z (no leap second was inserted then)",
             _csv_bad(0, "2017-06-30T23:59:60Z"), ("line 2", "leap second", "2017-06-30T23:59:60Z")),
    BadInput("time-l0-csv-second-60-offset-elsewhere", "apply",
             "an L0 CSV time 2008-12-31T23:59:60+01:00 (22:59:60 UTC: no leap second at that minute)",
             _csv_bad(1, "2008-12-31T23:59:60+01:00"), ("line 3", "leap second")),
    BadInput("time-l0-csv-second-61", "apply", "an L0 CSV time with second 61 on a leap-second day",
             _csv_bad(2, "2008-12-31T23:59:61Z"), ("line 4", "time of day")),
    BadInput("time-iaga-second-60-no-leap-day", "apply",
             "IAGA-2002 second data with a row at 23:59:60.000 on 2016-12-30 (no leap second)",
             _iaga([("2016-12-30", "23:59:59.000", "365"), ("2016-12-30", "23:59:60.000", "365"),
                    ("2016-12-31", "00:00:00.000", "366")]), ("vario.sec", "column 'TIME'", "'23:59:60.000'")),
    BadInput("time-store-valid-to-second-60-no-leap", "store import",
             "a --valid-to of 2008-12-30T23:59:60Z (no leap second that day)",
             _store_import("2008-01-01T00:00:00Z", "2008-12-30T23:59:60Z"), ("--valid-to", "leap second")),
    # refused: times outside what the time scales hold, never wrapped
    BadInput("time-l0-csv-year-2300", "apply", "an L0 CSV time in 2300 (past 2261, the end of UTC ns)",
             _csv_bad(10, "2300-01-01T00:00:00Z"), ("line 12", "between 1678 and 2261", "2300")),
    BadInput("time-l0-csv-year-1600", "apply", "an L0 CSV time in 1600 (before 1678)",
             _csv_bad(0, "1600-01-01T00:00:00Z"), ("line 2", "between 1678 and 2261")),
    BadInput("time-l0-csv-offset-past-2261", "apply",
             "an L0 CSV time 2261-12-31T23:00:00-02:00 (2262-01-01T01:00Z in UTC)",
             _csv_bad(0, "2261-12-31T23:00:00-02:00"), ("line 2", "between 1678 and 2261")),
    BadInput("time-l0-cdf-epoch-2270", "apply",
             "an L0 CDF Epoch in 2270 (past 2261: wrapped to 1706 in UTC ns before)",
             _cdf_bad(50, _T2270), ("l0.cdf", "record 50", "'Epoch'", "between 1708 and 2261", "2270")),
    BadInput("time-l0-cdf-pad-value", "apply", "an L0 CDF Epoch at CDF's pad value (year 0000)",
             _cdf_bad(0, -9223372036854775807), ("record 0", "between 1708 and 2261", "-9223372036854775807")),
    BadInput("time-imap-l1a-epoch-2270", "apply",
             "an IMAP L1A whose epochs pass into 2270 (written as 1706 in the L1B before)",
             _imap_bad(20, _T2270), ("l1a.cdf", "record 20", "'epoch'", "2270")),
    BadInput("time-imap-l1a-epoch-2262-csv", "apply", "an IMAP L1A with epochs in March 2262, to a CSV",
             _imap_bad(0, _T2262, "l1b.csv"), ("record 0", "between 1708 and 2261", "2262-03-01")),
    BadInput("time-imagcdf-epoch-2270", "apply",
             "ImagCDF GeomagneticVectorTimes passing into 2270 (past 2261: refused, never wrapped)",
             _imagcdf(_imag_late_tt, "adj.sec"),
             ("vario.cdf", "'GeomagneticVectorTimes', record 40", "between 1708 and 2261", "2270")),
    BadInput("time-store-valid-from-offset-past-2261", "store import",
             "a --valid-from of 2261-12-31T22:00:00-03:00 (2262 in UTC)",
             _store_import("2261-12-31T22:00:00-03:00"), ("--valid-from", "between 1678 and 2261")),
    BadInput("time-observatory-reading-year-3000", "observatory absolutes", "a DI reading time in the year 3000",
             _readings_time("3000-07-02T16:22:00Z"), ("readings.json", "between 1678 and 2261")),
    # refused: malformed offsets
    BadInput("time-l0-csv-offset-25h", "apply", "an L0 CSV time with the offset +25:00",
             _csv_bad(5, "2008-12-31T23:59:59+25:00"), ("line 7", "offset", "+25:00")),
    BadInput("time-l0-csv-offset-minute-60", "apply", "an L0 CSV time with the offset -05:60",
             _csv_bad(5, "2008-12-31T18:59:59-05:60"), ("line 7", "offset")),
    BadInput("time-l0-csv-offset-one-digit", "apply", "an L0 CSV time with the one-digit offset -5",
             _csv_bad(7, "2008-12-31T18:59:59-5"), ("line 9", "offset")),
    BadInput("time-offsets-json-valid-from-offset-24h", "apply", "an OFFSETS.json valid_from with the offset +24:00",
             _offsets_json("valid_from", "2008-01-01T00:00:00+24:00"), ("OFFSETS.json", "valid_from", "offset")),
    BadInput("time-store-valid-from-offset-seconds", "store import", "a --valid-from with an offset +05:00:30",
             _store_import("2008-01-01T00:00:00+05:00:30"), ("--valid-from", "offset")),
    BadInput("time-observatory-reading-bad-offset", "observatory absolutes", "a DI reading time with the offset +19:00",
             _readings_time("2019-07-02T16:22:00+19:00"), ("readings.json", "offset")),
    # refused: a leap second out of order
    BadInput("time-l0-csv-leap-backward", "apply", "an L0 CSV whose 23:59:60.5 is followed by 23:59:60.25",
             _csv_bad(49, "2008-12-31T23:59:60.25Z"), ("line 51", "strictly increasing", "23:59:60.25")),
    BadInput("time-l0-cdf-leap-duplicate", "apply", "an L0 CDF whose Epoch repeats a time inside the leap second",
             _cdf_from([_LEAP0 - 500_000_000, _LEAP0, _LEAP0, _LEAP0 + 500_000_000]),
             ("l0.cdf", "record 2", "a duplicate time", "23:59:60")),
    BadInput("time-l0-cdf-leap-then-59", "apply", "an L0 CDF whose 23:59:60.5 is followed by 23:59:59.5",
             _cdf_from([_LEAP0 + 500_000_000, _LEAP0 - 500_000_000]), ("record 1", "earlier than the previous")),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_time(case, tmp_path):
    run_case(case, tmp_path)
