"""Linearity of reading against applied field: a calibrated test and a significant "out of spec".

For each run (setup, coil axis) the level means of the loaded sensor axis are fitted with
``y = c + g u + q u² + k u³`` (``u = b / b_max``; quadratic only with fewer than five levels).  The
relative non-linear coefficients ``ν = (q, k) / |g|`` are the deviations from a straight line at
full applied field, relative to the reading there (Table 1 asks for less than 1e-3), with
covariance ``σ² [(XᵀX)⁻¹]_{νν} / g²`` (``σ`` the level-mean noise of the axis, ``dof`` its degrees
of freedom).  An ambient disturbance that outlives a level makes the level errors of a run
correlated in time, and the level order 0, +b1, −b1, +b2, ... turns its drift into a quadratic term:
:func:`correlated_poly_fits` (used by the ground fit) therefore fits by generalized least squares
with an AR(1)-plus-white model of the level errors in acquisition order, its two parameters
estimated by REML over the range and taken at the least favourable value of their confidence set;
white errors give back the ordinary fit.

* **Detection** (:func:`linearity_test`): the Wald statistic ``W = Σ_runs νᵀ Cov(ν)⁻¹ ν`` over all
  runs of a range; ``W / m ~ F(m, dof)`` for a perfectly linear sensor (``m`` coefficients in all),
  so "non-linearity detected" (``p < alpha``) has false-alarm rate ``alpha`` (Monte Carlo in
  tests/unit/test_ground_fit.py).
* **Out of spec** only when the non-linearity is detected (``p < alpha``) *and* some coefficient
  exceeds the spec with significance: its one-sided lower bound ``|ν| − t σ_ν`` is above ``spec``,
  with ``t`` the Student quantile for ``dof`` Bonferroni-adjusted over the ``m`` coefficients (so a
  linear sensor is called out of spec with probability below ``alpha``).
  **Within spec** when every upper bound ``|ν| + z σ_ν`` is below ``spec``; otherwise not resolved.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["ROUNDING_VARIANCE", "LevelCorrelation", "LinearityTest", "correlated_poly_fits", "first_rows",
           "linearity_test", "poly_coefficients"]


def poly_coefficients(b: NDArray[np.float64], y: NDArray[np.float64], sigma: float | NDArray[np.float64],
                      degree: int = 3) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Relative non-linear coefficients of level means and their covariance (batched).

    Parameters
    ----------
    b : ndarray, shape (..., L), nT
        Applied field of each level.
    y : ndarray, shape (..., L), digits
        Level means of the loaded axis.
    sigma : float or ndarray, shape (...)
        Noise of one level mean, digits.
    degree : {2, 3}

    Returns
    -------
    nu : ndarray, shape (..., degree − 1)
        ``(q, k) / |g|`` (dimensionless: deviation at full field over the reading there).
    cov : ndarray, shape (..., degree − 1, degree − 1)
    """
    b = np.asarray(b, dtype=float)
    y = np.asarray(y, dtype=float)
    bmax = np.max(np.abs(b), axis=-1, keepdims=True)
    u = b / bmax
    x = u[..., :, None] ** np.arange(degree + 1)                  # (..., L, d+1)
    xtx_inv = np.linalg.inv(np.einsum("...li,...lj->...ij", x, x))
    coef = np.einsum("...ij,...lj,...l->...i", xtx_inv, x, y)
    g = np.abs(coef[..., 1])
    g = np.where(g > 0, g, np.inf)
    nu = coef[..., 2:] / g[..., None]
    s = np.asarray(sigma, dtype=float)
    cov = xtx_inv[..., 2:, 2:] * (s / g)[..., None, None] ** 2
    return nu, cov


@dataclass(frozen=True)
class LinearityTest:
    """The linearity test of one range (or of a batch of campaigns: arrays over the leading axes).

    Attributes
    ----------
    statistic : float
        ``W / m``.
    m : int
        Number of non-linear coefficients tested.
    dof : float
        Degrees of freedom of the noise estimate.
    p_value : float
    detected : bool
        ``p_value < alpha``.
    out_of_spec, within_spec : bool
    verdict : str
        ``"out of spec"``, ``"within spec"`` or ``"not resolved"``.
    alpha, spec : float
    """

    statistic: float
    m: int
    dof: float
    p_value: float
    detected: bool
    out_of_spec: bool
    within_spec: bool
    verdict: str
    alpha: float
    spec: float

    def to_dict(self) -> dict[str, object]:
        """JSON-ready."""
        return {"statistic_F": float(self.statistic), "coefficients": int(self.m), "dof": float(self.dof),
                "p_value": float(self.p_value), "nonlinearity_detected": bool(self.detected),
                "out_of_spec": bool(self.out_of_spec), "within_spec": bool(self.within_spec),
                "verdict": self.verdict, "alpha": self.alpha, "spec": self.spec}


def linearity_test(nu: NDArray[np.float64], cov: NDArray[np.float64], dof: float, spec: float = 1e-3,
                   alpha: float = 0.05) -> LinearityTest:
    """Detection and spec test over all runs of a range (batched over leading axes of ``nu``).

    Parameters
    ----------
    nu : ndarray, shape (..., R, c)
        Relative non-linear coefficients of ``R`` runs (:func:`poly_coefficients`).
    cov : ndarray, shape (..., R, c, c)
    dof : float
        Degrees of freedom of the level noise (``inf``: known).
    spec, alpha : float

    Returns
    -------
    LinearityTest
        Scalars for a single range, arrays for a batch.
    """
    from scipy import stats

    nu = np.asarray(nu, dtype=float)
    cov = np.asarray(cov, dtype=float)
    ok = np.all(np.isfinite(nu), axis=-1)
    w = np.einsum("...i,...ij,...j->...", nu, np.linalg.pinv(cov), nu)
    w = np.where(ok, w, 0.0)
    m = int(nu.shape[-2] * nu.shape[-1])
    stat = np.sum(w, axis=-1) / m
    dof = float(dof)
    p = stats.chi2.sf(stat * m, m) if not np.isfinite(dof) else stats.f.sf(stat, m, max(dof, 1.0))
    # Bonferroni over the m coefficients; Student's t since the noise is estimated with `dof` degrees of freedom
    z = stats.norm.isf(alpha / m) if not np.isfinite(dof) else stats.t.isf(alpha / m, max(dof, 1.0))
    sig = np.sqrt(np.maximum(np.diagonal(cov, axis1=-2, axis2=-1), 0.0))
    a = np.abs(nu)
    # out of spec needs both: the non-linearity is detected at all (the Wald test), and some coefficient's
    # lower bound is above the spec -- a single large-but-uncertain coefficient in an undetected set is not enough
    out = (p < alpha) & np.any(ok[..., None] & (a - z * sig > spec), axis=(-2, -1))
    within = np.all(ok[..., None] & (a + z * sig < spec), axis=(-2, -1))
    verdict = np.where(out, "out of spec", np.where(within, "within spec", "not resolved"))
    if np.ndim(stat) == 0:
        return LinearityTest(float(stat), m, dof, float(p), bool(p < alpha), bool(out), bool(within), str(verdict),
                             float(alpha), float(spec))
    return LinearityTest(stat, m, dof, p, p < alpha, out, within, verdict, float(alpha), float(spec))  # type: ignore[arg-type]


@dataclass(frozen=True)
class LevelCorrelation:
    """Correlation of the level-mean errors in time, estimated by REML (:func:`correlated_poly_fits`).

    The error of level ``l`` of a run is modelled as ``σ² [(1 − c) δ_lk + c ρ^|n_l − n_k|]`` with
    ``n`` the level's place in the run's acquisition order: a white part (sensor noise, coil level
    error, quantization) and an AR(1) part (the ambient disturbance that outlives a level).

    Attributes
    ----------
    share : float
        ``c`` used by the test: the correlated fraction of the level-mean variance (0: white), the
        least favourable member of the confidence set.
    rho : float
        ``ρ`` used by the test, the correlation of that part between consecutive levels.
    loglik_gain : float
        REML log-likelihood of the maximum minus that of white level errors (≥ 0; about
        ``χ²₂ / 2`` for white errors).
    share_reml, rho_reml : float
        The REML estimate of ``(c, ρ)``.
    """

    share: float = 0.0
    rho: float = 0.0
    loglik_gain: float = 0.0
    share_reml: float = 0.0
    rho_reml: float = 0.0


#: Variance of the rounding error of an integer reading that the noise does not dither, digits²: the
#: floor of a level mean's variance in the test (see :func:`correlated_poly_fits`).
ROUNDING_VARIANCE = 1.0 / 12.0


def first_rows(sample_level: NDArray[np.int64], n_levels: int) -> NDArray[np.int64]:
    """Acquisition order of the levels: the row of each level's first sample.

    Parameters
    ----------
    sample_level : ndarray of int, shape (N,)
        Level of each sample, samples in file (acquisition) order.
    n_levels : int

    Returns
    -------
    ndarray of int, shape (n_levels,)
    """
    first = np.full(int(n_levels), np.iinfo(np.int64).max)
    np.minimum.at(first, np.asarray(sample_level), np.arange(np.size(sample_level)))
    return first


#: The REML grid: correlated share and consecutive-level correlation.
_SHARE_GRID = np.linspace(0.0, 1.0, 21)
_RHO_GRID = np.concatenate([np.linspace(0.0, 0.9, 19), [0.925, 0.95, 0.97, 0.98, 0.99]])


def correlated_poly_fits(b_runs: list[NDArray[np.float64]], y_runs: list[NDArray[np.float64]],
                         order_runs: list[NDArray[np.float64]], group: list[int], correlated: bool = True,
                         quantum: float = 0.0, confidence: float = 0.95
                         ) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]], NDArray[np.float64],
                                    LevelCorrelation]:
    """Relative non-linear coefficients of many runs with level errors correlated in time (GLS, REML).

    Each run's level means are fitted with ``c + g u + q u² + k u³`` (``u = b / b_max``; quadratic
    with fewer than five levels) by generalized least squares under the error model of
    :class:`LevelCorrelation`, whose ``(c, ρ)`` are shared by all runs and estimated by restricted
    maximum likelihood on a grid; ``σ²`` is pooled per ``group`` (the loaded sensor axis).  With
    ``correlated=False`` (or ``c = 0``) this is ordinary least squares with the pooled white
    noise, i.e. :func:`poly_coefficients` with the residual scatter about the polynomials.

    Why: a disturbance correlated over several levels drifts along the run, and the level
    sequence 0, +b1, −b1, +b2, ... puts ``|b|`` in time order, so a drift looks like a quadratic
    term and the white scatter about the polynomial understates its uncertainty.

    Parameters
    ----------
    b_runs : list of ndarray, shape (L_r,), nT
        Applied field of each level of each run.
    y_runs : list of ndarray, shape (L_r,), digits
        Level means of the loaded axis.
    order_runs : list of ndarray, shape (L_r,)
        Acquisition order of the levels within the run (any increasing key, e.g. the first sample's
        row in the file); only the ranks are used.
    group : list of int
        Noise group of each run (the loaded sensor axis).
    correlated : bool
        Estimate ``(c, ρ)`` (True) or assume white level errors (False).
    quantum : float
        Floor of the level-mean variance, digits² (``1/12`` for integer readings: the rounding
        error of a level whose samples the noise hardly dithers).  Such errors are discrete, not
        Gaussian, and with one residual degree of freedom per run (five levels) the pooled
        estimate falls too often far below the true variance; the floor stops that (it only acts
        where the estimate is below one rounding variance).
    confidence : float
        Level of the REML likelihood-ratio confidence set of ``(c, ρ)``; the coefficients and
        covariance returned are those of the set's member with the smallest joint Wald statistic
        (the least favourable correlation the data allow), so the test's false-alarm rate holds
        although ``(c, ρ)`` are estimated from few residuals.

    Returns
    -------
    nu : list of ndarray, shape (d − 1,)
        ``(q, k) / |g|`` per run (``(q,) / |g|`` for a quadratic; empty for a run with fewer than
        ``d + 2`` levels).
    cov : list of ndarray, shape (d − 1, d − 1)
    dof : ndarray, shape (R,)
        Degrees of freedom of each run's pooled noise (its group's levels minus coefficients).
    corr : LevelCorrelation
    """
    shares, rhos = (np.meshgrid(_SHARE_GRID, _RHO_GRID, indexing="ij") if correlated
                    else (np.zeros((1, 1)), np.zeros((1, 1))))
    shares, rhos = shares.ravel(), rhos.ravel()
    ng = shares.size
    keep, parts = [], []
    for r, (b, y, o) in enumerate(zip(b_runs, y_runs, order_runs)):
        b, y = np.asarray(b, float), np.asarray(y, float)
        nlev = np.unique(b).size
        deg = 3 if nlev >= 5 else 2
        if nlev < deg + 2:
            continue
        x = (b / np.max(np.abs(b)))[:, None] ** np.arange(deg + 1)
        rank = np.argsort(np.argsort(np.asarray(o, float), kind="stable"), kind="stable").astype(float)
        lag = np.abs(rank[:, None] - rank[None, :])
        with np.errstate(divide="ignore", invalid="ignore"):
            corr = np.where(lag == 0, 1.0, rhos[:, None, None] ** lag)       # 0**0 = 1
        rmat = (1.0 - shares)[:, None, None] * np.eye(b.size) + shares[:, None, None] * corr
        rinv = np.linalg.inv(rmat)                                          # (G, L, L)
        rx = rinv @ x                                                       # (G, L, p)
        a = x.T[None] @ rx                                                  # (G, p, p)
        ainv = np.linalg.inv(a)
        beta = (ainv @ (rx.transpose(0, 2, 1) @ y)[..., None])[..., 0]      # (G, p)
        e = y[None, :] - beta @ x.T
        q = np.sum(e * (rinv @ e[..., None])[..., 0], axis=-1)
        ld = np.linalg.slogdet(rmat)[1] + np.linalg.slogdet(a)[1]
        keep.append(r)
        parts.append((group[r], b.size - deg - 1, q, ld, beta, ainv))
    nrun = len(b_runs)
    nu_out = [np.empty(0) for _ in range(nrun)]
    cov_out = [np.empty((0, 0)) for _ in range(nrun)]
    dof_out = np.zeros(nrun)
    if not parts:
        return nu_out, cov_out, dof_out, LevelCorrelation()
    groups = sorted({p[0] for p in parts})
    qg = {k: np.zeros(ng) for k in groups}
    dg = dict.fromkeys(groups, 0)
    ld_sum = np.zeros(ng)
    for k, d, q, ld, _beta, _ai in parts:
        qg[k] += q
        dg[k] += d
        ld_sum += ld
    ll = -0.5 * ld_sum
    for k in groups:
        ll -= 0.5 * dg[k] * np.log(np.maximum(qg[k] / max(dg[k], 1), 1e-300))
    top = int(np.argmax(ll))
    white = int(np.flatnonzero(shares == 0.0)[0])
    # every grid point the data do not reject (REML likelihood ratio, 2 parameters), then the one that makes
    # the joint Wald statistic smallest: the test holds for any correlation in the confidence set
    # (Berger & Boos 1994), since a point estimate of (c, rho) from a few residuals is too often too small
    plaus = ll >= ll[top] - 0.5 * _chi2_2(confidence) if correlated else np.ones(ng, bool)
    wald = np.zeros(ng)
    per_run = []
    for k, _d, _q, _ld, beta, ainv in parts:
        s2 = np.maximum(qg[k] / max(dg[k], 1), quantum)                     # (G,)
        g = np.abs(beta[:, 1])
        g = np.where(g > 0, g, np.inf)
        nu = beta[:, 2:] / g[:, None]
        cov = ainv[:, 2:, 2:] * (s2 / g ** 2)[:, None, None]
        wald += np.einsum("gi,gi->g", nu, np.linalg.solve(cov, nu[..., None])[..., 0])
        per_run.append((nu, cov, dg[k]))
    best = int(np.flatnonzero(plaus)[np.argmin(wald[plaus])])
    for r, (nu, cov, d) in zip(keep, per_run):
        nu_out[r] = nu[best]
        cov_out[r] = cov[best]
        dof_out[r] = d
    return nu_out, cov_out, dof_out, LevelCorrelation(float(shares[best]), float(rhos[best]),
                                                      float(ll[top] - ll[white]), float(shares[top]),
                                                      float(rhos[top]))


def _chi2_2(confidence: float) -> float:
    """Quantile of chi-square with 2 degrees of freedom (closed form)."""
    return float(-2.0 * np.log1p(-confidence))
