"""Fused numba kernels for eq. (7): the solid-harmonic recurrence of :mod:`fluxcal.coils.sh`
run per point, accumulating the requested linear functionals on the fly.

No table of harmonics is stored: for each point the recurrence walks the columns
m = 0..L upwards in n, keeping two previous values, and every R_n^m is used at once for
all functionals (potential, three field components, five independent gradient entries).
The working set is a few coefficient rows that stay in L1 cache; points are streamed.
Compiled with ``cache=True``; the first call of a session loads (or compiles) the kernels.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fluxcal.coils.sh import ntri

__all__ = ["evaluate"]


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


@njit(cache=True, fastmath=False, nogil=True)
def _kernel_generic(rho, L, cr, ci, ta, tb, ts, out):  # pragma: no cover - compiled
    P = rho.shape[0]
    F = cr.shape[1]
    for p in range(P):
        x = rho[p, 0]
        y = rho[p, 1]
        z = rho[p, 2]
        u = 1.0 / (x * x + y * y + z * z)
        for j in range(F):
            out[p, j] = 0.0
        sr = np.sqrt(u)
        si = 0.0
        for m in range(L + 1):
            if m > 0:
                f = ts[m] * u
                nr = f * (x * sr - y * si)
                ni = f * (x * si + y * sr)
                sr = nr
                si = ni
            k = m * (m + 1) // 2 + m
            for j in range(F):
                out[p, j] += cr[k, j] * sr - ci[k, j] * si
            pr = 0.0
            pi = 0.0
            cur_r = sr
            cur_i = si
            for n in range(m, L):
                k = (n + 1) * (n + 2) // 2 + m
                az = ta[k] * z
                bb = tb[k]
                nr = -u * (az * cur_r + bb * pr)
                ni = -u * (az * cur_i + bb * pi)
                pr = cur_r
                pi = cur_i
                cur_r = nr
                cur_i = ni
                for j in range(F):
                    out[p, j] += cr[k, j] * nr - ci[k, j] * ni
    return out


@njit(cache=True, fastmath=False, nogil=True)
def _kernel_field(rho, L, cr, ci, ta, tb, ts, out):  # pragma: no cover - compiled
    P = rho.shape[0]
    for p in range(P):
        x = rho[p, 0]
        y = rho[p, 1]
        z = rho[p, 2]
        u = 1.0 / (x * x + y * y + z * z)
        b0 = 0.0
        b1 = 0.0
        b2 = 0.0
        sr = np.sqrt(u)
        si = 0.0
        for m in range(L + 1):
            if m > 0:
                f = ts[m] * u
                nr = f * (x * sr - y * si)
                ni = f * (x * si + y * sr)
                sr = nr
                si = ni
            k = m * (m + 1) // 2 + m
            b0 += cr[k, 0] * sr - ci[k, 0] * si
            b1 += cr[k, 1] * sr - ci[k, 1] * si
            b2 += cr[k, 2] * sr - ci[k, 2] * si
            pr = 0.0
            pi = 0.0
            cur_r = sr
            cur_i = si
            for n in range(m, L):
                k = (n + 1) * (n + 2) // 2 + m
                az = ta[k] * z
                bb = tb[k]
                nr = -u * (az * cur_r + bb * pr)
                ni = -u * (az * cur_i + bb * pi)
                pr = cur_r
                pi = cur_i
                cur_r = nr
                cur_i = ni
                b0 += cr[k, 0] * nr - ci[k, 0] * ni
                b1 += cr[k, 1] * nr - ci[k, 1] * ni
                b2 += cr[k, 2] * nr - ci[k, 2] * ni
        out[p, 0] = b0
        out[p, 1] = b1
        out[p, 2] = b2
    return out


@njit(cache=True, fastmath=False, nogil=True)
def _kernel_both(rho, L, cr, ci, ta, tb, ts, out):  # pragma: no cover - compiled
    P = rho.shape[0]
    for p in range(P):
        x = rho[p, 0]
        y = rho[p, 1]
        z = rho[p, 2]
        u = 1.0 / (x * x + y * y + z * z)
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        a4 = 0.0
        a5 = 0.0
        a6 = 0.0
        a7 = 0.0
        sr = np.sqrt(u)
        si = 0.0
        for m in range(L + 1):
            if m > 0:
                f = ts[m] * u
                nr = f * (x * sr - y * si)
                ni = f * (x * si + y * sr)
                sr = nr
                si = ni
            k = m * (m + 1) // 2 + m
            a0 += cr[k, 0] * sr - ci[k, 0] * si
            a1 += cr[k, 1] * sr - ci[k, 1] * si
            a2 += cr[k, 2] * sr - ci[k, 2] * si
            a3 += cr[k, 3] * sr - ci[k, 3] * si
            a4 += cr[k, 4] * sr - ci[k, 4] * si
            a5 += cr[k, 5] * sr - ci[k, 5] * si
            a6 += cr[k, 6] * sr - ci[k, 6] * si
            a7 += cr[k, 7] * sr - ci[k, 7] * si
            pr = 0.0
            pi = 0.0
            cur_r = sr
            cur_i = si
            for n in range(m, L):
                k = (n + 1) * (n + 2) // 2 + m
                az = ta[k] * z
                bb = tb[k]
                nr = -u * (az * cur_r + bb * pr)
                ni = -u * (az * cur_i + bb * pi)
                pr = cur_r
                pi = cur_i
                cur_r = nr
                cur_i = ni
                a0 += cr[k, 0] * nr - ci[k, 0] * ni
                a1 += cr[k, 1] * nr - ci[k, 1] * ni
                a2 += cr[k, 2] * nr - ci[k, 2] * ni
                a3 += cr[k, 3] * nr - ci[k, 3] * ni
                a4 += cr[k, 4] * nr - ci[k, 4] * ni
                a5 += cr[k, 5] * nr - ci[k, 5] * ni
                a6 += cr[k, 6] * nr - ci[k, 6] * ni
                a7 += cr[k, 7] * nr - ci[k, 7] * ni
        out[p, 0] = a0
        out[p, 1] = a1
        out[p, 2] = a2
        out[p, 3] = a3
        out[p, 4] = a4
        out[p, 5] = a5
        out[p, 6] = a6
        out[p, 7] = a7
    return out


_TABLES: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def evaluate(coef: np.ndarray, L: int, rho: np.ndarray) -> np.ndarray:
    """Evaluate ``Re Σ_k coef[f, k] R_k(rho)`` for every functional f and point.

    Parameters
    ----------
    coef : ndarray of complex, shape (F, ntri(L))
    L : int
    rho : ndarray of float, shape (P, 3)
        Dimensionless points (r / a), none at the origin.

    Returns
    -------
    ndarray, shape (P, F)
    """
    if L not in _TABLES:
        _TABLES[L] = _recurrence_tables(L)
    ta, tb, ts = _TABLES[L]
    cr = np.ascontiguousarray(coef.real.T)
    ci = np.ascontiguousarray(coef.imag.T)
    rho = np.ascontiguousarray(rho, dtype=np.float64)
    out = np.empty((rho.shape[0], coef.shape[0]))
    F = coef.shape[0]
    if F == 3:
        return _kernel_field(rho, L, cr, ci, ta, tb, ts, out)
    if F == 8:
        return _kernel_both(rho, L, cr, ci, ta, tb, ts, out)
    return _kernel_generic(rho, L, cr, ci, ta, tb, ts, out)
