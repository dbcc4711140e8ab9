"""ALIGNMENT.json of ``inflight fit`` (contract section 4): :class:`AlignmentDocument`, :class:`AlignmentEvent`.

Deviations are the Euler angles (α, β, γ) of eq. (12), degrees, added to the profile's nominal attitude
(``B_mag = R B_sc``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from fluxcal.calibration.documents._common import (
    EULER_KEYS,
    POSITION_KEYS,
    _copy_json,
    _Document,
    _instrument,
    _is_num,
    _join,
    _key,
    _num,
    _optional_time,
    _ro,
)
from fluxcal.errors import InputError
from fluxcal.io import bounds


# --------------------------------------------------------------------------- ALIGNMENT.json
@dataclass(frozen=True, eq=False)
class AlignmentEvent:
    """One entry of ALIGNMENT.json's ``series`` (per-event alignment placed in time).

    Attributes
    ----------
    event : str or None
    time_ns : int or None
        Event time, int64 ns since 1970 (None: the EVENTS.csv had no absolute times).
    deviation_deg, sigma_deg : ndarray, shape (3,), deg
        (α, β, γ) deviations from the nominal attitude and their sigmas (zeros when absent).
    valid_from_ns, valid_to_ns : int or None
    """

    event: str | None
    time_ns: int | None
    deviation_deg: NDArray[np.float64]
    sigma_deg: NDArray[np.float64]
    valid_from_ns: int | None = None
    valid_to_ns: int | None = None


def _euler(tab: Any, src: str, where: str, held: tuple[str, ...] = ()) -> tuple[NDArray[np.float64],
                                                                             NDArray[np.float64]]:
    dev = [0.0 if k in held and k not in tab else _num(tab, k, src, where) for k in EULER_KEYS]
    for k, v in zip(EULER_KEYS, dev, strict=True):
        bounds.check_angles(v, src, _key(_join(where, k)))
    sig = tab.get("sigma") if isinstance(tab, dict) else None
    s = np.zeros(3)
    if sig is not None:
        if not isinstance(sig, dict):
            raise InputError(src, _key(_join(where, "sigma")), "an object of one-sigma values", repr(sig)[:80])
        s = np.array([abs(_num(sig, k, src, _join(where, "sigma")) or 0.0) if k in sig else 0.0 for k in EULER_KEYS])
    return _ro(dev), _ro(s)


def _series_fast(series_raw: list[Any]) -> tuple[AlignmentEvent, ...] | None:
    """ALIGNMENT.json's ``series`` as :meth:`AlignmentDocument.from_dict` parses it entry by entry, in one lean
    pass, or None where an entry needs the full checks (anything refused, and values of unusual types: JSON
    ints, dict subclasses, ``+``/``-`` years), which then name the first problem.

    Accepted here exactly what the full checks accept: objects whose angles (and ``sigma`` entries) are finite
    floats, angles within :data:`fluxcal.io.bounds.MAX_ANGLE_DEG`, times strings that
    :func:`parse_time` takes (the same ``np.datetime64`` parse and year test).
    """
    isfinite, dt64, limit = math.isfinite, np.datetime64, bounds.MAX_ANGLE_DEG
    vals: list[float] = []          # 6 per entry: the angles, then |sigma|
    texts: list[str] = []           # each time string as parsed (stripped, no Z / +00:00)
    parsed: list[np.datetime64] = []
    slots: list[int | None] = []    # 3 per entry: index into parsed, or None
    labels: list[str | None] = []
    for ev in series_raw:
        if type(ev) is not dict:
            return None
        for k in EULER_KEYS:
            v = ev.get(k)
            if type(v) is not float or not isfinite(v) or not abs(v) <= limit:
                return None
            vals.append(v)
        sig = ev.get("sigma")
        if sig is None:
            vals += (0.0, 0.0, 0.0)
        elif type(sig) is dict:
            for k in EULER_KEYS:
                v = sig[k] if k in sig else 0.0
                if type(v) is not float or not isfinite(v):
                    return None
                vals.append(abs(v))
        else:
            return None
        for k in ("time", "valid_from", "valid_to"):
            v = ev.get(k)
            if v is None:
                slots.append(None)
                continue
            if type(v) is not str:
                return None
            t = v.strip()
            if t.endswith(("Z", "z")):
                t = t[:-1]
            if t.endswith("+00:00"):
                t = t[:-6]
            if not t[:4].isdigit():
                return None
            try:
                parsed.append(dt64(t, "ns"))
            except ValueError:
                return None
            texts.append(t)
            slots.append(len(parsed) - 1)
        lab = ev.get("event")
        labels.append(None if lab is None else str(lab))
    ns = np.array(parsed, dtype="datetime64[ns]")
    if np.any(np.isnat(ns)):
        return None
    years = (ns.astype("datetime64[Y]").astype(np.int64) + 1970).tolist()
    if any(int(t[:4]) != y for t, y in zip(texts, years)):   # check_time_span: numpy wraps other years
        return None
    ints = ns.astype(np.int64).tolist()
    table = np.array(vals, dtype=float).reshape(-1, 6)
    table.setflags(write=False)   # read-only views, as _ro gives
    tv = [None if j is None else ints[j] for j in slots]
    return tuple(AlignmentEvent(lab, tv[3 * i], table[i, :3], table[i, 3:], tv[3 * i + 1], tv[3 * i + 2])
                 for i, lab in enumerate(labels))


@dataclass(frozen=True, eq=False)
class AlignmentDocument(_Document):
    """ALIGNMENT.json of ``fluxcal inflight fit`` (contract section 4, plus the series and trend extras).

    Attributes
    ----------
    deviation_deg, sigma_deg : ndarray, shape (3,), deg
        The joint estimate of (α, β, γ) (deviations from the profile's nominal attitude) and one-sigma.
    position_deviation_m : dict of str to float
        The free ones of ``dx_m, dy_m, dz_m``.
    chi2_reduced : float or None
    series : tuple of AlignmentEvent, or None
    instrument : str or None
    raw : dict
    source : str
    """

    KIND: ClassVar[str] = "ALIGNMENT.json"
    deviation_deg: NDArray[np.float64]
    sigma_deg: NDArray[np.float64]
    position_deviation_m: dict[str, float]
    chi2_reduced: float | None
    series: tuple[AlignmentEvent, ...] | None
    instrument: str | None
    raw: dict[str, Any] = field(repr=False)
    source: str = "ALIGNMENT.json"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | None = None) -> AlignmentDocument:
        """Validate and parse an ALIGNMENT.json object.

        Required: ``alpha_deg, beta_deg, gamma_deg`` (the joint estimate), unless a non-empty ``series``
        carries the alignment or the document's ``free`` list says an angle was held at the nominal attitude
        (then its deviation is 0); each series entry needs the three angles, and its ``time`` / ``valid_*``
        must be ISO 8601 when present.
        """
        return cls._parse(data, source, own=False)

    @classmethod
    def _parse(cls, data: Mapping[str, Any], source: str | None, own: bool) -> AlignmentDocument:
        """:meth:`from_dict`'s checks; ``own``: ``data`` is a fresh dict nobody else holds (:meth:`from_fit`),
        kept as ``raw`` without the deep copy that protects a caller's dict."""
        src = source or cls.KIND
        if not isinstance(data, Mapping):
            raise InputError(src, None, "a JSON object", type(data).__name__)
        d = dict(data)
        inst = _instrument(d, src)
        series_raw = d.get("series")
        series = None
        if series_raw is not None:
            if not isinstance(series_raw, list) or not series_raw:
                raise InputError(src, _key("series"), "a non-empty list of events", repr(series_raw)[:60])
            series = _series_fast(series_raw)
            if series is None:   # something to refuse (or an unusual value): the checks one by one name it
                evs = []
                for i, ev in enumerate(series_raw):
                    w = f"series[{i}]"
                    if not isinstance(ev, dict):
                        raise InputError(src, _key(w), "an object", repr(ev)[:60])
                    t = _optional_time(ev, "time", src, w)
                    dev, sig = _euler(ev, src, w)
                    lab = ev.get("event")
                    evs.append(AlignmentEvent(None if lab is None else str(lab), t, dev, sig,
                                              _optional_time(ev, "valid_from", src, w),
                                              _optional_time(ev, "valid_to", src, w)))
                series = tuple(evs)
        free = d.get("free")
        held: tuple[str, ...] = ()
        if isinstance(free, list) and all(isinstance(f, str) for f in free):
            held = tuple(k for k in EULER_KEYS if k not in free)  # angles held at the nominal attitude
        if series is not None and not all(k in d for k in EULER_KEYS):
            dev, sig = _ro(np.zeros(3)), _ro(np.zeros(3))
        else:
            dev, sig = _euler(d, src, "", held)
        pos = {k: float(_num(d, k, src, "") or 0.0) for k in POSITION_KEYS if k in d}
        chi = _num(d, "chi2_reduced", src, "", required=False) if d.get("chi2_reduced") is not None else None
        return cls(dev, sig, pos, chi, series, inst, d if own else _copy_json(d), src)

    @classmethod
    def from_fit(cls, fit: Any, instrument: str, version: str = "", bandwidth_s: float | None = None,
                 source: str = "ALIGNMENT.json") -> AlignmentDocument:
        """The document of an in-flight alignment fit in memory (:func:`fluxcal.inflight.alignment_document`),
        checked as :meth:`from_dict` checks a file (the fresh dict is kept without a copy)."""
        from fluxcal.inflight import alignment_document

        return cls._parse(alignment_document(fit, instrument, version, bandwidth_s=bandwidth_s), source, own=True)

    def to_json(self, path: str | os.PathLike[str] | None = None) -> str:
        """JSON text of the document, the bytes of :meth:`_Document.to_json` (indented; NaN and inf become
        ``null``) by :func:`fluxcal.io.jsontext.dumps_indented`; written atomically to ``path`` when given."""
        from fluxcal.io.atomic import write_text
        from fluxcal.io.jsontext import dumps_indented

        text = dumps_indented(self.raw)
        if path is not None:
            write_text(path, text)
        return text

    @classmethod
    def check_raw_bounds(cls, data: Mapping[str, Any], source: str, profile: Any) -> None:
        """The joint deviations (α, β, γ) and those of each ``events`` entry within ±10 degrees."""
        for key in EULER_KEYS:
            if _is_num(data.get(key)):
                bounds.check_angles([bounds.finite_or_inf(data[key])], source, f"key '{key}'")
        events = data.get("events")
        for i, ev in enumerate(events if isinstance(events, list) else []):
            if isinstance(ev, dict):
                for key in EULER_KEYS:
                    if _is_num(ev.get(key)):
                        bounds.check_angles([bounds.finite_or_inf(ev[key])], source, f"key 'events.{i}.{key}'")

    @property
    def deviation_rad(self) -> NDArray[np.float64]:
        """:attr:`deviation_deg` in rad, shape (3,)."""
        return _ro(np.radians(self.deviation_deg))

    @property
    def sigma_rad(self) -> NDArray[np.float64]:
        """:attr:`sigma_deg` in rad, shape (3,)."""
        return _ro(np.radians(self.sigma_deg))

    @property
    def is_series(self) -> bool:
        """Whether the document carries a series the chain interpolates in time (events with times)."""
        return self.series is not None and any(e.time_ns is not None for e in self.series)

    def select(self, source: str = "events") -> AlignmentDocument:
        """The alignment the telemetry chain interpolates.

        Parameters
        ----------
        source : {"events", "trend", "joint"}
            ``events``: the per-event ``series`` (unchanged); ``trend``: the series entries with their angles
            and sigmas replaced by the smoothed ``trend`` points at the same events (validity kept);
            ``joint``: the joint estimate only (``series`` and ``trend`` dropped).  A series without absolute
            times (EVENTS.csv without ``utc``) cannot be placed in time, so the joint estimate is used.

        Raises
        ------
        InputError
            An unknown ``source``; ``trend`` without one smoothed point per event; a series where some
            events have a time and others not.
        """
        if source not in ("events", "trend", "joint"):
            raise InputError("--alignment-source", None, "one of events, trend, joint", repr(source))
        joint = {k: v for k, v in self.raw.items() if k not in ("series", "trend")}
        if source == "joint" or self.series is None or not self.is_series:
            return AlignmentDocument.from_dict(joint, self.source) if self.series is not None else self
        for i, e in enumerate(self.series):
            if e.time_ns is None:
                raise InputError(self.source, _key(f"series[{i}].time"), "an ISO 8601 UTC time string", "None")
        if source == "events":
            return self
        trend = self.raw.get("trend")
        points = trend.get("points") if isinstance(trend, dict) else None
        series = self.raw["series"]
        if not isinstance(points, list) or len(points) != len(series):
            raise InputError(self.source, _key("trend.points"),
                             "one smoothed point per series entry (--alignment-source trend)", "no matching trend")
        merged = []
        for ev, pt in zip(series, points):
            if not isinstance(pt, dict):
                raise InputError(self.source, _key("trend.points"), "objects", repr(pt)[:60])
            one = dict(ev)
            for k in (*EULER_KEYS, "sigma"):
                if k in pt:
                    one[k] = pt[k]
            merged.append(one)
        return AlignmentDocument.from_dict({**joint, "series": merged}, self.source)
