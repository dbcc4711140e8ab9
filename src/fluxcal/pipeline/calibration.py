"""Calibration sets for the telemetry pipeline, loaded from the contract's JSON files.

A :class:`CalibrationSet` gathers everything the correction chain needs for one validity
interval: per-range sensitivities ``A`` and zero offsets (with their sigmas and an optional
linear temperature model), the sensor angles of Cε (eq. 3) with their covariance, the
nominal attitude of the instrument profile and the in-flight alignment deviations (one
value or a time series of in-flight calibration events).

Alignment composition
---------------------
``R(t) = R(α₀ + Δα(t), β₀ + Δβ(t), γ₀ + Δγ(t))`` of eq. (12), with ``(α₀, β₀, γ₀)`` the
profile's nominal attitude and ``Δ`` the ALIGNMENT.json deviations (angles add, as the
contract defines the deviations as offsets of the Euler angles).  Between events of a
series, the rotations ``R_k`` are interpolated by spherical linear interpolation of their
quaternions (so ``R(t)`` stays a rotation); before the first and after the last event the
nearest event's rotation holds.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal.errors import InputError
from fluxcal.geometry import c_epsilon, rotation_angles_batch, rotation_matrices
from fluxcal.profile import InstrumentProfile, load_profile

__all__ = [
    "NEVER",
    "Alignment",
    "CalibrationSet",
    "load_calibration",
    "parse_time",
    "read_json",
    "select_alignment",
]

#: Sentinels for open validity bounds (int64 ns since 1970).
NEVER = (np.iinfo(np.int64).min, np.iinfo(np.int64).max)


# --------------------------------------------------------------------------- helpers
def read_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a JSON object, or raise the contract's one-line :class:`InputError`
    (:func:`fluxcal.calibration.documents.read_json`)."""
    from fluxcal.calibration.documents import read_json as _read

    return _read(path)


def parse_time(value: Any, src: str, where: str) -> int:
    """ISO 8601 UTC string -> int64 ns since 1970 (:func:`fluxcal.calibration.documents.parse_time`)."""
    from fluxcal.calibration.documents import parse_time as _parse

    return _parse(value, src, where)


def _check_instrument(data: dict[str, Any], src: str, profile: InstrumentProfile) -> None:
    inst = data.get("instrument")
    if inst is None:
        return
    if not isinstance(inst, str):
        raise InputError(src, "key 'instrument'", "a profile name", repr(inst))
    if inst != profile.name and Path(inst).stem != profile.name:
        raise InputError(src, "key 'instrument'", f"calibrations of {profile.name!r}", repr(inst),
                         "use the calibration files of this instrument or pass --instrument")


def file_sha256(path: str | os.PathLike[str]) -> str:
    """SHA-256 hex digest of a file (provenance)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# --------------------------------------------------------------------------- alignment
@dataclass(frozen=True)
class Alignment:
    """In-flight alignment: nominal attitude composed with deviations, maybe a time series.

    Attributes
    ----------
    nominal_rad : ndarray, shape (3,), rad
        The profile's nominal (α₀, β₀, γ₀).
    times_ns : ndarray, shape (K,), int64 ns since 1970
        Event times (K = 1 and the time unused for a single alignment).
    deviation_rad : ndarray, shape (K, 3), rad
    sigma_rad : ndarray, shape (K, 3), rad
    valid_from_ns, valid_to_ns : ndarray, shape (K,), int64
        Validity of each event (open bounds: :data:`NEVER`).
    restricted : bool
        Whether any event states a validity interval (then samples outside them are flagged).
    """

    nominal_rad: np.ndarray
    times_ns: np.ndarray
    deviation_rad: np.ndarray
    sigma_rad: np.ndarray
    valid_from_ns: np.ndarray
    valid_to_ns: np.ndarray
    restricted: bool = False

    @classmethod
    def nominal(cls, nominal_rad: np.ndarray) -> Alignment:
        """The nominal attitude alone (no alignment file), with zero deviation and sigma."""
        return cls(np.asarray(nominal_rad, float), np.zeros(1, np.int64), np.zeros((1, 3)), np.zeros((1, 3)),
                   np.array([NEVER[0]]), np.array([NEVER[1]]), False)

    @property
    def is_constant(self) -> bool:
        return self.times_ns.size == 1

    def angles_at(self, t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Total Euler angles (nominal + deviation) and their sigmas at ``t_ns``.

        Returns
        -------
        angles : ndarray, shape (N, 3), rad
            Euler angles of the interpolated rotation (slerp between events).
        sigma : ndarray, shape (N, 3), rad
            Deviation sigmas, interpolated linearly in time between events.
        """
        t = np.asarray(t_ns, dtype=np.int64)
        total = self.nominal_rad[None, :] + self.deviation_rad
        if self.is_constant:
            return np.broadcast_to(total[0], (t.size, 3)).copy(), np.broadcast_to(self.sigma_rad[0], (t.size, 3)).copy()
        from scipy.spatial.transform import Rotation, Slerp

        # R maps sc -> mag; scipy's Rotation applies a matrix to vectors, same algebra.
        rots = Rotation.from_matrix(rotation_matrices(total))
        t0 = self.times_ns[0]
        key = (self.times_ns - t0).astype(np.float64)
        tq = np.clip((t - t0).astype(np.float64), key[0], key[-1])
        mats = Slerp(key, rots)(tq).as_matrix()
        angles = rotation_angles_batch(mats)
        sig = np.stack([np.interp(tq, key, self.sigma_rad[:, k]) for k in range(3)], axis=-1)
        return angles, sig

    def outside(self, t_ns: np.ndarray) -> np.ndarray:
        """Boolean mask: samples outside every event's validity interval."""
        t = np.asarray(t_ns, dtype=np.int64)
        if not self.restricted:
            return np.zeros(t.shape, bool)
        inside = np.zeros(t.shape, bool)
        for lo, hi in zip(self.valid_from_ns, self.valid_to_ns):
            inside |= (t >= lo) & (t < hi)
        return ~inside


# --------------------------------------------------------------------------- calibration set
@dataclass(frozen=True)
class CalibrationSet:
    """Everything the correction chain needs, valid over one time interval.

    Attributes
    ----------
    instrument : str
    sensitivity : ndarray, shape (R, 3), nT/digit
        ``A`` per range (NaN for a range without a calibration).
    sensitivity_cov : ndarray, shape (R, 3, 3), (nT/digit)²
    offset : ndarray, shape (R, 3), nT
        Zero offsets ``B_offset`` (sensor frame, subtracted), at the reference temperature.
    offset_sigma : ndarray, shape (R, 3), nT
    temperature_reference_C : ndarray, shape (R,), °C
        NaN where a range has no temperature model.
    offset_slope : ndarray, shape (R, 3), nT/°C
    sensitivity_rel_slope : ndarray, shape (R, 3), 1/°C
    sensor_angles_rad : ndarray, shape (6,), rad
        (φx, φy, φz, θx, θy, θz) of eq. (3), the ``average`` of RESULT.json.
    sensor_angles_cov : ndarray, shape (6, 6), rad²
    alignment : Alignment
    valid_from_ns, valid_to_ns : int
        Validity of the whole set (int64 ns since 1970; open bounds :data:`NEVER`).
    provenance : dict
        Sources, hashes, methods (kept in the store and written into outputs).
    adc_bits : int
        The profile's ADC width (digit limits ``−2^(bits−1) .. 2^(bits−1) − 1``).
    noise_level_nT : float
        The profile's white noise level per component (``noise_level_nT``; 0 if the profile has none).
    has_rotation : bool
        False for an instrument without ``[mounting]`` and without an alignment: no spacecraft frame
        (the L1 ``*_sc`` components then equal ``*_sensor``).
    sensor : str
        The profile's sensor name (empty: look it up by ``instrument``).
    """

    instrument: str
    sensitivity: np.ndarray
    sensitivity_cov: np.ndarray
    offset: np.ndarray
    offset_sigma: np.ndarray
    temperature_reference_C: np.ndarray
    offset_slope: np.ndarray
    sensitivity_rel_slope: np.ndarray
    sensor_angles_rad: np.ndarray
    sensor_angles_cov: np.ndarray
    alignment: Alignment
    valid_from_ns: int = NEVER[0]
    valid_to_ns: int = NEVER[1]
    provenance: dict[str, Any] = field(default_factory=dict)
    adc_bits: int = 16
    noise_level_nT: float = 0.0
    has_rotation: bool = True
    sensor: str = ""

    @property
    def n_ranges(self) -> int:
        return int(self.sensitivity.shape[0])

    @property
    def c_eps(self) -> np.ndarray:
        """Cε of eq. (3), shape (3, 3)."""
        a = self.sensor_angles_rad
        return c_epsilon(a[:3], a[3:])

    def covers(self, t_ns: np.ndarray) -> np.ndarray:
        """Whether each time lies in ``[valid_from, valid_to)``."""
        t = np.asarray(t_ns, np.int64)
        return (t >= self.valid_from_ns) & (t < self.valid_to_ns)


def load_calibration(ground: str | os.PathLike[str], offsets: str | os.PathLike[str],
                     alignment: str | os.PathLike[str] | None = None,
                     instrument: str | os.PathLike[str] | None = None,
                     alignment_source: str = "events") -> CalibrationSet:
    """Build a :class:`CalibrationSet` from RESULT.json, OFFSETS.json and ALIGNMENT.json.

    Parameters
    ----------
    ground : path, dict or GroundDocument
        RESULT.json of ``fluxcal ground fit`` (contract section 1), or its content in memory.
    offsets : path, dict or OffsetsDocument
        OFFSETS.json of ``fluxcal offset fit`` or ``offset inflight`` (sections 2 and 6).
    alignment : path, dict or AlignmentDocument, optional
        ALIGNMENT.json of ``fluxcal inflight fit`` (section 4). Without it: nominal attitude.
    instrument : str or path, optional
        Profile name or file; default: the ``instrument`` key of RESULT.json (an unknown one is refused),
        and ``selene-lmag`` for a RESULT.json that names none.
    alignment_source : {"events", "trend", "joint"}
        Which alignment of ALIGNMENT.json is interpolated in time: the per-event estimates
        (``series``, the default), the smoothed ``trend`` at the same events (less noise, for a
        mast whose drift is slow compared with the event spacing), or the joint estimate of all
        events held constant.

    Raises
    ------
    InputError
        A missing or malformed key, or a file of another instrument.
    """
    def doc(x: Any, name: str) -> tuple[dict[str, Any], str]:
        if isinstance(x, dict):  # in memory: the parsed content of the file
            return x, name
        if hasattr(x, "raw") and isinstance(x.raw, dict):  # a fluxcal.calibration.documents object
            return x.raw, str(getattr(x, "source", name))
        return read_json(x), str(x)

    gdat, gsrc = doc(ground, "RESULT.json")
    odat, osrc = doc(offsets, "OFFSETS.json")
    adat, asrc = doc(alignment, "ALIGNMENT.json") if alignment is not None else (None, None)
    if instrument is None:
        inst = gdat.get("instrument")
        if inst is not None and not isinstance(inst, str):
            raise InputError(gsrc, "key 'instrument'", "a profile name", repr(inst))
        # a document that names an unknown instrument is refused (load_profile's one-line error), never
        # replaced by another; one that names none (another tool's file) is read with the default profile
        try:
            profile = load_profile(inst if inst else "selene-lmag")
        except InputError as exc:
            raise InputError(gsrc, "key 'instrument'", "the name of a known instrument profile", repr(inst),
                             "pass --instrument NAME_OR_PROFILE.toml") from exc
    else:
        profile = load_profile(instrument)
    for d, p in ((gdat, gsrc), (odat, osrc), (adat, asrc)):
        if d is not None:
            _check_instrument(d, str(p), profile)
    if adat is not None:
        adat = select_alignment(adat, alignment_source, str(asrc))
    return calibration_from_dicts(gdat, odat, adat, profile,
                                  sources={"ground": gsrc, "offsets": osrc, "alignment": asrc,
                                           "alignment_source": alignment_source})


def select_alignment(adat: dict[str, Any], source: str, src: str = "ALIGNMENT.json") -> dict[str, Any]:
    """Choose the alignment of an ALIGNMENT.json document that the chain interpolates.

    ``events``: the per-event ``series`` (unchanged); ``trend``: the ``series`` entries with their
    angles and sigmas replaced by the smoothed ``trend`` points at the same events (validity
    intervals kept); ``joint``: the joint estimate only.  A series without absolute times
    (EVENTS.csv without ``utc``) cannot be placed in time, so the joint estimate is used.
    """
    if source not in ("events", "trend", "joint"):
        raise InputError("--alignment-source", None, "one of events, trend, joint", repr(source))
    series = adat.get("series")
    joint = {k: v for k, v in adat.items() if k not in ("series", "trend")}
    if source == "joint" or series is None:
        return joint
    if isinstance(series, list) and series and all(isinstance(e, dict) and e.get("time") is None for e in series):
        return joint
    if source == "events":
        return adat
    trend = adat.get("trend")
    points = trend.get("points") if isinstance(trend, dict) else None
    if not isinstance(points, list) or not isinstance(series, list) or len(points) != len(series):
        raise InputError(src, "key 'trend.points'", "one smoothed point per series entry (--alignment-source trend)",
                         "no matching trend")
    merged = []
    for ev, pt in zip(series, points):
        if not isinstance(ev, dict) or not isinstance(pt, dict):
            raise InputError(src, "key 'trend.points'", "objects", repr(pt)[:60])
        e = dict(ev)
        for k in ("alpha_deg", "beta_deg", "gamma_deg", "sigma"):
            if k in pt:
                e[k] = pt[k]
        merged.append(e)
    return {**joint, "series": merged}


def calibration_from_dicts(gdat: dict[str, Any], odat: dict[str, Any], adat: dict[str, Any] | None,
                           profile: InstrumentProfile, sources: dict[str, Any] | None = None,
                           valid_from_ns: int | None = None, valid_to_ns: int | None = None,
                           provenance: dict[str, Any] | None = None) -> CalibrationSet:
    """Build a :class:`CalibrationSet` from the contract dictionaries (see :func:`load_calibration`), parsed
    by the one reader of the documents (:mod:`fluxcal.calibration.documents`)."""
    from fluxcal.calibration.documents import AlignmentDocument, GroundDocument, OffsetsDocument

    sources = sources or {}
    g = GroundDocument.from_dict(gdat, str(sources.get("ground") or "RESULT.json"))
    o = OffsetsDocument.from_dict(odat, str(sources.get("offsets") or "OFFSETS.json"))
    a = None if adat is None else AlignmentDocument.from_dict(
        adat, str(sources.get("alignment") or "ALIGNMENT.json")).select("events")
    return calibration_from_documents(g, o, a, profile, sources, valid_from_ns, valid_to_ns, provenance)


def calibration_from_documents(g: Any, o: Any, a: Any, profile: InstrumentProfile,
                               sources: dict[str, Any] | None = None, valid_from_ns: int | None = None,
                               valid_to_ns: int | None = None,
                               provenance: dict[str, Any] | None = None) -> CalibrationSet:
    """Build a :class:`CalibrationSet` from parsed documents of :mod:`fluxcal.calibration.documents`.

    Parameters
    ----------
    g : GroundDocument
        Its ``sensitivity`` (at the average angles where given) and ``sensitivity_covariance`` per range,
        the ``average`` angles and their covariance (Cε).
    o : OffsetsDocument
        Offsets, sigmas and temperature models; a range absent takes the profile's nominal offset.
    a : AlignmentDocument or None
        Already selected (``AlignmentDocument.select``); None: the nominal attitude.
    """
    sources = sources or {}
    nr = max(profile.ranges) + 1 if profile.ranges else 4
    g.check_ranges(nr)
    sens = np.full((nr, 3), np.nan)
    scov = np.zeros((nr, 3, 3))
    for r, rg in g.ranges.items():
        sens[r] = rg.sensitivity
        scov[r] = rg.sensitivity_covariance
    ang = np.array(g.sensor_angles_rad, dtype=float)
    acov = np.array(g.sensor_angles_cov, dtype=float)
    off = np.zeros((nr, 3))
    osig = np.zeros((nr, 3))
    tref = np.full(nr, np.nan)
    oslope = np.zeros((nr, 3))
    sslope = np.zeros((nr, 3))
    for r, spec in profile.ranges.items():
        off[r], osig[r] = spec.offset_nT, spec.offset_sigma_nT
    osrc = str(sources.get("offsets") or o.source)
    for r in o.ranges:
        _range_key(r, osrc, nr)
    for r, orng in o.ranges.items():
        off[r] = orng.offset_nT
        osig[r] = np.abs(orng.offset_sigma_nT)
        tm = orng.temperature_model
        if tm is not None:
            tref[r] = tm.reference_C
            oslope[r] = tm.offset_slope_nT_per_C
            sslope[r] = tm.sensitivity_rel_slope_per_C
    fallback = sorted(set(profile.ranges) - set(o.ranges))
    vf = NEVER[0] if valid_from_ns is None else valid_from_ns
    vt = NEVER[1] if valid_to_ns is None else valid_to_ns
    if valid_from_ns is None and o.valid_from_ns is not None:
        vf = o.valid_from_ns
    if valid_to_ns is None and o.valid_to_ns is not None:
        vt = o.valid_to_ns
    if vt <= vf:
        raise InputError(osrc, "keys 'valid_from'/'valid_to'", "valid_to later than valid_from",
                         f"{o.raw.get('valid_from')!r} .. {o.raw.get('valid_to')!r}")
    has_rotation = profile.attitude_deg is not None or a is not None
    nominal = np.zeros(3) if profile.attitude_deg is None else np.radians(profile.attitude_deg)
    if a is None:
        align = Alignment.nominal(nominal)
    elif not a.is_series:
        align = Alignment(nominal, np.zeros(1, np.int64), np.radians(a.deviation_deg)[None],
                          np.abs(np.radians(a.sigma_deg))[None], np.array([NEVER[0]]), np.array([NEVER[1]]), False)
    else:
        ev = a.series
        t = np.array([e.time_ns for e in ev], np.int64)
        order = np.argsort(t, kind="stable")
        ts = t[order]
        if np.any(np.diff(ts) <= 0):
            raise InputError(str(sources.get("alignment") or a.source), "key 'series'", "events with distinct times",
                             "two events at the same time")
        restricted = any(e.valid_from_ns is not None or e.valid_to_ns is not None for e in ev)
        align = Alignment(nominal, ts, np.radians([e.deviation_deg for e in ev])[order],
                          np.abs(np.radians([e.sigma_deg for e in ev]))[order],
                          np.array([NEVER[0] if e.valid_from_ns is None else e.valid_from_ns for e in ev],
                                   np.int64)[order],
                          np.array([NEVER[1] if e.valid_to_ns is None else e.valid_to_ns for e in ev],
                                   np.int64)[order], restricted)
    prov = {"instrument": profile.name, "sources": sources, "offset_fallback_ranges": fallback,
            "offset_method": o.method or "sensor flips (ground)",
            "ground_fluxcal_version": g.raw.get("fluxcal_version")}
    prov.update(provenance or {})
    noise = profile.raw.get("noise_level_nT", 0.0) if isinstance(profile.raw, dict) else 0.0
    noise = float(noise) if isinstance(noise, (int, float)) and not isinstance(noise, bool) else 0.0
    return CalibrationSet(profile.name, sens, scov, off, osig, tref, oslope, sslope, ang, acov, align,
                          int(vf), int(vt), prov, int(profile.adc_bits), noise, has_rotation,
                          str(profile.sensors[0]) if getattr(profile, "sensors", None) else profile.name)


def _range_key(key: Any, src: str, nr: int) -> int:
    try:
        r = int(key)
    except (TypeError, ValueError):
        raise InputError(src, f"key ranges.{key}", f"a range number 0-{nr - 1}", repr(key)) from None
    if not 0 <= r < nr:
        raise InputError(src, f"key ranges.{key}", f"a range number 0-{nr - 1}", repr(key))
    return r
