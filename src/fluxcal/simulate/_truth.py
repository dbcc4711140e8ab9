"""Independent constructions the simulators use for their truth (not the code under test).

The simulators feed round-trip tests of the fitters and of the telemetry chain, which compute
R(α, β, γ) of eq. (12) with :func:`fluxcal.geometry.rotation_matrices`.  So that a round trip
does not share the rotation under test, the simulators build R another way: the three elementary
passive rotations ``R = R1(γ) R2(β) R3(α)`` (z, then the new y, then the new x) are applied in turn
to the rows of the identity, as row operations, never as the written-out product of eq. (12).  It
is the transpose of SciPy's intrinsic active ``"ZYX"`` rotation by ``(α, β, γ)``, which the tests
check it against (``tests/unit/test_truth_rotation.py``, to a few ulps).  ``b_mag = R @ b_sc``.

Likewise the sensor matrix Cε of eq. (3) is written out here element by element from the seed
paper (:func:`c_epsilon_truth`) rather than taken from :func:`fluxcal.geometry.c_epsilon` (which the
calibration model the pipeline applies is built with), so that a convention error there (a swapped
sin/cos, a transposed row pattern, an angle order) shows in the telemetry round trip instead of
cancelling.  The forward
model of the simulators is the contract's ``A M = Cε K Cδ B + B_offset`` with the sensor at the
mirror (K Cδ B is the mirror-frame field ``R B_sc``)::

    M = round((Cε R B_sc + B_offset) / A)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["c_epsilon_truth", "rotation_truth"]


def rotation_truth(angles: ArrayLike) -> NDArray[np.float64]:
    """R(α, β, γ) of eq. (12): spacecraft frame -> magnetometer (sensor-mirror) frame.

    ``R = R1(γ) R2(β) R3(α)``, each ``Rk(θ)`` the passive rotation by θ about axis k (1 = x, 2 = y,
    3 = z), applied in turn to the rows of the identity: left-multiplying by ``Rk(θ)`` replaces the
    rows ``i, j`` (the two axes after k, cyclically) by ``cos θ r_i + sin θ r_j`` and
    ``cos θ r_j − sin θ r_i``.  Vectorised over samples (numpy only: 2.8 M rotations of the demo in
    a fraction of a second, where SciPy's ``Rotation.from_euler`` took 4.7 s).

    Parameters
    ----------
    angles : array_like, shape (..., 3), rad
        ``(α, β, γ)``.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Spacecraft frame -> magnetometer (sensor-mirror) frame, ``b_mag = R @ b_sc``.
    """
    a = np.asarray(angles, dtype=float)
    if a.shape[-1:] != (3,):
        raise ValueError(f"angles must have shape (..., 3), got {a.shape}")
    flat = a.reshape(-1, 3)
    n = flat.shape[0]
    rows = [np.broadcast_to(np.eye(3)[k], (n, 3)) for k in range(3)]
    for axis, theta in ((2, flat[:, 0]), (1, flat[:, 1]), (0, flat[:, 2])):  # R3(α) first, R1(γ) last
        c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
        i, j = (axis + 1) % 3, (axis + 2) % 3
        rows[i], rows[j] = c * rows[i] + s * rows[j], c * rows[j] - s * rows[i]
    return np.stack(rows, axis=1).reshape(*a.shape[:-1], 3, 3)


def c_epsilon_truth(angles: ArrayLike) -> NDArray[np.float64]:
    """Cε of eq. (3) of the seed paper, written out (independent of :mod:`fluxcal.geometry`).

    Parameters
    ----------
    angles : array_like, shape (6,), rad
        ``(φx, φy, φz, θx, θy, θz)``: per sensor axis, the angle in the mirror's x-y (x and y axes)
        or z-x (z axis) plane, then the angle out of that plane (Fig. 1a of the paper).

    Returns
    -------
    ndarray, shape (3, 3)
        Row ``i`` is the unit vector of sensor axis ``i`` in the sensor-mirror frame, so that the
        sensor reads ``u = Cε b_mirror``::

            ( cos θx cos φx   cos θx sin φx   sin θx        )
            ( cos θy sin φy   cos θy cos φy   sin θy        )
            ( cos θz sin φz   sin θz          cos θz cos φz )
    """
    a = np.asarray(angles, dtype=float).reshape(6)
    cos, sin = np.cos(a), np.sin(a)          # elementwise over the six angles
    cpx, cpy, cpz, ctx, cty, ctz = cos
    spx, spy, spz, stx, sty, stz = sin
    return np.array([[ctx * cpx, ctx * spx, stx],
                     [cty * spy, cty * cpy, sty],
                     [ctz * spz, stz, ctz * cpz]])
