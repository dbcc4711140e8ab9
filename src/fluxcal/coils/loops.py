"""Physical coils: circular current loops by Biot–Savart (exact, elliptic integrals).

A physical coil carries every degree of eq. (7), so a map simulated from loops shows what
truncating the expansion really costs (Fig. 8), unlike a map simulated from the truncated
coefficients themselves.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fluxcal.coils.model import CoilModel
from fluxcal.errors import FluxcalError

__all__ = ["MU0", "CurrentLoop", "LoopCoil", "loop_field", "samc_loop_coil"]

#: Vacuum permeability, T·m/A.
MU0 = 4e-7 * np.pi


def loop_field(points: np.ndarray, center: np.ndarray, normal: np.ndarray, radius: float,
               current: float) -> np.ndarray:
    """Field of one circular loop (Biot–Savart in closed form).

    Parameters
    ----------
    points : ndarray, shape (..., 3), m
    center : ndarray, shape (3,), m
    normal : ndarray, shape (3,)
        Loop axis; a positive current circulates counter-clockwise seen from the tip of
        ``normal`` (right-hand rule: the moment is along ``+normal``).
    radius : float, m
    current : float, A (ampere-turns for a multi-turn winding)

    Returns
    -------
    ndarray, shape (..., 3), nT
    """
    from scipy.special import ellipe, ellipk

    p = np.asarray(points, dtype=float)
    nz = np.asarray(normal, dtype=float)
    nz = nz / np.linalg.norm(nz)
    d = p - np.asarray(center, dtype=float)
    z = d @ nz
    radial = d - z[..., None] * nz
    rho = np.linalg.norm(radial, axis=-1)
    a = float(radius)
    q = (a + rho) ** 2 + z**2
    m = 4 * a * rho / q
    K, E = ellipk(m), ellipe(m)
    denom = (a - rho) ** 2 + z**2
    c = MU0 * current / (2 * np.pi * np.sqrt(q))
    bz = c * (K + (a * a - rho * rho - z * z) / denom * E)
    with np.errstate(invalid="ignore", divide="ignore"):
        brho = np.where(rho > 1e-12 * a, c * z / np.where(rho > 0, rho, 1.0) * (-K + (a * a + rho * rho + z * z)
                                                                               / denom * E), 0.0)
        unit = np.where(rho[..., None] > 1e-12 * a, radial / np.where(rho > 0, rho, 1.0)[..., None], 0.0)
    return 1e9 * (bz[..., None] * nz + brho[..., None] * unit)


def _t3(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


@dataclass(frozen=True)
class CurrentLoop:
    """One circular winding: centre (m), axis, radius (m) and number of turns."""

    center: tuple[float, float, float]
    normal: tuple[float, float, float]
    radius_m: float
    turns: float = 1.0


@dataclass(frozen=True)
class LoopCoil:
    """A coil made of circular windings in series, in Cartesian coil coordinates.

    Attributes
    ----------
    name : str
    loops : tuple of CurrentLoop
    current_A : float
        The nominal current (for symmetry with :class:`~fluxcal.coils.CoilModel`), A.
    """

    name: str
    loops: tuple[CurrentLoop, ...]
    current_A: float = 2.0

    def field(self, points: np.ndarray, current: float | None = None) -> np.ndarray:
        """Field at ``points`` (..., 3) m for ``current`` (default :attr:`current_A`): (..., 3) nT."""
        cur = self.current_A if current is None else float(current)
        p = np.asarray(points, dtype=float)
        out = np.zeros(p.shape)
        for lp in self.loops:
            out += loop_field(p, np.array(lp.center), np.array(lp.normal), lp.radius_m, cur * lp.turns)
        return out

    def rotated_z(self, angle_rad: float) -> LoopCoil:
        """This coil turned by ``angle_rad`` about +z (counter-clockwise seen from +z)."""
        c, s = np.cos(angle_rad), np.sin(angle_rad)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        loops = tuple(CurrentLoop(_t3(R @ lp.center), _t3(R @ lp.normal), lp.radius_m, lp.turns)
                      for lp in self.loops)
        return LoopCoil(self.name, loops, self.current_A)


def samc_loop_coil(which: str = "A", radius_m: float = 0.45, split_m: float = 0.25,
                   offset_m: Sequence[float] = (0.02, 0.0, -0.025), current_A: float = 2.0) -> LoopCoil:
    """A physical stand-in for SAM-C(A) or (B): two coaxial windings with Table 9's dipole.

    The axis is the direction of Table 9's degree-1 coefficients, (g_1^1, h_1^1, g_1^0)
    (≈ 35° from +z toward −x for A, toward +x for B), the winding pair is split along the
    axis by ``split_m`` and displaced by ``offset_m``, and the turns are set so that the
    dipole moment equals Table 9's (4π |g_1| a³ · 10⁻⁹ / μ0).  The default geometry gives
    degree-by-degree coefficient norms close to Table 9's (≈ 272, 8, 6, 0.4 nT for n = 1..4),
    but its coefficients are not Table 9's: they follow from the geometry, with every degree
    present and no truncation.
    """
    if which not in ("A", "B"):
        raise FluxcalError(f"SAM-C coil must be 'A' or 'B', got {which!r}")
    ref = CoilModel.builtin("selene-samc-a" if which == "A" else "selene-samc-b")
    g1 = np.array([ref.coefficient("g", 1, 1), ref.coefficient("h", 1, 1), ref.coefficient("g", 1, 0)])
    a = ref.reference_radius_m
    # B of a dipole on its axis: 2 |g1| (a/r)^3 nT = mu0 2 m / (4 pi r^3) -> m = 4 pi |g1| a^3 1e-9 / mu0
    moment = 4 * np.pi * np.linalg.norm(g1) * 1e-9 * a**3 / MU0 * current_A / ref.current_A
    axis = g1 / np.linalg.norm(g1)
    turns = moment / (current_A * 2 * np.pi * radius_m**2)
    c0 = np.asarray(offset_m, float)
    turns = float(turns)
    loops = (CurrentLoop(_t3(c0 + 0.5 * split_m * axis), _t3(axis), radius_m, turns),
             CurrentLoop(_t3(c0 - 0.5 * split_m * axis), _t3(axis), radius_m, turns))
    return LoopCoil(f"samc-{which.lower()}-loops", loops, current_A)
