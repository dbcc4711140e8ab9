"""Pure numerics of the ground fit: level means, slopes, Gauss-Newton on the slope matrices.

The full least-squares problem on the level means of one range,

    y_li = c_ri + G_s(p)_ij b_l + e_li      (level l of run r = (setup s, coil axis j), sensor axis i),

with one free intercept ``c_ri`` per run and sensor axis (zero offset + facility residual field,
eq. 2), is *exactly* equivalent, after profiling out the intercepts, to the weighted problem

    min_p  Σ_s,i,j  S_bb(s, j) (ĝ_sij − G_s(p)_ij)² / σ_i²,

where ``ĝ`` are the per-run straight-line slopes and ``S_bb`` the (weighted) spread of the
applied field in the run: the residual sum of squares differs by a constant only.  So the
15-parameter fit works on ``9 S`` slope residuals however many samples there are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fluxcal.ground.model import slope_jacobian, slope_matrices

__all__ = ["LevelMeans", "Slopes", "gauss_newton", "level_means", "line_fits"]


@dataclass(frozen=True)
class LevelMeans:
    """Samples averaged per (setup, coil axis, applied level).

    Attributes
    ----------
    run : ndarray of int, shape (L,)
        ``setup * 3 + coil_axis`` of each level.
    b : ndarray, shape (L,), nT
    y : ndarray, shape (L, 3), digits
        Mean reading of each sensor axis.
    n : ndarray of int, shape (L,)
        Samples per level.
    sample_level : ndarray of int, shape (N,)
        Level index of each sample.
    """

    run: NDArray[np.int64]
    b: NDArray[np.float64]
    y: NDArray[np.float64]
    n: NDArray[np.int64]
    sample_level: NDArray[np.int64]


def level_means(setup: NDArray[np.int64], axis: NDArray[np.int64], b: NDArray[np.float64],
                digits: NDArray[np.int64]) -> LevelMeans:
    """Average the samples of each field level of each run (vectorized)."""
    run = np.asarray(setup) * 3 + np.asarray(axis)
    keys = np.stack([run.astype(float), np.asarray(b, dtype=float)], axis=1)
    uniq, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.ravel()
    n = np.bincount(inv, minlength=len(uniq))
    y = np.stack([np.bincount(inv, weights=digits[:, i].astype(float), minlength=len(uniq)) for i in range(3)], 1)
    return LevelMeans(run=uniq[:, 0].astype(np.int64), b=uniq[:, 1], y=y / n[:, None], n=n, sample_level=inv)


@dataclass(frozen=True)
class Slopes:
    """Straight-line fits of level means against applied field, per run and sensor axis.

    Attributes
    ----------
    g : ndarray, shape (..., S, 3, 3)
        Slope ``ĝ[s, i, j]`` (digits/nT) of sensor axis ``i`` in the run of coil axis ``j``, setup ``s``.
    sbb : ndarray, shape (..., S, 3, 3)
        Weighted ``Σ w (b − b̄)²`` of that run and axis (nT²).
    bbar, ybar : ndarray, shape (..., S, 3, 3)
        Weighted means of the applied field and of the reading (the intercept is ``ȳ − g b̄``).
    ss_within : ndarray, shape (..., 3)
        Weighted residual sum of squares about the lines, per sensor axis (digits²).
    """

    g: NDArray[np.float64]
    sbb: NDArray[np.float64]
    bbar: NDArray[np.float64]
    ybar: NDArray[np.float64]
    ss_within: NDArray[np.float64]


def line_fits(run: NDArray[np.int64], b: NDArray[np.float64], y: NDArray[np.float64], n_setups: int,
              w: NDArray[np.float64] | None = None) -> Slopes:
    """Weighted straight lines per run and sensor axis; ``y`` may carry leading batch axes (..., L, 3)."""
    nr = 3 * n_setups
    yy = np.asarray(y, dtype=float)
    ww = np.ones_like(yy) if w is None else np.broadcast_to(np.asarray(w, dtype=float), yy.shape)
    onehot = np.zeros((len(run), nr))
    onehot[np.arange(len(run)), run] = 1.0                    # (L, R)
    bb = np.asarray(b, dtype=float)[:, None]                   # (L, 1)
    sw = np.einsum("...li,lr->...ri", ww, onehot)              # (..., R, 3)
    bbar = np.einsum("...li,lr->...ri", ww * bb, onehot) / sw
    ybar = np.einsum("...li,lr->...ri", ww * yy, onehot) / sw
    db = bb - np.einsum("...ri,lr->...li", bbar, onehot)       # (..., L, 3)
    dy = yy - np.einsum("...ri,lr->...li", ybar, onehot)
    sbb = np.einsum("...li,lr->...ri", ww * db * db, onehot)
    sby = np.einsum("...li,lr->...ri", ww * db * dy, onehot)
    g = sby / sbb
    res = dy - np.einsum("...ri,lr->...li", g, onehot) * db
    ss = np.sum(ww * res * res, axis=-2)

    def to_sij(a: NDArray[np.float64]) -> NDArray[np.float64]:
        # (..., R=S*3 (s, j), 3 (i)) -> (..., S, 3 (i), 3 (j))
        return np.swapaxes(a.reshape(*a.shape[:-2], n_setups, 3, 3), -1, -2)

    return Slopes(g=to_sij(g), sbb=to_sij(sbb), bbar=to_sij(bbar), ybar=to_sij(ybar), ss_within=ss)


def gauss_newton(g_obs: NDArray[np.float64], weight: NDArray[np.float64], ks: NDArray[np.float64],
                 p0: NDArray[np.float64], free: NDArray[np.bool_] | None = None, max_iter: int = 50,
                 xtol: float = 1e-12) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.bool_]]:
    """Batched Gauss-Newton with step halving for ``min Σ (weight (g_obs − G(p)))²``.

    Parameters
    ----------
    g_obs, weight : ndarray, shape (B, S, 3, 3)
        Observed slopes and the weights ``sqrt(S_bb) / σ_i``.
    ks : ndarray, shape (S, 3, 3)
    p0 : ndarray, shape (B, 15)
        Starting parameters (nT/digit, rad).
    free : ndarray of bool, shape (15,), optional
        Parameters to adjust (the others stay at ``p0``).
    max_iter : int
    xtol : float
        Convergence when every scaled step (A relative, angles in rad) is below ``xtol``.

    Returns
    -------
    p : ndarray, shape (B, 15)
    n_iter : ndarray of int, shape (B,)
    converged : ndarray of bool, shape (B,)
    """
    p = np.array(p0, dtype=float)
    nb = p.shape[0]
    fr = np.ones(15, dtype=bool) if free is None else np.asarray(free, dtype=bool)
    idx = np.flatnonzero(fr)
    n_iter = np.zeros(nb, dtype=np.int64)
    done = np.zeros(nb, dtype=bool)
    converged = np.zeros(nb, dtype=bool)
    c = cost_sub(p, g_obs, weight, ks)
    for _ in range(max_iter):
        act = np.flatnonzero(~done)
        if act.size == 0:
            break
        g, jac = slope_jacobian(p[act], ks)
        r = ((g_obs[act] - g) * weight[act]).reshape(act.size, -1)
        jw = (jac * weight[act][..., None]).reshape(act.size, r.shape[1], 15)[..., idx]
        # scaled unknowns: sensitivities relative to their value, angles in rad
        scl = np.concatenate([np.abs(p[act, :3]), np.ones((act.size, 12))], axis=1)[:, idx]
        js = jw * scl[:, None, :]
        jtj = np.einsum("bki,bkj->bij", js, js)
        jtr = np.einsum("bki,bk->bi", js, r)
        lam = 1e-12 * np.trace(jtj, axis1=1, axis2=2)[:, None, None] * np.eye(idx.size)
        step_s = np.linalg.solve(jtj + lam, jtr[..., None])[..., 0]
        step = np.zeros((act.size, 15))
        step[:, idx] = step_s * scl
        pa, ca = p[act], c[act]
        t = np.ones(act.size)
        accepted = np.zeros(act.size, dtype=bool)
        newp, newc = pa.copy(), ca.copy()
        for _h in range(12):
            trial = pa + t[:, None] * step
            ct = cost_sub(trial, g_obs[act], weight[act], ks)
            ok = (ct <= ca * (1 + 1e-13) + 1e-300) & ~accepted
            newp[ok], newc[ok] = trial[ok], ct[ok]
            accepted |= ok
            if accepted.all():
                break
            t = np.where(accepted, t, 0.5 * t)
        taken = np.max(np.abs(step_s), axis=1) * np.where(accepted, t, 0.0)
        p[act], c[act] = newp, newc
        n_iter[act] += 1
        small = taken < xtol
        # converged: the step is negligible, or no fraction of it lowers the cost (machine precision)
        conv = small | (~accepted & (np.max(np.abs(step_s), axis=1) < 1e-6))
        converged[act[conv]] = True
        done[act[small | ~accepted]] = True
    return p, n_iter, converged


def cost_sub(q: NDArray[np.float64], g_obs: NDArray[np.float64], weight: NDArray[np.float64],
             ks: NDArray[np.float64]) -> NDArray[np.float64]:
    """Weighted cost ``Σ (weight (g_obs − G(q)))²`` per batch element."""
    r = (g_obs - slope_matrices(q, ks)) * weight
    return np.sum(r.reshape(r.shape[0], -1) ** 2, axis=1)
