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
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal.errors import InputError
from fluxcal.geometry import c_epsilon
from fluxcal.profile import AXES, SENSOR_ANGLE_KEYS, InstrumentProfile, load_profile

__all__ = [
    "NEVER",
    "Alignment",
    "CalibrationSet",
    "c_epsilon_derivatives",
    "euler_derivatives",
    "euler_rotations",
    "load_calibration",
    "parse_time",
    "read_json",
    "select_alignment",
]

#: Sentinels for open validity bounds (int64 ns since 1970).
NEVER = (np.iinfo(np.int64).min, np.iinfo(np.int64).max)
_ANGLE_INDEX = {k: i for i, k in enumerate(SENSOR_ANGLE_KEYS)}


# --------------------------------------------------------------------------- helpers
def read_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a JSON object, or raise the contract's one-line :class:`InputError`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(str(p), None, "an existing JSON file", "no such file") from None
    except UnicodeDecodeError:
        raise InputError(str(p), None, "UTF-8 JSON text", "undecodable bytes") from None
    except OSError as exc:
        raise InputError(str(p), None, "a readable JSON file", str(exc.strerror or exc)) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(str(p), f"line {exc.lineno}", "valid JSON", exc.msg) from None
    if not isinstance(data, dict):
        raise InputError(str(p), None, "a JSON object", type(data).__name__)
    return data


def parse_time(value: Any, src: str, where: str) -> int:
    """ISO 8601 UTC string -> int64 ns since 1970 (trailing ``Z`` allowed)."""
    if not isinstance(value, str):
        raise InputError(src, where, "an ISO 8601 UTC time string", repr(value))
    s = value.strip()
    if s.endswith(("Z", "z")):
        s = s[:-1]
    if s.endswith("+00:00"):
        s = s[:-6]
    try:
        t = np.datetime64(s, "ns")
    except ValueError:
        raise InputError(src, where, "an ISO 8601 UTC time such as 2008-01-01T00:00:00Z", repr(value)) from None
    if np.isnat(t):
        raise InputError(src, where, "an ISO 8601 UTC time", repr(value))
    return int(t.astype(np.int64))


def _num(tab: Any, key: str, src: str, where: str, positive: bool = False) -> float:
    if not isinstance(tab, dict) or key not in tab:
        raise InputError(src, f"key {where}.{key}" if where else f"key {key!r}", "this key to be present",
                         "it is missing")
    v = tab[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise InputError(src, f"key {where}.{key}", "a finite number", repr(v))
    if positive and float(v) <= 0:
        raise InputError(src, f"key {where}.{key}", "a positive number", repr(v))
    return float(v)


def _xyz(tab: Any, key: str, src: str, where: str, positive: bool = False,
         required: bool = True) -> np.ndarray | None:
    if not isinstance(tab, dict) or key not in tab:
        if not required:
            return None
        raise InputError(src, f"key {where}.{key}", "an object with keys x, y, z", "it is missing")
    sub = tab[key]
    if not isinstance(sub, dict):
        raise InputError(src, f"key {where}.{key}", "an object with keys x, y, z", repr(sub))
    return np.array([_num(sub, a, src, f"{where}.{key}", positive) for a in AXES])


def _angles(tab: Any, src: str, where: str, required: bool = True) -> np.ndarray | None:
    if not isinstance(tab, dict):
        if not required:
            return None
        raise InputError(src, f"key {where}", f"an object with keys {', '.join(SENSOR_ANGLE_KEYS)}", repr(tab))
    return np.array([_num(tab, k, src, where) for k in SENSOR_ANGLE_KEYS])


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


# --------------------------------------------------------------------------- rotations
def euler_rotations(angles: np.ndarray) -> np.ndarray:
    """Vectorized R(α, β, γ) of eq. (12): angles shape (..., 3) rad -> (..., 3, 3)."""
    a = np.asarray(angles, dtype=float)
    ca, sa = np.cos(a[..., 0]), np.sin(a[..., 0])
    cb, sb = np.cos(a[..., 1]), np.sin(a[..., 1])
    cg, sg = np.cos(a[..., 2]), np.sin(a[..., 2])
    r = np.empty((*a.shape[:-1], 3, 3))
    # R1(γ) R2(β) R3(α), expanded
    r[..., 0, 0] = cb * ca
    r[..., 0, 1] = cb * sa
    r[..., 0, 2] = -sb
    r[..., 1, 0] = sg * sb * ca - cg * sa
    r[..., 1, 1] = sg * sb * sa + cg * ca
    r[..., 1, 2] = sg * cb
    r[..., 2, 0] = cg * sb * ca + sg * sa
    r[..., 2, 1] = cg * sb * sa - sg * ca
    r[..., 2, 2] = cg * cb
    return r


def euler_derivatives(angles: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """∂R/∂(α, β, γ) vectorized: angles (..., 3) rad -> (..., 3, 3, 3) (derivative index first).

    Central differences of :func:`euler_rotations` (error ~h², below 1e-12 here); the
    analytic derivatives of :func:`fluxcal.geometry.rotation_derivatives` agree (tested).
    """
    a = np.asarray(angles, dtype=float)
    out = np.empty((*a.shape[:-1], 3, 3, 3))
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        out[..., k, :, :] = (euler_rotations(a + d) - euler_rotations(a - d)) / (2 * h)
    return out


def c_epsilon_derivatives(angles: np.ndarray) -> np.ndarray:
    """Analytic ∂Cε/∂(φx, φy, φz, θx, θy, θz) of eq. (3): shape (6, 3, 3), per radian."""
    p, t = np.asarray(angles[:3], float), np.asarray(angles[3:], float)
    cp, sp, ct, st = np.cos(p), np.sin(p), np.cos(t), np.sin(t)
    d = np.zeros((6, 3, 3))
    d[0, 0] = [-ct[0] * sp[0], ct[0] * cp[0], 0.0]
    d[1, 1] = [ct[1] * cp[1], -ct[1] * sp[1], 0.0]
    d[2, 2] = [ct[2] * cp[2], 0.0, -ct[2] * sp[2]]
    d[3, 0] = [-st[0] * cp[0], -st[0] * sp[0], ct[0]]
    d[4, 1] = [-st[1] * sp[1], -st[1] * cp[1], ct[1]]
    d[5, 2] = [-st[2] * sp[2], ct[2], -st[2] * cp[2]]
    return d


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
        rots = Rotation.from_matrix(euler_rotations(total))
        t0 = self.times_ns[0]
        key = (self.times_ns - t0).astype(np.float64)
        tq = np.clip((t - t0).astype(np.float64), key[0], key[-1])
        mats = Slerp(key, rots)(tq).as_matrix()
        angles = _angles_from_matrices(mats)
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


def _angles_from_matrices(m: np.ndarray) -> np.ndarray:
    """Vectorized inverse of eq. (12) (|β| < π/2): (..., 3, 3) -> (..., 3) rad."""
    beta = np.arcsin(np.clip(-m[..., 0, 2], -1.0, 1.0))
    alpha = np.arctan2(m[..., 0, 1], m[..., 0, 0])
    gamma = np.arctan2(m[..., 1, 2], m[..., 2, 2])
    return np.stack([alpha, beta, gamma], axis=-1)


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

    @property
    def n_ranges(self) -> int:
        return int(self.sensitivity.shape[0])

    @property
    def c_eps(self) -> np.ndarray:
        """Cε of eq. (3), shape (3, 3)."""
        a = self.sensor_angles_rad
        return c_epsilon(a[:3], a[3:])

    @property
    def has_temperature_model(self) -> np.ndarray:
        """Boolean per range, shape (R,)."""
        return np.isfinite(self.temperature_reference_C)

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
    ground : path
        RESULT.json of ``fluxcal ground fit`` (contract section 1).
    offsets : path
        OFFSETS.json of ``fluxcal offset fit`` or ``offset inflight`` (sections 2 and 6).
    alignment : path, optional
        ALIGNMENT.json of ``fluxcal inflight fit`` (section 4). Without it: nominal attitude.
    instrument : str or path, optional
        Profile name or file; default: the ``instrument`` key of RESULT.json, else ``selene-lmag``.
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
    gdat = read_json(ground)
    odat = read_json(offsets)
    adat = read_json(alignment) if alignment is not None else None
    if instrument is None:
        inst = gdat.get("instrument") if isinstance(gdat.get("instrument"), str) else "selene-lmag"
        try:
            profile = load_profile(inst)
        except InputError:
            profile = load_profile("selene-lmag")
    else:
        profile = load_profile(instrument)
    for d, p in ((gdat, ground), (odat, offsets), (adat, alignment)):
        if d is not None:
            _check_instrument(d, str(p), profile)
    if adat is not None:
        adat = select_alignment(adat, alignment_source, str(alignment))
    return calibration_from_dicts(gdat, odat, adat, profile,
                                  sources={"ground": str(ground), "offsets": str(offsets),
                                           "alignment": None if alignment is None else str(alignment),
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
    """Build a :class:`CalibrationSet` from the parsed contract dictionaries (see :func:`load_calibration`)."""
    sources = sources or {}
    gsrc = str(sources.get("ground") or "RESULT.json")
    osrc = str(sources.get("offsets") or "OFFSETS.json")
    asrc = str(sources.get("alignment") or "ALIGNMENT.json")
    nr = max(profile.ranges) + 1 if profile.ranges else 4
    sens = np.full((nr, 3), np.nan)
    scov = np.zeros((nr, 3, 3))
    off = np.zeros((nr, 3))
    osig = np.zeros((nr, 3))
    tref = np.full(nr, np.nan)
    oslope = np.zeros((nr, 3))
    sslope = np.zeros((nr, 3))
    granges = gdat.get("ranges")
    if not isinstance(granges, dict) or not granges:
        raise InputError(gsrc, "key 'ranges'", "an object of per-range results", repr(granges))
    for key, tab in granges.items():
        r = _range_key(key, gsrc, nr)
        w = f"ranges.{key}"
        # the sensitivities refitted at the average angles (the paper's Table 6 practice) belong with
        # Cε from those average angles; the per-range fit's own values otherwise
        at_avg = isinstance(tab, dict) and isinstance(tab.get("sensitivity_at_average_angles_nT_per_digit"), dict)
        key = "sensitivity_at_average_angles_nT_per_digit" if at_avg else "sensitivity_nT_per_digit"
        skey = "sensitivity_at_average_angles_sigma" if at_avg and isinstance(
            tab.get("sensitivity_at_average_angles_sigma"), dict) else "sensitivity_sigma"
        sens[r] = _xyz(tab, key, gsrc, w, positive=True)
        sig = _xyz(tab, skey, gsrc, w, required=False)
        scov[r] = np.diag(np.zeros(3) if sig is None else sig ** 2)
        cov = _covariance(tab.get("covariance"), gsrc, w)
        if cov is not None:
            for i in range(3):
                for j in range(3):
                    v = cov.get((f"A_{AXES[i]}", f"A_{AXES[j]}"))
                    if v is not None:
                        scov[r, i, j] = v
    # sensor angles: the average of RESULT.json (the paper's practice)
    avg = gdat.get("average")
    if not isinstance(avg, dict):
        raise InputError(gsrc, "key 'average'", "an object with sensor_angles_deg", repr(avg))
    ang = np.radians(_angles(avg.get("sensor_angles_deg"), gsrc, "average.sensor_angles_deg"))
    asig_deg = _angles(avg.get("sensor_angles_sigma_deg"), gsrc, "average.sensor_angles_sigma_deg", required=False)
    if asig_deg is None:  # propagate from the per-range sigmas of the ranges averaged
        used = avg.get("ranges_used") or list(granges)
        sig2 = []
        for r in used:
            tab = granges.get(str(r), {})
            s = _angles(tab.get("sensor_angles_sigma_deg"), gsrc, f"ranges.{r}.sensor_angles_sigma_deg",
                        required=False) if isinstance(tab, dict) else None
            if s is not None:
                sig2.append(s ** 2)
        asig_deg = np.sqrt(np.sum(sig2, axis=0)) / len(sig2) if sig2 else np.zeros(6)
    acov = np.diag(np.radians(asig_deg) ** 2)
    # offsets (and the optional temperature model); ranges absent fall back to the profile
    oranges = odat.get("ranges")
    if not isinstance(oranges, dict) or not oranges:
        raise InputError(osrc, "key 'ranges'", "an object of per-range offsets", repr(oranges))
    for r, spec in profile.ranges.items():
        off[r], osig[r] = spec.offset_nT, spec.offset_sigma_nT
    seen = set()
    for key, tab in oranges.items():
        r = _range_key(key, osrc, nr)
        seen.add(r)
        w = f"ranges.{key}"
        off[r] = _xyz(tab, "offset_nT", osrc, w)
        s = _xyz(tab, "offset_sigma_nT", osrc, w, required=False)
        osig[r] = np.zeros(3) if s is None else np.abs(s)
        tm = tab.get("temperature_model") if isinstance(tab, dict) else None
        if tm is not None:
            tw = f"{w}.temperature_model"
            tref[r] = _num(tm, "reference_C", osrc, tw)
            oslope[r] = _xyz(tm, "offset_slope_nT_per_C", osrc, tw, required=False) if isinstance(
                tm, dict) and "offset_slope_nT_per_C" in tm else 0.0
            sslope[r] = _xyz(tm, "sensitivity_rel_slope_per_C", osrc, tw, required=False) if isinstance(
                tm, dict) and "sensitivity_rel_slope_per_C" in tm else 0.0
    fallback = sorted(set(profile.ranges) - seen)
    vf = NEVER[0] if valid_from_ns is None else valid_from_ns
    vt = NEVER[1] if valid_to_ns is None else valid_to_ns
    if valid_from_ns is None and odat.get("valid_from") is not None:
        vf = parse_time(odat["valid_from"], osrc, "key 'valid_from'")
    if valid_to_ns is None and odat.get("valid_to") is not None:
        vt = parse_time(odat["valid_to"], osrc, "key 'valid_to'")
    if vt <= vf:
        raise InputError(osrc, "keys 'valid_from'/'valid_to'", "valid_to later than valid_from",
                         f"{odat.get('valid_from')!r} .. {odat.get('valid_to')!r}")
    if adat is not None:
        adat = select_alignment(adat, "events", asrc)  # a series without times: the joint estimate
    align = _alignment(adat, asrc, np.radians(profile.attitude_deg))
    prov = {"instrument": profile.name, "sources": sources, "offset_fallback_ranges": fallback,
            "offset_method": odat.get("method", "sensor flips (ground)"),
            "ground_fluxcal_version": gdat.get("fluxcal_version")}
    prov.update(provenance or {})
    return CalibrationSet(profile.name, sens, scov, off, osig, tref, oslope, sslope, ang, acov, align,
                          int(vf), int(vt), prov)


def _range_key(key: Any, src: str, nr: int) -> int:
    try:
        r = int(key)
    except (TypeError, ValueError):
        raise InputError(src, f"key ranges.{key}", f"a range number 0-{nr - 1}", repr(key)) from None
    if not 0 <= r < nr:
        raise InputError(src, f"key ranges.{key}", f"a range number 0-{nr - 1}", repr(key))
    return r


def _covariance(cov: Any, src: str, where: str) -> dict[tuple[str, str], float] | None:
    """Parse an optional ``{"parameters", "matrix"}``; keep sensitivity entries as ``A_x`` ... names."""
    if cov is None:
        return None
    w = f"{where}.covariance"
    if not isinstance(cov, dict) or not isinstance(cov.get("parameters"), list) or not isinstance(
            cov.get("matrix"), list):
        raise InputError(src, f"key {w}", "an object with 'parameters' and 'matrix'", repr(cov)[:80])
    names = [str(n) for n in cov["parameters"]]
    try:
        mat = np.array(cov["matrix"], dtype=float)
    except (TypeError, ValueError):
        raise InputError(src, f"key {w}.matrix", "a square numeric matrix", "non-numeric entries") from None
    if mat.shape != (len(names), len(names)) or not np.all(np.isfinite(mat)):
        raise InputError(src, f"key {w}.matrix", f"a finite {len(names)}x{len(names)} matrix", str(mat.shape))
    alias = {}
    for i, n in enumerate(names):
        low = n.lower()
        for a in AXES:
            if low in (f"a_{a}", f"sensitivity_{a}", f"sensitivity_nt_per_digit_{a}", f"sensitivity_nt_per_digit.{a}"):
                alias[i] = f"A_{a}"
    return {(alias[i], alias[j]): float(mat[i, j]) for i in alias for j in alias}


def _alignment(adat: dict[str, Any] | None, src: str, nominal: np.ndarray) -> Alignment:
    if adat is None:
        return Alignment.nominal(nominal)

    def one(tab: Any, where: str) -> tuple[np.ndarray, np.ndarray]:
        dev = np.radians([_num(tab, k, src, where) for k in ("alpha_deg", "beta_deg", "gamma_deg")])
        sig = tab.get("sigma") if isinstance(tab, dict) else None
        s = np.zeros(3)
        if isinstance(sig, dict):
            s = np.radians([abs(_num(sig, k, src, f"{where}.sigma".strip("."))) if k in sig else 0.0
                            for k in ("alpha_deg", "beta_deg", "gamma_deg")])
        return dev, s

    series = adat.get("series")
    if series is None:
        dev, s = one(adat, "")
        return Alignment(nominal, np.zeros(1, np.int64), dev[None], s[None], np.array([NEVER[0]]),
                         np.array([NEVER[1]]), False)
    if not isinstance(series, list) or not series:
        raise InputError(src, "key 'series'", "a non-empty list of events", repr(series)[:60])
    times, devs, sigs, vfs, vts = [], [], [], [], []
    restricted = False
    for i, ev in enumerate(series):
        w = f"series[{i}]"
        if not isinstance(ev, dict):
            raise InputError(src, f"key {w}", "an object", repr(ev)[:60])
        times.append(parse_time(ev.get("time"), src, f"key {w}.time"))
        d, s = one(ev, w)
        devs.append(d)
        sigs.append(s)
        has_f, has_t = ev.get("valid_from") is not None, ev.get("valid_to") is not None
        vfs.append(parse_time(ev["valid_from"], src, f"key {w}.valid_from") if has_f else NEVER[0])
        vts.append(parse_time(ev["valid_to"], src, f"key {w}.valid_to") if has_t else NEVER[1])
        restricted |= has_f or has_t
    order = np.argsort(times, kind="stable")
    t = np.asarray(times, np.int64)[order]
    if np.any(np.diff(t) <= 0):
        raise InputError(src, "key 'series'", "events with distinct times", "two events at the same time")
    return Alignment(nominal, t, np.asarray(devs)[order], np.asarray(sigs)[order], np.asarray(vfs, np.int64)[order],
                     np.asarray(vts, np.int64)[order], restricted)
