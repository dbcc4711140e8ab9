"""Vectorized R(α, β, γ) of eq. (12) and its derivatives, over a leading batch axis.

Private helper of :mod:`fluxcal.inflight`; the scalar reference is :func:`fluxcal.geometry.rotation`
(the unit tests check the two against each other).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["rotation_batch"]


def rotation_batch(angles: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """R(α, β, γ) and its partial derivatives for a batch of angle triples.

    Parameters
    ----------
    angles : ndarray, shape (..., 3), rad
        ``(α, β, γ)`` per row.

    Returns
    -------
    r : ndarray, shape (..., 3, 3)
        ``R1(γ) R2(β) R3(α)``; ``b_mag = R b_sc``.
    dr : ndarray, shape (..., 3, 3, 3)
        ``dr[..., k, :, :]`` is ``∂R/∂(α, β, γ)[k]`` per radian (the columns of Qαβγ, eq. 16).
    """
    a = np.asarray(angles, dtype=float)
    shape = a.shape[:-1]
    ca, sa = np.cos(a[..., 0]), np.sin(a[..., 0])
    cb, sb = np.cos(a[..., 1]), np.sin(a[..., 1])
    cg, sg = np.cos(a[..., 2]), np.sin(a[..., 2])
    z, o = np.zeros(shape), np.ones(shape)

    def m(rows: list[list[NDArray[np.float64]]]) -> NDArray[np.float64]:
        return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)

    r1 = m([[o, z, z], [z, cg, sg], [z, -sg, cg]])
    r2 = m([[cb, z, -sb], [z, o, z], [sb, z, cb]])
    r3 = m([[ca, sa, z], [-sa, ca, z], [z, z, o]])
    d1 = m([[z, z, z], [z, -sg, cg], [z, -cg, -sg]])
    d2 = m([[-sb, z, -cb], [z, z, z], [cb, z, -sb]])
    d3 = m([[-sa, ca, z], [-ca, -sa, z], [z, z, z]])
    r12 = r1 @ r2
    r = r12 @ r3
    dr = np.stack([r12 @ d3, r1 @ d2 @ r3, d1 @ r2 @ r3], axis=-3)
    return r, dr
