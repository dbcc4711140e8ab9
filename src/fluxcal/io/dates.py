"""Dates written into outputs, taken from the inputs or ``$SOURCE_DATE_EPOCH``, never from the clock.

Every date fluxcal writes (the ``Generation_date`` of a CDF or NetCDF, the "created" row of the
report) comes from :func:`reproducible_date`, so that a rerun on the same inputs writes the same
bytes.  ``$SOURCE_DATE_EPOCH`` follows the reproducible-builds convention: whole seconds since
1970-01-01T00:00:00Z (UTC), a non-negative decimal integer; a malformed value is refused in one line
before anything is written (never quietly replaced by the clock or clipped).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import os

from fluxcal.errors import InputError

__all__ = ["SOURCE_DATE_EPOCH_MAX", "format_utc", "reproducible_date", "source_date_epoch"]

#: Largest ``$SOURCE_DATE_EPOCH`` taken: 2261-12-31T23:59:59Z (the span of the dates fluxcal reads and writes).
SOURCE_DATE_EPOCH_MAX = 9214646399


def source_date_epoch() -> int | None:
    """``$SOURCE_DATE_EPOCH`` in whole seconds since 1970-01-01T00:00:00Z (UTC); None when unset or empty.

    Raises
    ------
    InputError
        The variable is set but is not a decimal integer from 0 to :data:`SOURCE_DATE_EPOCH_MAX`
        (a fraction, a sign, letters, an exponent, a date after 2261).
    """
    raw = os.environ.get("SOURCE_DATE_EPOCH")
    if raw is None or raw.strip() == "":
        return None
    text = raw.strip()
    if not (text.isascii() and text.isdigit()) or int(text) > SOURCE_DATE_EPOCH_MAX:
        raise InputError("SOURCE_DATE_EPOCH", None,
                         f"whole seconds since 1970-01-01T00:00:00Z, an integer from 0 to {SOURCE_DATE_EPOCH_MAX} "
                         "(2261-12-31T23:59:59Z)", repr(raw), "unset it or set such a number")
    return int(text)


def format_utc(seconds: int) -> str:
    """``seconds`` since 1970-01-01T00:00:00Z as ``YYYY-MM-DDThh:mm:ssZ`` (UTC)."""
    return _dt.datetime.fromtimestamp(int(seconds), _dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def reproducible_date(*inputs: str | os.PathLike[str] | None) -> str:
    """The date an output of ``inputs`` carries, ``YYYY-MM-DDThh:mm:ssZ`` (UTC).

    ``$SOURCE_DATE_EPOCH`` when set; else the newest modification time (whole seconds) of the
    input files that exist; else 1970-01-01T00:00:00Z.  The clock is never read, so moving it
    changes nothing.

    Raises
    ------
    InputError
        A malformed ``$SOURCE_DATE_EPOCH`` (:func:`source_date_epoch`).
    """
    seconds = source_date_epoch()
    if seconds is None:
        times = []
        for p in inputs:
            if p is None:
                continue
            with contextlib.suppress(OSError):
                times.append(int(os.stat(p).st_mtime))
        seconds = min(max(max(times, default=0), 0), SOURCE_DATE_EPOCH_MAX)
    return format_utc(seconds)
