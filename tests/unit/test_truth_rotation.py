"""The simulators' true rotation (numpy row operations) against SciPy's Euler rotations and eq. (12)'s factors.

``rotation_truth`` must stay independent of :mod:`fluxcal.geometry` (the code under test of the round
trips), so it is checked against two other constructions: SciPy's intrinsic active ``"ZYX"`` rotation
transposed, and the product of the three elementary matrices of eq. (12) written out here.  The
tolerance is a few ulps of entries of magnitude <= 1 after three rotations (each entry a sum of at most
four products of sines and cosines): 1e-15.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fluxcal.simulate import rotation_truth

TOL = 1e-15


def _elementary(axis: int, t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    if axis == 1:
        return np.array([[1, 0, 0], [0, c, s], [0, -s, c]])
    if axis == 2:
        return np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])
    return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])


def test_equals_scipy_zyx_transposed_over_the_whole_domain():
    rng = np.random.default_rng(11)
    a = np.column_stack([rng.uniform(-np.pi, np.pi, 20_000), rng.uniform(-np.pi / 2, np.pi / 2, 20_000),
                         rng.uniform(-np.pi, np.pi, 20_000)])
    a[:4] = [[0, 0, 0], [np.pi, 0, 0], [0, np.pi / 2, 0], [0.3, -np.pi / 2, -2.0]]  # identity, half turn, gimbal lock
    ref = np.swapaxes(Rotation.from_euler("ZYX", a).as_matrix(), -1, -2)
    np.testing.assert_allclose(rotation_truth(a), ref, rtol=0, atol=TOL)


def test_equals_the_product_of_eq12_elementary_rotations_and_is_a_rotation():
    rng = np.random.default_rng(12)
    a = rng.uniform(-1.5, 1.5, (50, 3))
    r = rotation_truth(a)
    for k, (al, be, ga) in enumerate(a):
        np.testing.assert_allclose(r[k], _elementary(1, ga) @ _elementary(2, be) @ _elementary(3, al),
                                   rtol=0, atol=TOL)
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", r, r), np.broadcast_to(np.eye(3), r.shape), atol=4 * TOL)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=4 * TOL)


def test_shapes_and_sign_convention():
    """One angle triple gives (3, 3), any leading shape is kept; passive: after a turn α about z, the
    spacecraft x axis has the sensor-frame components R @ e_x = (cos α, −sin α, 0)."""
    assert rotation_truth([0.1, 0.2, 0.3]).shape == (3, 3)
    assert rotation_truth(np.zeros((4, 5, 3))).shape == (4, 5, 3, 3)
    al = 0.25
    np.testing.assert_allclose(rotation_truth([al, 0, 0]) @ [1, 0, 0], [np.cos(al), -np.sin(al), 0], atol=TOL)
    with pytest.raises(ValueError):
        rotation_truth([0.1, 0.2])
