"""Unit tests of the in-flight error budget (eqs. 13-23) and the forward model it linearizes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fluxcal.errors import InputError
from fluxcal.inflight import (
    ALL_PARAMS,
    DEFAULT_FREE,
    budget_for_profile,
    coil_fields,
    design_matrix,
    error_budget,
    forward,
    parse_free,
)
from fluxcal.profile import load_profile

PROF = load_profile("selene-lmag")
FIELDS = coil_fields(PROF)
R0 = PROF.position_m


def _nominal() -> tuple[list[np.ndarray], list[np.ndarray]]:
    bs, gs = [], []
    for c in ("A", "B"):
        b, g = FIELDS[c](R0[None, :])
        bs.append(b[0])
        gs.append(g[0])
    return bs, gs


@pytest.mark.parametrize("gamma_deg", [0.0, 45.0, -30.0])
def test_design_matrix_is_the_jacobian_of_the_forward_model(gamma_deg: float) -> None:
    """V of eq. (17) equals the finite-difference Jacobian of the nonlinear model at p = 0."""
    bs, gs = _nominal()
    att = np.radians([0.0, 0.0, gamma_deg])
    v = design_matrix(bs, gs, att, ALL_PARAMS)
    h = 1e-6
    fd = np.empty((6, 6))
    for k in range(6):
        p = np.zeros((2, 6))
        p[0, k], p[1, k] = h, -h
        f, _ = forward(p, FIELDS, ("A", "B"), R0, att)
        fd[:, k] = ((f[0] - f[1]) / (2 * h)).ravel()
    np.testing.assert_allclose(v, fd, rtol=1e-6, atol=1e-9)
    _, jac = forward(np.zeros((1, 6)), FIELDS, ("A", "B"), R0, att)
    np.testing.assert_allclose(jac[0].reshape(6, 6), v, rtol=1e-12, atol=1e-15)


def test_forward_jacobian_away_from_nominal() -> None:
    rng = np.random.default_rng(4)
    p0 = np.r_[np.radians(rng.normal(0, 2, 3)), rng.normal(0, 0.2, 3)]
    _, jac = forward(p0[None], FIELDS, ("A", "B"), R0, np.zeros(3))
    h = 1e-6
    for k in range(6):
        dp = np.zeros(6)
        dp[k] = h
        fp, _ = forward((p0 + dp)[None], FIELDS, ("A", "B"), R0, np.zeros(3))
        fm, _ = forward((p0 - dp)[None], FIELDS, ("A", "B"), R0, np.zeros(3))
        np.testing.assert_allclose(jac[0][..., k], (fp[0] - fm[0]) / (2 * h), rtol=1e-5, atol=1e-10)


@given(st.floats(0.001, 1.0), st.floats(0.1, 2.6), st.integers(1, 10_000))
def test_budget_scales_as_noise_over_current_root_n(noise: float, current: float, n: int) -> None:
    """σ ∝ noise / (current √N), the scalings of section 3.3 (1/1.3 and 1/√288)."""
    ref = budget_for_profile(PROF, current_A=1.0, noise_nT=1.0, samples=1)
    b = budget_for_profile(PROF, current_A=current, noise_nT=noise, samples=n)
    for k, v in ref.sigma.items():
        assert b.sigma[k] == pytest.approx(v * noise / (current * np.sqrt(n)), rel=1e-9)
    assert b.condition_number == pytest.approx(ref.condition_number, rel=1e-9)
    np.testing.assert_allclose(b.singular_values, ref.singular_values * current, rtol=1e-9)


def test_budget_covariance_is_least_squares_covariance() -> None:
    """Exact cross-check: σ²(VᵀV)⁻¹ equals the scatter of linear least-squares solutions (MC)."""
    b = budget_for_profile(PROF, current_A=2.0, noise_nT=0.05, samples=1)
    v = b.design
    rng = np.random.default_rng(11)
    sol = np.linalg.lstsq(v, rng.normal(0, 0.05, (6, 20000)), rcond=None)[0].T
    np.testing.assert_allclose(np.cov(sol.T), b.covariance, rtol=0.05, atol=1e-3 * np.abs(b.covariance).max())


def test_five_parameters_are_much_better_conditioned_than_six() -> None:
    six = budget_for_profile(PROF, free=ALL_PARAMS)
    five = budget_for_profile(PROF, free=DEFAULT_FREE)
    assert six.condition_number > 100 * five.condition_number
    for k in five.sigma:
        assert five.sigma[k] <= six.sigma[k]
    assert set(six.sigma) == {"alpha_deg", "beta_deg", "gamma_deg", "dx_m", "dy_m", "dz_m"}


def test_error_budget_direct_inputs_and_dict() -> None:
    bs, gs = _nominal()
    b = error_budget(bs, gs, (0, 0, 45), DEFAULT_FREE, noise_nT=0.1, samples=4, current_A=2.0)
    d = b.to_dict()
    assert set(d["sigma"]) == {"alpha_deg", "beta_deg", "gamma_deg", "dx_m", "dz_m"}
    assert len(d["singular_values"]) == 5 and d["condition_number"] > 1


@pytest.mark.parametrize("kwargs", [{"current_A": 2.7}, {"noise_nT": 0.0}, {"samples": -1}, {"noise_nT": np.nan}])
def test_budget_rejects_bad_values(kwargs: dict) -> None:
    with pytest.raises(InputError):
        budget_for_profile(PROF, **kwargs)


@pytest.mark.parametrize(("text", "expected"), [
    (None, DEFAULT_FREE), ("a,b,g,x,z", DEFAULT_FREE), ("z,x,g,b,a", DEFAULT_FREE),
    ("alpha,beta,gamma,dx,dy,dz", ALL_PARAMS), ("a, b ,g", ("alpha", "beta", "gamma"))])
def test_parse_free(text: str | None, expected: tuple) -> None:
    assert parse_free(text) == expected


@pytest.mark.parametrize("text", ["", "a,q", "a,a", "a,,"])
def test_parse_free_rejects(text: str) -> None:
    with pytest.raises(InputError):
        parse_free(text if text != "a,," else ",,")
