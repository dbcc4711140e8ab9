"""Unit tests of the coil-signal separation (regression on the current with a polynomial background)."""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.errors import InputError
from fluxcal.inflight import legendre_basis, separate_runs
from fluxcal.simulate.samc import samc_waveform

T, I = samc_waveform(2.6)


def _run(s: np.ndarray, bg: np.ndarray, noise: float, rng: np.random.Generator, extra=None) -> np.ndarray:
    tau = 2 * T / T[-1] - 1
    b = I[:, None] * s[None, :] + legendre_basis(tau, bg.shape[0] - 1) @ bg
    if extra is not None:
        b = b + extra
    return b + rng.normal(0, noise, b.shape) if noise > 0 else b


def test_waveform_is_the_papers() -> None:
    """576 samples, 1 Hz triangle, 10 s flat, 8 s decay; Σ(I/I0)² ≈ 135 'full-amplitude samples'."""
    assert T.size == 576 and T[1] == pytest.approx(1 / 32)
    assert np.abs(I).max() == pytest.approx(2.6, rel=1e-3)
    assert np.all(np.abs(I[T > 10.5]) < 2.6)
    assert np.sum((I / 2.6) ** 2) == pytest.approx(576 / 3 * (10 / 18 + 8 / 18 / 3), rel=0.01)


def test_noise_free_recovery_is_exact() -> None:
    rng = np.random.default_rng(0)
    s = np.array([-0.886, 0.0017, -0.636])
    bg = rng.normal(0, 3, (4, 3))
    b = _run(s, bg, 0.0, rng)
    sig = separate_runs([0], T, I, b, degree=3)
    np.testing.assert_allclose(sig.s[0], s, atol=1e-11)
    np.testing.assert_allclose(sig.background[0], bg, atol=1e-9)


def test_two_runs_and_known_noise_match_explicit_lstsq() -> None:
    rng = np.random.default_rng(1)
    bs = [_run(np.array([1.0, 0.2, -0.5]), rng.normal(0, 5, (3, 3)), 0.1, rng) for _ in range(2)]
    t2 = np.r_[T, T + 100.0]
    sig = separate_runs([0, T.size], t2, np.r_[I, I], np.vstack(bs), degree=2, noise_nT=0.1)
    tau = 2 * T / T[-1] - 1
    x = np.c_[I, legendre_basis(tau, 2)]
    for r in range(2):
        beta = np.linalg.lstsq(x, bs[r], rcond=None)[0]
        np.testing.assert_allclose(sig.s[r], beta[0], rtol=1e-9)
        inv00 = np.linalg.inv(x.T @ x)[0, 0]
        np.testing.assert_allclose(sig.cov[r], 0.01 * inv00 * np.eye(3), rtol=1e-9)
        assert sig.information[r] == pytest.approx(1 / inv00)
    # the background costs little: the triangle is nearly orthogonal to low-degree polynomials
    assert sig.information[0] == pytest.approx(np.sum(I**2), rel=0.01)


def test_estimated_covariance_is_honest_monte_carlo() -> None:
    rng = np.random.default_rng(2)
    n = 300
    s = np.array([0.9, 0.0, -0.6])
    runs = [_run(s, rng.normal(0, 5, (4, 3)), 0.1, rng) for _ in range(n)]
    t = np.concatenate([T + 100 * k for k in range(n)])
    sig = separate_runs(np.arange(n) * T.size, t, np.tile(I, n), np.vstack(runs), degree=3)
    z = (sig.s - s) / np.sqrt(np.diagonal(sig.cov, axis1=1, axis2=2))
    assert np.all(np.abs(z.std(axis=0) - 1) < 0.1)
    assert np.all(np.abs(sig.residual_rms.mean(axis=0) - 0.1) < 0.005)


def test_slow_natural_variation_is_absorbed_but_1hz_power_is_not() -> None:
    """How the natural field limits the separation: a 300 s variation is absorbed by the
    cubic background; a 1 Hz variation coherent with the drive is indistinguishable from the coil."""
    rng = np.random.default_rng(3)
    s = np.array([0.9, 0.0, -0.6])
    slow = 0.5 * np.sin(2 * np.pi * T / 300.0 + 0.3)[:, None] * np.ones(3)
    sig = separate_runs([0], T, I, _run(s, np.zeros((4, 3)), 0.0, rng, extra=slow), degree=3)
    assert np.max(np.abs(sig.s[0] - s)) < 1e-5
    tri = I / 2.6
    coherent = 0.05 * np.r_[tri[:320], tri[320:]][:, None] * np.ones(3)   # 0.05 nT of 1 Hz power, in phase
    sig2 = separate_runs([0], T, I, _run(s, np.zeros((4, 3)), 0.0, rng, extra=coherent), degree=3)
    assert np.max(np.abs(sig2.s[0] - s)) > 0.01                        # a bias of ~0.02 nT/A


def test_bad_runs_are_refused() -> None:
    with pytest.raises(InputError, match="zero current"):
        separate_runs([0], T, np.zeros_like(I), np.zeros((T.size, 3)))
    with pytest.raises(InputError, match="samples"):
        separate_runs([0], T[:4], I[:4], np.zeros((4, 3)), degree=3)
