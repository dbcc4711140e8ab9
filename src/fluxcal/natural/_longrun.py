"""Covariance of a least-squares estimate when the residuals are correlated in time.

For a (linearised) least-squares fit with design ``A`` (N, k) and residuals ``e`` (N,), the
estimate's error is ``δθ = (AᵀA)⁻¹ Σ_t g_t`` with the scores ``g_t = A_t e_t``; its covariance is
the sandwich ``(AᵀA)⁻¹ S (AᵀA)⁻¹`` with ``S = Cov(Σ_t g_t)``, the *long-run* covariance of the
scores.  Three estimates of ``S``, chosen by the autocorrelation of the residuals
(:func:`long_run_covariance` with ``method="auto"``):

``white``
    ``σ² AᵀA`` — when a Ljung–Box test over the first lags finds no autocorrelation (1 % level).
``hac-ar1``
    The sandwich with the residuals' own AR(1) autocovariance ``σ² ρ^|lag|`` (``ρ`` their lag-1
    autocorrelation, ``σ²`` their variance), ``S = σ² Σ_t Σ_s a_t a_sᵀ ρ^|t−s|``, computed exactly for
    the time-varying design by a forward and a backward exponential filter, and scaled by
    ``n_eff / (n_eff − k)`` with ``n_eff = N (1 − ρ)/(1 + ρ)`` (the residuals lack the ``k`` fitted
    directions).  Chosen for autocorrelated residuals unless the long-memory check below fires.
    (Prewhitened Newey–West, ``method="newey-west"``, is kept on request only: on the rotating-field
    simulator its ±1σ coverage was 62 % at ρ = 0.9, because the design's own sample-to-sample
    variation breaks the prewhitening.)
``newey-west``
    Newey–West (Bartlett kernel) with AR(1) prewhitening of each score column (Andrews & Monahan
    1992, diagonal form), the Andrews (1991) AR(1) plug-in bandwidth from the whitened columns, the
    Bartlett sum computed as overlapping window sums, recoloured by ``1/((1 − ρ_j)(1 − ρ_k))``.
``batch-spread``
    For residuals with long memory (observatory data: the mean of ``|B| − F`` over a block wanders
    by about the same amount whatever the block length).  The data are cut into ``K = 16``
    consecutive batches; the spread of the batch score sums, not divided down by the number of
    batches, ``S = K² Cov(G_b)``, i.e. the uncertainty of the whole is that of one batch (Hurst
    exponent 1, the conservative limit).  Chosen when the batch sums scatter significantly more
    than the ``hac-ar1`` estimate predicts (variance ratio above ``max(2, 1 + 4 sd)``, sd the
    ratio's sampling spread ``sqrt(2 / ((K − 1) k))``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = ["METHODS", "LongRun", "long_run_covariance"]

#: Names accepted by :func:`long_run_covariance` (``auto`` chooses among the other three).
METHODS = ("auto", "white", "hac-ar1", "newey-west", "batch-spread")
#: Number of consecutive batches of the long-memory check and of ``batch-spread``.
N_BATCHES = 16


@dataclass(frozen=True)
class LongRun:
    """A long-run score covariance and how it was obtained.

    Attributes
    ----------
    s : ndarray, shape (k, k)
        ``Cov(Σ_t g_t)`` in the units of ``A e`` squared.
    method : str
        ``white``, ``hac-ar1``, ``newey-west`` or ``batch-spread``.
    detail : str
        One sentence: the method and its settings.
    rho1 : float
        Lag-1 autocorrelation of the residuals.
    ljung_box_p : float
        p-value of the Ljung–Box test of the residuals (first ``min(20, N/5)`` lags).
    bandwidth : int
        Newey–West bandwidth (0 when not computed).
    variance_ratio : float
        Batch-sum scatter over the ``hac-ar1`` prediction (NaN when not computed).
    """

    s: np.ndarray
    method: str
    detail: str
    rho1: float
    ljung_box_p: float
    bandwidth: int
    variance_ratio: float


def _acf(e: np.ndarray, lags: int) -> np.ndarray:
    x = e - e.mean()
    d = float(x @ x)
    if d <= 0:
        return np.zeros(lags)
    return np.array([float(x[:-k] @ x[k:]) / d for k in range(1, lags + 1)])


def _bartlett(u: np.ndarray, lag: int) -> np.ndarray:
    """``Σ_{|l|≤L} (1 − |l|/(L+1)) Σ_t u_t u_{t+l}ᵀ`` scaled to the covariance of ``Σ u`` (window sums)."""
    n = u.shape[0]
    lag = int(min(max(lag, 0), n - 1))
    c = np.vstack([np.zeros((1, u.shape[1])), np.cumsum(u, axis=0)])
    w = c[lag + 1:] - c[:-lag - 1]
    return (w.T @ w) / (lag + 1) * n / (n - lag)


def long_run_covariance(a: np.ndarray, e: np.ndarray, method: str = "auto", dof: int | None = None) -> LongRun:
    """Long-run covariance ``S = Cov(Σ_t A_t e_t)`` of least-squares scores.

    Parameters
    ----------
    a : ndarray, shape (N, k)
        Design (Jacobian) rows in time order.
    e : ndarray, shape (N,)
        Residuals in time order.
    method : {"auto", "white", "hac-ar1", "newey-west", "batch-spread"}
    dof : int, optional
        Residual degrees of freedom of the white estimate (default ``N − k``).

    Returns
    -------
    LongRun
    """
    a = np.asarray(a, dtype=float)
    e = np.asarray(e, dtype=float)
    n, k = a.shape
    dof = max(int(dof if dof is not None else n - k), 1)
    s_white = float(e @ e) / dof * (a.T @ a)
    nlag = int(max(1, min(20, n // 5)))
    acf = _acf(e, nlag)
    rho1 = float(acf[0])
    q = n * (n + 2) * float(np.sum(acf ** 2 / (n - np.arange(1, nlag + 1))))
    p_lb = float(stats.chi2.sf(q, nlag))
    if method == "white" or (method == "auto" and p_lb > 0.01) or n < 32:
        return LongRun(s_white, "white", f"white residuals: sigma^2 (J^T J), Ljung-Box p = {p_lb:.2g} over "
                       f"{nlag} lags", rho1, p_lb, 0, float("nan"))
    g = a * e[:, None]
    if method == "newey-west":
        s_nw, lag, nw_detail = _newey_west(g, rho1)
        return LongRun(s_nw, "newey-west", nw_detail, rho1, p_lb, lag, float("nan"))
    s_ar, ar_detail = _ar1_sandwich(a, e, rho1)
    if method == "hac-ar1" or (method == "auto" and n < 10 * N_BATCHES):
        return LongRun(s_ar, "hac-ar1", ar_detail, rho1, p_lb, 0, float("nan"))
    gb = np.array([blk.sum(axis=0) for blk in np.array_split(g, N_BATCHES)])
    cb = gb.T @ gb / (N_BATCHES - 1)
    try:
        ratio = float(np.trace(np.linalg.solve(s_ar / N_BATCHES, cb)) / k)
    except np.linalg.LinAlgError:  # pragma: no cover - s_ar is positive definite for a full-rank design
        ratio = float("inf")
    threshold = max(2.0, 1.0 + 4.0 * np.sqrt(2.0 / ((N_BATCHES - 1) * k)))
    if method == "auto" and not ratio > threshold:
        return LongRun(s_ar, "hac-ar1", ar_detail + f"; batch-sum variance ratio {ratio:.2f}", rho1, p_lb, 0, ratio)
    s_bs = N_BATCHES ** 2 * cb
    return LongRun(s_bs, "batch-spread",
                   f"long-memory residuals (batch sums scatter {ratio:.1f} x the AR(1) prediction): the "
                   f"uncertainty of one of {N_BATCHES} consecutive batches, not averaged down", rho1, p_lb, 0, ratio)


def _ar1_sandwich(a: np.ndarray, e: np.ndarray, rho1: float) -> tuple[np.ndarray, str]:
    """``S = Σ_t Σ_s a_t a_sᵀ σ² ρ^|t−s|``: the exact score covariance for AR(1) residuals.

    ``Σ_s ρ^|t−s| a_s`` is a forward plus a backward exponential filter of the design (O(N k)).
    (An AR(1)-plus-white model, ``ρ = γ(2)/γ(1)``, was tried: no better in the end-to-end Monte
    Carlo, and it made more real-data blocks look short-memory.)
    """
    from scipy.signal import lfilter

    rho = float(np.clip(rho1, -0.995, 0.9995))
    var = float(np.mean((e - e.mean()) ** 2))
    fwd = lfilter([1.0], [1.0, -rho], a, axis=0)
    bwd = lfilter([1.0], [1.0, -rho], a[::-1], axis=0)[::-1]
    h = fwd + bwd - a
    # residuals underestimate the errors by the k fitted directions out of n_eff independent ones
    n, k = a.shape
    n_eff = n * (1 - abs(rho)) / (1 + abs(rho))
    s = var * (a.T @ h) * max(n_eff / max(n_eff - k, 1.0), 1.0)
    s = 0.5 * (s + s.T)
    return s, (f"HAC sandwich with the residuals' AR(1) autocovariance sigma^2 rho^|lag| (rho = {rho:.4f}, "
               f"from the data; {n_eff:.0f} effectively independent samples), exact for the time-varying design")


def _newey_west(g: np.ndarray, rho1: float) -> tuple[np.ndarray, int, str]:
    """Prewhitened Newey–West estimate of ``Cov(Σ g)`` (see the module docstring)."""
    n = g.shape[0]
    # AR(1) prewhitening of each score column (Andrews & Monahan 1992, diagonal form); recolouring is
    # exact: Σ u_k = (1 − ρ_k) Σ g_k up to one end term
    g0, g1 = g[:-1], g[1:]
    rho_k = np.clip(np.sum(g1 * g0, axis=0) / np.maximum(np.sum(g0 * g0, axis=0), 1e-300), -0.97, 0.999)
    u = g1 - rho_k * g0
    # Andrews (1991) AR(1) plug-in bandwidth of the Bartlett kernel, from the whitened columns
    u0, u1 = u[:-1], u[1:]
    ru = np.clip(np.sum(u1 * u0, axis=0) / np.maximum(np.sum(u0 * u0, axis=0), 1e-300), -0.97, 0.97)
    s2 = np.mean((u1 - ru * u0) ** 2, axis=0)
    num = np.sum(4 * ru ** 2 * s2 ** 2 / ((1 - ru) ** 6 * (1 + ru) ** 2))
    den = np.sum(s2 ** 2 / (1 - ru) ** 4)
    alpha = float(num / den) if den > 0 else 0.0
    lag = int(min(max(np.ceil(1.1447 * (alpha * n) ** (1 / 3)), 1), max(n // 4, 1)))
    d = 1.0 / (1.0 - rho_k)
    s_nw = _bartlett(u, lag) * d[:, None] * d[None, :]
    rho = float(np.median(rho_k))
    nw_detail = (f"Newey-West (Bartlett kernel, Andrews bandwidth {lag} samples) on AR(1)-prewhitened scores "
                 f"(median score rho {rho:.3f}); lag-1 residual autocorrelation {rho1:.3f}")
    return s_nw, lag, nw_detail
