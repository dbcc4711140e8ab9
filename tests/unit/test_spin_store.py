"""SPIN.json as a calibration (CONTRACT §8): kept by the store (kind ``spin``, validity = its intervals, layered by
kind) and applied by ``fluxcal apply`` to spinner data, equal to ``fluxcal.spin``'s own correction."""

from __future__ import annotations

import json
import sqlite3

import numpy as np
import pandas as pd
import pytest

from fluxcal.spin import correct_spin, despin, k_matrix, read_spin_data
from fluxcal.store import CalibrationStore
from tests.catalogue.harness import run_cli

#: Two intervals with a 10-minute gap between them (nothing valid there), one with undetermined parameters.
INTERVALS = [
    {"start": "2026-01-01T00:00:00Z", "end": "2026-01-01T00:24:59.999999999Z",
     "offset": {"x": 1.9, "y": -1.4, "z": 0.35}, "offset_sigma": {"x": 0.04, "y": 0.05, "z": 0.2},
     "matrix": {"k_yx": 0.012, "k_yy": 1.031, "k_zx": -0.021, "k_zy": 0.017},
     "matrix_sigma": {"k_yx": 0.003, "k_yy": 0.004, "k_zx": 0.006, "k_zy": 0.007}},
    {"start": "2026-01-01T00:35:00Z", "end": "2026-01-01T00:59:59.999999999Z",
     "offset": {"x": 2.05, "y": -1.3, "z": None}, "offset_sigma": {"x": 0.03, "y": 0.04, "z": None},
     "matrix": {"k_yx": None, "k_yy": None, "k_zx": 0.009, "k_zy": -0.013},
     "matrix_sigma": {"k_yx": None, "k_yy": None, "k_zx": 0.005, "k_zy": 0.005}},
]


def _spin_doc(intervals, instrument: str = "spinner") -> dict:
    out = []
    for iv in intervals:
        names = [*"xyz", "k_yx", "k_yy", "k_zx", "k_zy"]
        vals = {**iv["offset"], **iv["matrix"]}
        out.append({"start": iv["start"], "end": iv["end"], "n_samples": 1500, "n_spins": 100,
                    "spin_period_s": 15.0, "offset_nT": iv["offset"], "offset_sigma_nT": iv["offset_sigma"],
                    "matrix": iv["matrix"], "matrix_sigma": iv["matrix_sigma"],
                    "determined": [n for n in names if vals[n] is not None],
                    "undetermined": [n for n in names if vals[n] is None], "sigma_method": "test"})
    return {"instrument": instrument, "fluxcal_version": "test", "method": "test", "intervals": out}


@pytest.fixture(scope="module")
def spinner(tmp_path_factory):
    d = tmp_path_factory.mktemp("spinstore")
    res = run_cli(["simulate", "spinner", "--out", str(d / "sim"), "--seed", "11", "--hours", "1",
                   "--rate-Hz", "1"])
    assert res.code == 0, res.stderr
    spin = d / "SPIN.json"
    spin.write_text(json.dumps(_spin_doc(INTERVALS)))
    return d


def _expected(data, intervals):
    """fluxcal.spin's own correction per interval: s = K^-1 (m - O), B = Rz(phi) s; and the covered samples."""
    d = read_spin_data(data)
    t = d.time.astype("datetime64[ns]").astype(np.int64)
    s = np.full(d.b.shape, np.nan)
    covered = np.zeros(t.size, bool)
    for iv in intervals:
        lo = np.datetime64(iv["start"].rstrip("Z"), "ns").astype(np.int64)
        hi = np.datetime64(iv["end"].rstrip("Z"), "ns").astype(np.int64)
        sel = (t >= lo) & (t <= hi)
        m = {k: (v if v is not None else (1.0 if k == "k_yy" else 0.0)) for k, v in iv["matrix"].items()}
        o = np.array([iv["offset"][c] or 0.0 for c in "xyz"])
        s[sel] = correct_spin(d.b[sel], k_matrix(**m), o)
        covered |= sel
    return d, s, despin(s, np.deg2rad(d.phase_deg)), covered


def _cols(df, frame):
    return df[[f"b{c}_{frame}" for c in "xyz"]].to_numpy()


def test_apply_with_the_spin_json_equals_the_spin_correction_and_flags_the_gap(spinner, tmp_path):
    data = spinner / "sim" / "outboard.csv"
    out = tmp_path / "L1.csv"
    res = run_cli(["apply", str(data), "--calibration", str(spinner / "SPIN.json"), "--out", str(out),
                   "--no-progress"])
    assert res.code == 0, res.stderr
    d, s, b, covered = _expected(data, INTERVALS)
    df = pd.read_csv(out)
    assert len(df) == d.b.shape[0] and 0 < (~covered).sum() < covered.sum()
    assert np.abs(_cols(df, "sensor")[covered] - s[covered]).max() <= 1e-9  # spinning frame
    assert np.abs(_cols(df, "sc")[covered] - b[covered]).max() <= 1e-9  # despun
    q = df["quality"].to_numpy()
    assert (q[covered] == 0).all() and (q[~covered] & 8).all()  # OUTSIDE_VALIDITY = 1 << 3, only in the gap
    summary = json.loads(res.stdout)
    assert summary["bit_counts"]["OUTSIDE_VALIDITY"] == int((~covered).sum())
    assert f"{int((~covered).sum())} of {d.b.shape[0]} record(s)" in res.stderr and "outside" in res.stderr


def test_the_despun_sigma_is_the_rotated_covariance(spinner, tmp_path):
    data = spinner / "sim" / "outboard.csv"
    out = tmp_path / "L1.csv"
    assert run_cli(["apply", str(data), "--calibration", str(spinner / "SPIN.json"), "--out", str(out),
                    "--no-progress"]).code == 0
    df = pd.read_csv(out)
    ss = df[[f"sigma_b{c}_sensor" for c in "xyz"]].to_numpy()
    sb = df[[f"sigma_b{c}_sc" for c in "xyz"]].to_numpy()
    assert (ss > 0).all() and np.isfinite(sb).all()
    # a rotation about z keeps the spin-plane variance (the trace) and the z sigma; written with 4 digits
    np.testing.assert_allclose(sb[:, 0] ** 2 + sb[:, 1] ** 2, ss[:, 0] ** 2 + ss[:, 1] ** 2, rtol=2e-3)
    np.testing.assert_allclose(sb[:, 2], ss[:, 2], rtol=1e-3)
    # and the despun components differ from the spinning ones (the rotation is applied, not copied)
    assert np.abs(sb[:, 0] - ss[:, 0]).max() > 1e-3


def test_the_store_keeps_it_as_kind_spin_and_apply_store_gives_the_same_file(spinner, tmp_path):
    db = tmp_path / "cal.sqlite"
    res = run_cli(["store", "import", "--db", str(db), "--spin", str(spinner / "SPIN.json")])
    assert res.code == 0, res.stderr
    rec = json.loads(res.stdout)
    assert set(rec["sha256"]) == {"spin"} and rec["instrument"] == "spinner"
    assert rec["valid_from"] == "2026-01-01T00:00:00.000000000Z"
    assert rec["valid_to"] == "2026-01-01T01:00:00.000000000Z"  # the last end + 1 ns
    with CalibrationStore(db, create=False) as st:
        lay = st.layers("spinner")
        assert [s.spin for s in lay.segments] == [(1, 0), (1, 1)]  # validity = each interval, the gap uncovered
        assert st.documents(1)["spin"] == (spinner / "SPIN.json").read_text()  # byte for byte
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA user_version").fetchone()[0] == 3
    con.close()
    data = spinner / "sim" / "outboard.csv"
    a, b = tmp_path / "store.csv", tmp_path / "file.csv"
    res = run_cli(["apply", str(data), "--store", str(db), "--out", str(a), "--no-progress"])
    assert res.code == 0, res.stderr
    assert "spin #1 interval 0" in res.stderr and "outside every SPIN.json interval" in res.stderr
    assert run_cli(["apply", str(data), "--calibration", str(spinner / "SPIN.json"), "--out", str(b),
                    "--no-progress"]).code == 0
    assert a.read_bytes() == b.read_bytes()


def test_a_newer_spin_set_layers_over_the_older_one_where_its_interval_covers(spinner, tmp_path):
    db = tmp_path / "cal.sqlite"
    newer = [{**INTERVALS[0], "start": "2026-01-01T00:10:00Z", "end": "2026-01-01T00:19:59.999999999Z",
              "offset": {"x": 0.5, "y": 0.25, "z": -0.75}}]
    p = tmp_path / "SPIN_NEW.json"
    p.write_text(json.dumps(_spin_doc(newer)))
    assert run_cli(["store", "import", "--db", str(db), "--spin", str(spinner / "SPIN.json")]).code == 0
    assert run_cli(["store", "import", "--db", str(db), "--spin", str(p), "--name", "patch"]).code == 0
    data = spinner / "sim" / "outboard.csv"
    out = tmp_path / "L1.csv"
    res = run_cli(["apply", str(data), "--store", str(db), "--out", str(out), "--no-progress"])
    assert res.code == 0, res.stderr
    assert "hides set 1" in res.stderr
    _, s_old, b_old, covered = _expected(data, INTERVALS)
    _, s_new, b_new, in_new = _expected(data, newer)
    df = pd.read_csv(out)
    assert in_new.sum() > 100 and (in_new <= covered).all()
    for frame, new, old in (("sensor", s_new, s_old), ("sc", b_new, b_old)):
        want = np.where(in_new[:, None], new, old)
        assert np.abs(_cols(df, frame)[covered] - want[covered]).max() <= 1e-9


def test_a_spin_json_on_telemetry_and_telemetry_calibrations_on_spinner_data_are_refused(spinner, tmp_path):
    tel = tmp_path / "tel"
    tel.mkdir()
    assert run_cli(["simulate", "telemetry", "--samples", "100", "--out", str(tel / "l0.csv"),
                    "--calibration-dir", str(tel)]).code == 0
    out = tmp_path / "x.csv"
    res = run_cli(["apply", str(tel / "l0.csv"), "--calibration", str(spinner / "SPIN.json"), "--out", str(out)])
    assert res.code == 2 and len(res.stderr.strip().splitlines()) == 1 and "spinner data only" in res.stderr
    assert "Traceback" not in res.stderr and not out.exists()
    res = run_cli(["apply", str(spinner / "sim" / "outboard.csv"), "--ground", str(tel / "RESULT.json"),
                   "--offsets", str(tel / "OFFSETS.json"), "--out", str(out)])
    assert res.code == 2 and "a spin calibration (SPIN.json)" in res.stderr and not out.exists()
    db = tmp_path / "cal.sqlite"  # a store with both: spinner data take the spin sets, telemetry the others
    assert run_cli(["store", "import", "--db", str(db), "--ground", str(tel / "RESULT.json"), "--offsets",
                    str(tel / "OFFSETS.json")]).code == 0
    res = run_cli(["apply", str(spinner / "sim" / "outboard.csv"), "--store", str(db), "--out", str(out),
                   "--instrument", "selene-lmag"])
    assert res.code == 2 and "spin calibrations (SPIN.json)" in res.stderr and not out.exists()
    assert run_cli(["store", "import", "--db", str(db), "--spin", str(spinner / "SPIN.json")]).code == 0
    res = run_cli(["apply", str(spinner / "sim" / "outboard.csv"), "--store", str(db), "--out", str(out),
                   "--instrument", "spinner", "--no-progress"])
    assert res.code == 0 and "spin #2 interval 1" in res.stderr, res.stderr
    res = run_cli(["apply", str(tel / "l0.csv"), "--store", str(db), "--out", str(tmp_path / "t.csv"),
                   "--instrument", "selene-lmag", "--no-progress"])
    assert res.code == 0 and "ground #1" in res.stderr, res.stderr  # the telemetry still takes its own set


def test_spinner_cdf_data_through_apply_equal_the_spin_correction(tmp_path):
    assert run_cli(["simulate", "spinner", "--out", str(tmp_path / "c"), "--seed", "4", "--hours", "0.5",
                    "--format", "cdf"]).code == 0
    data = tmp_path / "c" / "outboard.cdf"
    iv = [{**INTERVALS[0], "end": "2026-01-01T00:30:00Z"}]
    spin = tmp_path / "SPIN.json"
    spin.write_text(json.dumps(_spin_doc(iv)))
    out = tmp_path / "L1.csv"
    res = run_cli(["apply", str(data), "--calibration", str(spin), "--out", str(out), "--no-progress"])
    assert res.code == 0, res.stderr
    _, s, b, covered = _expected(data, iv)
    df = pd.read_csv(out)
    assert covered.all() and (df["quality"] == 0).all()
    assert np.abs(_cols(df, "sensor") - s).max() <= 1e-9 and np.abs(_cols(df, "sc") - b).max() <= 1e-9
