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
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "angle_between",
    "c_delta",
    "c_epsilon",
    "c_eta",
    "coil_interaxis_angles",
    "eta_from_matrix",
    "is_rotation",
    "is_signed_permutation",
    "rotation",
    "rotation_angles",
    "rotation_derivatives",
    "sensor_interaxis_angles",
]


def c_epsilon(phi: ArrayLike, theta: ArrayLike) -> NDArray[np.float64]:
    """Sensor-to-mirror matrix Cε of eq. (3).

    Parameters
    ----------
    phi : array_like, shape (3,), rad
        ``(φx, φy, φz)``: the in-plane angle of each sensor axis.
    theta : array_like, shape (3,), rad
        ``(θx, θy, θz)``: the out-of-plane angle of each sensor axis.

    Returns
    -------
    ndarray, shape (3, 3)
        Rows are the unit sensor axes in the sensor-mirror frame::

            x: ( cosθx cosφx, cosθx sinφx, sinθx      )
            y: ( cosθy sinφy, cosθy cosφy, sinθy      )
            z: ( cosθz sinφz, sinθz,       cosθz cosφz)
    """
    p = np.asarray(phi, dtype=float)
    t = np.asarray(theta, dtype=float)
    cp, sp, ct, st = np.cos(p), np.sin(p), np.cos(t), np.sin(t)
    return np.array([
        [ct[0] * cp[0], ct[0] * sp[0], st[0]],
        [ct[1] * sp[1], ct[1] * cp[1], st[1]],
        [ct[2] * sp[2], st[2], ct[2] * cp[2]],
    ])


def c_delta(varphi: ArrayLike, lam: ArrayLike) -> NDArray[np.float64]:
    """Coil-to-mirror matrix Cδ of eq. (4).

    Parameters
    ----------
    varphi : array_like, shape (3,), rad
        ``(ϕx, ϕy, ϕz)``.
    lam : array_like, shape (3,), rad
        ``(λx, λy, λz)``.

    Returns
    -------
    ndarray, shape (3, 3)
        Columns are the unit coil axes in the coil-mirror frame::

            x: ( cosλx cosϕx, cosλx sinϕx, sinλx      )
            y: ( cosλy sinϕy, cosλy cosϕy, sinλy      )
            z: ( cosλz sinϕz, sinλz,       cosλz cosϕz)
    """
    p = np.asarray(varphi, dtype=float)
    lm = np.asarray(lam, dtype=float)
    cp, sp, cl, sl = np.cos(p), np.sin(p), np.cos(lm), np.sin(lm)
    return np.array([
        [cl[0] * cp[0], cl[1] * sp[1], cl[2] * sp[2]],
        [cl[0] * sp[0], cl[1] * cp[1], sl[2]],
        [sl[0], sl[1], cl[2] * cp[2]],
    ])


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


def _r1(g: float) -> NDArray[np.float64]:
    c, s = np.cos(g), np.sin(g)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def _r2(b: float) -> NDArray[np.float64]:
    c, s = np.cos(b), np.sin(b)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def _r3(a: float) -> NDArray[np.float64]:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def _dr1(g: float) -> NDArray[np.float64]:
    c, s = np.cos(g), np.sin(g)
    return np.array([[0.0, 0.0, 0.0], [0.0, -s, c], [0.0, -c, -s]])


def _dr2(b: float) -> NDArray[np.float64]:
    c, s = np.cos(b), np.sin(b)
    return np.array([[-s, 0.0, -c], [0.0, 0.0, 0.0], [c, 0.0, -s]])


def _dr3(a: float) -> NDArray[np.float64]:
    c, s = np.cos(a), np.sin(a)
    return np.array([[-s, c, 0.0], [-c, -s, 0.0], [0.0, 0.0, 0.0]])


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
    return _r1(gamma) @ _r2(beta) @ _r3(alpha)


def rotation_derivatives(alpha: float, beta: float, gamma: float) -> NDArray[np.float64]:
    """Analytic partial derivatives of :func:`rotation`.

    Returns
    -------
    ndarray, shape (3, 3, 3)
        ``[∂R/∂α, ∂R/∂β, ∂R/∂γ]`` (per radian), as used in Qαβγ of eq. (16).
    """
    r1, r2, r3 = _r1(gamma), _r2(beta), _r3(alpha)
    return np.array([
        r1 @ r2 @ _dr3(alpha),
        r1 @ _dr2(beta) @ r3,
        _dr1(gamma) @ r2 @ r3,
    ])


def rotation_angles(r: ArrayLike) -> tuple[float, float, float]:
    """Euler angles (α, β, γ) in rad of a rotation matrix in the convention of eq. (12).

    Inverse of :func:`rotation` for ``|β| < π/2``.
    """
    m = np.asarray(r, dtype=float)
    beta = float(np.arcsin(np.clip(-m[0, 2], -1.0, 1.0)))
    alpha = float(np.arctan2(m[0, 1], m[0, 0]))
    gamma = float(np.arctan2(m[1, 2], m[2, 2]))
    return alpha, beta, gamma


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
