"""Synthesis kernels of eq. (7): independent cross-checks.

* ppigrf (an established IGRF synthesis code, used only here) with the radius scaled,
  random coefficients up to degree 13: 1e-10 relative;
* the analytic gradient against central finite differences of the field;
* curl and divergence: exact identities of the derivative coefficients (∂i∂j = ∂j∂i,
  ∇² = 0) and, independently, the finite-difference Jacobian;
* the fused numba kernel against the NumPy reference; the design matrix against synthesis.
"""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fluxcal.coils import CoilModel, sh
from fluxcal.errors import InputError
from tests.strategies_coils import random_model, random_points, seeds

ppigrf = pytest.importorskip("ppigrf")

RE_KM = 6371.2  # ppigrf's reference radius


def _write_shc(path, model: CoilModel) -> None:
    N = model.degree
    lines = ["# random test model", f"1 {N} 2 2 1", "2000.0 2010.0"]
    for n in range(1, N + 1):
        for m in range(n + 1):
            g = model.coefficient("g", n, m)
            lines.append(f"{n} {m} {g!r} {g!r}")
            if m > 0:
                h = model.coefficient("h", n, m)
                lines.append(f"{n} {-m} {h!r} {h!r}")
    path.write_text("\n".join(lines) + "\n")


def _sph(points):
    x, y, z = points.T
    r = np.linalg.norm(points, axis=1)
    th = np.arccos(z / r)
    ph = np.arctan2(y, x)
    return r, th, ph


@pytest.mark.parametrize("seed,degree", [(1, 1), (2, 4), (3, 7), (4, 13), (5, 13)])
def test_field_and_potential_match_ppigrf(tmp_path, seed, degree):
    rng = np.random.default_rng(seed)
    model = random_model(rng, degree, radius=2.1)
    pts = random_points(rng, 300, 0.8, 20.0)
    shc = tmp_path / "m.shc"
    _write_shc(shc, model)
    r, th, ph = _sph(pts)
    r_km = r / model.reference_radius_m * RE_KM
    date = dt.datetime(2005, 1, 1)
    Br, Bt, Bp = (a.ravel() for a in ppigrf.igrf_gc(r_km, np.degrees(th), np.degrees(ph), date, coeff_fn=str(shc),
                                                    max_degree=degree))
    # spherical (r, θ, φ) unit vectors -> Cartesian
    st_, ct, sp, cp = np.sin(th), np.cos(th), np.sin(ph), np.cos(ph)
    bx = Br * st_ * cp + Bt * ct * cp - Bp * sp
    by = Br * st_ * sp + Bt * ct * sp + Bp * cp
    bz = Br * ct - Bt * st_
    ref = np.stack([bx, by, bz], axis=1)
    for method in sh.METHODS:
        ours = model.field(pts, method=method)
        err = np.linalg.norm(ours - ref, axis=1) / np.linalg.norm(ref, axis=1)
        assert err.max() < 1e-10, (method, err.max())
    V = ppigrf.ppigrf.igrf_V(r_km, np.degrees(th), np.degrees(ph), date, coeff_fn=str(shc), max_degree=degree).ravel()
    V = V * model.reference_radius_m / RE_KM  # nT km at RE -> nT m at a
    np.testing.assert_allclose(model.potential(pts), V, rtol=1e-10, atol=1e-12 * np.abs(V).max())


@pytest.mark.parametrize("degree", [1, 2, 4, 8, 13, 25])
def test_fast_kernel_matches_numpy_reference(degree):
    rng = np.random.default_rng(degree)
    model = random_model(rng, degree)
    pts = random_points(rng, 500, 0.5, 30.0)
    pts[:5, :2] = 0.0  # on the z axis, where spherical formulas are singular
    pts[5:10, 2] = 0.0
    bf, gf = model.field_and_gradient(pts, method="fast")
    bn, gn = model.field_and_gradient(pts, method="numpy")
    scale_b = np.linalg.norm(bn, axis=1, keepdims=True)
    scale_g = np.linalg.norm(gn, axis=(1, 2), keepdims=True)
    assert np.all(np.abs(bf - bn) <= 1e-12 * scale_b)
    assert np.all(np.abs(gf - gn) <= 1e-12 * scale_g)
    np.testing.assert_allclose(model.field(pts, method="fast"), bf, rtol=0, atol=1e-13 * scale_b.max())
    vf, vn = model.potential(pts, method="fast"), model.potential(pts, method="numpy")
    np.testing.assert_allclose(vf, vn, rtol=1e-12)


@pytest.mark.parametrize("method", sh.METHODS)
@pytest.mark.parametrize("degree", [1, 3, 6, 13])
def test_gradient_matches_finite_differences(method, degree):
    rng = np.random.default_rng(10 + degree)
    model = random_model(rng, degree)
    pts = random_points(rng, 40, 1.5, 12.0)
    _, G = model.field_and_gradient(pts, method=method)
    h = 1e-5
    fd = np.empty_like(G)
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        fd[:, :, j] = (model.field(pts + e, method=method) - model.field(pts - e, method=method)) / (2 * h)
    scale = np.linalg.norm(G, axis=(1, 2))[:, None, None]
    assert np.all(np.abs(G - fd) <= 1e-7 * scale)


def test_field_matches_finite_difference_of_potential():
    rng = np.random.default_rng(7)
    model = random_model(rng, 9)
    pts = random_points(rng, 40, 1.5, 12.0)
    B = model.field(pts)
    h = 1e-5
    fd = np.stack([-(model.potential(pts + h * e) - model.potential(pts - h * e)) / (2 * h) for e in np.eye(3)], 1)
    assert np.all(np.abs(B - fd) <= 1e-7 * np.linalg.norm(B, axis=1, keepdims=True))


@pytest.mark.parametrize("degree", [1, 5, 13])
def test_curl_and_divergence_vanish_exactly_in_coefficient_space(degree):
    """∂_i B_j = ∂_j B_i (curl B = 0) and Σ ∂_i B_i = 0 (div B = 0) as coefficient identities."""
    rng = np.random.default_rng(degree)
    model = random_model(rng, degree)
    c, N = sh.packed_coefficients(model.degrees, model.orders, model.g, model.h)
    d1 = [sh.derivative_coefficients(c, N, i) for i in range(3)]
    d2 = [[sh.derivative_coefficients(d1[i], N + 1, j) for j in range(3)] for i in range(3)]
    scale = np.abs(np.concatenate(d2[0])).max()
    for i in range(3):
        for j in range(3):
            np.testing.assert_allclose(d2[i][j], d2[j][i], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(d2[0][0] + d2[1][1] + d2[2][2], 0.0, atol=1e-12 * scale)


def test_curl_and_divergence_of_finite_difference_jacobian():
    rng = np.random.default_rng(3)
    model = random_model(rng, 8)
    pts = random_points(rng, 30, 1.5, 10.0)
    h = 1e-5
    J = np.stack([(model.field(pts + h * e) - model.field(pts - h * e)) / (2 * h) for e in np.eye(3)], axis=-1)
    scale = np.linalg.norm(J, axis=(1, 2))
    curl = np.stack([J[:, 2, 1] - J[:, 1, 2], J[:, 0, 2] - J[:, 2, 0], J[:, 1, 0] - J[:, 0, 1]], 1)
    assert np.all(np.linalg.norm(curl, axis=1) < 1e-7 * scale)
    assert np.all(np.abs(np.trace(J, axis1=1, axis2=2)) < 1e-7 * scale)
    _, G = model.field_and_gradient(pts)
    np.testing.assert_allclose(G, np.swapaxes(G, 1, 2), atol=1e-14 * scale.max())
    np.testing.assert_allclose(np.trace(G, axis1=1, axis2=2), 0.0, atol=1e-13 * scale.max())


@given(seeds, st.integers(1, 10))
@settings(max_examples=25)
def test_design_matrix_reproduces_synthesis(seed, degree):
    rng = np.random.default_rng(seed)
    model = random_model(rng, degree)
    pts = random_points(rng, 20)
    A = sh.design_matrix(pts, degree, model.reference_radius_m)
    assert A.shape == (20, 3, degree * (degree + 2))
    B = model.field(pts)
    np.testing.assert_allclose(A @ model.parameters(), B, rtol=0, atol=1e-12 * np.abs(B).max())


@given(seeds, st.floats(-np.pi, np.pi))
@settings(max_examples=25)
def test_rotated_model_is_rotated_field(seed, angle):
    """Turning the coil by +angle about +z: B_rot(p) = Rz B(Rzᵀ p)."""
    rng = np.random.default_rng(seed)
    model = random_model(rng, 6)
    pts = random_points(rng, 10)
    c, s = np.cos(angle), np.sin(angle)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    rot = model.rotated_z(angle)
    np.testing.assert_allclose(rot.field(pts), model.field(pts @ Rz) @ Rz.T, rtol=0,
                               atol=1e-12 * np.abs(model.field(pts)).max())


def test_on_axis_values_are_the_limit():
    rng = np.random.default_rng(0)
    model = random_model(rng, 10)
    on = np.array([[0.0, 0.0, 3.0], [0.0, 0.0, -4.0]])
    near = on + np.array([1e-9, 0.0, 0.0])
    np.testing.assert_allclose(model.field(on), model.field(near), rtol=1e-7)
    b, g = model.field_and_gradient(on)
    assert np.all(np.isfinite(b)) and np.all(np.isfinite(g))


def test_high_degree_is_stable():
    """Degree 80 stays finite and fast and numpy agree (the normalised recurrence does not overflow)."""
    rng = np.random.default_rng(80)
    model = random_model(rng, 80, scale=1.0)
    pts = random_points(rng, 20, 2.5, 5.0)
    bf, bn = model.field(pts), model.field(pts, method="numpy")
    assert np.all(np.isfinite(bf))
    np.testing.assert_allclose(bf, bn, rtol=1e-10, atol=1e-12 * np.abs(bn).max())


@pytest.mark.parametrize("method", sh.METHODS)
@pytest.mark.parametrize("bad", [[0.0, 0.0, 0.0], [np.nan, 1.0, 0.0], [np.inf, 0.0, 0.0]])
def test_bad_points_raise(method, bad):
    model = CoilModel.builtin("selene-samc-a")
    with pytest.raises(InputError, match="point 1"):
        model.field([[1.0, 2.0, 3.0], bad], method=method)
    with pytest.raises(InputError):
        model.field_and_gradient([bad], method=method)


def test_bad_shape_raises():
    with pytest.raises(InputError, match="shape"):
        CoilModel.builtin("selene-samc-a").field([1.0, 2.0])
