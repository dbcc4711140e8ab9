"""Independent constructions the simulators use for their truth (not the code under test).

The simulators feed round-trip tests of the fitters and of the telemetry chain, which compute
R(α, β, γ) of eq. (12) with :func:`fluxcal.geometry.rotation_matrices`.  So that a round trip
does not share the rotation under test, the simulators build R from SciPy's Euler-angle
rotations instead: ``R = R1(γ) R2(β) R3(α)`` (passive, z then new y then new x) is the transpose
of SciPy's intrinsic active ``"ZYX"`` rotation by ``(α, β, γ)``.  ``b_mag = R @ b_sc``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["rotation_truth"]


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
