"""Geometry of eqs. (3)-(5) and (12): frames, signs and derivatives, each checked independently."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fluxcal import geometry as g

angles = st.floats(-np.pi, np.pi, allow_nan=False)
small = st.floats(-0.05, 0.05, allow_nan=False)


def _rx(t):
    # passive rotation about x: the frame turns by t, vectors' coordinates turn by -t
    return np.array([[1, 0, 0], [0, np.cos(t), np.sin(t)], [0, -np.sin(t), np.cos(t)]])


def test_rotation_is_passive_xyz_sequence():
    """R(α,0,0) maps the spacecraft x axis to (cos α, −sin α, 0): a frame turned by +α about z."""
    a = 0.3
    np.testing.assert_allclose(g.rotation(a, 0, 0) @ [1, 0, 0], [np.cos(a), -np.sin(a), 0], atol=1e-15)
    # β about the new y: spacecraft x acquires a +z component sin β in the turned frame
    b = 0.2
    np.testing.assert_allclose(g.rotation(0, b, 0) @ [1, 0, 0], [np.cos(b), 0, np.sin(b)], atol=1e-15)
    np.testing.assert_allclose(g.rotation(0, 0, 0.4), _rx(0.4), atol=1e-15)


@given(angles, angles, angles)
def test_rotation_orthonormal_and_proper(a, b, c):
    r = g.rotation(a, b, c)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    assert g.is_rotation(r)


@given(angles, st.floats(-1.5, 1.5), angles)
def test_rotation_angles_inverts_rotation(a, b, c):
    back = g.rotation_angles(g.rotation(a, b, c))
    np.testing.assert_allclose(g.rotation(*back), g.rotation(a, b, c), atol=1e-12)


@given(angles, angles, angles)
def test_rotation_derivatives_match_finite_differences(a, b, c):
    d = g.rotation_derivatives(a, b, c)
    h = 1e-6
    for i in range(3):
        p = np.array([a, b, c], dtype=float)
        q = p.copy()
        p[i] += h
        q[i] -= h
        fd = (g.rotation(*p) - g.rotation(*q)) / (2 * h)
        np.testing.assert_allclose(d[i], fd, atol=1e-8)


@given(st.tuples(small, small, small), st.tuples(small, small, small))
def test_c_epsilon_rows_are_unit_vectors_with_stated_components(phi, theta):
    c = g.c_epsilon(phi, theta)
    np.testing.assert_allclose(np.linalg.norm(c, axis=1), 1.0, atol=1e-14)
    # independent construction of the z row: tilt theta_z toward +y, phi_z toward +x
    pz, tz = phi[2], theta[2]
    np.testing.assert_allclose(c[2], [np.cos(tz) * np.sin(pz), np.sin(tz), np.cos(tz) * np.cos(pz)])
    assert c[0, 2] == pytest.approx(np.sin(theta[0]))
    assert c[1, 0] == pytest.approx(np.cos(theta[1]) * np.sin(phi[1]))


@given(st.tuples(small, small, small), st.tuples(small, small, small))
def test_c_delta_columns_are_unit_vectors(varphi, lam):
    c = g.c_delta(varphi, lam)
    np.testing.assert_allclose(np.linalg.norm(c, axis=0), 1.0, atol=1e-14)
    # c_delta is the transpose-layout of c_epsilon with the same angle pattern
    np.testing.assert_allclose(c, g.c_epsilon(varphi, lam).T, atol=1e-15)


def test_zero_angles_give_identity_and_eta_round_trip():
    np.testing.assert_array_equal(g.c_epsilon([0, 0, 0], [0, 0, 0]), np.eye(3))
    eta = np.arange(9.0).reshape(3, 3) * 1e-3
    np.testing.assert_allclose(g.eta_from_matrix(g.c_eta(eta)), eta)


def test_interaxis_angles_independent_computation():
    """Angle between two known vectors computed with arccos of the dot product."""
    phi, theta = np.radians([0.3, -0.1, 0.2]), np.radians([0.4, 0.2, -0.3])
    c = g.c_epsilon(phi, theta)
    ang = g.sensor_interaxis_angles(c)
    assert ang["xy"] == pytest.approx(np.arccos(c[0] @ c[1]), abs=1e-9)
    assert ang["zx"] == pytest.approx(np.arccos(c[2] @ c[0]), abs=1e-9)
    d = g.c_delta(phi, theta)
    assert g.coil_interaxis_angles(d)["yz"] == pytest.approx(np.arccos(d[:, 1] @ d[:, 2]), abs=1e-9)


@pytest.mark.parametrize("k,perm,rot", [
    ([[0, 0, -1], [0, 1, 0], [1, 0, 0]], True, True),
    ([[0, 0, -1], [-1, 0, 0], [0, 1, 0]], True, True),
    ([[1, 0, 0], [0, 1, 0], [0, 0, -1]], True, False),
    ([[1, 1, 0], [0, 1, 0], [0, 0, 1]], False, False),
])
def test_setup_matrix_checks(k, perm, rot):
    assert g.is_signed_permutation(k) is perm
    assert g.is_rotation(k) is rot


# --------------------------------------------------------------------------- batched, the one implementation
_RNG = np.random.default_rng(12)
_BATCH = _RNG.uniform(-np.pi, np.pi, (4, 5, 3)) * np.array([1.0, 0.45, 1.0])   # |β| < π/2


def test_rotation_matrices_match_scipy_euler_construction():
    """Independent construction: R = (SciPy intrinsic active "ZYX" rotation by (α, β, γ))ᵀ."""
    from scipy.spatial.transform import Rotation

    r = g.rotation_matrices(_BATCH)
    assert r.shape == (4, 5, 3, 3)
    ref = np.swapaxes(Rotation.from_euler("ZYX", _BATCH.reshape(-1, 3)).as_matrix(), -1, -2).reshape(r.shape)
    np.testing.assert_allclose(r, ref, atol=1e-15)
    # and the explicit product of the three elementary (passive) rotations of eq. (12)
    a, b, c = _BATCH[1, 2]
    r3 = np.array([[np.cos(a), np.sin(a), 0], [-np.sin(a), np.cos(a), 0], [0, 0, 1]])
    r2 = np.array([[np.cos(b), 0, -np.sin(b)], [0, 1, 0], [np.sin(b), 0, np.cos(b)]])
    np.testing.assert_allclose(r[1, 2], _rx(c) @ r2 @ r3, atol=1e-15)
    np.testing.assert_allclose(g.rotation(a, b, c), r[1, 2], atol=0)


def test_rotation_derivatives_batch_match_finite_differences():
    _r, dr = g.rotation_and_derivatives(_BATCH)
    assert dr.shape == (4, 5, 3, 3, 3)
    np.testing.assert_array_equal(dr, g.rotation_derivatives_batch(_BATCH))
    h = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        fd = (g.rotation_matrices(_BATCH + e) - g.rotation_matrices(_BATCH - e)) / (2 * h)
        np.testing.assert_allclose(dr[..., k, :, :], fd, atol=1e-9)


def test_rotation_angles_batch_inverts():
    back = g.rotation_angles_batch(g.rotation_matrices(_BATCH))
    np.testing.assert_allclose(back, _BATCH, atol=1e-12)


def test_c_epsilon_batched_matches_per_matrix_and_explicit_rows():
    ang = np.radians(_RNG.uniform(-2, 2, (7, 6)))
    c = g.c_epsilon_from_angles(ang)
    assert c.shape == (7, 3, 3)
    np.testing.assert_array_equal(c, g.c_epsilon(ang[:, :3], ang[:, 3:]))
    for i in range(7):
        p, t = ang[i, :3], ang[i, 3:]
        # eq. (3), each row written from its spherical angles independently
        rows = [[np.cos(t[0]) * np.cos(p[0]), np.cos(t[0]) * np.sin(p[0]), np.sin(t[0])],
                [np.cos(t[1]) * np.sin(p[1]), np.cos(t[1]) * np.cos(p[1]), np.sin(t[1])],
                [np.cos(t[2]) * np.sin(p[2]), np.sin(t[2]), np.cos(t[2]) * np.cos(p[2])]]
        # products of two sin/cos values (|entry| <= 1): numpy may evaluate the batch and these scalars in
        # different loops (SIMD on AVX-512, libm elsewhere), each within 1 ulp, so they agree to 4 eps, not
        # to the 1e-16 (half an ulp of 1) that one CPU happened to give
        np.testing.assert_allclose(c[i], rows, atol=4 * np.finfo(float).eps)
    np.testing.assert_array_equal(g.c_delta(ang[:, :3], ang[:, 3:]), np.swapaxes(c, -1, -2))


def test_c_epsilon_derivatives_match_finite_differences():
    ang = np.radians(_RNG.uniform(-3, 3, (2, 3, 6)))
    d = g.c_epsilon_derivatives(ang)
    assert d.shape == (2, 3, 6, 3, 3)
    h = 1e-6
    for k in range(6):
        e = np.zeros(6)
        e[k] = h
        fd = (g.c_epsilon_from_angles(ang + e) - g.c_epsilon_from_angles(ang - e)) / (2 * h)
        np.testing.assert_allclose(d[..., k, :, :], fd, atol=1e-10)
        # row k % 3 only depends on angle k
        others = [i for i in range(3) if i != k % 3]
        assert np.all(d[..., k, others, :] == 0)


def test_inverse_derivatives_of_c_epsilon_match_finite_differences():
    ang = np.radians([0.33, -0.04, -0.38, 0.48, 0.32, -0.04]) * 10
    c = g.c_epsilon_from_angles(ang)
    di = g.inverse_derivatives(c, g.c_epsilon_derivatives(ang))
    h = 1e-6
    for k in range(6):
        e = np.zeros(6)
        e[k] = h
        inv = np.linalg.inv
        fd = (inv(g.c_epsilon_from_angles(ang + e)) - inv(g.c_epsilon_from_angles(ang - e))) / (2 * h)
        np.testing.assert_allclose(di[k], fd, atol=1e-9)


def test_axis_rows_broadcast_scalar_theta():
    m, dphi, dtheta = g.axis_rows(np.zeros((4, 3)), np.zeros(3))
    assert m.shape == dphi.shape == dtheta.shape == (4, 3, 3)
    np.testing.assert_array_equal(m, np.broadcast_to(np.eye(3), (4, 3, 3)))
