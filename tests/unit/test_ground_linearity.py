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
    sensor non-linear far more often than 5 %, the least favourable bound stays below 5 % (400 seeded
    ranges; binomial sd 1.1 %)."""
    from fluxcal.ground.linearity import correlated_poly_fits

    rng = np.random.default_rng(2024)
    hits = {False: 0, True: 0}
    n = 400
    for _ in range(n):
        b, y, o = _ar1_runs(rng, 9, 0.95, 0.9)
        grp = [k % 3 for k in range(9)]
        for corr in (False, True):
            nu, cov, dof, _c = correlated_poly_fits(b, y, o, grp, correlated=corr, method="bound")
            hits[corr] += bool(linearity_test(np.array(nu), np.array(cov), float(dof.min())).detected)
    assert hits[False] / n > 0.2, hits
    assert hits[True] / n < 0.05 + 3 * np.sqrt(0.05 * 0.95 / n), hits


def _range3_like(rng, share=0.5, rho=0.6, runs=9):
    """Five levels a run (one residual for a cubic), three noise groups, readings of ~1e4 digits."""
    b, y, o = _ar1_runs(rng, runs, share, rho, levels=(0, 1, 2))
    return b, [1e4 * yy for yy in y], o, [k % 3 for k in range(runs)]


def test_the_bootstrap_is_seeded_by_the_data_and_reproducible():
    from fluxcal.ground.linearity import correlated_poly_fits

    rng = np.random.default_rng(3)
    b, y, o = _ar1_runs(rng, 9, 0.5, 0.6)
    grp = [k % 3 for k in range(9)]
    one = correlated_poly_fits(b, y, o, grp, n_boot=99)
    two = correlated_poly_fits(b, y, o, grp, n_boot=99)
    assert one[3] == two[3] and one[3].method == "bootstrap" and one[3].n_boot == 99
    np.testing.assert_array_equal(np.array(one[1]), np.array(two[1]))
    y2 = [yy.copy() for yy in y]
    y2[0][0] += 1e-6                                        # other data: another seed, another critical value
    assert correlated_poly_fits(b, y2, o, grp, n_boot=99)[3].critical != one[3].critical
    # the seed fixes the draws: the same critical value up to the rounding of the perturbed level variance
    fixed = correlated_poly_fits(b, y2, o, grp, n_boot=99, seed=5)[3].critical
    assert fixed == pytest.approx(correlated_poly_fits(b, y, o, grp, n_boot=99, seed=5)[3].critical, rel=1e-12)
    assert fixed != one[3].critical


def test_the_scaled_covariance_makes_the_f_test_the_bootstrap_test():
    """linearity_test on the returned covariance detects exactly when W (at the unscaled covariance)
    exceeds the bootstrap critical value: the scale uses the test's own m and dof."""
    from fluxcal.ground.linearity import correlated_poly_fits

    rng = np.random.default_rng(8)
    seen = set()
    for k in range(24):
        b, y, o = _ar1_runs(rng, 9, 0.9, 0.8)
        y = [yy + (0.4 * k / 24) * (bb / bb.max()) ** 2 for yy, bb in zip(y, b)]   # from linear to clearly not
        nu, cov, dof, corr = correlated_poly_fits(b, y, o, [j % 3 for j in range(9)], n_boot=39)
        t = linearity_test(np.array(nu), np.array(cov), float(dof.min()))
        w_raw = sum(float(n @ np.linalg.solve(c, n)) for n, c in zip(nu, cov)) * corr.scale
        assert abs(w_raw - corr.critical) > 1e-9 * corr.critical
        assert t.detected == (w_raw > corr.critical), (k, w_raw, corr)
        assert (t.p_value < 0.05) == t.detected
        seen.add(bool(t.detected))
    assert seen == {False, True}


def test_large_readings_lose_no_precision_and_a_flat_likelihood_picks_white_errors():
    """The REML likelihood of level means of ~1e4 digits is that of the same errors about zero (the
    quadratic form is taken on the residual contrasts, not as yᵀMy with its cancellation), and with
    one residual per run (five levels, one design) it is flat in (c, ρ): white errors are chosen."""
    from fluxcal.ground.linearity import correlated_poly_fits

    rng = np.random.default_rng(4)
    b, y, o = _ar1_runs(rng, 9, 0.9, 0.9)
    grp = [k % 3 for k in range(9)]
    base = correlated_poly_fits(b, [yy - 50.0 - 1000.0 * bb / bb.max() for yy, bb in zip(y, b)], o, grp, seed=1,
                                n_boot=39)[3]
    big = correlated_poly_fits(b, [1e5 + 3e4 * bb / bb.max() + yy for yy, bb in zip(y, b)], o, grp, seed=1,
                               n_boot=39)[3]
    assert abs(big.loglik_gain - base.loglik_gain) < 1e-6 * max(1.0, base.loglik_gain), (base, big)
    assert (big.share_reml, big.rho_reml) == (base.share_reml, base.rho_reml)
    assert big.critical == pytest.approx(base.critical, rel=1e-9)
    b3, y3, o3, g3 = _range3_like(rng)
    flat = correlated_poly_fits(b3, y3, o3, g3, n_boot=39)[3]
    assert flat.loglik_gain == 0.0 and flat.share_reml == 0.0 and flat.rho_reml == 0.0, flat
    # the test must hold for a correlation the data cannot see: the second null is the grid's strongest
    assert flat.null_share in (0.0, 1.0) and flat.null_rho in (0.0, 0.99), flat


def test_exactly_linear_integer_level_means_are_a_flat_likelihood_not_rounding_noise():
    """Quantization-limited runs whose level means lie exactly on the line give residuals of exactly zero:
    log(0) would turn the REML likelihood into rounding noise and pick an arbitrary correlation."""
    from fluxcal.ground.linearity import ROUNDING_VARIANCE, correlated_poly_fits

    rng = np.random.default_rng(6)
    b3, y3, o3, g3 = _range3_like(rng)
    y3 = [np.rint(yy) for yy in y3]
    for k in (0, 3, 6):                                     # every run of group 0 exactly linear
        y3[k] = 1e4 + 3000.0 * b3[k] / b3[k].max()
    _nu, cov, _dof, corr = correlated_poly_fits(b3, y3, o3, g3, quantum=ROUNDING_VARIANCE, n_boot=39)
    assert (corr.share_reml, corr.rho_reml, corr.loglik_gain) == (0.0, 0.0, 0.0), corr
    assert np.isfinite(corr.critical) and corr.critical > 0 and all(np.all(np.isfinite(c)) for c in cov), corr


def test_the_bootstrap_statistic_is_the_wald_statistic_at_the_reml_estimate():
    """"bootstrap-estimate" reports (and tests) the coefficients at the REML estimate; "bootstrap" (the ground
    fit's) at the least favourable point of the confidence set, whose statistic is never larger."""
    from fluxcal.ground.linearity import correlated_poly_fits

    rng = np.random.default_rng(12)
    b, y, o = _ar1_runs(rng, 9, 0.9, 0.7)
    grp = [k % 3 for k in range(9)]
    new = correlated_poly_fits(b, y, o, grp, n_boot=39, method="bootstrap-estimate")
    old = correlated_poly_fits(b, y, o, grp, n_boot=39)
    assert (new[3].share, new[3].rho) == (new[3].share_reml, new[3].rho_reml), new[3]
    assert old[3].method == "bootstrap" and new[3].method == "bootstrap-estimate"

    def w(res):
        return sum(float(n @ np.linalg.solve(c, n)) for n, c in zip(res[0], res[1])) * res[3].scale

    assert w(old) <= w(new) * (1 + 1e-12), (w(old), w(new))


def test_bad_settings_are_refused():
    from fluxcal.ground.linearity import correlated_poly_fits

    b, y, o = _ar1_runs(np.random.default_rng(1), 3, 0.0, 0.0)
    for kw in ({"method": "reml"}, {"method": "bootstrap-bound"}, {"n_boot": 10}, {"alpha": 1.5}):
        with pytest.raises(ValueError, match=next(iter(kw))):
            correlated_poly_fits(b, y, o, [0, 1, 2], **kw)


@pytest.mark.slow
@pytest.mark.parametrize("share,rho", [(0.0, 0.0), (0.5, 0.6), (0.95, 0.9)])
def test_the_bootstrap_test_holds_its_5_percent_from_white_to_strongly_correlated_errors(share, rho):
    """Exact AR(1)-plus-white level errors, 9 runs of 7 levels in 3 groups, 200 seeded ranges each:
    "detected" within 5 % +- 2 binomial sd of n (1.9-8.1 % for 200) with the bootstrap, where the bound
    is conservative (1-2.5 %) and the white test reaches 44 % at (0.95, 0.9).  Measured: 3.5 / 3.5 / 5.5 %
    ("bootstrap-estimate": 2 / 3 / 7 %)."""
    from fluxcal.ground.linearity import correlated_poly_fits

    rng = np.random.default_rng(5)
    n, hits = 200, 0
    for _ in range(n):
        b, y, o = _ar1_runs(rng, 9, share, rho)
        nu, cov, dof, _c = correlated_poly_fits(b, y, o, [k % 3 for k in range(9)], n_boot=99)
        hits += bool(linearity_test(np.array(nu), np.array(cov), float(dof.min())).detected)
    sd = np.sqrt(0.05 * 0.95 / n)
    assert 0.05 - 2 * sd <= hits / n <= 0.05 + 2 * sd, hits


@pytest.mark.slow
def test_simulated_campaigns_with_a_60_s_disturbance_false_alarms_and_power():
    """The simulator's disturbance correlated over 60 s, 200 linear campaigns (the seeds of the table in
    docs/paper-reproduction.md): the bootstrap test says "detected" in 4 / 3 / 4 % of ranges 0-2 (5 % +- 2
    binomial sd of n: 1.9-8.1 %) and in 0.5 % of range-3, whose one residual per run cannot tell the
    correlation (the test guards against the strongest, so it may only be conservative there: at most the
    upper bound is asserted); "out of spec" in at most 5 %, where the white test fires in 15-70 %; a cubic
    non-linearity of the profile's spec (1e-3 at full field) detected in nearly every campaign of ranges
    2-3, where the campaign resolves it (in ranges 0-1, 1e-3 of 60 or 240 nT is well below the 0.5 nT
    disturbance)."""
    from fluxcal.experiments.linearity import linearity_rates

    n = 200
    lin = linearity_rates(60.0, 0.0, runs=n, seed=0, samples_per_level=16, methods=("white", "bootstrap"),
                          n_boot=99)
    lo, hi = 0.05 - 2 * np.sqrt(0.05 * 0.95 / n), 0.05 + 2 * np.sqrt(0.05 * 0.95 / n)
    det = lin.detected["bootstrap"]
    assert all(lo <= det[r] <= hi for r in (0, 1, 2)) and det[3] <= hi, lin
    assert all(v <= 0.05 for v in lin.out_of_spec["bootstrap"].values()), lin
    assert lin.detected["white"][0] > 0.3, lin
    nl = linearity_rates(60.0, 1e-3, runs=30, seed=200, samples_per_level=16, ranges=[2, 3], methods=("bootstrap",),
                         n_boot=99)
    assert all(v >= 0.9 for v in nl.detected["bootstrap"].values()), nl
