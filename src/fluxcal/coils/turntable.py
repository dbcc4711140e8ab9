"""Turntable maps of a coil's field (Fig. 7; CONTRACT.md section 3): reading and writing.

MAP.toml::

    data = "map.csv"
    reference_radius_m = 2.1
    [magnetometers]              # lab-frame positions in metres, origin at the coil centre
    1 = [1.2, 0.0, 0.0]

map.csv columns: ``magnetometer, turntable_deg, current_A, bx, by, bz`` (lab frame, nT, one
row per sample).  The turntable turns the coil about +z by ``turntable_deg``,
counter-clockwise seen from +z, so a magnetometer at lab position p sits at
``Rz(turntable)ᵀ p`` in coil coordinates and sees ``Rz(turntable) B_coil``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fluxcal.errors import InputError
from fluxcal.io.atomic import atomic_write, write_text
from fluxcal.io.tables import Column, read_csv
from fluxcal.io.tomlio import get_key, load_toml, resolve_path

__all__ = ["MAP_COLUMNS", "CoilMap", "rz"]

MAP_COLUMNS = ("magnetometer", "turntable_deg", "current_A", "bx", "by", "bz")


def rz(angle_rad: np.ndarray | float) -> np.ndarray:
    """Rotation matrices about +z, counter-clockwise seen from +z: shape (..., 3, 3)."""
    a = np.asarray(angle_rad, dtype=float)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((*a.shape, 3, 3))
    R[..., 0, 0], R[..., 0, 1] = c, -s
    R[..., 1, 0], R[..., 1, 1] = s, c
    R[..., 2, 2] = 1.0
    return R


@dataclass(frozen=True, eq=False)
class CoilMap:
    """One turntable map.

    Attributes
    ----------
    positions : dict of str to ndarray, shape (3,), m
        Lab-frame magnetometer positions, origin at the coil centre.
    magnetometer : ndarray of str, shape (M,)
    turntable_deg : ndarray, shape (M,), deg
    current_A : ndarray, shape (M,), A
    b_nT : ndarray, shape (M, 3), nT
        Lab-frame readings (coil field + ambient field + magnetometer offset + noise).
    reference_radius_m : float
    source : str
    """

    positions: dict[str, np.ndarray]
    magnetometer: np.ndarray
    turntable_deg: np.ndarray
    current_A: np.ndarray
    b_nT: np.ndarray
    reference_radius_m: float = 2.1
    source: str = field(default="")

    @property
    def n_samples(self) -> int:
        """Number of samples M."""
        return int(self.b_nT.shape[0])

    def lab_positions(self) -> np.ndarray:
        """Position of each sample's magnetometer, lab frame, shape (M, 3), m."""
        return np.array([self.positions[k] for k in self.magnetometer]).reshape(-1, 3)

    def coil_positions(self) -> np.ndarray:
        """Position of each sample's magnetometer in coil coordinates, ``Rzᵀ p``, shape (M, 3), m."""
        R = rz(np.radians(self.turntable_deg))
        return np.einsum("mji,mj->mi", R, self.lab_positions())

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str]) -> CoilMap:
        """Read MAP.toml and its CSV, checking every field (errors name file, key or line)."""
        src = str(path)
        d = load_toml(path)
        data = get_key(d, "data", src, str)
        a = get_key(d, "reference_radius_m", src, float)
        if not (math.isfinite(a) and a > 0):
            raise InputError(src, "key 'reference_radius_m'", "a positive radius in metres", repr(a))
        mags = get_key(d, "magnetometers", src, dict)
        if not mags:
            raise InputError(src, "table 'magnetometers'", "at least one magnetometer position", "none")
        positions: dict[str, np.ndarray] = {}
        for k, v in mags.items():
            where = f"key 'magnetometers.{k}'"
            if not (isinstance(v, list) and len(v) == 3
                    and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
                raise InputError(src, where, "a position [x, y, z] in metres", repr(v))
            p = np.array(v, dtype=float)
            if not np.all(np.isfinite(p)):
                raise InputError(src, where, "finite coordinates", repr(v))
            if not np.any(p != 0):
                raise InputError(src, where, "a position away from the coil centre (the internal expansion of "
                                 "eq. (7) is singular at the origin)", repr(v))
            positions[str(k)] = p
        csv_path = resolve_path(src, data)
        big = 1e6  # nT: no laboratory coil map reads more; a larger value is a corrupt row
        t = read_csv(csv_path, [Column("magnetometer", "str"), Column("turntable_deg", lo=-1e4, hi=1e4),
                                Column("current_A", lo=-1e3, hi=1e3), Column("bx", lo=-big, hi=big),
                                Column("by", lo=-big, hi=big), Column("bz", lo=-big, hi=big)])
        labels = np.array([str(s) for s in t["magnetometer"]], dtype=object)
        for i, lab in enumerate(labels):
            if lab not in positions:
                raise InputError(str(csv_path), f"line {i + 2}, column 'magnetometer'",
                                 f"one of the magnetometers of {Path(src).name} ({', '.join(positions)})", repr(lab))
        return cls(positions=positions, magnetometer=labels, turntable_deg=t["turntable_deg"],
                   current_A=t["current_A"], b_nT=np.stack([t["bx"], t["by"], t["bz"]], axis=1),
                   reference_radius_m=float(a), source=src)

    def write(self, map_toml: str | os.PathLike[str], csv_name: str | None = None) -> Path:
        """Write MAP.toml and its CSV (beside it) atomically; returns the CSV path."""
        mt = Path(map_toml)
        csv_name = csv_name or (mt.stem + ".csv")
        csv_path = mt.parent / csv_name
        with atomic_write(csv_path) as fh:
            fh.write(",".join(MAP_COLUMNS) + "\n")
            for lab, ang, cur, b in zip(self.magnetometer, self.turntable_deg, self.current_A, self.b_nT):
                fh.write(f"{lab},{float(ang)!r},{float(cur)!r},{float(b[0])!r},{float(b[1])!r},{float(b[2])!r}\n")
        lines = [f'data = "{csv_name}"', f"reference_radius_m = {float(self.reference_radius_m)!r}",
                 "", "[magnetometers]              # lab-frame positions in metres, origin at the coil centre"]
        for k, p in self.positions.items():
            key = k if k.isdigit() or k.replace("_", "").replace("-", "").isalnum() else f'"{k}"'
            lines.append(f"{key} = [{float(p[0])!r}, {float(p[1])!r}, {float(p[2])!r}]")
        write_text(mt, "\n".join(lines) + "\n")
        return csv_path
