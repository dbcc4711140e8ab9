"""Tall-and-skinny QR (TSQR) and the thin SVD through it, for the (N, k) Jacobians of the scalar fit.

A Householder QR of an (N, k) matrix with N ~ 1e5 and k ~ 10 is memory-bound and LAPACK runs it as
matrix-vector products over all N rows, which BLAS threads (on a shared machine at load, each such call
then costs tens of milliseconds of waiting).  TSQR (Demmel, Grigori, Hoemmen & Langou 2012) cuts the rows
into blocks of :data:`BLOCK`, factors each block (LAPACK ``geqrf``, batched: small, in cache, single
threaded), and factors the stacked ``R`` of the blocks again: ``A = Q R`` with the backward stability of
one Householder QR and ``‖QᵀQ − I‖ = O(ε)``.  The thin SVD is the SVD of the small ``R``:
``A = (Q U_R) S Vᵀ`` (what LAPACK's SVD of a tall matrix does too, after its own QR).  Never the normal
equations ``AᵀA`` (their condition is the square of ``A``'s: 1e12 and more for the scalar fit).
"""

from __future__ import annotations

import numpy as np

__all__ = ["BLOCK", "thin_qr", "thin_svd", "tsqr_r"]

#: Rows per block: a block's Householder updates stay in cache and below the size at which BLAS threads them.
BLOCK = 256


def _blocks(n: int, k: int, block: int) -> int:
    """Rows of ``a`` factored in whole blocks (0 when one plain QR is as good)."""
    if n <= max(block, 2 * k) or block <= k:
        return 0
    return n // block * block


def tsqr_r(a: np.ndarray, block: int = BLOCK) -> np.ndarray:
    """The ``R`` factor of ``a = Q R`` (Householder QR by blocks), unique up to the signs of its rows.

    Parameters
    ----------
    a : ndarray, shape (N, k)
    block : int
        Rows per block.

    Returns
    -------
    ndarray, shape (min(N, k), k)
        Upper triangular.
    """
    a = np.asarray(a, dtype=float)
    k = a.shape[1]
    while (m := _blocks(a.shape[0], k, block)) > 0:
        rs = np.asarray(np.linalg.qr(a[:m].reshape(-1, block, k), mode="r"))      # mode "r": an array
        a = np.concatenate([rs.reshape(-1, k), a[m:]])
    return np.asarray(np.linalg.qr(a, mode="r"))


def thin_qr(a: np.ndarray, block: int = BLOCK) -> tuple[np.ndarray, np.ndarray]:
    """``a = Q R`` with ``Q`` (N, p) orthonormal columns and ``R`` (p, k) upper triangular, ``p = min(N, k)``.

    Two levels of TSQR: each block's ``Q_b R_b``, then the QR of the stacked ``R_b`` (and the rows left over),
    ``Q = diag(Q_b) Q₂``.  Signs of the columns of ``Q`` (rows of ``R``) are LAPACK's per block, not those
    of one Householder QR.

    Parameters
    ----------
    a : ndarray, shape (N, k)
    block : int
        Rows per block.
    """
    a = np.asarray(a, dtype=float)
    n, k = a.shape
    m = _blocks(n, k, block)
    if m == 0:
        q, r = np.linalg.qr(a)
        return q, r
    qb, rb = np.linalg.qr(a[:m].reshape(-1, block, k))          # (nb, block, k), (nb, k, k)
    nb = qb.shape[0]
    q2, r = np.linalg.qr(np.concatenate([rb.reshape(-1, k), a[m:]]))
    q = np.empty((n, q2.shape[1]))
    q[:m] = np.matmul(qb, q2[: nb * k].reshape(nb, k, -1)).reshape(m, -1)
    q[m:] = q2[nb * k:]
    return q, r


def thin_svd(a: np.ndarray, block: int = BLOCK) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``a = U diag(s) Vᵀ`` (``s`` descending) through :func:`thin_qr`: ``U = Q U_R`` with ``R = U_R S Vᵀ``.

    Parameters
    ----------
    a : ndarray, shape (N, k)

    Returns
    -------
    u : ndarray, shape (N, p)
    s : ndarray, shape (p,)
    vt : ndarray, shape (p, k)
        ``p = min(N, k)``; signs of singular vector pairs are arbitrary (as LAPACK's).
    """
    a = np.asarray(a, dtype=float)
    n, k = a.shape
    if _blocks(n, k, block) == 0:
        u, s, vt = np.linalg.svd(a, full_matrices=False)
        return u, s, vt
    q, r = thin_qr(a, block)
    ur, s, vt = np.linalg.svd(r, full_matrices=False)
    m = n // block * block
    u = np.empty((n, ur.shape[1]))
    u[:m] = np.matmul(q[:m].reshape(-1, block, q.shape[1]), ur).reshape(m, -1)   # per block: no threaded GEMM
    u[m:] = q[m:] @ ur
    return u, s, vt
