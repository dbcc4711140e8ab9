"""Identifiability of ground designs: which setups determine all 15 parameters (seed paper section 2.1)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fluxcal import geometry as geo
from fluxcal.errors import IdentifiabilityError
from fluxcal.ground.identifiability import analyze_design, format_combination, require_identifiable
from fluxcal.ground.model import PARAM_NAMES, slope_matrices
from fluxcal.ground.paper import EQ6_SETUPS

K = {k: np.array(v, dtype=float) for k, v in EQ6_SETUPS.items()}


def test_three_paper_setups_determine_everything():
    rep = analyze_design(np.stack([K["1"], K["2"], K["3"]]))
    assert rep.identifiable and rep.rank == 15
    assert rep.condition_number < 10


@pytest.mark.parametrize("pair", list(itertools.combinations("123", 2)))
def test_every_pair_of_paper_setups_leaves_a_rotation_undetermined(pair):
    """The paper's 'two setups are sufficient' does not hold: any pair shares a rotation axis."""
    ks = np.stack([K[p] for p in pair])
    rep = analyze_design(ks)
    assert rep.rank <= 14
    with pytest.raises(IdentifiabilityError) as exc:
        require_identifiable(ks, list(pair), "range 1")
    assert "undetermined combination" in str(exc.value)
    assert exc.value.combinations == rep.combinations


def test_one_setup_determines_only_nine():
    rep = analyze_design(K["1"][None])
    assert rep.rank == 9 and len(rep.combinations) == 6
    # the sensitivities are determined by a single setup (first order: the diagonal)
    assert np.allclose(rep.null_space[:, :3], 0)


def test_named_two_setup_combination_is_an_exact_symmetry():
    """The null direction of setups 1+2 is a common rotation about x: the data do not change at all."""
    ks = np.stack([K["1"], K["2"]])
    rep = analyze_design(ks)
    # the four coefficients are equal in size: format_combination scales the first of the tied
    # ones to +1, so the name holds whatever sign or tie-break the SVD of this BLAS returns
    # (OPENBLAS_CORETYPE=Prescott gives the negated vector)
    assert len(rep.combinations) == 1
    assert rep.combinations[0] == "theta_y − theta_z − varphi_x + varphi_y"
    rng = np.random.default_rng(2)
    p = np.concatenate([[0.009, 0.0093, 0.0091], rng.normal(0, 0.005, 12)])
    from fluxcal.ground.model import angles_from_matrices, matrices

    a, ce, cd = matrices(p)
    u = geo.rotation(0, 0, 0.01)                     # rotation about x (axis of K2 K1ᵀ)
    ce2 = ce @ u
    cd2 = K["1"].T @ u.T @ K["1"] @ cd
    q = np.concatenate([a, *angles_from_matrices(ce2, cd2)])
    np.testing.assert_allclose(slope_matrices(q, ks), slope_matrices(p, ks), rtol=1e-12)
    assert not np.allclose(q, p)
    # ... and the change is along the named direction to first order
    d = (q - p)[3:]
    v = rep.null_space[0][3:]
    assert abs(abs(d @ v) / (np.linalg.norm(d) * np.linalg.norm(v)) - 1) < 1e-3


rotations = st.tuples(*[st.floats(-3.1, 3.1, allow_nan=False)] * 3).map(lambda t: geo.rotation(*t))


@settings(max_examples=30)
@given(rotations, rotations)
def test_any_two_rotations_are_rank_deficient(r1, r2):
    assert analyze_design(np.stack([r1, r2])).rank <= 14


@settings(max_examples=30)
@given(rotations, rotations, rotations)
def test_three_generic_rotations_are_identifiable(r1, r2, r3):
    ks = np.stack([r1, r2, r3])
    axes = []
    for a, b in ((0, 1), (0, 2)):
        r = ks[b] @ ks[a].T
        w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
        axes.append(w / max(np.linalg.norm(w), 1e-300))
    if min(np.linalg.norm(np.cross(*axes)), np.linalg.norm(axes[0]), np.linalg.norm(axes[1])) < 0.05:
        return  # (nearly) shared axes: legitimately degenerate
    rep = analyze_design(ks)
    assert rep.rank == 15


def test_format_combination():
    v = np.zeros(15)
    v[PARAM_NAMES.index("phi_x")] = 2.0
    v[PARAM_NAMES.index("lambda_y")] = -1.0
    assert format_combination(v) == "phi_x − 0.50·lambda_y"
    assert format_combination(-v) == "phi_x − 0.50·lambda_y"


def test_format_combination_ties_are_broken_by_name_order_not_rounding():
    """Equal coefficients up to rounding: the first in name order is scaled to +1, either sign of the vector."""
    v = np.zeros(15)
    i, j = PARAM_NAMES.index("theta_y"), PARAM_NAMES.index("varphi_x")
    v[i], v[j] = 0.5, -0.5 * (1 + 3e-16)            # |v_j| larger by one ulp: still a tie
    for s in (1.0, -1.0):
        assert format_combination(s * v) == "theta_y − varphi_x"
