"""The scalar fit's numerical kernels (issue 24 item 1, speed): tall-and-skinny QR and SVD, the AR(1) Gram
matrix without scipy.signal, the component-major residuals and Jacobian, and the factored LM step.

Each is checked against a plain reference (numpy's SVD/QR, an explicit double sum, the textbook formula).
"""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.natural._lm import factor_jacobian, levenberg_marquardt
from fluxcal.natural._longrun import ar1_gram
from fluxcal.natural._tsqr import BLOCK, thin_qr, thin_svd, tsqr_r
from fluxcal.natural.scalar import NOMINAL, _ScalarModel, axis_matrix, scalar_jacobian, scalar_residuals
from fluxcal.simulate.scalar import simulate_scalar


def _ill(n: int, k: int, cond: float, seed: int) -> np.ndarray:
    """(n, k) with singular values from 1 to 1/cond (random orthonormal factors)."""
    rng = np.random.default_rng(seed)
    u, _ = np.linalg.qr(rng.standard_normal((n, k)))
    v, _ = np.linalg.qr(rng.standard_normal((k, k)))
    return (u * np.logspace(0, -np.log10(cond), k)) @ v.T


@pytest.mark.parametrize("n", [7, BLOCK - 1, BLOCK, 3 * BLOCK + 5, 40 * BLOCK + 17])
def test_tsqr_factors_agree_with_numpy_on_ill_conditioned_matrices(n):
    k = 6 if n > 7 else 5
    a = _ill(n, k, 1e8, seed=n)
    q, r = thin_qr(a)
    assert q.shape == (n, k) and r.shape == (k, k) and np.allclose(np.tril(r, -1), 0.0)
    np.testing.assert_allclose(q.T @ q, np.eye(k), atol=1e-14)
    np.testing.assert_allclose(q @ r, a, atol=1e-14)
    # R is unique up to the signs of its rows
    r0 = np.linalg.qr(a, mode="r")
    np.testing.assert_allclose(np.abs(tsqr_r(a)), np.abs(r0), atol=1e-14)
    u, s, vt = thin_svd(a)
    s0 = np.linalg.svd(a, compute_uv=False)
    np.testing.assert_allclose(s, s0, rtol=0, atol=1e-14 * s0[0])      # backward stable: eps of the largest
    np.testing.assert_allclose(u.T @ u, np.eye(k), atol=1e-14)
    np.testing.assert_allclose((u * s) @ vt, a, atol=1e-14)


@pytest.mark.parametrize("rho", [-0.6, 0.0, 0.35, 0.9, 0.999])
def test_ar1_gram_equals_the_double_sum(rho):
    rng = np.random.default_rng(5)
    x = rng.standard_normal((300, 3)) + np.array([0.0, 2.0, -1.0])
    t = np.arange(300)
    w = float(rho) ** np.abs(t[:, None] - t[None, :])
    ref = x.T @ w @ x
    np.testing.assert_allclose(ar1_gram(x, rho), ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))


def test_component_major_residuals_and_jacobian_match_the_textbook_formulas():
    """|C S (r − O)| − F and ∂|B|/∂p = b̂ᵀ ∂B/∂p written out with the (N, 3) products, at a skewed instrument."""
    d = simulate_scalar(500, seed=11)
    p = np.array([1.002, 0.97, 1.001, 30.0, -12.0, 45.0, 2.2, -1.15, 0.7])
    q = p.copy()
    q[6:] = np.deg2rad(q[6:])
    e, de = axis_matrix(*q[6:])
    c = np.linalg.inv(e)
    dd = d.r - q[3:6]
    b = (dd * q[:3]) @ c.T
    nb = np.linalg.norm(b, axis=1)
    np.testing.assert_allclose(scalar_residuals(p, d.r, d.f), nb - d.f, rtol=0, atol=1e-9)
    # one reading, and a (2, 250, 3) stack, as apply_scalar_calibration takes them
    np.testing.assert_allclose(scalar_residuals(p, d.r[7], d.f[7]), nb[7] - d.f[7], rtol=0, atol=1e-9)
    np.testing.assert_allclose(scalar_residuals(p, d.r.reshape(2, 250, 3), d.f.reshape(2, 250)),
                               (nb - d.f).reshape(2, 250), rtol=0, atol=1e-9)
    bhat = b / nb[:, None]
    proj = bhat @ c
    ref = np.column_stack([proj * dd, -proj * q[:3]]
                          + [-np.einsum("ni,ij,nj->n", proj, de[k], b) * np.pi / 180 for k in range(3)])
    jac = scalar_jacobian(p, d.r)
    np.testing.assert_allclose(jac, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))
    model = _ScalarModel(d.r, d.f)
    np.testing.assert_array_equal(model.residuals(p), scalar_residuals(p, d.r, d.f))
    np.testing.assert_array_equal(model.jacobian_t(p).T, jac)          # the cached field of the same p
    model.residuals(np.array(NOMINAL))
    np.testing.assert_array_equal(model.jacobian_t(p).T, jac)          # another p: computed afresh


def test_factored_jacobian_gives_the_normal_equations_and_the_same_fit():
    rng = np.random.default_rng(2)
    j = _ill(2000, 4, 1e5, seed=3)
    r = rng.standard_normal(2000)
    kk, qtr = factor_jacobian(j, r)
    np.testing.assert_allclose(kk.T @ kk, j.T @ j, atol=1e-13)
    np.testing.assert_allclose(kk.T @ qtr, j.T @ r, atol=1e-12)
    # a linear least-squares problem: the same minimum through jac and through factor, equal to lstsq's
    y = j @ np.array([1.0, -2.0, 3.0, 0.5]) + 1e-3 * r
    x_ls = np.linalg.lstsq(j, y, rcond=None)[0]
    a = levenberg_marquardt(lambda x: j @ x - y, lambda x: j, np.zeros(4))
    b = levenberg_marquardt(lambda x: j @ x - y, None, np.zeros(4), factor=lambda x, res: factor_jacobian(j, res))
    assert a.converged and b.converged
    np.testing.assert_allclose(a.x, x_ls, rtol=0, atol=1e-6)
    np.testing.assert_allclose(b.x, x_ls, rtol=0, atol=1e-6)
    with pytest.raises(TypeError):
        levenberg_marquardt(lambda x: j @ x - y, None, np.zeros(4))
