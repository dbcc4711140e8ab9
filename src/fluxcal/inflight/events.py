"""SAM-C calibration events: reading EVENTS.csv, checking it, and separating each coil's signal.

EVENTS.csv (CONTRACT section 4) has the columns ``event, coil, time_s, current_A, bx, by, bz``
and optionally ``utc`` (ISO 8601 UTC of each sample).  One *event* is one calibration set,
normally one run of coil A and one of coil B; ``bx, by, bz`` are calibrated magnetometer
(sensor-mirror) frame readings in nT, natural field included.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluxcal.errors import InputError
from fluxcal.inflight.separate import CoilSignals, separate_runs
from fluxcal.io import Column, read_csv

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


@dataclass(frozen=True)
class _Runs:
    """A label column (``event`` or ``coil``) held as runs of equal consecutive values.

    What the EVENTS.csv reader hands :func:`build_event_set` instead of an object array of N strings
    (:func:`read_event_columns`); ``np.asarray`` gives that array.

    Attributes
    ----------
    starts : ndarray of int64, shape (S,)
        First row of each run (``starts[0] == 0``, increasing).
    values : ndarray of object, shape (S,)
        The stripped str of each run; consecutive ones differ.
    n : int
        Rows in all.
    """

    starts: NDArray[np.int64]
    values: NDArray[Any]
    n: int

    @property
    def shape(self) -> tuple[int]:
        """``(n,)``, as the array it stands for."""
        return (self.n,)

    def to_array(self) -> NDArray[Any]:
        """The object array of one stripped str per row."""
        return np.repeat(self.values, np.diff(np.r_[self.starts, self.n]))

    def __array__(self, dtype: Any = None, copy: bool | None = None) -> NDArray[Any]:
        a = self.to_array()
        return a if dtype is None else a.astype(dtype)


def read_events(path: str | os.PathLike[str], coils: tuple[str, ...] = ("A", "B")) -> dict[str, NDArray[Any]]:
    """Read and type-check EVENTS.csv (missing columns, NaN, unknown coils give InputError).

    A well-formed file is parsed by pyarrow's CSV reader into typed columns, checked
    vectorised; anything it does not pass (or pyarrow missing) goes to
    :func:`fluxcal.io.read_csv`, whose exact path names the first offending line.  Both give
    the same arrays: ``event``, ``coil`` (object arrays of stripped str), ``time_s``,
    ``current_A``, ``bx``, ``by``, ``bz`` (float64; on pyarrow's path the columns of one (N, 3)
    array) and ``utc`` (datetime64[ns], when present).
    """
    fast = _read_events_arrow(path, coils)
    return fast if fast is not None else _read_events_checked(path, coils)


def read_event_columns(path: str | os.PathLike[str], coils: tuple[str, ...] = ("A", "B")) -> dict[str, Any]:
    """:func:`read_events` for :func:`build_event_set`: the same checks and values, held compactly.

    On pyarrow's path ``event`` and ``coil`` are :class:`_Runs` (no object array of N strings) and
    ``bx, by, bz`` are the columns of one C-contiguous (N, 3) array (``build_event_set``'s ``b_nT``
    without a copy); otherwise the arrays of :func:`read_events`.
    """
    fast = _read_events_arrow(path, coils, True)
    return fast if fast is not None else _read_events_checked(path, coils)


def field_matrix(columns: Any) -> NDArray[np.float64]:
    """``bx, by, bz`` of EVENTS.csv columns as one (N, 3) float64 array, nT; a view where they already are
    the columns of one (as :func:`read_event_columns` gives them), else a new array."""
    bx, by, bz = (columns[k] for k in ("bx", "by", "bz"))
    base = getattr(bx, "base", None)
    if (isinstance(base, np.ndarray) and base.dtype == np.float64 and base.ndim == 2 and base.shape[1] == 3
            and base.flags.c_contiguous and base.base is None):
        p0 = base.__array_interface__["data"][0]
        if all(isinstance(c, np.ndarray) and c.base is base and c.dtype == np.float64 and c.shape == (base.shape[0],)
               and c.strides == (24,) and c.__array_interface__["data"][0] == p0 + 8 * j
               for j, c in enumerate((bx, by, bz))):
            return base
    return np.stack([np.asarray(c, float) for c in (bx, by, bz)], axis=1)


def _read_events_checked(path: str | os.PathLike[str], coils: tuple[str, ...]) -> dict[str, NDArray[Any]]:
    """EVENTS.csv by :func:`fluxcal.io.read_csv` (names the first offending line)."""
    cols = [Column("event", "str"), Column("coil", "str", choices=coils), Column("time_s"),
            Column("current_A"), *(Column(c, lo=-1e6, hi=1e6) for c in ("bx", "by", "bz")),
            Column("utc", "time", required=False)]
    return read_csv(path, cols, min_rows=1)


_EVENT_FLOATS = ("time_s", "current_A", "bx", "by", "bz")


def _read_events_arrow(path: str | os.PathLike[str], coils: tuple[str, ...],
                       runs: bool = False) -> dict[str, Any] | None:
    """EVENTS.csv by pyarrow, or None where the exact reader must decide (or pyarrow is missing).

    ``runs``: ``event`` and ``coil`` as :class:`_Runs` (else object arrays); ``bx, by, bz`` are always the
    columns of one (N, 3) array."""
    try:
        import pyarrow as pa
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
        # the system allocator: pyarrow's default (mimalloc) takes huge pages, whose first faults cost more
        # than the parse on a machine short of free contiguous memory (measured: up to 1.6 s of kernel time)
        tab = pcsv.read_csv(path, read_options=pcsv.ReadOptions(column_names=header, skip_rows=1),
                            convert_options=pcsv.ConvertOptions(column_types=types, include_columns=use,
                                                                strings_can_be_null=False,
                                                                quoted_strings_can_be_null=False),
                            memory_pool=pa.system_memory_pool())
    except (pa.ArrowException, OSError, ValueError):
        return None
    n = tab.num_rows
    if n < 1:
        return None
    out: dict[str, Any] = {}
    for c in ("event", "coil"):
        r = _label_runs(tab.column(c), n)
        if c == "coil" and not np.isin(r.values, list(coils)).all():
            return None
        out[c] = r if runs else r.to_array()
    b = np.empty((n, 3))
    dest = {"time_s": np.empty(n), "current_A": np.empty(n), "bx": b[:, 0], "by": b[:, 1], "bz": b[:, 2]}
    for c in _EVENT_FLOATS:
        col = tab.column(c)
        if col.null_count:
            return None
        v, o, lows, highs = dest[c], 0, [], []
        for ch in col.chunks:          # each chunk copied once into place, its extremes taken while in cache
            a = _view(ch, np.float64)
            v[o:o + a.size] = a
            o += a.size
            if a.size:
                lows.append(a.min())
                highs.append(a.max())
        lo, hi = float(np.min(lows)), float(np.max(highs))  # NaN propagates, ±inf is an extreme
        if not (np.isfinite(lo) and np.isfinite(hi)) or (c in ("bx", "by", "bz") and max(-lo, hi) > 1e6):
            return None
        out[c] = v
    if "utc" in use:
        col = tab.column("utc")
        if col.null_count:
            return None
        u, o = np.empty(n, "datetime64[ns]"), 0
        for ch in col.chunks:
            a = _view(ch, np.int64)
            u[o:o + a.size] = a.view("datetime64[ns]")
            o += a.size
        out["utc"] = u
    return out


@contextlib.contextmanager
def small_pages() -> Iterator[None]:
    """Inside: numpy allocates new arrays without its transparent-huge-page advice (restored on exit).

    The event arrays are written once and read a few times; faulting them in as huge pages made the
    kernel compact memory on a machine short of free contiguous pages (measured on the 2-core test
    machine: 1 s for the 0.5 GB of EVENTS.csv columns, against 0.2 s with ordinary pages).  Results do
    not depend on it; without numpy's private switch it does nothing.
    """
    setter = getattr(getattr(getattr(np, "_core", None), "multiarray", None), "_set_madvise_hugepage", None)
    if setter is None:
        yield
        return
    was = setter(False)
    try:
        yield
    finally:
        setter(was)


def _view(arr: Any, dtype: Any) -> NDArray[Any]:
    """The values of a pyarrow fixed-width array without nulls, as a numpy view of its data buffer
    (``Array.to_numpy`` would import pandas, a third of a second)."""
    dt = np.dtype(dtype)
    if len(arr) == 0:
        return np.zeros(0, dt)
    return np.frombuffer(arr.buffers()[1], dtype=dt, count=len(arr), offset=arr.offset * dt.itemsize)


def _label_runs(col: Any, n: int) -> _Runs:
    """The runs of a dictionary-encoded pyarrow label column (stripped words; neighbours equal once stripped
    merged), found on the integer codes chunk by chunk: no object array of N strings."""
    col = col.unify_dictionaries()   # every chunk then has the same dictionary
    chunks = [ch for ch in col.chunks if len(ch)]
    uniq: dict[str, int] = {}
    canon = np.array([uniq.setdefault(w.strip(), len(uniq)) for w in chunks[0].dictionary.to_pylist()],
                     dtype=np.int64)
    words = np.array(list(uniq), dtype=object)
    starts, codes, o = [], [], 0
    for ch in chunks:
        idx = _view(ch.indices, np.int32)   # the dictionary type's int32 codes
        st = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
        starts.append(st + o)
        codes.append(canon[idx[st]])
        o += idx.size
    st, cd = np.concatenate(starts), np.concatenate(codes)
    keep = np.r_[True, cd[1:] != cd[:-1]]
    return _Runs(st[keep].astype(np.int64), words[cd[keep]], n)


def _segments(a: NDArray[Any] | _Runs) -> tuple[NDArray[np.int64], NDArray[Any]]:
    """Start indices of runs of equal consecutive values, and the value of each run."""
    if isinstance(a, _Runs):
        return a.starts, a.values
    if a.shape[0] == 0:
        return np.zeros(0, np.int64), a[:0]
    change = np.flatnonzero(np.r_[True, a[1:] != a[:-1]])
    return change, a[change]


def _per_row(seg_value: NDArray[np.int64], starts: NDArray[np.int64], n: int) -> NDArray[np.int64]:
    """A value per segment (segments starting at ``starts``, ``n`` rows in all) spread to one per row."""
    return np.repeat(seg_value, np.diff(np.r_[starts, n]))


def _label_segments(a: NDArray[Any] | _Runs) -> tuple[NDArray[np.int64], NDArray[np.int64], tuple[Any, ...]]:
    """Runs of equal consecutive event labels: their starts, the code of each run (order of first appearance)
    and the labels (ints where every label is an integer)."""
    starts, vals = _segments(a)
    vals_s = np.array([str(v).strip() for v in vals], dtype=object)
    uniq: dict[str, int] = {}
    seg_code = np.empty(vals_s.size, dtype=np.int64)
    for i, v in enumerate(vals_s):
        seg_code[i] = uniq.setdefault(v, len(uniq))
    labels_s = list(uniq)
    try:
        labels: tuple[Any, ...] = tuple(int(v) for v in labels_s)
        if len(set(labels)) != len(labels):
            labels = tuple(labels_s)
    except ValueError:
        labels = tuple(labels_s)
    return starts, seg_code, labels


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
    cl = coil if isinstance(coil, _Runs) else np.asarray(coil)
    ev = event if isinstance(event, _Runs) else np.asarray(event)
    t = np.asarray(time_s, dtype=float)
    cur = np.asarray(current_A, dtype=float)
    b = np.asarray(b_nT, dtype=float)
    n = t.shape[0]
    if n == 0:
        raise InputError(source, None, "at least one sample", "none")
    if b.shape != (n, 3) or cur.shape != (n,) or cl.shape != (n,) or ev.shape != (n,):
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
    b_finite = bool(np.isfinite(b.min()) and np.isfinite(b.max()))   # bx, by, bz at once (columns are strided)
    for name, arr in (("time_s", t), ("current_A", cur), ("bx", b[:, 0]), ("by", b[:, 1]), ("bz", b[:, 2])):
        if (b_finite and name in ("bx", "by", "bz")) or (np.isfinite(arr.min()) and np.isfinite(arr.max())):
            continue   # NaN propagates: all finite, no temporaries
        badf = np.flatnonzero(~np.isfinite(arr))
        if badf.size:
            i = int(badf[0])
            raise InputError(source, f"line {i + 2}, column {name!r}", "a finite number", repr(float(arr[i])))
    lims = np.array([max_current_A[c] for c in coils])
    # max |current| per coil segment (max(max, -min) = max |x| exactly): the per-sample test only on failure
    seg_amax = np.maximum(np.maximum.reduceat(cur, cstarts), -np.minimum.reduceat(cur, cstarts))
    ci = _per_row(seg_ci, cstarts, n) if np.any(seg_amax > lims[seg_ci] * (1 + 1e-9)) else None
    lim = lims[ci] if ci is not None else None
    over = np.flatnonzero(np.abs(cur) > lim * (1 + 1e-9)) if lim is not None else np.zeros(0, np.int64)
    if ci is not None and lim is not None and over.size:
        i = int(over[0])
        raise InputError(source, f"line {i + 2}, column 'current_A'",
                         f"|current| at most coil {coils[ci[i]]}'s limit of {lim[i]:g} A", f"{cur[i]:g} A",
                         "check the current units (A) or the profile's coils.<name>.max_current_A")
    ev_starts, ev_code, labels = _label_segments(ev)
    ev_idx = _per_row(ev_code, ev_starts, n)
    nc = len(coils)
    # the sort key event * nc + coil is constant between the boundaries of both label runs: tested there
    bnd = np.union1d(ev_starts, cstarts)
    seg_key = (ev_code[np.searchsorted(ev_starts, bnd, side="right") - 1] * nc
               + seg_ci[np.searchsorted(cstarts, bnd, side="right") - 1])
    if np.all(seg_key[1:] >= seg_key[:-1]):   # sorted: no per-sample key, runs where the key changes
        order = None
        first = np.r_[True, seg_key[1:] != seg_key[:-1]]
        starts, run_key = bnd[first], seg_key[first]
    else:
        key = ev_idx * nc + _per_row(seg_ci, cstarts, n)
        order = np.argsort(key, kind="stable")
        key_s = key[order]
        starts = np.flatnonzero(np.r_[True, key_s[1:] != key_s[:-1]])
        run_key = key_s[starts]
    def take(a: NDArray[Any]) -> NDArray[Any]:
        return a if order is None else a[order]
    t_s, cur_s, b_s = take(t), take(cur), take(b)
    # strictly increasing time within each run
    not_inc = ~(t_s[1:] > t_s[:-1])   # t[i] > t[i-1] <=> t[i] - t[i-1] > 0 (finite)
    not_inc[starts[1:] - 1] = False   # a run's first sample follows another run
    nm = np.flatnonzero(not_inc)
    if nm.size:
        rows = np.arange(n) if order is None else order
        j = int(nm[0]) + 1
        i, ip = int(rows[j]), int(rows[j - 1])
        ci_i = int(seg_ci[np.searchsorted(cstarts, i, side="right") - 1])
        raise InputError(source, f"line {i + 2}, column 'time_s'",
                         f"time increasing within event {labels[ev_idx[i]]} coil {coils[ci_i]} (after {t[ip]:g} s on "
                         f"line {ip + 2})", f"{t[i]:g} s", "sort each run by time and remove duplicate samples")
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
        u = take(np.asarray(utc, dtype="datetime64[ns]")).view(np.int64)
        # the sorted samples change event only where a run starts
        ev_run_first = np.r_[True, run_event[1:] != run_event[:-1]]
        ev_first = starts[ev_run_first]
        umin = np.minimum.reduceat(u, ev_first)
        umax = np.maximum.reduceat(u, ev_first)
        utc_mid = np.full(ne, np.datetime64("NaT", "ns"))
        utc_mid[run_event[ev_run_first]] = (umin + (umax - umin) // 2).astype("datetime64[ns]")
    else:
        utc_mid = np.full(ne, np.datetime64("NaT", "ns"))
    return EventSet(labels=labels, coils=coils, s=s, cov=cov, present=present, time_s=tmid, utc=utc_mid,
                    signals=sig, run_event=run_event, run_coil=run_coil, source=source)
