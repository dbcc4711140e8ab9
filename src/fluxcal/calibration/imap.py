"""Importer of IMAP MAG's L1B calibration CDF (as shipped in imap-processing 1.0.40).

IMAP's L1B (``imap_processing.mag.l1b.mag_l1b``) does, per vector of sensor MAGo or MAGi
(read from the code of imap-processing 1.0.40, the oracle of ``tests/unit/test_imap_oracle.py``)::

    c' = c · 2^(16 − width)        if compression_flags[0] (compressed block), else c' = c
    B  = M[:, :, range] @ c'         (nT; counts on the sensor's measurement axes MFO/MFI ->
                                      its orthogonal unit reference frame URFO/URFI)
    t' = t + round(shift · 1e9) ns   (TT2000 epoch; shift = OTS for MAGo, ITS for MAGi, seconds)

with ``M = MFOTOURFO`` (MAGo) or ``MFITOURFI`` (MAGi), CDF_DOUBLE (3, 3, 4), the last axis the
range 0-3.  There are no offsets, temperature terms or covariances in the file, and L1B applies
no rotation (the spacecraft frame comes at L1C/L2 with other ancillary data).  L1B ignores the
file's ``STARTVALIDITY``/``ENDVALIDITY``: IMAP's ``MagAncillaryCombiner`` makes a file valid
from the start date in its name (``..._YYYYMMDD[_YYYYMMDD]_vNNN.cdf``) to its end date, or
open-ended, and the highest version wins.  fluxcal uses the same rule for its validity
(:attr:`ImapCalibrationFile.valid_from_ns` / ``valid_to_ns``) and reports the declared interval too.

In fluxcal's instrument-agnostic model (:mod:`fluxcal.calibration.model`) this is, per sensor
and range: gain 1, ``Mx = M[:, :, r]``, no offsets, per-sample rescale ``2^(16 − width)``,
time shift ``round(shift · 1e9)`` ns, no frame rotations (:func:`from_imap_cdf`).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal.errors import InputError

__all__ = [
    "BUILTIN_CALIBRATION",
    "SENSORS",
    "ImapCalibrationFile",
    "ImapSensorCalibration",
    "builtin_calibration_path",
    "calibration_from_imap_file",
    "from_imap_cdf",
    "is_imap_calibration_cdf",
    "read_imap_calibration_cdf",
]

#: sensor -> (matrix variable, time-shift variable) of IMAP's L1B calibration CDF
SENSORS = {"MAGo": ("MFOTOURFO", "OTS"), "MAGi": ("MFITOURFI", "ITS")}
#: the calibration CDF of imap-processing 1.0.40, shipped as fluxcal package data (MIT licence)
BUILTIN_CALIBRATION = "imap_mag_l1b-calibration_20240229_v002.cdf"
N_RANGES = 4
#: raw-count limit of IMAP's calibration: every int64 count (IMAP's L1B calibrates any finite number)
COUNT_LIMIT = float(2**63)
_FILL_ABS = 1e30
_NAME = re.compile(r"^imap_mag_[A-Za-z0-9-]+_(\d{8})(?:_(\d{8}))?_v(\d{3})\.cdf$")
_DAY_NS = 86_400_000_000_000


@dataclass(frozen=True)
class ImapSensorCalibration:
    """The L1B calibration of one IMAP MAG sensor.

    Attributes
    ----------
    sensor : str
        ``"MAGo"`` or ``"MAGi"``.
    matrices : ndarray, shape (4, 3, 3), nT/count
        ``matrices[r] = M[:, :, r]``: counts on the measurement axes (MFO/MFI) of range ``r``
        -> field in the sensor's unit reference frame (URFO/URFI), ``B = matrices[r] @ c'``.
        A range whose matrix holds the CDF fill value or a non-finite entry is NaN (uncalibrated).
    time_shift_s : float
        ``OTS``/``ITS`` (s), added to the epoch.
    time_shift_ns : int
        ``round(time_shift_s · 1e9)``, exactly as IMAP's ``shift_time`` applies it.
    """

    sensor: str
    matrices: np.ndarray
    time_shift_s: float
    time_shift_ns: int

    @property
    def calibrated(self) -> np.ndarray:
        """``(4,)`` bool: ranges with a finite matrix."""
        return np.isfinite(self.matrices).all(axis=(1, 2))


@dataclass(frozen=True)
class ImapCalibrationFile:
    """A parsed IMAP MAG L1B calibration CDF.

    Attributes
    ----------
    source : str
        The file.
    sensors : dict of str to ImapSensorCalibration
        ``"MAGo"`` and ``"MAGi"`` (one of them for a file of one sensor).
    valid_from_ns, valid_to_ns : int or None
        Validity as IMAP's processing uses it (UTC ns since 1970, ``valid_to`` exclusive; None = open):
        from the file name's start date to the day after its end date (open-ended without one);
        without a parseable name, the declared ``STARTVALIDITY``/``ENDVALIDITY``.
    declared_from_ns, declared_to_ns : int or None
        ``STARTVALIDITY``/``ENDVALIDITY`` (UTC ns), as declared in the file (not used by IMAP's L1B).
    version : str
        ``vNNN`` of the file name, else the ``Data_version`` attribute.
    attributes : dict
        The global attributes (first entry of each).
    """

    source: str
    sensors: dict[str, ImapSensorCalibration]
    valid_from_ns: int | None
    valid_to_ns: int | None
    declared_from_ns: int | None
    declared_to_ns: int | None
    version: str
    attributes: dict[str, Any] = field(repr=False, default_factory=dict)


def builtin_calibration_path() -> Path:
    """The path of the IMAP calibration CDF shipped with fluxcal (``fluxcal/data/imap/``)."""
    return Path(str(resources.files("fluxcal.data").joinpath("imap", BUILTIN_CALIBRATION)))


def is_imap_calibration_cdf(path: str | os.PathLike[str]) -> bool:
    """True if ``path`` is a CDF with IMAP's L1B calibration matrices (``MFOTOURFO`` or ``MFITOURFI``)."""
    try:
        with open(path, "rb") as fh:
            if fh.read(4) not in (b"\xcd\xf3\x00\x01", b"\xcd\xf2\x60\x02"):
                return False
        import cdflib

        info = cdflib.CDF(str(path)).cdf_info()
    except Exception:
        return False
    names = set(info.zVariables) | set(info.rVariables)
    return bool(names & {"MFOTOURFO", "MFITOURFI"})


def _tt2000_to_utc_ns(v: Any) -> int | None:
    from fluxcal.io.tt2000 import tt2000_to_datetime64

    try:
        tt = int(np.asarray(v, dtype=np.int64).ravel()[0])
    except (TypeError, ValueError, IndexError):
        return None
    if tt <= -9223372036854775805 or tt >= 9223372036854775807:  # CDF fill / pad
        return None
    return int(tt2000_to_datetime64(np.array([tt])).astype(np.int64)[0])


def _day_ns(yyyymmdd: str) -> int:
    return int(np.datetime64(f"{yyyymmdd[:4]}-{yyyymmdd[4:6]}-{yyyymmdd[6:]}", "D").astype(np.int64)) * _DAY_NS


def read_imap_calibration_cdf(path: str | os.PathLike[str]) -> ImapCalibrationFile:
    """Read IMAP MAG's L1B calibration CDF.

    Parameters
    ----------
    path : path-like
        E.g. imap-processing's ``imap_mag_l1b-calibration_20240229_v002.cdf``
        (:func:`builtin_calibration_path`).

    Returns
    -------
    ImapCalibrationFile

    Raises
    ------
    InputError
        Not a readable CDF; neither ``MFOTOURFO`` nor ``MFITOURFI``; a sensor's matrix without its time
        shift (``OTS``/``ITS``) or the reverse (a file of one sensor only is read); a matrix
        variable not of shape (3, 3, 4); a time shift that is not one finite number.
    """
    import cdflib

    src = str(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(4)
    except FileNotFoundError:
        raise InputError(src, None, "an existing IMAP MAG calibration CDF", "no such file") from None
    except OSError as exc:
        raise InputError(src, None, "a readable IMAP MAG calibration CDF", str(exc.strerror or exc)) from None
    if head not in (b"\xcd\xf3\x00\x01", b"\xcd\xf2\x60\x02"):
        raise InputError(src, None, "an IMAP MAG L1B calibration CDF", f"not a CDF file (starts {head!r})")
    try:
        cdf = cdflib.CDF(src)
        info = cdf.cdf_info()
        gattrs = cdf.globalattsget()
    except Exception as exc:
        raise InputError(src, None, "a readable CDF file", f"a corrupt or truncated file ({type(exc).__name__})",
                         "re-create or re-transfer the file") from None
    names = list(info.zVariables) + list(info.rVariables)

    def get(name: str, what: str) -> np.ndarray:
        if name not in names:
            raise InputError(src, f"variable {name!r}", what, f"no such variable (variables {names})",
                             "use IMAP's L1B calibration CDF (e.g. imap_mag_l1b-calibration_20240229_v002.cdf)")
        try:
            return np.asarray(cdf.varget(name))
        except Exception as exc:
            raise InputError(src, f"variable {name!r}", "readable data", f"{type(exc).__name__}") from None

    sensors: dict[str, ImapSensorCalibration] = {}
    for sensor, (mname, tname) in SENSORS.items():
        if mname not in names and tname not in names and any(a in names for a, _ in SENSORS.values()):
            continue  # a file for one sensor only: IMAP's L1B calibrates that sensor (the other is refused)
        m = get(mname, f"{sensor}'s calibration matrices, shape (3, 3, 4)")
        if m.ndim == 4 and m.shape[0] == 1:  # one record of a record-varying variable
            m = m[0]
        if m.shape != (3, 3, N_RANGES) or not np.issubdtype(m.dtype, np.number):
            raise InputError(src, f"variable {mname!r}", "numbers of shape (3, 3, 4) (row, column, range)",
                             f"shape {tuple(m.shape)} ({m.dtype})")
        mats = np.moveaxis(np.asarray(m, dtype=np.float64), 2, 0).copy()  # (4, 3, 3): mats[r] = M[:, :, r]
        bad = ~np.isfinite(mats).all(axis=(1, 2)) | (np.abs(np.nan_to_num(mats)) >= _FILL_ABS).any(axis=(1, 2))
        mats[bad] = np.nan
        mats.setflags(write=False)
        ts = get(tname, f"{sensor}'s time shift in seconds (one number)")
        if ts.size != 1 or not np.issubdtype(ts.dtype, np.number):
            raise InputError(src, f"variable {tname!r}", "one number (seconds)", f"shape {tuple(ts.shape)}")
        shift = float(ts.ravel()[0])
        if not np.isfinite(shift) or abs(shift) >= _FILL_ABS:
            raise InputError(src, f"variable {tname!r}", "a finite time shift in seconds", repr(shift))
        sensors[sensor] = ImapSensorCalibration(sensor, mats, shift, int(np.int64(round(shift * 1e9))))

    first = {k: (v[0] if isinstance(v, list | tuple) and len(v) == 1 else v) for k, v in (gattrs or {}).items()}
    dfrom = _tt2000_to_utc_ns(cdf.varget("STARTVALIDITY")) if "STARTVALIDITY" in names else None
    dto = _tt2000_to_utc_ns(cdf.varget("ENDVALIDITY")) if "ENDVALIDITY" in names else None
    match = _NAME.match(Path(src).name)
    vfrom: int | None
    if match:
        vfrom = _day_ns(match.group(1))
        vto = _day_ns(match.group(2)) + _DAY_NS if match.group(2) else None
        version = f"v{match.group(3)}"
    else:
        vfrom, vto = dfrom, dto
        version = str(first.get("Data_version", "")) or "unknown"
    return ImapCalibrationFile(src, sensors, vfrom, vto, dfrom, dto, version, first)


def calibration_from_imap_file(f: ImapCalibrationFile, instrument: str = "imap-mag") -> Any:
    """The model :class:`~fluxcal.calibration.model.Calibration` of a parsed IMAP calibration file.

    Per sensor: ``frame`` URFO/URFI, ``adc_bits`` 16, integer raw counts, the time shift, no rotations;
    per range with a finite matrix: gain 1, ``matrix = M[:, :, r]``, no offsets, and the quantization
    of one count (its variance ``(rescale · M)² / 12`` per axis is the only uncertainty IMAP's file allows:
    it has no covariances).  Raw counts: any number IMAP's L1B calibrates — every int64 (``±2^63``,
    :data:`COUNT_LIMIT`; IMAP's decoders accumulate compressed differences in int32 without clipping, so
    a count may lie beyond its block's width) and non-integers (``integer_counts`` False); the
    ADC-limit flag depends on each block's compression width (:func:`fluxcal.pipeline.imap_l1a.count_flags`).

    Bounds (:mod:`fluxcal.io.bounds`): each range's matrix has per-axis sensitivities (column norms) within a
    factor ``GAIN_FACTOR`` (10) of the ``imap-mag`` profile's nominal gain of that range, elements within that
    factor of the largest nominal, a condition number at most ``MAX_CONDITION`` (100); else an
    :class:`~fluxcal.errors.InputError` naming the file, the variable and the range.
    """
    from fluxcal.calibration.model import Calibration, RangeCalibration, SensorCalibration
    from fluxcal.io import bounds
    from fluxcal.profile import load_profile

    nominal = load_profile("imap-mag")  # the nominal IMAP gains bound any IMAP calibration CDF
    sensors = {}
    for name, sc in f.sensors.items():
        ranges = {}
        for r in range(sc.matrices.shape[0]):
            if not sc.calibrated[r]:
                continue
            mname = SENSORS[name][0]
            where = f"variable {mname!r}, range {r}"
            try:
                ranges[r] = RangeCalibration(matrix=sc.matrices[r], quantization_counts=1.0)
            except InputError as exc:
                raise InputError(f.source, where, exc.expected, exc.found, exc.fix) from None
            lim = bounds.range_limits(nominal, r)
            bounds.check_sensitivity_matrix(sc.matrices[r], f.source, where + " (nT per count)",
                                            lim["sensitivity_nT_per_digit"])
        frame = "URFO" if name == "MAGo" else "URFI"
        sensors[name] = SensorCalibration(name, ranges, n_ranges=N_RANGES, adc_bits=16,
                                          count_min=-COUNT_LIMIT, count_max=COUNT_LIMIT,
                                          integer_counts=False, time_shift_s=sc.time_shift_s, frame=frame)
    from fluxcal.calibration.model import NEVER

    prov: dict[str, Any] = {"kind": "IMAP MAG L1B calibration CDF", "source": f.source, "sha256": _sha256(f.source),
            "declared_valid_from": _iso(f.declared_from_ns), "declared_valid_to": _iso(f.declared_to_ns),
            "validity_rule": "IMAP's: from the start date in the file name to its end date, else open"
            if _NAME.match(Path(f.source).name) else "the declared STARTVALIDITY/ENDVALIDITY (the file name has "
            "no IMAP dates: ..._YYYYMMDD[_YYYYMMDD]_vNNN.cdf)",
            "time_shift_variables": {k: v[1] for k, v in SENSORS.items()},
            "matrix_variables": {k: v[0] for k, v in SENSORS.items()},
            **{k: str(f.attributes[k]) for k in ("Logical_file_id", "Data_version", "Generation_date", "MODS")
               if k in f.attributes}}
    return Calibration(instrument, sensors, NEVER[0] if f.valid_from_ns is None else f.valid_from_ns,
                       NEVER[1] if f.valid_to_ns is None else f.valid_to_ns, f.version, prov)


def _iso(ns: int | None) -> str | None:
    return None if ns is None else str(np.datetime_as_string(np.datetime64(int(ns), "ns"), unit="s")) + "Z"


def _sha256(path: str) -> str:
    import hashlib

    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return ""


def from_imap_cdf(path: str | os.PathLike[str], instrument: str = "imap-mag") -> Any:
    """fluxcal's instrument-agnostic :class:`~fluxcal.calibration.model.Calibration` of an IMAP L1B calibration CDF.

    Per sensor (``MAGo``, ``MAGi``) and range: gain 1, ``Mx = M[:, :, r]``, no offsets, the
    per-sample rescale ``2^(16 − width)`` of compressed blocks (given by the L1A reader), time
    shift ``round(shift · 1e9)`` ns, no frame rotations; validity and version as in
    :func:`read_imap_calibration_cdf`.

    Examples
    --------
    >>> from fluxcal.calibration.imap import builtin_calibration_path, from_imap_cdf
    >>> cal = from_imap_cdf(builtin_calibration_path())
    >>> sorted(cal.sensors), cal.version
    (['MAGi', 'MAGo'], 'v002')
    """
    return calibration_from_imap_file(read_imap_calibration_cdf(path), instrument)
