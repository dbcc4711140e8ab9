"""The calibration must belong to the data (issue 21 item 1) and every fallback is said (item 5).

The rule (:mod:`fluxcal.pipeline.match`) for each input kind (fluxcal L0 CSV, L0 CDF, IMAP MAG L1A, spinner
data) and each calibration source (CAL.json, IMAP's calibration CDF, SELENE's RESULT/OFFSETS/ALIGNMENT
files, store sets, SPIN.json): another instrument's or sensor's calibration is refused before anything is
written, the matching one is accepted with the numbers of the chain itself (the check changes no value), and
:class:`fluxcal.pipeline.fallbacks.RunLog` names the records a calibration does not cover.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fluxcal.calibration.imap import builtin_calibration_path, from_imap_cdf
from fluxcal.calibration.model import Calibration
from fluxcal.calibration.selene import load_calibration
from fluxcal.errors import InputError
from fluxcal.pipeline.fallbacks import RunLog
from fluxcal.pipeline.match import check_calibrations, data_identity, said_before, same_instrument
from fluxcal.pipeline.quality import OUTSIDE_VALIDITY, UNCALIBRATED_RANGE
from fluxcal.pipeline.readers import L0Reader, reader_for
from fluxcal.pipeline.run import apply_file, calibrate_l0
from tests.catalogue.harness import run_cli
from tests.imap_fixtures import write_imap_l1a

VEC = np.array([[120, -40, 300, 3], [121, -41, 302, 3], [-5000, 7000, 100, 2], [10, 20, 30, 1]])


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("instr")
    for argv in (["simulate", "telemetry", "--out", d / "l0.csv", "--samples", "300", "--seed", "3",
                  "--calibration-dir", d],
                 ["simulate", "telemetry", "--out", d / "l0.cdf", "--samples", "300", "--seed", "3",
                  "--calibration-dir", d, "--overwrite"],
                 ["simulate", "spinner", "--out", d / "spin", "--seed", "2", "--hours", "0.2", "--rate-Hz", "1"]):
        res = run_cli([str(a) for a in argv])
        assert res.code == 0, res.stderr
    imap = from_imap_cdf(builtin_calibration_path())
    for s in ("MAGo", "MAGi"):
        Calibration(imap.instrument, {s: imap.sensors[s]}, provenance={"kind": "test"}).to_json(d / f"{s}.json")
    sel = load_calibration(d / "RESULT.json", d / "OFFSETS.json", d / "ALIGNMENT.json")
    Calibration("selene-lmag", dict(sel.sensors), provenance={"kind": "test"}).to_json(d / "selene.json")
    write_imap_l1a(d / "mago_l1a.cdf", VEC, logical_source="imap_mag_l1a_norm-mago")
    write_imap_l1a(d / "magi_l1a.cdf", VEC, logical_source="imap_mag_l1a_burst-magi")
    spin_csv = next((d / "spin").glob("*.csv"))
    doc = {"instrument": "spinner", "fluxcal_version": "test", "method": "test",
           "intervals": [{"start": "2000-01-01T00:00:00Z", "end": "2100-01-01T00:00:00Z", "n_samples": 10,
                          "n_spins": 1, "spin_period_s": 15.0,
                          "offset_nT": {"x": 1.0, "y": -2.0, "z": 0.5},
                          "offset_sigma_nT": {"x": 0.1, "y": 0.1, "z": 0.1},
                          "matrix": {"k_yx": 0.01, "k_yy": 1.02, "k_zx": 0.0, "k_zy": 0.0},
                          "matrix_sigma": {"k_yx": 0.001, "k_yy": 0.001, "k_zx": 0.001, "k_zy": 0.001},
                          "determined": [], "undetermined": [], "sigma_method": "test"}]}
    (d / "SPIN.json").write_text(json.dumps(doc))
    return {"dir": d, "csv": d / "l0.csv", "cdf": d / "l0.cdf", "l1a": d / "mago_l1a.cdf",
            "l1a_magi": d / "magi_l1a.cdf", "spin": spin_csv}


def _sources(data) -> dict[str, list[Calibration]]:
    """Every calibration source as the sets it gives to the driver."""
    from fluxcal.calibration.spin import calibrations_from_spin
    from fluxcal.store import CalibrationStore

    d = data["dir"]
    db = d / "store.sqlite"
    if not db.exists():
        with CalibrationStore(db) as st:
            st.import_files(d / "RESULT.json", d / "OFFSETS.json", d / "ALIGNMENT.json")
            st.import_files(None, None, None, calibration=d / "MAGo.json")
    with CalibrationStore(db, create=False) as st:
        store_selene = st.layers("selene-lmag").calibrations
        store_imap = st.layers("imap-mag").calibrations
    return {"files": [load_calibration(d / "RESULT.json", d / "OFFSETS.json", d / "ALIGNMENT.json")],
            "cal-selene": [Calibration.from_json(d / "selene.json")],
            "cal-mago": [Calibration.from_json(d / "MAGo.json")],
            "cal-magi": [Calibration.from_json(d / "MAGi.json")],
            "imap-cdf": [from_imap_cdf(builtin_calibration_path())],
            "store-selene": store_selene, "store-imap": store_imap,
            "spin": calibrations_from_spin(d / "SPIN.json")}


#: (input, source) -> accepted?  Every other pair of the matrix is refused.
ACCEPT = {("csv", "files"), ("csv", "cal-selene"), ("csv", "store-selene"),
          ("cdf", "files"), ("cdf", "cal-selene"), ("cdf", "store-selene"),
          ("l1a", "cal-mago"), ("l1a", "imap-cdf"), ("l1a", "store-imap"), ("l1a_magi", "cal-magi"),
          ("l1a_magi", "imap-cdf"), ("spin", "spin")}
INPUTS = ("csv", "cdf", "l1a", "l1a_magi", "spin")
SOURCES = ("files", "cal-selene", "cal-mago", "cal-magi", "imap-cdf", "store-selene", "store-imap", "spin")


def _reader(data, key):
    from fluxcal.pipeline.imap_l1a import ImapL1AReader

    return ImapL1AReader() if key.startswith("l1a") else reader_for(data[key])


@pytest.mark.parametrize("source", SOURCES)
@pytest.mark.parametrize("kind", INPUTS)
def test_every_reader_with_every_calibration_source(data, kind, source, tmp_path):
    """The whole matrix through the one driver: refused before any output, or accepted."""
    sets = _sources(data)[source]
    out = tmp_path / "l1.cdf"
    if (kind, source) in ACCEPT:
        s = apply_file(data[kind], out, sets, reader=_reader(data, kind))
        assert out.exists() and s.records > 0
    else:
        with pytest.raises(InputError):
            apply_file(data[kind], out, sets, reader=_reader(data, kind))
        assert not out.exists() and not list(tmp_path.iterdir())


@pytest.mark.parametrize("kind", ["csv", "cdf"])
@pytest.mark.parametrize("source", ["files", "cal-selene", "store-selene"])
def test_a_matching_calibration_gives_the_chain_s_own_numbers(data, kind, source, tmp_path):
    """The check changes no value: the L1 equals the chain applied directly (calibrate_l0, no check)."""
    import cdflib

    sets = _sources(data)[source]
    out = tmp_path / "l1.cdf"
    apply_file(data[kind], out, sets)
    ref = calibrate_l0(data[kind], sets)
    c = cdflib.CDF(str(out))
    for var, key in (("B_sensor", "b_sensor"), ("B_sc", "b_sc"), ("B_sc_sigma", "sigma_sc")):
        got = c.varget(var)
        want = np.where(np.isfinite(ref[key]), ref[key], -1e31)
        if var.endswith("sigma"):  # the CDF stores sigmas as float32 (CDF_FLOAT): the same cast
            want = want.astype(np.float32)
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(c.varget("quality"), ref["quality"])


def test_the_quoted_failure_mago_cal_on_selene_l0_is_refused_naming_both(data, tmp_path):
    """Before: exit 0, bx = -2779.6 nT (for -2.7).  After: one line naming the calibration and the data."""
    cal = _sources(data)["cal-mago"]
    for kind in ("csv", "cdf"):
        with pytest.raises(InputError) as e:
            apply_file(data[kind], tmp_path / "x.csv", cal)
        msg = str(e.value)
        assert "'imap-mag'" in msg and data[kind].name in msg
        if kind == "cdf":
            assert "'selene-lmag'" in msg and "selene_lmag_l0" in msg
        else:
            assert "IMAP MAG L1A" in msg


def test_data_identity_of_every_input_kind(data, tmp_path):
    ids = {k: data_identity(_reader(data, k), data[k]) for k in INPUTS}
    assert ids["csv"].instrument is None and ids["spin"].instrument is None
    assert ids["cdf"].instrument == "selene-lmag" and "selene_lmag_l0" in ids["cdf"].evidence
    assert (ids["l1a"].instrument, ids["l1a"].sensor) == ("imap-mag", "MAGo")
    assert ids["l1a_magi"].sensor == "MAGi"


def test_instrument_names_compare_without_case_and_separator():
    assert same_instrument("selene-lmag", "SELENE_LMAG") and same_instrument("imap_mag", "imap-mag")
    assert not same_instrument("selene-lmag", "imap-mag")


def test_a_calibration_without_instrument_needs_the_option(data):
    anon = Calibration("unknown", dict(_sources(data)["cal-selene"][0].sensors))
    with pytest.raises(InputError, match="names its instrument"):
        check_calibrations(L0Reader(), data["csv"], [anon])
    notes = check_calibrations(L0Reader(), data["csv"], [anon], instrument="selene-lmag")
    assert any("names no instrument: taken as 'selene-lmag'" in n for n in notes)


def test_the_option_must_agree_with_the_data_and_the_calibration(data):
    sel = _sources(data)["cal-selene"]
    with pytest.raises(InputError, match="--instrument"):
        check_calibrations(L0Reader(), data["cdf"], sel, instrument="imap-mag")
    with pytest.raises(InputError, match="'imap-mag'"):
        check_calibrations(L0Reader(), data["csv"], _sources(data)["cal-mago"], instrument="selene-lmag")
    assert check_calibrations(L0Reader(), data["cdf"], sel, instrument="selene-lmag") == []
    # data that name nothing: the calibration's instrument is taken and said
    notes = check_calibrations(L0Reader(), data["csv"], sel)
    assert len(notes) == 1 and "calibrated as 'selene-lmag'" in notes[0]


def test_sets_of_two_instruments_on_data_that_name_none_are_refused(data):
    s = _sources(data)
    other = Calibration("lunar-probe-x", dict(s["cal-selene"][0].sensors))
    with pytest.raises(InputError, match="one instrument"):
        check_calibrations(L0Reader(), data["csv"], [s["cal-selene"][0], other])


def test_apply_records_its_warnings_and_notes_in_the_output(data, tmp_path, capsys):
    """A CAL.json valid from 2 s after the start: 64 records said, on stderr and in Calibration_warnings."""
    import cdflib

    cal = _sources(data)["cal-selene"][0].with_validity("2008-01-01T00:00:02Z", None)
    out = tmp_path / "l1.cdf"
    s = apply_file(data["csv"], out, [cal])
    err = capsys.readouterr().err
    att = cdflib.CDF(str(out)).globalattsget()
    w, n = att["Calibration_warnings"][0], att["Calibration_notes"][0]
    assert s.bit_counts["OUTSIDE_VALIDITY"] == 64
    assert "64 of 300 record(s) of l0.csv" in w and "[2008-01-01T00:00:00.000Z, 2008-01-01T00:00:01.968Z]" in w
    assert f"fluxcal: warning: {w}" in err
    assert "calibrated as 'selene-lmag'" in n and "fluxcal: note: l0.csv" in err


def test_runlog_joins_a_span_across_chunks_and_counts_uncalibrated_ranges():
    log = RunLog()
    ov, un = int(OUTSIDE_VALIDITY), int(UNCALIBRATED_RANGE)
    log.add({"quality": np.array([0, ov, ov], np.uint16), "time_ns": np.array([0, 10, 20]),
             "range": np.array([0, 0, 1.0])})
    log.add({"quality": np.array([ov, 0, un | ov, un], np.uint16), "time_ns": np.array([30, 40, 50, 60]),
             "range": np.array([1, 1, 2, 2.0])})
    assert log.outside == 4 and log.spans == [[10, 30, 3], [50, 50, 1]] and log.records == 7
    assert log.uncalibrated == {2: 2}
    w = log.warnings("x.csv")
    assert len(w) == 2 and "4 of 7 record(s) of x.csv" in w[0] and "(3 records)" in w[0]
    assert "range 2: 2" in w[1]
    assert RunLog().warnings("x") == []


def test_said_before_names_the_offsets_fallback_and_the_nominal_attitude(data, tmp_path):
    d = data["dir"]
    doc = json.loads((d / "OFFSETS.json").read_text())
    del doc["ranges"]["2"]
    (tmp_path / "OFFSETS.json").write_text(json.dumps(doc))
    cs = load_calibration(d / "RESULT.json", tmp_path / "OFFSETS.json")
    warned, noted = said_before([cs])
    assert len(warned) == 1 and "range(s) 2" in warned[0]
    assert len(noted) == 1 and "nominal attitude" in noted[0]
    full = load_calibration(d / "RESULT.json", d / "OFFSETS.json", d / "ALIGNMENT.json")
    assert said_before([full]) == ([], [])
