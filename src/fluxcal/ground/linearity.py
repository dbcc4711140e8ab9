"""Linearity of reading against applied field: a calibrated test and a significant "out of spec".

For each run (setup, coil axis) the level means of the loaded sensor axis are fitted with
``y = c + g u + q u² + k u³`` (``u = b / b_max``; quadratic only with fewer than five levels).  The
relative non-linear coefficients ``ν = (q, k) / |g|`` are the deviations from a straight line at
full applied field, relative to the reading there (Table 1 asks for less than 1e-3), with
covariance ``σ² [(XᵀX)⁻¹]_{νν} / g²`` (``σ`` the level-mean noise of the axis, ``dof`` its degrees
of freedom).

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

__all__ = ["LinearityTest", "linearity_test", "poly_coefficients"]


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
