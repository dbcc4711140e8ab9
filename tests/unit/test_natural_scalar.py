"""Scalar calibration (fluxcal.natural.scalar): model, Jacobian, fit, covariance, identifiability.

The real-data checks use the Conrad Observatory excerpt in tests/data (CC BY 4.0; see
tests/data/LICENSE-conrad-observatory.txt): the data themselves, no published values.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fluxcal.errors import InputError
from fluxcal.natural._data import read_natural
from fluxcal.natural.scalar import (
    NOMINAL,
    PARAMETER_NAMES,
    apply_scalar_calibration,
    axis_matrix,
    fit_scalar,
    invert_scalar_calibration,
    scalar_jacobian,
    scalar_residuals,
)
from fluxcal.simulate.scalar import DEFAULT_TRUTH, simulate_scalar

DATA = Path(__file__).resolve().parent.parent / "data"
EXCERPT = DATA / "conrad_wic_2024-05-09_12_every120s.csv"
CDF_EXCERPT = DATA / "conrad_wic_2024-05-10T17_900s.cdf"

params_st = st.tuples(
    *[st.floats(0.9, 1.1)] * 3, *[st.floats(-100, 100)] * 3, *[st.floats(-5, 5)] * 3).map(np.array)


def test_axis_angles_follow_the_documented_convention():
    """angle(e_x, e_y) = 90° − ε_xy and angle(e_x, e_z) = 90° − ε_xz exactly."""
    e, _ = axis_matrix(*np.deg2rad([0.3, -0.2, 0.1]))
    ang = lambda a, b: np.rad2deg(np.arccos(a @ b / np.linalg.norm(a) / np.linalg.norm(b)))  # noqa: E731
    assert ang(e[0], e[1]) == pytest.approx(90 - 0.3, abs=1e-12)
    assert ang(e[0], e[2]) == pytest.approx(90 + 0.2, abs=1e-12)
    assert ang(e[1], e[2]) == pytest.approx(90 - 0.1, abs=2e-3)
    np.testing.assert_allclose(np.linalg.norm(e, axis=1), 1.0)


def test_model_against_independent_per_axis_computation():
    """s_i (r_i − O_i) = e_i · B for every axis, computed sample by sample."""
    p = np.array(DEFAULT_TRUTH)
    rng = np.random.default_rng(0)
    r = rng.uniform(-40000, 40000, (20, 3))
    b = apply_scalar_calibration(p, r)
    e, _ = axis_matrix(*np.deg2rad(p[6:9]))
    for k in range(20):
        for i in range(3):
            assert p[i] * (r[k, i] - p[3 + i]) == pytest.approx(e[i] @ b[k], rel=1e-12, abs=1e-8)
    # the offset is subtracted: a reading equal to the offset is a zero field
    np.testing.assert_allclose(apply_scalar_calibration(p, p[3:6]), 0.0, atol=1e-9)


@given(params_st)
def test_apply_then_invert_returns_the_input(p):
    rng = np.random.default_rng(1)
    b = rng.uniform(-50000, 50000, (10, 3))
    np.testing.assert_allclose(apply_scalar_calibration(p, invert_scalar_calibration(p, b)), b, rtol=1e-9, atol=1e-6)


@given(params_st)
def test_jacobian_matches_finite_differences(p):
    rng = np.random.default_rng(2)
    r = rng.uniform(-40000, 40000, (15, 3))
    f = np.full(15, 30000.0)
    jac = scalar_jacobian(p, r)
    steps = np.array([1e-7] * 3 + [1e-3] * 3 + [1e-5] * 3)
    for i in range(9):
        hp, hm = p.copy(), p.copy()
        hp[i] += steps[i]
        hm[i] -= steps[i]
        fd = (scalar_residuals(hp, r, f) - scalar_residuals(hm, r, f)) / (2 * steps[i])
        np.testing.assert_allclose(jac[:, i], fd, rtol=2e-5, atol=1e-6 * np.abs(jac[:, i]).max())


def test_fit_recovers_every_parameter_within_three_sigma():
    d = simulate_scalar(2000, seed=3)
    res = fit_scalar(d.r, d.f)
    truth = np.array([d.truth[k] for k in PARAMETER_NAMES])
    assert res.status == "ok" and res.undetermined == ()
    assert np.all(np.abs(res.parameters - truth) < 3 * res.sigma)
    assert res.condition_number < 10
    assert res.residual_std_after == pytest.approx(np.sqrt(0.1 ** 2 + 0.05 ** 2), rel=0.15)
    assert abs(res.residual_mean_after) < 0.01 and res.residual_std_before > 10


@pytest.mark.parametrize("covariance", ["batch", "white"])
def test_monte_carlo_sigmas_are_honest(covariance):
    z = []
    for seed in range(40):
        d = simulate_scalar(600, seed=500 + seed)
        res = fit_scalar(d.r, d.f, covariance=covariance)
        z.append((res.parameters - np.array(DEFAULT_TRUTH)) / res.sigma)
    z = np.array(z)
    assert 0.8 < z.std() < 1.25
    assert np.mean(np.abs(z) < 3) > 0.98


def test_white_covariance_equals_linear_least_squares_covariance():
    """σ² (JᵀJ)⁻¹ with a finite-difference Jacobian at the estimate: an independent computation."""
    d = simulate_scalar(800, seed=4)
    res = fit_scalar(d.r, d.f, covariance="white")
    p = res.parameters
    steps = np.array([1e-7] * 3 + [1e-3] * 3 + [1e-5] * 3)
    jac = np.empty((len(d.f), 9))
    for i in range(9):
        hp, hm = p.copy(), p.copy()
        hp[i] += steps[i]
        hm[i] -= steps[i]
        jac[:, i] = (scalar_residuals(hp, d.r, d.f) - scalar_residuals(hm, d.r, d.f)) / (2 * steps[i])
    r = scalar_residuals(p, d.r, d.f)
    cov = (r @ r) / (len(r) - 9) * np.linalg.inv(jac.T @ jac)
    np.testing.assert_allclose(res.sigma, np.sqrt(np.diag(cov)), rtol=1e-3)


def test_hold_keeps_parameters_at_prior_or_given_values():
    d = simulate_scalar(1000, seed=5)
    hold = {"scale_x": d.truth["scale_x"], "nonorth_xy_deg": None}
    res = fit_scalar(d.r, d.f, hold=hold)
    assert res.value("scale_x") == d.truth["scale_x"] and res.value("nonorth_xy_deg") == 0.0
    assert res.sigma[0] == 0 and res.sigma[6] == 0 and len(res.free) == 7
    assert res.cov("scale_x", "offset_x_nT") == 0.0


def test_constant_direction_leaves_combinations_undetermined():
    """An observatory-like field: the direction barely changes, most combinations are not determined."""
    rng = np.random.default_rng(0)
    n = 3000
    u = np.array([0.43, 0.01, 0.9])
    u /= np.linalg.norm(u)
    b = 48900 * u + 20 * rng.standard_normal((n, 3))
    p = np.array(DEFAULT_TRUTH)
    r = invert_scalar_calibration(p, b)
    res = fit_scalar(r, np.linalg.norm(b, axis=1) + 0.02 * rng.standard_normal(n))
    assert res.status == "undetermined" and len(res.undetermined) >= 5
    assert res.condition_number > 1e3
    assert res.residual_std_after < 0.1  # undetermined combinations stay at the prior, not the truth
    assert np.max(res.sigma[3:6]) > 10  # the offsets are not determined, and the sigma says so


def test_errors():
    d = simulate_scalar(50, seed=1)
    with pytest.raises(InputError, match="more samples than free parameters"):
        fit_scalar(d.r[:9], d.f[:9])
    with pytest.raises(InputError, match="scale_w"):
        fit_scalar(d.r, d.f, hold={"scale_w": None})
    with pytest.raises(InputError, match="free parameter"):
        fit_scalar(d.r, d.f, hold=dict.fromkeys(PARAMETER_NAMES))
    assert len(NOMINAL) == 9


def test_real_observatory_excerpt_names_what_it_cannot_determine():
    """Conrad Observatory LEMI036 (every 120 s, 2024-05-09..12): only the mean-field combination is sharp."""
    data = read_natural(EXCERPT, need_scalar=True)
    assert data.b.shape == (2880, 3)
    res = fit_scalar(data.b, data.f)
    assert res.condition_number > 1e5
    assert len(res.undetermined) >= 6
    assert res.residual_mean_before == pytest.approx(11.72, abs=0.02)
    assert res.residual_std_before == pytest.approx(0.030, abs=0.003)
    assert abs(res.residual_mean_after) < 1e-3
    # the best-determined combination (offsets only) is the offset along the mean field direction
    off = fit_scalar(data.b, data.f, hold={k: None for k in PARAMETER_NAMES if not k.startswith("offset")})
    assert off.combinations[0].startswith("0.90*offset_z_nT +0.43*offset_x_nT")
    # the residuals have long memory (the mean of |B| - F wanders by ~0.01 nT between blocks), and the
    # sigma says so: ~0.015 nT, not the 0.002 nT of white noise (issue 14)
    assert off.sigma_method == "batch-spread"
    assert 0.005 < off.combination_sigma_nT[0] < 0.05 < off.combination_sigma_nT[1]
    mean_dir = np.mean(data.b, axis=0) / np.linalg.norm(np.mean(data.b, axis=0))
    shift = off.parameters[3:6]
    assert shift @ mean_dir == pytest.approx(off.residual_mean_before, rel=0.01)


def test_real_observatory_cdf_excerpt_reads_imagcdf_layout():
    data = read_natural(CDF_EXCERPT, need_scalar=True)
    assert data.field_names == ("GeomagneticFieldH", "GeomagneticFieldE", "GeomagneticFieldZ")
    assert data.b.shape == (900, 3) and str(data.time[0]).startswith("2024-05-10T17:00:00")
    np.testing.assert_allclose(np.diff(data.seconds), 1.0, atol=1e-6)
    assert np.mean(np.linalg.norm(data.b, axis=1) - data.f) == pytest.approx(11.7, abs=0.2)


def test_cdf_variables_by_explicit_name_and_fill_values(tmp_path):
    import cdflib

    auto = read_natural(CDF_EXCERPT, need_scalar=True)
    named = read_natural(CDF_EXCERPT, need_scalar=True, field="GeomagneticFieldH,GeomagneticFieldE,GeomagneticFieldZ",
                         scalar="GeomagneticFieldS")
    np.testing.assert_array_equal(auto.b, named.b)
    np.testing.assert_array_equal(auto.f, named.f)
    # a numeric FILLVAL marks missing records, which are dropped and counted
    p = tmp_path / "fill.cdf"
    n = 50
    w = cdflib.cdfwrite.CDF(str(p), cdf_spec={"Majority": "Row_major", "Compressed": False})
    try:
        ep = cdflib.cdfepoch.compute_tt2000([2010, 1, 1, 0, 0, 0, 0, 0, 0]) + np.arange(n, dtype=np.int64) * 10 ** 9
        spec = {"Num_Elements": 1, "Rec_Vary": True}
        w.write_var({"Variable": "Epoch", "Data_Type": w.CDF_TIME_TT2000, "Dim_Sizes": [], **spec}, {}, ep)
        b = np.tile([1.0, 2.0, 3.0], (n, 1))
        b[7] = -1e31
        w.write_var({"Variable": "B_mag", "Data_Type": w.CDF_DOUBLE, "Dim_Sizes": [3], **spec},
                    {"DEPEND_0": "Epoch", "FILLVAL": [-1e31, "CDF_DOUBLE"]}, b)
        f = np.full(n, 3.7)
        w.write_var({"Variable": "F", "Data_Type": w.CDF_DOUBLE, "Dim_Sizes": [], **spec}, {"DEPEND_0": "Epoch"}, f)
    finally:
        w.close()
    d = read_natural(p, need_scalar=True)
    assert d.dropped == 1 and d.b.shape == (49, 3) and d.field_names == ("B_mag",)
