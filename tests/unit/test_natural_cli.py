"""End to end: `simulate solarwind` → `offset inflight`, `simulate scalar` → `scalar fit`, CDF inputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.catalogue.harness import run_cli

XYZ = ("x", "y", "z")
SCALAR = ("scale_x", "scale_y", "scale_z", "offset_x_nT", "offset_y_nT", "offset_z_nT",
          "nonorth_xy_deg", "nonorth_xz_deg", "nonorth_yz_deg")
DATA = Path(__file__).resolve().parent.parent / "data"


def _check_offsets_contract(d: dict, rng: str = "0") -> None:
    """CONTRACT §2/§6 keys (a copy of the contract checker's rules; tests never read shared/)."""
    v = d["ranges"][rng]
    for k in ("offset_nT", "offset_sigma_nT", "temperature_slope_nT_per_C", "temperature_slope_sigma"):
        assert all(isinstance(v[k][a], float) for a in XYZ), k
    assert all(v["temperature_dependence_significant"][a] is False for a in XYZ)
    for k in ("method", "intervals_used", "valid_from", "valid_to", "instrument", "fluxcal_version"):
        assert k in d, k
    assert d["valid_from"].endswith("Z") and np.datetime64(d["valid_from"][:-1]) < np.datetime64(d["valid_to"][:-1])


def test_offset_inflight_end_to_end(tmp_path):
    data, truth, out = tmp_path / "sw.csv", tmp_path / "truth.json", tmp_path / "off.json"
    res = run_cli(["simulate", "solarwind", "--duration-s", "14400", "--offset", "1.5,-0.7,0.3", "--seed", "3",
                   "--out", data, "--truth", truth])
    assert res.code == 0, res.stderr
    res = run_cli(["offset", "inflight", data, "--out", out, "--interval-s", "900"])
    assert res.code == 0, res.stderr
    d = json.loads(out.read_text())
    _check_offsets_contract(d)
    v = d["ranges"]["0"]
    true = json.loads(truth.read_text())["offset_nT"]
    for a in XYZ:
        assert abs(v["offset_nT"][a] - true[a]) < 3 * v["offset_sigma_nT"][a]
    assert d["method"] == "belcher" and d["intervals_used"] >= 14 and d["interval_s"] == 900
    assert d["valid_from"].startswith("2008-01-01T00:00:00") and d["instrument"] == "selene-lmag"
    assert len(d["intervals"]) == 16


@pytest.mark.parametrize("method", ["davis-smith", "belcher"])
def test_offset_inflight_options(tmp_path, method):
    data, out = tmp_path / "sw.csv", tmp_path / "off.json"
    assert run_cli(["simulate", "solarwind", "--duration-s", "7200", "--out", data]).code == 0
    res = run_cli(["offset", "inflight", data, "--out", out, "--range", "2", "--method", method,
                   "--combine", "weighted"])
    assert res.code == 0, res.stderr
    d = json.loads(out.read_text())
    _check_offsets_contract(d, "2")
    assert d["method"] == method and list(d["ranges"]) == ["2"]


def _write_l1_cdf(path: Path, time: np.ndarray, b: np.ndarray, quality: np.ndarray) -> None:
    """An L1 CDF laid out like CONTRACT §5 (Epoch, B_sensor, B_sensor_sigma, B_sc, quality)."""
    import cdflib

    w = cdflib.cdfwrite.CDF(str(path), cdf_spec={"Majority": "Row_major", "Compressed": False})
    try:
        ep = cdflib.cdfepoch.compute_tt2000([2008, 1, 1, 0, 0, 0, 0, 0, 0]) + (
            (time - time[0]).astype("timedelta64[ns]").astype(np.int64))
        spec = {"Num_Elements": 1, "Rec_Vary": True}
        w.write_var({"Variable": "Epoch", "Data_Type": w.CDF_TIME_TT2000, "Dim_Sizes": [], **spec},
                    {"FIELDNAM": "Epoch"}, ep)
        for name, arr in (("B_sensor", b), ("B_sensor_sigma", np.full_like(b, 0.1)), ("B_sc", -b)):
            w.write_var({"Variable": name, "Data_Type": w.CDF_DOUBLE, "Dim_Sizes": [3], **spec},
                        {"DEPEND_0": "Epoch", "UNITS": "nT"}, arr)
        w.write_var({"Variable": "quality", "Data_Type": w.CDF_UINT2, "Dim_Sizes": [], **spec},
                    {"DEPEND_0": "Epoch"}, quality.astype(np.uint16))
    finally:
        w.close()


def test_offset_inflight_reads_an_l1_cdf_and_skips_bad_quality(tmp_path):
    from fluxcal.simulate.solarwind import simulate_solar_wind

    sw = simulate_solar_wind(duration_s=7200, offset_nT=(0.4, 0.9, -1.1), seed=12)
    b = sw.b_meas.copy()
    q = np.zeros(len(b), dtype=np.uint16)
    q[100:110] = 4
    b[100:110] = 1e4              # saturated samples flagged bad must be ignored
    path, out = tmp_path / "l1.cdf", tmp_path / "off.json"
    _write_l1_cdf(path, sw.time, b, q)
    res = run_cli(["offset", "inflight", path, "--out", out])
    assert res.code == 0, res.stderr
    d = json.loads(out.read_text())
    v = d["ranges"]["0"]
    assert d["samples_dropped"] == 10 and d["samples"] == 7190
    for a, t in zip(XYZ, sw.offset_nT, strict=True):
        assert abs(v["offset_nT"][a] - t) < 3 * v["offset_sigma_nT"][a]


def test_scalar_fit_end_to_end(tmp_path):
    data, truth, out = tmp_path / "sc.csv", tmp_path / "truth.json", tmp_path / "sc.json"
    assert run_cli(["simulate", "scalar", "--samples", "1500", "--seed", "2", "--out", data,
                    "--truth", truth]).code == 0
    res = run_cli(["scalar", "fit", data, "--out", out])
    assert res.code == 0, res.stderr
    d = json.loads(out.read_text())
    true = json.loads(truth.read_text())["parameters"]
    assert set(d["parameters"]) == set(SCALAR) == set(d["sigma"])
    for k in SCALAR:
        assert abs(d["parameters"][k] - true[k]) < 3 * d["sigma"][k], k
    assert d["undetermined"] == [] and d["condition_number"] < 10
    for k in ("residual_std_nT_before", "residual_std_nT_after", "residual_mean_nT_before", "residual_mean_nT_after"):
        assert isinstance(d[k], float)
    assert d["residual_std_nT_after"] < 0.2 < d["residual_std_nT_before"]


def test_scalar_fit_hold(tmp_path):
    data, out = tmp_path / "sc.csv", tmp_path / "sc.json"
    assert run_cli(["simulate", "scalar", "--samples", "500", "--out", data]).code == 0
    res = run_cli(["scalar", "fit", data, "--out", out, "--hold", "scale_x=1.002,nonorth_yz_deg"])
    assert res.code == 0, res.stderr
    d = json.loads(out.read_text())
    assert d["parameters"]["scale_x"] == 1.002 and d["sigma"]["scale_x"] == 0.0
    assert d["held"] == {"scale_x": 1.002, "nonorth_yz_deg": 0.0} and len(d["free"]) == 7


def test_scalar_fit_real_cdf_excerpt(tmp_path):
    out = tmp_path / "wic.json"
    res = run_cli(["scalar", "fit", DATA / "conrad_wic_2024-05-10T17_900s.cdf", "--out", out,
                   "--instrument", "conrad-wic-lemi036"])
    assert res.code == 0, res.stderr
    d = json.loads(out.read_text())
    assert d["samples"] == 900 and len(d["undetermined"]) >= 7 and d["condition_number"] > 1e5
    assert d["instrument"] == "conrad-wic-lemi036"


def test_help_has_examples():
    for argv in (["offset", "inflight", "--help"], ["scalar", "fit", "--help"],
                 ["simulate", "solarwind", "--help"], ["simulate", "scalar", "--help"]):
        res = run_cli(argv)
        assert res.code == 0 and "example:" in res.stdout


def test_inflight_offsets_feed_apply_round_trip(tmp_path):
    """Telemetry with known sensor-frame offsets → `apply` with zero offsets → `offset inflight
    --frame sensor --previous` → offsets that `apply` accepts and that recover the truth."""
    import dataclasses

    from fluxcal.simulate._truth import rotation_truth
    from fluxcal.simulate.solarwind import simulate_solar_wind
    from fluxcal.simulate.telemetry import digits_from_field, true_calibration, write_calibration_files

    truth = true_calibration(temperature_model=False)
    prev = dataclasses.replace(truth, offset=np.zeros_like(truth.offset))
    files = write_calibration_files(tmp_path, prev)
    sw = simulate_solar_wind(duration_s=4 * 3600, offset_nT=(0, 0, 0), seed=30)
    rot = rotation_truth(truth.alignment.nominal_rad + truth.alignment.deviation_rad[0])
    b_sc = sw.b_true @ rot          # B_sc = Rᵀ B_mirror, row-wise
    n = len(b_sc)
    digits, sat = digits_from_field(b_sc, np.zeros(n, np.int64), np.full(n, 20.0), truth)
    assert not sat.any()
    l0 = tmp_path / "l0.csv"
    ts = np.datetime_as_string(sw.time, unit="ms")
    l0.write_text("time,range,mx,my,mz\n" + "".join(
        f"{t}Z,0,{m[0]},{m[1]},{m[2]}\n" for t, m in zip(ts, digits, strict=True)))
    l1 = tmp_path / "l1.cdf"
    res = run_cli(["apply", l0, "--ground", files["ground"], "--offsets", files["offsets"], "--out", l1])
    assert res.code == 0, res.stderr
    out = tmp_path / "inflight.json"
    res = run_cli(["offset", "inflight", l1, "--frame", "sensor", "--ground", files["ground"],
                   "--previous", files["offsets"], "--out", out])
    assert res.code == 0, res.stderr
    d = json.loads(out.read_text())
    v = d["ranges"]["0"]
    for i, a in enumerate(XYZ):
        # this checks the chain (frames, signs, previous offsets), not the coverage (Monte Carlo
        # tests do that): 4 sigma plus the digit quantisation
        assert abs(v["offset_nT"][a] - truth.offset[0, i]) < 4 * v["offset_sigma_nT"][a] + 0.003, a
    # the store keeps the set with the validity interval of the data
    db = tmp_path / "cal.sqlite"
    res = run_cli(["store", "import", "--db", db, "--ground", files["ground"], "--offsets", out])
    assert res.code == 0, res.stderr
    listing = run_cli(["store", "list", "--db", db])
    assert listing.code == 0 and "2008-01-01T00:00:00" in listing.stdout and "2008-01-01T04:00:00" in listing.stdout
    # the new offsets are accepted by apply, and the residual offset of its output is ~0
    l1b = tmp_path / "l1b.cdf"
    res = run_cli(["apply", l0, "--ground", files["ground"], "--offsets", out, "--out", l1b])
    assert res.code == 0, res.stderr
    res = run_cli(["offset", "inflight", l1b, "--out", tmp_path / "resid.json"])
    resid = json.loads((tmp_path / "resid.json").read_text())["ranges"]["0"]
    for a in XYZ:
        assert abs(resid["offset_nT"][a]) < 4 * resid["offset_sigma_nT"][a] + 0.003


def test_offset_inflight_reads_an_l1_csv(tmp_path):
    from fluxcal.simulate.solarwind import simulate_solar_wind

    sw = simulate_solar_wind(duration_s=3 * 3600, offset_nT=(-0.3, 0.2, 0.6), seed=13)
    ts = np.datetime_as_string(sw.time, unit="ms")
    q = np.zeros(len(ts), int)
    q[5] = 1
    b = sw.b_meas.copy()
    b[5] = 999.0
    path = tmp_path / "l1.csv"
    rng = np.zeros(len(ts), int)
    rng[20:23] = 1                # samples of another range are not used for range 0
    b[20:23] = -500.0
    path.write_text("time,bx_sensor,by_sensor,bz_sensor,bx_sc,by_sc,bz_sc,quality,range\n" + "".join(
        f"{t}Z,{x:.5f},{y:.5f},{z:.5f},0,0,0,{qq},{r}\n" for t, (x, y, z), qq, r in zip(ts, b, q, rng, strict=True)))
    out = tmp_path / "off.json"
    res = run_cli(["offset", "inflight", path, "--out", out])
    assert res.code == 0, res.stderr
    d = json.loads(out.read_text())
    assert d["samples_dropped"] == 4
    for a, t in zip(XYZ, sw.offset_nT, strict=True):
        assert abs(d["ranges"]["0"]["offset_nT"][a] - t) < 3 * d["ranges"]["0"]["offset_sigma_nT"][a]


def test_scalar_fit_prior_file(tmp_path):
    """A prior from an earlier SCALAR.json: held parameters take its values."""
    data, truth, out = tmp_path / "sc.csv", tmp_path / "truth.json", tmp_path / "sc.json"
    assert run_cli(["simulate", "scalar", "--samples", "400", "--out", data, "--truth", truth]).code == 0
    res = run_cli(["scalar", "fit", data, "--out", out, "--prior", truth, "--hold", "nonorth_xy_deg"])
    assert res.code == 0, res.stderr
    d = json.loads(out.read_text())
    true = json.loads(truth.read_text())["parameters"]
    assert d["parameters"]["nonorth_xy_deg"] == true["nonorth_xy_deg"] and d["prior"] == true
    bad = tmp_path / "bad.json"
    bad.write_text('{"parameters": {"scale_x": 1}}')
    res = run_cli(["scalar", "fit", data, "--out", tmp_path / "x.json", "--prior", bad])
    assert res.code == 2 and "scale_y" in res.stderr and not (tmp_path / "x.json").exists()
