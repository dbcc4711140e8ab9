"""The linearity verdict (fluxcal.ground.linearity): "out of spec" needs a detected non-linearity."""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.ground.linearity import linearity_test


def _runs(nu_first: float, sigma: float, runs: int = 9, c: int = 2) -> tuple[np.ndarray, np.ndarray]:
    nu = np.zeros((runs, c))
    nu[0, 0] = nu_first
    cov = np.broadcast_to(np.eye(c) * sigma**2, (runs, c, c)).copy()
    return nu, cov


def test_one_large_uncertain_coefficient_in_an_undetected_set_is_not_out_of_spec():
    # 18 coefficients, one at 4.2 sigma: its Bonferroni lower bound with z clears the spec, but the joint
    # Wald test over all 18 is not significant -- the data do not show a non-linearity at all
    nu, cov = _runs(0.021, 0.005)
    t = linearity_test(nu, cov, dof=15.0)
    assert not t.detected
    assert t.verdict == "not resolved" and not t.out_of_spec


def test_a_clear_non_linearity_above_the_spec_is_out_of_spec():
    nu, cov = _runs(0.02, 0.001)
    t = linearity_test(nu, cov, dof=15.0)
    assert t.detected and t.out_of_spec and t.verdict == "out of spec"


def test_a_small_well_measured_linear_response_is_within_spec():
    nu, cov = _runs(1e-5, 1e-5)
    t = linearity_test(nu, cov, dof=np.inf)
    assert not t.detected and t.within_spec and t.verdict == "within spec"


def _ar1_runs(rng, n_runs: int, share: float, rho: float, sigma: float = 1.0, levels=(0, 1, 2, 3)):
    """Runs 0, +b1, -b1, +b2, -b2, ... in time order with AR(1)+white level errors of known (share, rho)."""
    b = np.array([0.0] + [s * v for v in levels[1:] for s in (1, -1)])
    lag = np.abs(np.arange(b.size)[:, None] - np.arange(b.size)[None, :])
    cov = sigma**2 * ((1 - share) * np.eye(b.size) + share * rho**lag)
    chol = np.linalg.cholesky(cov)
    ys = [50.0 + 1000.0 * b / b.max() + chol @ rng.standard_normal(b.size) for _ in range(n_runs)]
    return [b] * n_runs, ys, [np.arange(b.size)] * n_runs


def test_white_mode_is_ordinary_least_squares_with_the_pooled_scatter():
    from fluxcal.ground.linearity import correlated_poly_fits, poly_coefficients

    rng = np.random.default_rng(7)
    b, y, o = _ar1_runs(rng, 6, 0.0, 0.0)
    nu, cov, dof, corr = correlated_poly_fits(b, y, o, [0] * 6, correlated=False)
    x = (b[0] / np.max(np.abs(b[0])))[:, None] ** np.arange(4)
    rss = sum(float(np.sum((yy - x @ np.linalg.lstsq(x, yy, rcond=None)[0]) ** 2)) for yy in y)
    nu0, cov0 = poly_coefficients(np.array(b), np.array(y), np.sqrt(rss / (6 * 3)))
    np.testing.assert_allclose(np.array(nu), nu0, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(np.array(cov), cov0, rtol=1e-9)
    assert np.all(dof == 18) and corr.share == 0.0


def test_reml_finds_a_strong_level_correlation_and_none_in_white_errors():
    from fluxcal.ground.linearity import correlated_poly_fits

    rng = np.random.default_rng(11)
    b, y, o = _ar1_runs(rng, 60, 0.9, 0.8)
    *_, corr = correlated_poly_fits(b, y, o, [0] * 60)
    # 60 runs of 7 levels: the share and the lag-1 correlation within a few tenths of the truth
    assert corr.share_reml > 0.6 and 0.6 < corr.rho_reml < 0.95 and corr.loglik_gain > 10, corr
    b, y, o = _ar1_runs(rng, 60, 0.0, 0.0)
    *_, corr = correlated_poly_fits(b, y, o, [0] * 60)
    assert corr.share_reml * corr.rho_reml < 0.3 and corr.loglik_gain < 6, corr     # 2 extra parameters: chi2(2)/2 < 6


def test_correlated_level_errors_keep_the_false_alarm_rate_that_white_ones_lose():
    """Level errors with a lag-1 correlation 0.9 over 9 runs of 7 levels: the white test calls a linear
    sensor non-linear far more often than 5 %, the correlated one stays near 5 % (400 seeded ranges;
    binomial sd 1.1 %)."""
    from fluxcal.ground.linearity import correlated_poly_fits

    rng = np.random.default_rng(2024)
    hits = {False: 0, True: 0}
    n = 400
    for _ in range(n):
        b, y, o = _ar1_runs(rng, 9, 0.95, 0.9)
        grp = [k % 3 for k in range(9)]
        for corr in (False, True):
            nu, cov, dof, _c = correlated_poly_fits(b, y, o, grp, correlated=corr)
            hits[corr] += bool(linearity_test(np.array(nu), np.array(cov), float(dof.min())).detected)
    assert hits[False] / n > 0.2, hits
    assert hits[True] / n < 0.05 + 3 * np.sqrt(0.05 * 0.95 / n), hits


@pytest.mark.slow
def test_simulated_campaigns_with_a_60_s_disturbance_false_alarms_and_power():
    """The simulator's disturbance correlated over 60 s: "detected" in at most 5 % + 3 binomial sd of 60
    linear campaigns per range, "out of spec" as rarely (the white test: far more in range 0), and a cubic
    non-linearity of the profile's spec (1e-3 at full field) detected in nearly every campaign of ranges 2-3, where the
    campaign resolves it (in ranges 0-1, 1e-3 of 60 or 240 nT is well below the 0.5 nT disturbance)."""
    from fluxcal.experiments.linearity import linearity_rates

    n = 60
    lin = linearity_rates(60.0, 0.0, runs=n, seed=100, samples_per_level=16)
    bound = 0.05 + 3 * np.sqrt(0.05 * 0.95 / n)
    assert all(v <= bound for v in lin.detected.values()), lin
    assert lin.detected_white[0] > 0.3, lin
    assert all(v <= bound for v in lin.out_of_spec.values()), lin
    nl = linearity_rates(60.0, 1e-3, runs=30, seed=200, samples_per_level=16, ranges=[2, 3])
    assert all(v >= 0.9 for v in nl.detected.values()), nl
