"""Spinner data (CONTRACT §8) as an input kind of the one file driver (``fluxcal apply``), beside IMAP
L1A's reader (:mod:`fluxcal.pipeline.imap_l1a`): a reader of the driver sits in the pipeline, above the
spin science it calls.

A spinner file is the input of ``fluxcal spin fit``: ``time`` (UTC), ``bx, by, bz`` (nT, the
sensor's calibrated but not spin-corrected output ``m``, in the spinning sensor frame whose z axis
is nominally the spin axis) and ``spin_phase_deg`` (the angle about +z from the despun reference
axis X to the sensor's x axis).  Its calibrations are SPIN.json intervals
(:func:`fluxcal.calibration.spin.calibrations_from_spin`): the "counts" are ``m`` in nT with unit
gain, and the pipeline's chain gives the corrected field in the spinning frame
``s = K⁻¹ (m − O)``.

The despin lives in :meth:`SpinReader.finish` (not in the calibration, which knows no spin
phase): the L1's sensor columns (``b*_sensor``) are ``s`` in the spinning sensor frame, and its
spacecraft columns (``b*_sc``) are the despun field ``B = Rz(φ) s``::

    B_X = cos φ s_x − sin φ s_y,   B_Y = sin φ s_x + cos φ s_y,   B_Z = s_z

(:func:`fluxcal.spin.despin`; φ the sample's spin phase, a rotation about +z by +φ).  The sigmas
of the despun columns come from the full 3×3 covariance of ``s`` (offsets' and matrix
covariance of the interval, propagated to first order) rotated by ``Rz(φ)``, so the correlation
of ``s_x`` and ``s_y`` is kept.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal.pipeline.readers import InputReader, L0Chunk, is_spin_data

__all__ = ["SpinChunk", "SpinReader", "is_spin_calibration", "is_spin_data", "is_spin_json"]


@dataclass(frozen=True)
class SpinChunk(L0Chunk):
    """An :class:`~fluxcal.pipeline.readers.L0Chunk` of spinner data (``digits`` = ``m`` in nT, ``range`` 0)
    with the spin phase.

    Attributes
    ----------
    phase_deg : ndarray, shape (N,), degrees
        Spin phase of each sample (about +z, from the despun X axis to the sensor's x axis).
    """

    phase_deg: np.ndarray | None = None


def is_spin_json(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a SPIN.json (a JSON object with ``intervals`` and no ``sensors``); any other file, or
    one that does not parse, is not (its own reader then names the problem)."""
    import json

    p = Path(path)
    try:
        with open(p, "rb") as fh:
            head = fh.read(1 << 16)
        if not head.lstrip().startswith(b"{") or b'"intervals"' not in head:
            return False
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and "intervals" in doc and "sensors" not in doc


def is_spin_calibration(cal: Any) -> bool:
    """Whether a model calibration is a SPIN.json interval (provenance ``kind`` ``"spin"``)."""
    return (getattr(cal, "provenance", None) or {}).get("kind") == "spin"


class SpinReader(InputReader):
    """Spinner data as an input of :func:`fluxcal.pipeline.run.apply_file` (see the module docstring).

    The file is read and checked whole by :func:`fluxcal.spin.read_spin_data` (strictly increasing
    times, finite values, a ``spin_phase_deg`` column), then given to the chain in chunks.
    """

    kind = "spinner data"
    spin = True

    def __init__(self) -> None:
        self._sets: list[Any] = []

    def records(self, path: Path) -> int | None:
        return None

    def sensor(self, path: Path, sets: Sequence[Any]) -> str | None:
        """The calibrations' only sensor (the driver has refused any that is not a SPIN.json interval)."""
        self._sets = list(sets)
        return None

    def metadata(self, path: Path, sets: Sequence[Any], meta: dict[str, Any], sensor: Any) -> dict[str, Any]:
        out = dict(meta)
        out["csv_b_format"] = "repr"  # the field to the last bit of the float64 (exact round trip)
        out["provenance"] = (f"{meta['provenance']}; spinner data: *_sensor = s = K^-1 (m - O) in the spinning "
                             "sensor frame, *_sc = B = Rz(phase) s despun (a rotation about +z by the spin phase)")
        return out

    def chunks(self, path: Path, chunk_size: int) -> Iterator[L0Chunk]:
        from fluxcal.spin import read_spin_data

        d = read_spin_data(path)
        t = d.time.astype("datetime64[ns]").astype(np.int64)
        b = np.asarray(d.b, dtype=np.float64)
        ph = np.asarray(d.phase_deg, dtype=np.float64)
        for lo in range(0, t.size, max(1, int(chunk_size))):
            hi = min(lo + int(chunk_size), t.size)
            yield SpinChunk(lo, np.ascontiguousarray(t[lo:hi]), np.zeros(hi - lo), np.ascontiguousarray(b[lo:hi]),
                            None, phase_deg=np.ascontiguousarray(ph[lo:hi]))  # by name: L0Chunk grows fields

    def finish(self, out: dict[str, np.ndarray], chunk: L0Chunk, sensor: Any,
               with_sigma: bool) -> dict[str, np.ndarray]:
        from fluxcal.spin import despin

        ph = getattr(chunk, "phase_deg", None)
        assert ph is not None  # set by chunks()
        phi = np.deg2rad(ph)
        s = np.asarray(out["b_sensor"], dtype=np.float64)
        res = dict(out)
        res["b_sc"] = despin(s, phi)
        n = s.shape[0]
        if not with_sigma or not self._sets:
            res["sigma_sc"] = np.full((n, 3), np.nan)
            return res
        cov = spin_covariance(np.asarray(chunk.digits, dtype=np.float64), self._sets,
                              np.asarray(out.get("set_index", np.zeros(n, int)), dtype=np.int64))
        c, sn = np.cos(phi), np.sin(phi)
        rot = np.zeros((n, 3, 3))
        rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -sn, sn, c, 1.0
        cb = rot @ cov @ np.transpose(rot, (0, 2, 1))
        res["sigma_sc"] = np.sqrt(np.clip(np.einsum("nii->ni", cb), 0.0, None))
        tot = out.get("sigma_total_sensor")
        if tot is not None:  # the sensor's own noise (independent per axis), rotated beside the calibration's
            extra = np.clip(np.asarray(tot, np.float64) ** 2 - np.asarray(out["sigma_sensor"], np.float64) ** 2,
                            0.0, None)
            ce = np.einsum("nij,nj,nkj->nik", rot, extra, rot)
            res["sigma_total_sc"] = np.sqrt(np.clip(np.einsum("nii->ni", cb + ce), 0.0, None))
        return res


def spin_covariance(m: np.ndarray, sets: Sequence[Any], set_index: np.ndarray) -> np.ndarray:
    """Covariance of the corrected field ``s = M (m − O)`` (``M = K⁻¹``) per sample, from each interval's offset
    and matrix covariance, to first order (the spinning sensor frame).

    Parameters
    ----------
    m : ndarray, shape (N, 3), nT
        The sensor's output.
    sets : sequence of Calibration
        SPIN.json intervals (one sensor, range 0).
    set_index : ndarray, shape (N,), int
        The calibration applied to each sample.

    Returns
    -------
    ndarray, shape (N, 3, 3), nT²
        ``M C_O Mᵀ + J C_M Jᵀ`` with ``J[i, 3i + j] = (m − O)_j`` (``C_M`` over the row-major elements of ``M``).
    """
    n = m.shape[0]
    out = np.zeros((n, 3, 3))
    for k in np.unique(set_index):
        sel = set_index == k
        cal = sets[int(k)]
        rc = next(iter(cal.sensors.values())).ranges[0]
        mat = np.asarray(rc.matrix, dtype=np.float64)
        o = np.asarray(rc.offset_before, dtype=np.float64)
        co = np.zeros((3, 3)) if rc.offset_before_cov is None else np.asarray(rc.offset_before_cov, np.float64)
        c = np.broadcast_to(mat @ co @ mat.T, (int(sel.sum()), 3, 3)).copy()
        if rc.matrix_cov is not None:
            d = m[sel] - o
            jac = np.zeros((d.shape[0], 3, 9))
            for i in range(3):
                jac[:, i, 3 * i:3 * i + 3] = d
            c += jac @ np.asarray(rc.matrix_cov, np.float64) @ np.transpose(jac, (0, 2, 1))
        out[sel] = c
    return out
