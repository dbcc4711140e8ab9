"""A spin calibration (SPIN.json, CONTRACT §8) as calibrations of the instrument-agnostic model.

Each interval of a SPIN.json becomes one :class:`~fluxcal.calibration.model.Calibration` whose
validity is the interval, with one sensor and one range::

    s = K⁻¹ (m − O)        matrix = K⁻¹,  offset_before = O (nT, subtracted before the matrix),  gain = 1

so that :meth:`Calibration.apply` on the sensor's calibrated output ``m`` (nT, taken as "counts" with
unit gain and no ADC limits) returns the corrected field ``s`` in the sensor's spinning frame (the
despinning by the spin phase is not part of it).  Undetermined parameters keep their nominal values
(``O`` = 0, ``k_yy`` = 1, other ``k`` = 0) and are listed in the provenance's ``undetermined``; their
sigma there is not known and they carry no covariance.  The matrix covariance is the first-order
propagation of the ``k`` sigmas through the inverse, ``d(K⁻¹) = −K⁻¹ dK K⁻¹``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from fluxcal.calibration.model import Calibration, RangeCalibration, SensorCalibration
from fluxcal.errors import InputError

__all__ = ["calibrations_from_spin"]

_K = ("k_yx", "k_yy", "k_zx", "k_zy")
#: Row, column of each k in K.
_POS = {"k_yx": (1, 0), "k_yy": (1, 1), "k_zx": (2, 0), "k_zy": (2, 1)}


def _num(v: Any, default: float, key: str = "") -> tuple[float, bool]:
    if v is None:
        return default, False
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(float(v)):
        raise ValueError(f"key {key!r} = {v!r}, not a finite number" if key else repr(v))
    return float(v), True


#: Largest cross-coupling |k_yx|, |k_zx|, |k_zy| of a spin calibration: an axis picking up more of another
#: axis's field than of its own (a coupling beyond 45 degrees) is no fluxgate's sensor.
MAX_COUPLING = 1.0


def _check_spin_bounds(k: np.ndarray, o: np.ndarray, src: str, where: str) -> None:
    """The physical bounds of one interval (:mod:`fluxcal.io.bounds`): ``k_yy`` (the y gain relative to x)
    within a factor ``GAIN_FACTOR`` of 1, the couplings within ±:data:`MAX_COUPLING`, offsets within
    ±``MAX_FIELD_NT`` (SPIN.json names no range); ``K`` (and so ``K⁻¹``) with a condition number at most
    ``MAX_CONDITION``."""
    from fluxcal.io import bounds

    bounds.check_gains([k[1, 1]], src, f"{where}.matrix.k_yy", [1.0])
    for n in ("k_yx", "k_zx", "k_zy"):
        v = np.atleast_1d(k[_POS[n]])
        if not abs(float(v[0])) <= MAX_COUPLING:
            raise InputError(src, f"{where}.matrix.{n}", f"a cross-coupling within ±{MAX_COUPLING:g}",
                             repr(float(v[0])), "the file is corrupt or of another instrument")
    for j, c in enumerate("xyz"):
        bounds.check_offsets([o[j]], src, f"{where}.offset_nT.{c}")
    bounds.check_condition(k, src, f"{where}.matrix", bounds.MAX_CONDITION)


def calibrations_from_spin(spin: Mapping[str, Any] | str | os.PathLike[str], sensor: str = "sensor",
                           instrument: str | None = None, version: str = "1") -> list[Calibration]:
    """One :class:`Calibration` per interval of a SPIN.json (see the module docstring).

    Parameters
    ----------
    spin : mapping or path-like
        The SPIN.json document, or its path.
    sensor : str
        Name of the sensor in the calibrations.
    instrument : str, optional
        Default: the document's ``instrument``.
    version : str

    Returns
    -------
    list of Calibration
        In the order of the intervals; validity ``[start, end + 1 ns)``.

    Raises
    ------
    InputError
        A document without the keys of CONTRACT §8, or with non-numeric values.
    """
    src = "SPIN.json"
    doc: Mapping[str, Any]
    if isinstance(spin, Mapping):
        doc = spin
    else:
        src = str(spin)
        from fluxcal.io.limits import load_json

        # the limits of every JSON document: size, nesting, a key named twice (the last would win unseen)
        loaded = load_json(src, "SPIN.json")
        if not isinstance(loaded, Mapping):
            raise InputError(src, None, "a SPIN.json object with 'intervals'", type(loaded).__name__)
        doc = loaded
    out = []
    for i, iv in enumerate(doc.get("intervals") or []):
        where = f"intervals[{i}]"
        try:
            k = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
            ks, kset = {}, []
            for n in _K:
                v, ok = _num(iv["matrix"][n], 1.0 if n == "k_yy" else 0.0, f"{where}.matrix.{n}")
                k[_POS[n]] = v
                if ok:
                    ks[n] = _num(iv["matrix_sigma"][n], 0.0, f"{where}.matrix_sigma.{n}")[0]
                    kset.append(n)
            o = np.zeros(3)
            osig = np.zeros(3)
            for j, c in enumerate("xyz"):
                o[j], ok = _num(iv["offset_nT"][c], 0.0, f"{where}.offset_nT.{c}")
                if ok:
                    osig[j] = _num(iv["offset_sigma_nT"][c], 0.0, f"{where}.offset_sigma_nT.{c}")[0]
            start, end = str(iv["start"]), str(iv["end"])
            t0 = int(np.datetime64(start.rstrip("Zz"), "ns").astype(np.int64))  # UTC ns since 1970
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(src, where, "the keys of CONTRACT section 8 with numbers or null",
                             f"{type(exc).__name__}: {exc}") from None
        _check_spin_bounds(k, o, src, where)
        kinv = np.linalg.inv(k)
        jac = np.zeros((9, len(kset)))
        for col, n in enumerate(kset):
            dk = np.zeros((3, 3))
            dk[_POS[n]] = 1.0
            jac[:, col] = (-kinv @ dk @ kinv).reshape(9)
        mcov = jac @ np.diag([ks[n] ** 2 for n in kset]) @ jac.T if kset else None
        rc = RangeCalibration(matrix=kinv, offset_before=o, offset_before_unit="nT",
                              offset_before_cov=np.diag(osig ** 2), matrix_cov=mcov)
        sc = SensorCalibration(name=sensor, ranges={0: rc}, adc_bits=None, integer_counts=False, frame="sensor")
        t1 = np.datetime64(end.rstrip("Zz"), "ns").astype(np.int64) + 1
        cal = Calibration(instrument or str(doc.get("instrument", "spinner")), {sensor: sc},
                          valid_from_ns=t0, valid_to_ns=int(t1), version=version,
                          provenance={"kind": "spin", "source": src, "interval": i,
                                      "instrument_named": bool(instrument) or "instrument" in doc,
                                      "method": doc.get("method"), "determined": list(iv.get("determined", [])),
                                      "undetermined": list(iv.get("undetermined", [])),
                                      "model": "s = K^-1 (m - O) in the spinning sensor frame; not despun"})
        out.append(cal)
    if not out:
        raise InputError(src, "intervals", "at least one interval", "none")
    return out
