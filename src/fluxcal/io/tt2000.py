"""Fast, exact conversions between UTC ``datetime64[ns]`` and CDF TT2000 (int64 ns), for every CDF
fluxcal reads or writes (L0, L1, IMAP L1A, IMAP's calibration CDF, ``fluxcal info``).

TT2000 counts SI nanoseconds since J2000 (TT) including leap seconds.  Leap seconds
only change at UTC midnights, so the offset ``TT2000 - unix_ns`` is constant within a
UTC day; it is taken from :func:`cdflib.cdfepoch.compute_tt2000` once per distinct day
and applied vectorized (cdflib's own per-element conversion is ~100x slower).
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["datetime64_to_tt2000", "tt2000_to_datetime64"]

_DAY_NS = 86_400_000_000_000


@functools.lru_cache(maxsize=4096)
def _day_offset(day: int) -> int:
    """``TT2000 - unix_ns`` during UTC day number ``day`` (days since 1970-01-01)."""
    import cdflib

    d = np.datetime64(day, "D").astype("datetime64[s]").astype(object)
    tt = int(cdflib.cdfepoch.compute_tt2000([d.year, d.month, d.day, 0, 0, 0, 0, 0, 0]))
    return tt - day * _DAY_NS


def _offsets(days: np.ndarray) -> np.ndarray:
    lo, hi = (int(days.min()), int(days.max())) if days.size else (0, 0)
    if lo == hi:  # the usual chunk: one UTC day, no sort needed
        return np.full(days.shape, _day_offset(lo), dtype=np.int64)
    uniq, inv = np.unique(days, return_inverse=True)
    table = np.array([_day_offset(int(d)) for d in uniq], dtype=np.int64)
    return table[inv]


def _constant_offset(x: np.ndarray, convert) -> int | None:
    """The offset ``x - convert(x)`` when it is the same at both ends of ``x`` (no fill value, no leap
    second in between: the offset only grows with time, so equal ends mean one offset throughout)."""
    lo, hi = int(x.min()), int(x.max())
    if lo == np.iinfo(np.int64).min:
        return None
    ends = np.array([lo, hi], dtype=np.int64)
    off = ends - convert(ends)
    return int(off[0]) if off[0] == off[1] else None


def datetime64_to_tt2000(t: np.ndarray) -> np.ndarray:
    """UTC ``datetime64`` (any unit) -> TT2000 int64 nanoseconds (NaT -> the int64 minimum)."""
    ns = np.asarray(t).astype("datetime64[ns]").astype(np.int64)
    if ns.size == 0:
        return ns.copy()
    if ns.size > 2:  # the usual chunk: one offset (two end points converted, then one pass)
        off = _constant_offset(ns, lambda e: datetime64_to_tt2000(e.astype("datetime64[ns]")))
        if off is not None:
            return ns - off
    nat = ns == np.iinfo(np.int64).min
    safe = np.where(nat, 0, ns)
    out = safe + _offsets(np.floor_divide(safe, _DAY_NS))
    out[nat] = np.iinfo(np.int64).min
    return out


def tt2000_to_datetime64(tt: np.ndarray) -> np.ndarray:
    """TT2000 int64 nanoseconds -> UTC ``datetime64[ns]`` (the fill value -> NaT)."""
    tt = np.asarray(tt, dtype=np.int64)
    if tt.size == 0:
        return tt.astype("datetime64[ns]")
    if tt.size > 2:
        off = _constant_offset(tt, lambda e: tt2000_to_datetime64(e).astype(np.int64))
        if off is not None:
            return (tt - off).astype("datetime64[ns]")
    fill = tt == np.iinfo(np.int64).min
    safe = np.where(fill, 0, tt)
    guess = safe - _offsets(np.floor_divide(safe - 946_727_935_816_000_000, _DAY_NS))  # ~J2000 offset
    # one correction step for samples whose day differs from the guess's day
    ns = safe - _offsets(np.floor_divide(guess, _DAY_NS))
    ns = safe - _offsets(np.floor_divide(ns, _DAY_NS))
    out = ns.astype("datetime64[ns]")
    out[fill] = np.datetime64("NaT")
    return out
