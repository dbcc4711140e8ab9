"""IMAP MAG past L1B against imap-processing 1.0.40 (issue 22 item 4).

* ``mag_l1c`` (IMAP's own L1C) on fluxcal's L1B CDF of the oracle's L1A (MAGo and MAGi, the shipped
  calibration and a modified one) and on imap-processing's own L1B of the same L1A: the L1C
  ``epoch``, ``compression_flags`` and ``generated_flag`` equal, ``vectors`` to 1e-9 nT.
* IMAP's L1D and L2 application functions (``tests/oracle/imap_l1cd_oracle.py``: L2 matrices and
  offsets per sensor and range, spin-average offsets, gradiometry with a full 3x3 factor, L2
  per-vector offsets and time deltas) against :mod:`fluxcal.calibration.imap_l2` on the same inputs, to
  1e-9 nT; IMAP's transposed gradiometer factor and float64 L2 times only with ``imap_compat=True``.

Frames: no rotation is involved (IMAP's functions take vectors in the frame they are given).
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from fluxcal.calibration.imap_l2 import (
    IMAP_FILLVAL,
    apply_gradiometry,
    apply_l1d_calibration,
    apply_l2_offsets,
    apply_spin_offsets,
)
from fluxcal.pipeline.l1 import read_l1
from tests.catalogue.harness import run_cli
from tests.unit.test_imap_oracle import ORACLE, WHY

ROOT = Path(__file__).resolve().parents[2]
L1B_ORACLE = ROOT / "tests" / "oracle" / "imap_mag_oracle.py"
L1CD_ORACLE = ROOT / "tests" / "oracle" / "imap_l1cd_oracle.py"
TOL_NT = 1e-9
DAY = "2024-06-15"
SIM_DAY = "2026-01-01"  # the day of fluxcal's simulated spinner
L1C_CASES = ("mago-shipped", "magi-shipped", "mago-modified", "magi-modified")

pytestmark = [pytest.mark.slow, pytest.mark.skipif(ORACLE is None, reason=WHY or "no oracle")]


def _spin_roundtrip_input(work: Path) -> dict:
    """fluxcal determines (simulate spinner, spin fit per hour) and writes IMAP's L2 offsets CDF for the data."""
    import pandas as pd

    from fluxcal.calibration.imap_l2 import spin_l2_offsets, write_l2_offsets_cdf
    from fluxcal.io.tt2000 import datetime64_to_tt2000

    sim = work / "spinner"
    assert run_cli(["simulate", "spinner", "--out", sim, "--seed", "3", "--hours", "2", "--no-progress"]).code == 0
    run = run_cli(["spin", "fit", sim / "outboard.csv", "--out", sim / "SPIN.json", "--interval-hours", "1",
                   "--no-progress"])
    assert run.code == 0, run.stderr
    df = pd.read_csv(sim / "outboard.csv")
    t = pd.to_datetime(df["time"], format="ISO8601", utc=True).dt.tz_localize(None).astype("datetime64[ns]")
    tt = datetime64_to_tt2000(t.to_numpy())
    m = df[["bx", "by", "bz"]].to_numpy()
    r = spin_l2_offsets(sim / "SPIN.json", tt, m)
    write_l2_offsets_cdf(sim / "offsets.cdf", tt, r["offsets"], r["timedeltas"], r["quality_flag"],
                         r["quality_bitmask"])
    np.savez(sim / "input.npz", epoch=tt, vectors=m)
    return {"offsets_cdf": str(sim / "offsets.cdf"), "input_npz": str(sim / "input.npz")}


#: a non-symmetric 3x3 spacecraft-field factor (for which IMAP's transposition matters)
KAPPA_FULL = np.array([[0.5, 0.1, -0.05], [0.02, 0.45, 0.08], [-0.1, 0.03, 0.6]])


def _l1d_roundtrip_input(work: Path) -> list[dict]:
    """fluxcal determines both sensors' spin calibrations and kappa, and writes IMAP's L1D calibration CDF."""
    import pandas as pd

    from fluxcal.calibration.imap_l2 import spin_l1d_calibration, write_l1d_calibration_cdf
    from fluxcal.io.tt2000 import datetime64_to_tt2000

    sim = work / "spinner"
    d = {}
    for s, f in (("mago", "outboard"), ("magi", "inboard")):
        assert run_cli(["spin", "fit", sim / f"{f}.csv", "--out", sim / f"SPIN-{s}.json", "--no-progress"]).code == 0
        df = pd.read_csv(sim / f"{f}.csv")
        t = pd.to_datetime(df["time"], format="ISO8601", utc=True).dt.tz_localize(None).astype("datetime64[ns]")
        d[f"{s}_epoch"] = datetime64_to_tt2000(t.to_numpy())
        d[f"{s}_vectors"] = df[["bx", "by", "bz"]].to_numpy()
        d[f"{s}_range"] = np.zeros(len(df))
    np.savez(sim / "l1d-input.npz", **d)
    run = run_cli(["spin", "gradiometry", sim / "outboard.csv", sim / "inboard.csv", "--kind", "scalar",
                   "--spin-outboard", sim / "SPIN-mago.json", "--spin-inboard", sim / "SPIN-magi.json",
                   "--out", sim / "GRAD.json", "--no-progress"])
    assert run.code == 0, run.stderr
    jobs = []
    for name, kappa in (("fit", json.loads((sim / "GRAD.json").read_text())["kappa"]), ("full", KAPPA_FULL)):
        v = spin_l1d_calibration(sim / "SPIN-mago.json", sim / "SPIN-magi.json", kappa)
        (sim / name).mkdir()
        p = write_l1d_calibration_cdf(sim / name / "imap_mag_l1d-calibration_20260101_v001.cdf", v)
        jobs.append({"name": name, "calibration_cdf": str(p), "input_npz": str(sim / "l1d-input.npz"), "day": SIM_DAY,
                     "kappa": np.asarray(kappa, float).tolist()})
    return jobs


@pytest.fixture(scope="module")
def oracle(tmp_path_factory) -> tuple[Path, Path, dict]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    l1b = tmp_path_factory.mktemp("imap-l1b-oracle")
    res = subprocess.run([ORACLE, "-W", "ignore", str(L1B_ORACLE), str(l1b)], capture_output=True, text=True,
                         timeout=600, env=env)
    assert res.returncode == 0, res.stderr[-4000:]
    work = tmp_path_factory.mktemp("imap-l1cd")
    job: dict = {"day": DAY, "l1c": [], "functions": {"mago": str(l1b / "mago-shipped" / "l1b.cdf"),
                                                      "magi": str(l1b / "magi-shipped" / "l1b.cdf"), "seed": 22}}
    for case in L1C_CASES:
        d = l1b / case
        cal = next(p for p in d.glob("imap_mag_l1b-calibration_*.cdf"))
        out = work / f"fluxcal-{case}.cdf"
        run = run_cli(["apply", d / "l1a.cdf", "--calibration", cal, "--out", out])
        assert run.code == 0, run.stderr
        job["l1c"] += [{"name": f"imap-{case}", "inputs": [str(d / "l1b.cdf")]},
                       {"name": f"fluxcal-{case}", "inputs": [str(out)]}]
    job["l2_roundtrip"] = _spin_roundtrip_input(work)
    job["l1d_roundtrip"] = _l1d_roundtrip_input(work)
    (work / "job.json").write_text(json.dumps(job))
    res = subprocess.run([ORACLE, "-W", "ignore", str(L1CD_ORACLE), str(work / "out"), str(work / "job.json")],
                         capture_output=True, text=True, timeout=600, env=env)
    assert res.returncode == 0, res.stderr[-4000:]
    return l1b, work, json.loads((work / "out" / "manifest.json").read_text())


@pytest.mark.parametrize("case", L1C_CASES)
def test_imap_mag_l1c_takes_fluxcal_l1b(oracle, case):
    _, work, manifest = oracle
    assert manifest["imap_processing"] == "1.0.40"
    a = dict(np.load(work / "out" / f"l1c-fluxcal-{case}.npz"))
    b = dict(np.load(work / "out" / f"l1c-imap-{case}.npz"))
    assert a["epoch"].size == b["epoch"].size > 1000
    np.testing.assert_array_equal(a["epoch"], b["epoch"])
    np.testing.assert_array_equal(a["compression_flags"], b["compression_flags"])
    np.testing.assert_array_equal(a["generated_flag"], b["generated_flag"])
    np.testing.assert_array_equal(a["vectors"][:, 3], b["vectors"][:, 3])
    assert np.abs(a["vectors"][:, :3] - b["vectors"][:, :3]).max() <= TOL_NT


def test_fluxcal_l1b_has_imap_layout_beside_its_own(oracle):
    import cdflib

    l1b, work, _ = oracle
    f = cdflib.CDF(str(work / "fluxcal-mago-shipped.cdf"))
    i = cdflib.CDF(str(l1b / "mago-shipped" / "l1b.cdf"))
    g, gi = f.globalattsget(), i.globalattsget()
    assert g["Logical_source"] == ["imap_mag_l1b_norm-mago"] == gi["Logical_source"]
    for k in ("is_mago", "is_active", "all_vectors_primary", "vectors_per_second", "missing_sequences"):
        assert [str(x) for x in g[k]] == [str(x) for x in gi[k]], k
    v = f.varget("vectors")
    # B_sensor is stored once, as vectors[:, :3]; fluxcal's L1 reader takes it from there
    assert "B_sensor" not in f.cdf_info().zVariables
    np.testing.assert_array_equal(v[:, :3], read_l1(work / "fluxcal-mago-shipped.cdf").b_sensor)
    np.testing.assert_array_equal(v[:, 3], f.varget("range"))
    np.testing.assert_array_equal(f.varget("epoch"), f.varget("Epoch"))
    np.testing.assert_array_equal(f.varget("epoch"), i.varget("epoch"))
    np.testing.assert_array_equal(f.varget("compression_flags"), i.varget("compression_flags"))
    assert np.abs(v - i.varget("vectors")).max() <= TOL_NT


@pytest.fixture(scope="module")
def fn(oracle):
    return dict(np.load(oracle[1] / "out" / "functions.npz"))


def test_l1d_matrices_and_offsets(fn):
    lo = apply_l1d_calibration(fn["mago_vectors"], fn["m_o"], fn["offsets"], "MAGo")
    li = apply_l1d_calibration(fn["magi_vectors"], fn["m_i"], fn["offsets"], "MAGi")
    assert np.abs(lo - fn["l1d_o"]).max() <= TOL_NT and np.abs(li - fn["l1d_i"]).max() <= TOL_NT
    assert set(np.unique(fn["mago_vectors"][:, 3])) == {0.0, 1.0, 2.0, 3.0}


def test_l1d_spin_offsets(fn):
    for s in ("o", "i"):
        got = apply_spin_offsets(fn[f"mag{s}_epoch"], fn[f"l1d_{s}"], fn["sp_epoch"], fn["sp_x"], fn["sp_y"],
                                 float(fn["factor"]))
        ref = fn[f"spin_{s}"]
        np.testing.assert_array_equal(got == IMAP_FILLVAL, ref == IMAP_FILLVAL)
        assert np.abs(got - ref).max() <= TOL_NT
        assert np.any(got[:, :2] != fn[f"l1d_{s}"][:, :2])


def test_l1d_gradiometry_transposed_only_in_compat(fn):
    k = fn["kappa"]
    assert np.abs(k - k.T).max() > 1e-3  # a factor for which the transposition matters
    g, d = apply_gradiometry(fn["mago_epoch"], fn["l1d_o"], fn["magi_epoch"], fn["l1d_i"], k, imap_compat=True)
    assert np.abs(d - fn["grad_diff"]).max() <= TOL_NT
    assert np.abs(g - fn["grad_out"]).max() <= TOL_NT
    # fluxcal's convention B_o - K d: IMAP's own code given K^T; the default differs from IMAP's by (K - K^T) d
    g_t, _ = apply_gradiometry(fn["mago_epoch"], fn["l1d_o"], fn["magi_epoch"], fn["l1d_i"], k.T, imap_compat=True)
    np.testing.assert_allclose(g_t, fn["l1d_o"] - fn["grad_diff"] @ k.T, rtol=0, atol=TOL_NT)
    g0, d0 = apply_gradiometry(fn["mago_epoch"], fn["l1d_o"], fn["magi_epoch"], fn["l1d_i"], k)
    np.testing.assert_allclose(g0, fn["l1d_o"] - d0 @ k.T, rtol=0, atol=TOL_NT)
    assert np.abs(g0 - fn["grad_out"]).max() > 1.0


def test_l2_offsets_and_time_deltas(fn):
    t_ref, v_ref = fn["l2_t"], fn["l2_vec"]
    assert t_ref.dtype == np.float64  # IMAP's L2 time is a float64 sum
    t, v = apply_l2_offsets(fn["mago_epoch"], fn["l1d_o"], fn["l2_off"], fn["l2_td"], imap_compat=True)
    assert np.abs(v - v_ref).max() <= TOL_NT
    np.testing.assert_array_equal(t, np.round(t_ref).astype(np.int64))
    t_exact, v2 = apply_l2_offsets(fn["mago_epoch"], fn["l1d_o"], fn["l2_off"], fn["l2_td"])
    np.testing.assert_array_equal(v2, v)
    np.testing.assert_array_equal(t_exact, fn["mago_epoch"] + np.round(fn["l2_td"] * 1e9).astype(np.int64))
    # float64 at ~7.7e17 ns has 128 ns steps (the epoch cast, then the sum): IMAP is off the exact sum by <= 128 ns
    off = np.abs(t - t_exact)
    assert 0 < off.max() <= 128


def test_spin_calibration_roundtrip_through_imap_l2(oracle):
    """fluxcal determines (spin fit), writes IMAP's L2 offsets CDF; IMAP's MagL2 applies it = fluxcal's own L2."""
    from fluxcal.calibration.spin import calibrations_from_spin
    from fluxcal.io.tt2000 import tt2000_to_datetime64

    work = oracle[1]
    sim = work / "spinner"
    spin = json.loads((sim / "SPIN.json").read_text())
    assert len(spin["intervals"]) == 2 and any("k_yy" in iv["determined"] for iv in spin["intervals"])
    data = np.load(sim / "input.npz")
    imap = np.load(work / "out" / "l2-roundtrip.npz")
    t = tt2000_to_datetime64(data["epoch"]).astype(np.int64)
    own = np.full(data["vectors"].shape, np.nan)
    for cal in calibrations_from_spin(spin):
        k = cal.covers(t) & np.isnan(own[:, 0])
        own[k] = cal.apply(data["vectors"][k], np.zeros(int(k.sum())), t[k], with_sigma=False)["b_sensor"]
    assert np.isfinite(own).all() and np.all(imap["quality_flags"] == 0)
    assert np.abs(own - data["vectors"]).max() > 1.0  # fluxcal's numbers do something
    assert np.abs(imap["vectors"] - own).max() <= TOL_NT
    # zero time deltas; IMAP's float64 epoch is the input's to its 128 ns steps
    assert np.abs(np.round(imap["epoch"]).astype(np.int64) - data["epoch"]).max() <= 128


@pytest.mark.parametrize("name", ["fit", "full"])
def test_spin_calibration_roundtrip_through_imap_l1d(oracle, name):
    """fluxcal determines (spin fit of both sensors, kappa), writes IMAP's L1D calibration CDF; IMAP reads it with
    its own MagAncillaryCombiner/MagL1dConfiguration and applies it = fluxcal's own corrections."""
    from fluxcal.calibration.spin import calibrations_from_spin
    from fluxcal.io.tt2000 import tt2000_to_datetime64

    work = oracle[1]
    sim = work / "spinner"
    job = next(j for j in json.loads((work / "job.json").read_text())["l1d_roundtrip"] if j["name"] == name)
    d = np.load(sim / "l1d-input.npz")
    imap = np.load(work / "out" / f"l1d-roundtrip-{name}.npz")
    own = {}
    for s in ("mago", "magi"):
        (cal,) = calibrations_from_spin(sim / f"SPIN-{s}.json")
        t = tt2000_to_datetime64(d[f"{s}_epoch"]).astype(np.int64)
        assert cal.covers(t).all()
        own[s] = cal.apply(d[f"{s}_vectors"], np.zeros(t.size), t, with_sigma=False)["b_sensor"]
        assert np.abs(own[s] - d[f"{s}_vectors"]).max() > 1.0
        assert np.abs(imap[s] - own[s]).max() <= TOL_NT
    kappa = np.asarray(job["kappa"])
    g, _ = apply_gradiometry(d["mago_epoch"], own["mago"], d["magi_epoch"], own["magi"], kappa)
    assert np.abs(g - own["mago"]).max() > 0.1
    assert np.abs(imap["corrected"] - g).max() <= TOL_NT
    np.testing.assert_array_equal(imap["gradiometer_factor"], (kappa * np.eye(3) if kappa.ndim == 0 else kappa).T)
