"""Separate each coil's signal from the natural field (one regression per coil run).

During one run of coil ``c`` (about 18 s) the magnetometer reads, per component ``i``,

    b_i(t) = s_i · I(t) + Σ_j c_ij P_j(τ(t)) + noise

where ``I(t)`` is the known commanded current (A), ``s`` the coil's field per ampere at the
magnetometer (nT/A, magnetometer frame: the quantity the alignment fit uses), and the Legendre
polynomials ``P_j`` (degree ``0..degree`` in the run's time scaled to [-1, 1]) absorb the
natural lunar/solar-wind field and its slow variation.  The regression is linear; its
residual covariance (or a given noise level) gives the 3x3 covariance of ``s``.

How the natural field limits it: variations slower than about ``duration / degree`` are
absorbed exactly by the polynomial; faster ones, especially power near the 1 Hz drive and its
odd harmonics, are not separable from the coil signal.  They enter as extra noise in the
residuals (so the residual-based covariance stays honest for broadband, stationary
variations) but a variation coherent with the current biases ``s`` directly.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluxcal.errors import InputError

__all__ = ["CoilSignals", "legendre_basis", "separate_runs"]


@dataclass(frozen=True)
class CoilSignals:
    """The coil signals of a set of runs (one run = one coil's waveform in one event).

    Attributes
    ----------
    s : ndarray, shape (R, 3), nT/A
        Field per ampere of the run's coil at the magnetometer (magnetometer frame).
    cov : ndarray, shape (R, 3, 3), (nT/A)²
        Covariance of ``s``.
    noise_cov : ndarray, shape (R, 3, 3), nT²
        Per-sample noise covariance used (the residual covariance, or ``noise_nT² I``).
    residual_rms : ndarray, shape (R, 3), nT
        RMS of the regression residuals per component.
    information : ndarray, shape (R,), A²
        ``1 / [(XᵀX)⁻¹]_00``: the equivalent ``Σ I²`` after the background is projected out
        (``N I²`` for ``N`` readings at constant current, as in eq. 26).
    n : ndarray, shape (R,)
        Samples per run.
    dof : ndarray, shape (R,)
        ``n - degree - 2``.
    background : ndarray, shape (R, degree + 1, 3), nT
        Legendre coefficients of the natural field (the mean is added back into ``[:, 0]``).
    max_current_A : ndarray, shape (R,)
        Largest ``|I|`` of each run.
    """

    s: NDArray[np.float64]
    cov: NDArray[np.float64]
    noise_cov: NDArray[np.float64]
    residual_rms: NDArray[np.float64]
    information: NDArray[np.float64]
    n: NDArray[np.int64]
    dof: NDArray[np.int64]
    background: NDArray[np.float64] = field(repr=False)
    max_current_A: NDArray[np.float64] = field(repr=False)


def legendre_basis(tau: NDArray[np.float64], degree: int) -> NDArray[np.float64]:
    """Legendre polynomials ``P_0..P_degree`` at ``tau`` in [-1, 1]; shape (..., degree + 1)."""
    out = [np.ones_like(tau)]
    if degree >= 1:
        out.append(tau)
    for n in range(1, degree):
        out.append(((2 * n + 1) * tau * out[n] - n * out[n - 1]) / (n + 1))
    return np.stack(out, axis=-1)


def separate_runs(starts: ArrayLike, time_s: ArrayLike, current_A: ArrayLike, b_nT: ArrayLike,
                  degree: int = 3, noise_nT: float | None = None, chunk: int = 1 << 14) -> CoilSignals:
    """Regress each run's readings on its current plus a polynomial background.

    Parameters
    ----------
    starts : array_like of int, shape (R,)
        Index of the first sample of each run; runs are contiguous and in order (run ``r``
        spans ``starts[r]:starts[r+1]``).
    time_s : array_like, shape (N,), s
        Sample times, strictly increasing within each run.
    current_A : array_like, shape (N,), A
        Coil current of each sample.
    b_nT : array_like, shape (N, 3), nT
        Magnetometer-frame readings (coil signal plus natural field plus noise).
    degree : int
        Degree of the Legendre background (0 = a constant field).
    noise_nT : float, optional
        Known per-component noise; default: estimated from each run's residuals.
    chunk : int
        Samples processed at once (whole runs): the memory bound, and small enough that the
        temporaries of a batch stay in the CPU cache (the results do not depend on it).

    Returns
    -------
    CoilSignals

    Raises
    ------
    InputError
        A run with too few samples for the regression, or with no current.
    """
    st = np.asarray(starts, dtype=np.int64)
    t = np.asarray(time_s, dtype=float)
    cur = np.asarray(current_A, dtype=float)
    b = np.asarray(b_nT, dtype=float)
    n_all = t.shape[0]
    ends = np.append(st[1:], n_all)
    p = degree + 2
    nr = st.shape[0]
    xtx = np.empty((nr, p, p))
    xtb = np.empty((nr, p, 3))
    btb = np.empty((nr, 3, 3))
    bmean = np.empty((nr, 3))
    imax = np.empty(nr)
    # process whole runs in chunks of about `chunk` samples
    r0 = 0
    while r0 < nr:
        r1 = int(np.searchsorted(st, st[r0] + chunk, side="right"))
        r1 = max(r1, r0 + 1)
        lo, hi = int(st[r0]), int(ends[r1 - 1])
        loc = st[r0:r1] - lo
        lens = ends[r0:r1] - st[r0:r1]
        tt, ii, bb = t[lo:hi], cur[lo:hi], b[lo:hi]
        t_first = np.repeat(tt[loc], lens)
        t_last = np.repeat(tt[loc + lens - 1], lens)
        span = np.where(t_last > t_first, t_last - t_first, 1.0)
        tau = 2.0 * (tt - t_first) / span - 1.0
        # rows of x: the current, then P_0..P_degree (legendre_basis's recurrence, written in place)
        x = np.empty((p, hi - lo))
        x[0] = ii
        x[1] = 1.0
        if degree >= 1:
            x[2] = tau
        for k in range(1, degree):
            x[k + 2] = ((2 * k + 1) * tau * x[k + 1] - k * x[k]) / (k + 1)
        # the components as contiguous rows (3, m): numpy's loops then run along the samples, not over 3 values
        # (each run's sums are of the same numbers in the same order, so the same as along axis 0 of (m, 3))
        bt = bb.T.copy()
        bm = np.add.reduceat(bt, loc, axis=1) / lens     # (3, runs)
        bc = bt - np.repeat(bm, lens, axis=1)
        for a_ in range(p):   # row 1 is P_0 = 1: a product with it is the other factor exactly, not formed
            for c_ in range(a_, p):
                v = np.add.reduceat(x[a_] if c_ == 1 else x[c_] if a_ == 1 else x[a_] * x[c_], loc)
                xtx[r0:r1, a_, c_] = v
                xtx[r0:r1, c_, a_] = v
            xtb[r0:r1, a_] = np.add.reduceat(bc if a_ == 1 else x[a_] * bc, loc, axis=1).T
        for a_ in range(3):
            for c_ in range(a_, 3):
                v = np.add.reduceat(bc[a_] * bc[c_], loc)
                btb[r0:r1, a_, c_] = v
                btb[r0:r1, c_, a_] = v
        bmean[r0:r1] = bm.T
        imax[r0:r1] = np.maximum.reduceat(np.abs(ii), loc)
        r0 = r1
    n = (ends - st).astype(np.int64)
    dof = n - p
    if np.any(dof < 1):
        r = int(np.flatnonzero(dof < 1)[0])
        raise InputError("events", f"run {r}", f"at least {p + 1} samples per coil run (background degree {degree})",
                         f"{int(n[r])}")
    if np.any(imax <= 0):
        r = int(np.flatnonzero(imax <= 0)[0])
        raise InputError("events", f"run {r}", "a non-zero coil current", "zero current throughout")
    beta = np.linalg.solve(xtx, xtb)                       # (R, p, 3)
    inv00 = np.linalg.solve(xtx, np.broadcast_to(np.eye(p)[:, :1], (nr, p, 1)))[:, 0, 0]
    rss = btb - np.einsum("rpi,rpj->rij", xtb, beta)       # Σ residual residualᵀ
    rss = 0.5 * (rss + np.swapaxes(rss, 1, 2))
    if noise_nT is None:
        ncov = rss / dof[:, None, None]
    else:
        ncov = np.broadcast_to(np.eye(3) * float(noise_nT) ** 2, (nr, 3, 3)).copy()
    cov = ncov * inv00[:, None, None]
    bg = beta[:, 1:, :].copy()
    bg[:, 0, :] += bmean
    rms = np.sqrt(np.clip(np.diagonal(rss, axis1=1, axis2=2), 0, None) / n[:, None])
    return CoilSignals(s=beta[:, 0, :].copy(), cov=cov, noise_cov=ncov, residual_rms=rms,
                       information=1.0 / inv00, n=n, dof=dof, background=bg, max_current_A=imax)
