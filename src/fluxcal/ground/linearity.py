"""Linearity of reading against applied field: a calibrated test and a significant "out of spec".

For each run (setup, coil axis) the level means of the loaded sensor axis are fitted with
``y = c + g u + q u² + k u³`` (``u = b / b_max``; quadratic only with fewer than five levels).  The
relative non-linear coefficients ``ν = (q, k) / |g|`` are the deviations from a straight line at
full applied field, relative to the reading there (Table 1 asks for less than 1e-3; the
repeated-runs test takes the odd term relative to the signed slope, the sensor axis's own sense).

* **The ground fit's test** (:func:`repeated_runs_test`, issue 24 round 2): each sensor axis is
  loaded in one run per setup, and a non-linearity is the axis's own, the same in each of its runs,
  while an ambient disturbance drifts differently in every run.  The runs of an axis are repeated
  measurements, and a sign-flip randomization test over whole runs (Wilks' Λ of the axes' means
  against their between-run scatter) holds its level whatever the level errors' correlation in
  time, distribution or variance, as long as each run's errors are symmetric about zero and
  independent of the other runs'.  The axes' coefficients carry the between-run scatter as their
  uncertainty.
* **The model-based test** (where there are too few repeated runs, and for comparison): an
  ambient disturbance that outlives a level makes the level errors of a run correlated in time,
  and the level order 0, +b1, −b1, +b2, ... turns its drift into a quadratic term:
  :func:`correlated_poly_fits` fits by generalized least squares with an AR(1)-plus-white model of
  the level errors in acquisition order, its two parameters estimated by REML over the range; the
  coefficients are taken at the least favourable value of their confidence set, and their
  covariance is scaled so that the test below has its nominal level, by a parametric bootstrap of
  the range under the fitted null; white errors give back the ordinary fit.  The Wald statistic
  ``W = Σ_runs νᵀ Cov(ν)⁻¹ ν`` over all runs of a range (:func:`linearity_test`) is ``m F(m, dof)``
  for a perfectly linear sensor with white level errors (``m`` coefficients in all; Monte Carlo in
  tests/unit/test_ground_fit.py); with the correlation estimated, the bootstrap's scale of the
  covariance puts the same F critical value at the bootstrap's ``1 − alpha`` quantile.  From 3-5
  residuals per run the correlation is poorly estimated, and that test is conservative at some
  correlation times (docs/paper-reproduction.md).
* **Out of spec** only when the non-linearity is detected (``p < alpha``; ``p ≤ alpha`` for the
  randomization p-value) *and* some coefficient exceeds the spec with significance: its one-sided
  lower bound ``|ν| − t σ_ν`` is above ``spec``, with ``t`` the Student quantile for ``dof``
  Bonferroni-adjusted over the ``m`` coefficients (so a linear sensor is called out of spec with
  probability below ``alpha``).  **Within spec** when every upper bound ``|ν| + t σ_ν`` is below
  ``spec``; otherwise not resolved.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["MAX_PATTERNS", "METHODS", "N_BOOT", "N_FLIPS", "ROUNDING_VARIANCE", "LevelCorrelation", "LinearityTest",
           "correlated_poly_fits", "first_rows", "linearity_test", "poly_coefficients", "repeated_runs_test"]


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
        ``W / m`` (``"wald"``); for ``"repeated-runs"`` Rao's F form of Wilks' Λ (F-distributed for
        Gaussian errors; the p-value does not use that).
    m : int
        Number of non-linear coefficients tested (``"repeated-runs"``: per sensor axis, not per run).
    dof : float
        Degrees of freedom of the noise estimate (``"repeated-runs"``: of the between-run scatter).
    p_value : float
    detected : bool
        ``p_value < alpha`` (``"wald"``) or ``p_value <= alpha`` (``"repeated-runs"``: a randomized
        permutation p-value, ties broken by a draw seeded from the data; the level is ``alpha``).
    out_of_spec, within_spec : bool
    verdict : str
        ``"out of spec"``, ``"within spec"`` or ``"not resolved"``.
    alpha, spec : float
    method : str
        ``"wald"`` (:func:`linearity_test`) or ``"repeated-runs"`` (:func:`repeated_runs_test`).
    patterns : int
        Sign patterns of the randomization reference (0 for ``"wald"``).
    axes : tuple of int
        Sensor axes tested (``"repeated-runs"``; 0, 1, 2 for x, y, z).
    axis_runs : tuple of int
        Runs of each axis.
    axis_coefficients, axis_sigma : tuple of tuple of float
        Each axis's relative non-linear coefficients (the mean over its runs of ``(q / |g|, k / g)``)
        and their one-sigma uncertainty from the between-run scatter.
    ties : int
        Patterns whose statistic equals the data's (the data's own included; ``"repeated-runs"``).
    p_value_conservative : float
        The randomization p-value with every tie counted as extreme (``p_value`` breaks the ties at
        random; ``"repeated-runs"``).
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
    method: str = "wald"
    patterns: int = 0
    axes: tuple[int, ...] = ()
    axis_runs: tuple[int, ...] = ()
    axis_coefficients: tuple[tuple[float, ...], ...] = ()
    axis_sigma: tuple[tuple[float, ...], ...] = ()
    ties: int = 0
    p_value_conservative: float = float("nan")

    def to_dict(self) -> dict[str, object]:
        """JSON-ready."""
        out: dict[str, object] = {
            "statistic_F": float(self.statistic), "coefficients": int(self.m), "dof": float(self.dof),
            "p_value": float(self.p_value), "nonlinearity_detected": bool(self.detected),
            "out_of_spec": bool(self.out_of_spec), "within_spec": bool(self.within_spec),
            "verdict": self.verdict, "alpha": self.alpha, "spec": self.spec, "method": self.method}
        if self.method == "repeated-runs":
            out["sign_patterns"] = int(self.patterns)
            out["sign_pattern_ties"] = int(self.ties)
            out["p_value_conservative"] = float(self.p_value_conservative)
            out["axes"] = [{"sensor_axis": "xyz"[a] if 0 <= a < 3 else str(a), "runs": int(n),
                            "coefficients_rel": list(c), "coefficients_sigma_rel": list(sg)}
                           for a, n, c, sg in zip(self.axes, self.axis_runs, self.axis_coefficients,
                                                  self.axis_sigma)]
        return out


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


#: Sign patterns of :func:`repeated_runs_test` enumerated exactly up to this many; beyond, a seeded
#: Monte Carlo of :data:`N_FLIPS` patterns.
MAX_PATTERNS = 4096

#: Random sign patterns of :func:`repeated_runs_test` where there are too many to enumerate
#: (``(N_FLIPS + 1) * 0.05`` is an integer).
N_FLIPS = 1999


def repeated_runs_test(b_runs: list[NDArray[np.float64]], y_runs: list[NDArray[np.float64]], group: list[int],
                       spec: float = 1e-3, alpha: float = 0.05, quantum: float = 0.0, seed: int | None = None,
                       max_patterns: int = MAX_PATTERNS, n_flips: int = N_FLIPS) -> LinearityTest | None:
    """Linearity from repeated runs of each sensor axis: an exact sign-flip test that needs no noise model.

    Each run's level means are fitted by ordinary least squares with ``c + g u + q u² + k u³``
    (``u = b / b_max``; quadratic with fewer than five levels) and give ``ν_r = (q / |g|, k / g)``:
    the sensor axis's relative deviation from a straight line at full applied field, in the axis's
    own sense (the odd term relative to the signed slope, so a run whose coil field enters the axis
    with the opposite sign gives the same ``ν``; the even term relative to ``|g|`` likewise).  A
    non-linearity is a property of the sensor axis, the same in each of its runs (one per setup);
    an ambient disturbance, whatever its correlation in time, drifts differently in every run.  So
    the runs of one axis are repeated measurements of one ``ν``, and their scatter is the error
    estimate: no correlation model, no REML, no bootstrap (issue 24 round 2: from 3-5 residuals per
    run the correlation of the level errors cannot be estimated well enough for a model-based
    reference to hold its level from 1 to 60 s).

    The statistic is Wilks' Λ = det E / det(E + H) of the runs' ``z_r = L_r⁻¹ ν_r`` (``L_r`` the
    Cholesky factor of ``ν_r``'s white-noise covariance with the axis's pooled residual variance,
    at least ``quantum``: only a scale per axis, so the axes weigh alike), ``H = Σ_a n_a z̄_a z̄_aᵀ``
    the axes' means and ``E`` the scatter about them (a singular ``E``, a scatter that vanishes to the
    last digit, counts as the most extreme value and ties with every pattern that keeps it singular).
    Its reference is the randomization distribution over sign flips of whole runs: under "linear",
    each run's level errors are symmetric about zero and independent of the other runs' (a zero-mean disturbance,
    sensor noise, coil level errors), so every flip of the signs of the runs' error vectors is as
    likely as the data, ``E + H`` is the same for all of them and only ``H`` changes.  Λ is invariant
    to a flip of all runs of an axis, so ``Π_a 2^(n_a − 1)`` patterns are distinct: all are
    enumerated when there are at most ``max_patterns``, else ``n_flips`` random ones beside the
    data's own.  The p-value is ``(above + U ties) / N``: the patterns more extreme than the data,
    plus those tied with it (the data's own included) times a uniform ``U`` drawn from a seed that
    is a hash of the inputs.  That is the randomized permutation test, whose level is exactly
    ``alpha`` (not below it by the discreteness of 64 patterns, 3 / 64 = 4.7 %, and far below it
    where quantized readings repeat to the digit and many patterns tie: range-3 of SELENE, where
    counting the ties as extreme detected in 0.5-1.5 % of linear campaigns at 10-60 s), and the same
    data always give the same verdict.  ``p_value_conservative`` counts every tie as extreme.
    "Detected" is ``p ≤ alpha``.

    The axes' coefficients (their runs' mean) carry the between-run scatter as covariance
    (``L_a (E / f) L_aᵀ / n_a``, ``L_a`` the mean factor of the axis's runs, ``f = Σ_a (n_a − 1)``;
    each variance at least that of the readings' rounding alone, ``quantum`` per level mean);
    "out of spec" needs the non-linearity detected and some coefficient's lower bound
    ``|ν_a| − t σ`` above ``spec`` (``t`` Student's for ``f`` degrees of freedom at ``alpha / (2 m)``:
    simultaneous two-sided bounds on the ``m`` coefficients, so that "out of spec" alone has a level
    below ``alpha`` wherever ``|ν| ≤ spec``), "within spec" every upper bound ``|ν_a| + t σ`` below it.

    Parameters
    ----------
    b_runs : list of ndarray, shape (L_r,), nT
        Applied field of each level of each run.
    y_runs : list of ndarray, shape (L_r,), digits
        Level means of the run's loaded sensor axis.
    group : list of int
        The loaded sensor axis of each run (0, 1, 2 for x, y, z).
    spec, alpha : float
    quantum : float
        Floor of the level-mean variance, digits² (``1/12``: rounding of integer readings).
    seed : int, optional
        Seed of the tie-break and of the random patterns (those only beyond ``max_patterns``);
        default a hash of the inputs.
    max_patterns, n_flips : int

    Returns
    -------
    LinearityTest or None
        None where the runs cannot make the test: fewer levels than a polynomial needs, runs of
        different polynomial degrees, an axis whose runs are all flat, a between-run scatter with
        fewer degrees of freedom than coefficients per axis, or fewer than ``1 / alpha`` distinct
        patterns (a test that could never detect at ``alpha``).  The caller then uses the
        model-based test (:func:`correlated_poly_fits`).
    """
    from scipy import stats

    fits: list[tuple[int, int, NDArray[np.float64], NDArray[np.float64], float, int]] = []
    for b, y, k in zip(b_runs, y_runs, group):
        b, y = np.asarray(b, dtype=float), np.asarray(y, dtype=float)
        nlev = np.unique(b).size
        deg = 3 if nlev >= 5 else 2
        if nlev < deg + 2:
            continue
        x = (b / np.max(np.abs(b)))[:, None] ** np.arange(deg + 1)
        coef, *_ = np.linalg.lstsq(x, y, rcond=None)
        resid = y - x @ coef
        g = float(coef[1])
        if not (np.isfinite(g) and g != 0.0):
            return None
        nu = coef[2:] / abs(g)
        nu[1::2] *= np.sign(g)                         # odd powers: relative to the signed slope
        xtx_inv = np.linalg.inv(x.T @ x)
        fits.append((int(k), deg, nu, xtx_inv[2:, 2:] / g ** 2, float(resid @ resid), b.size - deg - 1))
    if not fits or len({f[1] for f in fits}) != 1:
        return None
    p = fits[0][1] - 1
    axes = sorted({f[0] for f in fits})
    by_axis = {a: [f for f in fits if f[0] == a] for a in axes}
    s2 = {}
    for a, runs in by_axis.items():
        rss = sum(f[4] for f in runs)
        dof = sum(f[5] for f in runs)
        s2[a] = max(rss / dof if dof > 0 else 0.0, float(quantum))
        if not s2[a] > 0.0:
            return None
    n_a = {a: len(runs) for a, runs in by_axis.items()}
    f_err = sum(n - 1 for n in n_a.values())
    n_pat = 1
    for n in n_a.values():
        n_pat *= 2 ** (n - 1)
    if f_err < p or n_pat * alpha < 1.0:
        return None
    chol = {a: [np.linalg.cholesky(f[3] * s2[a]) for f in runs] for a, runs in by_axis.items()}
    zs = {a: np.array([np.linalg.solve(c, f[2]) for c, f in zip(chol[a], runs)]) for a, runs in by_axis.items()}
    base = sum(z.T @ z for z in zs.values())                                # E + H: the same for every pattern

    def hyp(signs: dict[int, NDArray[np.float64]]) -> NDArray[np.float64]:
        # H of each sign pattern: signs[a] is (P, n_a)
        h = 0.0
        for a in axes:
            m = signs[a] @ zs[a] / np.sqrt(n_a[a])                           # (P, p): sqrt(n) z̄
            h = h + np.einsum("ki,kj->kij", m, m)
        return np.asarray(h)

    def stat(h: NDArray[np.float64]) -> NDArray[np.float64]:
        sgn, ld = np.linalg.slogdet(base - h)
        return np.where(sgn > 0, -ld, np.inf)

    h_obs = hyp({a: np.ones((1, n_a[a])) for a in axes})[0]              # H of the data's own signs
    obs = float(stat(h_obs[None])[0])
    rng = np.random.default_rng(_seed(list(b_runs), list(y_runs), [np.zeros(1)], list(group)) if seed is None
                                else int(seed))
    u_tie = float(rng.uniform())                      # drawn first: the same tie-break for either reference
    if n_pat <= max_patterns:
        import itertools

        grids = []
        for a in axes:
            pats = np.array([(1.0, *s) for s in itertools.product((1.0, -1.0), repeat=n_a[a] - 1)])
            grids.append(pats)
        idx = np.meshgrid(*[np.arange(g.shape[0]) for g in grids], indexing="ij")
        signs = {a: grids[i][idx[i].ravel()] for i, a in enumerate(axes)}
        st = stat(hyp(signs))                         # the data's own pattern among them
        extra = 0
        used = n_pat
    else:
        signs = {a: rng.choice((-1.0, 1.0), size=(int(n_flips), n_a[a])) for a in axes}
        st = stat(hyp(signs))
        extra = 1                                     # the data's pattern beside the random ones
        used = int(n_flips)
    if np.isfinite(obs):
        tol = 1e-9 * max(1.0, abs(obs))
        above, ties = int(np.sum(st > obs + tol)), int(np.sum(np.abs(st - obs) <= tol)) + extra
    else:
        above, ties = 0, int(np.sum(~np.isfinite(st))) + extra
    total = st.size + extra
    p_conservative = (above + ties) / total
    # ties broken at random (seeded from the data: the same data, the same verdict): the test's level is then
    # alpha exactly, where counting ties as extreme makes it conservative -- by far where quantized readings
    # repeat to the digit and many patterns give the data's own statistic
    p_value = (above + u_tie * ties) / total
    e_obs = base - h_obs
    lam = np.linalg.det(e_obs) / np.linalg.det(base)
    q_h = len(axes)
    if p == 1:
        f_stat = (1.0 - lam) / lam * f_err / q_h if lam > 0 else np.inf
    else:
        rl = np.sqrt(max(lam, 0.0))
        f_stat = (1.0 - rl) / rl * (f_err - 1) / q_h if rl > 0 else np.inf
    sig_z = e_obs / f_err
    m = p * len(axes)
    t = float(stats.t.isf(alpha / (2 * m), f_err))        # two-sided: the bounds are on |ν|
    detected = p_value <= alpha
    nus, sigs = [], []
    for a in axes:
        la = np.mean(np.array(chol[a]), axis=0)
        cov = la @ sig_z @ la.T / n_a[a]
        # never tighter than the rounding of the readings alone allows (a scatter that vanishes to the digit)
        floor = np.mean([np.diag(f[3]) for f in by_axis[a]], axis=0) * float(quantum) / n_a[a]
        nus.append(np.mean([f[2] for f in by_axis[a]], axis=0))
        sigs.append(np.sqrt(np.maximum(np.diag(cov), floor)))
    nu_a, sg_a = np.array(nus), np.array(sigs)
    out = bool(detected and np.any(np.abs(nu_a) - t * sg_a > spec))
    within = bool(np.all(np.abs(nu_a) + t * sg_a < spec))
    verdict = "out of spec" if out else ("within spec" if within else "not resolved")
    return LinearityTest(float(f_stat), m, float(f_err), float(p_value), bool(detected), out, within, verdict,
                         float(alpha), float(spec), "repeated-runs", int(used), tuple(axes),
                         tuple(n_a[a] for a in axes),
                         tuple(tuple(map(float, v)) for v in nu_a), tuple(tuple(map(float, v)) for v in sg_a),
                         int(ties), float(p_conservative))


@dataclass(frozen=True)
class LevelCorrelation:
    """Correlation of the level-mean errors in time, estimated by REML (:func:`correlated_poly_fits`).

    The error of level ``l`` of a run is modelled as ``σ² [(1 − c) δ_lk + c ρ^|n_l − n_k|]`` with
    ``n`` the level's place in the run's acquisition order: a white part (sensor noise, coil level
    error, quantization) and an AR(1) part (the ambient disturbance that outlives a level).

    Attributes
    ----------
    share : float
        ``c`` at which the coefficients are reported: the least favourable member of the REML
        confidence set (0 for white errors).
    rho : float
        ``ρ`` at that point, the correlation of the AR(1) part between consecutive levels.
    loglik_gain : float
        REML log-likelihood of the maximum minus that of white level errors (≥ 0; about
        ``χ²₂ / 2`` for white errors).
    share_reml, rho_reml : float
        The REML estimate of ``(c, ρ)``.
    method : str
        ``"white"``, ``"bootstrap"`` or ``"bound"`` (:func:`correlated_poly_fits`).
    scale : float
        Factor applied to the GLS covariance of the coefficients so that the F reference of
        :func:`linearity_test` has its nominal level ``alpha`` (``"bootstrap"``; 1 otherwise).
    critical : float
        Bootstrap critical value of the joint Wald statistic ``W`` (sum over runs, before the
        scaling; the larger ``1 − alpha`` quantile of the two nulls; NaN unless ``"bootstrap"``).
    n_boot : int
        Bootstrap replicates (0 unless a bootstrap method).
    null_share, null_rho : float
        ``(c, ρ)`` of the (first-level) null whose quantile is the critical value (NaN unless a
        bootstrap method).
    """

    share: float = 0.0
    rho: float = 0.0
    loglik_gain: float = 0.0
    share_reml: float = 0.0
    rho_reml: float = 0.0
    method: str = "white"
    scale: float = 1.0
    critical: float = float("nan")
    n_boot: int = 0
    null_share: float = float("nan")
    null_rho: float = float("nan")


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


#: How :func:`correlated_poly_fits` refers the statistic to its level (see there).
METHODS = ("bootstrap", "bootstrap-estimate", "bound")


#: The REML grid: correlated share and consecutive-level correlation.
_SHARE_GRID = np.linspace(0.0, 1.0, 21)
_RHO_GRID = np.concatenate([np.linspace(0.0, 0.9, 19), [0.925, 0.95, 0.97, 0.98, 0.99]])


#: Bootstrap replicates of the linearity test's reference distribution (:func:`correlated_poly_fits`):
#: ``(N_BOOT + 1) * 0.05`` is an integer, so the Monte Carlo test has its 5 % level.
N_BOOT = 199


@dataclass(frozen=True)
class _Design:
    """What one run's levels and order give at every grid point of ``(c, ρ)``: no data in it."""

    deg: int
    lag: NDArray[np.float64]       # (L, L) distance in acquisition order
    ld: NDArray[np.float64]        # (G,) log det R + log det XᵀR⁻¹X (REML)
    hat: NDArray[np.float64]       # (G, p, L): the GLS estimator (XᵀR⁻¹X)⁻¹ XᵀR⁻¹
    root: NDArray[np.float64]      # (G, L − p, L): rootᵀ root = R⁻¹ − R⁻¹X(XᵀR⁻¹X)⁻¹XᵀR⁻¹, so eᵀR⁻¹e = |root y|²
    ainv: NDArray[np.float64]      # (G, p, p)
    wald: NDArray[np.float64]      # (G, d-1, d-1): inverse of ainv's non-linear block
    white: NDArray[np.float64]     # (G, d-1, L): |white y|² = (hat y)_nlᵀ wald (hat y)_nl, the Wald form times σ²
    pairs: tuple[NDArray[np.int64], NDArray[np.int64]]   # upper triangle (l ≤ k) of an L × L matrix
    root_q: NDArray[np.float64]    # (G, L(L+1)/2): |root y|² = root_q @ (y_l y_k over the pairs), for error draws
    white_q: NDArray[np.float64]   # (G, L(L+1)/2): |white y|² likewise


def _design(b: NDArray[np.float64], order: NDArray[np.float64], shares: NDArray[np.float64],
            rhos: NDArray[np.float64]) -> _Design:
    deg = 3 if np.unique(b).size >= 5 else 2
    x = (b / np.max(np.abs(b)))[:, None] ** np.arange(deg + 1)
    rank = np.argsort(np.argsort(order, kind="stable"), kind="stable").astype(float)
    lag = np.abs(rank[:, None] - rank[None, :])
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = np.where(lag == 0, 1.0, rhos[:, None, None] ** lag)       # 0**0 = 1
    rmat = (1.0 - shares)[:, None, None] * np.eye(b.size) + shares[:, None, None] * corr
    rinv = np.linalg.inv(rmat)                                          # (G, L, L)
    rx = rinv @ x                                                       # (G, L, p)
    ainv = np.linalg.inv(x.T[None] @ rx)                                # (G, p, p)
    hat = ainv @ rx.transpose(0, 2, 1)                                  # (G, p, L)
    resid = rinv - rx @ hat
    ld = np.linalg.slogdet(rmat)[1] - np.linalg.slogdet(ainv)[1]
    val, vec = np.linalg.eigh(resid)                                    # ascending: the p null directions first
    root = (vec[:, :, deg + 1:] * np.sqrt(np.maximum(val[:, None, deg + 1:], 0.0))).transpose(0, 2, 1)
    wald = np.linalg.inv(ainv[:, 2:, 2:])
    white = np.linalg.cholesky(wald).transpose(0, 2, 1) @ hat[:, 2:, :]
    # the two quadratic forms packed on the upper triangle (off-diagonal terms twice): one (G × L(L+1)/2) product
    # per draw instead of squaring a (G (L − p)) × draws intermediate; for zero-mean error draws only (data keep
    # |root y|², which does not cancel for level means of ~1e4 digits)
    iu = np.triu_indices(b.size)
    twice = np.where(iu[0] == iu[1], 1.0, 2.0)
    root_q = np.einsum("gil,gik->glk", root, root)[:, iu[0], iu[1]] * twice
    white_q = np.einsum("gil,gik->glk", white, white)[:, iu[0], iu[1]] * twice
    return _Design(deg, lag, ld, hat, root, ainv, wald, white, (iu[0], iu[1]), root_q, white_q)


def _seed(b_runs: list[NDArray[np.float64]], y_runs: list[NDArray[np.float64]],
          order_runs: list[NDArray[np.float64]], group: list[int]) -> int:
    """A seed from the inputs themselves: the same data give the same bootstrap, bit for bit."""
    h = hashlib.sha256()
    for arrs in (b_runs, y_runs, order_runs):
        for a in arrs:
            h.update(np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes())
            h.update(b"|")
    h.update(np.asarray(group, dtype=np.int64).tobytes())
    return int.from_bytes(h.digest()[:8], "little")


def correlated_poly_fits(b_runs: list[NDArray[np.float64]], y_runs: list[NDArray[np.float64]],
                         order_runs: list[NDArray[np.float64]], group: list[int], correlated: bool = True,
                         quantum: float = 0.0, confidence: float = 0.95, method: str = "bootstrap",
                         alpha: float = 0.05, n_boot: int = N_BOOT, seed: int | None = None,
                         null_confidence: float = 0.25,
                         ) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]], NDArray[np.float64],
                                    LevelCorrelation]:
    """Relative non-linear coefficients of many runs with level errors correlated in time (GLS, REML).

    Each run's level means are fitted with ``c + g u + q u² + k u³`` (``u = b / b_max``; quadratic
    with fewer than five levels) by generalized least squares under the error model of
    :class:`LevelCorrelation`, whose ``(c, ρ)`` are shared by all runs and estimated by restricted
    maximum likelihood on a grid; ``σ²`` is pooled per ``group`` (the loaded sensor axis).  With
    ``correlated=False`` this is ordinary least squares with the pooled white noise, i.e.
    :func:`poly_coefficients` with the residual scatter about the polynomials.

    Why: a disturbance correlated over several levels drifts along the run, and the level
    sequence 0, +b1, −b1, +b2, ... puts ``|b|`` in time order, so a drift looks like a quadratic
    term and the white scatter about the polynomial understates its uncertainty.  With ``(c, ρ)``
    estimated from a few residuals per run, the joint Wald statistic ``W`` of the range is no longer
    ``m F(m, dof)``; how it is referred to its level is ``method``:

    * ``"bootstrap"`` (default): the statistic of ``"bound"`` (``W`` at the least favourable member of
      the confidence set), referred to a parametric bootstrap under the fitted null instead of the
      F distribution, for which it is conservative.  ``n_boot`` sets of level errors are drawn
      from the AR(1)-plus-white model (``σ²`` of each group at its REML value there, at least
      ``quantum``), with the range's own levels, acquisition order and groups; each is refitted
      exactly as the data (REML on the grid, its confidence set, the smallest ``W`` in it, the
      ``quantum`` floor).  ``W`` depends on the level errors only (the GLS fit is equivariant in
      ``c + g u`` and ``g`` cancels from ``νᵀ Cov(ν)⁻¹ ν``), so the null needs no other
      parameter.  It is drawn at two points, the REML estimate and the most correlated point
      (largest mean correlation between a run's levels) of the smaller confidence set of level
      ``null_confidence``, and the larger of their ``1 − alpha`` quantiles is the critical value:
      from a few residuals per run REML underestimates a strong correlation, and the statistic's
      quantile grows with it (at the REML estimate alone the false-alarm rate was 9.5 % for
      ``c = 0.95, ρ = 0.9``; with both, 3.5-5.5 % from white to that, 200 seeded ranges each).
      Where the likelihood cannot tell the correlation at all (one residual per run and one
      design, or runs whose residuals are exactly zero: integer level means of a
      quantization-limited range, whose ``log 0`` would make it rounding noise) the estimate is
      white errors, every correlation is in the set and the second null is the strongest
      correlation of the grid.  The covariance returned is the GLS covariance at the least
      favourable point times ``scale = W_crit / (m F⁻¹_{1−alpha}(m, dof))``:
      :func:`linearity_test` on it detects exactly when ``W`` exceeds the critical value (its
      p-value is exact at ``alpha``, an approximation elsewhere), and its coefficient bounds carry
      the same scale (usually below 1: the bound's covariance is pessimistic).  The draws are
      seeded from a hash of the inputs (``seed`` overrides), so a fit is reproducible bit for bit;
      the two nulls use the same draws.  Why not other references (issue 24 round 2, 200 seeded
      simulated campaigns per case): from 3-5 residuals per run the REML estimate of ``ρ`` hardly
      follows the truth (ranges 0-2: mean 0.33-0.39 / 0.66-0.69 / 0.80-0.85 where the level
      errors have ``ρ`` ≈ 0 / 0.58 / 0.91), so a null at or near the estimate is liberal at strong
      correlation and a guard for that is conservative elsewhere: the bias-corrected estimate
      ``2 θ̂ − mean(θ*)`` as second null (the replicates at ``θ̂`` show almost no bias where the
      bias at the truth is −0.1) and a fast double bootstrap both left 9-15 % at 60 s; the
      statistic at the estimate (``"bootstrap-estimate"``) moves the conservative cells from a
      10 s to a 1 s disturbance.
    * ``"bootstrap-estimate"`` (kept for comparison): ``W`` at the REML estimate (the GLS fit
      there, the pooled REML ``σ²`` at least ``quantum``), each replicate refitted the same way
      (``W`` at its own estimate), the same two nulls; where the likelihood is flat, as
      ``"bootstrap"``.
    * ``"bound"``: the least favourable member of the REML likelihood-ratio confidence set of level
      ``confidence`` (the smallest ``W``; Berger & Boos 1994): valid for any ``(c, ρ)`` in the set,
      but conservative with the F reference (the method before the bootstrap, kept for comparison).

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
        Estimate ``(c, ρ)`` (True) or assume white level errors (False; ``method`` is then unused).
    quantum : float
        Floor of the level-mean variance, digits² (``1/12`` for integer readings: the rounding
        error of a level whose samples the noise hardly dithers).  Such errors are discrete, not
        Gaussian, and with one residual degree of freedom per run (five levels) the pooled
        estimate falls too often far below the true variance; the floor stops that (it only acts
        where the estimate is below one rounding variance).
    confidence : float
        Level of the REML confidence set of ``(c, ρ)`` over which the least favourable point is taken.
    method : {"bootstrap", "bootstrap-estimate", "bound"}
    alpha : float
        Level of the test the bootstrap calibrates (use the same in :func:`linearity_test`).
    n_boot : int
        Bootstrap replicates (≥ 19; with ``(n_boot + 1) alpha`` an integer a Monte Carlo test has its
        level for any ``n_boot``: more cost time and buy little power).
    seed : int, optional
        Seed of the bootstrap; default a hash of ``b_runs``, ``y_runs``, ``order_runs`` and ``group``.
    null_confidence : float
        Level of the confidence set whose most correlated point is the bootstrap's second null.

    Returns
    -------
    nu : list of ndarray, shape (d − 1,)
        ``(q, k) / |g|`` per run (``(q,) / |g|`` for a quadratic; empty for a run with fewer than
        ``d + 2`` levels).
    cov : list of ndarray, shape (d − 1, d − 1)
        Their covariance (times :attr:`LevelCorrelation.scale`).
    dof : ndarray, shape (R,)
        Degrees of freedom of each run's pooled noise (its group's levels minus coefficients).
    corr : LevelCorrelation

    Raises
    ------
    ValueError
        ``method`` not one of :data:`METHODS`, ``n_boot`` below 19 or ``alpha`` outside (0, 1).

    Notes
    -----
    Cost: the grid's matrices depend on the design only and are computed once per distinct run
    design; a bootstrap round is one ``G × L(L+1)/2`` by ``L(L+1)/2 × (R B)`` product per distinct
    design (``G`` = 504 grid points, ``R`` runs, ``B`` replicates, all at once; ``"bootstrap"``
    needs the Wald rows on the whole grid for its minimum, ``"bootstrap-estimate"`` gathers each
    replicate's at its own estimate only): with the default 199 replicates and two nulls about
    0.14 s of CPU for a range of 9 runs (0.22-0.35 s before; 0.10-0.12 s for ``"bootstrap-estimate"``).
    """
    from scipy import stats

    if method not in METHODS:
        raise ValueError(f"The 'method' parameter of correlated_poly_fits must be one of {METHODS}. "
                         f"Got {method!r} instead.")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"The 'alpha' parameter of correlated_poly_fits must be in (0, 1). Got {alpha!r} instead.")
    if int(n_boot) < 19:
        raise ValueError(f"The 'n_boot' parameter of correlated_poly_fits must be at least 19 (for a 5 % test). "
                         f"Got {n_boot!r} instead.")
    shares, rhos = (np.meshgrid(_SHARE_GRID, _RHO_GRID, indexing="ij") if correlated
                    else (np.zeros((1, 1)), np.zeros((1, 1))))
    shares, rhos = shares.ravel(), rhos.ravel()
    ng = shares.size
    cache: dict[bytes, _Design] = {}
    keep: list[int] = []
    parts: list[tuple[int, int, NDArray[np.float64], _Design, NDArray[np.float64]]] = []
    for r, (b, y, o) in enumerate(zip(b_runs, y_runs, order_runs)):
        b, y, o = np.asarray(b, float), np.asarray(y, float), np.asarray(o, float)
        nlev = np.unique(b).size
        deg = 3 if nlev >= 5 else 2
        if nlev < deg + 2:
            continue
        rank = np.argsort(np.argsort(o, kind="stable"), kind="stable")
        key = b.tobytes() + rank.astype(np.int64).tobytes()
        if key not in cache:
            cache[key] = _design(b, o, shares, rhos)
        d = cache[key]
        q = np.sum((d.root @ y) ** 2, axis=-1)        # eᵀR⁻¹e without the cancellation of yᵀ M y (y ~ 1e4 digits)
        keep.append(r)
        parts.append((group[r], b.size - deg - 1, q, d, y))
    nrun = len(b_runs)
    nu_out = [np.empty(0) for _ in range(nrun)]
    cov_out = [np.empty((0, 0)) for _ in range(nrun)]
    dof_out = np.zeros(nrun)
    if not parts:
        return nu_out, cov_out, dof_out, LevelCorrelation(method=method if correlated else "white")
    groups = sorted({p[0] for p in parts})
    qg = {k: np.zeros(ng) for k in groups}
    dg = dict.fromkeys(groups, 0)
    ld_sum = np.zeros(ng)
    for k, dd, q, d, _y in parts:
        qg[k] += q
        dg[k] += dd
        ld_sum += d.ld
    ll = -0.5 * ld_sum
    for k in groups:
        ll -= 0.5 * dg[k] * np.log(np.maximum(qg[k] / max(dg[k], 1), 1e-300))
    top = int(_reml_top(ll[:, None])[0])
    white = int(np.flatnonzero(shares == 0.0)[0])
    # one residual per run and one design for all runs: the likelihood does not depend on (c, ρ) at all (up to
    # rounding, which exactly integer level means of a quantization-limited range turn into noise): white errors
    flat = correlated and ((len({id(p[3]) for p in parts}) == 1 and parts[0][1] == 1)
                           or bool(np.ptp(ll) <= 1e-9 * max(1.0, abs(float(ll[top])))))
    if flat and method != "bound":
        top = white
        ll = np.full(ng, ll[white])
    wald = np.zeros(ng)
    per_run = []
    for k, _dd, _q, d, y in parts:
        s2 = np.maximum(qg[k] / max(dg[k], 1), quantum)                     # (G,)
        beta = d.hat @ y                                                    # (G, p)
        g = np.abs(beta[:, 1])
        g = np.where(g > 0, g, np.inf)
        nu = beta[:, 2:] / g[:, None]
        cov = d.ainv[:, 2:, 2:] * (s2 / g ** 2)[:, None, None]
        wald += np.einsum("gi,gi->g", nu, np.linalg.solve(cov, nu[..., None])[..., 0])
        per_run.append((nu, cov, dg[k]))
    scale, critical, used, nb, best = 1.0, float("nan"), "white", 0, top
    null_c, null_r = float("nan"), float("nan")
    drop = 0.5 * _chi2_2(confidence)
    bound_stat = False
    if correlated:
        used = method
        if bound_stat := method != "bootstrap-estimate" or flat:
            # every grid point the data do not reject (REML likelihood ratio, 2 parameters), then the one that
            # makes the joint Wald statistic smallest: the test holds for any correlation in the confidence set
            # (where the likelihood is flat, every correlation: a statistic that depends on none)
            plaus = ll >= ll[top] - drop
            best = int(np.flatnonzero(plaus)[np.argmin(wald[plaus])])
    if correlated and method != "bound":
        nb = int(n_boot)
        sd = _seed(b_runs, y_runs, order_runs, group) if seed is None else int(seed)
        kq = min(int(np.ceil((nb + 1) * (1.0 - alpha))) - 1, nb - 1)
        inner = np.flatnonzero(ll >= ll[top] - 0.5 * _chi2_2(null_confidence))
        lag0 = parts[0][3].lag
        off = lag0[lag0 > 0]
        strength = shares * np.mean(rhos[:, None] ** off[None, :], axis=1)

        def quantile(pt: int) -> float:
            # the 1 − alpha quantile of the replicates at grid point `pt`, each group's level variance its REML value
            s2n = {k: max(float(qg[k][pt]) / max(dg[k], 1), quantum) for k in groups}
            w_b, _t, _s = _bootstrap_wald(parts, dg, ld_sum, float(shares[pt]), float(rhos[pt]), s2n, quantum, nb,
                                          np.random.default_rng(sd), drop=drop if bound_stat else None)
            return float(np.sort(w_b)[kq])

        # two nulls, the larger quantile: the REML estimate, and the most correlated point of the smaller
        # confidence set `null_confidence` (the strongest correlation of the grid where the likelihood is flat)
        critical = quantile(top)
        null_c, null_r = float(shares[top]), float(rhos[top])
        second = int(inner[np.argmax(strength[inner])])
        if second != top:
            crit2 = quantile(second)
            if crit2 > critical:
                critical, null_c, null_r = crit2, float(shares[second]), float(rhos[second])
        m = sum(d.deg - 1 for _k, _dd, _q, d, _y in parts)
        dof_test = max(float(min(dg[k] for k in groups)), 1.0)
        scale = critical / (m * float(stats.f.isf(alpha, m, dof_test)))
    for r, (nu, cov, dd) in zip(keep, per_run):
        nu_out[r] = nu[best]
        cov_out[r] = cov[best] * scale
        dof_out[r] = dd
    return nu_out, cov_out, dof_out, LevelCorrelation(float(shares[best]), float(rhos[best]),
                                                      float(ll[top] - ll[white]), float(shares[top]),
                                                      float(rhos[top]), used, float(scale), critical, nb,
                                                      null_c, null_r)


def _reml_top(ll: NDArray[np.float64]) -> NDArray[np.int64]:
    """The REML maximum over the grid (axis 0) of each column, the first grid point among ties.

    Ties are not rare: with one residual per run (five levels, a cubic) and one design for all runs
    the REML likelihood does not depend on ``(c, ρ)`` at all, and the maximum of a flat function
    would be decided by rounding.  The grid runs from white errors (``c = 0``) up, so a flat or
    nearly flat likelihood (within 1e-9 of its maximum) picks the simplest model.
    """
    top = np.max(ll, axis=0)
    return np.argmax(ll >= top - 1e-9 * np.maximum(1.0, np.abs(top)), axis=0)


def _bootstrap_wald(parts: list[tuple[int, int, NDArray[np.float64], _Design, NDArray[np.float64]]],
                    dg: dict[int, int], ld_sum: NDArray[np.float64], share: float | NDArray[np.float64],
                    rho: float | NDArray[np.float64], s2_null: dict[int, float] | dict[int, NDArray[np.float64]],
                    quantum: float, n_boot: int, rng: np.random.Generator, drop: float | None = None,
                    chunk: int = 128) -> tuple[NDArray[np.float64], NDArray[np.int64], dict[int, NDArray[np.float64]]]:
    """Joint Wald statistics of null ranges drawn at ``(c, ρ, σ²)`` and refitted by REML, all replicates at once.

    Parameters
    ----------
    share, rho : float or ndarray, shape (n_boot,)
        The null's correlated share and consecutive-level correlation (one for all replicates, or one each).
    s2_null : dict of int to float or ndarray, shape (n_boot,)
        Level-mean variance of each noise group, digits².
    n_boot : int
        Replicates.
    drop : float, optional
        None: ``W`` at each replicate's REML maximum (the ``"bootstrap"`` statistic); a number: the
        smallest ``W`` over the grid points whose REML log-likelihood is within ``drop`` of the maximum
        (the ``"bound"`` statistic).

    Returns
    -------
    w : ndarray, shape (n_boot,)
    top : ndarray of int, shape (n_boot,)
        Each replicate's REML maximum on the grid.
    s2_top : dict of int to ndarray, shape (n_boot,)
        Each replicate's REML level variance per group there (not floored).

    Notes
    -----
    Vectorised over the replicates: per distinct run design one ``G × L(L+1)/2`` by ``L(L+1)/2 × (R B)``
    product (the quadratic form packed on its upper triangle) gives every replicate's REML quadratic
    forms on the whole grid for all ``R`` runs of the design (the Wald forms of ``"bootstrap"`` the
    same way); the Wald form at the estimate needs only each replicate's own maximum (a gather of
    ``(d − 1) × L`` rows), not the grid.
    """
    shr = np.broadcast_to(np.asarray(share, dtype=float), (n_boot,))
    rh = np.broadcast_to(np.asarray(rho, dtype=float), (n_boot,))
    s2b = {k: np.broadcast_to(np.asarray(v, dtype=float), (n_boot,)) for k, v in s2_null.items()}
    pairs, inv = np.unique(np.stack([shr, rh]), axis=1, return_inverse=True)
    inv = np.ravel(inv)
    out = np.empty(n_boot)
    tops = np.empty(n_boot, dtype=np.int64)
    s2_tops = {k: np.empty(n_boot) for k in dg}
    ng = ld_sum.size
    designs: dict[int, tuple[_Design, NDArray[np.floating], list[int]]] = {}     # the runs of each distinct design
    for r, (_k, _dd, _q, d, _y) in enumerate(parts):
        if id(d) not in designs:
            lsz = d.lag.shape[0]
            with np.errstate(divide="ignore", invalid="ignore"):
                corr = np.where(d.lag == 0, 1.0, pairs[1][:, None, None] ** d.lag)
            designs[id(d)] = (d, np.linalg.cholesky((1.0 - pairs[0])[:, None, None] * np.eye(lsz)
                                                    + pairs[0][:, None, None] * corr), [])    # (P, L, L)
            designs[id(d)][2].append(r)
        else:
            designs[id(d)][2].append(r)
    for start in range(0, n_boot, chunk):
        sl = slice(start, min(start + chunk, n_boot))
        nb = sl.stop - sl.start
        cols = np.arange(nb)
        z = [rng.standard_normal((nb, d.lag.shape[0])) for _k, _dd, _q, d, _y in parts]    # run by run, as drawn
        qtot = {k: np.zeros((ng, nb)) for k in dg}
        draws = []
        for d, chol, runs in designs.values():
            # every run of the design in one product: (G (L − p)) × L by L × (R B)
            lsz = d.lag.shape[0]
            c_b = chol[inv[sl]]                                                                # (B, L, L)
            yb = np.concatenate([np.einsum("bij,bj->ib", c_b, z[r]) * np.sqrt(s2b[parts[r][0]][sl]) for r in runs],
                                axis=1)                                                        # (L, R B)
            q = (d.root_q @ (yb[d.pairs[0]] * yb[d.pairs[1]])).reshape(ng, len(runs), nb)
            for i, r in enumerate(runs):
                qtot[parts[r][0]] += q[:, i]
            draws.append((d, runs, yb.reshape(lsz, len(runs), nb)))
        ll = -0.5 * ld_sum[:, None]
        for k in dg:
            ll = ll - 0.5 * dg[k] * np.log(np.maximum(qtot[k] / max(dg[k], 1), 1e-300))
        top = _reml_top(ll)                                                 # (B,)
        tops[sl] = top
        for k in dg:
            s2_tops[k][sl] = qtot[k][top, cols] / max(dg[k], 1)
        if drop is None:
            w = np.zeros(nb)
            for d, runs, yr in draws:
                wr = np.sum(np.einsum("bml,lrb->rbm", d.white[top], yr) ** 2, axis=2)        # (R, B)
                for i, r in enumerate(runs):
                    w += wr[i] / np.maximum(s2_tops[parts[r][0]][sl], quantum)
        else:
            wg = np.zeros((ng, nb))
            for d, runs, yr in draws:
                yf = yr.reshape(yr.shape[0], -1)
                wk = (d.white_q @ (yf[d.pairs[0]] * yf[d.pairs[1]])).reshape(ng, len(runs), nb)
                for i, r in enumerate(runs):
                    wg += wk[:, i] / np.maximum(qtot[parts[r][0]] / max(dg[parts[r][0]], 1), quantum)
            w = np.min(np.where(ll >= np.max(ll, axis=0) - drop, wg, np.inf), axis=0)
        out[sl] = w
    return out, tops, s2_tops


def _chi2_2(confidence: float) -> float:
    """Quantile of chi-square with 2 degrees of freedom (closed form)."""
    return float(-2.0 * np.log1p(-confidence))
