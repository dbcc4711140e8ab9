"""Fused numba kernels for eq. (7): the solid-harmonic recurrence of :mod:`fluxcal.coils.sh`
over blocks of points, accumulating the requested linear functionals on the fly.

No table of harmonics is stored.  Points are taken in blocks of :data:`BLOCK` (a few KiB
of working arrays that stay in L1 cache); for each block the recurrence walks the columns
m = 0..L upwards in n, keeping only the two previous values per point, and every R_n^m is
used at once for all functionals (potential, three field components, five independent
gradient entries).  The loops over the points of a block are simple, branch-free and
contiguous, so LLVM vectorizes them (SIMD across points).  Compiled with ``cache=True``;
the first call of a session loads (or compiles) the kernels.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fluxcal.coils.sh import ntri
from fluxcal.io.user_cache import configure_numba_cache

configure_numba_cache()  # numba's cache in the user's cache folder, not beside this file in the install

__all__ = ["BLOCK", "evaluate"]

#: Points per block: the working set (≈ 10 + 2F arrays of BLOCK doubles) stays in L1.
BLOCK = 64

#: Let LLVM contract multiply-adds into FMA instructions; no reassociation, so results
#: stay within rounding of the NumPy reference.
_FM = {"contract"}


def _recurrence_tables(L: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    T = ntri(L)
    a = np.zeros(T)
    b = np.zeros(T)
    s = np.zeros(L + 1)
    for m in range(1, L + 1):
        s[m] = -np.sqrt((2 * m - 1) / (2 * m))
    for m in range(L + 1):
        for n in range(m, L):
            k = (n + 1) * (n + 2) // 2 + m  # index of the value being computed
            a[k] = (2 * n + 1) / np.sqrt((n + 1) ** 2 - m * m)
            b[k] = np.sqrt((n * n - m * m) / ((n + 1) ** 2 - m * m))
    return a, b, s


@njit(cache=True, fastmath=_FM, nogil=True)
def _block(pts, s0, nb, inv_a, L, cr, ci, ta, tb, ts, x, y, z, u, sr, si, pr, pi, qr, qi,
           acc):  # pragma: no cover - compiled
    """Accumulate ``acc[j, i] = Re Σ_k (cr + i ci)[k, j] R_k(point s0 + i)`` for one block.

    Returns the index of the first bad point of the block (origin or non-finite) or -1;
    bad points are evaluated at (1, 0, 0) and must be overwritten by the caller.
    """
    F = cr.shape[1]
    bad = -1
    for i in range(nb):
        xx = pts[s0 + i, 0] * inv_a
        yy = pts[s0 + i, 1] * inv_a
        zz = pts[s0 + i, 2] * inv_a
        r2 = xx * xx + yy * yy + zz * zz
        if not (r2 > 0.0 and r2 < np.inf):
            if bad < 0:
                bad = s0 + i
            xx = 1.0
            yy = 0.0
            zz = 0.0
            r2 = 1.0
        x[i] = xx
        y[i] = yy
        z[i] = zz
        u[i] = 1.0 / r2
        sr[i] = np.sqrt(1.0 / r2)
        si[i] = 0.0
    for j in range(F):
        for i in range(nb):
            acc[j, i] = 0.0
    for m in range(L + 1):
        if m > 0:
            f0 = ts[m]
            for i in range(nb):
                f = f0 * u[i]
                a_ = f * (x[i] * sr[i] - y[i] * si[i])
                b_ = f * (x[i] * si[i] + y[i] * sr[i])
                sr[i] = a_
                si[i] = b_
        k = m * (m + 1) // 2 + m
        for j in range(F):
            c_r = cr[k, j]
            c_i = ci[k, j]
            if c_r != 0.0 or c_i != 0.0:
                for i in range(nb):
                    acc[j, i] += c_r * sr[i] - c_i * si[i]
        for i in range(nb):
            pr[i] = 0.0
            pi[i] = 0.0
            qr[i] = sr[i]
            qi[i] = si[i]
        for n in range(m, L):
            k = (n + 1) * (n + 2) // 2 + m
            a0 = ta[k]
            b0 = tb[k]
            for i in range(nb):
                az = a0 * z[i]
                nr = -u[i] * (az * qr[i] + b0 * pr[i])
                ni = -u[i] * (az * qi[i] + b0 * pi[i])
                pr[i] = qr[i]
                pi[i] = qi[i]
                qr[i] = nr
                qi[i] = ni
            for j in range(F):
                c_r = cr[k, j]
                c_i = ci[k, j]
                if c_r != 0.0 or c_i != 0.0:
                    for i in range(nb):
                        acc[j, i] += c_r * qr[i] - c_i * qi[i]
    return bad


@njit(cache=True, fastmath=_FM, nogil=True)
def _scratch(F):  # pragma: no cover - compiled
    return (np.empty(BLOCK), np.empty(BLOCK), np.empty(BLOCK), np.empty(BLOCK), np.empty(BLOCK), np.empty(BLOCK),
            np.empty(BLOCK), np.empty(BLOCK), np.empty(BLOCK), np.empty(BLOCK), np.empty((F, BLOCK)))


@njit(cache=True, fastmath=_FM, nogil=True)
def _kernel_values(pts, inv_a, L, cr, ci, ta, tb, ts, out):  # pragma: no cover - compiled
    P = pts.shape[0]
    F = cr.shape[1]
    x, y, z, u, sr, si, pr, pi, qr, qi, acc = _scratch(F)
    first = -1
    for s0 in range(0, P, BLOCK):
        nb = min(BLOCK, P - s0)
        bad = _block(pts, s0, nb, inv_a, L, cr, ci, ta, tb, ts, x, y, z, u, sr, si, pr, pi, qr, qi, acc)
        for i in range(nb):
            for j in range(F):
                out[s0 + i, j] = acc[j, i]
        if bad >= 0:
            if first < 0:
                first = bad
            for i in range(nb):
                p = s0 + i
                r2 = pts[p, 0] ** 2 + pts[p, 1] ** 2 + pts[p, 2] ** 2
                if not (r2 > 0.0 and r2 < np.inf):
                    for j in range(F):
                        out[p, j] = np.nan
    return first


@njit(cache=True, fastmath=_FM, nogil=True)
def _kernel_both(pts, inv_a, L, cr, ci, ta, tb, ts, bout, gout):  # pragma: no cover - compiled
    P = pts.shape[0]
    x, y, z, u, sr, si, pr, pi, qr, qi, acc = _scratch(8)
    first = -1
    for s0 in range(0, P, BLOCK):
        nb = min(BLOCK, P - s0)
        bad = _block(pts, s0, nb, inv_a, L, cr, ci, ta, tb, ts, x, y, z, u, sr, si, pr, pi, qr, qi, acc)
        for i in range(nb):
            p = s0 + i
            bout[p, 0] = acc[0, i]
            bout[p, 1] = acc[1, i]
            bout[p, 2] = acc[2, i]
            gxx = acc[3, i] * inv_a
            gxy = acc[4, i] * inv_a
            gxz = acc[5, i] * inv_a
            gyy = acc[6, i] * inv_a
            gyz = acc[7, i] * inv_a
            gout[p, 0, 0] = gxx
            gout[p, 0, 1] = gxy
            gout[p, 0, 2] = gxz
            gout[p, 1, 0] = gxy
            gout[p, 1, 1] = gyy
            gout[p, 1, 2] = gyz
            gout[p, 2, 0] = gxz
            gout[p, 2, 1] = gyz
            gout[p, 2, 2] = -(gxx + gyy)
        if bad >= 0:
            if first < 0:
                first = bad
            for i in range(nb):
                p = s0 + i
                r2 = pts[p, 0] ** 2 + pts[p, 1] ** 2 + pts[p, 2] ** 2
                if not (r2 > 0.0 and r2 < np.inf):
                    for a in range(3):
                        bout[p, a] = np.nan
                        for b in range(3):
                            gout[p, a, b] = np.nan
    return first


_TABLES: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _tables(L: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if L not in _TABLES:
        _TABLES[L] = _recurrence_tables(L)
    return _TABLES[L]


def evaluate(coef: np.ndarray, L: int, points: np.ndarray, radius: float, what: str,
             ) -> tuple[int, np.ndarray | tuple[np.ndarray, np.ndarray]]:
    """Evaluate the functionals ``Re Σ_k coef[f, k] R_k(points / radius)``.

    Parameters
    ----------
    coef : ndarray of complex, shape (F, ntri(L))
        From :func:`fluxcal.coils.sh._functionals`: F = 1 (V/a), 3 (B) or 8 (B and five
        independent entries of the gradient, per unit ρ).
    L : int
    points : ndarray of float, shape (P, 3), m
    radius : float, m
    what : {"potential", "field", "both"}

    Returns
    -------
    bad : int
        Index of the first point at the origin or not finite (its outputs are NaN), or -1.
    values : ndarray (P,) nT·m, or (P, 3) nT, or ((P, 3) nT, (P, 3, 3) nT/m)
    """
    ta, tb, ts = _tables(L)
    cr = np.ascontiguousarray(coef.real.T)
    ci = np.ascontiguousarray(coef.imag.T)
    pts = np.ascontiguousarray(points, dtype=np.float64)
    inv_a = 1.0 / float(radius)
    P = pts.shape[0]
    if what == "both":
        bout = np.empty((P, 3))
        gout = np.empty((P, 3, 3))
        bad = _kernel_both(pts, inv_a, L, cr, ci, ta, tb, ts, bout, gout)
        return int(bad), (bout, gout)
    out = np.empty((P, coef.shape[0]))
    bad = _kernel_values(pts, inv_a, L, cr, ci, ta, tb, ts, out)
    if what == "potential":
        return int(bad), out[:, 0] * float(radius)
    return int(bad), out
