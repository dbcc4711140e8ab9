"""Catalogue (issue 21 items 1 and 5): the calibration must belong to the data, and every fallback is said.

Refusals (:class:`BadInput`): a calibration of another instrument or sensor than the data's — a CAL.json, an
IMAP calibration CDF, a store set, SELENE's RESULT/OFFSETS files — on fluxcal L0 CSV/CDF or IMAP MAG L1A, a
calibration that names no instrument, an ``--instrument`` that contradicts the data.  Accepted cases
(:class:`Accepted`): the matching calibration still gives the true field (the simulation's truth within the
reported sigma), and every fallback (records outside every validity, a range without calibration, the
profile's offsets, a hidden set, the nominal attitude) is in the terminal and in the output's
``Calibration_warnings`` / ``Calibration_notes`` attributes.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from tests.catalogue.harness import Accepted, BadInput, CliRun, run_case, run_cli

_CACHE: dict[str, Path] = {}


def _base() -> Path:
    """SELENE telemetry (CSV and CDF, 200 samples from 2008-01-01T00:00:00Z at 32 Hz) with its truth and its
    true calibration, one-sensor IMAP MAG CAL.json files, a SELENE CAL.json; built once per process."""
    if "base" in _CACHE:
        return _CACHE["base"]
    from fluxcal.calibration.imap import builtin_calibration_path, from_imap_cdf
    from fluxcal.calibration.model import Calibration
    from fluxcal.calibration.selene import load_calibration

    d = Path(tempfile.mkdtemp(prefix="fluxcal-r21-instr-"))
    for argv in (["simulate", "telemetry", "--out", d / "l0.csv", "--samples", "200", "--seed", "1",
                  "--truth", d / "truth.csv", "--calibration-dir", d],
                 ["simulate", "telemetry", "--out", d / "l0.cdf", "--samples", "200", "--seed", "1",
                  "--calibration-dir", d, "--overwrite"]):
        res = run_cli([str(a) for a in argv])
        assert res.code == 0, res.stderr
    imap = from_imap_cdf(builtin_calibration_path())
    for s in ("MAGo", "MAGi"):
        Calibration(imap.instrument, {s: imap.sensors[s]}, imap.valid_from_ns, imap.valid_to_ns, imap.version,
                    {"kind": "test"}).to_json(d / f"{s.lower()}.json")
    sel = load_calibration(d / "RESULT.json", d / "OFFSETS.json", d / "ALIGNMENT.json")
    Calibration("selene-lmag", dict(sel.sensors), version="1", provenance={"kind": "test"}).to_json(d / "selene.json")
    res = run_cli(["simulate", "spinner", "--out", str(d / "spin"), "--seed", "5", "--hours", "0.1", "--rate-Hz", "1"])
    assert res.code == 0, res.stderr
    doc = {"fluxcal_version": "test", "method": "test", "intervals": [
        {"start": "2000-01-01T00:00:00Z", "end": "2100-01-01T00:00:00Z", "n_samples": 10, "n_spins": 1,
         "spin_period_s": 15.0, "offset_nT": {"x": 1.5, "y": -2.0, "z": 0.25},
         "offset_sigma_nT": {"x": 0.1, "y": 0.1, "z": 0.1},
         "matrix": {"k_yx": 0.01, "k_yy": 1.02, "k_zx": -0.005, "k_zy": 0.0},
         "matrix_sigma": {"k_yx": 0.001, "k_yy": 0.001, "k_zx": 0.001, "k_zy": 0.001},
         "determined": [], "undetermined": [], "sigma_method": "test"}]}
    (d / "SPIN_anon.json").write_text(json.dumps(doc))  # no "instrument" key
    _CACHE["base"] = d
    return d


def _copy(t: Path, *names: str) -> dict[str, Path]:
    b = _base()
    out = {}
    for n in names:
        shutil.copy(b / n, t / n)
        out[n] = t / n
    return out


def _cal_json(t: Path, name: str, edit) -> Path:
    """A copy of the SELENE CAL.json with ``edit(doc)`` applied."""
    doc = json.loads((_base() / "selene.json").read_text())
    edit(doc)
    p = t / name
    p.write_text(json.dumps(doc))
    return p


def _relabel_cdf(t: Path, logical_source: str | None) -> Path:
    """The SELENE L0 CDF with another (or no) ``Logical_source``."""
    import cdflib

    src = cdflib.CDF(str(_base() / "l0.cdf"))
    g = src.globalattsget()
    p = t / "other.cdf"
    out = cdflib.cdfwrite.CDF(str(p), cdf_spec={"Majority": "Row_major", "rDim_sizes": []})
    try:
        ga = {k: {0: (v[0] if isinstance(v, list) else v)} for k, v in g.items() if k != "Logical_source"}
        if logical_source is not None:
            ga["Logical_source"] = {0: logical_source}
        out.write_globalattrs(ga)
        for name in src.cdf_info().zVariables:
            vi = src.varinq(name)
            spec = {"Variable": name, "Var_Type": "zVariable", "Data_Type": vi.Data_Type, "Num_Elements":
                    vi.Num_Elements, "Rec_Vary": vi.Rec_Vary, "Dim_Sizes": list(vi.Dim_Sizes), "Compress": 0}
            out.write_var(spec, src.varattsget(name), src.varget(name))
    finally:
        out.close()
    return p


def _store(t: Path, *imports: list) -> Path:
    """A store with one set per ``imports`` entry (``["--ground", path, "--valid-from", T, ...]``, the options of
    ``store import``), imported through the store's API."""
    from fluxcal.store import CalibrationStore

    db = t / "cal.sqlite"
    with CalibrationStore(db) as st:
        for argv in imports:
            kw = {str(k).lstrip("-").replace("-", "_"): str(v) for k, v in zip(argv[::2], argv[1::2], strict=True)}
            st.import_files(**kw)
    return db


def _l1a(t: Path, sensor: str = "mago") -> Path:
    from tests.imap_fixtures import write_imap_l1a

    vec = np.array([[120, -40, 300, 3], [121, -41, 302, 3], [-5000, 7000, 100, 2], [10, 20, 30, 1]])
    return write_imap_l1a(t / f"l1a_{sensor}.cdf", vec, logical_source=f"imap_mag_l1a_norm-{sensor}")


def _apply(t: Path, l0: Path, *extra, out: str = "l1.cdf") -> tuple[list[str], list[Path]]:
    o = t / out
    return ["apply", str(l0), *map(str, extra), "--out", str(o), "--no-progress"], [o]


# --------------------------------------------------------------------------- output readers
def _attrs(path: Path) -> dict[str, str]:
    if path.suffix == ".nc":
        import h5netcdf

        with h5netcdf.File(path, "r") as f:
            return {k: str(v) for k, v in f.attrs.items()}
    import cdflib

    g = cdflib.CDF(str(path)).globalattsget()
    return {k: str(v[0] if isinstance(v, list) else v) for k, v in g.items()}


def _field(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(B_sc, sigma_total_sc, quality, B_sensor) of an L1 CDF, NetCDF or CSV."""
    if path.suffix == ".csv":
        a = np.genfromtxt(path, delimiter=",", names=True)
        st = np.stack
        return (st([a[f"b{c}_sc"] for c in "xyz"], 1), st([a[f"sigma_total_b{c}_sc"] for c in "xyz"], 1),
                a["quality"].astype(int), st([a[f"b{c}_sensor"] for c in "xyz"], 1))
    if path.suffix == ".nc":
        import h5netcdf

        with h5netcdf.File(path, "r") as f:
            return (f["b_sc"][:], f["sigma_total_sc"][:], f["quality"][:].astype(int), f["b_sensor"][:])
    import cdflib

    c = cdflib.CDF(str(path))
    # IMAP's L1B layout stores B once, as vectors[:, :3]
    bs = c.varget("B_sensor") if "B_sensor" in c.cdf_info().zVariables else c.varget("vectors")[:, :3]
    if "B_sc" not in c.cdf_info().zVariables:  # a calibration with no spacecraft frame (IMAP): no such block
        nan = np.full(np.shape(bs), np.nan)
        return nan, nan, c.varget("quality").astype(int), bs
    return c.varget("B_sc"), c.varget("B_sc_sigma_total"), c.varget("quality").astype(int), bs


def _truth() -> np.ndarray:
    a = np.genfromtxt(_base() / "truth.csv", delimiter=",", names=True)
    return np.stack([a[f"b{c}_sc"] for c in "xyz"], 1)


def _true_field(out: Path, rows: np.ndarray | None = None, frame_sc: bool = True) -> str:
    """The good records' B_sc equal the simulation's truth within 4 reported sigmas (the quoted failure was
    bx = -2779.6 nT for -2.7); returns the largest |error|/sigma."""
    b, s, q, _ = _field(out)
    ok = (q == 0) if rows is None else (rows & ((q & ~_outside_bit()) == 0))  # OUTSIDE_VALIDITY allowed
    assert ok.sum() > 50, f"only {ok.sum()} good records"
    z = np.abs(b[ok] - _truth()[ok]) / s[ok]
    assert np.all(np.isfinite(z)) and z.max() < 4.0, f"|B - truth| / sigma up to {z.max():.3g}"
    return f"{ok.sum()} records = truth within {z.max():.2f} sigma"


def _outside_bit() -> int:
    from fluxcal.pipeline.quality import OUTSIDE_VALIDITY

    return int(OUTSIDE_VALIDITY)


# --------------------------------------------------------------------------- refusals
def _mago_csv(t):
    f = _copy(t, "l0.csv", "mago.json")
    return _apply(t, f["l0.csv"], "--calibration", f["mago.json"])


def _mago_cdf(t):
    f = _copy(t, "l0.cdf", "mago.json")
    return _apply(t, f["l0.cdf"], "--calibration", f["mago.json"], out="l1.csv")


def _magi_cdf_nc(t):
    f = _copy(t, "l0.cdf", "magi.json")
    return _apply(t, f["l0.cdf"], "--calibration", f["magi.json"], out="l1.nc")


def _store_mago_csv(t):
    f = _copy(t, "l0.csv", "mago.json")
    db = _store(t, ["--calibration", f["mago.json"]])
    return _apply(t, f["l0.csv"], "--store", db)


def _store_mago_cdf(t):
    f = _copy(t, "l0.cdf", "mago.json")
    db = _store(t, ["--calibration", f["mago.json"]])
    return _apply(t, f["l0.cdf"], "--store", db, out="l1.csv")


def _store_imap_cdf_on_selene(t):
    from fluxcal.calibration.imap import builtin_calibration_path

    f = _copy(t, "l0.cdf")
    cal = t / "imap_mag_l1b-calibration_20240229_v002.cdf"
    shutil.copy(builtin_calibration_path(), cal)
    db = _store(t, ["--calibration", cal])
    return _apply(t, f["l0.cdf"], "--store", db)


def _selene_cal_on_l1a(t):
    f = _copy(t, "selene.json")
    return _apply(t, _l1a(t), "--calibration", f["selene.json"], out="l1b.cdf")


def _selene_cal_named_mago_on_l1a(t):
    def edit(doc):
        doc["sensors"] = {"MAGo": next(iter(doc["sensors"].values()))}
        if isinstance(doc["sensors"]["MAGo"], dict) and "name" in doc["sensors"]["MAGo"]:
            doc["sensors"]["MAGo"]["name"] = "MAGo"

    cal = _cal_json(t, "renamed.json", edit)
    return _apply(t, _l1a(t), "--calibration", cal, out="l1b.csv")


def _mago_cal_on_magi_l1a(t):
    f = _copy(t, "mago.json")
    return _apply(t, _l1a(t, "magi"), "--calibration", f["mago.json"], out="l1b.cdf")


def _ground_on_imap_named_cdf(t):
    f = _copy(t, "RESULT.json", "OFFSETS.json")
    return _apply(t, _relabel_cdf(t, "imap_mag_l0"), "--ground", f["RESULT.json"], "--offsets", f["OFFSETS.json"])


def _ground_on_foreign_cdf(t):
    f = _copy(t, "RESULT.json", "OFFSETS.json", "ALIGNMENT.json")
    return _apply(t, _relabel_cdf(t, "lunar_probe_x_l0"), "--ground", f["RESULT.json"], "--offsets",
                  f["OFFSETS.json"], "--alignment", f["ALIGNMENT.json"], out="l1.nc")


def _store_on_foreign_cdf(t):
    f = _copy(t, "RESULT.json", "OFFSETS.json")
    db = _store(t, ["--ground", f["RESULT.json"], "--offsets", f["OFFSETS.json"]])
    return _apply(t, _relabel_cdf(t, "lunar_probe_x_l0"), "--store", db)


def _other_profile_cal_on_cdf(t):
    cal = _cal_json(t, "mystery.json", lambda d: d.update(instrument="mystery-probe"))
    f = _copy(t, "l0.cdf")
    return _apply(t, f["l0.cdf"], "--calibration", cal)


def _unknown_cal_on_csv(t):
    cal = _cal_json(t, "anon.json", lambda d: d.update(instrument="unknown"))
    f = _copy(t, "l0.csv")
    return _apply(t, f["l0.csv"], "--calibration", cal)


def _unknown_cal_on_cdf(t):
    cal = _cal_json(t, "anon.json", lambda d: d.update(instrument="unknown"))
    f = _copy(t, "l0.cdf")
    return _apply(t, f["l0.cdf"], "--calibration", cal, out="l1.csv")


def _option_contradicts_cdf(t):
    f = _copy(t, "l0.cdf", "mago.json")
    return _apply(t, f["l0.cdf"], "--calibration", f["mago.json"], "--instrument", "imap-mag")


def _option_selene_with_mago(t):
    f = _copy(t, "l0.csv", "mago.json")
    return _apply(t, f["l0.csv"], "--calibration", f["mago.json"], "--instrument", "selene-lmag")


def _store_two_instruments_csv(t):
    f = _copy(t, "l0.csv", "mago.json", "RESULT.json", "OFFSETS.json")
    db = _store(t, ["--ground", f["RESULT.json"], "--offsets", f["OFFSETS.json"]], ["--calibration", f["mago.json"]])
    return _apply(t, f["l0.csv"], "--store", db, "--instrument", "imap-mag")


def _store_mago_on_named_csv(t):
    f = _copy(t, "l0.csv", "mago.json")
    db = _store(t, ["--calibration", f["mago.json"]])
    return _apply(t, f["l0.csv"], "--store", db, "--instrument", "selene-lmag", out="l1.nc")


def _mago_on_unlabelled_cdf(t):
    f = _copy(t, "mago.json")
    return _apply(t, _relabel_cdf(t, None), "--calibration", f["mago.json"])


def _spin_anon(t, *extra):
    b = _base()
    data = t / "outboard.csv"
    shutil.copy(b / "spin" / "outboard.csv", data)
    f = _copy(t, "SPIN_anon.json")
    return _apply(t, data, "--calibration", f["SPIN_anon.json"], *extra, out="l1.csv")


def _check_spin_named(t: Path, run: CliRun) -> str:
    from fluxcal.spin import read_spin_data

    d = read_spin_data(t / "outboard.csv")
    k = np.array([[1.0, 0.0, 0.0], [0.01, 1.02, 0.0], [-0.005, 0.0, 1.0]])
    want = (np.linalg.inv(k) @ (np.asarray(d.b, float) - np.array([1.5, -2.0, 0.25])).T).T
    _, _, q, bs = _field(t / "l1.csv")
    np.testing.assert_allclose(bs, want, rtol=0, atol=1e-9)
    assert np.all(q == 0)
    assert "outboard.csv names no instrument: calibrated as 'boom-probe' (--instrument)" in run.stderr, run.stderr
    return f"s = K^-1 (m - O) for {len(q)} records to 1e-9 nT; the named instrument said as a note"


BAD = [
    BadInput("instr-mago-cal-json-on-selene-l0-csv", "apply",
             "a one-sensor IMAP MAG (MAGo) CAL.json applied to SELENE L0 CSV (which names no instrument): IMAP "
             "MAG's raw data are its L1A CDFs", _mago_csv, ("mago.json", "'imap-mag'", "l0.csv", "IMAP MAG L1A")),
    BadInput("instr-mago-cal-json-on-selene-l0-cdf", "apply",
             "a MAGo CAL.json applied to an L0 CDF whose Logical_source says selene_lmag_l0",
             _mago_cdf, ("mago.json", "'selene-lmag'", "'imap-mag'", "selene_lmag_l0")),
    BadInput("instr-magi-cal-json-on-selene-l0-cdf-nc-out", "apply",
             "a MAGi CAL.json applied to a SELENE L0 CDF, NetCDF output", _magi_cdf_nc,
             ("magi.json", "'selene-lmag'", "MAGi")),
    BadInput("instr-store-only-mago-on-selene-l0-csv", "apply",
             "a store holding only a MAGo CAL.json applied to SELENE L0 CSV", _store_mago_csv,
             ("cal.sqlite", "store set #1", "'imap-mag'", "l0.csv")),
    BadInput("instr-store-only-mago-on-selene-l0-cdf", "apply",
             "a store holding only a MAGo CAL.json applied to a SELENE L0 CDF (CSV output)", _store_mago_cdf,
             ("cal.sqlite", "'selene-lmag'", "'imap-mag'")),
    BadInput("instr-store-imap-calibration-cdf-on-selene-l0-cdf", "apply",
             "a store holding IMAP's own L1B calibration CDF (both sensors) applied to a SELENE L0 CDF",
             _store_imap_cdf_on_selene, ("cal.sqlite", "'selene-lmag'", "'imap-mag'", "MAGi, MAGo")),
    BadInput("instr-selene-cal-json-on-imap-l1a", "apply",
             "SELENE's CAL.json (sensor MGF-S) applied to an IMAP MAG L1A (MAGo)", _selene_cal_on_l1a,
             ("selene.json", "'imap-mag'", "'selene-lmag'")),
    BadInput("instr-selene-cal-json-renamed-mago-on-imap-l1a", "apply",
             "SELENE's CAL.json with its sensor renamed MAGo applied to an IMAP MAG L1A: the sensor matches, the "
             "instrument does not", _selene_cal_named_mago_on_l1a,
             ("renamed.json", "'imap-mag'", "'selene-lmag'")),
    BadInput("instr-mago-cal-json-on-imap-magi-l1a", "apply",
             "a MAGo-only CAL.json applied to an IMAP MAG L1A of MAGi", _mago_cal_on_magi_l1a,
             ("mago.json", "MAGi")),
    BadInput("instr-selene-ground-files-on-imap-named-l0-cdf", "apply",
             "SELENE's RESULT.json and OFFSETS.json applied to an L0 CDF whose Logical_source says imap_mag_l0",
             _ground_on_imap_named_cdf, ("other.cdf", "Logical_source", "imap_mag_l0")),
    BadInput("instr-selene-ground-files-on-foreign-l0-cdf", "apply",
             "SELENE's RESULT/OFFSETS/ALIGNMENT.json applied to an L0 CDF of another mission "
             "(Logical_source lunar_probe_x_l0)", _ground_on_foreign_cdf,
             ("RESULT.json", "lunar-probe-x", "'selene-lmag'")),
    BadInput("instr-selene-store-on-foreign-l0-cdf", "apply",
             "a SELENE store set applied to an L0 CDF of another mission", _store_on_foreign_cdf,
             ("cal.sqlite", "lunar-probe-x", "'selene-lmag'")),
    BadInput("instr-other-profile-cal-json-on-selene-l0-cdf", "apply",
             "a CAL.json of an instrument 'mystery-probe' applied to a SELENE L0 CDF", _other_profile_cal_on_cdf,
             ("mystery.json", "'mystery-probe'", "'selene-lmag'")),
    BadInput("instr-cal-json-without-instrument-on-l0-csv", "apply",
             "a CAL.json whose instrument is 'unknown' applied to L0 CSV without --instrument",
             _unknown_cal_on_csv, ("anon.json", "names its instrument", "--instrument")),
    BadInput("instr-cal-json-without-instrument-on-l0-cdf", "apply",
             "a CAL.json whose instrument is 'unknown' applied to a SELENE L0 CDF without --instrument",
             _unknown_cal_on_cdf, ("anon.json", "names its instrument")),
    BadInput("instr-option-contradicts-l0-cdf", "apply",
             "--instrument imap-mag with a MAGo CAL.json on an L0 CDF whose Logical_source says SELENE",
             _option_contradicts_cdf, ("--instrument", "'selene-lmag'", "'imap-mag'")),
    BadInput("instr-option-selene-with-mago-cal-json", "apply",
             "--instrument selene-lmag naming the L0 CSV's instrument, with a MAGo CAL.json", _option_selene_with_mago,
             ("mago.json", "'selene-lmag'", "'imap-mag'")),
    BadInput("instr-store-select-imap-for-selene-csv", "apply",
             "--store holding SELENE and IMAP sets, --instrument imap-mag selecting the MAGo set for L0 CSV",
             _store_two_instruments_csv, ("--instrument", "l0.csv", "'imap-mag'", "IMAP MAG L1A")),
    BadInput("instr-store-mago-on-csv-named-selene", "apply",
             "a store holding only a MAGo CAL.json, --instrument selene-lmag for the L0 CSV", _store_mago_on_named_csv,
             ("cal.sqlite", "'selene-lmag'")),
    BadInput("instr-spin-json-without-instrument-on-spinner-csv", "apply",
             "a SPIN.json without the key 'instrument' applied to spinner data without --instrument",
             _spin_anon, ("SPIN_anon.json", "names its instrument", "--instrument")),
    BadInput("instr-mago-cal-json-on-unlabelled-l0-cdf", "apply",
             "a MAGo CAL.json applied to an L0 CDF without Logical_source (names no instrument)",
             _mago_on_unlabelled_cdf, ("mago.json", "'imap-mag'", "names no instrument")),
]


# --------------------------------------------------------------------------- accepted, with the numbers
def _ok_selene_cdf_files(t):
    f = _copy(t, "l0.cdf", "RESULT.json", "OFFSETS.json", "ALIGNMENT.json")
    return _apply(t, f["l0.cdf"], "--ground", f["RESULT.json"], "--offsets", f["OFFSETS.json"], "--alignment",
                  f["ALIGNMENT.json"])


def _check_ok_cdf_files(t: Path, run: CliRun) -> str:
    att = _attrs(t / "l1.cdf")
    assert att["Calibration_warnings"] == "none", att["Calibration_warnings"]
    assert "note:" not in run.stderr, run.stderr  # the CDF names its instrument: nothing assumed
    return _true_field(t / "l1.cdf") + "; Calibration_warnings none"


def _ok_selene_csv_cal_json(t):
    f = _copy(t, "l0.csv", "selene.json")
    return _apply(t, f["l0.csv"], "--calibration", f["selene.json"])


def _check_ok_csv_cal_json(t: Path, run: CliRun) -> str:
    att = _attrs(t / "l1.cdf")
    assert "calibrated as 'selene-lmag'" in att["Calibration_notes"], att
    assert "fluxcal: note: l0.csv names no instrument" in run.stderr
    return _true_field(t / "l1.cdf") + "; the assumed instrument in Calibration_notes"


def _ok_selene_csv_named(t):
    f = _copy(t, "l0.csv", "selene.json")
    return _apply(t, f["l0.csv"], "--calibration", f["selene.json"], "--instrument", "selene-lmag", out="l1.nc")


def _check_ok_csv_named(t: Path, run: CliRun) -> str:
    att = _attrs(t / "l1.nc")
    assert "calibrated as 'selene-lmag' (--instrument)" in att["Calibration_notes"], att
    return _true_field(t / "l1.nc") + "; --instrument in Calibration_notes"


def _ok_imap_l1a(t):
    f = _copy(t, "mago.json")
    return _apply(t, _l1a(t), "--calibration", f["mago.json"], out="l1b.cdf")


def _check_ok_imap(t: Path, run: CliRun) -> str:
    from fluxcal.calibration.model import Calibration

    cal = Calibration.from_json(t / "mago.json").sensor("MAGo")
    vec = np.array([[120, -40, 300, 3], [121, -41, 302, 3], [-5000, 7000, 100, 2], [10, 20, 30, 1]], float)
    want = np.stack([cal.ranges[int(r)].matrix @ v[:3] for v, r in zip(vec, vec[:, 3], strict=True)])
    _, _, _q, bs = _field(t / "l1b.cdf")
    np.testing.assert_allclose(bs, want, rtol=1e-12, atol=1e-9)
    assert _attrs(t / "l1b.cdf")["Calibration_warnings"] == "none"
    return f"B = M[range] c for the 4 MAGo vectors to 1e-12 (max {np.abs(want).max():.1f} nT)"


def _ok_store_data_names(t):
    f = _copy(t, "l0.cdf", "mago.json", "RESULT.json", "OFFSETS.json", "ALIGNMENT.json")
    db = _store(t, ["--ground", f["RESULT.json"], "--offsets", f["OFFSETS.json"], "--alignment", f["ALIGNMENT.json"]],
                ["--calibration", f["mago.json"]])
    return _apply(t, f["l0.cdf"], "--store", db)


def _check_ok_store_names(t: Path, run: CliRun) -> str:
    att = _attrs(t / "l1.cdf")
    assert att["Calibration_set_ground"].startswith("1 "), att["Calibration_set_ground"]
    return _true_field(t / "l1.cdf") + "; the store's SELENE set chosen by the CDF's Logical_source"


def _gap_store(t, out: str, l0: str = "l0.cdf"):
    f = _copy(t, l0, "RESULT.json", "OFFSETS.json", "ALIGNMENT.json")
    db = _store(t, ["--ground", f["RESULT.json"], "--offsets", f["OFFSETS.json"], "--alignment", f["ALIGNMENT.json"],
                    "--valid-from", "2008-01-01T00:00:02Z"])
    return _apply(t, f[l0], "--store", db, out=out)


def _check_gap(name: str, l0: str = "l0.cdf"):
    def check(t: Path, run: CliRun) -> str:
        out = t / name
        _b, _s, q, _ = _field(out)
        n_out = int(np.count_nonzero(q & _outside_bit()))
        assert n_out == 64, n_out  # 2 s at 32 Hz before the set's valid_from
        att = _attrs(out)
        w = att["Calibration_warnings"]
        assert f"64 of 200 record(s) of {l0}" in w and "2008-01-01T00:00:00.000Z, 2008-01-01T00:00:01.968Z" in w, w
        assert "fluxcal: warning: 64 of 200 record(s)" in run.stderr
        _true_field(out, rows=np.ones(len(q), bool))  # the nearest set is this set: still the true field
        return "64 records before the set's validity named with their span in Calibration_warnings; field true"
    return check


def _gap_middle(t):
    f = _copy(t, "l0.cdf", "RESULT.json", "OFFSETS.json")
    db = _store(t, ["--ground", f["RESULT.json"], "--offsets", f["OFFSETS.json"],
                    "--valid-to", "2008-01-01T00:00:02Z"],
                ["--ground", f["RESULT.json"], "--offsets", f["OFFSETS.json"],
                 "--valid-from", "2008-01-01T00:00:04Z"])
    return _apply(t, f["l0.cdf"], "--store", db)


def _check_gap_middle(t: Path, run: CliRun) -> str:
    _b, _s, q, _ = _field(t / "l1.cdf")
    idx = np.flatnonzero(q & _outside_bit())
    assert idx.tolist() == list(range(64, 128)), idx
    w = _attrs(t / "l1.cdf")["Calibration_warnings"]
    assert "[2008-01-01T00:00:02.000Z, 2008-01-01T00:00:03.968Z] (64 records)" in w, w
    return "the 64 records between two sets' validities named in Calibration_warnings"


def _cal_json_validity(t):
    from fluxcal.calibration.model import Calibration

    f = _copy(t, "l0.csv")
    cal = Calibration.from_json(_base() / "selene.json").with_validity(None, "2008-01-01T00:00:05Z")
    cal.to_json(t / "late.json")
    return _apply(t, f["l0.csv"], "--calibration", t / "late.json", out="l1.nc")


def _check_cal_validity(t: Path, run: CliRun) -> str:
    _b, _s, q, _ = _field(t / "l1.nc")
    n = int(np.count_nonzero(q & _outside_bit()))
    assert n == 40, n
    w = _attrs(t / "l1.nc")["Calibration_warnings"]
    assert "40 of 200 record(s) of l0.csv" in w and "nearest calibration" in w, w
    return "40 records after CAL.json's valid_to in Calibration_warnings (NetCDF)"


def _fallback_offsets(t):
    f = _copy(t, "l0.cdf", "RESULT.json", "ALIGNMENT.json")
    doc = json.loads((_base() / "OFFSETS.json").read_text())
    del doc["ranges"]["1"]
    (t / "OFFSETS.json").write_text(json.dumps(doc))
    return _apply(t, f["l0.cdf"], "--ground", f["RESULT.json"], "--offsets", t / "OFFSETS.json", "--alignment",
                  f["ALIGNMENT.json"])


def _check_fallback(t: Path, run: CliRun) -> str:
    att = _attrs(t / "l1.cdf")
    assert "holds no offsets of range(s) 1" in att["Calibration_warnings"], att["Calibration_warnings"]
    assert att["Calibration_offset_fallback_ranges"] == "1"
    assert "fluxcal: warning:" in run.stderr and "range(s) 1" in run.stderr
    import cdflib

    r = cdflib.CDF(str(t / "l1.cdf")).varget("range")
    return _true_field(t / "l1.cdf", rows=r != 1) + "; range 1 from the profile, said in Calibration_warnings"


def _offsets_update(t):
    f = _copy(t, "l0.cdf", "RESULT.json", "OFFSETS.json", "ALIGNMENT.json")
    db = _store(t, ["--ground", f["RESULT.json"], "--offsets", f["OFFSETS.json"], "--alignment", f["ALIGNMENT.json"]],
                ["--offsets", f["OFFSETS.json"], "--valid-from", "2008-01-01T00:00:01Z"])
    return _apply(t, f["l0.cdf"], "--store", db)


def _check_update(t: Path, run: CliRun) -> str:
    att = _attrs(t / "l1.cdf")
    assert att["Calibration_warnings"] == "none", att["Calibration_warnings"]
    n = att["Calibration_notes"]
    assert "store set 2" in n and "updates the offsets of ranges 0,1,2,3 of set 1" in n, n
    assert "fluxcal: warning:" not in run.stderr and "fluxcal: note: store set 2" in run.stderr
    return _true_field(t / "l1.cdf") + "; the offsets-only update a note, Calibration_warnings none"


def _hidden_full(t):
    f = _copy(t, "l0.cdf", "RESULT.json", "OFFSETS.json", "ALIGNMENT.json")
    full = ["--ground", f["RESULT.json"], "--offsets", f["OFFSETS.json"], "--alignment", f["ALIGNMENT.json"]]
    db = _store(t, full, [*full, "--valid-from", "2008-01-01T00:00:03Z"])
    return _apply(t, f["l0.cdf"], "--store", db, out="l1.nc")


def _check_hidden(t: Path, run: CliRun) -> str:
    w = _attrs(t / "l1.nc")["Calibration_warnings"]
    assert "store set 2" in w and "hides the ground, alignment and offsets of ranges 0,1,2,3 of set 1" in w, w
    assert "fluxcal: warning: store set 2" in run.stderr
    return _true_field(t / "l1.nc") + "; the hidden full set in Calibration_warnings"


def _uncalibrated(t):
    def keep0(doc):
        for s in doc["sensors"].values():
            s["ranges"] = {k: v for k, v in s["ranges"].items() if str(k) == "0"}

    cal = _cal_json(t, "r0.json", keep0)
    f = _copy(t, "l0.cdf")
    return _apply(t, f["l0.cdf"], "--calibration", cal)


def _check_uncalibrated(t: Path, run: CliRun) -> str:
    import cdflib

    from fluxcal.pipeline.quality import UNCALIBRATED_RANGE

    b, _s, q, _ = _field(t / "l1.cdf")
    r = cdflib.CDF(str(t / "l1.cdf")).varget("range")
    unc = (q & int(UNCALIBRATED_RANGE)) != 0
    assert unc.sum() == int(np.count_nonzero(r != 0)) > 0
    assert np.all(np.isnan(b[unc]) | (b[unc] <= -1e30))
    w = _attrs(t / "l1.cdf")["Calibration_warnings"]
    assert f"{unc.sum()} record(s) of l0.cdf are in a range no calibration calibrates" in w, w
    return _true_field(t / "l1.cdf", rows=r == 0) + f"; {unc.sum()} records of ranges 1-3 said uncalibrated"


def _nominal_attitude(t):
    f = _copy(t, "l0.csv", "RESULT.json", "OFFSETS.json")
    return _apply(t, f["l0.csv"], "--ground", f["RESULT.json"], "--offsets", f["OFFSETS.json"])


def _check_nominal(t: Path, run: CliRun) -> str:
    att = _attrs(t / "l1.cdf")
    assert "nominal attitude" in att["Calibration_notes"], att["Calibration_notes"]
    _, _, q, bs = _field(t / "l1.cdf")
    a = np.genfromtxt(_base() / "truth.csv", delimiter=",", names=True)
    ts = np.stack([a[f"b{c}_sensor"] for c in "xyz"], 1)
    ok = q == 0
    err = np.abs(bs[ok] - ts[ok])
    assert err.max() < 1.5, err.max()  # the sensor frame does not depend on the attitude
    return f"B_sensor = truth to {err.max():.2g} nT; the nominal attitude in Calibration_notes"


def _case_insensitive(t):
    cal = _cal_json(t, "upper.json", lambda d: d.update(instrument="SELENE_LMAG"))
    f = _copy(t, "l0.cdf")
    return _apply(t, f["l0.cdf"], "--calibration", cal)


def _check_case(t: Path, run: CliRun) -> str:
    return _true_field(t / "l1.cdf") + "; 'SELENE_LMAG' is the data's selene_lmag_l0"


ACCEPTED = [
    Accepted("instr-ok-spin-json-without-instrument-named-by-option", "apply",
             "a SPIN.json without 'instrument' on spinner data with --instrument boom-probe",
             lambda t: _spin_anon(t, "--instrument", "boom-probe"), _check_spin_named),
    Accepted("instr-ok-selene-l0-cdf-with-its-files", "apply",
             "SELENE L0 CDF (Logical_source selene_lmag_l0) with its own RESULT/OFFSETS/ALIGNMENT.json",
             _ok_selene_cdf_files, _check_ok_cdf_files),
    Accepted("instr-ok-selene-l0-csv-with-selene-cal-json", "apply",
             "SELENE L0 CSV (names no instrument) with SELENE's CAL.json: accepted, the assumption said",
             _ok_selene_csv_cal_json, _check_ok_csv_cal_json),
    Accepted("instr-ok-l0-csv-named-by-option", "apply",
             "SELENE L0 CSV with --instrument selene-lmag and SELENE's CAL.json, NetCDF output",
             _ok_selene_csv_named, _check_ok_csv_named),
    Accepted("instr-ok-imap-l1a-mago-with-mago-cal-json", "apply",
             "an IMAP MAG L1A of MAGo with a MAGo-only CAL.json", _ok_imap_l1a, _check_ok_imap),
    Accepted("instr-ok-store-of-two-instruments-picks-the-data-one", "apply",
             "a store holding SELENE and IMAP MAG sets, no --instrument: the L0 CDF's Logical_source selects SELENE",
             _ok_store_data_names, _check_ok_store_names),
    Accepted("instr-ok-instrument-name-case-and-underscores", "apply",
             "a CAL.json naming 'SELENE_LMAG' on a selene_lmag_l0 CDF (the same instrument)", _case_insensitive,
             _check_case),
    Accepted("instr-said-store-gap-before-validity-cdf", "apply",
             "the data start 2 s before the only store set's valid_from (CDF output): said, span in "
             "Calibration_warnings", lambda t: _gap_store(t, "l1.cdf"), _check_gap("l1.cdf")),
    Accepted("instr-said-store-gap-before-validity-csv-to-nc", "apply",
             "L0 CSV starting 2 s before the only store set's valid_from (NetCDF output)",
             lambda t: _gap_store(t, "l1.nc", "l0.csv"), _check_gap("l1.nc", "l0.csv")),
    Accepted("instr-said-store-gap-between-two-sets", "apply",
             "two store sets with a 2 s gap between their validities inside the data", _gap_middle, _check_gap_middle),
    Accepted("instr-said-cal-json-validity-ends-inside-data", "apply",
             "a CAL.json whose valid_to falls inside the data: the records after it said", _cal_json_validity,
             _check_cal_validity),
    Accepted("instr-said-offsets-fallback-to-profile", "apply",
             "OFFSETS.json without range 1: the profile's offsets said in Calibration_warnings", _fallback_offsets,
             _check_fallback),
    Accepted("instr-said-offsets-only-update-is-a-note", "apply",
             "an offsets-only store import over a full set: an intended update, a note (Calibration_notes)",
             _offsets_update, _check_update),
    Accepted("instr-said-full-set-hides-older-set", "apply",
             "a newer full store set hiding an older one: a warning in Calibration_warnings (NetCDF)", _hidden_full,
             _check_hidden),
    Accepted("instr-said-uncalibrated-ranges", "apply",
             "a CAL.json calibrating range 0 only on data in ranges 0-3: the uncalibrated records said",
             _uncalibrated, _check_uncalibrated),
    Accepted("instr-said-nominal-attitude-without-alignment", "apply",
             "RESULT.json and OFFSETS.json without ALIGNMENT.json: the nominal attitude in Calibration_notes",
             _nominal_attitude, _check_nominal),
]

CASES = [*BAD, *ACCEPTED]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_instrument_case(case, tmp_path):
    run_case(case, tmp_path)
