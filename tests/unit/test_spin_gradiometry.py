"""fluxcal.spin.gradiometry: the convention, exact recovery, honest sigma, what does not fix kappa."""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.simulate.spinner import simulate_spinner
from fluxcal.spin import apply_gradiometry, correct_spin, fit_gradiometry, fit_spin, spin_frame, unwrap_phase


def _two_sensors(n=4000, kappa=0.4, heater=True, seed=0, noise=0.0):
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    ph = 2 * np.pi * t / 9.0
    amb = spin_frame(np.column_stack([3 + np.sin(t / 300), -2 + np.cos(t / 500), 1 + 0 * t]), ph)
    d_o = np.array([0.3, -0.2, 0.5]) + (np.floor(t / 600) % 2)[:, None] * np.array([0.2, 0.4, -0.1]) * heater
    d_i = d_o * (1 + 1 / kappa)          # Δ = D_i − D_o = D_o / κ
    b_o = amb + d_o + noise * rng.standard_normal((n, 3))
    b_i = amb + d_i + noise * rng.standard_normal((n, 3))
    return b_o, b_i, ph, amb


def test_the_convention_removes_the_spacecraft_field():
    b_o, b_i, _, amb = _two_sensors()
    np.testing.assert_allclose(apply_gradiometry(b_o, b_i, 0.4), amb, rtol=0, atol=1e-12)
    np.testing.assert_allclose(apply_gradiometry(b_o, b_i, 0.4 * np.eye(3)), amb, rtol=0, atol=1e-12)


@pytest.mark.parametrize("static", [True, False])
def test_kappa_without_sensor_noise(static):
    """The slow ambient field is the only noise: kappa to its (small) sigma."""
    b_o, b_i, ph, _ = _two_sensors()
    g = fit_gradiometry(b_o, b_i, phase_rad=ph, static=static)
    assert g.determined and float(g.sigma) < 1e-2
    assert abs(float(g.kappa) - 0.4) < 4 * float(g.sigma)


def test_a_static_spacecraft_field_without_removed_offsets_does_not_fix_kappa():
    b_o, b_i, ph, _ = _two_sensors(heater=False, noise=0.01)
    g = fit_gradiometry(b_o, b_i, phase_rad=ph, static=False)
    assert not g.determined and np.isnan(g.kappa) and "kappa" in g.to_dict()["undetermined"]


def test_a_matrix_kappa_needs_three_directions():
    b_o, b_i, ph, _ = _two_sensors(noise=0.01)
    g = fit_gradiometry(b_o, b_i, "matrix", phase_rad=ph)
    assert not g.determined and "fewer than 3 directions" in g.note


def test_simulated_two_sensor_boom_gives_kappa_within_its_sigma():
    zs = []
    for seed in range(6):
        sim = simulate_spinner(hours=2, spin_period_s=10, seed=100 + seed)
        fixed = {}
        for n in ("outboard", "inboard"):
            iv = fit_spin(sim.time, sim.phase_deg, sim.m[n]).intervals[0]
            fixed[n] = correct_spin(sim.m[n], iv.k, iv.offset_nT)
        sec = (sim.time - sim.time[0]).astype(np.int64) * 1e-9
        ph, _ = unwrap_phase(sec, sim.phase_deg)
        g = fit_gradiometry(fixed["outboard"], fixed["inboard"], phase_rad=ph)
        assert g.determined and float(g.sigma) < 0.2
        zs.append((float(g.kappa) - sim.truth["kappa"]) / float(g.sigma))
    assert np.max(np.abs(zs)) < 4.0, zs
