"""SAM-C calibration events: reading EVENTS.csv, checking it, and separating each coil's signal.

EVENTS.csv (CONTRACT section 4) has the columns ``event, coil, time_s, current_A, bx, by, bz``
and optionally ``utc`` (ISO 8601 UTC of each sample).  One *event* is one calibration set,
normally one run of coil A and one of coil B; ``bx, by, bz`` are calibrated magnetometer
(sensor-mirror) frame readings in nT, natural field included.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluxcal.errors import InputError
from fluxcal.inflight.separate import CoilSignals, separate_runs

__all__ = ["EventSet", "build_event_set", "read_events"]


@dataclass(frozen=True)
class EventSet:
    """The separated coil signals of a set of events.

    Attributes
    ----------
    labels : tuple
        Event labels in order of first appearance (ints where every label is an integer).
    coils : tuple of str
        Coil names (columns of ``s``), e.g. ``("A", "B")``.
    s : ndarray, shape (E, C, 3), nT/A
        Field per ampere of each coil at the magnetometer (NaN where a coil has no run).
    cov : ndarray, shape (E, C, 3, 3), (nT/A)²
        Covariance of ``s`` (identity where missing; use ``present``).
    present : ndarray of bool, shape (E, C)
    time_s : ndarray, shape (E,), s
        Mid-time of each event (``time_s`` column).
    utc : ndarray of datetime64[ns], shape (E,)
        Mid-time of each event from the ``utc`` column (NaT without it).
    signals : CoilSignals
        The per-run regression results (runs in event-major, coil-minor order).
    run_event, run_coil : ndarray of int, shape (R,)
        Event and coil index of each run.
    source : str
        The file (for messages).
    """

    labels: tuple[Any, ...]
    coils: tuple[str, ...]
    s: NDArray[np.float64]
    cov: NDArray[np.float64]
    present: NDArray[np.bool_]
    time_s: NDArray[np.float64]
    utc: NDArray[Any]
    signals: CoilSignals = field(repr=False)
    run_event: NDArray[np.int64] = field(repr=False)
    run_coil: NDArray[np.int64] = field(repr=False)
    source: str = "events"

    @property
    def n_events(self) -> int:
        """Number of events."""
        return len(self.labels)


def read_events(path: str | os.PathLike[str], coils: tuple[str, ...] = ("A", "B")) -> dict[str, NDArray[Any]]:
    """Read and type-check EVENTS.csv (missing columns, NaN, unknown coils give InputError).

    A well-formed file is parsed by pyarrow's CSV reader into typed columns, checked
    vectorised; anything it does not pass (or pyarrow missing) goes to
    :func:`fluxcal.io.read_csv`, whose exact path names the first offending line.  Both give
    the same arrays: ``event``, ``coil`` (object arrays of stripped str), ``time_s``,
    ``current_A``, ``bx``, ``by``, ``bz`` (float64) and ``utc`` (datetime64[ns], when present).
    """
    from fluxcal.io import Column, read_csv

    fast = _read_events_arrow(path, coils)
    if fast is not None:
        return fast
    cols = [Column("event", "str"), Column("coil", "str", choices=coils), Column("time_s"),
            Column("current_A"), *(Column(c, lo=-1e6, hi=1e6) for c in ("bx", "by", "bz")),
            Column("utc", "time", required=False)]
    return read_csv(path, cols, min_rows=1)


_EVENT_FLOATS = ("time_s", "current_A", "bx", "by", "bz")


def _read_events_arrow(path: str | os.PathLike[str], coils: tuple[str, ...]) -> dict[str, NDArray[Any]] | None:
    """EVENTS.csv by pyarrow, or None where the exact reader must decide (or pyarrow is missing)."""
    try:
        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.csv as pcsv
    except ImportError:
        return None
    try:
        with open(path, encoding="utf-8", newline="") as fh:
            header = [h.strip() for h in fh.readline().rstrip("\r\n").split(",")]
    except (OSError, UnicodeDecodeError):
        return None
    need = ["event", "coil", *_EVENT_FLOATS]
    if len(set(header)) != len(header) or any(c not in header for c in need) or '"' in ",".join(header):
        return None
    use = need + (["utc"] if "utc" in header else [])
    types = {c: pa.float64() for c in _EVENT_FLOATS}
    label = pa.dictionary(pa.int32(), pa.string())    # few distinct labels: parsed straight into codes
    types.update({"event": label, "coil": label, "utc": pa.timestamp("ns", tz="UTC")})
    try:
        tab = pcsv.read_csv(path, read_options=pcsv.ReadOptions(column_names=header, skip_rows=1),
                            convert_options=pcsv.ConvertOptions(column_types=types, include_columns=use,
                                                                strings_can_be_null=False,
                                                                quoted_strings_can_be_null=False))
    except (pa.ArrowException, OSError, ValueError):
        return None
    if tab.num_rows < 1:
        return None
    out: dict[str, NDArray[Any]] = {}
    for c in ("event", "coil"):
        enc = tab.column(c).unify_dictionaries().combine_chunks()
        words = np.array([w.strip() for w in enc.dictionary.to_pylist()], dtype=object)
        if c == "coil" and not np.isin(words, list(coils)).all():
            return None
        out[c] = words[enc.indices.to_numpy(zero_copy_only=False)]
    for c in _EVENT_FLOATS:
        col = tab.column(c)
        if col.null_count:
            return None
        v = col.to_numpy().astype(np.float64, copy=False)
        lo, hi = float(v.min()), float(v.max())   # NaN propagates, ±inf is an extreme: no N-sized temporaries
        if not (np.isfinite(lo) and np.isfinite(hi)) or (c in ("bx", "by", "bz") and max(-lo, hi) > 1e6):
            return None
        out[c] = v
    if "utc" in use:
        col = tab.column("utc")
        if col.null_count:
            return None
        out["utc"] = pc.cast(col, pa.int64()).to_numpy().view("datetime64[ns]")
    return out


def _segments(a: NDArray[Any]) -> tuple[NDArray[np.int64], NDArray[Any]]:
    """Start indices of runs of equal consecutive values, and the value of each run."""
    if a.shape[0] == 0:
        return np.zeros(0, np.int64), a[:0]
    change = np.flatnonzero(np.r_[True, a[1:] != a[:-1]])
    return change, a[change]


def _labels(raw: NDArray[Any]) -> tuple[NDArray[np.int64], tuple[Any, ...]]:
    """Integer codes (order of first appearance) of the event labels, and the labels."""
    a = np.asarray(raw)
    starts, vals = _segments(a)
    vals_s = np.array([str(v).strip() for v in vals], dtype=object)
    uniq: dict[str, int] = {}
    seg_code = np.empty(vals_s.size, dtype=np.int64)
    for i, v in enumerate(vals_s):
        seg_code[i] = uniq.setdefault(v, len(uniq))
    codes = np.repeat(seg_code, np.diff(np.r_[starts, a.shape[0]]))
    labels_s = list(uniq)
    try:
        labels: tuple[Any, ...] = tuple(int(v) for v in labels_s)
        if len(set(labels)) != len(labels):
            labels = tuple(labels_s)
    except ValueError:
        labels = tuple(labels_s)
    return codes, labels


def build_event_set(event: ArrayLike, coil: ArrayLike, time_s: ArrayLike, current_A: ArrayLike, b_nT: ArrayLike,
                    max_current_A: dict[str, float], utc: ArrayLike | None = None, degree: int = 3,
                    noise_nT: float | None = None, source: str = "events") -> EventSet:
    """Check the samples of a set of events and separate each coil run's signal.

    Parameters
    ----------
    event, coil : array_like, shape (N,)
        Event label and coil name of each sample.
    time_s, current_A : array_like, shape (N,)
        Sample time (s; strictly increasing within a run) and coil current (A).
    b_nT : array_like, shape (N, 3), nT
        Magnetometer-frame readings.
    max_current_A : dict of str to float
        The allowed coils and their current limits (the profile's ``coils``).
    utc : array_like of datetime64, shape (N,), optional
        Absolute time of each sample.
    degree, noise_nT : see :func:`fluxcal.inflight.separate.separate_runs`
    source : str
        File name for messages; lines are counted as in a CSV with a header (row 0 = line 2).

    Raises
    ------
    InputError
        Unknown coil, NaN, a current above the coil's limit, non-monotonic time within a
        run, a run with no current, or too few samples.
    """
    coils = tuple(sorted(max_current_A))
    cl = np.asarray(coil)
    t = np.asarray(time_s, dtype=float)
    cur = np.asarray(current_A, dtype=float)
    b = np.asarray(b_nT, dtype=float)
    n = t.shape[0]
    if n == 0:
        raise InputError(source, None, "at least one sample", "none")
    if b.shape != (n, 3) or cur.shape != (n,) or cl.shape != (n,):
        raise InputError(source, None, "equal-length columns event, coil, time_s, current_A, bx, by, bz",
                         f"shapes {cl.shape}, {t.shape}, {cur.shape}, {b.shape}")
    cmap = {c: i for i, c in enumerate(coils)}
    cstarts, cvals = _segments(cl)
    seg_ci = np.empty(cvals.shape[0], dtype=np.int64)
    for j, v in enumerate(cvals):
        if str(v) not in cmap:
            i = int(cstarts[j])
            raise InputError(source, f"line {i + 2}, column 'coil'", f"one of {', '.join(coils)}", repr(str(v)))
        seg_ci[j] = cmap[str(v)]
    ci = np.repeat(seg_ci, np.diff(np.r_[cstarts, n]))
    for name, arr in (("time_s", t), ("current_A", cur), ("bx", b[:, 0]), ("by", b[:, 1]), ("bz", b[:, 2])):
        if np.isfinite(arr.min()) and np.isfinite(arr.max()):   # NaN propagates: all finite, no temporaries
            continue
        badf = np.flatnonzero(~np.isfinite(arr))
        if badf.size:
            i = int(badf[0])
            raise InputError(source, f"line {i + 2}, column {name!r}", "a finite number", repr(float(arr[i])))
    lims = np.array([max_current_A[c] for c in coils])
    # max |current| per coil segment (max(max, -min) = max |x| exactly): the per-sample test only on failure
    seg_amax = np.maximum(np.maximum.reduceat(cur, cstarts), -np.minimum.reduceat(cur, cstarts))
    lim = lims[ci] if np.any(seg_amax > lims[seg_ci] * (1 + 1e-9)) else None
    over = np.flatnonzero(np.abs(cur) > lim * (1 + 1e-9)) if lim is not None else np.zeros(0, np.int64)
    if lim is not None and over.size:
        i = int(over[0])
        raise InputError(source, f"line {i + 2}, column 'current_A'",
                         f"|current| at most coil {coils[ci[i]]}'s limit of {lim[i]:g} A", f"{cur[i]:g} A",
                         "check the current units (A) or the profile's coils.<name>.max_current_A")
    ev_idx, labels = _labels(np.asarray(event))
    nc = len(coils)
    key = ev_idx * nc + ci
    if np.all(key[1:] >= key[:-1]):  # (comparisons, not np.diff: no int64 temporaries over N samples)
        order = None
        key_s = key
    else:
        order = np.argsort(key, kind="stable")
        key_s = key[order]
    new_run = key_s[1:] != key_s[:-1]
    starts = np.flatnonzero(np.r_[True, new_run])
    def take(a: NDArray[Any]) -> NDArray[Any]:
        return a if order is None else a[order]
    t_s, cur_s, b_s = take(t), take(cur), take(b)
    # strictly increasing time within each run
    nm = np.flatnonzero(~new_run & ~(t_s[1:] > t_s[:-1]))   # t[i] > t[i-1] <=> t[i] - t[i-1] > 0 (finite)
    if nm.size:
        rows = np.arange(n) if order is None else order
        j = int(nm[0]) + 1
        i, ip = int(rows[j]), int(rows[j - 1])
        raise InputError(source, f"line {i + 2}, column 'time_s'",
                         f"time increasing within event {labels[ev_idx[i]]} coil {coils[ci[i]]} (after {t[ip]:g} s on "
                         f"line {ip + 2})", f"{t[i]:g} s", "sort each run by time and remove duplicate samples")
    run_key = key_s[starts]
    run_event = run_key // nc
    run_coil = run_key % nc
    ends = np.append(starts[1:], n)
    imax = np.maximum(np.maximum.reduceat(cur_s, starts), -np.minimum.reduceat(cur_s, starts))   # max |current|
    zero = np.flatnonzero(imax <= 0)
    if zero.size:
        r = int(zero[0])
        raise InputError(source, f"event {labels[run_event[r]]}, coil {coils[run_coil[r]]}",
                         "a run with a non-zero coil current", "current_A = 0 throughout",
                         "drop the event or supply the commanded current")
    short = np.flatnonzero(ends - starts < degree + 3)
    if short.size:
        r = int(short[0])
        raise InputError(source, f"event {labels[run_event[r]]}, coil {coils[run_coil[r]]}",
                         f"at least {degree + 3} samples per coil run", f"{int(ends[r] - starts[r])}")
    sig = separate_runs(starts, t_s, cur_s, b_s, degree=degree, noise_nT=noise_nT)
    ne = len(labels)
    s = np.full((ne, nc, 3), np.nan)
    cov = np.broadcast_to(np.eye(3), (ne, nc, 3, 3)).copy()
    present = np.zeros((ne, nc), dtype=bool)
    s[run_event, run_coil] = sig.s
    cov[run_event, run_coil] = sig.cov
    present[run_event, run_coil] = True
    ev_of_sample = take(ev_idx)
    cnt = np.bincount(ev_of_sample, minlength=ne)
    tmid = np.bincount(ev_of_sample, weights=t_s, minlength=ne) / cnt
    if utc is not None:
        u = take(np.asarray(utc, dtype="datetime64[ns]")).astype(np.int64)
        ev_first = np.r_[0, np.flatnonzero(ev_of_sample[1:] != ev_of_sample[:-1]) + 1]
        umin = np.minimum.reduceat(u, ev_first)
        umax = np.maximum.reduceat(u, ev_first)
        utc_mid = np.full(ne, np.datetime64("NaT", "ns"))
        utc_mid[ev_of_sample[ev_first]] = (umin + (umax - umin) // 2).astype("datetime64[ns]")
    else:
        utc_mid = np.full(ne, np.datetime64("NaT", "ns"))
    return EventSet(labels=labels, coils=coils, s=s, cov=cov, present=present, time_s=tmid, utc=utc_mid,
                    signals=sig, run_event=run_event, run_coil=run_coil, source=source)
