"""Checked CSV reading for the contract's tabular inputs.

CSV inputs have a header row; extra columns are ignored and the column order is free.
Every problem names the file, the line (1 = header) and the column.
"""

from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fluxcal.errors import InputError

__all__ = ["Column", "parse_times", "read_csv"]


@dataclass(frozen=True)
class Column:
    """Specification of one CSV column.

    Parameters
    ----------
    name : str
        Header name (matched after stripping blanks, case-sensitive).
    kind : {"float", "int", "str", "time"}
        ``time`` is ISO 8601 UTC, returned as ``datetime64[ns]``.
    choices : tuple of str, optional
        Allowed values for ``str`` columns.
    lo, hi : float, optional
        Inclusive bounds for numbers.
    finite : bool
        Reject NaN and infinities in ``float`` columns.
    required : bool
        Whether the column must be present.
    """

    name: str
    kind: str = "float"
    choices: tuple[str, ...] | None = None
    lo: float | None = None
    hi: float | None = None
    finite: bool = True
    required: bool = True


def read_csv(path: str | os.PathLike[str], columns: list[Column],
             min_rows: int = 1) -> dict[str, np.ndarray]:
    """Read and validate a CSV file.

    Parameters
    ----------
    path : path-like
        The CSV file.
    columns : list of Column
        The columns to read; others are ignored.
    min_rows : int
        The least number of data rows accepted.

    Returns
    -------
    dict of str to ndarray, shape (N,)
        One array per present column: float64, int64, str (object) or datetime64[ns].

    Raises
    ------
    InputError
        Missing file or column, too few rows, or a value of the wrong type or range.
    """
    from fluxcal.io.guard import note_input
    from fluxcal.io.limits import check_input_path

    p = Path(path)
    check_input_path(p, folder_ok=False)  # a FIFO or a device would block or never end
    note_input(p)  # an input of the running command: never one of its outputs
    fast = _read_fast(p, columns, min_rows)
    if fast is not None:
        return fast
    return _read_exact(p, columns, min_rows)


def _read_fast(p: Path, columns: list[Column], min_rows: int) -> dict[str, np.ndarray] | None:
    """The vectorized path (pandas' C parser) for well-formed files; None sends to the exact path.

    Every check of :func:`_read_exact` is made here too, vectorized; whenever a check fails
    the file is re-read by the exact path, which names the first offending line.
    """
    try:
        raw = p.read_bytes()
        raw.decode("utf-8")
    except (OSError, UnicodeDecodeError):
        return None
    if b'"' in raw or b"\r" in raw or not raw.strip():
        return None
    buf = np.frombuffer(raw, dtype=np.uint8)
    ends = np.flatnonzero(buf == 10)
    if ends.size == 0 or ends[-1] != buf.size - 1:
        ends = np.append(ends, buf.size)
    starts = np.concatenate([[0], ends[:-1] + 1])
    lengths = ends - starts
    per_line = np.add.reduceat((buf == 44).view(np.uint8), starts, dtype=np.int64) if starts.size else starts
    nonblank = lengths > 0
    if not nonblank.any() or not np.all(per_line[nonblank] == per_line[nonblank][0]):
        return None
    header = [h.strip() for h in raw[starts[0]:ends[0]].decode("utf-8").split(",")]
    if len(set(header)) != len(header) or int(nonblank.sum()) - 1 < min_rows:
        return None
    if any(c.required and c.name not in header for c in columns):
        return None
    import pandas as pd

    present = [c for c in columns if c.name in header]
    dtypes = {c.name: str for c in present if c.kind in ("str", "time")}
    try:
        df = pd.read_csv(io.BytesIO(raw), usecols=[c.name for c in present], dtype=dtypes, na_filter=False,
                         skipinitialspace=True, engine="c", index_col=False)
    except Exception:
        return None
    df.columns = [str(c).strip() for c in df.columns]
    out: dict[str, np.ndarray] = {}
    for col in present:
        ser = df[col.name]
        if col.kind == "str":
            vals = np.array([v.strip() for v in ser.tolist()], dtype=object)
            if col.choices is not None and not np.isin(vals, list(col.choices)).all():
                return None
            out[col.name] = vals
            continue
        if col.kind == "time":
            try:
                out[col.name] = parse_times([v.strip() for v in ser.tolist()], str(p), col.name)
            except InputError:
                return None
            continue
        if ser.dtype.kind not in "if":
            return None
        vals = ser.to_numpy()
        if col.kind == "int":
            if vals.dtype.kind != "i":
                return None
            vals = vals.astype(np.int64)
        else:
            vals = vals.astype(np.float64)
            if col.finite and not np.isfinite(vals).all():
                return None
        lo = -np.inf if col.lo is None else col.lo
        hi = np.inf if col.hi is None else col.hi
        if ((vals < lo) | (vals > hi)).any():
            return None
        out[col.name] = vals
    return out


def _read_exact(p: Path, columns: list[Column], min_rows: int) -> dict[str, np.ndarray]:
    """Row-by-row reading that names the first offending line and column."""
    src = str(p)
    try:
        with open(p, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            try:
                header = next(reader)
            except StopIteration:
                raise InputError(src, None, "a header row and data rows", "an empty file") from None
            header = [h.strip() for h in header]
            rows = list(reader)
    except FileNotFoundError:
        raise InputError(src, None, "an existing CSV file", "no such file") from None
    except UnicodeDecodeError:
        raise InputError(src, None, "UTF-8 text", "undecodable bytes") from None
    except csv.Error as exc:
        raise InputError(src, None, "well-formed CSV", str(exc)) from None
    except OSError as exc:
        raise InputError(src, None, "a readable CSV file", str(exc.strerror or exc)) from None
    rows = [r for r in rows if any(c.strip() for c in r)]
    index: dict[str, int] = {}
    for i, h in enumerate(header):
        if h in index:
            raise InputError(src, "header", "unique column names", f"{h!r} twice")
        index[h] = i
    for col in columns:
        if col.required and col.name not in index:
            raise InputError(src, "header", f"a column {col.name!r}",
                             f"columns {', '.join(repr(h) for h in header)}")
    if len(rows) < min_rows:
        raise InputError(src, None, f"at least {min_rows} data row(s)", f"{len(rows)}")
    ncol = len(header)
    for i, r in enumerate(rows):
        if len(r) != ncol:
            raise InputError(src, f"line {i + 2}", f"{ncol} fields", f"{len(r)}")
    out: dict[str, np.ndarray] = {}
    for col in columns:
        if col.name not in index:
            continue
        j = index[col.name]
        raw = [r[j].strip() for r in rows]
        out[col.name] = _convert(src, col, raw)
    return out


def _where(col: Column, i: int) -> str:
    return f"line {i + 2}, column {col.name!r}"


def _convert(src: str, col: Column, raw: list[str]) -> np.ndarray:
    if col.kind == "str":
        arr = np.array(raw, dtype=object)
        if col.choices is not None:
            for i, v in enumerate(raw):
                if v not in col.choices:
                    raise InputError(src, _where(col, i), f"one of {', '.join(col.choices)}", repr(v))
        return arr
    if col.kind == "time":
        return parse_times(raw, src, col.name)
    try:
        if col.kind == "int":
            vals = np.array([int(v) for v in raw], dtype=np.int64)
        else:
            vals = np.array(raw, dtype=np.float64)
    except (ValueError, OverflowError):
        conv = int if col.kind == "int" else float
        for i, v in enumerate(raw):
            try:
                conv(v)
            except ValueError:
                what = "an integer" if col.kind == "int" else "a number"
                raise InputError(src, _where(col, i), what, repr(v)) from None
            if col.kind == "int" and not -(2 ** 63) <= int(v) < 2 ** 63:
                raise InputError(src, _where(col, i), "an integer of at most 64 bits", repr(v)) from None
        raise
    if col.kind == "float" and col.finite:
        bad = np.flatnonzero(~np.isfinite(vals))
        if bad.size:
            i = int(bad[0])
            raise InputError(src, _where(col, i), "a finite number", repr(raw[i]))
    if col.lo is not None or col.hi is not None:
        lo = -np.inf if col.lo is None else col.lo
        hi = np.inf if col.hi is None else col.hi
        bad = np.flatnonzero((vals < lo) | (vals > hi))
        if bad.size:
            i = int(bad[0])
            raise InputError(src, _where(col, i), f"a value in [{lo:g}, {hi:g}]", repr(raw[i]))
    return vals


def parse_times(raw: list[str] | np.ndarray, src: str = "<input>", name: str = "time") -> np.ndarray:
    """Parse ISO 8601 times into UTC ``datetime64[ns]`` (the grammar of :func:`fluxcal.io.tt2000.parse_iso`).

    ``Z`` or no offset is UTC; an offset (``-05:00``) is converted; a leap second (``23:59:60Z`` on a
    day that ends with one) is accepted and given its day's last nanosecond (UTC ns have no 23:59:60).

    Raises
    ------
    InputError
        A string that is not an ISO 8601 time, a malformed offset, a second 60 that is no leap second
        or a UTC year outside 1678-2261, naming its line (1 = header).
    """
    from fluxcal.io.tt2000 import TimeError, parse_iso_array

    items = [str(s) for s in raw]
    cleaned = [s[:-1] if s.endswith(("Z", "z")) else s for s in items]
    # the usual column: YYYY-MM-DD..., no offset, no second 60 -> numpy's vectorized parse
    plain = all(len(s) >= 10 and s[4] == "-" and s[7] == "-" and s[:4].isdigit() and "+" not in s
                and "-" not in s[10:] and ":60" not in s for s in cleaned)
    if plain:
        try:
            out = np.array(cleaned, dtype="datetime64[ns]")
        except ValueError:
            out = None
        if out is not None and out.size:
            years = np.asarray(cleaned, dtype="U4").astype(np.int64)
            if not np.isnat(out).any() and (years == out.astype("datetime64[Y]").astype(np.int64) + 1970).all():
                return out  # numpy wraps years outside 1678-2261 silently: the years must survive
        elif out is not None:
            return out
    try:
        ns, _ = parse_iso_array(items)
    except TimeError as exc:
        raise InputError(src, f"line {exc.index + 2}, column {name!r}", exc.expected, repr(items[exc.index])) from None
    return ns.astype("datetime64[ns]")


def parse_times_exact(raw: list[str] | np.ndarray, src: str = "<input>",
                      name: str = "time") -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`parse_times` (UTC ``datetime64[ns]``, every refusal worded the same), and the TT2000 ns (N,) int64
    of every element when one of them lies inside a leap second (``23:59:60.…``: UTC ns give it the day's
    last ns, TT2000 keeps it distinct and in order), else None."""
    from fluxcal.io.tt2000 import parse_iso_array

    items = [str(s) for s in raw]
    utc = parse_times(items, src, name)
    return utc, (parse_iso_array(items)[1] if any(":60" in s for s in items) else None)


def check_time_span(text: str, t: np.datetime64, src: str, where: str | None, shown: object | None = None) -> None:
    """Refuse a parsed time whose year did not survive ``datetime64[ns]`` (it spans 1678-2261 only).

    numpy wraps a year outside the span silently (``np.datetime64("3000-01-01", "ns")`` is in 1830);
    ``text`` is the ISO string that was parsed into ``t``.

    Raises
    ------
    InputError
        The year of ``text`` differs from the year of ``t``, or ``t`` is NaT.
    """
    from fluxcal.io.tt2000 import TimeError, parse_iso

    try:  # the exact parse (offsets converted, a leap second accepted) decides; numpy's ``t`` must agree
        ns, _ = parse_iso(text)
    except TimeError as exc:
        raise InputError(src, where, exc.expected, repr(shown if shown is not None else text)) from None
    if np.isnat(t) or abs(int(t.astype("datetime64[ns]").astype(np.int64)) - ns) >= 1_000_000_000:
        raise InputError(src, where, "an ISO 8601 UTC time between 1678 and 2261 (the span of datetime64[ns])",
                         repr(shown if shown is not None else text))
