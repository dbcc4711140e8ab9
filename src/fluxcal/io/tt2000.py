"""Exact conversions between UTC (with leap seconds), ISO 8601 text and CDF TT2000 (int64 ns), for every
CDF fluxcal reads or writes (L0, L1, IMAP L1A/L1B, IMAP's calibration CDF, ImagCDF, ``fluxcal info``).

Time scales and conventions
---------------------------
* **TT2000** counts SI nanoseconds since J2000 (2000-01-01T12:00:00 TT) *including* leap seconds; it is
  the exact time of a CDF epoch, and fluxcal keeps it (``epoch_tt2000``) wherever a CDF epoch is read
  and writes it back unchanged.
* **UTC ns** (``time_ns``, ``datetime64[ns]``) counts nanoseconds since 1970-01-01T00:00:00 UTC with
  86 400 s in every day (POSIX): it has no name for the leap second 23:59:60.  A sample *inside* a
  leap second is given the last nanosecond of its day, ``23:59:59.999999999`` (so UTC ns never
  decrease); its exact time stays in TT2000 and in the ISO text (``23:59:60.5``) this module writes.
* The offset ``TT2000 - UTC ns`` changes only at UTC midnights; it is taken from
  :func:`cdflib.cdfepoch.compute_tt2000` (cdflib's leap-second table) once per distinct day and applied
  vectorized (cdflib's own per-element conversion is ~100x slower).  A day that ends with a leap
  second is one whose next day's offset is exactly 1 s larger.

Representable spans (refused outside, before any arithmetic, so nothing wraps): UTC ns hold the years
1678-2261 (:data:`YEAR_MIN`, :data:`YEAR_MAX`); TT2000 values are read from 1708 (the first whole year
int64 TT2000 holds) to 2261.
"""

from __future__ import annotations

import datetime as _dt
import functools
import re

import numpy as np

from fluxcal.errors import FluxcalError

__all__ = ["TT2000_YEAR_MIN", "YEAR_MAX", "YEAR_MIN", "TimeError", "datetime64_to_tt2000", "day_ends_with_leap_second",
           "describe_tt2000",
           "leap_second_days", "parse_iso", "parse_iso_array", "tt2000_to_datetime64", "tt2000_to_iso"]

_DAY_NS = 86_400_000_000_000
_SEC = 1_000_000_000
_INT64_MIN = np.iinfo(np.int64).min
#: The whole years UTC ns since 1970 (int64, ``datetime64[ns]``) can hold.
YEAR_MIN, YEAR_MAX = 1678, 2261
#: The first whole year an int64 TT2000 can hold (its minimum is 1707-09-22).
TT2000_YEAR_MIN = 1708
_EPOCH_ORD = _dt.date(1970, 1, 1).toordinal()
_DAY_LO = _dt.date(YEAR_MIN, 1, 1).toordinal() - _EPOCH_ORD      # first day of the UTC ns span
_DAY_HI = _dt.date(YEAR_MAX + 1, 1, 1).toordinal() - _EPOCH_ORD  # first day after it
_TT_DAY_LO = _dt.date(TT2000_YEAR_MIN, 1, 1).toordinal() - _EPOCH_ORD
_OFF_GUESS = -946_727_935_816_000_000  # TT2000 - UTC ns near J2000 (within a minute for all years)


class TimeError(FluxcalError):
    """A time that fluxcal cannot represent exactly (a :class:`~fluxcal.errors.FluxcalError`, so a reader
    that does not name its file still ends in one line and exit 2; the readers re-raise it as an
    :class:`~fluxcal.errors.InputError` naming the file, record and value).

    Attributes
    ----------
    expected : str
        What was expected (the middle part of an :class:`~fluxcal.errors.InputError`).
    index : int
        The element of the array (0 for a scalar).
    shown : str
        The offending value as it is to be shown.
    """

    def __init__(self, expected: str, shown: str, index: int = 0) -> None:
        self.expected, self.shown, self.index = expected, shown, index
        super().__init__(f"expected {expected}, found {shown}")


@functools.lru_cache(maxsize=8192)
def _day_offset(day: int) -> int:
    """``TT2000 - UTC ns`` at the start of UTC day number ``day`` (days since 1970-01-01)."""
    import cdflib

    d = _dt.date.fromordinal(day + _EPOCH_ORD)
    tt = int(cdflib.cdfepoch.compute_tt2000([d.year, d.month, d.day, 0, 0, 0, 0, 0, 0]))
    return tt - day * _DAY_NS


def _offsets(days: np.ndarray) -> np.ndarray:
    days = np.asarray(days, np.int64)
    lo, hi = (int(days.min()), int(days.max())) if days.size else (0, 0)
    if lo == hi:  # the usual chunk: one UTC day, no sort needed
        return np.full(days.shape, _day_offset(lo), dtype=np.int64)
    uniq, inv = np.unique(days, return_inverse=True)
    table = np.array([_day_offset(int(d)) for d in uniq], dtype=np.int64)
    return table[inv].reshape(days.shape)


def _ends_leap(day: int) -> bool:
    """Whether UTC day ``day`` ends with a (positive) leap second, 23:59:60."""
    return _DAY_LO <= day < _DAY_HI - 1 and _day_offset(day + 1) - _day_offset(day) == _SEC


def day_ends_with_leap_second(day: int) -> bool:
    """Whether UTC day number ``day`` (days since 1970-01-01) ends with a leap second, 23:59:60."""
    return _ends_leap(int(day))


def leap_second_days(first_year: int = 1972, last_year: int = 2030) -> list[str]:
    """The UTC dates ``YYYY-MM-DD`` whose last minute has 61 seconds (cdflib's leap-second table).

    Parameters
    ----------
    first_year, last_year : int
        The years searched (leap seconds fall on 30 June or 31 December only).
    """
    out = []
    for y in range(first_year, last_year + 1):
        for m, d in ((6, 30), (12, 31)):
            day = _dt.date(y, m, d).toordinal() - _EPOCH_ORD
            if _ends_leap(day):
                out.append(f"{y:04d}-{m:02d}-{d:02d}")
    return out


@functools.cache
def _tt_span() -> tuple[int, int]:
    """TT2000 at 1708-01-01T00:00:00 and at 2262-01-01T00:00:00 UTC (on first use: cdflib's import is
    ~0.1 s, which ``import fluxcal`` and a CSV-only run must not pay)."""
    return _TT_DAY_LO * _DAY_NS + _day_offset(_TT_DAY_LO), _DAY_HI * _DAY_NS + _day_offset(_DAY_HI)


_NS_TT_LO = _TT_DAY_LO * _DAY_NS


def describe_tt2000(value: int) -> str:
    """A TT2000 value as shown in messages: the integer and cdflib's UTC text of it."""
    import cdflib

    try:
        text = str(cdflib.cdfepoch.encode_tt2000(int(value)))
    except Exception:  # pragma: no cover - cdflib encodes every int64
        text = "?"
    return f"{int(value)} ({text})"


def _check_tt(tt: np.ndarray) -> None:
    """Refuse TT2000 values outside 1708-2261 (the int64 fill value excepted: callers handle it)."""
    lo, hi = _tt_span()
    bad = ((tt < lo) | (tt >= hi)) & (tt != _INT64_MIN)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise TimeError(f"a TT2000 time between {TT2000_YEAR_MIN} and {YEAR_MAX}", describe_tt2000(int(tt[k])), k)


def _split(tt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """UTC day number and ns since that day's midnight (>= 86 400 s inside a leap second) of TT2000 ``tt``."""
    d = np.floor_divide(tt - _OFF_GUESS, _DAY_NS)
    d -= tt < d * _DAY_NS + _offsets(d)
    d += tt >= (d + 1) * _DAY_NS + _offsets(d + 1)
    return d, tt - (d * _DAY_NS + _offsets(d))


def _utc_parts(tt: np.ndarray) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """UTC ns (a leap second's samples on its day's last ns), and the rows inside a leap second with
    their ns into it (None, None: no such row).  ``tt`` is checked (:func:`_check_tt`), fill excepted."""
    fill = tt == _INT64_MIN
    safe = np.where(fill, 0, tt) if fill.any() else tt
    if safe.size > 2:  # the usual chunk: ends of one offset, neither in a leap second -> one offset throughout
        ends = np.array([safe.min(), safe.max()], dtype=np.int64)
        de, se = _split(ends)
        off = _offsets(de)
        if off[0] == off[1] and (se < _DAY_NS).all():
            ns = safe - off[0]
            if fill.any():
                ns[fill] = _INT64_MIN
            return ns, None, None
    d, sod = _split(safe)
    inside = sod >= _DAY_NS
    ns = d * _DAY_NS + np.minimum(sod, _DAY_NS - 1)
    ns[fill] = _INT64_MIN
    inside &= ~fill
    if not inside.any():
        return ns, None, None
    rows = np.flatnonzero(inside)
    return ns, rows, sod[rows] - _DAY_NS


def tt2000_to_datetime64(tt: np.ndarray) -> np.ndarray:
    """TT2000 int64 ns -> UTC ``datetime64[ns]`` (the fill value -> NaT).

    A sample inside a leap second gets its day's last nanosecond (23:59:59.999999999; the module
    docstring); use :func:`tt2000_to_iso` for its exact text.

    Raises
    ------
    TimeError
        A value outside 1708-2261 (``.index`` names the element), before any arithmetic.
    """
    tt = np.asarray(tt, dtype=np.int64)
    if tt.size == 0:
        return tt.astype("datetime64[ns]")
    _check_tt(tt.reshape(-1))
    ns, _, _ = _utc_parts(tt.reshape(-1))
    out = ns.reshape(tt.shape).astype("datetime64[ns]")
    return out


def exact_ns(time: np.ndarray, tt2000: np.ndarray | None) -> np.ndarray:
    """Sample times as int64 ns that order and subtract exactly: ``tt2000`` where known (leap seconds
    counted), else ``time`` (UTC ``datetime64``) in ns.

    Returns
    -------
    ndarray, shape (N,), int64
    """
    if tt2000 is not None:
        return np.asarray(tt2000, np.int64)
    return np.asarray(time).astype("datetime64[ns]").astype(np.int64)


def tt2000_to_iso(tt: np.ndarray, unit: str = "ns") -> np.ndarray:
    """TT2000 int64 ns -> ISO 8601 UTC text without the ``Z`` (leap seconds as ``23:59:60.…``).

    Parameters
    ----------
    tt : array_like, shape (N,), int64
    unit : str
        ``"s"``, ``"ms"``, ``"us"`` or ``"ns"``: the digits written (truncated, as ``datetime_as_string``).

    Raises
    ------
    TimeError
        A value outside 1708-2261, or the fill value.
    """
    tt = np.asarray(tt, dtype=np.int64).reshape(-1)
    _check_tt(tt)
    if (tt == _INT64_MIN).any():
        k = int(np.flatnonzero(tt == _INT64_MIN)[0])
        raise TimeError("a valid TT2000 time", "the fill value", k)
    ns, rows, into = _utc_parts(tt)
    text = np.datetime_as_string(ns.astype("datetime64[ns]"), unit=unit)
    if rows is not None:
        digits = {"s": 0, "ms": 3, "us": 6, "ns": 9}[unit]
        text = text.astype(object)
        for r, sub in zip(rows.tolist(), into.tolist(), strict=True):
            frac = f"{sub:09d}"[:digits]
            text[r] = text[r][:17] + "60" + ("." + frac if digits else "")
        text = text.astype(str)
    return text


def datetime64_to_tt2000(t: np.ndarray) -> np.ndarray:
    """UTC ``datetime64`` (any unit) -> TT2000 int64 nanoseconds (NaT -> the int64 minimum).

    The last nanosecond of a day that ends with a leap second stands for that leap second (it is what
    :func:`tt2000_to_datetime64` gives for a sample inside it, and what the text readers give for
    ``23:59:60``) and becomes the TT2000 of ``23:59:60.000000000``: one nanosecond later, still in order.

    Raises
    ------
    TimeError
        A time before 1708 (TT2000 cannot hold it), before any arithmetic.
    """
    ns = np.asarray(t).astype("datetime64[ns]", copy=False).view(np.int64)  # read only, never written
    if ns.size == 0:
        return ns.copy()
    nat = ns == _INT64_MIN
    early = (ns < _NS_TT_LO) & ~nat
    if early.any():
        k = int(np.flatnonzero(early.reshape(-1))[0])
        shown = str(np.datetime_as_string(ns.reshape(-1)[k].astype("datetime64[ns]"))) + "Z"
        raise TimeError(f"a time from {TT2000_YEAR_MIN} on (the span of CDF TT2000)", shown, k)
    safe = np.where(nat, 0, ns) if nat.any() else ns
    out = None
    if safe.size > 2:  # the usual chunk: one offset (the offset only grows with time: equal ends, one offset)
        ends = np.floor_divide(np.array([safe.min(), safe.max()], dtype=np.int64), _DAY_NS)
        off = _offsets(ends)
        if off[0] == off[1]:
            out = safe + off[0]
    if out is None:
        out = safe + _offsets(np.floor_divide(safe, _DAY_NS))
    last = np.flatnonzero(np.remainder(safe.reshape(-1), _DAY_NS) == _DAY_NS - 1)
    if last.size:  # a leap second's stand-in -> 23:59:60.000000000
        flat = out.reshape(-1)
        for r in last.tolist():
            if not nat.reshape(-1)[r] and _ends_leap(int(safe.reshape(-1)[r] // _DAY_NS)):
                flat[r] += 1
    if nat.any():
        out[nat] = _INT64_MIN
    return out


# --------------------------------------------------------------------------- ISO 8601 text
_ISO = re.compile(r"([0-9]{4})-([0-9]{2})-([0-9]{2})"
                  r"(?:[Tt ]([0-9]{2}):([0-9]{2})(?::([0-9]{2})(?:[.,]([0-9]{1,9}))?)?"
                  r"([Zz]|[+-][0-9]{2}(?::?[0-9]{2})?|[+-].*)?)?")
_EXPECT = "an ISO 8601 time such as 2008-01-01T00:00:00Z (Z or an offset such as -05:00; no offset is UTC)"
_EXPECT_OFFSET = "an ISO 8601 UTC offset +hh:mm or -hh:mm of at most 18:00 (e.g. -05:00)"
_EXPECT_SPAN = f"an ISO 8601 time between {YEAR_MIN} and {YEAR_MAX} (UTC)"
_EXPECT_LEAP = ("an ISO 8601 time with a second 60 only at 23:59:60 UTC of a day that ends with a leap second "
                "(e.g. 2016-12-31)")


def _offset_minutes(z: str | None, shown: str) -> int:
    if not z or z in "Zz":
        return 0
    m = re.fullmatch(r"([+-])([0-9]{2})(?::?([0-9]{2}))?", z)
    if m is None:
        raise TimeError(_EXPECT_OFFSET, shown)
    hh, mm = int(m.group(2)), int(m.group(3) or 0)
    if mm >= 60 or hh * 60 + mm > 18 * 60:
        raise TimeError(_EXPECT_OFFSET, shown)
    return (hh * 60 + mm) * (1 if m.group(1) == "+" else -1)


def parse_iso(text: str) -> tuple[int, int | None]:
    """One ISO 8601 time -> UTC ns since 1970, and its TT2000 when it lies inside a leap second.

    Accepted: ``YYYY-MM-DD``, optionally ``Thh:mm[:ss[.fffffffff]]`` (``T``, ``t`` or a space), optionally
    ``Z`` or an offset ``±hh:mm`` / ``±hhmm`` / ``±hh`` (at most 18:00; converted: ``19:00:20-05:00`` is
    ``00:00:20Z`` of the next day); no offset is UTC.  A second 60 is accepted where it is a leap second in
    UTC (``23:59:60Z``, or ``18:59:60-05:00``, on a day that ends with one); the UTC ns of such a time is
    its day's last nanosecond and the exact time is the TT2000 returned (None for every other time).

    Raises
    ------
    TimeError
        Not ISO 8601, a malformed or too large offset, an impossible date or time of day, a second 60
        that is no leap second, or a UTC year outside 1678-2261.
    """
    shown = repr(text)
    s = text.strip() if isinstance(text, str) else ""
    m = _ISO.fullmatch(s)
    if m is None:
        raise TimeError(_EXPECT, shown)
    y, mo, d = int(m.group(1)), int(m.group(2)), int(m.group(3))
    hh, mi = int(m.group(4) or 0), int(m.group(5) or 0)
    ss = int(m.group(6) or 0)
    frac = m.group(7) or ""
    off = _offset_minutes(m.group(8), shown)
    try:
        day = _dt.date(y, mo, d).toordinal() - _EPOCH_ORD
    except ValueError:
        raise TimeError("an ISO 8601 time on a valid calendar date", shown) from None
    if hh > 23 or mi > 59 or ss > 60:
        raise TimeError("an ISO 8601 time of day 00:00:00 to 23:59:59 (60: a leap second)", shown)
    minute = hh * 60 + mi - off  # UTC minute of ``day`` (may leave the day)
    day += minute // 1440
    minute %= 1440
    if not _DAY_LO <= day < _DAY_HI:
        raise TimeError(_EXPECT_SPAN, shown)
    sub = int(frac.ljust(9, "0")) if frac else 0
    if ss == 60:
        if minute != 1439 or not _ends_leap(day):
            raise TimeError(_EXPECT_LEAP, shown)
        return day * _DAY_NS + _DAY_NS - 1, day * _DAY_NS + _day_offset(day) + _DAY_NS + sub
    return day * _DAY_NS + (minute * 60 + ss) * _SEC + sub, None


def parse_iso_array(raw: list[str] | np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """ISO 8601 times (:func:`parse_iso`'s grammar) -> UTC ns (N,) int64, and TT2000 (N,) int64 of every
    element when one of them lies inside a leap second (else None).

    Raises
    ------
    TimeError
        The first element :func:`parse_iso` refuses (``.index`` names it).
    """
    items = list(raw)
    ns = np.empty(len(items), dtype=np.int64)
    leap: dict[int, int] = {}
    for i, s in enumerate(items):
        try:
            ns[i], tt = parse_iso(s)
        except TimeError as exc:
            exc.index = i
            raise
        if tt is not None:
            leap[i] = tt
    if not leap:
        return ns, None
    tt_all = datetime64_to_tt2000(ns.astype("datetime64[ns]"))
    for i, v in leap.items():
        tt_all[i] = v
    return ns, tt_all
