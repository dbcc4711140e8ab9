"""DI-flux readings: the model of one absolute observation and its parsers.

A *reading* is one set of DI-flux (declination-inclination fluxgate theodolite) observations:
the horizontal-circle readings of the azimuth mark, the four declination positions and the
four inclination positions, each with the fluxgate residual and the variometer ordinates at
its time.  The layout is that of USGS geomag-algorithms' reading JSON (contract section 9):
one reading object or a list of them, each with ``measurements`` (``measurement_type``,
``angle``, ``residual``, ``time``, ``h``, ``e``, ``z``, ``f``), ``azimuth``, ``hemisphere``,
``pier_correction``, ``scale_value``, ``metadata`` and, when already reduced, ``absolutes``.

Units and conventions
---------------------
* ``angle``: theodolite circle reading in degrees, 0 <= angle <= 360, as written by the
  observer (horizontal circle for marks and declination positions, vertical circle for the
  inclination positions).
* ``residual``: the fluxgate reading at the (near-)null position, nT (``null`` reads as 0).
* ``h``, ``e``, ``z``: variometer ordinates (H magnetic north-ish, E east, Z down), nT;
  ``f``: the scalar magnetometer's total field, nT, before the pier correction.
* ``azimuth``: geographic azimuth of the mark, degrees east of north.
* ``hemisphere``: +1 north, -1 south (the sign of the inclination, I positive downward).
* ``pier_correction``: nT, added to ``f`` to give the total field at the DI pier.
* ``time``: ISO 8601, UTC (a time without zone is UTC).

Parsing refuses bad input with the contract's one-line errors
(:class:`fluxcal.errors.InputError`: file, reading and field, expected, found).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from fluxcal.errors import InputError

__all__ = [
    "DECLINATION_TYPES",
    "INCLINATION_TYPES",
    "MARK_TYPES",
    "MEASUREMENT_TYPES",
    "Absolute",
    "Measurement",
    "Reading",
    "parse_readings",
    "read_magpy_di",
    "read_readings",
    "reading_to_dict",
]

#: Horizontal-circle readings of the azimuth mark, sensor up and down, before and after the D positions.
MARK_TYPES = ("FirstMarkUp", "FirstMarkDown", "SecondMarkUp", "SecondMarkDown")
#: The four declination positions (telescope horizontal, sensor pointing magnetic west or east).
DECLINATION_TYPES = ("WestDown", "EastDown", "WestUp", "EastUp")
#: The four inclination positions (telescope in the magnetic meridian).
INCLINATION_TYPES = ("SouthDown", "NorthUp", "SouthUp", "NorthDown")
#: Optional scale-value measurement (NorthDown with a known tilt off the null) and USGS's meridian note.
EXTRA_TYPES = ("NorthDownScale", "Meridian")
MEASUREMENT_TYPES = MARK_TYPES + DECLINATION_TYPES + INCLINATION_TYPES + EXTRA_TYPES

#: Largest field value accepted (contract: a magnitude beyond 1e6 nT is a corrupt sample).
MAX_FIELD_NT = 1.0e6
#: Largest fluxgate residual accepted at a null position, nT (the method needs |residual| << H).
MAX_RESIDUAL_NT = 5000.0


@dataclass(frozen=True)
class Measurement:
    """One theodolite position of a DI-flux reading.

    Attributes
    ----------
    measurement_type : str
        One of :data:`MEASUREMENT_TYPES`.
    angle : float, degrees
        Circle reading, 0..360.
    residual : float, nT
        Fluxgate residual at the position (0 for a true null).
    time : datetime or None
        UTC time of the position (marks have none).
    h, e, z, f : float or None, nT
        Variometer ordinates and scalar field at ``time``.
    """

    measurement_type: str
    angle: float
    residual: float = 0.0
    time: datetime | None = None
    h: float | None = None
    e: float | None = None
    z: float | None = None
    f: float | None = None

    @property
    def has_ordinates(self) -> bool:
        """True when the time and all of h, e, z, f are given."""
        return self.time is not None and None not in (self.h, self.e, self.z, self.f)


@dataclass(frozen=True)
class Absolute:
    """One absolute value and its baseline (contract section 9).

    Attributes
    ----------
    element : {"D", "H", "Z"}
    absolute : float or None
        D in degrees (east of north), H and Z in nT (Z positive down).
    baseline : float or None
        absolute - variometer ordinate (contract section 9): ``H - h``, ``Z - z`` (nT) and, for D,
        ``D - atan2(e, h)`` (degrees).
    sigma : float or None
        One-sigma uncertainty of ``absolute`` and of ``baseline`` (same units); None when the
        readings do not determine it.
    starttime, endtime : datetime or None
        First and last time of the positions the value comes from.
    valid : bool
        The observer's (or reviewer's) flag; True unless the reading says otherwise.
    baseline_usgs : float or None
        D only: the baseline in USGS geomag-algorithms' convention, ``D - atan2(e, h + H_b)``
        (degrees; the e ordinate against the baseline-corrected h axis), as USGS's reading files
        store it in ``baseline``.  It differs from ``baseline`` by ``atan2(e, h + H_b) -
        atan2(e, h)`` (about 5e-4 degrees at Boulder).  None where not known (H, Z, or a file
        that does not give it: JSON key ``baseline_usgs``).
    """

    element: str
    absolute: float | None
    baseline: float | None
    sigma: float | None = None
    starttime: datetime | None = None
    endtime: datetime | None = None
    valid: bool = True
    baseline_usgs: float | None = None


@dataclass(frozen=True)
class Reading:
    """One DI-flux reading (one set of mark, declination and inclination positions).

    Attributes
    ----------
    measurements : tuple of Measurement
        In file order.
    azimuth : float, degrees
        Geographic azimuth of the mark, east of north.
    hemisphere : {1, -1}
        +1 northern, -1 southern hemisphere.
    pier_correction : float, nT
        Added to the scalar ``f`` to give F at the DI pier.
    scale_value : float or None
        Scale value of the residuals where the reading gives one.
    metadata : dict
        Observer, theodolite, station ... as in the file.
    absolutes : tuple of Absolute
        The stored absolutes (empty when the file has none).
    index : int
        0-based position of the reading in its file (used in error messages as ``reading N``).
    extra : dict
        Other keys of the reading object, kept for output.
    """

    measurements: tuple[Measurement, ...]
    azimuth: float
    hemisphere: int = 1
    pier_correction: float = 0.0
    scale_value: float | None = None
    metadata: dict[str, Any] = field(default_factory=dict, compare=False)
    absolutes: tuple[Absolute, ...] = ()
    index: int = 0
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def of_type(self, measurement_type: str) -> tuple[Measurement, ...]:
        """The measurements of one type, in file order."""
        return tuple(m for m in self.measurements if m.measurement_type == measurement_type)

    @property
    def time(self) -> datetime | None:
        """The earliest time of the reading's positions (None when no position has one)."""
        times = [m.time for m in self.measurements if m.time is not None]
        return min(times) if times else None

    @property
    def is_blank(self) -> bool:
        """True when no declination or inclination position has a time or an ordinate.

        USGS keeps such readings (a form saved without data) with null baselines; they are
        passed through unreduced.
        """
        for m in self.measurements:
            if m.measurement_type in DECLINATION_TYPES + INCLINATION_TYPES and (
                    m.time is not None or any(v is not None for v in (m.h, m.e, m.z, m.f))):
                return False
        return True

    def absolute(self, element: str) -> Absolute | None:
        """The stored absolute of ``element`` ("D", "H" or "Z"), or None."""
        for a in self.absolutes:
            if a.element == element:
                return a
        return None


# ------------------------------------------------------------------------------------ parsing


def _where(index: int, single: bool, key: str) -> str:
    return key if single else f"reading {index}, {key}"


def _number(value: Any, source: str, where: str, lo: float, hi: float, what: str,
            nullable: bool = False) -> float | None:
    if value is None:
        if nullable:
            return None
        raise InputError(source, where, what, "null")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(source, where, what, value if not isinstance(value, (dict, list)) else type(value).__name__)
    v = float(value)
    if not math.isfinite(v):
        raise InputError(source, where, f"a finite {what}", value)
    if not lo <= v <= hi:
        raise InputError(source, where, f"{what} within [{lo:g}, {hi:g}]", value)
    return v


def _required(value: Any, source: str, where: str, lo: float, hi: float, what: str) -> float:
    """A number that must be given (``null`` refused), within [lo, hi]."""
    v = _number(value, source, where, lo, hi, what)
    if v is None:  # _number refuses null unless nullable; kept for the type
        raise InputError(source, where, what, "null")
    return v


def parse_time(value: Any, source: str, where: str) -> datetime | None:
    """An ISO 8601 time (``Z`` or an offset allowed; naive is UTC) as an aware UTC datetime.

    Raises
    ------
    InputError
        Not a string or not ISO 8601.
    """
    if value is None:
        return None
    if not isinstance(value, str):
        raise InputError(source, where, "an ISO 8601 time string or null", value)
    from fluxcal.io.tt2000 import TimeError, parse_iso

    try:  # offsets converted; a leap second 23:59:60 its day's last microsecond; years 1678-2261
        ns, _ = parse_iso(value)
    except TimeError as exc:
        raise InputError(source, where, exc.expected, value) from None
    return datetime(1970, 1, 1, tzinfo=UTC) + timedelta(microseconds=ns // 1000)


def _measurement(obj: Any, source: str, where: str) -> Measurement:
    if not isinstance(obj, dict):
        raise InputError(source, where, "a measurement object", type(obj).__name__)
    mtype = obj.get("measurement_type")
    if mtype not in MEASUREMENT_TYPES:
        raise InputError(source, f"{where}.measurement_type", "one of " + ", ".join(MEASUREMENT_TYPES),
                         "missing" if mtype is None else mtype)
    angle = _required(obj.get("angle", 0.0), source, f"{where} ({mtype}).angle", 0.0, 360.0,
                      "a circle reading in degrees")
    residual = _number(obj.get("residual"), source, f"{where} ({mtype}).residual", -MAX_RESIDUAL_NT,
                       MAX_RESIDUAL_NT, "a fluxgate residual in nT", nullable=True)
    time = parse_time(obj.get("time"), source, f"{where} ({mtype}).time")
    ords = {}
    for k in ("h", "e", "z", "f"):
        ords[k] = _number(obj.get(k), source, f"{where} ({mtype}).{k}", -MAX_FIELD_NT, MAX_FIELD_NT,
                          "a variometer ordinate in nT", nullable=True)
    if ords["f"] is not None and ords["f"] <= 0.0:
        raise InputError(source, f"{where} ({mtype}).f", "a positive total field in nT", obj.get("f"))
    return Measurement(measurement_type=mtype, angle=float(angle), residual=residual or 0.0, time=time, **ords)


def _absolute(obj: Any, source: str, where: str) -> Absolute:
    if not isinstance(obj, dict):
        raise InputError(source, where, "an absolute object", type(obj).__name__)
    element = obj.get("element")
    if element not in ("D", "H", "Z"):
        raise InputError(source, f"{where}.element", "'D', 'H' or 'Z'", element)
    bound = 360.0 if element == "D" else MAX_FIELD_NT
    vals = {k: _number(obj.get(k), source, f"{where} ({element}).{k}", -bound, bound,
                       "a number", nullable=True) for k in ("absolute", "baseline", "sigma", "baseline_usgs")}
    valid = obj.get("valid", True)
    if not isinstance(valid, bool):
        raise InputError(source, f"{where} ({element}).valid", "true or false", valid)
    return Absolute(element=element, absolute=vals["absolute"], baseline=vals["baseline"], sigma=vals["sigma"],
                    starttime=parse_time(obj.get("starttime"), source, f"{where} ({element}).starttime"),
                    endtime=parse_time(obj.get("endtime"), source, f"{where} ({element}).endtime"), valid=valid,
                    baseline_usgs=vals["baseline_usgs"])


_READING_KEYS = ("measurements", "azimuth", "hemisphere", "pier_correction", "scale_value", "metadata", "absolutes")


def _reading(obj: Any, source: str, index: int, single: bool) -> Reading:
    def w(key: str) -> str:
        return _where(index, single, key)

    if not isinstance(obj, dict):
        raise InputError(source, w("value") if single else f"reading {index}", "a reading object",
                         type(obj).__name__)
    meta = obj.get("metadata") or {}
    if not isinstance(meta, dict):
        raise InputError(source, w("metadata"), "an object", type(meta).__name__)
    ms = obj.get("measurements")
    if not isinstance(ms, list):
        raise InputError(source, w("measurements"), "a list of measurements",
                         "missing" if ms is None else type(ms).__name__)
    measurements = tuple(_measurement(m, source, w(f"measurements[{i}]")) for i, m in enumerate(ms))
    az = obj.get("azimuth", meta.get("mark_azimuth"))
    azimuth = _required(az, source, w("azimuth"), 0.0, 360.0, "the mark azimuth in degrees (east of north)")
    hemi = obj.get("hemisphere", 1)
    if isinstance(hemi, bool) or hemi not in (1, -1):
        raise InputError(source, w("hemisphere"), "1 (north) or -1 (south)", hemi)
    pier = obj.get("pier_correction", meta.get("pier_correction", 0.0))
    pier_correction = _required(0.0 if pier is None else pier, source, w("pier_correction"), -MAX_FIELD_NT,
                                MAX_FIELD_NT, "a pier correction in nT")
    scale = _number(obj.get("scale_value"), source, w("scale_value"), -MAX_FIELD_NT, MAX_FIELD_NT,
                    "a scale value", nullable=True)
    abs_list = obj.get("absolutes") or []
    if not isinstance(abs_list, list):
        raise InputError(source, w("absolutes"), "a list", type(abs_list).__name__)
    absolutes = tuple(_absolute(a, source, w(f"absolutes[{i}]")) for i, a in enumerate(abs_list))
    extra = {k: v for k, v in obj.items() if k not in _READING_KEYS}
    return Reading(measurements=measurements, azimuth=float(azimuth), hemisphere=int(hemi),
                   pier_correction=float(pier_correction), scale_value=scale, metadata=dict(meta),
                   absolutes=absolutes, index=index, extra=extra)


def parse_readings(doc: Any, source: str) -> tuple[Reading, ...]:
    """Readings from a parsed JSON document (one reading object or a non-empty list).

    Parameters
    ----------
    doc : dict or list
        The document.
    source : str
        The file name used in error messages.

    Returns
    -------
    tuple of Reading
        In file order; ``Reading.index`` is the position in the list (0 for a single object).

    Raises
    ------
    InputError
        A missing or mistyped key, an unknown measurement type, an angle outside 0..360, a
        non-finite number, a malformed time, an empty list.
    """
    if isinstance(doc, dict):
        return (_reading(doc, source, 0, True),)
    if not isinstance(doc, list):
        raise InputError(source, None, "a reading object or a list of readings", type(doc).__name__)
    if not doc:
        raise InputError(source, None, "at least one reading", "an empty list")
    return tuple(_reading(r, source, i, False) for i, r in enumerate(doc))


def read_readings(path: str | os.PathLike[str]) -> tuple[Reading, ...]:
    """Read a USGS-layout reading JSON file (contract section 9).

    Raises
    ------
    InputError
        Unreadable, not JSON, or any problem :func:`parse_readings` refuses.
    """
    from fluxcal.io.limits import load_json

    return parse_readings(load_json(path, "reading JSON file"), str(path))


# ------------------------------------------------------------------------------------ output


def _iso(t: datetime | None) -> str | None:
    return None if t is None else t.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z"


def _measurement_dict(m: Measurement) -> dict[str, Any]:
    return {"measurement_type": m.measurement_type, "angle": m.angle, "residual": m.residual, "time": _iso(m.time),
            "h": m.h, "e": m.e, "z": m.z, "f": m.f}


def absolute_to_dict(a: Absolute) -> dict[str, Any]:
    """One absolute in the contract's layout (times ISO 8601 UTC), plus ``baseline_usgs`` where known."""
    d: dict[str, Any] = {"element": a.element, "absolute": a.absolute, "baseline": a.baseline, "sigma": a.sigma,
                         "starttime": _iso(a.starttime), "endtime": _iso(a.endtime), "valid": a.valid}
    if a.baseline_usgs is not None:
        d["baseline_usgs"] = a.baseline_usgs
    return d


def reading_to_dict(r: Reading, absolutes: Sequence[Absolute] | None = None,
                    extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """A reading as a JSON object in USGS's layout, with ``absolutes`` replaced when given.

    Parameters
    ----------
    r : Reading
    absolutes : sequence of Absolute, optional
        The absolutes to write (default: the stored ones).
    extra : mapping, optional
        Further keys (fluxcal's own, e.g. ``"reduction"``), written after the standard ones.
    """
    out: dict[str, Any] = {
        "absolutes": [absolute_to_dict(a) for a in (r.absolutes if absolutes is None else absolutes)],
        "azimuth": r.azimuth,
        "hemisphere": r.hemisphere,
        "measurements": [_measurement_dict(m) for m in r.measurements],
        "metadata": dict(r.metadata),
        "pier_correction": r.pier_correction,
        "scale_value": r.scale_value,
    }
    out.update(r.extra)
    if extra:
        out.update(extra)
    return out


# ------------------------------------------------------------------------------------ MagPy's DI text


def read_text_lines(path: str | os.PathLike[str], what: str, encoding: str) -> list[str]:
    """The lines of a small text file read with the bounded reader (:mod:`fluxcal.io.limits`).

    Raises
    ------
    InputError
        Missing, not a regular file, too large, or not decodable as ``encoding``.
    """
    from fluxcal.io.limits import read_document

    try:
        return read_document(path, what).decode(encoding).splitlines()
    except UnicodeDecodeError:
        raise InputError(str(path), None, f"{what} in {encoding.upper()}", "undecodable bytes") from None


#: MagPy DI text (``# MagPy Absolutes``): the 16 position lines, two per position, in the order of MagPy's
#: sheet, as the measurement types of this module.  The order and faces follow from the geometry of
#: MagPy's own example (the circle readings against the mark): positions 1-4 point magnetic east, west,
#: east, west with the vertical circle at 90 (sensor down) then 270 (up); positions 5-8 are, by their
#: vertical-circle readings, NorthUp, SouthDown, NorthDown, SouthUp.  With this mapping MagPy's residual
#: signs (its default ``residualsign=1``) are USGS's: + for east in declination, the table of
#: :mod:`fluxcal.observatory.absolutes` in inclination.
MAGPY_POSITIONS = ("EastDown", "WestDown", "EastUp", "WestUp", "NorthUp", "SouthDown", "NorthDown", "SouthUp")
#: MagPy's mark line: eight readings, two each of mark up, down, up, down (First, First, Second, Second).
MAGPY_MARKS = ("FirstMarkUp", "FirstMarkUp", "FirstMarkDown", "FirstMarkDown",
               "SecondMarkUp", "SecondMarkUp", "SecondMarkDown", "SecondMarkDown")


def read_magpy_di(path: str | os.PathLike[str], variometer: Any, pier_correction: float = 0.0) -> Reading:
    """Read one MagPy DI text file (``# MagPy Absolutes``) with the variometer ordinates at each position.

    Parameters
    ----------
    path : path-like
        The DI file: ``# Abs-...`` header lines (``Abs-AzimuthMark`` degrees, ``Abs-TheoUnit`` deg or
        gon), ``Miren:`` with eight mark readings, ``Positions:`` with 16 lines
        ``YYYY-MM-DD_HH:MM:SS horizontal vertical residual`` (two per position, MagPy's order) and an
        optional 17th, the scale-value reading (SouthUp tilted off its null).
    variometer : fluxcal.io.geomag.GeomagSeries
        HEZ variometer with F (e.g. an IAGA-2002 second file): the ordinates are the samples at each
        position's time (the nearest sample within half the sampling interval).
    pier_correction : float, nT
        Added to the variometer file's F (MagPy's ``deltaF``; 0 by default, as MagPy's).

    Returns
    -------
    Reading
        The NorthDownScale pair (the last SouthUp line and the scale line) is added when the file has it.

    Raises
    ------
    InputError
        A malformed line, a wrong number of readings, an angle unit other than deg/gon, a position
        time the variometer does not cover, a variometer without H, E, Z and F.
    """
    import numpy as np

    src = str(path)
    lines = read_text_lines(path, "MagPy DI text file", "utf-8")
    if not lines or not lines[0].startswith("# MagPy Absolutes"):
        raise InputError(src, "line 1", "'# MagPy Absolutes'", lines[0] if lines else "an empty file")
    head: dict[str, str] = {}
    section = ""
    marks: list[tuple[int, float]] = []
    positions: list[tuple[int, datetime, float, float, float]] = []
    for no, line in enumerate(lines, start=1):
        if line.startswith("#"):
            key, sep, value = line[1:].partition(":")
            if sep:
                head[key.strip()] = value.strip()
            continue
        if line.strip().endswith(":") and " " not in line.strip():
            section = line.strip()[:-1]
            continue
        if not line.strip():
            continue
        tok = line.split()
        if section == "Miren":
            try:
                marks.extend((no, float(t)) for t in tok)
            except ValueError:
                raise InputError(src, f"line {no}", "mark readings (numbers)", line) from None
        elif section == "Positions":
            if len(tok) < 4:
                raise InputError(src, f"line {no}", "'YYYY-MM-DD_HH:MM:SS horizontal vertical residual'", line)
            t = parse_time(tok[0].replace("_", "T", 1), src, f"line {no}")
            if t is None:  # a string always parses to a time or is refused; kept for the type
                raise InputError(src, f"line {no}", "a position time", tok[0])
            try:
                hc, vc, res = float(tok[1]), float(tok[2]), float(tok[3])
            except ValueError:
                raise InputError(src, f"line {no}", "numbers for the horizontal, vertical and residual readings",
                                 line) from None
            positions.append((no, t, hc, vc, res))
    unit = head.get("Abs-TheoUnit", "deg").lower()
    if unit not in ("deg", "gon"):
        raise InputError(src, "Abs-TheoUnit", "deg or gon", unit)
    factor = 0.9 if unit == "gon" else 1.0
    if len(marks) != 8:
        raise InputError(src, "Miren", "eight mark readings", f"{len(marks)}")
    if len(positions) not in (16, 17):
        raise InputError(src, "Positions", "16 position lines (17 with the scale-value reading)", f"{len(positions)}")
    try:
        azimuth = float(head.get("Abs-AzimuthMark", "")) * factor
    except ValueError:
        raise InputError(src, "Abs-AzimuthMark", "the mark azimuth in degrees", head.get("Abs-AzimuthMark")) from None
    need = [e for e in ("H", "E", "Z", "F") if e not in variometer.elements]
    if need:
        raise InputError(variometer.source or "variometer", None, "an HEZ variometer series with F",
                         "no " + ", ".join(need))
    vt = variometer.time.astype("datetime64[ns]").astype(np.int64)
    half = 0.5e9 * (variometer.interval_s or 1.0)

    def ordinates(no: int, t: datetime) -> dict[str, float]:
        ns = int((t.replace(tzinfo=None) - datetime(1970, 1, 1)).total_seconds() * 1e9)
        i = int(np.clip(np.searchsorted(vt, ns), 1, vt.size - 1)) if vt.size > 1 else 0
        j = i if vt.size == 1 or abs(vt[i] - ns) <= abs(vt[i - 1] - ns) else i - 1
        if abs(vt[j] - ns) > half:
            raise InputError(src, f"line {no}", f"a time the variometer {variometer.source or ''} covers".strip(),
                             t.strftime("%Y-%m-%dT%H:%M:%SZ"))
        vals = {k: float(variometer.elements[k][j]) for k in ("H", "E", "Z", "F")}
        bad = [k for k, v in vals.items() if not math.isfinite(v)]
        if bad:
            raise InputError(variometer.source or "variometer", t.strftime("%Y-%m-%dT%H:%M:%SZ"),
                             "variometer samples at the DI position", "missing " + ", ".join(bad))
        return {"h": vals["H"], "e": vals["E"], "z": vals["Z"], "f": vals["F"]}

    def angle(no: int, v: float, what: str) -> float:
        a = v * factor
        if not 0.0 <= a <= 360.0:
            raise InputError(src, f"line {no}", f"a {what} circle reading within [0, 360] degrees", v)
        return a

    ms: list[Measurement] = [Measurement(mt, angle(no, v, "mark")) for mt, (no, v) in zip(MAGPY_MARKS, marks,
                                                                                          strict=True)]
    for k, (no, t, hc, vc, res) in enumerate(positions[:16]):
        mtype = MAGPY_POSITIONS[k // 2]
        if k < 8:
            ms.append(Measurement(mtype, angle(no, hc, "horizontal"), res, t, **ordinates(no, t)))
        else:
            ms.append(Measurement(mtype, angle(no, vc, "vertical"), res, t, **ordinates(no, t)))
    if len(positions) == 17:
        last = next(m for m in reversed(ms) if m.measurement_type == "SouthUp")
        no, t, hc, vc, res = positions[16]
        ms.append(Measurement("NorthDownScale", last.angle, last.residual, last.time, last.h, last.e, last.z, last.f))
        ms.append(Measurement("NorthDownScale", angle(no, vc, "vertical"), res, t, **ordinates(no, t)))
    meta = {"observer": head.get("Abs-Observer", ""), "theodolite": head.get("Abs-Theodolite", ""),
            "electronics": head.get("Abs-FGSensor", ""), "pier_name": head.get("Abs-Pillar", ""),
            "station": variometer.station if isinstance(variometer.station, str) else "",
            "source": "MagPy DI " + Path(src).name}
    return Reading(measurements=tuple(ms), azimuth=azimuth, hemisphere=1, pier_correction=float(pier_correction),
                   metadata=meta)
