"""The spin model's numerics (fluxcal.spin.model): frames, the harmonic bins, the spin phase."""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.errors import InputError
from fluxcal.spin import apply_spin, correct_spin, despin, harmonic_bins, k_matrix, spin_frame, unwrap_phase


def _phase(n: int, period_s: float, rate_Hz: float = 1.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = (np.arange(n) + 0.2 * rng.uniform(-1, 1, n)) / rate_Hz
    return t, 2 * np.pi * t / period_s + 0.3


def test_spin_frame_matches_the_contract_formulae_and_despin_inverts_it():
    rng = np.random.default_rng(1)
    b = rng.normal(size=(50, 3))
    ph = rng.uniform(0, 20, 50)
    s = spin_frame(b, ph)
    np.testing.assert_allclose(s[:, 0], np.cos(ph) * b[:, 0] + np.sin(ph) * b[:, 1], rtol=0, atol=1e-14)
    np.testing.assert_allclose(s[:, 1], -np.sin(ph) * b[:, 0] + np.cos(ph) * b[:, 1], rtol=0, atol=1e-14)
    np.testing.assert_array_equal(s[:, 2], b[:, 2])
    np.testing.assert_allclose(despin(s, ph), b, rtol=0, atol=1e-13)


def test_correct_inverts_apply():
    rng = np.random.default_rng(2)
    s = rng.normal(size=(40, 3)) * 5
    k = k_matrix(0.01, 1.02, -0.004, 0.006)
    o = np.array([0.5, -1.2, 2.0])
    m = apply_spin(s, k, o)
    np.testing.assert_allclose(m[:, 0], s[:, 0] + 0.5, atol=1e-13)
    np.testing.assert_allclose(correct_spin(m, k, o), s, rtol=0, atol=1e-12)


def test_the_spin_tones_are_the_complex_gains_for_a_constant_field():
    """X = W̄, Y = (k_yx + i k_yy) X, Z = (k_zx + i k_zy) X, DC = (O_x, O_y, O_z + B_Z): exact, any sampling."""
    t, ph = _phase(3000, 7.3)
    b = np.tile([3.0, -4.0, 1.5], (t.size, 1))
    k = k_matrix(0.02, 0.97, 0.011, -0.008)
    o = np.array([1.0, -2.0, 0.5])
    hb = harmonic_bins(t, ph, apply_spin(spin_frame(b, ph), k, o))
    x, y, z = hb.tone.T
    np.testing.assert_allclose(x, 3.0 + 4.0j, rtol=0, atol=1e-10)
    np.testing.assert_allclose(y / x, 0.02 + 0.97j, rtol=0, atol=1e-10)
    np.testing.assert_allclose(z / x, 0.011 - 0.008j, rtol=0, atol=1e-10)
    np.testing.assert_allclose(hb.dc, np.tile([1.0, -2.0, 2.0], (hb.dc.shape[0], 1)), rtol=0, atol=1e-10)


def test_a_field_that_changes_linearly_within_a_bin_is_modelled():
    t, ph = _phase(2000, 12.0)
    b = np.column_stack([3 + 0.05 * t, -4 + 0.02 * t, np.ones_like(t)])
    hb = harmonic_bins(t, ph, spin_frame(b, ph))
    want = (3 + 0.05 * hb.t_s) - 1j * (-4 + 0.02 * hb.t_s)
    np.testing.assert_allclose(hb.tone[:, 0], want, rtol=0, atol=1e-9)
    np.testing.assert_allclose(hb.dc[:, :2], 0.0, atol=1e-9)


def test_bins_hold_whole_spins_and_enough_samples():
    t, ph = _phase(600, 3.0)
    hb = harmonic_bins(t, ph, np.zeros((t.size, 3)))
    assert hb.spins_per_bin == 4 and hb.n.min() >= 12


@pytest.mark.parametrize("wrapped", [True, False])
def test_unwrap_gives_the_same_phase_wrapped_or_not_and_across_a_gap(wrapped):
    t, ph = _phase(2000, 9.0)
    keep = np.ones(t.size, bool)
    keep[500:640] = False          # a gap of 140 s, 15.6 spins
    t, ph = t[keep], ph[keep]
    deg = np.rad2deg(ph)
    got, rate = unwrap_phase(t, np.mod(deg, 360.0) if wrapped else deg)
    np.testing.assert_allclose(got, ph, rtol=0, atol=1e-9)
    assert rate == pytest.approx(40.0, rel=1e-9)


def test_a_phase_that_goes_backwards_is_refused_with_its_row():
    t, ph = _phase(200, 9.0)
    deg = np.mod(np.rad2deg(ph), 360)
    deg[50] = deg[49] - 5.0
    with pytest.raises(InputError, match=r"line 52, column 'spin_phase_deg'.*goes backwards"):
        unwrap_phase(t, deg)


def test_a_phase_that_does_not_grow_is_refused():
    t = np.arange(100.0)
    with pytest.raises(InputError, match="grows with time"):
        unwrap_phase(t, np.full(100, 12.0))
    with pytest.raises(InputError, match="grows with time"):
        unwrap_phase(t, np.mod(-10.0 * t, 360))
