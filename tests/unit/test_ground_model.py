"""The ground model of eqs. (1)-(4): slope matrices, analytic Jacobian, the profiled least squares."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fluxcal import geometry as geo
from fluxcal.ground.model import PARAM_NAMES, angles_from_matrices, matrices, slope_jacobian, slope_matrices
from fluxcal.ground.paper import EQ6_SETUPS
from fluxcal.ground.solver import gauss_newton, level_means, line_fits

K = np.array([EQ6_SETUPS[k] for k in "123"], dtype=float)
small = st.floats(-0.02, 0.02, allow_nan=False)


def _params(rng: np.random.Generator, scale: float = 0.01) -> np.ndarray:
    return np.concatenate([rng.uniform(0.002, 2.0, 3), rng.normal(0, scale, 12)])


def test_param_names_follow_the_contract():
    assert PARAM_NAMES[:3] == ("A_x", "A_y", "A_z")
    assert PARAM_NAMES[3:9] == ("phi_x", "phi_y", "phi_z", "theta_x", "theta_y", "theta_z")
    assert PARAM_NAMES[9:] == ("varphi_x", "varphi_y", "varphi_z", "lambda_x", "lambda_y", "lambda_z")


@given(st.lists(small, min_size=12, max_size=12))
def test_matrices_agree_with_geometry_eq3_eq4(ang):
    p = np.concatenate([[1.0, 2.0, 3.0], ang])
    _a, ce, cd = matrices(p)
    np.testing.assert_allclose(ce, geo.c_epsilon(p[3:6], p[6:9]), atol=1e-15)
    np.testing.assert_allclose(cd, geo.c_delta(p[9:12], p[12:15]), atol=1e-15)
    back = np.concatenate(angles_from_matrices(ce, cd))
    np.testing.assert_allclose(back, p[3:], atol=1e-14)


def test_slope_matrix_is_eq2():
    rng = np.random.default_rng(0)
    p = _params(rng)
    a, ce, cd = matrices(p)
    g = slope_matrices(p, K)
    for s in range(3):
        np.testing.assert_allclose(g[s], np.diag(1 / a) @ ce @ K[s] @ cd, rtol=1e-14)


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("setups", ["eq6", "random-rotations"])
def test_analytic_jacobian_matches_finite_differences(seed, setups):
    rng = np.random.default_rng(seed)
    p = _params(rng, 0.05)
    ks = K
    if setups == "random-rotations":
        ks = np.array([geo.rotation(*rng.uniform(-3, 3, 3)) for _ in range(4)])
    _g, jac = slope_jacobian(p, ks)
    steps = np.concatenate([p[:3] * 1e-6, np.full(12, 1e-6)])
    fd = np.stack([(slope_matrices(p + h * e, ks) - slope_matrices(p - h * e, ks)) / (2 * h)
                   for h, e in zip(steps, np.eye(15))], axis=-1)
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-8 * np.abs(jac).max())


def test_jacobian_broadcasts_over_a_batch():
    rng = np.random.default_rng(3)
    ps = np.stack([_params(rng) for _ in range(4)])
    g, j = slope_jacobian(ps, K)
    for b in range(4):
        g1, j1 = slope_jacobian(ps[b], K)
        np.testing.assert_allclose(g[b], g1)
        np.testing.assert_allclose(j[b], j1)


def test_profiled_slopes_equal_the_full_least_squares_with_intercepts():
    """Exact cross-check: eliminating one intercept per run and axis leaves the slope problem."""
    from scipy.optimize import least_squares

    rng = np.random.default_rng(7)
    p_true = np.concatenate([[0.00917, 0.00932, 0.00914], rng.normal(0, 0.005, 12)])
    levels = np.array([0, 80, -80, 160, -160, 240, -240], dtype=float)
    setup, axis, b = np.meshgrid(np.arange(3), np.arange(3), levels, indexing="ij")
    setup, axis, b = setup.ravel(), axis.ravel(), b.ravel()
    g = slope_matrices(p_true, K)
    y = g[setup, :, axis] * b[:, None] + rng.normal(0, 3, (b.size, 3)) + rng.normal(0, 50, (9, 3))[setup * 3 + axis]
    lm = level_means(setup, axis, b, np.zeros((b.size, 3), dtype=np.int64))
    sl = line_fits(setup * 3 + axis, b, y, 3)
    w = np.sqrt(sl.sbb)[None]
    p_fast, _n, conv = gauss_newton(sl.g[None], w, K, p_true[None].copy())
    assert conv[0] and lm.b.size == b.size

    def resid(q):
        pp, c = q[:15], q[15:].reshape(9, 3)
        gg = slope_matrices(pp, K)
        return (y - c[setup * 3 + axis] - gg[setup, :, axis] * b[:, None]).ravel()

    x0 = np.concatenate([p_true, np.zeros(27)])
    sol = least_squares(resid, x0, x_scale=np.concatenate([p_true[:3], np.full(12, 1e-3), np.full(27, 10.0)]),
                        xtol=1e-15, ftol=1e-15, gtol=1e-15)
    # to the solvers' own stopping rules, not to rounding: gauss_newton stops after a scaled step below
    # xtol = 1e-12 (A relative, angles in rad), scipy at 1e-15, so both lie within about xtol of the one
    # minimum on any CPU (measured on an AMD EPYC: 7.8e-13 rad, 2e-8 of the angles' sigma of 4e-5 rad,
    # and 6e-15 relative); allowed: 100 xtol for the angles, 1000 xtol relative for A
    xtol = 1e-12
    np.testing.assert_allclose(p_fast[0][:3], sol.x[:3], rtol=1000 * xtol)
    np.testing.assert_allclose(p_fast[0][3:], sol.x[3:15], atol=100 * xtol)


def test_gauss_newton_recovers_exact_slopes_from_the_linear_start():
    from fluxcal.ground.fit import _start

    rng = np.random.default_rng(11)
    p = _params(rng, 0.01)
    g = slope_matrices(p, K)[None]
    w = np.ones_like(g) * 1e3
    p0 = _start(g, w, K)
    est, n_iter, conv = gauss_newton(g, w, K, p0)
    assert conv[0] and n_iter[0] < 10
    np.testing.assert_allclose(est[0, :3], p[:3], rtol=1e-12)
    np.testing.assert_allclose(est[0, 3:], p[3:], atol=1e-12)
