"""IMAP MAG's ground-calibration tables (IGEP) as a temperature-dependent fluxcal calibration (issue 22 item 6)."""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.calibration.caljson import calibration_from_json, calibration_to_json
from fluxcal.calibration.imap import builtin_calibration_path, from_imap_cdf
from fluxcal.calibration.imap_igep import (
    NOMINAL_SCALE_NT,
    TEMPERATURES_C,
    IgepTable,
    builtin_igep_dir,
    fit_range,
    igep_calibration,
    igep_fits,
    igep_table,
    read_igep_table,
)
from fluxcal.errors import InputError
from fluxcal.pipeline.chain import calibrate_arrays

RNG_SEED = 20261222


@pytest.fixture(scope="module")
def cal():
    return igep_calibration()


def test_tables_shipped_with_licence():
    d = builtin_igep_dir()
    assert (d / "LICENSE").read_text().startswith("Copyright (c) 2024")
    assert "MIT" in (d / "README.md").read_text()
    assert len(list(d.glob("fm[45]_r[0-3]_t*.txt"))) == 24


def test_room_point_is_imap_l1b_exactly():
    rows = igep_table()
    assert len(rows) == 8
    for row in rows:
        assert row["room_exact"], row
        assert row["room_max_abs_diff"] == 0.0


def test_placeholders_excluded_not_fitted():
    fits = igep_fits()
    excl = {(s, r): f.excluded for s, per in fits.items() for r, f in per.items()}
    assert excl[("MAGi", 0)] == ("cool", "cold") and excl[("MAGi", 1)] == ("cool",)
    assert excl[("MAGo", 0)] == ("cold",) and excl[("MAGo", 1)] == ("cold",)
    for s in ("MAGo", "MAGi"):
        for r in (2, 3):
            assert excl[(s, r)] == () and fits[s][r].dof == 1 and fits[s][r].slope_cov is not None
    # one real non-room point: the line, no sigma; none: no term
    assert fits["MAGo"][0].slope_cov is None and np.any(fits["MAGo"][0].slope != 0)
    assert np.all(fits["MAGi"][0].slope == 0) and fits["MAGi"][0].residuals == {}


def test_fit_is_the_anchored_least_squares_line():
    f = igep_fits()["MAGo"][3]
    (tc, mc), (td, md) = f.points["cool"], f.points["cold"]
    d = np.array([tc, td]) - f.reference_C
    k = (d[0] * (mc - f.matrix) + d[1] * (md - f.matrix)) / (d @ d)
    np.testing.assert_allclose(f.slope, k, rtol=1e-12, atol=1e-18)
    # residuals orthogonal to the design; structural zeros stay zero
    np.testing.assert_allclose(d[0] * f.residuals["cool"] + d[1] * f.residuals["cold"], 0, atol=1e-15)
    assert np.all(np.triu(f.slope, 1) == 0)
    e = np.array([f.residuals["cool"].ravel(), f.residuals["cold"].ravel()])
    np.testing.assert_allclose(f.slope_cov, e.T @ e / (d @ d), rtol=1e-12, atol=1e-30)


def test_slope_sigma_coverage_one_dof():
    """Simulated tables with a known slope and noise: the 1-dof t interval of the fit covers at its level."""
    rng = np.random.default_rng(RNG_SEED)
    temps = TEMPERATURES_C["MAGo"]
    m0 = np.tril(np.eye(3) + 0.001)
    k_true = np.tril(np.full((3, 3), 3e-5))
    n, noise = 4000, 4e-4
    hit68 = hit95 = 0
    t68, t95 = np.tan(0.68 * np.pi / 2), np.tan(0.95 * np.pi / 2)  # Student t quantiles, 1 dof
    for _ in range(n):
        tabs = {"room": IgepTable("room", np.ones(3), m0, np.zeros(3))}
        for k in ("cool", "cold"):
            m = m0 + k_true * (temps[k] - temps["room"]) + np.tril(rng.normal(0, noise, (3, 3)))
            tabs[k] = IgepTable(k, np.ones(3), m, np.zeros(3))
        f = fit_range("MAGo", 0, tabs)
        z = abs(f.slope[1, 0] - k_true[1, 0] * NOMINAL_SCALE_NT[0]) / np.sqrt(f.slope_cov[3, 3])
        hit68 += z <= t68
        hit95 += z <= t95
    se = np.sqrt(0.68 * 0.32 / n)
    assert abs(hit68 / n - 0.68) < 4 * se, hit68 / n
    assert abs(hit95 / n - 0.95) < 4 * np.sqrt(0.95 * 0.05 / n), hit95 / n


def test_apply_room_equals_cdf_and_temperature_term(cal):
    base = from_imap_cdf(builtin_calibration_path())
    rng = np.random.default_rng(RNG_SEED)
    n = 400
    c = rng.integers(-32768, 32768, (n, 3)).astype(float)
    r = rng.integers(0, 4, n)
    for s in ("MAGo", "MAGi"):
        t_room = TEMPERATURES_C[s]["room"]
        a = cal.apply(c, r, temperature_C=np.full(n, t_room), sensor=s)["b_sensor"]
        b = base.apply(c, r, sensor=s)["b_sensor"]
        np.testing.assert_array_equal(a, b)
        a_none = cal.apply(c, r, sensor=s)["b_sensor"]  # no temperature: the reference matrix
        np.testing.assert_array_equal(a_none, b)
        out = cal.apply(c, r, temperature_C=np.full(n, -20.0), sensor=s)
        fits = igep_fits()[s]
        ref = np.array([fits[int(ri)].matrix_at(-20.0) @ ci for ci, ri in zip(c, r)])
        np.testing.assert_allclose(out["b_sensor"], ref, rtol=1e-13, atol=1e-9)
        # sigma: one count's quantization through M(T), plus the slope's covariance times ΔT² where it has one
        dt = -20.0 - t_room
        for i in range(n):
            f = fits[int(r[i])]
            mt = f.matrix_at(-20.0)
            cv = mt @ mt.T / 12.0
            if f.slope_cov is not None:
                j = np.zeros((3, 9))
                for p in range(3):
                    j[p, 3 * p:3 * p + 3] = c[i]
                cv = cv + dt * dt * j @ f.slope_cov @ j.T
            np.testing.assert_allclose(out["sigma_sensor"][i], np.sqrt(np.diag(cv)), rtol=1e-10)
        m = r >= 2
        s_room = cal.apply(c, r, temperature_C=np.full(n, t_room), sensor=s)["sigma_sensor"]
        assert np.median(out["sigma_sensor"][m] / s_room[m]) > 2


def test_invert_with_matrix_slope(cal):
    rng = np.random.default_rng(RNG_SEED + 2)
    c = rng.uniform(-30000, 30000, (50, 3))
    r = rng.integers(0, 4, 50)
    temp = rng.uniform(-30, 30, 50)
    sc = cal.sensors["MAGi"]
    b = sc.apply(c, r, temperature_C=temp)["b_sensor"]
    np.testing.assert_allclose(sc.invert(b, r, temp), c, rtol=1e-12, atol=1e-8)


def test_caljson_round_trip_and_pipeline(cal):
    back = calibration_from_json(calibration_to_json(cal))
    rc, rb = cal.sensors["MAGo"].ranges[3], back.sensors["MAGo"].ranges[3]
    np.testing.assert_array_equal(rc.matrix_slope_per_C, rb.matrix_slope_per_C)
    np.testing.assert_array_equal(rc.matrix_slope_cov, rb.matrix_slope_cov)
    assert back.sensors["MAGi"].ranges[0].has_temperature_model is False
    rng = np.random.default_rng(RNG_SEED + 1)
    n = 300
    c = rng.integers(-20000, 20000, (n, 3)).astype(float)
    r = rng.integers(0, 4, n).astype(float)
    temp = rng.uniform(-30, 30, n)
    t = np.arange(n, dtype=np.int64) * 10**8 + 1_750_000_000 * 10**9
    for engine in ("numba", "numpy"):
        got = calibrate_arrays(t, r, c, temp, sets=[back], engine=engine, sensor="MAGo")
        ref = cal.apply(c, r, t, temp, sensor="MAGo")
        np.testing.assert_allclose(got["b_sensor"], ref["b_sensor"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(got["sigma_sensor"], ref["sigma_sensor"], rtol=1e-12)


def test_bad_table(tmp_path):
    p = tmp_path / "fm5_r0_troom.txt"
    p.write_text("1,1,1\n1,0,0\n0,1,x\n0,0,1\n0,0,0\n")
    with pytest.raises(InputError, match="line 3"):
        read_igep_table(p)
    p.write_text("1,1,1\n1,0.1,0\n0,1,0\n0,0,1\n0,0,0\n")
    with pytest.raises(InputError, match="lower-triangular"):
        read_igep_table(p)
    p.write_text("1,1,1\n1,0,0\n0,1,0\n")
    with pytest.raises(InputError, match="5 lines"):
        read_igep_table(p)
