"""Gauss-coefficient fit of a turntable map, the map simulator and the Biot–Savart loops."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fluxcal.coils import CoilModel
from fluxcal.coils.fit import fit_coil_model, pair_differences, truncation_study
from fluxcal.coils.loops import MU0, loop_field, samc_loop_coil
from fluxcal.coils.turntable import CoilMap, rz
from fluxcal.errors import IdentifiabilityError, InputError
from fluxcal.simulate.coilmap import simulate_coil_map
from tests.strategies_coils import random_model, seeds

TABLE9_A = CoilModel.builtin("selene-samc-a")


def test_fit_back_table9_within_three_sigma():
    """Table 9 SAM-C(A) as truth, the Fig. 7 map: every coefficient within its 3 sigma."""
    sim = simulate_coil_map("selene-samc-a", seed=11)
    fit = fit_coil_model(sim.map, 4)
    z = (fit.estimates - TABLE9_A.parameters()) / fit.sigma
    assert np.all(np.abs(z) < 3), z
    assert fit.status == "ok" and fit.dof == 3 * 288 // 2 - 24
    assert fit.model.current_A == 2.0 and fit.model.reference_radius_m == 2.1
    np.testing.assert_allclose(fit.model.g_sigma[0], fit.sigma[0])


@pytest.mark.parametrize("noise_known", [False, True])
def test_monte_carlo_sigmas_are_honest(noise_known):
    """Seeded Monte Carlo: standardised errors have unit spread and Gaussian coverage."""
    q_true = TABLE9_A.parameters()
    zs = []
    for seed in range(120):
        sim = simulate_coil_map(TABLE9_A, seed=1000 + seed, noise_nT=0.1)
        fit = fit_coil_model(sim.map, 4, noise_nT=0.1 if noise_known else None)
        zs.append((fit.estimates - q_true) / fit.sigma)
    z = np.concatenate(zs)
    assert 0.93 < z.std() < 1.07
    assert abs(z.mean()) < 0.06
    assert 0.65 < np.mean(np.abs(z) < 1) < 0.71
    assert 0.935 < np.mean(np.abs(z) < 2) < 0.965


def test_ambient_and_offsets_cancel_exactly():
    sim = simulate_coil_map("selene-samc-b", seed=2, noise_nT=0.0, ambient_nT=(3000.0, -2000.0, 40000.0),
                            ambient_drift_nT=50.0, offset_sigma_nT=100.0)
    fit = fit_coil_model(sim.map, 4, noise_nT=1.0)
    np.testing.assert_allclose(fit.estimates, sim.truth.parameters(), atol=1e-8)
    assert fit.rms_residual_nT < 1e-8


def test_unequal_currents_and_reference_current():
    """Currents +2/-1 A: the group-centred slope still cancels ambient; coefficients refer to max |I|."""
    sim = simulate_coil_map("selene-samc-a", seed=3, currents=(2.0, -1.0, 0.5), noise_nT=0.0)
    fit = fit_coil_model(sim.map, 4, noise_nT=1.0)
    np.testing.assert_allclose(fit.estimates, TABLE9_A.parameters(), atol=1e-8)
    sim1 = simulate_coil_map("selene-samc-a", seed=3, currents=(1.0, -1.0), noise_nT=0.0)
    fit1 = fit_coil_model(sim1.map, 4, noise_nT=1.0)
    assert fit1.model.current_A == 1.0
    np.testing.assert_allclose(fit1.estimates, TABLE9_A.parameters() / 2, atol=1e-8)


def test_turntable_convention():
    """Turning the coil by +90 deg brings its +x side to lab +y: a lab magnetometer on +y sees R B(Rᵀ p)."""
    sim = simulate_coil_map("selene-samc-a", seed=0, angles_deg=[90.0], noise_nT=0.0, offset_sigma_nT=0.0,
                            ambient_drift_nT=0.0, ambient_nT=(0, 0, 0), positions={"y": [0.0, 3.0, 0.0]})
    b = sim.map.b_nT[sim.map.current_A > 0][0]
    bx_coil = TABLE9_A.field([3.0, 0.0, 0.0])
    np.testing.assert_allclose(b, [-bx_coil[1], bx_coil[0], bx_coil[2]], atol=1e-12)
    np.testing.assert_allclose(sim.map.coil_positions()[0], [3.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(rz(np.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-15)


def test_pair_differences_are_the_coil_field():
    sim = simulate_coil_map("selene-samc-a", seed=4, noise_nT=0.0)
    labels, angles, b, _ = pair_differences(sim.map)
    for lab, ang, bb in zip(labels[:5], angles[:5], b[:5]):
        R = rz(np.radians(ang))
        np.testing.assert_allclose(bb, R @ TABLE9_A.field(R.T @ sim.map.positions[lab]), atol=1e-9)


def test_map_file_round_trip(tmp_path):
    sim = simulate_coil_map("loops-b", seed=5)
    files = sim.write(tmp_path / "sim")
    back = CoilMap.from_toml(files["map"])
    np.testing.assert_array_equal(back.b_nT, sim.map.b_nT)
    np.testing.assert_array_equal(back.turntable_deg, sim.map.turntable_deg)
    assert list(back.positions) == [str(i) for i in range(1, 13)]
    np.testing.assert_array_equal(back.positions["7"], [1.3225, -1.3375, -1.059])
    assert (tmp_path / "sim" / "truth.json").exists()


def test_fit_model_file_round_trip(tmp_path):
    sim = simulate_coil_map("selene-samc-a", seed=6)
    fit = fit_coil_model(sim.map, 3)
    fit.model.to_toml(tmp_path / "m.toml")
    back = CoilModel.from_toml(tmp_path / "m.toml")
    np.testing.assert_array_equal(back.g_sigma, fit.model.g_sigma)
    np.testing.assert_array_equal(back.g, fit.model.g)


def test_rank_deficient_geometry_is_refused():
    """Magnetometers only on the x axis at one angle pair cannot fix the sectoral sine terms."""
    sim = simulate_coil_map("selene-samc-a", seed=7, angles_deg=[0.0, 180.0],
                            positions={"1": [1.2, 0, 0], "2": [1.6, 0, 0], "3": [2.0, 0, 0], "4": [3.0, 0, 0]})
    with pytest.raises(IdentifiabilityError, match="undetermined combination"):
        fit_coil_model(sim.map, 2)


def test_too_few_data():
    sim = simulate_coil_map("selene-samc-a", seed=8, angles_deg=[0.0], positions={"1": [1.2, 0.5, 0.3]})
    with pytest.raises(InputError, match="at least 8 independent data"):
        fit_coil_model(sim.map, 2)


def test_loop_field_on_axis_and_polygon():
    a, current = 0.3, 2.0
    z = np.array([0.1, 0.7, -2.0])
    b = loop_field(np.stack([0 * z, 0 * z, z], 1), [0, 0, 0], [0, 0, 1], a, current)
    np.testing.assert_allclose(b[:, 2], 1e9 * MU0 * current * a**2 / (2 * (a**2 + z**2) ** 1.5), rtol=1e-12)
    np.testing.assert_allclose(b[:, :2], 0.0, atol=1e-12)
    t = np.linspace(0, 2 * np.pi, 4001)
    ring = np.stack([a * np.cos(t), a * np.sin(t), 0 * t], 1)
    dl, mid = np.diff(ring, axis=0), 0.5 * (ring[1:] + ring[:-1])
    pts = np.array([[0.5, 0.2, 0.3], [1.0, -1.0, 0.5], [0.1, 0.05, -0.2]])
    for p, bb in zip(pts, loop_field(pts, [0, 0, 0], [0, 0, 1], a, current)):
        r = p - mid
        poly = 1e9 * MU0 * current / (4 * np.pi) * np.sum(np.cross(dl, r) / np.linalg.norm(r, axis=1)[:, None] ** 3, 0)
        np.testing.assert_allclose(bb, poly, rtol=1e-5)


def test_loop_coil_far_field_is_table9_dipole():
    coil = samc_loop_coil("A")
    dip = TABLE9_A.truncated(1)
    p = np.array([[300.0, 40.0, -100.0], [-50.0, 200.0, 250.0]])
    np.testing.assert_allclose(coil.field(p), dip.field(p), rtol=2e-3, atol=1e-3 * np.abs(dip.field(p)).max())
    c90 = coil.rotated_z(np.pi / 2)
    q = np.array([1.0, 2.0, 0.5])
    R = rz(np.pi / 2)
    np.testing.assert_allclose(c90.field(q), R @ coil.field(R.T @ q), rtol=1e-12)


def test_truncation_study_decreases_for_a_physical_coil():
    sim = simulate_coil_map("loops-a", seed=9, noise_nT=0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rows = truncation_study(sim.map, range(1, 7), truth=sim.truth)
    by = {(r["degree"], r["magnetometer"]): r for r in rows}
    for mag in "1234":
        assert by[(1, mag)]["rms_misfit_percent"] > 0.3
        assert by[(6, mag)]["rms_truth_misfit_percent"] < by[(1, mag)]["rms_truth_misfit_percent"] / 50
        assert by[(4, mag)]["max_misfit_percent"] < 3.0  # the paper's "better than 3%" at degree 4


@given(seeds, st.integers(1, 5))
@settings(max_examples=15)
def test_noise_free_map_of_any_model_is_recovered(seed, degree):
    """Property: the Fig. 7 geometry determines every coefficient up to degree 5 exactly."""
    rng = np.random.default_rng(seed)
    truth = random_model(rng, degree, scale=200.0)
    sim = simulate_coil_map(truth, seed=seed, noise_nT=0.0)
    fit = fit_coil_model(sim.map, degree, noise_nT=1.0)
    np.testing.assert_allclose(fit.estimates, truth.parameters(), atol=1e-8 * np.abs(truth.parameters()).max())
