"""``fluxcal apply L0.(csv|cdf) --calibration CAL.json --out L1.(csv|cdf|nc)`` for a non-IMAP instrument.

Cross-check (exact): the SELENE fits of the demo's kind (ground, offsets, alignment, fitted here in
memory from the simulators) give
  (a) RESULT.json, OFFSETS.json, ALIGNMENT.json (the contract documents of those fits), and
  (b) CAL.json = ``Calibration.from_results(ground, offsets, alignment).to_json()``;
``apply --ground/--offsets/--alignment --alignment-source trend`` with (a) and ``apply --calibration`` with (b)
must write the same L1 (every field, sigma, flag and time) to 1e-12 nT, through the CLI.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from fluxcal.calibration import AlignmentDocument, Calibration, GroundDocument, OffsetsDocument
from fluxcal.pipeline.l1 import read_l1
from tests.catalogue.harness import run_cli

FIELDS = ("b_sensor", "b_sc", "sigma_sensor", "sigma_sc")


@pytest.fixture(scope="module")
def calibrations(tmp_path_factory) -> dict[str, Path]:
    """The fits in memory, written both ways, and an L0 day fragment (CSV and CDF) covering all four ranges."""
    from fluxcal.ground import GroundFitter
    from fluxcal.inflight import fit_events
    from fluxcal.offsets import Sensitivities, ShieldCampaign, fit_shield_campaign
    from fluxcal.profile import COIL_ANGLE_KEYS, SENSOR_ANGLE_KEYS, load_profile
    from fluxcal.simulate.ground import simulate_ground
    from fluxcal.simulate.samc import simulate_samc
    from fluxcal.simulate.shield import simulate_shield
    from fluxcal.simulate.telemetry import simulate_telemetry, write_l0_cdf, write_l0_csv

    d = tmp_path_factory.mktemp("caljson")
    prof = load_profile("selene-lmag")
    sens = np.radians([prof.sensor_angles_deg[k] for k in SENSOR_ANGLE_KEYS])
    coil = np.radians([prof.coil_angles_deg[k] for k in COIL_ANGLE_KEYS])
    truth = {r: np.concatenate([s.sensitivity, sens, coil]) for r, s in prof.ranges.items()}
    ground = GroundFitter(random_state=0).fit(
        simulate_ground(prof, seed=11, truth=truth, samples_per_level=16).campaign())
    gdoc = GroundDocument.from_result(ground)
    shield, _ = simulate_shield(prof, seed=12, samples_per_block=16)
    camp = ShieldCampaign(path=Path("<sim>"), profile=prof, orientations=shield.orientations,
                          orientation=shield.orientation, range=shield.range, temperature_C=shield.temperature_C,
                          digits=shield.digits, block=None, data_path=Path("<sim>"))
    ocal = Sensitivities({r: np.array(g.sensitivity) for r, g in gdoc.ranges.items()},
                         {r: np.array(g.sensitivity_sigma) for r, g in gdoc.ranges.items()},
                         np.array(gdoc.c_epsilon), "in memory")
    offsets = fit_shield_campaign(camp, ocal)
    samc = simulate_samc(n_events=6, seed=13, spacing_s=300.0, start_utc="2007-12-31T23:50:00")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        align = fit_events(samc.columns, prof)
    from fluxcal import __version__

    files = {"ground": d / "RESULT.json", "offsets": d / "OFFSETS.json", "alignment": d / "ALIGNMENT.json",
             "cal": d / "CAL.json", "cal_events": d / "CAL_events.json"}
    gdoc.to_json(files["ground"])
    OffsetsDocument.from_results(offsets, prof, ocal, version=__version__).to_json(files["offsets"])
    AlignmentDocument.from_fit(align, prof.name, __version__).to_json(files["alignment"])
    Calibration.from_results(ground, offsets, align, prof, alignment_source="trend").to_json(files["cal"])
    Calibration.from_results(ground, offsets, align, prof, alignment_source="events").to_json(files["cal_events"])
    sim = simulate_telemetry(n=4096, seed=14, noise_nT=0.05)
    files["l0_csv"] = write_l0_csv(d / "l0.csv", sim)
    files["l0_cdf"] = write_l0_cdf(d / "l0.cdf", sim)
    return files


def _apply(argv: list) -> None:
    res = run_cli(["apply", *argv, "--no-progress"])
    assert res.code == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["records"] == 4096


@pytest.mark.parametrize(("l0", "suffix"), [("l0_csv", ".csv"), ("l0_cdf", ".cdf"), ("l0_cdf", ".nc")])
def test_calibration_json_gives_the_same_l1_as_the_documents(calibrations, tmp_path, l0, suffix):
    f = calibrations
    a, b = tmp_path / f"docs{suffix}", tmp_path / f"cal{suffix}"
    _apply([f[l0], "--ground", f["ground"], "--offsets", f["offsets"], "--alignment", f["alignment"],
            "--alignment-source", "trend", "--out", a])
    _apply([f[l0], "--calibration", f["cal"], "--out", b])
    da, db = read_l1(a), read_l1(b)
    assert np.array_equal(da.time, db.time)
    assert np.array_equal(da.quality, db.quality)
    assert np.array_equal(da.range_index, db.range_index)
    for name in FIELDS:
        x, y = getattr(da, name), getattr(db, name)
        assert np.array_equal(np.isnan(x), np.isnan(y)), name
        ok = ~np.isnan(x)
        assert ok.sum() > 3000, name  # a real L1, not all NaN
        assert np.max(np.abs(x[ok] - y[ok])) <= 1e-12, name
    assert len(set(da.range_index.tolist())) == 4  # all four ranges went through
    assert np.count_nonzero(da.quality) > 0      # range switches and saturation spikes are flagged


def test_the_comparison_sees_a_different_alignment(calibrations, tmp_path):
    """The per-event alignment (not the trend) changes b_sc by far more than the tolerance above."""
    f = calibrations
    a, b = tmp_path / "trend.cdf", tmp_path / "events.cdf"
    _apply([f["l0_cdf"], "--calibration", f["cal"], "--out", a])
    _apply([f["l0_cdf"], "--calibration", f["cal_events"], "--out", b])
    da, db = read_l1(a), read_l1(b)
    ok = ~np.isnan(da.b_sc) & ~np.isnan(db.b_sc)
    assert np.max(np.abs(da.b_sc[ok] - db.b_sc[ok])) > 1e-6
    np.testing.assert_array_equal(da.b_sensor, db.b_sensor)  # the rotation is the only difference


def test_calibration_json_names_the_sensor_and_instrument(calibrations):
    cal = Calibration.from_json(calibrations["cal"])
    assert cal.instrument == "selene-lmag"
    assert list(cal.sensors) == ["MGF-S"]


def _one_line_error(argv: list) -> str:
    res = run_cli(["apply", *argv, "--no-progress"])
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.code == 2 and len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    return lines[0]


def test_calibration_json_of_another_instrument_is_refused(calibrations, tmp_path):
    out = tmp_path / "l1.cdf"
    msg = _one_line_error([calibrations["l0_csv"], "--calibration", calibrations["cal"], "--instrument", "imap-mag",
                           "--out", out])
    assert "CAL.json" in msg and "imap-mag" in msg and "selene-lmag" in msg
    assert not out.exists()


def test_two_sensor_calibration_json_for_a_fluxcal_l0_is_refused(calibrations, tmp_path):
    from fluxcal.calibration.imap import builtin_calibration_path, from_imap_cdf

    cal = tmp_path / "IMAP.json"
    from_imap_cdf(builtin_calibration_path()).to_json(cal)
    out = tmp_path / "l1.cdf"
    msg = _one_line_error([calibrations["l0_csv"], "--calibration", cal, "--out", out])
    assert "IMAP.json" in msg and "sensors" in msg and "MAGo" in msg
    assert not out.exists()


def test_calibration_json_and_ground_together_are_refused(calibrations, tmp_path):
    msg = _one_line_error([calibrations["l0_csv"], "--calibration", calibrations["cal"], "--ground",
                           calibrations["ground"], "--out", tmp_path / "l1.cdf"])
    assert "--calibration" in msg and "--ground" in msg


def test_a_folder_with_calibration_json_equals_each_files_own_apply(calibrations, tmp_path):
    """``apply FOLDER --calibration CAL.json --out DIR``: the CAL.json loaded once for every L0 of the folder (CSV
    and CDF), each output the same as that file's own ``apply --calibration`` to the bit."""
    import shutil

    f = calibrations
    folder, out = tmp_path / "l0", tmp_path / "l1"
    folder.mkdir()
    out.mkdir()
    shutil.copy(f["l0_csv"], folder / "day_a.csv")
    shutil.copy(f["l0_cdf"], folder / "day_b.cdf")
    res = run_cli(["apply", folder, "--calibration", f["cal"], "--out", out, "--format", "nc", "--no-progress"])
    assert res.code == 0, res.stderr
    assert json.loads(res.stdout.strip().splitlines()[-1])["files"] == 2
    for name in ("day_a.csv", "day_b.cdf"):
        one = tmp_path / f"{name}.nc"
        _apply([folder / name, "--calibration", f["cal"], "--out", one])
        da, db = read_l1(out / f"{name.split('.')[0]}_l1.nc"), read_l1(one)
        assert np.array_equal(da.time, db.time) and np.array_equal(da.quality, db.quality)
        for field in FIELDS:
            np.testing.assert_array_equal(getattr(da, field), getattr(db, field), err_msg=f"{name}: {field}")
