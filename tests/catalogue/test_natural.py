"""Bad inputs of the natural-field commands (`offset inflight`, `scalar fit`, `simulate ...`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fluxcal.simulate.scalar import simulate_scalar
from fluxcal.simulate.solarwind import simulate_solar_wind
from tests.catalogue.harness import BadInput, run_case


def _sw_rows(n: int = 1200) -> list[str]:
    sw = simulate_solar_wind(duration_s=n, rate_Hz=1.0, seed=5)
    ts = np.datetime_as_string(sw.time, unit="s")
    return [f"{t}Z,{b[0]:.4f},{b[1]:.4f},{b[2]:.4f}" for t, b in zip(ts, sw.b_meas, strict=True)]


def _sc_rows(n: int = 200) -> list[str]:
    d = simulate_scalar(n, seed=5)
    ts = np.datetime_as_string(d.time, unit="s")
    return [f"{t}Z,{b[0]:.4f},{b[1]:.4f},{b[2]:.4f},{f:.4f}" for t, b, f in zip(ts, d.r, d.f, strict=True)]


def _write(tmp: Path, name: str, header: str, rows: list[str]) -> Path:
    p = tmp / name
    p.write_text(header + "\n" + "\n".join(rows) + "\n")
    return p


def _inflight(rows_fn, name="sw.csv", header="time,bx,by,bz", extra=()):
    def build(tmp: Path):
        p = _write(tmp, name, header, rows_fn())
        out = tmp / "offsets.json"
        return ["offset", "inflight", str(p), "--out", str(out), *extra], [out]
    return build


def _scalar(rows_fn, name="sc.csv", header="time,bx,by,bz,f", extra=()):
    def build(tmp: Path):
        p = _write(tmp, name, header, rows_fn())
        out = tmp / "scalar.json"
        return ["scalar", "fit", str(p), "--out", str(out), *extra], [out]
    return build


def _swap_rows(rows: list[str], i: int) -> list[str]:
    rows = list(rows)
    rows[i], rows[i + 1] = rows[i + 1], rows[i]
    return rows


def _set(rows: list[str], i: int, col: int, value: str = "nan") -> list[str]:
    rows = list(rows)
    parts = rows[i].split(",")
    parts[col] = value
    rows[i] = ",".join(parts)
    return rows


def _constant_direction() -> list[str]:
    t = np.datetime64("2008-01-01T00:00:00", "s") + np.arange(1800).astype("timedelta64[s]")
    rng = np.random.default_rng(1)
    b = np.array([3.0, -2.0, 4.0]) * (1 + 0.001 * rng.standard_normal(1800))[:, None]
    return [f"{ti}Z,{x:.5f},{y:.5f},{z:.5f}" for ti, (x, y, z) in zip(np.datetime_as_string(t), b, strict=True)]


def _not_cdf(tmp: Path):
    p = tmp / "data.cdf"
    p.write_bytes(b"this is not a CDF file\n")
    out = tmp / "offsets.json"
    return ["offset", "inflight", str(p), "--out", str(out)], [out]


def _cdf_without_scalar(tmp: Path):
    import cdflib

    p = tmp / "vec.cdf"
    n = 100
    w = cdflib.cdfwrite.CDF(str(p), cdf_spec={"Majority": "Row_major", "Compressed": False})
    try:
        ep = cdflib.cdfepoch.compute_tt2000([2008, 1, 1, 0, 0, 0, 0, 0, 0]) + np.arange(n, dtype=np.int64) * 10 ** 9
        w.write_var({"Variable": "Epoch", "Data_Type": w.CDF_TIME_TT2000, "Num_Elements": 1, "Rec_Vary": True,
                     "Dim_Sizes": []}, {"FIELDNAM": "Epoch"}, ep)
        w.write_var({"Variable": "B_sensor", "Data_Type": w.CDF_DOUBLE, "Num_Elements": 1, "Rec_Vary": True,
                     "Dim_Sizes": [3]}, {"DEPEND_0": "Epoch"}, np.ones((n, 3)))
    finally:
        w.close()
    out = tmp / "scalar.json"
    return ["scalar", "fit", str(p), "--out", str(out)], [out]


def _with_previous(tmp: Path):
    p = _write(tmp, "sw.csv", "time,bx,by,bz", _sw_rows())
    prev = tmp / "prev.json"
    prev.write_text('{"ranges": {"1": {"offset_nT": {"x": 0, "y": 0, "z": 0}}}}')
    out = tmp / "offsets.json"
    return ["offset", "inflight", str(p), "--previous", str(prev), "--out", str(out)], [out]


def _real_cdf(tmp: Path, *extra: str):
    src = Path(__file__).resolve().parent.parent / "data" / "conrad_wic_2024-05-10T17_900s.cdf"
    out = tmp / "scalar.json"
    return ["scalar", "fit", str(src), "--out", str(out), *extra], [out]


def _real_cdf_copy(tmp: Path, *extra: str):
    """``_real_cdf`` on a copy in the case's folder (the message names the data file: no repository path)."""
    import shutil

    argv, outs = _real_cdf(tmp, *extra)
    argv[2] = str(shutil.copy(argv[2], tmp / Path(argv[2]).name))
    return argv, outs


CASES = [
    BadInput("inflight-missing-bz", "offset inflight", "in-flight offset data without a bz column",
             _inflight(lambda: [",".join(r.split(",")[:3]) for r in _sw_rows()], header="time,bx,by"),
             ("sw.csv", "'bz'")),
    BadInput("inflight-nan", "offset inflight", "a NaN field component in the in-flight offset data",
             _inflight(lambda: _set(_sw_rows(), 10, 2)), ("sw.csv", "line 12", "by")),
    BadInput("inflight-unsorted", "offset inflight", "in-flight offset samples not sorted by time",
             _inflight(lambda: _swap_rows(_sw_rows(), 40)), ("sw.csv", "line 43", "strictly increasing")),
    BadInput("inflight-bad-time", "offset inflight", "a time that is not ISO 8601 in the in-flight offset data",
             _inflight(lambda: ["yesterday,1,2,3", *_sw_rows()[1:]]), ("sw.csv", "line 2", "ISO 8601")),
    BadInput("inflight-no-interval", "offset inflight",
             "no interval where the field turns at constant magnitude (constant direction)",
             _inflight(_constant_direction), ("sw.csv", "rotation", "--interval-s")),
    BadInput("inflight-short", "offset inflight", "in-flight offset data shorter than one interval's minimum",
             _inflight(lambda: _sw_rows()[:10]), ("sw.csv", "at least 32 samples")),
    BadInput("inflight-interval-negative", "offset inflight", "a non-positive --interval-s",
             _inflight(_sw_rows, extra=("--interval-s", "-5")), ("--interval-s", "positive")),
    BadInput("inflight-unknown-range", "offset inflight", "an --range the instrument does not have",
             _inflight(_sw_rows, extra=("--range", "7")), ("--range", "7")),
    BadInput("inflight-not-cdf", "offset inflight", "a .cdf input that is not a CDF file", _not_cdf,
             ("data.cdf", "CDF")),
    BadInput("scalar-missing-f", "scalar fit", "scalar calibration data without the scalar column f",
             _scalar(lambda: [",".join(r.split(",")[:4]) for r in _sc_rows()], header="time,bx,by,bz"),
             ("sc.csv", "'f'")),
    BadInput("scalar-too-few", "scalar fit", "fewer scalar-calibration samples than free parameters",
             _scalar(lambda: _sc_rows()[:9]), ("sc.csv", "more samples than free parameters", "9 samples")),
    BadInput("scalar-nan-f", "scalar fit", "a NaN scalar intensity", _scalar(lambda: _set(_sc_rows(), 3, 4)),
             ("sc.csv", "line 5", "'f'")),
    BadInput("scalar-negative-f", "scalar fit", "a negative scalar intensity",
             _scalar(lambda: _set(_sc_rows(), 3, 4, "-5")), ("sc.csv", "line 5", "positive")),
    BadInput("scalar-unsorted", "scalar fit", "scalar-calibration samples with a repeated time",
             _scalar(lambda: [*_sc_rows()[:5], _sc_rows()[4], *_sc_rows()[6:]]), ("sc.csv", "line 7", "repeated")),
    BadInput("scalar-hold-unknown", "scalar fit", "--hold names a parameter that does not exist",
             _scalar(_sc_rows, extra=("--hold", "scale_w")), ("--hold", "scale_w")),
    BadInput("scalar-hold-all", "scalar fit", "--hold holds all nine parameters",
             _scalar(_sc_rows, extra=("--hold", "scale_x,scale_y,scale_z,offset_x_nT,offset_y_nT,offset_z_nT,"
                                      "nonorth_xy_deg,nonorth_xz_deg,nonorth_yz_deg")), ("--hold", "free")),
    BadInput("scalar-cdf-no-scalar", "scalar fit", "a CDF with a field but no scalar variable", _cdf_without_scalar,
             ("vec.cdf", "scalar", "--scalar")),
    BadInput("inflight-missing-file", "offset inflight", "an in-flight offset data file that does not exist",
             lambda tmp: (["offset", "inflight", str(tmp / "none.csv"), "--out", str(tmp / "o.json")],
                          [tmp / "o.json"]), ("none.csv", "no such file")),
    BadInput("inflight-previous-missing-range", "offset inflight",
             "--previous OFFSETS.json without the range in use",
             lambda tmp: _with_previous(tmp), ("prev.json", "ranges.0.offset_nT")),
    BadInput("scalar-cdf-unknown-scalar", "scalar fit", "--scalar names a variable the CDF does not have",
             lambda tmp: _real_cdf_copy(tmp, "--scalar", "F_nowhere"), ("--scalar", "F_nowhere")),
    BadInput("scalar-valley-out-of-bounds", "scalar fit",
             "all nine free on a real 900 s record (--tolerance-nT 1e9): the fit walks a valley to scale_y 1.16",
             lambda tmp: _real_cdf_copy(tmp, "--tolerance-nT", "1e9"),
             ("conrad_wic_2024-05-10T17_900s.cdf", "parameters.scale_y", "0.9..1.1", "valley", "--hold")),
    BadInput("scalar-tolerance-zero", "scalar fit", "a non-positive --tolerance-nT",
             _scalar(_sc_rows, extra=("--tolerance-nT", "0")), ("--tolerance-nT", "positive")),
    BadInput("simulate-solarwind-bad-offset", "simulate solarwind", "--offset with two numbers",
             lambda tmp: (["simulate", "solarwind", "--offset", "1,2", "--out", str(tmp / "sw.csv")],
                          [tmp / "sw.csv"]), ("--offset", "3")),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: BadInput, tmp_path: Path) -> None:
    run_case(case, tmp_path)
