"""UTC time axes for the report's figures.

Time series in the contract's files carry ISO 8601 UTC times (``time``) beside seconds
(``time_s``); figures plot them against UTC dates so that a printed page says when.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["format_utc_axis", "utc_times"]


def utc_times(points: Sequence[dict[str, Any]], seconds: np.ndarray | None = None) -> np.ndarray:
    """UTC times (``datetime64[ms]``) of records with ``time`` (ISO UTC) and/or ``time_s`` keys.

    Parameters
    ----------
    points : sequence of dict
        Records; their ``time`` is used when every record has one, else ``time_s`` (seconds of an
        unknown epoch, drawn from 1970-01-01, so the axis shows elapsed time).
    seconds : ndarray, optional
        Other times in the same seconds as the records' ``time_s``: converted with the records'
        epoch (``time - time_s``).
    """
    if points and all("time" in p for p in points):
        t = np.array([np.datetime64(str(p["time"]).rstrip("Z"), "ms") for p in points])
        if seconds is None:
            return t
        epoch = t[0] - np.timedelta64(round(float(points[0].get("time_s", 0.0)) * 1e3), "ms")
    else:
        epoch = np.datetime64("1970-01-01T00:00:00", "ms")
        if seconds is None:
            seconds = np.array([float(p["time_s"]) for p in points])
    return epoch + np.round(np.asarray(seconds, float) * 1e3).astype("timedelta64[ms]")


def format_utc_axis(ax: Any, label: str = "time (UTC)") -> None:
    """Concise UTC date labels on the x axis of ``ax`` (date on the first tick and at changes)."""
    import matplotlib.dates as mdates

    loc = mdates.AutoDateLocator(minticks=4, maxticks=9)
    ax.xaxis.set_major_locator(loc)
    ax.xaxis.set_major_formatter(mdates.ConciseDateFormatter(loc, show_offset=True))
    ax.set_xlabel(label)
