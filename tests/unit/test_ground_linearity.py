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
@pytest.mark.parametrize("tau", [1.0, 10.0, 60.0])
def test_simulated_campaigns_with_a_correlated_disturbance_false_alarms_and_power(tau):
    """The simulator's disturbance correlated over 1, 10 and 60 s, 200 linear campaigns each (the seeds of
    the table in docs/paper-reproduction.md), tested as the ground fit does (the repeated-runs sign-flip
    test, ties broken at random): "detected" in each range within 5 % +- 3 binomial sd of n (0.4-9.6 %;
    with 12 cells of an exact test, one outside 2 sd is no surprise) and over the 4 ranges within 5 % +-
    2 sd of 4 n (3.5-6.5 %); measured 4 / 6.5 / 7 / 3.5, 5.5 / 5 / 2 / 4 and 4.5 / 3 / 4 / 5 % at 1 / 10 /
    60 s (range 3's integer level means repeat to the digit in 15-41 % of its runs: counting the ties as
    extreme it was at 0.5-2.5 %); "out of spec" in at most 5 %, where the white test fires in 15-70 % at
    10-60 s; a cubic non-linearity of the profile's spec (1e-3 at full field) detected in nearly every
    campaign of range 3 and, at 60 s, of range 2 (in ranges 0-1, 1e-3 of 60 or 240 nT is well below the
    0.5 nT disturbance)."""
    from fluxcal.experiments.linearity import linearity_rates

    n = 200
    lin = linearity_rates(tau, 0.0, runs=n, seed=0, samples_per_level=16, methods=("repeated-runs", "white"))
    sd = np.sqrt(0.05 * 0.95 / n)
    det = lin.detected["repeated-runs"]
    assert all(0.05 - 3 * sd <= v <= 0.05 + 3 * sd for v in det.values()), lin
    assert abs(np.mean(list(det.values())) - 0.05) <= 2 * sd / 2, lin
    assert all(v <= 0.05 for v in lin.out_of_spec["repeated-runs"].values()), lin
    assert lin.out_of_spec_any["repeated-runs"] <= 0.05, lin            # judged per campaign: 0.5-2.5 % measured
    if tau > 1.0:
        assert lin.detected["white"][0] > 0.15, lin
    nl = linearity_rates(tau, 1e-3, runs=30, seed=200, samples_per_level=16, ranges=[2, 3] if tau == 60.0 else [3],
                         methods=("repeated-runs",))
    assert all(v >= 0.9 for v in nl.detected["repeated-runs"].values()), nl


# --- the repeated-runs sign-flip test (the ground fit's since issue 24 round 2) -------------------------------------


def _brute_force_p(b_runs, y_runs, group):
    """The sign-flip p-value from scratch: every one of the 2^R sign vectors (no pattern folded), Wilks' Λ
    of the runs' white-normalized coefficients; the fractions at least as extreme as the data and more."""
    import itertools

    zs, axis = [], []
    for a in sorted(set(group)):
        rows = [k for k in range(len(b_runs)) if group[k] == a]
        rss, dof, fits = 0.0, 0, []
        for k in rows:
            b, y = b_runs[k], y_runs[k]
            x = np.vander(b / np.abs(b).max(), 4, increasing=True)
            c = np.linalg.solve(x.T @ x, x.T @ y)
            rss += float(np.sum((y - x @ c) ** 2))
            dof += b.size - 4
            nu = np.array([c[2] / abs(c[1]), c[3] / c[1]])
            fits.append((nu, np.linalg.inv(x.T @ x)[2:, 2:] / c[1] ** 2))
        for nu, cv in fits:
            zs.append(np.linalg.solve(np.linalg.cholesky(cv * rss / dof), nu))
            axis.append(a)
    zs, axis = np.array(zs), np.array(axis)

    def lam(s):
        e, h = np.zeros((2, 2)), np.zeros((2, 2))
        for a in set(axis.tolist()):
            w = zs[axis == a] * s[axis == a][:, None]
            m = w.mean(axis=0)
            e += (w - m).T @ (w - m)
            h += len(w) * np.outer(m, m)
        return np.linalg.det(e) / np.linalg.det(e + h)

    obs = lam(np.ones(len(zs)))
    vals = np.array([lam(np.array(s)) for s in itertools.product((1.0, -1.0), repeat=len(zs))])
    return float(np.mean(vals <= obs * (1 + 1e-9))), float(np.mean(vals < obs * (1 - 1e-9)))


def test_the_sign_flip_p_value_is_the_brute_force_one():
    from fluxcal.ground.linearity import repeated_runs_test

    rng = np.random.default_rng(21)
    for k in range(6):
        b, y, _o = _ar1_runs(rng, 9, 0.8, 0.7)
        y = [yy + 0.3 * k * (bb / bb.max()) ** 2 for yy, bb in zip(y, b)]     # from linear to clearly not
        grp = [j % 3 for j in range(9)]
        t = repeated_runs_test(b, y, grp)
        assert t is not None and t.method == "repeated-runs" and t.patterns == 64 and t.m == 6 and t.dof == 6
        ge, gt = _brute_force_p(b, y, grp)
        assert t.p_value_conservative == pytest.approx(ge, abs=1e-12), k
        # the data's own statistic: its pattern with all runs of any axes flipped (8 of 512, one of the 64 folded
        # patterns), its place among them broken by a uniform draw
        assert gt <= t.p_value <= ge and t.ties == 1 and ge - gt == pytest.approx(8 / 512), k
        assert t.detected == (t.p_value <= 0.05)
        assert repeated_runs_test(b, y, grp) == t                             # seeded from the data


def test_the_axis_non_linearity_has_the_sensor_axis_sign_whatever_the_coil_sign():
    """A reading v (1 + q v + k v²) of a field entering the axis with either sign: the even term relative
    to |g| and the odd term relative to the signed slope give the axis's own (q, k) in every run."""
    from fluxcal.ground.linearity import repeated_runs_test

    u = np.array([0.0, 0.25, -0.25, 0.5, -0.5, 1.0, -1.0])
    b = 60000.0 * u
    rng = np.random.default_rng(3)
    b_runs, y_runs = [], []
    truth = np.array([[2e-3, 5e-3], [-1e-3, 4e-3], [3e-3, -2e-3]])       # (q, k) of each sensor axis
    for q, k in truth:
        for sign in (1.0, -1.0, 1.0):
            v = 1e4 * sign * u
            y_runs.append(50.0 + v * (1 + q * v / 1e4 + k * (v / 1e4) ** 2) + 1e-3 * rng.standard_normal(7))
            b_runs.append(b)
    t = repeated_runs_test(b_runs, y_runs, [0, 0, 0, 1, 1, 1, 2, 2, 2])
    np.testing.assert_allclose(np.array(t.axis_coefficients), truth, rtol=1e-3)
    assert t.detected and t.out_of_spec and t.verdict == "out of spec" and np.all(np.array(t.axis_sigma) < 1e-5)


def test_too_few_repeated_runs_leave_the_test_to_the_model():
    """Two runs per axis: 2^3 = 8 patterns, a p-value never below 1/8; one run per axis: no scatter."""
    from fluxcal.ground.linearity import repeated_runs_test

    rng = np.random.default_rng(9)
    b, y, _o = _ar1_runs(rng, 6, 0.0, 0.0)
    assert repeated_runs_test(b, y, [0, 0, 1, 1, 2, 2]) is None
    assert repeated_runs_test(b[:3], y[:3], [0, 1, 2]) is None
    b4, y4, _o = _ar1_runs(rng, 4, 0.0, 0.0, levels=(0, 1))            # three levels: no polynomial to test
    assert repeated_runs_test(b4, y4, [0, 0, 0, 0]) is None


def test_many_runs_use_seeded_random_patterns_close_to_the_exact_p_value():
    """6 runs on each of 3 axes: 2^15 patterns; 1999 random ones seeded from the data give the exact
    p-value within its Monte Carlo error (4 binomial sd) and the same answer on a second call."""
    from fluxcal.ground.linearity import repeated_runs_test

    rng = np.random.default_rng(17)
    b, y, _o = _ar1_runs(rng, 18, 0.5, 0.6)
    y = [yy + 0.25 * (bb / bb.max()) ** 3 for yy, bb in zip(y, b)]
    grp = [j % 3 for j in range(18)]
    mc = repeated_runs_test(b, y, grp)
    exact = repeated_runs_test(b, y, grp, max_patterns=2 ** 15)
    assert mc.patterns == 1999 and exact.patterns == 2 ** 15
    assert mc.p_value == repeated_runs_test(b, y, grp).p_value
    sd = np.sqrt(max(exact.p_value * (1 - exact.p_value), 1e-4) / 1999)
    assert abs(mc.p_value - exact.p_value) < 4 * sd + 1 / 2000, (mc.p_value, exact.p_value)


@pytest.mark.parametrize("share,rho,dist", [(0.0, 0.0, "normal"), (0.5, 0.6, "normal"), (0.95, 0.9, "normal"),
                                            (0.0, 0.0, "laplace")])
def test_the_sign_flip_test_holds_its_level_whatever_the_level_errors(share, rho, dist):
    """9 runs of 7 levels in 3 groups, 400 seeded linear ranges per case: "detected" within 5 % +- 2 binomial
    sd (2.8-7.2 %; ties broken at random make the level exactly 5 %, not 3/64) from white to strongly
    correlated errors and with heavy-tailed (Laplace) ones -- where the model-based tests need their
    correlation estimate; "out of spec" below 5 %.  A cubic of 5 level sigmas at full field (2.7 sigma of one run's
    cubic, 4.7 of an axis's mean over its 3 runs) is found in 92-100 % of 100 ranges (measured)."""
    from fluxcal.ground.linearity import repeated_runs_test

    rng = np.random.default_rng(31)
    n, hits, oos = 400, 0, 0
    grp = [k % 3 for k in range(9)]
    for _ in range(n):
        b, y, _o = _ar1_runs(rng, 9, share, rho)
        if dist == "laplace":
            y = [50.0 + 1000.0 * bb / bb.max() + rng.laplace(0.0, 1 / np.sqrt(2), bb.size) for bb in b]
        t = repeated_runs_test(b, y, grp, spec=1e-4)
        hits += t.detected
        oos += t.out_of_spec
    level = 0.05
    sd = np.sqrt(level * (1 - level) / n)
    assert level - 2 * sd <= hits / n <= level + 2 * sd, hits
    assert oos / n < 0.05
    found = 0
    for _ in range(50):
        b, y, _o = _ar1_runs(rng, 9, share, rho)
        y = [yy + 5.0 * (bb / bb.max()) ** 3 for yy, bb in zip(y, b)]
        found += repeated_runs_test(b, y, grp).detected
    assert found >= 40, found


def test_the_sign_flip_p_value_does_not_depend_on_the_order_of_runs_or_an_axis_gain():
    """Invariances of the repeated-runs statistic (property test): listing the runs in another order, or an
    axis read with another gain (all its level means times a factor), gives the same tie-counting p-value
    and the same axis coefficients (ν is relative to the slope)."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from fluxcal.ground.linearity import repeated_runs_test

    @settings(max_examples=25, deadline=None, derandomize=True)
    @given(st.integers(0, 2**31 - 1), st.permutations(list(range(9))), st.floats(0.2, 5.0), st.integers(0, 2))
    def check(seed, order, gain, axis):
        rng = np.random.default_rng(seed)
        b, y, _o = _ar1_runs(rng, 9, 0.7, 0.8)
        y = [yy + 0.5 * rng.normal() * (bb / bb.max()) ** 2 for yy, bb in zip(y, b)]
        grp = [k % 3 for k in range(9)]
        ref = repeated_runs_test(b, y, grp)
        perm = repeated_runs_test([b[k] for k in order], [y[k] for k in order], [grp[k] for k in order])
        assert perm.p_value_conservative == pytest.approx(ref.p_value_conservative, abs=1e-12)
        np.testing.assert_allclose(perm.axis_coefficients, ref.axis_coefficients, rtol=1e-9, atol=1e-15)
        scaled = repeated_runs_test(b, [yy * gain if g == axis else yy for yy, g in zip(y, grp)], grp)
        assert scaled.p_value_conservative == pytest.approx(ref.p_value_conservative, abs=1e-12)
        np.testing.assert_allclose(scaled.axis_coefficients, ref.axis_coefficients, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(scaled.axis_sigma, ref.axis_sigma, rtol=1e-9)

    check()
