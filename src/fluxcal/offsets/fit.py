"""Least-squares zero offsets from shield flips, with temperature slopes and their significance.

Implements section 2.2 of the seed paper (Fig. 4, Table 7, Fig. 5) as the linear model of
:mod:`fluxcal.offsets.model`, estimated from **block means** (one block = the repeated
readings of one orientation at one temperature step).  Readings inside a block are
correlated (drift of the residual field, thermal settling), so their own scatter would
understate the noise; the noise of each axis is estimated instead from the scatter of the
block means about the fit, with the leverage-corrected degrees of freedom, and the slope
test is Student's t with those degrees of freedom.  This keeps the test's false-alarm rate at
its nominal value (tests/unit/test_offsets_temperature.py).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from fluxcal.errors import IllConditionedWarning, InputError
from fluxcal.offsets.model import (
    AXES,
    block_means,
    check_identifiable,
    design_matrix,
    param_names,
)

__all__ = ["OffsetFit", "fit_offsets"]


@dataclass(frozen=True)
class OffsetFit:
    """Result of :func:`fit_offsets` for one range.

    Attributes
    ----------
    names : tuple of str
        Parameter names (see :func:`fluxcal.offsets.model.param_names`).
    estimate : ndarray, shape (P,)
    covariance : ndarray, shape (P, P)
    offset_nT, offset_sigma_nT : ndarray, shape (3,), nT
        Zero offset at ``reference_C``, sensor (axis-reading) frame; subtracted as ``A M − B_offset``.
    residual_field_nT, residual_field_sigma_nT : ndarray, shape (3,), nT
        The shield's residual field, shield frame.
    slope_nT_per_C, slope_sigma : ndarray, shape (3,), nT/°C
        Temperature slopes (0 with sigma 0 for an axis without a slope in the model).
    slope_t, slope_p, slope_dof : ndarray, shape (3,)
        Student-t statistic, two-sided p-value and degrees of freedom of each slope.
    slope_significant : ndarray of bool, shape (3,)
        ``slope_p < alpha``.
    reference_C, alpha : float
    n_samples, n_blocks : int
    block_temperature_C : ndarray, shape (B,)
    block_orientation : tuple of str, length B
    block_counts : ndarray, shape (B,)
    block_offset_nT : ndarray, shape (B, 3)
        Each block's own offset estimate, ``ȳ_b − Cε O_b b_res`` (Fig. 5).
    residuals_nT : ndarray, shape (B, 3)
        Block-mean residuals of the fit.
    noise_block_nT : ndarray, shape (3,)
        Estimated noise of one block mean per axis (the fit's weights).
    noise_within_nT : ndarray, shape (3,)
        Pooled scatter of single readings inside blocks (NaN with one reading per block).
    correlation_inflation : ndarray, shape (3,)
        ``noise_block² · n̄ / noise_within²``: 1 for independent readings, larger when readings
        within a block are correlated.
    condition_number : float
    status : str
        ``"ok"``, ``"ill_conditioned"`` or ``"quantization_limited"``.
    message : str
    """

    names: tuple[str, ...]
    estimate: NDArray[np.float64]
    covariance: NDArray[np.float64]
    offset_nT: NDArray[np.float64]
    offset_sigma_nT: NDArray[np.float64]
    residual_field_nT: NDArray[np.float64]
    residual_field_sigma_nT: NDArray[np.float64]
    slope_nT_per_C: NDArray[np.float64]
    slope_sigma: NDArray[np.float64]
    slope_t: NDArray[np.float64]
    slope_p: NDArray[np.float64]
    slope_dof: NDArray[np.float64]
    slope_significant: NDArray[np.bool_]
    reference_C: float
    alpha: float
    n_samples: int
    n_blocks: int
    block_temperature_C: NDArray[np.float64]
    block_orientation: tuple[str, ...]
    block_counts: NDArray[np.int64]
    block_offset_nT: NDArray[np.float64]
    residuals_nT: NDArray[np.float64]
    noise_block_nT: NDArray[np.float64]
    noise_within_nT: NDArray[np.float64]
    correlation_inflation: NDArray[np.float64]
    condition_number: float
    status: str = "ok"
    message: str = ""
    slope_axes: tuple[bool, bool, bool] = field(default=(True, True, True))

    def index(self, name: str) -> int:
        """Position of parameter ``name`` in :attr:`estimate`."""
        return self.names.index(name)

    def cov(self, a: str, b: str) -> float:
        """Covariance of parameters ``a`` and ``b`` (by name)."""
        return float(self.covariance[self.index(a), self.index(b)])

    def sigma(self, name: str) -> float:
        """One standard deviation of parameter ``name``."""
        return float(np.sqrt(self.covariance[self.index(name), self.index(name)]))


def _leverage_dof(x: NDArray[np.float64], w: NDArray[np.float64], cov: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per-axis residual degrees of freedom ``n_k − Σ h_ii`` of a weighted fit (x: (B, 3, P))."""
    h = np.einsum("bkp,pq,bkq->bk", x, cov, x) * w[None, :]
    return x.shape[0] - h.sum(axis=0)


def fit_offsets(readings_nT: ArrayLike, orientations: ArrayLike, temperature_C: ArrayLike,
                block: ArrayLike, *, c_eps: ArrayLike | None = None, reference_C: float = 20.0,
                slope_axes: Sequence[bool] | None = (True, True, True), alpha: float = 0.05,
                orientation_names: Sequence[str] | None = None, resolution_nT: ArrayLike | None = None,
                context: str = "offset fit") -> OffsetFit:
    """Fit offsets, the shield's residual field and temperature slopes for one range.

    Implements eq. (2) of the seed paper with ``B`` = the shield's residual field (section 2.2):
    ``A ⊙ M = Cε O b_res + b_off + s ⊙ (T − T_ref)``.

    Parameters
    ----------
    readings_nT : array_like, shape (N, 3), nT
        ``A ⊙ M``: readings times the sensitivities (sensor frame), one row per sample.
    orientations : array_like, shape (N, 3, 3)
        ``O`` of each sample: shield frame -> sensor-mirror frame.
    temperature_C : array_like, shape (N,), °C
    block : array_like of int, shape (N,)
        Block number of each sample (:func:`fluxcal.offsets.model.assign_blocks`).
    c_eps : array_like, shape (3, 3), optional
        Cε (eq. 3); identity when omitted.
    reference_C : float, °C
        Offsets are given at this temperature.
    slope_axes : sequence of 3 bool or None
        Axes that get a temperature slope; ``None`` fits constant offsets.
    alpha : float
        False-alarm rate of the two-sided slope test.
    orientation_names : sequence of str, optional
        Name of each sample's orientation (for messages and Fig. 5).
    resolution_nT : array_like, shape (3,), optional
        One digit in nT (``A``); flags a fit whose noise is below the quantization step.
    context : str
        Prefix of error messages (file and range).

    Returns
    -------
    OffsetFit

    Raises
    ------
    IdentifiabilityError
        The orientations (and temperatures) cannot separate the parameters; the message
        names the undetermined combination(s).
    InputError
        Too few blocks to estimate the noise.
    """
    y = np.asarray(readings_nT, dtype=float)
    o = np.asarray(orientations, dtype=float)
    t = np.asarray(temperature_C, dtype=float)
    b = np.asarray(block, dtype=np.int64)
    if not (0.0 < alpha < 1.0):
        raise InputError("--alpha", None, "a false-alarm rate between 0 and 1", alpha)
    n = y.shape[0] if y.ndim == 2 else -1
    if y.ndim != 2 or y.shape[1] != 3 or o.shape != (n, 3, 3) or t.shape != (n,) or b.shape != (n,):
        raise InputError(context, None, "readings (N, 3), orientations (N, 3, 3), temperatures (N,) and blocks (N,)",
                         f"shapes {y.shape}, {o.shape}, {t.shape}, {b.shape}")
    for name, arr in (("readings", y), ("orientations", o), ("temperatures", t)):
        if not np.all(np.isfinite(arr)):
            i = int(np.flatnonzero((~np.isfinite(arr.reshape(n, -1))).any(axis=1))[0])
            raise InputError(context, f"sample {i}", f"finite {name}", "NaN or infinity")
    orth = np.max(np.abs(np.einsum("nji,njk->nik", o, o) - np.eye(3)), axis=(1, 2))
    if np.any(orth > 1e-3) or np.any(np.linalg.det(o) < 0):
        i = int(np.flatnonzero((orth > 1e-3) | (np.linalg.det(o) < 0))[0])
        raise InputError(context, f"orientation of sample {i}", "a proper rotation matrix", o[i].tolist())
    _, b = np.unique(b, return_inverse=True)
    b = b.ravel()
    axes = (False, False, False) if slope_axes is None else tuple(bool(a) for a in slope_axes)
    names = param_names(axes)
    ybar, counts = block_means(b, y)
    tbar, _ = block_means(b, t)
    nb = ybar.shape[0]
    first = np.zeros(nb, dtype=np.int64)
    first[b[::-1]] = np.arange(b.size)[::-1]
    ob = o[first]
    onames = tuple(str(orientation_names[i]) for i in first) if orientation_names is not None else tuple(
        str(i) for i in range(nb))
    x = design_matrix(ob, tbar, c_eps, reference_C, axes)       # (B, 3, P)
    p = x.shape[2]
    # Identifiability does not depend on Cε (invertible): multiplying each block's rows by Cε⁻¹
    # and re-parametrizing the offsets and slopes as Cε⁻¹ b_off, Cε⁻¹ s gives the Cε = I design.
    # Checking that one names the undetermined combinations without 0.4-degree clutter.
    x_id = design_matrix(ob, tbar, None, reference_C, axes)
    check_identifiable(x_id.reshape(-1, p), names, context, sorted(set(onames)))
    # Per-axis residual dof must be positive to estimate the noise.
    if 3 * nb - p < 3:
        raise InputError(context, None, f"at least {int(np.ceil((p + 3) / 3))} blocks (orientation x temperature "
                         f"steps) to estimate the noise of {p} parameters", f"{nb} block(s)",
                         "record more orientations or temperature steps")
    xs = x.reshape(-1, p)
    ys = ybar.reshape(-1)
    w = np.ones(3)
    cov = np.eye(p)
    beta = np.zeros(p)
    s2 = np.ones(3)
    dof = np.full(3, float(nb))
    for _ in range(6):
        wr = np.tile(w, nb)
        a = xs.T @ (xs * wr[:, None])
        try:
            cov = np.linalg.inv(a)
        except np.linalg.LinAlgError:  # pragma: no cover - excluded by check_identifiable
            cov = np.linalg.pinv(a)
        beta = cov @ (xs.T @ (wr * ys))
        res = (ys - xs @ beta).reshape(nb, 3)
        dof = _leverage_dof(x, w, cov)
        if np.any(dof < 0.5):
            raise InputError(context, None, "orientations and temperature steps that leave residual degrees of "
                             "freedom on every axis to estimate its noise", f"{np.round(dof, 2).tolist()}",
                             "record more blocks")
        rss = np.sum(res ** 2, axis=0)
        s2_new = np.maximum(rss / dof, 1e-24)
        if np.allclose(s2_new, s2, rtol=1e-10):
            s2 = s2_new
            break
        s2 = s2_new
        w = 1.0 / s2
    wr = np.tile(1.0 / s2, nb)
    cov = np.linalg.inv(xs.T @ (xs * wr[:, None]))
    beta = cov @ (xs.T @ (wr * ys))
    res = (ys - xs @ beta).reshape(nb, 3)
    sig = np.sqrt(np.diag(cov))
    off, res_field = beta[:3], beta[3:6]
    slope = np.zeros(3)
    slope_sig = np.zeros(3)
    col = 6
    for k, use in enumerate(axes):
        if use:
            slope[k], slope_sig[k] = beta[col], sig[col]
            col += 1
    with np.errstate(divide="ignore", invalid="ignore"):
        tstat = np.where(slope_sig > 0, slope / slope_sig, 0.0)
    pval = np.where(np.array(axes), 2.0 * stats.t.sf(np.abs(tstat), dof), 1.0)
    signif = (pval < alpha) & np.array(axes)
    c = np.eye(3) if c_eps is None else np.asarray(c_eps, dtype=float)
    block_off = ybar - np.einsum("ij,bjk,k->bi", c, ob, res_field)
    # Scatter inside blocks (diagnostic of correlated readings).
    dev = y - ybar[b]
    within_dof = b.size - nb
    if within_dof > 0:
        within = np.sqrt(np.sum(dev ** 2, axis=0) / within_dof)
        with np.errstate(divide="ignore", invalid="ignore"):
            inflation = np.where(within > 0, s2 * np.mean(counts) / within ** 2, np.nan)
    else:
        within = np.full(3, np.nan)
        inflation = np.full(3, np.nan)
    scale = np.linalg.norm(xs, axis=0)
    scale[scale == 0] = 1.0
    sv = np.linalg.svd(xs / scale, compute_uv=False)
    cond = float(sv[0] / sv[-1])
    status, message = "ok", "offsets, residual field and slopes determined"
    if cond > 1e6:
        status, message = "ill_conditioned", f"design condition number {cond:.3g}; estimates may be unstable"
        warnings.warn(f"{context}: {message}", IllConditionedWarning, stacklevel=2)
    elif resolution_nT is not None:
        step = np.asarray(resolution_nT, dtype=float)
        if np.any(np.isfinite(within) & (within < 0.3 * step)):
            status = "quantization_limited"
            message = ("reading noise is below the quantization step: block means may be biased by up to half "
                       "a digit (the paper leaves range-3 out for this reason)")
    return OffsetFit(
        names=names, estimate=beta, covariance=cov, offset_nT=off, offset_sigma_nT=sig[:3],
        residual_field_nT=res_field, residual_field_sigma_nT=sig[3:6], slope_nT_per_C=slope,
        slope_sigma=slope_sig, slope_t=tstat, slope_p=pval, slope_dof=dof, slope_significant=signif,
        reference_C=float(reference_C), alpha=float(alpha), n_samples=int(y.shape[0]), n_blocks=int(nb),
        block_temperature_C=tbar, block_orientation=onames, block_counts=counts, block_offset_nT=block_off,
        residuals_nT=res, noise_block_nT=np.sqrt(s2), noise_within_nT=within, correlation_inflation=inflation,
        condition_number=cond, status=status, message=message, slope_axes=axes)  # type: ignore[arg-type]


def axis_dict(v: ArrayLike) -> dict[str, float]:
    """``{"x": v[0], "y": v[1], "z": v[2]}`` with plain floats."""
    a = np.asarray(v, dtype=float)
    return {k: float(a[i]) for i, k in enumerate(AXES)}
