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

from fluxcal._results import covariance_by_name
from fluxcal._thresholds import ILL_CONDITIONED_DESIGN
from fluxcal.errors import IdentifiabilityError, IllConditionedWarning, InputError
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
    slope_axes : tuple of 3 bool
    residual_field_model : {"constant", "per_step"}
        One residual field for the whole campaign, or one per temperature step (a nuisance
        parameter per step: the field drifts between steps hours apart).
    residual_field_test_F, residual_field_test_p : float
        F statistic and p-value of "one residual field suffices" against one per step (NaN when
        not tested: one step, or the model forced).
    n_steps : int
        Temperature steps (sessions) found.
    block_step : ndarray of int, shape (B,)
        Step of each block.
    residual_field_steps_nT : ndarray, shape (S, 3), nT, shield frame
        The residual field of each step (the constant one repeated under ``constant``);
        ``residual_field_nT`` is their mean.
    model_alpha : float
        Level of the residual-field test.
    step_temperature_C : ndarray, shape (S,), °C
    step_offset_nT, step_offset_sigma_nT : ndarray, shape (S, 3), nT, sensor frame
        Offset of each step (mean of its blocks' ``block_offset_nT``) and its exact one-sigma
        (block-mean noise and the uncertainty of the fitted residual field(s) propagated), the
        points and error bars of Fig. 5.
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
    residual_field_model: str = "constant"
    residual_field_test_F: float = float("nan")
    residual_field_test_p: float = float("nan")
    n_steps: int = 1
    block_step: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    residual_field_steps_nT: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    model_alpha: float = 0.001
    step_temperature_C: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    step_offset_nT: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    step_offset_sigma_nT: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))

    def index(self, name: str) -> int:
        """Position of parameter ``name`` in :attr:`estimate`."""
        return self.names.index(name)

    def cov(self, a: str, b: str) -> float:
        """Covariance of parameters ``a`` and ``b`` (by name)."""
        return covariance_by_name(self.names, self.covariance, a, b)

    def sigma(self, name: str) -> float:
        """One standard deviation of parameter ``name``."""
        return float(np.sqrt(self.covariance[self.index(name), self.index(name)]))


def _leverage_dof(x: NDArray[np.float64], w: NDArray[np.float64], cov: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per-axis residual degrees of freedom ``n_k − Σ h_ii`` of a weighted fit (x: (B, 3, P))."""
    h = np.einsum("bkp,pq,bkq->bk", x, cov, x) * w[None, :]
    return x.shape[0] - h.sum(axis=0)


def _block_steps(tbar: NDArray[np.float64], labels: ArrayLike | None, tol: float) -> NDArray[np.int64]:
    """Step index of each block: its label, or clusters of block temperatures ``tol`` apart."""
    if labels is not None:
        _, inv = np.unique(np.asarray(labels).astype(str), return_inverse=True)
        return inv.ravel().astype(np.int64)
    order = np.argsort(tbar, kind="stable")
    new = np.ones(tbar.size, dtype=bool)
    new[1:] = np.diff(tbar[order]) > tol
    out = np.empty(tbar.size, dtype=np.int64)
    out[order] = np.cumsum(new) - 1
    return out


def _per_step_design(x: NDArray[np.float64], bstep: NDArray[np.int64], n_steps: int,
                     names: tuple[str, ...]) -> tuple[NDArray[np.float64], tuple[str, ...]]:
    """The constant-field design with the residual-field columns split per step."""
    nb, _, p = x.shape
    out = np.zeros((nb, 3, p - 3 + 3 * n_steps))
    out[:, :, :3] = x[:, :, :3]
    for j in range(n_steps):
        sel = bstep == j
        out[sel, :, 3 + 3 * j:6 + 3 * j] = x[sel, :, 3:6]
    out[:, :, 3 + 3 * n_steps:] = x[:, :, 6:]
    step_names = tuple(f"{n}_step{j}" for j in range(n_steps) for n in names[3:6])
    return out, names[:3] + step_names + names[6:]


def _weighted_fit(x: NDArray[np.float64], ybar: NDArray[np.float64], context: str) -> tuple[
        NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Per-axis-weighted least squares over block means, the weights from the leverage-corrected
    residual scatter (iterated); returns ``beta, cov, residuals (B, 3), s2 (3,), dof (3,)``."""
    nb, _, p = x.shape
    if 3 * nb - p < 3:
        raise InputError(context, None, f"at least {int(np.ceil((p + 3) / 3))} blocks (orientation x temperature "
                         f"steps) to estimate the noise of {p} parameters", f"{nb} block(s)",
                         "record more orientations or temperature steps")
    xs = x.reshape(-1, p)
    ys = ybar.reshape(-1)
    w = np.ones(3)
    s2 = np.ones(3)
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
    return beta, cov, res, s2, dof


def fit_offsets(readings_nT: ArrayLike, orientations: ArrayLike, temperature_C: ArrayLike,
                block: ArrayLike, *, c_eps: ArrayLike | None = None, reference_C: float = 20.0,
                slope_axes: Sequence[bool] | None = (True, True, True), alpha: float = 0.05,
                orientation_names: Sequence[str] | None = None, resolution_nT: ArrayLike | None = None,
                context: str = "offset fit", residual_field: str = "auto", step: ArrayLike | None = None,
                step_tolerance_C: float = 1.0, model_alpha: float = 0.001) -> OffsetFit:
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
    residual_field : {"auto", "constant", "per_step"}
        One shield residual field for the campaign, one per temperature step (offsets and slopes
        shared; the field a nuisance of each step), or ``auto``: the per-step model when an F test
        rejects "one residual field suffices" at ``model_alpha``.  The per-step model is the
        least-squares generalisation of the paper's four-reading average per step.
    step : array_like, shape (N,), optional
        Step (session) label of each sample; default: blocks whose mean temperatures lie within
        ``step_tolerance_C`` of each other form one step.
    step_tolerance_C : float
    model_alpha : float
        Level of the residual-field test (its false-alarm rate under a constant field).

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
    from scipy import stats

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
    if residual_field not in ("auto", "constant", "per_step"):
        raise InputError("--residual-field", None, "auto, constant or per_step", repr(residual_field))
    bstep = _block_steps(tbar, None if step is None else np.asarray(step)[first], step_tolerance_C)
    n_steps = int(bstep.max()) + 1 if bstep.size else 1
    x = design_matrix(ob, tbar, c_eps, reference_C, axes)       # (B, 3, P)
    # Identifiability does not depend on Cε (invertible): multiplying each block's rows by Cε⁻¹
    # and re-parametrizing the offsets and slopes as Cε⁻¹ b_off, Cε⁻¹ s gives the Cε = I design.
    # Checking that one names the undetermined combinations without 0.4-degree clutter.
    x_id = design_matrix(ob, tbar, None, reference_C, axes)
    check_identifiable(x_id.reshape(-1, x.shape[2]), names, context, sorted(set(onames)))
    fit_c = _weighted_fit(x, ybar, context)
    fit_s = None
    if n_steps > 1 and residual_field != "constant":
        xs_, names_s = _per_step_design(x, bstep, n_steps, names)
        xid_s, _ = _per_step_design(x_id, bstep, n_steps, names)
        try:
            check_identifiable(xid_s.reshape(-1, xs_.shape[2]), names_s, context, sorted(set(onames)))
            fit_s = _weighted_fit(xs_, ybar, context)
        except (IdentifiabilityError, InputError):
            if residual_field == "per_step":
                raise
            fit_s = None
    f_stat, p_model = float("nan"), float("nan")
    if fit_s is not None:
        # F test of the nested models by ordinary least squares over all axes (exact for equal
        # axis noise; estimated per-axis weights would make it anti-conservative)
        ys_ = ybar.reshape(-1)
        xc, xst = x.reshape(-1, x.shape[2]), xs_.reshape(-1, xs_.shape[2])
        rss_c = float(np.sum((ys_ - xc @ np.linalg.lstsq(xc, ys_, rcond=None)[0]) ** 2))
        rss_s = float(np.sum((ys_ - xst @ np.linalg.lstsq(xst, ys_, rcond=None)[0]) ** 2))
        q = 3 * (n_steps - 1)
        dof_s = float(ys_.size - xst.shape[1])
        f_stat = max(rss_c - rss_s, 0.0) / q / max(rss_s / dof_s, 1e-300)
        p_model = float(stats.f.sf(f_stat, q, dof_s))
    use_steps = fit_s is not None and (residual_field == "per_step" or p_model < model_alpha)
    if use_steps:
        assert fit_s is not None
        x, names = xs_, names_s
        beta, cov, res, s2, dof = fit_s
        n_field = n_steps
    else:
        beta, cov, res, s2, dof = fit_c
        n_field = 1
    xs = x.reshape(-1, x.shape[2])
    sig = np.sqrt(np.diag(cov))
    off = beta[:3]
    steps_field = beta[3:3 + 3 * n_field].reshape(n_field, 3)
    avg = np.zeros((3, beta.size))
    for j in range(n_field):
        avg[:, 3 + 3 * j:6 + 3 * j] = np.eye(3) / n_field
    res_field = steps_field.mean(axis=0)
    res_field_sig = np.sqrt(np.diag(avg @ cov @ avg.T))
    slope = np.zeros(3)
    slope_sig = np.zeros(3)
    col = 3 + 3 * n_field
    for k, use in enumerate(axes):
        if use:
            slope[k], slope_sig[k] = beta[col], sig[col]
            col += 1
    with np.errstate(divide="ignore", invalid="ignore"):
        tstat = np.where(slope_sig > 0, slope / slope_sig, 0.0)
    pval = np.where(np.array(axes), 2.0 * stats.t.sf(np.abs(tstat), dof), 1.0)
    signif = (pval < alpha) & np.array(axes)
    field_of_block = steps_field[bstep] if use_steps else np.repeat(res_field[None, :], nb, axis=0)
    c = np.eye(3) if c_eps is None else np.asarray(c_eps, dtype=float)
    block_off = ybar - np.einsum("ij,bjk,bk->bi", c, ob, field_of_block)
    # each step's offset (Fig. 5 points: mean of its block offsets) and its exact one-sigma: the
    # points are linear in the block means, m = L ȳ with L = A − (field part of the design) cov Xᵀ W
    xfield = x.copy()
    xfield[:, :, :3] = 0.0
    xfield[:, :, 3 + 3 * n_field:] = 0.0
    wvec = np.tile(1.0 / s2, nb)
    gain = cov @ (xs * wvec[:, None]).T                               # (P, 3B): β = gain ȳ
    step_t, step_off, step_sig = np.zeros(n_steps), np.zeros((n_steps, 3)), np.zeros((n_steps, 3))
    for j in range(n_steps):
        sel = np.flatnonzero(bstep == j)
        lmat = -np.einsum("bkp,pq->kq", xfield[sel], gain) / sel.size   # (3, 3B)
        for bb in sel:
            lmat[:, 3 * bb:3 * bb + 3] += np.eye(3) / sel.size
        step_t[j] = float(np.mean(tbar[sel]))
        step_off[j] = block_off[sel].mean(axis=0)
        step_sig[j] = np.sqrt(np.einsum("kq,q,kq->k", lmat, 1.0 / wvec, lmat))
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
    if cond > ILL_CONDITIONED_DESIGN:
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
        residual_field_nT=res_field, residual_field_sigma_nT=res_field_sig, slope_nT_per_C=slope,
        slope_sigma=slope_sig, slope_t=tstat, slope_p=pval, slope_dof=dof, slope_significant=signif,
        reference_C=float(reference_C), alpha=float(alpha), n_samples=int(y.shape[0]), n_blocks=int(nb),
        block_temperature_C=tbar, block_orientation=onames, block_counts=counts, block_offset_nT=block_off,
        residuals_nT=res, noise_block_nT=np.sqrt(s2), noise_within_nT=within, correlation_inflation=inflation,
        condition_number=cond, status=status, message=message, slope_axes=axes,  # type: ignore[arg-type]
        residual_field_model="per_step" if use_steps else "constant", residual_field_test_F=f_stat,
        residual_field_test_p=p_model, n_steps=n_steps, block_step=bstep, model_alpha=float(model_alpha),
        residual_field_steps_nT=steps_field if use_steps else np.repeat(res_field[None, :], n_steps, axis=0),
        step_temperature_C=step_t, step_offset_nT=step_off, step_offset_sigma_nT=step_sig)


def axis_dict(v: ArrayLike) -> dict[str, float]:
    """``{"x": v[0], "y": v[1], "z": v[2]}`` with plain floats."""
    a = np.asarray(v, dtype=float)
    return {k: float(a[i]) for i, k in enumerate(AXES)}
