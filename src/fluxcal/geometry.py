"""Frames and rotations of the seed paper: Cε (eq. 3), Cδ (eq. 4), Cη (eq. 5), R (eq. 12).

Frames
------
* *sensor-mirror* frame: orthogonal, fixed to the cubic mirror on the MGF-S sensor.
* *sensor* frame: the (slightly non-orthogonal) sensing directions of the three axes.
* *coil-mirror* frame: orthogonal, fixed to the mirror on the calibration coil.
* *coil* frame: the (slightly non-orthogonal) directions of the three coil axes.
* *spacecraft* (SAT) frame and *magnetometer* (mag, = sensor-mirror) frame in flight.

Conventions
-----------
All angles are in **radians** in this module.  ``Cε`` has the unit vectors of the
sensor axes, expressed in the sensor-mirror frame, as its **rows**, so a field ``b``
in the sensor-mirror frame gives the axis readings ``Cε @ b`` (eq. 1-2).  ``Cδ`` has
the unit vectors of the coil axes, expressed in the coil-mirror frame, as its
**columns**, so coil-axis field amplitudes ``B`` give the coil-mirror-frame vector
``Cδ @ B``.  ``R(α, β, γ)`` maps a spacecraft-frame vector into the magnetometer frame,
``b_mag = R @ b_sc``, with the x-y-z (roll-pitch-yaw) order of eq. (12):
``R = R1(γ) R2(β) R3(α)``.

The one implementation
----------------------
This module is fluxcal's only implementation of R (eq. 12) and of the angle pattern of Cε / Cδ
(eqs. 3-4); every other module calls it.  The numeric cores are batched over leading axes:
:func:`rotation_and_derivatives` (``(..., 3)`` angles -> R and ∂R/∂(α, β, γ), analytic),
:func:`axis_rows` (rows of eq. 3 and their analytic derivatives), :func:`c_epsilon_from_angles` /
:func:`c_epsilon_derivatives` (``(..., 6)`` angles) and :func:`inverse_derivatives` (∂(Cε⁻¹) for the
covariance of ``Mx = Cε⁻¹``).  The scalar :func:`rotation`, :func:`rotation_derivatives`,
:func:`rotation_angles`, :func:`c_epsilon` and :func:`c_delta` are thin views of them.  The tests
check each against an independent construction (SciPy's Euler rotations, the rows written out) and
against finite differences; the simulators build their truth with SciPy (``fluxcal.simulate._truth``)
so that a round trip does not share the code under test.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "angle_between",
    "axis_rows",
    "c_delta",
    "c_epsilon",
    "c_epsilon_derivatives",
    "c_epsilon_from_angles",
    "c_eta",
    "coil_interaxis_angles",
    "eta_from_matrix",
    "inverse_derivatives",
    "is_rotation",
    "is_signed_permutation",
    "matrix_from_quaternion",
    "quaternion_from_matrix",
    "quaternion_slerp",
    "rotation",
    "rotation_and_derivatives",
    "rotation_angles",
    "rotation_angles_batch",
    "rotation_derivatives",
    "rotation_derivatives_batch",
    "rotation_matrices",
    "sensor_interaxis_angles",
]


def axis_rows(phi: ArrayLike, theta: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                         NDArray[np.float64]]:
    """The unit-vector rows of eq. (3) (and of eq. (4), transposed) and their analytic derivatives.

    The single implementation of the angle pattern shared by Cε (rows) and Cδ (columns).

    Parameters
    ----------
    phi : array_like, shape (..., 3), rad
        In-plane angles ``(φx, φy, φz)`` (or ``(ϕx, ϕy, ϕz)`` for the coil).
    theta : array_like, shape (..., 3), rad
        Out-of-plane angles ``(θx, θy, θz)`` (or ``(λx, λy, λz)``).

    Returns
    -------
    m : ndarray, shape (..., 3, 3)
        Row ``i`` is the unit axis ``i``::

            x: ( cosθx cosφx, cosθx sinφx, sinθx      )
            y: ( cosθy sinφy, cosθy cosφy, sinθy      )
            z: ( cosθz sinφz, sinθz,       cosθz cosφz)
    dphi, dtheta : ndarray, shape (..., 3, 3)
        ``dphi[..., i, :] = ∂m[..., i, :]/∂φ_i`` (row ``i`` depends on ``φ_i`` and ``θ_i`` only), per rad.
    """
    p = np.asarray(phi, dtype=float)
    t = np.asarray(theta, dtype=float)
    p, t = np.broadcast_arrays(p, t)
    cp, sp, ct, st = np.cos(p), np.sin(p), np.cos(t), np.sin(t)
    c = [ct[..., i] for i in range(3)]
    s = [st[..., i] for i in range(3)]
    cf = [cp[..., i] for i in range(3)]
    sf = [sp[..., i] for i in range(3)]
    z = np.zeros_like(c[0])

    def mat(rows: list[list[NDArray[np.float64]]]) -> NDArray[np.float64]:
        return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)

    m = mat([[c[0] * cf[0], c[0] * sf[0], s[0]],
             [c[1] * sf[1], c[1] * cf[1], s[1]],
             [c[2] * sf[2], s[2], c[2] * cf[2]]])
    dphi = mat([[-c[0] * sf[0], c[0] * cf[0], z],
                [c[1] * cf[1], -c[1] * sf[1], z],
                [c[2] * cf[2], z, -c[2] * sf[2]]])
    dtheta = mat([[-s[0] * cf[0], -s[0] * sf[0], c[0]],
                  [-s[1] * sf[1], -s[1] * cf[1], c[1]],
                  [-s[2] * sf[2], c[2], -s[2] * cf[2]]])
    return m, dphi, dtheta


def c_epsilon(phi: ArrayLike, theta: ArrayLike) -> NDArray[np.float64]:
    """Sensor-to-mirror matrix Cε of eq. (3) (batched).

    Parameters
    ----------
    phi : array_like, shape (..., 3), rad
        ``(φx, φy, φz)``: the in-plane angle of each sensor axis.
    theta : array_like, shape (..., 3), rad
        ``(θx, θy, θz)``: the out-of-plane angle of each sensor axis.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Rows are the unit sensor axes in the sensor-mirror frame::

            x: ( cosθx cosφx, cosθx sinφx, sinθx      )
            y: ( cosθy sinφy, cosθy cosφy, sinθy      )
            z: ( cosθz sinφz, sinθz,       cosθz cosφz)
    """
    return axis_rows(phi, theta)[0]


def c_epsilon_from_angles(angles: ArrayLike) -> NDArray[np.float64]:
    """Cε of eq. (3) from the six sensor angles.

    Parameters
    ----------
    angles : array_like, shape (..., 6), rad
        ``(φx, φy, φz, θx, θy, θz)`` (the order of :data:`fluxcal.profile.SENSOR_ANGLE_KEYS`).

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    a = np.asarray(angles, dtype=float)
    return axis_rows(a[..., :3], a[..., 3:6])[0]


def c_epsilon_derivatives(angles: ArrayLike) -> NDArray[np.float64]:
    """Analytic ∂Cε/∂(φx, φy, φz, θx, θy, θz) of eq. (3), batched.

    Parameters
    ----------
    angles : array_like, shape (..., 6), rad
        ``(φx, φy, φz, θx, θy, θz)``.

    Returns
    -------
    ndarray, shape (..., 6, 3, 3)
        ``d[..., k, :, :] = ∂Cε/∂angle_k`` per radian (derivative index first).
    """
    a = np.asarray(angles, dtype=float)
    _m, dphi, dtheta = axis_rows(a[..., :3], a[..., 3:6])
    out = np.zeros((*a.shape[:-1], 6, 3, 3))
    for i in range(3):
        out[..., i, i, :] = dphi[..., i, :]
        out[..., 3 + i, i, :] = dtheta[..., i, :]
    return out


def inverse_derivatives(m: ArrayLike, dm: ArrayLike) -> NDArray[np.float64]:
    """Derivatives of a matrix inverse: ``∂(M⁻¹) = −M⁻¹ (∂M) M⁻¹`` (batched).

    Parameters
    ----------
    m : array_like, shape (..., 3, 3)
        The matrix (e.g. Cε).
    dm : array_like, shape (..., K, 3, 3)
        Its derivatives by K parameters (e.g. :func:`c_epsilon_derivatives`).

    Returns
    -------
    ndarray, shape (..., K, 3, 3)
        ``∂(M⁻¹)/∂p_k``.
    """
    mi = np.linalg.inv(np.asarray(m, dtype=float))[..., None, :, :]
    return -mi @ np.asarray(dm, dtype=float) @ mi


def c_delta(varphi: ArrayLike, lam: ArrayLike) -> NDArray[np.float64]:
    """Coil-to-mirror matrix Cδ of eq. (4) (batched).

    Parameters
    ----------
    varphi : array_like, shape (..., 3), rad
        ``(ϕx, ϕy, ϕz)``.
    lam : array_like, shape (..., 3), rad
        ``(λx, λy, λz)``.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Columns are the unit coil axes in the coil-mirror frame::

            x: ( cosλx cosϕx, cosλx sinϕx, sinλx      )
            y: ( cosλy sinϕy, cosλy cosϕy, sinλy      )
            z: ( cosλz sinϕz, sinλz,       cosλz cosϕz)
    """
    return np.swapaxes(axis_rows(varphi, lam)[0], -1, -2)


def c_eta(eta: ArrayLike) -> NDArray[np.float64]:
    """The linear form of eq. (5): ``Cη = I + η``.

    Parameters
    ----------
    eta : array_like, shape (3, 3)
        The small deviations ``η_ij`` (dimensionless).
    """
    return np.eye(3) + np.asarray(eta, dtype=float)


def eta_from_matrix(c: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`c_eta`: ``η = C − I``."""
    return np.asarray(c, dtype=float) - np.eye(3)


def rotation_and_derivatives(angles: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """R(α, β, γ) of eq. (12) and its analytic partial derivatives, batched.

    The single implementation of eq. (12): ``R = R1(γ) R2(β) R3(α)`` (passive rotations about z by α
    first, then about the new y by β, then about the new x by γ); ``b_mag = R @ b_sc``.

    Parameters
    ----------
    angles : array_like, shape (..., 3), rad
        ``(α, β, γ)`` per row.

    Returns
    -------
    r : ndarray, shape (..., 3, 3)
    dr : ndarray, shape (..., 3, 3, 3)
        ``dr[..., k, :, :] = ∂R/∂(α, β, γ)_k`` per radian (the columns of Qαβγ, eq. 16).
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


def rotation_matrices(angles: ArrayLike) -> NDArray[np.float64]:
    """R(α, β, γ) of eq. (12), batched: angles shape (..., 3) rad -> (..., 3, 3); ``b_mag = R @ b_sc``."""
    return rotation_and_derivatives(angles)[0]


def rotation_derivatives_batch(angles: ArrayLike) -> NDArray[np.float64]:
    """Analytic ∂R/∂(α, β, γ), batched: angles (..., 3) rad -> (..., 3, 3, 3), derivative index first."""
    return rotation_and_derivatives(angles)[1]


def rotation(alpha: float, beta: float, gamma: float) -> NDArray[np.float64]:
    """Rotation R(α, β, γ) of eq. (12), spacecraft frame -> magnetometer frame.

    Parameters
    ----------
    alpha, beta, gamma : float, rad
        Rotation about z (applied first), then about the new y, then about the new x.

    Returns
    -------
    ndarray, shape (3, 3)
        ``R1(γ) @ R2(β) @ R3(α)``; ``b_mag = R @ b_sc``.
    """
    return rotation_matrices(np.array([alpha, beta, gamma], dtype=float))


def rotation_derivatives(alpha: float, beta: float, gamma: float) -> NDArray[np.float64]:
    """Analytic partial derivatives of :func:`rotation`.

    Returns
    -------
    ndarray, shape (3, 3, 3)
        ``[∂R/∂α, ∂R/∂β, ∂R/∂γ]`` (per radian), as used in Qαβγ of eq. (16).
    """
    return rotation_derivatives_batch(np.array([alpha, beta, gamma], dtype=float))


def rotation_angles_batch(r: ArrayLike) -> NDArray[np.float64]:
    """Euler angles (α, β, γ) of rotation matrices in the convention of eq. (12), batched.

    Parameters
    ----------
    r : array_like, shape (..., 3, 3)

    Returns
    -------
    ndarray, shape (..., 3), rad
        Inverse of :func:`rotation_matrices` for ``|β| < π/2``.
    """
    m = np.asarray(r, dtype=float)
    beta = np.arcsin(np.clip(-m[..., 0, 2], -1.0, 1.0))
    alpha = np.arctan2(m[..., 0, 1], m[..., 0, 0])
    gamma = np.arctan2(m[..., 1, 2], m[..., 2, 2])
    return np.stack([alpha, beta, gamma], axis=-1)


def rotation_angles(r: ArrayLike) -> tuple[float, float, float]:
    """Euler angles (α, β, γ) in rad of a rotation matrix in the convention of eq. (12).

    Inverse of :func:`rotation` for ``|β| < π/2``.
    """
    a = rotation_angles_batch(r)
    return float(a[0]), float(a[1]), float(a[2])


def angle_between(u: ArrayLike, v: ArrayLike) -> NDArray[np.float64] | float:
    """Angle in rad between vectors ``u`` and ``v`` (shape (..., 3)), robust near 0 and π."""
    a = np.asarray(u, dtype=float)
    b = np.asarray(v, dtype=float)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def sensor_interaxis_angles(c_eps: ArrayLike) -> dict[str, float]:
    """Angles in rad between the sensor axes (rows of Cε): keys ``xy``, ``yz``, ``zx``."""
    c = np.asarray(c_eps, dtype=float)
    return {"xy": float(angle_between(c[0], c[1])), "yz": float(angle_between(c[1], c[2])),
            "zx": float(angle_between(c[2], c[0]))}


def coil_interaxis_angles(c_del: ArrayLike) -> dict[str, float]:
    """Angles in rad between the coil axes (columns of Cδ): keys ``xy``, ``yz``, ``zx``."""
    return sensor_interaxis_angles(np.asarray(c_del, dtype=float).T)


def is_rotation(k: ArrayLike, tol: float = 1e-6) -> bool:
    """Whether ``k`` (3x3) is a proper rotation: ``KᵀK = I`` and ``det K = +1`` within ``tol``."""
    m = np.asarray(k, dtype=float)
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        return False
    return bool(np.allclose(m.T @ m, np.eye(3), atol=tol) and abs(np.linalg.det(m) - 1.0) < tol)


def is_signed_permutation(k: ArrayLike) -> bool:
    """Whether ``k`` (3x3) has exactly one entry ±1 in each row and column, zeros elsewhere."""
    m = np.asarray(k, dtype=float)
    if m.shape != (3, 3):
        return False
    return bool(np.all(np.isin(m, (-1.0, 0.0, 1.0))) and np.all(np.abs(m).sum(0) == 1)
                and np.all(np.abs(m).sum(1) == 1))


# --------------------------------------------------------------------------- quaternions (slerp of rotations)
def quaternion_from_matrix(m: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternions (x, y, z, w) of rotation matrices (..., 3, 3) (scipy's convention: ``v' = M v``).

    Shepperd's method: the largest of 1 + trace and 1 + 2 m_ii - trace picks the component computed
    from the diagonal, the other three come from sums/differences of the off-diagonal pairs; the
    result is normalised (so a slightly non-orthogonal matrix gives the nearest rotation's quaternion
    to first order).  The sign is arbitrary (q and -q are the same rotation).  Written out so that the
    pipeline does not import :mod:`scipy.spatial` (0.17 s of every ``apply``); tested against
    :meth:`scipy.spatial.transform.Rotation.from_matrix`.
    """
    a = np.asarray(m, float)
    flat = a.reshape(-1, 3, 3)
    q = np.empty((flat.shape[0], 4))
    tr = flat[:, 0, 0] + flat[:, 1, 1] + flat[:, 2, 2]
    choice = np.argmax(np.stack([flat[:, 0, 0], flat[:, 1, 1], flat[:, 2, 2], tr], axis=1), axis=1)
    w_big = choice == 3
    if w_big.any():
        f = flat[w_big]
        q[w_big] = np.stack([f[:, 2, 1] - f[:, 1, 2], f[:, 0, 2] - f[:, 2, 0], f[:, 1, 0] - f[:, 0, 1],
                             1.0 + tr[w_big]], axis=1)
    for i in range(3):
        sel = choice == i
        if not sel.any():
            continue
        j, k = (i + 1) % 3, (i + 2) % 3
        f = flat[sel]
        q[sel, i] = 1.0 - tr[sel] + 2.0 * f[:, i, i]
        q[sel, j] = f[:, j, i] + f[:, i, j]
        q[sel, k] = f[:, k, i] + f[:, i, k]
        q[sel, 3] = f[:, k, j] - f[:, j, k]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q.reshape(*a.shape[:-2], 4)


def matrix_from_quaternion(q: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) (x, y, z, w; ``v' = M v``): the inverse of
    :func:`quaternion_from_matrix`."""
    q = np.asarray(q, float)
    x, y, z, w = (q[..., k] for k in range(4))
    m = np.empty((*q.shape[:-1], 3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - z * w)
    m[..., 0, 2] = 2 * (x * z + y * w)
    m[..., 1, 0] = 2 * (x * y + z * w)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - x * w)
    m[..., 2, 0] = 2 * (x * z - y * w)
    m[..., 2, 1] = 2 * (y * z + x * w)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def quaternion_slerp(q0: ArrayLike, q1: ArrayLike, f: ArrayLike) -> NDArray[np.float64]:
    """Spherical linear interpolation of unit quaternions (shortest arc), batched.

    Parameters
    ----------
    q0, q1 : array_like, shape (..., 4)
        Unit quaternions (x, y, z, w).
    f : array_like, shape (...)
        Fraction in [0, 1] (0 gives ``q0``).

    Returns
    -------
    ndarray, shape (..., 4)
        The half angle is computed as ``atan2(|q1 − d q0|, d)`` (accurate for tiny angles).
    """
    a = np.asarray(q0, float)
    b = np.asarray(q1, float)
    t = np.asarray(f, float)[..., None]
    d = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(d < 0, -b, b)
    d = np.abs(d)
    perp = np.linalg.norm(b - d * a, axis=-1, keepdims=True)
    om = np.arctan2(perp, d)
    small = om < 1e-12
    so = np.where(small, 1.0, np.sin(om))
    w0 = np.where(small, 1.0 - t, np.sin((1.0 - t) * om) / so)
    w1 = np.where(small, t, np.sin(t * om) / so)
    q = w0 * a + w1 * b
    return q / np.linalg.norm(q, axis=-1, keepdims=True)
