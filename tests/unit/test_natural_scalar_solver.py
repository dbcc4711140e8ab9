"""The scalar fit's solver (issue 24 item 1): the analytic Jacobian against finite differences, and the
all-free fit on real observatory records equal to scipy's ``least_squares`` minimum.

Real data: Conrad Observatory (WIC) excerpts of geomagpy 2.0.2's example4 (CC BY 4.0; see
tests/data/LICENSE-conrad-observatory.txt): 10 s means, every 120th second, 900 s means.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from fluxcal.errors import InputError
from fluxcal.natural._data import read_natural
from fluxcal.natural._lm import levenberg_marquardt
from fluxcal.natural.scalar import NOMINAL, fit_scalar, scalar_jacobian, scalar_residuals

DATA = Path(__file__).resolve().parent.parent / "data"
#: scipy's default relative cost tolerance: the two minima must agree to it
SCIPY_FTOL = 1e-8


def _record(name: str) -> tuple[np.ndarray, np.ndarray]:
    path = DATA / name
    if path.suffix == ".npz":
        z = np.load(path)
        a = z["base_nT"][None, :] + z["deviation_nT"].astype(float)
        return a[:, :3], a[:, 3]
    d = read_natural(path, need_scalar=True)
    return d.b, d.f


def _scipy(r: np.ndarray, f: np.ndarray):
    """scipy's trust-region reflective solver on the same model, analytic Jacobian, x_scale="jac".

    Trials outside the angles' domain get a large constant residual (scipy cannot reject a step)."""
    def fun(p):
        try:
            return scalar_residuals(p, r, f)
        except InputError:
            return np.full(f.size, 1e6)

    def jac(p):
        try:
            return scalar_jacobian(p, r)
        except InputError:
            return np.zeros((f.size, 9))

    return least_squares(fun, np.array(NOMINAL), jac=jac, method="trf", x_scale="jac", max_nfev=2000)


def test_analytic_jacobian_matches_central_differences():
    r, f = _record("conrad_wic_2024-05-09_12_every120s.csv")
    p = np.array([1.002, 0.997, 1.001, 30.0, -12.0, 45.0, 0.2, -0.15, 0.1])
    jac = scalar_jacobian(p, r)
    steps = np.array([1e-6] * 3 + [1e-3] * 3 + [1e-5] * 3)   # public units: scale, nT, degree
    for i, h in enumerate(steps):
        dp = np.zeros(9)
        dp[i] = h
        fd = (scalar_residuals(p + dp, r, f) - scalar_residuals(p - dp, r, f)) / (2 * h)
        # the central difference's truncation is O(h^2 |d3|B||) and its rounding ~ eps |B| / h
        tol = 1e-6 * np.max(np.abs(jac[:, i])) + 4e-16 * 5e4 / h
        np.testing.assert_allclose(jac[:, i], fd, rtol=0, atol=tol, err_msg=f"parameter {i}")


@pytest.mark.parametrize("name", ["conrad_wic_2024-05-09_12_every120s.csv",
                                  "conrad_wic_2024-05-09_12_10s_means.npz"])
def test_all_free_fit_on_real_records_equals_scipy_minimum(name):
    """Everything free (--tolerance-nT 1e9) on real, ill-conditioned records: the same minimum as scipy."""
    r, f = _record(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = fit_scalar(r, f, tolerance_nT=1e9)
    ls = _scipy(r, f)
    # converged; a real day may also show a drift or step across its blocks (said in status)
    assert res.status in ("ok", "drift", "step") and res.undetermined == ()
    ours, theirs = float(res.residuals @ res.residuals), float(ls.fun @ ls.fun)
    assert ours <= theirs * (1 + SCIPY_FTOL)
    assert abs(ours - theirs) <= SCIPY_FTOL * theirs
    # the same estimate, to a small fraction of the reported sigma
    assert np.max(np.abs(res.parameters - ls.x) / res.sigma) < 0.01


def test_levenberg_marquardt_rejects_steps_outside_the_domain_and_converges():
    """A curved valley (Rosenbrock as residuals) with a wall: steps beyond x0 > 1.5 raise InputError."""
    def fun(x):
        if x[0] > 1.5:
            raise InputError("x", None, "x0 <= 1.5", x[0])
        return np.array([10.0 * (x[1] - x[0] ** 2), 1.0 - x[0]])

    def jac(x):
        return np.array([[-20.0 * x[0], 10.0], [-1.0, 0.0]])

    out = levenberg_marquardt(fun, jac, np.array([-1.2, 1.0]))
    assert out.converged
    np.testing.assert_allclose(out.x, [1.0, 1.0], atol=1e-7)
    assert float(out.fun @ out.fun) < 1e-20


def test_short_correlated_record_gets_a_conservative_sigma_and_a_warning():
    """24 samples of strongly correlated noise: the correlation cannot be estimated, so the sigma is the
    conservative bound, named, warned about and larger than the white one; never the white sigma silently."""
    from fluxcal.errors import FluxcalWarning
    from fluxcal.natural.scalar import SHORT_METHOD
    from fluxcal.simulate.scalar import simulate_scalar

    d = simulate_scalar(24, seed=3, rate_Hz=1.0, noise_rho=0.98)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = fit_scalar(d.r, d.f)
    assert res.sigma_method == SHORT_METHOD and "conservative" in res.sigma_warning
    assert any(issubclass(w.category, FluxcalWarning) and "conservative" in str(w.message) for w in caught)
    doc = res.to_dict()
    assert doc["sigma_warning"] == res.sigma_warning and doc["sigma_method"] == SHORT_METHOD
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        white = fit_scalar(d.r, d.f, covariance="white")
    assert np.all(res.sigma >= white.sigma)


def _ar1_pulls(n: int, rho: float, seed0: int, runs: int = 200) -> tuple[np.ndarray, list[str]]:
    """(estimate − truth)/sigma of the nine parameters over ``runs`` seeded simulations with AR(1) noise
    (shape (runs, 9)) and each run's ``sigma_method``."""
    from fluxcal.simulate.scalar import DEFAULT_TRUTH, simulate_scalar

    z, methods = [], []
    for seed in range(runs):
        d = simulate_scalar(n, seed=seed0 + seed, rate_Hz=1.0, noise_rho=rho)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = fit_scalar(d.r, d.f)
        methods.append(res.sigma_method)
        z.append((res.parameters - np.array(DEFAULT_TRUTH)) / res.sigma)
    return np.array(z), methods


@pytest.mark.slow
def test_short_strongly_correlated_record_coverage():
    """AR(1) noise with rho = 0.98 on 192 samples (the Swarm A case: lag-1 0.986), 200 seeds, all nine
    parameters: the reported sigma covers at least 68 % - 4 %.  Measured: 70.5 %, pull std 1.74, 174 bounds
    (the rule before this session's: 70.6 %, 178; the hac-ar1 sigma alone covered 52 %, pull std 2.03)."""
    from fluxcal.natural.scalar import SHORT_METHOD

    z, methods = _ar1_pulls(192, 0.98, 5000)
    assert np.mean(np.abs(z) < 1) >= 0.64
    assert methods.count(SHORT_METHOD) >= 150


@pytest.mark.slow
@pytest.mark.parametrize(("drift_nT", "low", "high"), [(0.0, 0.0, 0.07), (0.3, 0.90, 1.0)])
def test_drift_test_finds_a_slow_offset_drift_and_keeps_its_false_alarm_rate(drift_nT, low, high):
    """offset_x drifting linearly by ``drift_nT`` over 2000 samples (vector noise 0.1 nT), 200 seeds:
    the block trend/step test flags it (status drift or step) in >= 90 % of runs, and without a drift in
    <= 7 % (nominal 5 %).  Measured: 100 % (199 drift, 1 step) with 0.3 nT, 85.5 % with 0.2 nT, 4.0 % without."""
    from fluxcal.simulate.scalar import simulate_scalar

    flagged = 0
    for seed in range(200):
        d = simulate_scalar(2000, seed=7000 + seed, rate_Hz=1.0)
        r = d.r.copy()
        r[:, 0] += drift_nT * np.linspace(0.0, 1.0, r.shape[0])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = fit_scalar(r, d.f)
        assert res.drift_test["tested"]
        flagged += res.status in ("drift", "step")
    assert low <= flagged / 200 <= high


def test_all_free_fit_without_a_minimum_names_its_valley():
    """900 s means of the storm's onset, everything free: the misfit has no minimum within the iteration
    limit (scipy's neither: 1.083 nT² at its 2,000-evaluation limit).  The fit says ``valley``, names the combination
    and measures it in sigmas; running on moves the estimate along that very combination and lowers the
    misfit, which is what makes it a valley rather than a slow solver."""
    from fluxcal.errors import ConvergenceWarning
    from fluxcal.natural.scalar import STAT_CHI2_TOL, VALLEY_SIGMA_NT, _unit

    r, f = _record("conrad_wic_2024-05-10T17_900s.cdf")
    with pytest.warns(ConvergenceWarning, match="flat valley"):
        res = fit_scalar(r, f, tolerance_nT=1e9, max_iterations=60)
    v = res.valley
    assert res.status == "valley" and v["combination"] in res.message
    assert v["sigma_nT"] > VALLEY_SIGMA_NT and v["remaining_chi2"] > STAT_CHI2_TOL
    assert res.to_dict()["valley"] == v
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        more = fit_scalar(r, f, tolerance_nT=1e9, max_iterations=120)
    assert float(more.residuals @ more.residuals) < float(res.residuals @ res.residuals)
    move = (more.parameters - res.parameters) * _unit(res.f_mean_nT)
    vec = np.array([v["vector"][k] for k in res.free])
    assert abs(vec @ move) > 0.8 * np.linalg.norm(move)      # the continuation runs along the named valley


def test_iteration_limit_on_a_determined_problem_is_not_a_valley():
    """Cut short on a well-determined simulated record: ``not_converged`` with the remaining step in sigmas,
    not ``valley``; two iterations leave a remaining step far below 0.1 sigma: converged statistically."""
    from fluxcal.errors import ConvergenceWarning
    from fluxcal.natural.scalar import STAT_CHI2_TOL
    from fluxcal.simulate.scalar import simulate_scalar

    d = simulate_scalar(400, seed=4)
    with pytest.warns(ConvergenceWarning, match="iteration limit"):
        one = fit_scalar(d.r, d.f, max_iterations=1)
    assert one.status == "not_converged" and one.valley["remaining_chi2"] > STAT_CHI2_TOL
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)
        two = fit_scalar(d.r, d.f, max_iterations=2)
    assert two.status == "ok" and two.valley["statistically_converged"]
    assert "converged statistically" in two.message


@pytest.mark.slow
def test_long_correlated_record_keeps_the_estimated_sigma():
    """AR(1) noise with rho = 0.99 on 12,000 samples, 200 seeds, all nine parameters: the HAC sandwich is the
    rule and the conservative bound the minority (with the upper bound deciding, half the records took it and
    covered 73.5 %); never under-covering.  Measured: bound in 61 of 200, coverage 72.0 %, pull std 0.94 —
    still too eager (docs/real-data.md, "Short records"), which is why the upper limits are loose."""
    from fluxcal.natural.scalar import SHORT_METHOD

    z, methods = _ar1_pulls(12000, 0.99, 900)
    assert methods.count(SHORT_METHOD) <= 80
    assert 0.64 <= np.mean(np.abs(z) < 1) <= 0.76
    assert 0.85 < z.std() < 1.1
