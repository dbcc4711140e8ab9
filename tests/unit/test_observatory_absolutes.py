"""DI-flux reduction (issue 23): USGS's BOU absolutes and baselines, and sigmas checked by seeded Monte Carlo."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pytest

from fluxcal.errors import InputError
from fluxcal.observatory.absolutes import DECLINATION_SIGNS, INCLINATION_TABLE, reduce_readings
from fluxcal.observatory.readings import Measurement, Reading, parse_readings, read_readings

DATA = Path(__file__).resolve().parents[1] / "data" / "observatory" / "usgs-bou"
#: numpy's assert_almost_equal(decimal=1), the tolerance of USGS's own test_BOU_20190702.
USGS_TOL = 1.5e-1


def _check_contract_d_baseline(rr):
    """Contract section 9, computed here independently: D baseline = D - atan2(e, h) at the mean
    variometer ordinates of the four declination positions."""
    ms = [m for m in rr.reading.measurements if m.measurement_type in DECLINATION_SIGNS]
    h, e = np.mean([m.h for m in ms]), np.mean([m.e for m in ms])
    d = rr.element("D")
    expected = (d.absolute - math.degrees(math.atan2(e, h)) + 180.0) % 360.0 - 180.0
    assert d.baseline == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("name", ["BOU20190702.json", "BOU20191001.json"])
def test_reproduces_usgs_absolutes_and_baselines(name):
    """USGS's stored absolutes (geomag-algorithms, etc/residual) against ours, every reduced reading.

    USGS's own test reproduces them with decimal=1; ours agree to the files' rounding (1e-7 of the
    stored values for D, 1e-3 nT for H and Z, the remainder is our reduction of the I positions
    to a common time, which USGS does not do).
    """
    red = reduce_readings(read_readings(DATA / name), name)
    n = 0
    for rr in red:
        if rr.status != "reduced":
            assert rr.reading.absolute("H").baseline is None  # USGS has none for these either
            continue
        n += 1
        for e, tol in (("D", 1e-4), ("H", 1e-3), ("Z", 1e-3)):
            ours, theirs = rr.element(e), rr.reading.absolute(e)
            assert abs(ours.absolute - theirs.absolute) < min(tol, USGS_TOL)
            # USGS stores D's baseline against the baseline-corrected h axis (baseline_usgs here)
            mine = ours.baseline_usgs if e == "D" else ours.baseline
            assert abs(mine - theirs.baseline) < min(tol, USGS_TOL)
            # the contract's D baseline (section 9) is within USGS's own tolerance of theirs too
            assert abs(ours.baseline - theirs.baseline) < USGS_TOL
            assert ours.sigma is not None and ours.sigma > 0
        _check_contract_d_baseline(rr)
    assert n == (4 if name == "BOU20190702.json" else 80)


def _synthetic_session(rng, n_sets, noise_deg, collim_d, collim_i, truth, residual_nT=0.0, hemisphere=1):
    """Readings simulated from known D, I, F and baselines through the position geometry.

    Each position's circle reading is the truth plus the set-independent instrument errors
    (collim: the u, k and u k contrasts) plus independent reading noise of ``noise_deg``.
    """
    hb, db, zb, pier = truth["hb"], truth["db"], truth["zb"], truth["pier"]
    az, mark_dir = 199.1383, 190.38
    t0 = datetime(2019, 10, 2, 13, 0, tzinfo=UTC)
    readings = []
    for s in range(n_sets):
        ms = []
        for name, off in (("FirstMarkUp", -180.0), ("FirstMarkDown", 0.0), ("SecondMarkUp", -180.0),
                          ("SecondMarkDown", 0.0)):
            ms.append(Measurement(name, (mark_dir + off + rng.normal(0, noise_deg)) % 360.0))
        t = t0 + timedelta(minutes=20 * s)
        for name, (k, u) in DECLINATION_SIGNS.items():
            t += timedelta(seconds=60)
            h, e, z = 20800 + rng.normal(0, 3), -54 + rng.normal(0, 2), 46930 + rng.normal(0, 3)
            hh = math.hypot(h + hb, e)
            d_true = db + math.degrees(math.atan2(e, h + hb))
            err = collim_d[0] * u + collim_d[1] * k + collim_d[2] * u * k + rng.normal(0, noise_deg)
            rho = math.degrees(math.asin(residual_nT / hh))
            direction = d_true - az + mark_dir + 90.0 * k + err
            angle = (direction - (180.0 if u > 0 else 0.0) - k * rho) % 360.0
            f = math.hypot(hh, z + zb) - pier
            ms.append(Measurement(name, angle, residual_nT, t, h, e, z, f))
        for name, (sg, off, c, k, u) in INCLINATION_TABLE.items():
            t += timedelta(seconds=60)
            h, e, z = 20800 + rng.normal(0, 3), -54 + rng.normal(0, 2), 46930 + rng.normal(0, 3)
            big_f = math.hypot(math.hypot(h + hb, e), z + zb)
            i_true = math.degrees(math.atan2(z + zb, math.hypot(h + hb, e)))
            err = collim_i[0] * u + collim_i[1] * k + collim_i[2] * u * k + rng.normal(0, noise_deg)
            rho = math.degrees(math.asin(residual_nT / big_f))
            angle = ((i_true + err - off) / sg - c * hemisphere * rho) % 360.0
            ms.append(Measurement(name, angle, residual_nT, t, h, e, z, big_f - pier))
        readings.append(Reading(measurements=tuple(ms), azimuth=az, hemisphere=hemisphere, pier_correction=pier,
                                index=s, metadata={"observer": "sim", "theodolite": "T1"}))
    return readings


TRUTH = {"hb": -76.9, "db": 8.585, "zb": 574.6, "pier": -22.0}


def _true_h_baseline(rr):
    """The contract's H baseline (H - h at the mean ordinates of the I positions) of the simulated field,
    whose horizontal intensity is |(h + hb, e)|: it differs from hb by about e^2 / 2H (0.07 nT)."""
    ms = [m for m in rr.reading.measurements if m.measurement_type in INCLINATION_TABLE]
    h, e = np.mean([m.h for m in ms]), np.mean([m.e for m in ms])
    return math.hypot(h + TRUTH["hb"], e) - h


@pytest.mark.parametrize("residual", [0.0, 7.5])
def test_recovers_truth_without_noise(residual):
    rs = _synthetic_session(np.random.default_rng(1), 3, 0.0, (0.1, -0.05, 0.03), (0.02, 0.01, -0.03), TRUTH,
                            residual)
    for rr in reduce_readings(rs):
        # the baselines of a noise-free set: to the nonlinearity of the small-angle model of the
        # instrument errors (1e-6 deg for 0.1 deg errors)
        # the simulation's db is USGS's convention (D = db + atan2(e, h + hb))
        assert rr.element("D").baseline_usgs == pytest.approx(TRUTH["db"], abs=1e-6)
        _check_contract_d_baseline(rr)
        assert rr.element("H").baseline == pytest.approx(_true_h_baseline(rr), abs=2e-3)
        assert rr.element("Z").baseline == pytest.approx(TRUTH["zb"], abs=2e-3)
        assert rr.declination_contrasts[0] == pytest.approx(0.1, abs=1e-6)
        assert rr.inclination_contrasts[2] == pytest.approx(-0.03, abs=1e-6)


def test_southern_hemisphere():
    """I negative (upward field): the positions' angles wrap, the residual term changes sign with the hemisphere."""
    south = {**TRUTH, "zb": -76930.0}
    rs = _synthetic_session(np.random.default_rng(3), 2, 0.0, (0.1, -0.05, 0.03), (0.02, 0.01, -0.03), south,
                            residual_nT=-12.0, hemisphere=-1)
    for rr in reduce_readings(rs):
        assert rr.inclination < -50.0
        assert rr.element("Z").baseline == pytest.approx(south["zb"], abs=2e-3)
        assert rr.element("D").baseline_usgs == pytest.approx(south["db"], abs=1e-6)
        _check_contract_d_baseline(rr)
        assert rr.inclination_contrasts[2] == pytest.approx(-0.03, abs=1e-6)
    # the same readings said to be northern: a constant residual is an offset, it cancels in the mean of the
    # four positions, but the k contrast (the sensor offset's) moves by twice the residual's angle
    right = reduce_readings(rs)[0]
    wrong = reduce_readings([dataclasses.replace(r, hemisphere=1) for r in rs])[0]
    rho = math.degrees(math.asin(12.0 / right.f))
    assert abs(wrong.inclination_contrasts[1] - right.inclination_contrasts[1]) == pytest.approx(2 * rho, rel=1e-3)
    assert wrong.element("Z").baseline == pytest.approx(right.element("Z").baseline, abs=1e-3)


def test_sigmas_are_honest_by_monte_carlo():
    """Seeded Monte Carlo: 300 sessions of 4 sets, 0.002 deg reading noise, large instrument errors.

    The normalised errors (estimate - truth) / sigma of D, H, Z pooled over every set must have
    mean square 1: sigma^2 estimated with 9 dof per session is unbiased, so the pooled mean of
    err^2 over the pooled mean of sigma^2 is 1 within its Monte Carlo spread (about
    sqrt(2/1200 + 2/2700) = 0.05 for each element; we allow 4 of those).
    """
    rng = np.random.default_rng(20240517)
    noise = 0.002
    sq = {e: [] for e in "DHZ"}
    var = {e: [] for e in "DHZ"}
    for _ in range(300):
        rs = _synthetic_session(rng, 4, noise, (0.09, -0.12, 0.15), (0.001, 0.002, -0.016), TRUTH)
        for rr in reduce_readings(rs):
            assert rr.sigma_basis.startswith("session: 4 sets, 9 dof")
            for e, true in (("D", TRUTH["db"]), ("H", _true_h_baseline(rr)), ("Z", TRUTH["zb"])):
                a = rr.element(e)
                sq[e].append(((a.baseline_usgs if e == "D" else a.baseline) - true) ** 2)
                var[e].append(a.sigma ** 2)
    for e in "DHZ":
        ratio = float(np.mean(sq[e]) / np.mean(var[e]))
        assert abs(ratio - 1.0) < 0.2, (e, ratio)
    # and the size: D's position mean has variance noise^2/4 plus the mark mean's noise^2/4
    assert np.sqrt(np.mean(var["D"])) == pytest.approx(noise * math.sqrt(0.5), rel=0.1)


def test_single_set_has_no_sigma_of_its_own():
    (r,) = _synthetic_session(np.random.default_rng(2), 1, 0.002, (0.1, 0, 0), (0, 0, 0.02), TRUTH)
    (rr,) = reduce_readings([r])
    assert rr.element("D").sigma is None and rr.sigma_basis.startswith("none")


def test_bad_readings_are_refused_with_one_line():
    doc = json.loads((DATA / "BOU20190702.json").read_text())
    no_marks = copy.deepcopy(doc)
    no_marks[1]["measurements"] = [m for m in no_marks[1]["measurements"] if "Mark" not in m["measurement_type"]]
    with pytest.raises(InputError, match=r"^x.json: reading 1: expected mark positions"):
        reduce_readings(parse_readings(no_marks, "x.json"), "x.json")
    partial = copy.deepcopy(doc)
    partial[2]["measurements"][6]["z"] = None
    with pytest.raises(InputError, match=r"reading 2 \(WestUp\): expected the time and the variometer ordinates"):
        reduce_readings(parse_readings(partial, "x.json"), "x.json")
    blank = copy.deepcopy(doc[0])
    for m in blank["measurements"]:
        m.update(time=None, h=None, e=None, z=None, f=None)
    with pytest.raises(InputError, match="only blank readings"):
        reduce_readings(parse_readings(blank, "x.json"), "x.json")


def test_sigmas_against_the_real_scatter_of_baselines_within_sessions():
    """BOU20191001: an independent check on real data.  The sigmas come from the scatter of the
    instrument-error contrasts; the baselines of the sets of one session scatter by the noise of the
    mean (and any drift within the session).  Their spread about the session mean, over the sigma
    (times sqrt(n / (n - 1))), must have rms about 1: 59 degrees of freedom (+-0.1) and sigmas from
    9 dof (a t-like inflation up to 1.13) allow [0.5, 1.5].  Found: D 0.77, H 0.98, Z 1.00 (D's
    sigma is conservative: a drift of the sensor offset within a session moves the contrasts, not
    the mean)."""
    red = [r for r in reduce_readings(read_readings(DATA / "BOU20191001.json")) if r.status == "reduced"]
    sessions: dict[str, list] = {}
    for r in red:
        sessions.setdefault(r.session, []).append(r)
    for e in "DHZ":
        z = []
        for group in sessions.values():
            if len(group) < 3:
                continue
            b = np.array([g.element(e).baseline for g in group])
            s = np.array([g.element(e).sigma for g in group])
            z.extend((b - b.mean()) / s * math.sqrt(len(group) / (len(group) - 1)))
        assert len(z) > 70
        rms = float(np.sqrt(np.mean(np.square(z))))
        assert 0.5 < rms < 1.5, (e, rms)
