"""The ground-calibration observation model, eqs. (1)-(6) of the seed paper, and its Jacobian.

For one range the reading of sensor axis ``i`` in setup ``s`` while coil axis ``j`` carries the
applied field ``b`` (nT) is (eq. 2)::

    A_i M_i = (Cε K_s Cδ)_ij b + c_si,

where ``c_si`` collects the zero offset and the facility residual field seen by axis ``i``
(both constant during a run, so they drop out of the slope).  The *slope matrix* of a setup is

    G_s = diag(1/A) Cε K_s Cδ          (digits per nT),

which is what the runs of one setup measure.  This module evaluates ``G_s`` and its analytic
derivatives with respect to the 15 parameters of :data:`PARAM_NAMES`.

Units inside this module: sensitivities in nT/digit, angles in **radians**.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluxcal.geometry import axis_rows, c_delta, c_epsilon

__all__ = [
    "PARAM_NAMES",
    "angles_from_matrices",
    "lack_of_fit_dof",
    "matrices",
    "pack",
    "slope_jacobian",
    "slope_matrices",
    "unpack",
]

#: The 15 parameters of one range, in the order of every parameter vector and covariance.
PARAM_NAMES: tuple[str, ...] = (
    "A_x", "A_y", "A_z",
    "phi_x", "phi_y", "phi_z", "theta_x", "theta_y", "theta_z",
    "varphi_x", "varphi_y", "varphi_z", "lambda_x", "lambda_y", "lambda_z",
)


def lack_of_fit_dof(n_setups: int) -> int:
    """Degrees of freedom of the slopes about the model: 9 slopes per setup (3 coil axes × 3 sensor axes)
    minus the 15 parameters, at least 1.

    >>> lack_of_fit_dof(3)
    12
    """
    return max(9 * int(n_setups) - len(PARAM_NAMES), 1)


def pack(a: ArrayLike, phi: ArrayLike, theta: ArrayLike, varphi: ArrayLike, lam: ArrayLike) -> NDArray[np.float64]:
    """Stack the parameters into vectors of shape (..., 15) (angles in rad)."""
    parts = [np.asarray(v, dtype=float) for v in (a, phi, theta, varphi, lam)]
    return np.concatenate(np.broadcast_arrays(*parts), axis=-1)


def unpack(p: ArrayLike) -> tuple[NDArray[np.float64], ...]:
    """Split (..., 15) into ``(A, φ, θ, ϕ, λ)``, each (..., 3)."""
    q = np.asarray(p, dtype=float)
    return q[..., 0:3], q[..., 3:6], q[..., 6:9], q[..., 9:12], q[..., 12:15]


def matrices(p: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``(A, Cε, Cδ)`` of parameter vectors ``p`` (..., 15): shapes (..., 3), (..., 3, 3), (..., 3, 3).

    Cε follows eq. (3) (rows = sensor axes in the sensor-mirror frame) and Cδ eq. (4)
    (columns = coil axes in the coil-mirror frame), built by :func:`fluxcal.geometry.c_epsilon` and
    :func:`fluxcal.geometry.c_delta` (the one implementation).
    """
    a, phi, theta, varphi, lam = unpack(p)
    ce = c_epsilon(phi, theta)
    cd = c_delta(varphi, lam)
    return a, ce, cd


def slope_matrices(p: ArrayLike, ks: ArrayLike) -> NDArray[np.float64]:
    """Slope matrices ``G_s = diag(1/A) Cε K_s Cδ`` (digits/nT).

    Parameters
    ----------
    p : array_like, shape (..., 15)
        Parameters (nT/digit, rad).
    ks : array_like, shape (S, 3, 3)
        K of each setup (eq. 6): coil-mirror frame -> sensor-mirror frame.

    Returns
    -------
    ndarray, shape (..., S, 3, 3)
        ``G[..., s, i, j]``: digits of sensor axis ``i`` per nT along coil axis ``j`` in setup ``s``.
    """
    a, ce, cd = matrices(p)
    k = np.asarray(ks, dtype=float)
    m = ce[..., None, :, :] @ k @ cd[..., None, :, :]
    return m / a[..., None, :, None]


def slope_jacobian(p: ArrayLike, ks: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Slope matrices and their analytic derivatives.

    Returns
    -------
    g : ndarray, shape (..., S, 3, 3)
        As :func:`slope_matrices`.
    jac : ndarray, shape (..., S, 3, 3, 15)
        ``∂G[..., s, i, j] / ∂p_k`` in digits/nT per (nT/digit) for A and per rad for angles.
    """
    q = np.asarray(p, dtype=float)
    a, phi, theta, varphi, lam = unpack(q)
    k = np.asarray(ks, dtype=float)
    ce, dce_p, dce_t = axis_rows(phi, theta)     # eq. (3) and its derivatives (fluxcal.geometry)
    u, du_p, du_t = axis_rows(varphi, lam)      # Cδ = uᵀ (eq. 4)
    cd = np.swapaxes(u, -1, -2)
    inv_a = 1.0 / a
    left = ce[..., None, :, :] @ k                # (..., S, 3, 3): Cε K
    right = k @ cd[..., None, :, :]              # K Cδ
    m = left @ cd[..., None, :, :]               # Cε K Cδ
    g = m * inv_a[..., None, :, None]
    shape = (*g.shape, 15)
    jac = np.zeros(shape)
    for i in range(3):
        # sensitivities: only row i, -G_i / A_i
        jac[..., i, :, i] = -g[..., i, :] * inv_a[..., None, i:i + 1]
        # sensor angles of row i: (∂Cε_i) K Cδ / A_i
        for off, d in ((3, dce_p), (6, dce_t)):
            row = (d[..., None, i:i + 1, :] @ right)[..., 0, :]       # (..., S, 3)
            jac[..., i, :, off + i] = row * inv_a[..., None, i:i + 1]
        # coil angles of column i: Cε K (∂Cδ)_:,i / A
        for off, d in ((9, du_p), (12, du_t)):
            col = (left @ d[..., None, i, :, None])[..., 0]           # (..., S, 3)
            jac[..., :, i, off + i] = col * inv_a[..., None, :]
    return g, jac


def angles_from_matrices(ce: ArrayLike, cd: ArrayLike) -> tuple[NDArray[np.float64], ...]:
    """Invert eqs. (3)-(4): ``(φ, θ, ϕ, λ)`` (rad, each (..., 3)) from unit-row Cε and unit-column Cδ."""
    e = np.asarray(ce, dtype=float)
    d = np.swapaxes(np.asarray(cd, dtype=float), -1, -2)
    out = []
    for m in (e, d):
        th = np.arcsin(np.clip(np.stack([m[..., 0, 2], m[..., 1, 2], m[..., 2, 1]], -1), -1, 1))
        ph = np.stack([np.arctan2(m[..., 0, 1], m[..., 0, 0]), np.arctan2(m[..., 1, 0], m[..., 1, 1]),
                       np.arctan2(m[..., 2, 0], m[..., 2, 2])], -1)
        out += [ph, th]
    return tuple(out)
