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
    the time-varying design by a forward and a backward exponential filter (:func:`ar1_gram`), and scaled by
    ``N / (N − tr(H Σ)/σ²)`` (``H`` the hat matrix, ``Σ`` the model's residual covariance: the
    residuals lack the fitted part; ≈ ``n_eff / (n_eff − k)`` with ``n_eff = N (1 − ρ)/(1 + ρ)`` for a
    slowly varying design).  With ``loadings`` (scalar calibration: the vector noise reaches
    ``|B| − F`` through the calibrated field direction, which turns between samples) the residual
    is modelled as projected vector noise plus scalar noise, both AR(1) with one ``ρ``; the share of
    each and ``ρ`` come from the residual's autocorrelation against the loadings' own
    (:func:`_vector_share`).  Chosen for autocorrelated residuals unless the long-memory check below fires.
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

__all__ = ["METHODS", "LongRun", "ar1_gram", "long_run_covariance"]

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
    vector_share : tuple of float or None
        ``(φ, ρ)`` of :func:`_vector_share` when the ``hac-ar1`` sandwich was computed with loadings
        (also for ``batch-spread``, which compares against it), else None.
    """

    s: np.ndarray
    method: str
    detail: str
    rho1: float
    ljung_box_p: float
    bandwidth: int
    variance_ratio: float
    vector_share: tuple[float, float] | None = None


def _acf(e: np.ndarray, lags: int) -> np.ndarray:
    x = e - e.mean()
    d = float(x @ x)
    if d <= 0:
        return np.zeros(lags)
    # elementwise products, not BLAS dots: threaded BLAS on a 1-D product of N ~ 1e5 costs more than it gains
    return np.array([float(np.sum(x[:-k] * x[k:])) / d for k in range(1, lags + 1)])


def ar1_gram(x: np.ndarray, rho: float) -> np.ndarray:
    """``Σ_t Σ_s ρ^|t−s| x_t x_sᵀ`` (shape (k, k)) for ``x`` (N, k) in time order, ``|ρ| < 1``.

    With ``F`` the causal AR(1) filter ``(F x)_t = Σ_{s≤t} ρ^(t−s) x_s`` it is ``M + Mᵀ − xᵀx`` with
    ``M = xᵀ F x`` (the anti-causal half is the transpose of the causal one).  ``F x`` by doubling: after
    the step with lag ``L`` (``c = ρ^L``: ``y_t += c y_(t−L)``) ``y_t`` holds the terms ``s > t − 2L``;
    it stops when the rest is below ``1e-17`` of ``max|x|`` (``|ρ|^L ≤ 1e-17 (1 − |ρ|)``) or covers the
    record: at most ``log₂ N`` elementwise passes, no import of :mod:`scipy.signal` (seconds).
    """
    x = np.asarray(x, dtype=float)
    y = x.copy()
    n = y.shape[0]
    tail = 1e-17 * max(1.0 - abs(float(rho)), 1e-300)
    lag, c = 1, float(rho)
    while lag < n and abs(c) > tail:
        y[lag:] += c * y[:-lag]
        lag, c = 2 * lag, c * c
    m = x.T @ y
    return m + m.T - x.T @ x


def _bartlett(u: np.ndarray, lag: int) -> np.ndarray:
    """``Σ_{|l|≤L} (1 − |l|/(L+1)) Σ_t u_t u_{t+l}ᵀ`` scaled to the covariance of ``Σ u`` (window sums)."""
    n = u.shape[0]
    lag = int(min(max(lag, 0), n - 1))
    c = np.vstack([np.zeros((1, u.shape[1])), np.cumsum(u, axis=0)])
    w = c[lag + 1:] - c[:-lag - 1]
    return (w.T @ w) / (lag + 1) * n / (n - lag)


def long_run_covariance(a: np.ndarray, e: np.ndarray, method: str = "auto", dof: int | None = None,
                        loadings: np.ndarray | None = None) -> LongRun:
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
    loadings : ndarray, shape (N, m), optional
        How noise on ``m`` input components enters the residual: ``e_t = w_t · n_t + n'_t``
        (scalar calibration: ``w_t = ∂|B|/∂r``, the calibrated field direction through ``C S``, for
        the three vector components; ``n'`` the scalar reference's own noise).  When the loadings
        turn in time, the residual's autocovariance is not a function of the lag alone; ``hac-ar1``
        then splits the residual variance between the projected vector noise and the scalar noise
        (see :func:`_ar1_sandwich`).  None: the residual noise is one stationary process.

    Returns
    -------
    LongRun
    """
    from scipy import special  # chi2's tail without importing scipy.stats (seconds)

    a = np.asarray(a, dtype=float)
    e = np.asarray(e, dtype=float)
    n, k = a.shape
    dof = max(int(dof if dof is not None else n - k), 1)
    s_white = float(e @ e) / dof * (a.T @ a)
    nlag = int(max(1, min(20, n // 5)))
    acf = _acf(e, nlag)
    rho1 = float(acf[0])
    q = n * (n + 2) * float(np.sum(acf ** 2 / (n - np.arange(1, nlag + 1))))
    p_lb = float(special.chdtrc(nlag, q))
    if method == "white" or (method == "auto" and p_lb > 0.01) or n < 32:
        return LongRun(s_white, "white", f"white residuals: sigma^2 (J^T J), Ljung-Box p = {p_lb:.2g} over "
                       f"{nlag} lags", rho1, p_lb, 0, float("nan"))
    g = a * e[:, None]
    if method == "newey-west":
        s_nw, lag, nw_detail = _newey_west(g, rho1)
        return LongRun(s_nw, "newey-west", nw_detail, rho1, p_lb, lag, float("nan"))
    s_ar, ar_detail, share = _ar1_sandwich(a, e, rho1, loadings)
    if method == "hac-ar1" or (method == "auto" and n < 10 * N_BATCHES):
        return LongRun(s_ar, "hac-ar1", ar_detail, rho1, p_lb, 0, float("nan"), share)
    gb = np.array([blk.sum(axis=0) for blk in np.array_split(g, N_BATCHES)])
    cb = gb.T @ gb / (N_BATCHES - 1)
    try:
        ratio = float(np.trace(np.linalg.solve(s_ar / N_BATCHES, cb)) / k)
    except np.linalg.LinAlgError:  # pragma: no cover - s_ar is positive definite for a full-rank design
        ratio = float("inf")
    threshold = max(2.0, 1.0 + 4.0 * np.sqrt(2.0 / ((N_BATCHES - 1) * k)))
    if method == "auto" and not ratio > threshold:
        return LongRun(s_ar, "hac-ar1", ar_detail + f"; batch-sum variance ratio {ratio:.2f}", rho1, p_lb, 0, ratio,
                       share)
    s_bs = N_BATCHES ** 2 * cb
    return LongRun(s_bs, "batch-spread",
                   f"long-memory residuals (batch sums scatter {ratio:.1f} x the AR(1) prediction): the "
                   f"uncertainty of one of {N_BATCHES} consecutive batches, not averaged down", rho1, p_lb, 0, ratio,
                   share)


def _fft_length(n: int, lags: int) -> int:
    """Power of two ``≥ n + lags``: zero-padded that far, the circular correlation of ``n`` samples equals the
    linear one at lags ``0 … lags`` (no wrapped term reaches a sample)."""
    return 1 << int(np.ceil(np.log2(n + max(int(lags), 0) + 1)))


def _acf_fft(e: np.ndarray, lags: int) -> np.ndarray:
    """Autocorrelation of ``e`` at lags ``0 … lags`` (biased estimator, FFT)."""
    x = e - e.mean()
    m = _fft_length(x.size, lags)
    f = np.fft.rfft(x, m)
    ac = np.fft.irfft(f * np.conj(f), m)[: lags + 1]
    return ac / ac[0] if ac[0] > 0 else np.zeros(lags + 1)


def _loading_correlation(w: np.ndarray, lags: int) -> np.ndarray:
    """``d(l) = Σ_t w_t · w_{t+l} / Σ_t |w_t|²`` for ``l = 0 … lags`` (FFT, summed over components)."""
    m = _fft_length(w.shape[0], lags)
    f = np.fft.rfft(w, m, axis=0)
    ac = np.fft.irfft(np.sum(f * np.conj(f), axis=1), m)[: lags + 1]
    return ac / ac[0] if ac[0] > 0 else np.ones(lags + 1)


def _vector_share(e: np.ndarray, w: np.ndarray, rho1: float) -> tuple[float, float]:
    """Share ``φ`` of the residual variance carried by the projected vector noise, and the AR(1) ``ρ``.

    Model: ``e_t = w_t · n_t + n'_t`` with ``n`` (each component) and ``n'`` AR(1) with the same
    ``ρ``, so the residual autocorrelation is ``r(l) = ρ^l (φ d(l) + 1 − φ)`` with ``d`` the loadings'
    own correlation (:func:`_loading_correlation`).  The lag-1 value is matched exactly
    (``ρ = r̂(1) / (φ d(1) + 1 − φ)``) and ``φ ∈ [0, 1]`` is chosen by least squares over lags
    2 … ``m`` (``m`` where ``r̂(1)^m`` falls to 0.001, at most ``N/4``), allowing the sample
    autocorrelation a constant downward offset (its finite-sample bias from the estimated mean,
    which otherwise pulls ``φ`` and ``ρ`` low).  With loadings that do not turn (``d ≡ 1``, a fixed
    field direction) every ``φ`` gives ``ρ = r̂(1)``: the plain AR(1) model.
    """
    r1 = float(np.clip(rho1, -0.995, 0.9995))
    if r1 <= 0.0:
        return 0.0, r1
    m = int(max(2, min(max(5, np.ceil(np.log(1e-3) / np.log(r1))), e.size // 4)))
    acf = _acf_fft(e, m)
    d = _loading_correlation(w, m)
    lag = np.arange(m + 1)
    best = (np.inf, 0.0, r1)
    for phi in np.linspace(0.0, 1.0, 101):
        mix = phi * d + 1.0 - phi
        if mix[1] <= 0:
            continue
        rho = r1 / mix[1]
        if not rho < 0.9995:
            continue
        dev = acf[2:] - rho ** lag[2:] * mix[2:]
        dev = dev - min(float(np.mean(dev)), 0.0)
        sse = float(np.sum(dev ** 2))
        if sse < best[0]:
            best = (sse, float(phi), float(rho))
    return best[1], best[2]


def _ar1_sandwich(a: np.ndarray, e: np.ndarray, rho1: float, loadings: np.ndarray | None = None
                  ) -> tuple[np.ndarray, str, tuple[float, float] | None]:
    """``S = Σ_t Σ_s a_t a_sᵀ σ² ρ^|t−s|``: the exact score covariance for AR(1) residuals.

    ``Σ_s ρ^|t−s| a_s`` is a forward plus a backward exponential filter of the design (:func:`ar1_gram`,
    at most log₂ N elementwise passes).
    With ``loadings`` ``w`` (N, m) the residual is ``w_t · n_t + n'_t``: the vector part's score
    covariance is ``σ_v² Σ_t Σ_s a_t a_sᵀ ρ^|t−s| (w_t · w_s)``, i.e. the same filter applied to the
    design times each loading column, summed; the variance share ``φ`` and ``ρ`` come from
    :func:`_vector_share`.  (When the field direction turns between samples the residual's lag-1
    autocorrelation is ``ρ`` times the loadings' own lag-1 correlation: the plain AR(1) model then
    underestimated the long-run variance by ~20 % on the rotating-field simulator, ρ = 0.9.)
    (An AR(1)-plus-white model, ``ρ = γ(2)/γ(1)``, was tried: no better in the end-to-end Monte
    Carlo, and it made more real-data blocks look short-memory.)

    Returns ``S``, its one-sentence description and ``(φ, ρ)`` (None without loadings).
    """
    var = float(np.mean((e - e.mean()) ** 2))
    phi, rho = (0.0, float(np.clip(rho1, -0.995, 0.9995))) if loadings is None else \
        _vector_share(e, np.asarray(loadings, dtype=float), rho1)

    def filt(x: np.ndarray) -> np.ndarray:
        return ar1_gram(x, rho)

    n, k = a.shape
    s = (1.0 - phi) * var * filt(a)
    if phi > 0:
        w = np.asarray(loadings, dtype=float)
        sv = phi * var / float(np.mean(np.sum(w ** 2, axis=1)))
        for i in range(w.shape[1]):
            s = s + sv * filt(a * w[:, i:i + 1])
    # residuals lack the fitted part: E[e_resᵀ e_res] = tr((I − H) Σ), and tr(H Σ) = tr((AᵀA)⁻¹ AᵀΣA) is
    # the model's own score covariance (a design-aware form of n_eff / (n_eff − k))
    n_eff = n * (1 - abs(rho)) / (1 + abs(rho))
    try:
        lost = float(np.trace(np.linalg.solve(a.T @ a, s))) / var if var > 0 else 0.0
    except np.linalg.LinAlgError:  # pragma: no cover - the design has full column rank
        lost = k * (1 + abs(rho)) / (1 - abs(rho))
    s = s * n / max(n - lost, 0.5 * n)
    s = 0.5 * (s + s.T)
    split = "" if loadings is None else f"; {100 * phi:.0f} % of the residual variance from the projected " \
        "vector noise, whose loadings turn with the field"
    return s, (f"HAC sandwich with the residuals' AR(1) autocovariance sigma^2 rho^|lag| (rho = {rho:.4f}, "
               f"from the data; {n_eff:.0f} effectively independent samples{split}), exact for the time-varying "
               f"design"), None if loadings is None else (phi, rho)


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
