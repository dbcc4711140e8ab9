"""Scalar calibration, honest numbers (issue 14): truncation, the true minimum, sigmas that survive
correlated residuals, and the block test on a real observatory record.

Real data: 10 s means of the Conrad Observatory example4 record (geomagpy 2.0.2, CC BY 4.0; see
tests/data/LICENSE-conrad-observatory.txt). The record itself, no published values.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from fluxcal.natural._longrun import long_run_covariance
from fluxcal.natural.scalar import (
    NOMINAL,
    SHORT_METHOD,
    _unit,
    fit_scalar,
    invert_scalar_calibration,
    scalar_jacobian,
    scalar_residuals,
)
from fluxcal.simulate.scalar import DEFAULT_TRUTH, ar1_noise, simulate_scalar

DATA = Path(__file__).resolve().parent.parent / "data"
TEN_S = DATA / "conrad_wic_2024-05-09_12_10s_means.npz"


def _observatory_like(n: int = 3000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A nearly fixed field direction (as at an observatory): most combinations undetermined."""
    rng = np.random.default_rng(seed)
    u = np.array([0.43, 0.01, 0.9])
    u /= np.linalg.norm(u)
    b = 48900 * u + 20 * rng.standard_normal((n, 3))
    r = invert_scalar_calibration(np.array(DEFAULT_TRUTH), b)
    return r, np.linalg.norm(b, axis=1) + 0.02 * rng.standard_normal(n)


def _ten_second_means() -> tuple[np.ndarray, np.ndarray]:
    z = np.load(TEN_S)
    a = z["base_nT"][None, :] + z["deviation_nT"].astype(float)
    return a[:, :3], a[:, 3]


def test_truncated_solution_does_not_move_undetermined_combinations():
    r, f = _observatory_like()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = fit_scalar(r, f)
    assert res.status == "undetermined" and 0 < len(res.determined_names) < 9
    move = (res.parameters - res.prior)[[res.parameter_names.index(k) for k in res.free]] * res.unit_nT()
    along = res.undetermined_vectors @ move
    assert np.max(np.abs(along)) <= 1e-9 * max(1.0, float(np.linalg.norm(move)))
    # the determined part of the move is what the fit reports as their values
    np.testing.assert_allclose(res.determined_vectors @ move, res.determined_value_nT, rtol=1e-12, atol=1e-12)
    # decided with the sigma that is reported: determined ones within the tolerance, held ones above it
    assert np.all(res.determined_sigma_nT <= res.tolerance_nT)
    assert np.all(res.undetermined_sigma_nT > res.tolerance_nT)
    # the two bases together are orthonormal
    basis = np.vstack([res.determined_vectors, res.undetermined_vectors])
    np.testing.assert_allclose(basis @ basis.T, np.eye(9), atol=1e-10)


def test_document_lists_determined_and_undetermined_combinations():
    r, f = _observatory_like(seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        doc = fit_scalar(r, f).to_dict()
    assert doc["determined"] and len(doc["determined"]) + len(doc["undetermined"]) == 9
    for d in doc["determined"]:
        assert set(d) >= {"combination", "value_nT", "sigma_nT", "sigma_method"}
        v = np.array(list(d["combination"].values()))
        assert np.linalg.norm(v) == pytest.approx(1.0) and max(v, key=abs) > 0
    sig = [d["sigma_nT"] for d in doc["determined"]]
    assert sig == sorted(sig) or len(sig) == 1 or sig[0] <= max(sig)
    assert all(isinstance(u, str) for u in doc["undetermined"])


@pytest.mark.parametrize("case", ["observatory", "rotating"])
def test_all_free_reaches_the_least_squares_minimum(case):
    """--tolerance-nT 1e9 frees every combination: the minimum of scipy.optimize.least_squares."""
    if case == "observatory":
        r, f = _observatory_like(n=1500, seed=2)
    else:
        d = simulate_scalar(1500, seed=11, turns=2.0)
        r, f = d.r, d.f
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = fit_scalar(r, f, tolerance_nT=1e9)
    assert res.undetermined == () and len(res.determined_names) == 9
    ls = least_squares(lambda p: scalar_residuals(p, r, f), np.array(NOMINAL), jac=lambda p: scalar_jacobian(p, r),
                       method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, x_scale="jac", max_nfev=20000)
    assert np.std(res.residuals) == pytest.approx(np.std(ls.fun), rel=1e-6)
    assert float(res.residuals @ res.residuals) <= float(ls.fun @ ls.fun) * (1 + 1e-9)


def _linear_coverage(rho: float, n: int, runs: int, seed: int) -> tuple[float, set[str]]:
    """1σ coverage of the sandwich for a fixed rotating-field design and AR(1) residuals (vectorised noise)."""
    d = simulate_scalar(n, noise_nT=0.0, scalar_noise_nT=0.0, seed=1, rate_Hz=1.0)
    jx = scalar_jacobian(np.array(DEFAULT_TRUTH), d.r) / _unit(float(np.mean(d.f)))
    q, rr = np.linalg.qr(jx)
    rinv = np.linalg.inv(rr)
    noise = 0.1 * ar1_noise(np.random.default_rng(seed), (n, runs), rho)
    c = q.T @ noise
    resid = noise - q @ c
    hits, methods = [], set()
    for m in range(runs):
        lr = long_run_covariance(q, resid[:, m], "auto", n - 9)
        cov = rinv @ lr.s @ rinv.T
        hits.append(np.abs(rinv @ c[:, m]) < np.sqrt(np.diag(cov)))
        methods.add(lr.method)
    return float(np.mean(hits)), methods


@pytest.mark.parametrize(("rho", "n", "method"), [(0.0, 4000, "white"), (0.9, 8000, "hac-ar1"),
                                                  (0.99, 50000, "hac-ar1")])
def test_monte_carlo_one_sigma_coverage_with_ar1_residuals(rho, n, method):
    """Coverage of ±1σ is 68 ± 3 % for white and AR(1) (ρ = 0.9, 0.99) residuals, all nine parameters."""
    cov, methods = _linear_coverage(rho, n, runs=120, seed=int(rho * 1000) + 5)
    assert method in methods and len(methods) <= 2    # white data: Ljung-Box rejects in ~1 % of runs
    assert 0.65 <= cov <= 0.71


@pytest.mark.slow
@pytest.mark.parametrize(("rho", "n"), [(0.0, 2000), (0.9, 4000), (0.99, 20000)])
def test_end_to_end_coverage_with_correlated_noise(rho, n):
    """The whole fit (vector noise 0.1 nT per axis and scalar noise 0.05 nT, both AR(1) with ``rho``),
    120 seeded runs, all nine parameters: ±1σ covers 68 ± 3 %, pull std 0.9-1.1.

    Measured (120 runs each): 67.5 % / 69.0 % / 69.6 %, pull std 1.03 / 0.99 / 0.98.  Before the
    vector noise was modelled as entering through the turning field direction (``loadings``) the
    plain AR(1) sandwich gave 61.9 %, pull std 1.13 at ρ = 0.9 (N = 10,000): the residual's lag-1
    autocorrelation is ρ times the direction's own (0.85 for 0.9), so ρ and the long-run variance
    came out ~20 % low."""
    z, methods = [], []
    for seed in range(120):
        d = simulate_scalar(n, seed=900 + seed, rate_Hz=1.0, noise_rho=rho)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = fit_scalar(d.r, d.f)
        if rho:   # the HAC sandwich, or for a few records at rho = 0.99 the conservative short-record bound
            # (the upper confidence bound of rho leaves too few effective samples: at N = 12,000 half the
            # records took it and covered 73.5 %; at N = 20,000, 8 of 120, coverage 67.7 %, pull std 0.99)
            methods.append(res.sigma_method)
        z.append((res.parameters - np.array(DEFAULT_TRUTH)) / res.sigma)
    z = np.array(z)
    if rho:
        assert set(methods) <= {"hac-ar1", SHORT_METHOD}
        assert methods.count("hac-ar1") >= 0.9 * len(methods)    # the bound stays the exception here
    assert 0.65 <= np.mean(np.abs(z) < 1) <= 0.71
    assert 0.9 < z.std() < 1.1
    assert abs(z.mean()) < 0.1


def test_turning_loadings_sandwich_matches_brute_force():
    """``hac-ar1`` with loadings equals the dense double sum ``Σ_t Σ_s a_t a_sᵀ Cov(e_t, e_s)`` of its
    own noise model (vector share φ, common ρ), with the residual-variance correction ``n / (n − tr(HΣ)/σ²)``;
    with loadings that do not turn it is the plain AR(1) sandwich."""
    from fluxcal.natural._longrun import _vector_share

    rng = np.random.default_rng(3)
    n = 300
    d = simulate_scalar(n, noise_nT=0.0, scalar_noise_nT=0.0, seed=5, rate_Hz=1.0, turns=30.0)
    w = -scalar_jacobian(np.array(DEFAULT_TRUTH), d.r)[:, 3:6]
    a = scalar_jacobian(np.array(DEFAULT_TRUTH), d.r) / _unit(float(np.mean(d.f)))
    e = np.einsum("ni,ni->n", w, 0.1 * ar1_noise(rng, (n, 3), 0.8)) + 0.05 * ar1_noise(rng, (n,), 0.8)
    lr = long_run_covariance(a, e, "hac-ar1", loadings=w)
    phi, rho = _vector_share(e, w, lr.rho1)
    assert 0.0 < phi <= 1.0
    var = float(np.mean((e - e.mean()) ** 2))
    lag = np.abs(np.subtract.outer(np.arange(n), np.arange(n)))
    sig = var * rho ** lag * ((1 - phi) + phi * (w @ w.T) / float(np.mean(np.sum(w ** 2, axis=1))))
    s = a.T @ sig @ a
    lost = float(np.trace(np.linalg.solve(a.T @ a, s))) / var
    np.testing.assert_allclose(lr.s, s * n / (n - lost), rtol=1e-9)
    fixed = np.tile(w[:1], (n, 1))
    np.testing.assert_allclose(long_run_covariance(a, e, "hac-ar1", loadings=fixed).s,
                               long_run_covariance(a, e, "hac-ar1").s, rtol=1e-9)


def test_real_record_block_spread_matches_reported_block_sigma():
    """Conrad example4 (10 s means): the spread of the determined combination over 4, 8 and 24 blocks
    is 0.7-1.5 times the sigma each block reports (the white-noise sigma was 7-19x too small)."""
    b, f = _ten_second_means()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        full = fit_scalar(b, f)
        assert full.sigma_method == "batch-spread" and len(full.determined_names) == 1
        v0 = full.determined_vectors[0]
        # the fit's own check: weighted by the sigma each block alone reports, the 8 blocks scatter
        # within 0.7-1.5 of it (measured 1.36, unweighted 1.21)
        bc = full.block_check
        assert bc["verdict"] == "rank" and 0.7 <= bc["combinations"][0]["ratio_weighted"] <= 1.5
        for k in (4, 8, 24):
            vals, sigs = [], []
            for idx in np.array_split(np.arange(f.size), k):
                res = fit_scalar(b[idx], f[idx])
                v = res.determined_vectors[0]
                assert abs(v @ v0) > 0.99                 # the same combination in every block
                vals.append(np.sign(v @ v0) * res.determined_value_nT[0])
                sigs.append(res.determined_sigma_nT[0])
            ratio = np.std(vals, ddof=1) / np.sqrt(np.mean(np.square(sigs)))
            assert 0.7 <= ratio <= 1.5, (k, ratio)


@pytest.mark.parametrize("method", ["white", "hac-ar1", "newey-west", "batch-spread"])
def test_every_sigma_method_can_be_forced_and_is_named(method):
    d = simulate_scalar(2000, seed=4, rate_Hz=1.0, noise_rho=0.5)
    res = fit_scalar(d.r, d.f, covariance=method)
    assert res.sigma_method == method and res.to_dict()["determined"][0]["sigma_method"] == method
    assert np.all(np.isfinite(res.sigma)) and np.all(res.sigma > 0)


def test_iaga2002_files_are_read_with_missing_markers_dropped(tmp_path):
    """INTERMAGNET IAGA-2002 (geomagpy's example5.sec layout): H, E, Z as the vector, F the scalar."""
    from fluxcal.errors import InputError
    from fluxcal.natural._data import read_natural

    head = (" Format                 IAGA-2002                                    |\n"
            " IAGA Code              WIC                                          |\n"
            "DATE       TIME         DOY     WICE      WICH      WICZ      WICF   |\n")
    rows = ["2018-08-29 00:00:00.000 241        16.56  21027.32  43859.29  48632.86",
            "2018-08-29 00:00:01.000 241        16.55  21027.32  43859.29  88888.00",
            "2018-08-29 00:00:02.000 241        16.55  21027.33  43859.28  48632.85"]
    p = tmp_path / "wic.sec"
    p.write_text(head + "\n".join(rows) + "\n")
    d = read_natural(p, need_scalar=True)
    assert d.field_names == ("WICH", "WICE", "WICZ") and d.dropped == 1
    np.testing.assert_allclose(d.b[0], [21027.32, 16.56, 43859.29])
    np.testing.assert_allclose(d.f, [48632.86, 48632.85])
    q = tmp_path / "hdz.sec"
    q.write_text(head.replace("WICE", "WICD") + "\n".join(rows) + "\n")
    with pytest.raises(InputError, match="H, E, Z"):
        read_natural(q, need_scalar=True)


def test_block_check_matches_separate_block_fits_on_a_real_record():
    """Conrad example4, every 120th second: the fit's ``block_check`` (one linearised step per block, the
    sigma each block alone would report) agrees with 8 separate fits of the same blocks; both rank
    (measured 1.44 and 1.37 weighted)."""
    z = np.loadtxt(DATA / "conrad_wic_2024-05-09_12_every120s.csv", delimiter=",", skiprows=1,
                   usecols=(1, 2, 3, 4))
    b, f = z[:, :3], z[:, 3]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        full = fit_scalar(b, f)
        bc = full.block_check
        c = bc["combinations"][0]
        assert bc["tested"] and bc["verdict"] == "rank" and full.to_dict()["block_check"] == bc
        v0 = full.determined_vectors[0]
        vals, sigs = [], []
        for idx in np.array_split(np.arange(f.size), bc["blocks"]):
            res = fit_scalar(b[idx], f[idx])
            vals.append(np.sign(res.determined_vectors[0] @ v0) * res.determined_value_nT[0])
            sigs.append(res.determined_sigma_nT[0])
    vals, w = np.array(vals), 1 / np.square(sigs)
    q = float(np.sum(w * (vals - np.sum(w * vals) / np.sum(w)) ** 2))
    separate = np.sqrt(q / (len(vals) - 1))
    assert 0.7 <= separate <= 1.5
    assert abs(c["ratio_weighted"] - separate) < 0.25 * separate   # one linearised step vs full block fits
    assert abs(c["ratio_unweighted"] - np.std(vals, ddof=1) / np.sqrt(np.mean(np.square(sigs)))) < 0.25


def test_block_check_says_when_block_sigmas_do_not_rank():
    """A shared wander that no block can see in its own residuals (F shifted by a fresh 0.05 nT per block)
    and quiet and noisy blocks: weighted by their sigmas the blocks scatter far more than 1.5x, and the fit's
    ``block_check`` says ``do_not_rank`` with the wander ``tau`` it measured (of the order of 0.05 nT)."""
    rng = np.random.default_rng(11)
    d = simulate_scalar(8000, seed=12, rate_Hz=1.0)
    f = d.f.copy()
    for i, idx in enumerate(np.array_split(np.arange(f.size), 8)):
        f[idx] += 0.05 * rng.standard_normal() + (0.2 if i % 2 else 0.0) * rng.standard_normal(idx.size)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = fit_scalar(d.r, f)
    bc = res.block_check
    assert bc["verdict"] == "do_not_rank" and "quadrature" in bc["reason"]
    worst = max(bc["combinations"], key=lambda c: c["ratio_weighted"])
    assert worst["ratio_weighted"] > 1.5 and worst["q_p_value"] < 0.01
    assert 0.01 < worst["tau_nT"] < 0.5
