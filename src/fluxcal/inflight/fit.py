"""Nonlinear least-squares alignment from SAM-C coil signals (seed paper, eqs. 10-23, solved exactly).

Each event gives, for each coil, the field per ampere ``s_c`` at the magnetometer and its
3x3 covariance (from :mod:`fluxcal.inflight.separate`).  The fit minimizes

    χ²(p) = Σ_events Σ_coils (s_c − f_c(p))ᵀ C_c⁻¹ (s_c − f_c(p))

over the free deviations ``p`` (default the five of eq. 20: Δα, Δβ, Δγ, Δx, Δz) with the full
nonlinear model :func:`fluxcal.inflight.model.forward` (no small-angle linearization), by
Levenberg-Marquardt, vectorized over events.  Because the separation is linear in ``s``, this
is the same estimate as a fit to the raw samples with the backgrounds as nuisance parameters.
Each event is fitted alone and all events jointly; the covariance is ``(JᵀC⁻¹J)⁻¹`` at the
solution.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluxcal._results import chi2_limit
from fluxcal._thresholds import ILL_CONDITIONED_ALIGNMENT
from fluxcal.errors import ConvergenceWarning, IdentifiabilityError, IllConditionedWarning
from fluxcal.inflight.events import EventSet
from fluxcal.inflight.model import CoilFieldFn, forward
from fluxcal.inflight.params import ALL_PARAMS, DEFAULT_FREE, PARAM_KEYS

__all__ = ["COND_WARN", "AlignmentFit", "fit_alignment", "fit_groups"]

#: Condition number above which a fit warns (:class:`~fluxcal.errors.IllConditionedWarning`;
#: :data:`fluxcal._thresholds.ILL_CONDITIONED_ALIGNMENT`).
COND_WARN = ILL_CONDITIONED_ALIGNMENT


@dataclass(frozen=True)
class AlignmentFit:
    """The alignment of a set of events: joint estimate and per-event estimates.

    All estimates are deviations from the nominal attitude and position, in rad and m,
    ordered as ``parameters``.

    Attributes
    ----------
    parameters : tuple of str
        Free parameters (internal names, see :data:`fluxcal.inflight.params.ALL_PARAMS`).
    estimate, sigma : ndarray, shape (k,)
        Joint (all events) estimate and its standard deviation.
    covariance : ndarray, shape (k, k)
        Joint covariance (rad, m).
    chi2, dof, chi2_reduced : float, int, float
        Of the joint fit (``dof = 3 × coil runs − k``).
    event_estimates, event_sigmas : ndarray, shape (E, k)
        Each event fitted alone.
    event_covariances : ndarray, shape (E, k, k)
    event_chi2 : ndarray, shape (E,)
    event_dof : ndarray, shape (E,)
    residuals : ndarray, shape (E, C, 3), nT/A
        ``s − f(p_joint)`` (NaN where a coil is missing).
    normalized_residuals : ndarray, shape (E, C, 3)
        Residuals whitened by the signal covariance (unit variance when the model fits).
    condition_number : float
        Of the unweighted design (stacked per-ampere Jacobian of one event with both coils)
        at the joint solution: about 2400 with all six parameters, 17 with five (section 3.3).
    converged : bool
    n_iter : int
    message : str
    events : EventSet
        The input (labels, times, signals).
    """

    parameters: tuple[str, ...]
    estimate: NDArray[np.float64]
    sigma: NDArray[np.float64]
    covariance: NDArray[np.float64] = field(repr=False)
    chi2: float
    dof: int
    chi2_reduced: float
    event_estimates: NDArray[np.float64] = field(repr=False)
    event_sigmas: NDArray[np.float64] = field(repr=False)
    event_covariances: NDArray[np.float64] = field(repr=False)
    event_chi2: NDArray[np.float64] = field(repr=False)
    event_dof: NDArray[np.int64] = field(repr=False)
    residuals: NDArray[np.float64] = field(repr=False)
    normalized_residuals: NDArray[np.float64] = field(repr=False)
    condition_number: float
    converged: bool
    n_iter: int
    message: str
    events: EventSet = field(repr=False)

    def keys(self) -> list[str]:
        """The contract's keys of the free parameters (``alpha_deg`` ...)."""
        return [PARAM_KEYS[p] for p in self.parameters]

    def in_file_units(self, values: NDArray[np.float64]) -> NDArray[np.float64]:
        """Angles to degrees (last axis ordered as ``parameters``)."""
        v = np.array(values, dtype=float, copy=True)
        for i, p in enumerate(self.parameters):
            if p in ("alpha", "beta", "gamma"):
                v[..., i] = np.degrees(v[..., i])
        return v

    def estimate_dict(self) -> dict[str, float]:
        """Joint estimate keyed by the contract names (degrees and metres)."""
        return dict(zip(self.keys(), map(float, self.in_file_units(self.estimate))))

    def sigma_dict(self) -> dict[str, float]:
        """Joint standard deviations keyed by the contract names."""
        return dict(zip(self.keys(), map(float, self.in_file_units(self.sigma))))

    @property
    def chi2_limit(self) -> float:
        """Upper 3σ acceptance of :attr:`chi2_reduced` (:func:`fluxcal._results.chi2_limit` of ``dof``)."""
        return chi2_limit(self.dof)


def _group_sum(x: NDArray[np.float64], group: NDArray[np.int64], n_groups: int) -> NDArray[np.float64]:
    if n_groups == x.shape[0]:
        return x
    if n_groups == 1:
        return x.sum(axis=0, keepdims=True)
    out = np.zeros((n_groups, *x.shape[1:]))
    np.add.at(out, group, x)
    return out


def _lm(s: NDArray[np.float64], w: NDArray[np.float64], present: NDArray[np.bool_], group: NDArray[np.int64],
        n_groups: int, free_idx: list[int], fields: Mapping[str, CoilFieldFn], coils: Sequence[str],
        pos: NDArray[np.float64], att: NDArray[np.float64], max_iter: int, tol: float,
        ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_], int]:
    """Levenberg-Marquardt for ``n_groups`` independent parameter vectors; events map to groups."""
    k = len(free_idx)
    p = np.zeros((n_groups, 6))
    lam = np.full(n_groups, 1e-3)
    wm = np.where(present[..., None, None], w, 0.0)
    sz = np.where(present[..., None], s, 0.0)

    def evaluate(pg: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        f, jac = forward(pg[group], fields, coils, pos, att)
        r = sz - np.where(present[..., None], f, 0.0)
        chi_e = np.einsum("eci,ecij,ecj->e", r, wm, r)
        chi = np.bincount(group, weights=chi_e, minlength=n_groups)
        return r, jac[..., free_idx], chi

    r, jf, chi = evaluate(p)
    converged = np.zeros(n_groups, dtype=bool)
    it = 0
    eye = np.eye(k)
    for it in range(1, max_iter + 1):  # noqa: B007
        wj = np.einsum("ecij,ecjk->ecik", wm, jf)
        a_e = np.einsum("ecil,ecik->elk", jf, wj)
        g_e = np.einsum("ecik,eci->ek", wj, r)
        a, g = _group_sum(a_e, group, n_groups), _group_sum(g_e, group, n_groups)
        diag = np.einsum("gkk->gk", a)
        damp = a + lam[:, None, None] * (diag[:, :, None] * eye + 1e-30 * eye)
        step = np.linalg.solve(damp, g[..., None])[..., 0]
        step[converged] = 0.0
        trial = p.copy()
        trial[:, free_idx] += step
        r_t, jf_t, chi_t = evaluate(trial)
        better = (chi_t <= chi) & ~converged
        # converged: a tiny step, or one far below the parameters' standard errors
        quad = np.einsum("gk,gkl,gl->g", step, a, step)
        small = (np.max(np.abs(step), axis=1) < tol) | (quad < 1e-14 * (1.0 + chi))
        p = np.where(better[:, None], trial, p)
        ge = better[group]
        r = np.where(ge[:, None, None], r_t, r)
        jf = np.where(ge[:, None, None, None], jf_t, jf)
        chi = np.where(better, chi_t, chi)
        lam = np.where(better, np.maximum(lam / 10.0, 1e-12), lam * 10.0)
        converged |= (better & small) | (lam > 1e12)
        if np.all(converged):
            break
    wj = np.einsum("ecij,ecjk->ecik", wm, jf)
    a_e = np.einsum("ecil,ecik->elk", jf, wj)
    cov = np.linalg.inv(_group_sum(a_e, group, n_groups))
    return p[:, free_idx], cov, chi, converged, it


def fit_alignment(events: EventSet, fields: Mapping[str, CoilFieldFn], position_m: ArrayLike,
                  attitude_deg: ArrayLike = (0.0, 0.0, 0.0), free: Sequence[str] = DEFAULT_FREE,
                  max_iter: int = 200, tol: float = 1e-10) -> AlignmentFit:
    """Fit the alignment to each event alone and to all events jointly.

    Parameters
    ----------
    events : EventSet
        Separated coil signals (:func:`fluxcal.inflight.events.build_event_set`).
    fields : mapping of str to callable
        Per-ampere field-and-gradient callables of the coils named in ``events.coils``.
    position_m : array_like, shape (3,), m
        Nominal position in the spacecraft frame.
    attitude_deg : array_like, shape (3,), deg
        Nominal attitude.
    free : sequence of str
        Free parameters (default the five of eq. 20; all six on request, with an
        :class:`~fluxcal.errors.IllConditionedWarning` naming the condition number).
    max_iter, tol : int, float
        Iteration limit and step tolerance (rad, m).

    Returns
    -------
    AlignmentFit

    Raises
    ------
    IdentifiabilityError
        An event whose coil runs cannot determine the free parameters (e.g. one coil only
        with five free parameters).
    """
    free = tuple(n for n in ALL_PARAMS if n in free)
    free_idx = [ALL_PARAMS.index(n) for n in free]
    k = len(free)
    pos = np.asarray(position_m, dtype=float)
    att = np.radians(np.asarray(attitude_deg, dtype=float))
    coils = events.coils
    ne = events.n_events
    present = events.present
    # identifiability of each event at the nominal geometry
    _, jac0 = forward(np.zeros((1, 6)), fields, coils, pos, att)
    j0 = jac0[0][..., free_idx]                                  # (C, 3, k)
    patterns = {tuple(row) for row in present}
    for pat in patterns:
        rows = j0[np.array(pat)].reshape(-1, k)
        rank = np.linalg.matrix_rank(rows, tol=1e-9 * max(np.abs(rows).max(), 1e-300)) if rows.size else 0
        if rank < k:
            e = int(np.flatnonzero((present == np.array(pat)).all(axis=1))[0])
            have = [c for c, h in zip(coils, pat) if h]
            miss = [c for c, h in zip(coils, pat) if not h]
            raise IdentifiabilityError(
                f"{events.source}: event {events.labels[e]}: expected runs of coils {' and '.join(coils)} to "
                f"determine {k} free parameters ({','.join(free)}), found coil {' and '.join(have) or 'none'} only "
                f"(add the coil {' and '.join(miss)} run, drop the event, or free fewer parameters)",
                [f"{','.join(free)} from coil {' and '.join(have)} alone"])
    cond = float(np.linalg.cond(j0.reshape(-1, k)))
    if cond > COND_WARN:
        warnings.warn(IllConditionedWarning(
            f"the {k}-parameter alignment problem ({','.join(free)}) is ill-conditioned: condition number "
            f"{cond:.0f} (the paper's V of eq. 17, ~2400); y is barely determined, use the 5-parameter "
            "default --free a,b,g,x,z"), stacklevel=2)
    w = np.zeros_like(events.cov)
    w[present] = np.linalg.inv(events.cov[present])
    s = events.s
    # each event alone
    ev_group = np.arange(ne)
    pe, cove, chie, conve, it_e = _lm(s, w, present, ev_group, ne, free_idx, fields, coils, pos, att, max_iter, tol)
    # all events jointly
    pj, covj, chij, convj, it_j = _lm(s, w, present, np.zeros(ne, dtype=np.int64), 1, free_idx, fields, coils,
                                      pos, att, max_iter, tol)
    nruns = int(present.sum())
    dof = 3 * nruns - k
    ev_dof = 3 * present.sum(axis=1) - k
    pfull = np.zeros((1, 6))
    pfull[0, free_idx] = pj[0]
    f, _ = forward(pfull, fields, coils, pos, att)
    res = np.where(present[..., None], s - f, np.nan)
    lchol = np.linalg.cholesky(np.where(present[..., None, None], events.cov, np.eye(3)))
    nres = np.linalg.solve(lchol, np.nan_to_num(res)[..., None])[..., 0]
    nres[~present] = np.nan
    conv = bool(convj[0] and np.all(conve))
    parts = ([f"{int((~conve).sum())} of {ne} event fits"] if not np.all(conve) else []) + (
        ["the joint fit"] if not convj[0] else [])
    msg = "converged" if conv else f"{' and '.join(parts)} stopped at the iteration limit ({max_iter})"
    if not conv:
        warnings.warn(ConvergenceWarning(f"alignment fit: {msg}"), stacklevel=2)
    with np.errstate(invalid="ignore"):
        ev_sig = np.sqrt(np.einsum("ekk->ek", cove))
    return AlignmentFit(
        parameters=free, estimate=pj[0], sigma=np.sqrt(np.diag(covj[0])), covariance=covj[0],
        chi2=float(chij[0]), dof=dof, chi2_reduced=float(chij[0] / dof) if dof > 0 else float("nan"),
        event_estimates=pe, event_sigmas=ev_sig, event_covariances=cove, event_chi2=chie,
        event_dof=ev_dof.astype(np.int64), residuals=res, normalized_residuals=nres, condition_number=cond,
        converged=conv, n_iter=max(it_e, it_j), message=msg, events=events)


def fit_groups(events: EventSet, fields: Mapping[str, CoilFieldFn], position_m: ArrayLike, groups: ArrayLike,
               attitude_deg: ArrayLike = (0.0, 0.0, 0.0), free: Sequence[str] = DEFAULT_FREE, max_iter: int = 200,
               tol: float = 1e-10) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Joint fits of groups of events (e.g. per orbit or per window), all groups at once.

    Parameters
    ----------
    events, fields, position_m, attitude_deg, free, max_iter, tol : see :func:`fit_alignment`
    groups : array_like of int, shape (E,)
        Group index ``0..G-1`` of each event; each group gets its own parameters.

    Returns
    -------
    estimates : ndarray, shape (G, k), rad and m
    covariances : ndarray, shape (G, k, k)
    chi2 : ndarray, shape (G,)
    """
    free = tuple(n for n in ALL_PARAMS if n in free)
    free_idx = [ALL_PARAMS.index(n) for n in free]
    grp = np.asarray(groups, dtype=np.int64)
    ng = int(grp.max()) + 1
    w = np.zeros_like(events.cov)
    w[events.present] = np.linalg.inv(events.cov[events.present])
    est, cov, chi, _, _ = _lm(events.s, w, events.present, grp, ng, free_idx, fields, events.coils,
                              np.asarray(position_m, dtype=float), np.radians(np.asarray(attitude_deg, dtype=float)),
                              max_iter, tol)
    return est, cov, chi

