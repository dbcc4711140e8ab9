"""Independent constructions the simulators use for their truth (not the code under test).

The simulators feed round-trip tests of the fitters and of the telemetry chain, which compute
R(α, β, γ) of eq. (12) with :func:`fluxcal.geometry.rotation_matrices`.  So that a round trip
does not share the rotation under test, the simulators build R from SciPy's Euler-angle
rotations instead: ``R = R1(γ) R2(β) R3(α)`` (passive, z then new y then new x) is the transpose
of SciPy's intrinsic active ``"ZYX"`` rotation by ``(α, β, γ)``.  ``b_mag = R @ b_sc``.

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
    """R(α, β, γ) of eq. (12) from SciPy's Euler rotations.

    Parameters
    ----------
    angles : array_like, shape (..., 3), rad
        ``(α, β, γ)``.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Spacecraft frame -> magnetometer (sensor-mirror) frame.
    """
    from scipy.spatial.transform import Rotation

    a = np.asarray(angles, dtype=float)
    m = Rotation.from_euler("ZYX", a.reshape(-1, 3)).as_matrix()
    return np.swapaxes(m, -1, -2).reshape(*a.shape[:-1], 3, 3)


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
