"""Zero offsets by least squares over orientations (section 2.2 of the seed paper): design,
identifiability, exact recovery, the average-of-four special case, honest sigmas."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fluxcal.errors import IdentifiabilityError, InputError
from fluxcal.geometry import c_epsilon, is_rotation
from fluxcal.offsets import (
    assign_blocks,
    design_matrix,
    fig4_orientations,
    fit_offsets,
    flip_orientations,
    null_combinations,
    param_names,
    rot180,
)
from fluxcal.offsets.model import orientation_array
from fluxcal.profile import load_profile
from fluxcal.simulate.shield import simulate_shield
from tests.strategies_offsets import field3, rotations

PROFILE = load_profile("selene-lmag")
CEPS = c_epsilon(np.radians([0.328, -0.035, -0.377]), np.radians([0.481, 0.324, -0.041]))


def _exact(ors, off, res, slope=(0.0, 0.0, 0.0), temps=(-30.0, 0.0, 30.0), c_eps=None, ref=20.0):
    """Noise-free block readings: every orientation at every temperature, 2 samples per block."""
    names = list(ors)
    o, t, blk = [], [], []
    for ti, tt in enumerate(temps):
        for k, n in enumerate(names):
            for _ in range(2):
                o.append(ors[n])
                t.append(tt)
                blk.append(ti * len(names) + k)
    o = np.array(o)
    t = np.array(t)
    c = np.eye(3) if c_eps is None else c_eps
    y = np.einsum("ij,njk,k->ni", c, o, res) + off + np.outer(t - ref, slope)
    return y, o, t, np.array(blk)


def test_fig4_orientations_are_proper_rotations_that_reverse_the_axis():
    for axis in "xyz":
        ors = fig4_orientations(axis)
        assert len(ors) == 4
        k = "xyz".index(axis)
        for m in ors.values():
            assert is_rotation(m)
        # the axis reads +b and -b in each setup's 0/180 pair
        e = np.zeros(3)
        e[k] = 1.0
        vals = [(m @ e)[k] for m in ors.values()]
        assert sorted(vals) == [-1.0, -1.0, 1.0, 1.0]
    assert len(flip_orientations()) == 12
    np.testing.assert_array_equal(rot180("z"), np.diag([-1.0, -1.0, 1.0]))


def test_design_columns_follow_the_sign_convention():
    """A M = Cε O b_res + b_off + s (T − T_ref): columns in PARAM_NAMES order."""
    o = np.array([rot180("x")])
    x = design_matrix(o, [30.0], CEPS, reference_C=20.0)
    np.testing.assert_allclose(x[0, :, :3], np.eye(3))
    np.testing.assert_allclose(x[0, :, 3:6], CEPS @ rot180("x"))
    np.testing.assert_allclose(x[0, :, 6:], 10.0 * np.eye(3))
    assert param_names((True, False, True))[-2:] == ("slope_x_nT_per_C", "slope_z_nT_per_C")
    assert design_matrix(o, [30.0], slope_axes=None).shape == (1, 3, 6)


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_least_squares_is_the_papers_average_of_four_readings(axis):
    """Fig. 4: with 0/180-degree flips in two setups the LS offset of the flipped axis equals the
    mean of the four readings (the residual field cancels), exactly, noise or not."""
    rng = np.random.default_rng(5)
    ors = fig4_orientations(axis)
    k = "xyz".index(axis)
    y, o, t, blk = _exact(ors, np.array([0.1, -0.5, -1.8]), np.array([0.8, -0.4, 1.2]), temps=(20.0,))
    y = y + 0.05 * rng.standard_normal(y.shape)
    fit = fit_offsets(y, o, t, blk, slope_axes=None)
    assert fit.offset_nT[k] == pytest.approx(y[:, k].mean(), abs=1e-12)


@given(st.lists(rotations, min_size=3, max_size=5), field3, field3, field3)
@settings(max_examples=40)
def test_exact_recovery_for_any_separating_orientations(rots, off, res, slope):
    """Noise-free data from arbitrary rotations are reproduced exactly (offset in sensor frame)."""
    ors = {f"o{i}": r for i, r in enumerate(rots)}
    y, o, t, blk = _exact(ors, off, res, slope / 100, c_eps=CEPS)
    x = design_matrix(o, t, CEPS).reshape(-1, 9)
    if null_combinations(x, param_names()):
        with pytest.raises(IdentifiabilityError):
            fit_offsets(y, o, t, blk, c_eps=CEPS)
        return
    fit = fit_offsets(y, o, t, blk, c_eps=CEPS)
    np.testing.assert_allclose(fit.offset_nT, off, atol=1e-7)
    np.testing.assert_allclose(fit.residual_field_nT, res, atol=1e-7)
    np.testing.assert_allclose(fit.slope_nT_per_C, slope / 100, atol=1e-9)


@given(rotations, field3, field3)
@settings(max_examples=30)
def test_turning_the_shield_frame_turns_only_the_residual_field(q, off, res):
    """O -> O Qᵀ with b_res -> Q b_res describes the same physics: same offsets, turned field."""
    ors = fig4_orientations("z")
    y, o, t, blk = _exact(ors, off, res)
    f1 = fit_offsets(y, o, t, blk)
    f2 = fit_offsets(y, o @ q.T, t, blk)
    np.testing.assert_allclose(f2.offset_nT, f1.offset_nT, atol=1e-8)
    np.testing.assert_allclose(f2.residual_field_nT, q @ f1.residual_field_nT, atol=1e-8)


def test_strongly_skewed_c_eps_keeps_the_offset_in_the_sensor_frame():
    """With a 5-degree skew the offset is still the axis-reading offset (no Cε⁻¹ applied)."""
    ce = c_epsilon(np.radians([5.0, -3.0, 2.0]), np.radians([4.0, -2.0, 3.0]))
    off, res = np.array([0.3, -0.5, -1.7]), np.array([2.0, -1.0, 0.5])
    y, o, t, blk = _exact(flip_orientations(), off, res, c_eps=ce)
    fit = fit_offsets(y, o, t, blk, c_eps=ce)
    np.testing.assert_allclose(fit.offset_nT, off, atol=1e-9)
    wrong = fit_offsets(y, o, t, blk)           # ignoring Cε leaks the residual field into the offset
    assert np.max(np.abs(wrong.offset_nT - off)) > 1e-3


@pytest.mark.parametrize(("names", "expected"), [
    (["I"], ["offset_x_nT - residual_x_nT", "offset_y_nT - residual_y_nT", "offset_z_nT - residual_z_nT"]),
    (["I", "flip_x"], ["offset_x_nT - residual_x_nT"]),
    (["I", "flip_z"], ["offset_z_nT - residual_z_nT"]),
    (["I", "flip_x", "flip_y"], []),
])
def test_identifiability_names_the_undetermined_combination(names, expected):
    table = {"I": np.eye(3), "flip_x": rot180("x"), "flip_y": rot180("y"), "flip_z": rot180("z")}
    o = orientation_array(names, table)
    x = design_matrix(o, np.zeros(len(names)), slope_axes=None).reshape(-1, 6)
    assert null_combinations(x, param_names(None)) == expected
    y, oo, t, blk = _exact({n: table[n] for n in names}, np.zeros(3), np.ones(3), temps=(0.0, 10.0))
    if expected:
        with pytest.raises(IdentifiabilityError) as exc:
            fit_offsets(y, oo, t, blk, slope_axes=None, context="c.toml: range 0")
        msg = str(exc.value)
        assert "cannot separate the offset from the shield's residual field" in msg
        assert expected[0] in msg and exc.value.combinations == expected
        assert "\n" not in msg


def test_slope_confounded_with_offset_or_orientation_is_refused():
    ors = fig4_orientations("z")
    y, o, t, blk = _exact(ors, np.zeros(3), np.ones(3), temps=(20.0,))
    with pytest.raises(IdentifiabilityError, match="temperature slopes") as exc:
        fit_offsets(y, o, t, blk)
    assert any("slope_z_nT_per_C" in c for c in exc.value.combinations)
    # temperature tied to orientation: 0-degree readings cold, 180-degree readings warm
    ors2 = {"I": np.eye(3), "fx": rot180("x"), "fy": rot180("y")}
    y, o, t, blk = _exact(ors2, np.zeros(3), np.ones(3), temps=(0.0,))
    t = np.where(np.all(o == np.eye(3), axis=(1, 2)), -30.0, 30.0)
    with pytest.raises(IdentifiabilityError) as exc:
        fit_offsets(y, o, t, blk)
    assert any("slope" in c and "residual" in c for c in exc.value.combinations)


def test_too_few_blocks_to_estimate_noise():
    ors = {"I": np.eye(3), "fx": rot180("x"), "fy": rot180("y")}
    y, o, t, blk = _exact(ors, np.zeros(3), np.ones(3), temps=(0.0,))
    t = np.array([0.0, 0.0, 10.0, 10.0, 20.0, 20.0])     # one orientation per temperature: 9 equations, 9 unknowns
    with pytest.raises(InputError, match="blocks"):
        fit_offsets(y, o, t, blk)


def test_assign_blocks_recovers_the_simulated_blocks_and_honours_labels():
    data, _ = simulate_shield(PROFILE, ranges=(0,), orientations=fig4_orientations("z"), seed=2)
    b = assign_blocks(data.orientation, data.temperature_C)
    np.testing.assert_array_equal(b, data.block)
    lab = assign_blocks(["a", "a", "b", "b"], [0, 5, 0, 5], labels=["1", "1", "1", "2"])
    np.testing.assert_array_equal(lab, [0, 0, 1, 2])


def test_table7_flips_recovered_within_three_sigma_all_ranges():
    """Must show: Table 7 offsets and the residual field recovered within 3 sigma (ranges 0-2)."""
    data, truth = simulate_shield(PROFILE, seed=11)
    for r in (0, 1, 2):
        s = data.range == r
        fit = fit_offsets(data.digits[s] * truth.sensitivity[r], orientation_array(data.orientation[s],
                          data.orientations), data.temperature_C[s], data.block[s], c_eps=truth.c_eps)
        assert np.all(np.abs(fit.offset_nT - truth.offset_nT[r]) < 3 * fit.offset_sigma_nT)
        assert np.all(np.abs(fit.residual_field_nT - truth.residual_field_nT[r]) < 3 * fit.residual_field_sigma_nT)
        assert fit.status == "ok"
        assert np.all(fit.correlation_inflation > 5)      # the simulated readings are correlated in blocks


@pytest.mark.slow
def test_sigmas_are_honest_over_seeded_monte_carlo():
    """Pulls of offsets, residual field and slopes have unit spread (t with ~29 dof: 1.036) over
    600 seeded runs of the paper's four-orientation design with correlated block noise."""
    rng = np.random.default_rng(20261212)
    pulls = []
    for _ in range(600):
        data, truth = simulate_shield(PROFILE, ranges=(0,), orientations=fig4_orientations("z"),
                                      samples_per_block=4, slopes_nT_per_C=(0.0, 0.01, -0.005), seed=rng)
        fit = fit_offsets(data.digits * truth.sensitivity[0], orientation_array(data.orientation, data.orientations),
                          data.temperature_C, data.block, c_eps=truth.c_eps)
        est = np.r_[fit.offset_nT, fit.residual_field_nT, fit.slope_nT_per_C]
        true = np.r_[truth.offset_nT[0], truth.residual_field_nT[0], truth.slope_nT_per_C[0]]
        pulls.append((est - true) / np.sqrt(np.diag(fit.covariance)))
    pulls = np.array(pulls)
    spread = pulls.std(axis=0)
    # MC error of a std from 600 runs is ~0.03; allow 4 of them around 1.036
    assert np.all(np.abs(spread - 1.036) < 0.12), spread
    assert np.all(np.abs(pulls.mean(axis=0)) < 0.15)
    inside = np.mean(np.abs(pulls) < 3.0)
    assert inside > 0.99


def test_decoupled_axis_equals_ordinary_least_squares_exactly():
    """Exact cross-check: with Cε = I the z axis of the Fig. 4 (z) design is its own OLS problem
    (offset, residual_z, slope on block means); sigma, dof and p-value must be the textbook ones."""
    from scipy import stats

    data, truth = simulate_shield(PROFILE, ranges=(0,), orientations=fig4_orientations("z"), seed=8,
                                  samples_per_block=5)
    y = data.digits * truth.sensitivity[0]
    o = orientation_array(data.orientation, data.orientations)
    fit = fit_offsets(y, o, data.temperature_C, data.block, reference_C=20.0)
    nb = fit.n_blocks
    yb = np.array([y[data.block == b, 2].mean() for b in range(nb)])
    tb = np.array([data.temperature_C[data.block == b].mean() for b in range(nb)])
    sign = np.array([o[data.block == b][0][2, 2] for b in range(nb)])
    x = np.stack([np.ones(nb), sign, tb - 20.0], axis=1)
    coef, rss, _, _ = np.linalg.lstsq(x, yb, rcond=None)
    s2 = float(rss[0]) / (nb - 3)
    cov = s2 * np.linalg.inv(x.T @ x)
    assert fit.offset_nT[2] == pytest.approx(coef[0], abs=1e-10)
    assert fit.residual_field_nT[2] == pytest.approx(coef[1], abs=1e-10)
    assert fit.slope_nT_per_C[2] == pytest.approx(coef[2], abs=1e-12)
    assert fit.slope_sigma[2] == pytest.approx(np.sqrt(cov[2, 2]), rel=1e-9)
    assert fit.slope_dof[2] == pytest.approx(nb - 3, abs=1e-9)
    p = 2 * stats.t.sf(abs(coef[2]) / np.sqrt(cov[2, 2]), nb - 3)
    assert fit.slope_p[2] == pytest.approx(p, rel=1e-7)


def test_library_rejects_nan_shapes_and_non_rotations():
    ors = fig4_orientations("z")
    y, o, t, blk = _exact(ors, np.zeros(3), np.ones(3))
    bad = y.copy()
    bad[3, 1] = np.nan
    with pytest.raises(InputError, match="sample 3"):
        fit_offsets(bad, o, t, blk)
    o2 = o.copy()
    o2[0] = 2 * o2[0]
    with pytest.raises(InputError, match="proper rotation"):
        fit_offsets(y, o2, t, blk)
    with pytest.raises(InputError, match="shapes"):
        fit_offsets(y[:, :2], o, t, blk)
