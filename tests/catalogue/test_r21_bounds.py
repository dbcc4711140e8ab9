"""Catalogue family ``bounds-`` (issue 21 item 2): a calibration value beyond its physical bound is refused in
one line naming the file and the key, by every command that reads it (``store import``, ``apply``,
``calibration show``, ``scalar fit``); values just inside the bounds are applied with the right numbers.

Kinds: CAL.json (gains, matrices, offsets, temperature model, duplicate range keys), IMAP's calibration CDF,
SCALAR.json, OFFSETS.json, SPIN.json, IMAP L1A compression widths, a scalar reference in another unit.
Bounds: :mod:`fluxcal.io.bounds` (docs/errors.md, "Physical bounds of every calibration").
"""

from __future__ import annotations

import csv
import json
import sqlite3
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fluxcal.calibration.imap import builtin_calibration_path
from tests.catalogue._fixtures import inputs
from tests.catalogue.harness import Accepted, BadInput, CliRun, run_case, run_cli
from tests.imap_fixtures import write_imap_calibration, write_imap_l1a

VEC = np.array([[100, -200, 300, 1], [400, 500, -600, 1], [7, 8, 9, 1], [-10, 11, 12, 1]])
R1 = ("sensors", "MAGo", "ranges", "1")
_CAL_CACHE: dict[str, Any] = {}


# ----------------------------------------------------------------------------- builders
def _imap_cal_dict() -> dict[str, Any]:
    """IMAP's shipped calibration as CAL.json content (imap-mag; gain 1, the matrix carries the scale)."""
    if "d" not in _CAL_CACHE:
        from fluxcal.calibration.imap import from_imap_cdf

        _CAL_CACHE["d"] = from_imap_cdf(builtin_calibration_path()).to_dict()
    return json.loads(json.dumps(_CAL_CACHE["d"]))


def _raw() -> dict[str, np.ndarray]:
    import cdflib

    f = cdflib.CDF(str(builtin_calibration_path()))
    return {"MAGo": np.asarray(f.varget("MFOTOURFO"), float), "MAGi": np.asarray(f.varget("MFITOURFI"), float)}


def _set(d: dict[str, Any], keys: tuple[str, ...], value: Any) -> dict[str, Any]:
    tab = d
    for k in keys[:-1]:
        tab = tab[k]
    tab[keys[-1]] = value
    return d


def _cal_json(t: Path, edit: Callable[[dict[str, Any]], Any], text: Callable[[str], str] | None = None) -> Path:
    d = _imap_cal_dict()
    edit(d)
    s = json.dumps(d)
    p = t / "CAL.json"
    p.write_text(text(s) if text else s)
    return p


def _l1a(t: Path, flags: np.ndarray | None = None) -> Path:
    kw: dict[str, Any] = {}
    if flags is not None:
        kw = {"flags": np.asarray(flags, np.float64), "flags_type": "CDF_DOUBLE"}
    return write_imap_l1a(t / "l1a.cdf", VEC, **kw)


def _imap_cdf(t: Path, r: int, factor: float) -> Path:
    raw = _raw()
    mo = raw["MAGo"].copy()
    mo[:, :, r] *= factor
    return write_imap_calibration(t / "imap_mag_l1b-calibration_20240229_v009.cdf", mo, raw["MAGi"])


def _import(t: Path, opt: str, p: Path, *extra: str) -> tuple[list[str], list[Path]]:
    db = t / "s.sqlite"
    return ["store", "import", "--db", str(db), opt, str(p), *extra], [db]


def _apply(t: Path, data: Path, cal: Path) -> tuple[list[str], list[Path]]:
    o = t / "l1b.csv"
    return ["apply", str(data), "--calibration", str(cal), "--out", str(o)], [o]


def _show(t: Path, p: Path) -> tuple[list[str], list[Path]]:
    return ["calibration", "show", str(p)], []


def cal_case(cid: str, cmd: str, description: str, edit: Callable[[dict[str, Any]], Any], expect: tuple[str, ...],
             text: Callable[[str], str] | None = None) -> BadInput:
    """A CAL.json edited by ``edit`` (or its text by ``text``), given to ``cmd`` (import, apply or show)."""

    def build(t: Path) -> tuple[list[str], list[Path]]:
        p = _cal_json(t, edit, text)
        if cmd == "import":
            return _import(t, "--calibration", p)
        if cmd == "apply":
            return _apply(t, _l1a(t), p)
        return _show(t, p)

    names = {"import": "store import", "apply": "apply --calibration", "show": "calibration show"}
    return BadInput(cid, names[cmd], description, build, ("CAL.json", *expect))


def _gain(v: Any, r: tuple[str, ...] = R1) -> Callable[[dict[str, Any]], Any]:
    return lambda d: _set(d, (*r, "gain"), [v, 1.0, 1.0])


def _matrix(i: int, j: int, v: Any) -> Callable[[dict[str, Any]], Any]:
    def edit(d: dict[str, Any]) -> None:
        m = d["sensors"]["MAGo"]["ranges"]["1"]["matrix"]
        m[i][j] = v
    return edit


def _scale_matrix(f: float) -> Callable[[dict[str, Any]], Any]:
    def edit(d: dict[str, Any]) -> None:
        tab = d["sensors"]["MAGo"]["ranges"]["1"]
        tab["matrix"] = (np.asarray(tab["matrix"]) * f).tolist()
    return edit


def _tm(**kw: Any) -> Callable[[dict[str, Any]], Any]:
    base = {"reference_C": 20.0, "gain_slope_per_C": [0.0] * 3, "offset_before_slope_per_C": [0.0] * 3}
    return lambda d: _set(d, (*R1, "temperature_model"), {**base, **kw})


def _dup(other: str) -> Callable[[dict[str, Any]], Any]:
    def edit(d: dict[str, Any]) -> None:
        d["sensors"]["MAGo"]["ranges"][other] = d["sensors"]["MAGo"]["ranges"]["1"]
    return edit


def _stage(angle_rad: float) -> dict[str, Any]:
    return {"name": "URFO -> sc", "from": "URFO", "to": "spacecraft", "kind": "euler-eq12", "times": None,
            "angles_rad": [[angle_rad, 0.0, 0.0]], "angle_sigma_rad": [[0.0, 0.0, 0.0]], "valid_from": [None],
            "valid_to": [None], "restricted": False}


def _singular(d: dict[str, Any]) -> None:
    m = d["sensors"]["MAGo"]["ranges"]["1"]["matrix"]
    m[2] = list(m[1])


K = "sensors.MAGo.ranges.1"


# ----------------------------------------------------------------------------- SCALAR / OFFSETS / SPIN
SCALAR = {"instrument": "selene-lmag",
          "parameters": {"scale_x": 1.0, "scale_y": 1.0, "scale_z": 1.0, "offset_x_nT": 0.0, "offset_y_nT": 0.0,
                         "offset_z_nT": 0.0, "nonorth_xy_deg": 0.0, "nonorth_xz_deg": 0.0, "nonorth_yz_deg": 0.0}}


def scalar_case(cid: str, description: str, key: str, value: Any) -> BadInput:
    def build(t: Path) -> tuple[list[str], list[Path]]:
        d = json.loads(json.dumps(SCALAR))
        d["parameters"][key] = value
        p = t / "SCALAR.json"
        p.write_text(json.dumps(d))
        return _import(t, "--scalar", p)

    return BadInput(cid, "store import", description, build, ("SCALAR.json", f"parameters.{key}"))


def offsets_case(cid: str, description: str, value: Any) -> BadInput:
    def build(t: Path) -> tuple[list[str], list[Path]]:
        f = inputs(t)
        d = json.loads(f["offsets"].read_text())
        d["ranges"]["0"]["temperature_model"]["reference_C"] = value
        p = t / "OFFSETS-bad.json"
        p.write_text(json.dumps(d))
        return _import(t, "--offsets", p)

    return BadInput(cid, "store import", description, build,
                    ("OFFSETS-bad.json", "ranges.0.temperature_model.reference_C"))


def _spin_doc() -> dict[str, Any]:
    iv = {"start": "2026-01-01T00:00:00Z", "end": "2026-01-01T00:30:00Z",
          "offset_nT": {"x": 1.0, "y": -1.0, "z": 0.5}, "offset_sigma_nT": {"x": 0.1, "y": 0.1, "z": 0.1},
          "matrix": {"k_yx": 0.01, "k_yy": 1.02, "k_zx": -0.02, "k_zy": 0.01},
          "matrix_sigma": {"k_yx": 0.001, "k_yy": 0.001, "k_zx": 0.001, "k_zy": 0.001}}
    return {"instrument": "spinner", "method": "test", "intervals": [iv]}


def _spin_text(t: Path, edit: Callable[[str], str]) -> Path:
    p = t / "SPIN.json"
    p.write_text(edit(json.dumps(_spin_doc())))
    return p


def spin_case(cid: str, description: str, group: str, key: str, value: Any) -> BadInput:
    def build(t: Path) -> tuple[list[str], list[Path]]:
        d = _spin_doc()
        d["intervals"][0][group][key] = value
        p = t / "SPIN.json"
        p.write_text(json.dumps(d))
        return _import(t, "--spin", p)

    return BadInput(cid, "store import --spin", description, build, ("SPIN.json", f"intervals[0].{group}.{key}"))


def width_case(cid: str, description: str, width: float) -> BadInput:
    def build(t: Path) -> tuple[list[str], list[Path]]:
        flags = np.array([[1, 12], [1, width], [0, 0], [0, 0]], np.float64)
        return _apply(t, _l1a(t, flags), builtin_calibration_path())

    return BadInput(cid, "apply --calibration", description, build,
                    ("l1a.cdf", "record 1", "compression_flags", "0-24"))


def _scalar_csv(t: Path, factor: float) -> Path:
    f = inputs(t)
    rows = list(csv.reader(f["scalar"].read_text().splitlines()))
    out = [rows[0]] + [[*r[:4], f"{float(r[4]) * factor:.9g}"] for r in rows[1:]]
    p = t / "scalar-wrong-unit.csv"
    p.write_text("\n".join(",".join(r) for r in out) + "\n")
    return p


def unit_case(cid: str, description: str, factor: float, unit: str) -> BadInput:
    def build(t: Path) -> tuple[list[str], list[Path]]:
        o = t / "SCALAR.json"
        return ["scalar", "fit", str(_scalar_csv(t, factor)), "--out", str(o)], [o]

    return BadInput(cid, "scalar fit", description, build, ("scalar-wrong-unit.csv", "'f'", f"in {unit}", "ratio"))


def _inject_scalar(t: Path, key: str, value: Any) -> tuple[list[str], list[Path]]:
    """A store written before the bounds existed: a good SCALAR.json imported, then its stored text edited."""
    f = inputs(t)
    db = f["db"]
    p = t / "SCALAR.json"
    p.write_text(json.dumps(SCALAR))
    res = run_cli(["store", "import", "--db", str(db), "--scalar", str(p)])
    assert res.code == 0, res.stderr
    d = json.loads(json.dumps(SCALAR))
    d["parameters"][key] = value
    con = sqlite3.connect(str(db))
    with con:
        con.execute("UPDATE document SET content = ? WHERE kind = 'scalar'", (json.dumps(d),))
    con.close()
    o = t / "l1.csv"
    return ["apply", str(f["l0"]), "--store", str(db), "--out", str(o)], [o]


# ----------------------------------------------------------------------------- accepted (numbers checked)
def _l1b_rows(t: Path) -> list[dict[str, str]]:
    return list(csv.DictReader((t / "l1b.csv").read_text().splitlines()))


def _b_sensor(row: dict[str, str]) -> np.ndarray:
    keys = [k for k in row if k.endswith("_sensor") and k[:2] in ("bx", "by", "bz")]
    return np.array([float(row[k]) for k in sorted(keys)[:3]])


def _accept_gain_x9(t: Path) -> tuple[list[str], list[Path]]:
    return _apply(t, _l1a(t), _cal_json(t, _gain(9.0)))


def _check_gain_x9(t: Path, run: CliRun) -> str:
    m = np.asarray(_imap_cal_dict()["sensors"]["MAGo"]["ranges"]["1"]["matrix"])
    want = m @ (np.array([9.0, 1.0, 1.0]) * VEC[:, :3]).T
    got = np.array([_b_sensor(r) for r in _l1b_rows(t)])
    np.testing.assert_allclose(got, want.T, rtol=1e-6, atol=1e-6)
    return f"gain x9 (inside the factor 10): bx_sensor {got[0, 0]:.4f} nT = M (9 c_x, c_y, c_z)"


def _accept_width_20(t: Path) -> tuple[list[str], list[Path]]:
    flags = np.array([[1, 20], [1, 20], [0, 0], [0, 0]], np.float64)
    return _apply(t, _l1a(t, flags), builtin_calibration_path())


def _check_width_20(t: Path, run: CliRun) -> str:
    m = _raw()["MAGo"][:, :, 1]
    resc = np.array([2.0 ** -4, 2.0 ** -4, 1.0, 1.0])
    want = (m @ (VEC[:, :3] * resc[:, None]).T).T
    got = np.array([_b_sensor(r) for r in _l1b_rows(t)])
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)
    return f"width 20 (the widest IMAP writes): rescale 2^-4, bx_sensor {got[0, 0]:.4f} nT"


def _accept_reference_150(t: Path) -> tuple[list[str], list[Path]]:
    return _apply(t, _l1a(t), _cal_json(t, _tm(reference_C=150.0, gain_slope_per_C=[0.001, 0.0, 0.0])))


def _check_reference_150(t: Path, run: CliRun) -> str:
    m = np.asarray(_imap_cal_dict()["sensors"]["MAGo"]["ranges"]["1"]["matrix"])
    want = (m @ VEC[:, :3].T).T  # no temperature in an L1A: the model is not applied (dT = 0)
    got = np.array([_b_sensor(r) for r in _l1b_rows(t)])
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)
    return f"reference_C 150 (the span's edge) accepted; no L1A temperature, bx_sensor {got[0, 0]:.4f} nT"


def _accept_scalar_1_1(t: Path) -> tuple[list[str], list[Path]]:
    f = inputs(t)
    d = json.loads(json.dumps(SCALAR))
    d["parameters"]["scale_x"] = 1.1
    p = t / "SCALAR.json"
    p.write_text(json.dumps(d))
    ref = t / "ref.csv"
    assert run_cli(["apply", str(f["l0"]), "--store", str(f["db"]), "--out", str(ref)]).code == 0
    res = run_cli(["store", "import", "--db", str(f["db"]), "--scalar", str(p)])
    assert res.code == 0, res.stderr
    o = t / "l1.csv"
    return ["apply", str(f["l0"]), "--store", str(f["db"]), "--out", str(o)], [o]


def _check_scalar_1_1(t: Path, run: CliRun) -> str:
    def col(name: str) -> np.ndarray:
        rows = list(csv.DictReader((t / name).read_text().splitlines()))
        return np.array([float(r["bx_sensor"]) for r in rows])

    ref, got = col("ref.csv"), col("l1.csv")
    # the CSV writes 6 decimals: each value rounded by <= 0.5e-6 nT, so |got - 1.1 ref| <= 0.5e-6 + 1.1 * 0.5e-6
    np.testing.assert_allclose(got, 1.1 * ref, rtol=0, atol=1.05e-6 + 1e-12)
    return f"SCALAR.json scale_x 1.1 (the bound's edge): bx_sensor x1.1 ({ref[0]:.4f} -> {got[0]:.4f} nT)"


def _accept_imapcdf_x9_5(t: Path) -> tuple[list[str], list[Path]]:
    return _apply(t, _l1a(t), _imap_cdf(t, 1, 9.5))


def _check_imapcdf_x9_5(t: Path, run: CliRun) -> str:
    want = (9.5 * _raw()["MAGo"][:, :, 1] @ VEC[:, :3].T).T
    got = np.array([_b_sensor(r) for r in _l1b_rows(t)])
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)
    return f"IMAP CDF range-1 matrix x9.5 (inside factor 10): bx_sensor {got[0, 0]:.4f} nT = 9.5 M c"


# ----------------------------------------------------------------------------- the cases
CASES: list[BadInput | Accepted] = [
    # CAL.json gains
    cal_case("bounds-cal-gain-1e300-import", "import", "CAL.json gain of 1e300 (fields of 1e300 nT)",
             _gain(1e300), (f"{K}.gain",)),
    cal_case("bounds-cal-gain-zero-apply", "apply", "CAL.json gain of exactly 0 (every field 0 nT)",
             _gain(0.0), (f"{K}.gain", "positive")),
    cal_case("bounds-cal-gain-negative-show", "show", "CAL.json gain of -1 (a sign flip as a gain)",
             _gain(-1.0), (f"{K}.gain",)),
    cal_case("bounds-cal-gain-x11-import", "import", "CAL.json gain 11 times the profile's nominal (factor 10)",
             _gain(11.0), (f"{K}.matrix", f"{K}.gain", "factor 10")),
    cal_case("bounds-cal-gain-tiny-apply", "apply", "CAL.json gain of 1e-320 (a denormal: fields of 0 nT)",
             _gain(1e-320), (f"{K}.gain",)),
    cal_case("bounds-cal-gain-nan-string-import", "import", "CAL.json gain given as the string \"NaN\"",
             _gain("NaN"), (f"{K}.gain", "finite")),
    cal_case("bounds-cal-gain-unknown-instrument-import", "import",
             "CAL.json of an instrument with no profile, gain 1e7 nT/count (beyond the absolute limit)",
             lambda d: (_gain(1e7)(d), d.update(instrument="my-magnetometer")), (f"{K}.gain",)),
    cal_case("bounds-cal-gain-other-range-show", "show", "CAL.json range-3 gain 1e5 (range 3 is IMAP's finest)",
             _gain(1e5, ("sensors", "MAGo", "ranges", "3")), ("sensors.MAGo.ranges.3",)),
    # CAL.json matrices
    cal_case("bounds-cal-matrix-1e300-show", "show", "CAL.json matrix entry of 1e300",
             _matrix(0, 0, 1e300), (f"{K}.matrix",)),
    cal_case("bounds-cal-matrix-negative-1e300-apply", "apply", "CAL.json matrix entry of -1e300",
             _matrix(1, 2, -1e300), (f"{K}.matrix",)),
    cal_case("bounds-cal-matrix-x1e27-apply", "apply", "CAL.json range-1 matrix scaled by 1e27 (fields of 2e29 nT)",
             _scale_matrix(1e27), (f"{K}.matrix", "nT/count")),
    cal_case("bounds-cal-matrix-x1e-3-import", "import", "CAL.json range-1 matrix scaled by 1e-3 (fields in uT)",
             _scale_matrix(1e-3), (f"{K}.matrix", "factor 10")),
    cal_case("bounds-cal-matrix-singular-import", "import", "CAL.json matrix with two equal rows (singular)",
             _singular, (f"{K}.matrix", "singular")),
    cal_case("bounds-cal-matrix-huge-exponent-show", "show", "CAL.json matrix entry 1e999 (overflows to infinity)",
             lambda d: None, (f"{K}.matrix",), text=lambda s: _huge(s)),
    cal_case("bounds-cal-matrix-zero-apply", "apply", "CAL.json range-1 matrix of zeros",
             lambda d: _set(d, (*R1, "matrix"), [[0.0] * 3] * 3), (f"{K}.matrix",)),
    # CAL.json offsets
    cal_case("bounds-cal-offset-after-1e300-import", "import", "CAL.json offset_after of 1e300 nT",
             lambda d: _set(d, (*R1, "offset_after"), [1e300, 0.0, 0.0]), (f"{K}.offset_after",)),
    cal_case("bounds-cal-offset-before-range-show", "show",
             "CAL.json offset_before of 2401 nT in IMAP range 1 (dynamic range 2400 nT)",
             lambda d: _set(d, (*R1, "offset_before"), [0.0, 2401.0, 0.0]), (f"{K}.offset_before", "2400")),
    cal_case("bounds-cal-offset-after-negative-apply", "apply", "CAL.json offset_after of -5e4 nT in range 1",
             lambda d: _set(d, (*R1, "offset_after"), [0.0, 0.0, -5e4]), (f"{K}.offset_after",)),
    # CAL.json temperature model
    cal_case("bounds-cal-reference-1e6-import", "import", "CAL.json temperature_model.reference_C of 1e6 degrees C",
             _tm(reference_C=1e6), (f"{K}.temperature_model.reference_C", "-150..150")),
    cal_case("bounds-cal-reference-minus-300-apply", "apply",
             "CAL.json temperature_model.reference_C of -300 degrees C (below absolute zero)",
             _tm(reference_C=-300.0), (f"{K}.temperature_model.reference_C",)),
    cal_case("bounds-cal-gain-slope-show", "show", "CAL.json gain_slope_per_C of 0.5 per degree C",
             _tm(gain_slope_per_C=[0.5, 0.0, 0.0]), (f"{K}.temperature_model.gain_slope_per_C",)),
    cal_case("bounds-cal-offset-slope-1e300-import", "import", "CAL.json offset_before_slope_per_C of 1e300 nT/C",
             _tm(offset_before_slope_per_C=[0.0, 1e300, 0.0]), (f"{K}.temperature_model.offset_before_slope_per_C",)),
    # CAL.json keys that mean the same
    cal_case("bounds-cal-duplicate-range-01-import", "import", "CAL.json with range keys \"1\" and \"01\"",
             _dup("01"), ("sensors.MAGo.ranges", "'1'", "'01'")),
    cal_case("bounds-cal-duplicate-range-01-apply", "apply",
             "CAL.json with range keys \"1\" and \"01\" given to apply", _dup("01"), ("'1'", "'01'")),
    cal_case("bounds-cal-duplicate-range-space-show", "show", "CAL.json with range keys \"1\" and \" 1\"",
             _dup(" 1"), ("'1'", "' 1'")),
    # the very same key twice in one object: the standard JSON parser keeps the last value unseen
    cal_case("bounds-cal-same-key-twice-gain-apply", "apply",
             "CAL.json whose range object names \"gain\" twice (1e300 first, the real gain last)",
             lambda d: None, ("key 'gain'", "twice"),
             text=lambda s: s.replace('"gain": ', '"gain": [1e300, 1, 1], "gain": ', 1)),
    cal_case("bounds-cal-same-key-twice-matrix-import", "import",
             "CAL.json whose range object names \"matrix\" twice",
             lambda d: None, ("key 'matrix'", "twice"),
             text=lambda s: s.replace('"matrix": ', '"matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "matrix": ', 1)),
    cal_case("bounds-cal-same-key-twice-instrument-show", "show",
             "CAL.json naming \"instrument\" twice (selene-lmag, then imap-mag)",
             lambda d: None, ("key 'instrument'", "twice"),
             text=lambda s: s.replace('"instrument": ', '"instrument": "selene-lmag", "instrument": ', 1)),
    # CAL.json sensor, rotation and sigma values
    cal_case("bounds-cal-time-shift-1e300-import", "import", "CAL.json time_shift_s of 1e300 s",
             lambda d: _set(d, ("sensors", "MAGo", "time_shift_s"), 1e300), ("sensors.MAGo", "time_shift_s")),
    cal_case("bounds-cal-noise-1e300-show", "show", "CAL.json noise_level_nT of 1e300",
             lambda d: _set(d, ("sensors", "MAGi", "noise_level_nT"), 1e300), ("sensors.MAGi", "noise_level_nT")),
    cal_case("bounds-cal-rotation-angle-1e300-apply", "apply", "CAL.json rotation angle of 1e300 rad",
             lambda d: _set(d, ("sensors", "MAGo", "rotations"), [_stage(1e300)]),
             ("sensors.MAGo.rotations[0]", "angles_rad")),
    cal_case("bounds-cal-covariance-1e300-import", "import", "CAL.json offset_after sigma of 1e150 nT",
             lambda d: _set(d, (*R1, "covariance"), {"offset_after": [1e150, 1.0, 1.0]}),
             (f"{K}.covariance.offset_after",)),
    # IMAP calibration CDF
    BadInput("bounds-imapcdf-x1e27-import", "store import", "IMAP calibration CDF with the range-1 matrix x1e27",
             lambda t: _import(t, "--calibration", _imap_cdf(t, 1, 1e27)), ("v009.cdf", "'MFOTOURFO', range 1")),
    BadInput("bounds-imapcdf-x1e27-apply", "apply --calibration",
             "IMAP calibration CDF with the range-1 matrix x1e27 given to apply",
             lambda t: _apply(t, _l1a(t), _imap_cdf(t, 1, 1e27)), ("v009.cdf", "'MFOTOURFO', range 1")),
    BadInput("bounds-imapcdf-x1e27-show", "calibration show", "IMAP calibration CDF with the range-2 matrix x1e27",
             lambda t: _show(t, _imap_cdf(t, 2, 1e27)), ("v009.cdf", "'MFOTOURFO', range 2")),
    BadInput("bounds-imapcdf-x0.05-import", "store import",
             "IMAP calibration CDF with the range-3 matrix x0.05 (below a tenth of the nominal gain)",
             lambda t: _import(t, "--calibration", _imap_cdf(t, 3, 0.05)), ("v009.cdf", "range 3", "factor 10")),
    BadInput("bounds-imapcdf-x-50-apply", "apply --calibration",
             "IMAP calibration CDF with the range-0 matrix x(-50)",
             lambda t: _apply(t, _l1a(t), _imap_cdf(t, 0, -50.0)), ("v009.cdf", "range 0")),
    # SCALAR.json
    scalar_case("bounds-scalar-offset-1e300", "SCALAR.json offset_x_nT of 1e300", "offset_x_nT", 1e300),
    scalar_case("bounds-scalar-offset-negative", "SCALAR.json offset_z_nT of -7e4 nT (beyond SELENE's widest range)",
                "offset_z_nT", -7e4),
    scalar_case("bounds-scalar-scale-1000", "SCALAR.json scale_x of 1000", "scale_x", 1000.0),
    scalar_case("bounds-scalar-scale-0.001", "SCALAR.json scale_y of 0.001 (a scalar fit of F in uT)",
                "scale_y", 0.001),
    scalar_case("bounds-scalar-scale-1.2", "SCALAR.json scale_z of 1.2 (beyond 0.9..1.1)", "scale_z", 1.2),
    scalar_case("bounds-scalar-scale-nan-string", "SCALAR.json scale_x given as the string \"NaN\"", "scale_x", "NaN"),
    scalar_case("bounds-scalar-nonorth-45", "SCALAR.json nonorth_xy_deg of 45 degrees", "nonorth_xy_deg", 45.0),
    BadInput("bounds-scalar-store-apply", "apply --store",
             "a store whose SCALAR.json text was edited to scale_x 1000 after import (a store of an older fluxcal)",
             lambda t: _inject_scalar(t, "scale_x", 1000.0), ("scalar", "parameters.scale_x")),
    BadInput("bounds-scalar-store-apply-offset", "apply --store",
             "a store whose SCALAR.json text was edited to offset_y_nT 1e300 after import",
             lambda t: _inject_scalar(t, "offset_y_nT", 1e300), ("scalar", "parameters.offset_y_nT")),
    # OFFSETS.json temperature model
    offsets_case("bounds-offsets-reference-1e6", "OFFSETS.json temperature_model.reference_C of 1e6 degrees C", 1e6),
    offsets_case("bounds-offsets-reference-minus-274",
                 "OFFSETS.json temperature_model.reference_C of -274 degrees C", -274.0),
    # SPIN.json
    spin_case("bounds-spin-kyy-zero", "SPIN.json k_yy of 0 (a dead y axis)", "matrix", "k_yy", 0.0),
    spin_case("bounds-spin-kyy-1e300", "SPIN.json k_yy of 1e300", "matrix", "k_yy", 1e300),
    spin_case("bounds-spin-kyy-negative", "SPIN.json k_yy of -1", "matrix", "k_yy", -1.0),
    spin_case("bounds-spin-coupling-5", "SPIN.json cross-coupling k_zx of 5", "matrix", "k_zx", 5.0),
    spin_case("bounds-spin-offset-1e300", "SPIN.json offset_nT.y of 1e300", "offset_nT", "y", 1e300),
    spin_case("bounds-spin-offset-nan-string", "SPIN.json offset_nT.x given as the string \"NaN\"",
              "offset_nT", "x", "NaN"),
    BadInput("bounds-spin-same-key-twice-import", "store import --spin",
             "SPIN.json whose interval names \"offset_nT\" twice (1e300 nT first, the fitted offsets last)",
             lambda t: _import(t, "--spin", _spin_text(t, lambda s: s.replace(
                 '"offset_nT": ', '"offset_nT": {"x": 1e300, "y": 0, "z": 0}, "offset_nT": ', 1))),
             ("SPIN.json", "key 'offset_nT'", "twice")),
    # IMAP L1A compression widths
    width_case("bounds-width-25", "IMAP L1A compressed vector of width 25 (the field x 2^-9)", 25),
    width_case("bounds-width-64", "IMAP L1A compressed vector of width 64", 64),
    width_case("bounds-width-200", "IMAP L1A compressed vector of width 200", 200),
    width_case("bounds-width-1e6", "IMAP L1A compressed vector of width 1e6 (the field exactly 0)", 1e6),
    width_case("bounds-width-fraction", "IMAP L1A compressed vector of width 12.5", 12.5),
    width_case("bounds-width-negative", "IMAP L1A compressed vector of width -3", -3),
    # a scalar reference in another unit
    unit_case("bounds-unit-f-in-uT", "scalar fit with F in uT (scales of 0.001)", 1e-3, "µT"),
    unit_case("bounds-unit-f-in-pT", "scalar fit with F in pT", 1e3, "pT"),
    unit_case("bounds-unit-f-in-gauss", "scalar fit with F in gauss", 1e-5, "G (gauss)"),
    # just inside the bounds: applied, numbers checked
    Accepted("bounds-accept-gain-x9", "apply --calibration", "CAL.json gain 9 times the nominal (inside factor 10)",
             _accept_gain_x9, _check_gain_x9),
    Accepted("bounds-accept-width-20", "apply --calibration", "IMAP L1A compressed vectors of width 20",
             _accept_width_20, _check_width_20),
    Accepted("bounds-accept-reference-150", "apply --calibration",
             "CAL.json temperature_model.reference_C of 150 degrees C (the span's edge)",
             _accept_reference_150, _check_reference_150),
    Accepted("bounds-accept-scalar-scale-1.1", "apply --store",
             "SCALAR.json scale_x of 1.1 in the store (the bound's edge) applied", _accept_scalar_1_1,
             _check_scalar_1_1),
    Accepted("bounds-accept-imapcdf-x9.5", "apply --calibration",
             "IMAP calibration CDF with the range-1 matrix x9.5 (inside the factor 10)", _accept_imapcdf_x9_5,
             _check_imapcdf_x9_5),
]


def _huge(s: str) -> str:
    """The first matrix entry of range 1 of MAGo written as 1e999 (JSON reads it as infinity)."""
    i = s.index('"1": {', s.index('"MAGo"'))
    j = s.index('"matrix": [[', i) + len('"matrix": [[')
    k = s.index(",", j)
    return s[:j] + "1e999" + s[k:]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bounds_case(case, tmp_path):
    run_case(case, tmp_path)


def test_ids_and_descriptions_unique():
    assert len({c.id for c in CASES}) == len(CASES)
    assert len({c.description for c in CASES}) == len(CASES)
    assert all(c.id.startswith("bounds-") for c in CASES)
    assert sum(isinstance(c, BadInput) for c in CASES) >= 45
