"""One-call entry points: events from a file or columns to an :class:`AlignmentFit`."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

from numpy.typing import NDArray

from fluxcal.inflight.events import EventSet, build_event_set, field_matrix, read_event_columns, small_pages
from fluxcal.inflight.fit import AlignmentFit, fit_alignment
from fluxcal.inflight.model import coil_fields, resolve_profile
from fluxcal.inflight.params import DEFAULT_FREE

__all__ = ["events_from_columns", "fit_events"]


def events_from_columns(columns: Mapping[str, NDArray[Any]], profile: Any = "selene-lmag", degree: int = 3,
                        noise_nT: float | None = None, source: str = "events") -> EventSet:
    """Build an :class:`EventSet` from EVENTS.csv-style columns (``utc`` optional)."""
    prof = resolve_profile(profile).require("coils", command="in-flight alignment events")
    b = field_matrix(columns)   # (N, 3); no copy of read_event_columns's
    return build_event_set(columns["event"], columns["coil"], columns["time_s"], columns["current_A"], b,
                           {c: s.max_current_A for c, s in prof.coils.items()}, utc=columns.get("utc"),
                           degree=degree, noise_nT=noise_nT, source=source)


def fit_events(events: str | os.PathLike[str] | Mapping[str, NDArray[Any]] | EventSet, profile: Any = "selene-lmag",
               free: Sequence[str] = DEFAULT_FREE, degree: int = 3, noise_nT: float | None = None,
               ) -> AlignmentFit:
    """Read (or take) events, separate the coil signals and fit the alignment.

    Parameters
    ----------
    events : path, mapping of columns, or EventSet
        EVENTS.csv, its columns, or separated events.
    profile : str, path or InstrumentProfile
    free : sequence of str
        Free parameters (default the five of eq. 20).
    degree : int
        Degree of the natural-field background per coil run.
    noise_nT : float, optional
        Known per-component sensor noise (default: estimated from the residuals of each run).

    Raises
    ------
    InputError
        A profile without ``[coils]`` or ``[mounting]`` (the fit needs both), or bad events.
    """
    prof = resolve_profile(profile).require("coils", "mounting", command="inflight fit")
    if isinstance(events, EventSet):
        ev = events
    else:
        with small_pages():   # the N-sized columns and temporaries
            if isinstance(events, Mapping):
                cols, src = events, "events"
            else:
                cols, src = read_event_columns(events, tuple(sorted(prof.coils))), str(events)
            ev = events_from_columns(cols, prof, degree, noise_nT, src)
            del cols
    fields = coil_fields(prof, ev.coils)
    return fit_alignment(ev, fields, prof.position_m, prof.attitude_deg, free)
