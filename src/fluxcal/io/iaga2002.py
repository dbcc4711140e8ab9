"""INTERMAGNET's IAGA-2002 exchange format (one-minute and one-second data): reader and writer.

Layout (IAGA-2002, as INTERMAGNET and USGS write it): header lines ``" KEY<pad to column 25>VALUE  |"``
(``Format``, ``Source of Data``, ``Station Name``, ``IAGA Code``, ``Geodetic Latitude``, ``Geodetic
Longitude``, ``Elevation``, ``Reported``, ``Sensor Orientation``, ``Digital Sampling``, ``Data Interval
Type``, ``Data Type`` ...), comment lines ``" # TEXT  |"``, the column line ``DATE TIME DOY`` followed by
four column names (IAGA code + element code, ``NUL`` for an unused column), then one row per sample:
``YYYY-MM-DD hh:mm:ss.sss DOY`` and four values with two decimals. Times are UTC, the start of the
sample period. 99999 (missing) and 88888 (not recorded) mark absent values: they are read as NaN, and
NaN is written as 99999.00. D and I are in minutes of arc in the file and in degrees in
:class:`~fluxcal.io.geomag.GeomagSeries`.

The reader parses the data rows with vectorised numpy on the file's bytes (no Python loop per row);
the writer formats them the same way. A file fluxcal writes is read back and rewritten byte for byte.
A header that lies about its columns (``Reported`` not the column line's elements, a row with another
number of fields, a bad date or day of year) is refused with one line naming the file, the line, what
was expected and what was found.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fluxcal.errors import InputError
from fluxcal.io.arrays import rows_any
from fluxcal.io.geomag import ANGLE_ELEMENTS, GeomagSeries

__all__ = ["BLOCK_ROWS", "MISSING", "IagaBlocks", "read_iaga2002", "write_iaga2002"]

#: The value written for a missing sample.
MISSING = 99999.0
#: Values at or above this are missing markers (88888 "not recorded", 99999 "missing").
_MISSING_FROM = 88888.0
#: Element codes of IAGA-2002 columns.
_CODES = ("X", "Y", "Z", "F", "H", "D", "E", "I", "G", "S", "NUL")
#: Header keys every IAGA-2002 file carries, in the order of the format (written when a series lacks them).
_STANDARD_KEYS = ("Format", "Source of Data", "Station Name", "IAGA Code", "Geodetic Latitude", "Geodetic Longitude",
                  "Elevation", "Reported", "Sensor Orientation", "Digital Sampling", "Data Interval Type", "Data Type")
_NS_PER_DAY = 86_400_000_000_000
_POW10 = 10 ** np.arange(19, dtype=np.int64)
_POW10F = 10.0 ** np.arange(19)
#: Rows parsed per block (bounds the temporary arrays of the vectorised parser: ~100 MB at most).
_BLOCK_ROWS = 1 << 18


def _norm(key: str) -> str:
    return key.replace(" ", "").lower()


def _split_header_line(body: str) -> tuple[str, str]:
    """KEY and VALUE of a header line (the bar already removed)."""
    if len(body) > 24 and body[23] == " " and body[1:24].strip():
        return body[:24].strip(), body[24:].strip()
    text = body.strip()
    for key in _STANDARD_KEYS:  # a standard key followed by any spacing
        m = re.match(r"\s+".join(map(re.escape, key.split())) + r"(\s+|$)", text, flags=re.IGNORECASE)
        if m:
            return text[:m.end()].strip(), text[m.end():].strip()
    parts = re.split(r"\s{2,}", text, maxsplit=1)
    return parts[0], (parts[1] if len(parts) > 1 else "")


def read_iaga2002(path: str | os.PathLike[str]) -> GeomagSeries:
    """Read an IAGA-2002 file.

    Parameters
    ----------
    path : path-like
        The file (``.min``, ``.sec`` or any name: the ``Format`` line decides).

    Returns
    -------
    GeomagSeries
        Times (UTC, datetime64[ns]); the elements of the column line (nT; D, I in degrees; NaN where
        missing), the header (key as written to value) and comment lines verbatim, the column layout.

    Raises
    ------
    InputError
        No ``Format IAGA-2002`` first line; no ``IAGA Code``; no column line; ``Reported`` (when
        present, as the format requires) not the column line's elements; a column not named IAGA code + element; a row
        with another number of fields, a non-numeric value, a bad date or time, a day of year that is
        not the date's, times not strictly increasing.
    """
    p = Path(path)
    src = str(p)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise InputError(src, None, "an existing IAGA-2002 file", "no such file") from None
    except OSError as exc:
        raise InputError(src, None, "a readable IAGA-2002 file", str(exc.strerror or exc)) from None
    raw = _newlines(raw)
    head = _parse_header(raw, src, complete=True)
    assert head is not None  # complete=True: a header without a column line raised
    time, values = _parse_rows(raw, head.pos, head.col_line, len(head.names), src, head.names)
    return _series_of(head, time, values, src)


def _newlines(raw: bytes) -> bytes:
    """CR LF and lone CR line ends as LF (applied to line-aligned pieces it gives what it gives the whole)."""
    if b"\r" in raw:
        return raw.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    return raw


@dataclass(frozen=True)
class _Head:
    """What the header block of an IAGA-2002 file says (the lines up to and including the column line)."""

    header: dict[str, str]
    comments: tuple[str, ...]
    layout: tuple[str, ...]
    names: list[str]
    col_line: int
    pos: int  # the byte offset of the first data line


def _parse_header(raw: bytes, src: str, complete: bool) -> _Head | None:
    """The header block at the start of ``raw`` (LF line ends), checked.

    ``complete`` False: ``raw`` is a line-aligned prefix of the file and None means "no column line yet,
    read more"; True: ``raw`` is the whole file and no column line is an error.
    """
    header: dict[str, str] = {}
    comments: list[str] = []
    pos = 0
    line_no = 0
    columns: list[str] | None = None
    while pos < len(raw):
        end = raw.find(b"\n", pos)
        end = len(raw) if end < 0 else end
        line_no += 1
        try:
            text = raw[pos:end].decode("ascii")
        except UnicodeDecodeError:
            raise InputError(src, f"line {line_no}", "an ASCII header line", "non-ASCII bytes") from None
        pos = end + 1
        body = text.rstrip()
        if body.endswith("|"):
            body = body[:-1].rstrip()
        if line_no == 1:
            key, value = _split_header_line(body)
            if _norm(key) != "format" or _norm(value) != "iaga-2002":
                raise InputError(src, "line 1", "the header line 'Format IAGA-2002'", repr(text.strip()[:60]))
        stripped = body.strip()
        if stripped.startswith("DATE"):
            columns = stripped.split()
            break
        if not stripped:
            continue
        if stripped.startswith("#"):
            c = stripped[1:]
            comments.append(c[1:] if c.startswith(" ") else c)
            continue
        key, value = _split_header_line(body)
        header[key] = value
    if columns is None:
        if not complete:
            return None
        raise InputError(src, None, "a column line 'DATE TIME DOY ...' ending the header", "none")
    col_line = line_no
    lower = {_norm(k): k for k in header}
    if "iagacode" not in lower:
        raise InputError(src, "header", "an 'IAGA Code' line (the station, which begins each column name)", "none")
    station = header[lower["iagacode"]].strip().upper()
    if columns[:3] != ["DATE", "TIME", "DOY"] or len(columns) < 4:
        raise InputError(src, f"line {col_line}", "a column line 'DATE TIME DOY' followed by the element columns",
                         repr(" ".join(columns)))
    names = columns[3:]
    layout: list[str] = []
    for name in names:
        up = name.upper()
        code = up[len(station):] if station and up.startswith(station) else ""
        if code not in _CODES:
            raise InputError(src, f"line {col_line}, column {name!r}",
                             f"a column named IAGA code {station!r} + element ({', '.join(_CODES)})", repr(name))
        if code != "NUL" and code in layout:
            raise InputError(src, f"line {col_line}, column {name!r}", "each element once", f"{code} twice")
        layout.append(code)
    reported = header[lower["reported"]].strip().upper() if "reported" in lower else "".join(layout)
    if reported != "".join(layout):
        raise InputError(src, f"line {_line_of(raw, 'reported')}, 'Reported'",
                         f"the elements of the column line ({''.join(layout)})", repr(reported),
                         "the header must describe the columns the file holds")
    return _Head(header, tuple(comments), tuple(layout), names, col_line, pos)


def _series_of(head: _Head, time: np.ndarray, values: np.ndarray, src: str) -> GeomagSeries:
    """The series of parsed rows: missing markers as NaN, D and I in degrees."""
    elements: dict[str, np.ndarray] = {}
    for j, code in enumerate(head.layout):
        if code == "NUL":
            continue
        v = values[:, j]
        v[v >= _MISSING_FROM] = np.nan
        elements[code] = v / 60.0 if code in ANGLE_ELEMENTS else v
    return GeomagSeries(time=time, elements=elements, header=head.header, comments=head.comments,
                        layout=head.layout, source=src, format="IAGA-2002")


#: The first byte of a data line's field (the tokenizer's non-blank bytes: not space, tab or LF).
_FILLED = re.compile(rb"[^ \t\n]")
#: Data rows per block of :class:`IagaBlocks` (peak RSS of `fluxcal apply` ~75 MB for four columns).
BLOCK_ROWS = 1 << 16


class IagaBlocks:
    """An IAGA-2002 file read in blocks of rows: the header once, then the data a block at a time.

    ``with IagaBlocks(path) as r:`` parses and checks the header (:attr:`head`: a series of no rows with
    the header, comments and layout); iterating gives the data as :class:`GeomagSeries` of at most
    ``block_rows`` rows each, in file order, each parsed by the reader of :func:`read_iaga2002` (the
    same values and times: the concatenated blocks are the series :func:`read_iaga2002` returns), with
    its checks and line numbers; times are also checked to increase across blocks. Memory is bounded
    by the block size, not the file's.

    Parameters
    ----------
    path : path-like
        The IAGA-2002 file.
    block_rows : int
        Lines of data per block (blank lines count; at least 1).

    Raises
    ------
    InputError
        What :func:`read_iaga2002` refuses: the header's faults when opened, a data row's while
        iterating (a file with several faults may be refused for another of them than
        :func:`read_iaga2002` names first: the blocks are checked in order).
    """

    def __init__(self, path: str | os.PathLike[str], block_rows: int = BLOCK_ROWS) -> None:
        self.source = str(Path(path))
        self.block_rows = max(1, int(block_rows))
        try:
            self._fh = open(path, "rb")  # closed by close() / __exit__
        except FileNotFoundError:
            raise InputError(self.source, None, "an existing IAGA-2002 file", "no such file") from None
        except OSError as exc:
            raise InputError(self.source, None, "a readable IAGA-2002 file", str(exc.strerror or exc)) from None
        self._carry = b""
        self._read_size = 1 << 16
        try:
            prefix = b""
            while True:
                chunk = self._next_chunk()
                if chunk is not None:
                    prefix += chunk
                head = _parse_header(prefix, self.source, complete=chunk is None)
                if head is not None:
                    break
        except BaseException:
            self.close()
            raise
        self._head = head
        self._rest = prefix[head.pos:]
        self._read_size = max(1 << 16, self.block_rows * (31 + 10 * len(head.names)))
        self.head = _series_of(head, np.empty(0, "datetime64[ns]"), np.empty((0, len(head.names))), self.source)

    def _next_chunk(self) -> bytes | None:
        """The next line-aligned piece of the file with LF line ends, or None at its end."""
        while True:
            buf = self._fh.read(self._read_size)
            if not buf:
                rest, self._carry = self._carry, b""
                return _newlines(rest) if rest else None
            buf = self._carry + buf
            cut = buf.rfind(b"\n") + 1
            if cut == 0:
                self._carry = buf
                continue
            self._carry = buf[cut:]
            return _newlines(buf[:cut])

    def __iter__(self) -> Iterator[GeomagSeries]:
        head, src, n = self._head, self.source, self.block_rows
        pending, self._rest = self._rest, b""
        line0 = head.col_line  # lines before the pending bytes
        last: int | None = None  # the previous block's last time (ns)
        rows = 0
        eof = False
        while pending or not eof:
            nl = np.flatnonzero(np.frombuffer(pending, np.uint8) == 10)
            while nl.size < n and not eof:
                chunk = self._next_chunk()
                if chunk is None:
                    eof = True
                    break
                pending += chunk
                nl = np.flatnonzero(np.frombuffer(pending, np.uint8) == 10)
            cut = int(nl[n - 1]) + 1 if nl.size >= n else len(pending)
            block, pending = pending[:cut], pending[cut:]
            lines = min(int(nl.size), n)
            filled = _FILLED.search(block)
            if filled is not None:  # not only blank lines (the tokenizer skips those)
                time, values = _parse_rows(block, 0, head.col_line, len(head.names), src, head.names, first=line0)
                t0 = int(time[0].astype(np.int64))
                if last is not None and t0 <= last:
                    line = line0 + 1 + block.count(b"\n", 0, filled.start())
                    raise InputError(src, f"line {line}, column 'TIME'", "strictly increasing times",
                                     "a repeated time" if t0 == last else "an earlier time")
                last = int(time[-1].astype(np.int64))
                rows += time.shape[0]
                yield _series_of(head, time, values, src)
            line0 += lines
        if rows == 0:
            raise InputError(src, None, "data rows after the column line", "none")

    def close(self) -> None:
        """Close the file."""
        self._fh.close()

    def __enter__(self) -> IagaBlocks:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _line_of(raw: bytes, norm_key: str) -> int:
    """The 1-based line number of a header key (for messages)."""
    for i, line in enumerate(raw.split(b"\n", 64)[:64]):
        text = line.decode("ascii", "replace")
        if _norm(_split_header_line(text.rstrip().rstrip("|").rstrip())[0]) == norm_key:
            return i + 1
    return 0


def _parse_rows(raw: bytes, start: int, col_line: int, ncols: int, src: str,
                names: list[str], first: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Times (datetime64[ns]) and values (float64, shape (N, ncols)) of the data rows, vectorised.

    The usual file (every row the format's fixed columns: 70 characters, values ``%10.2f``) is cut
    into a (rows, 70) byte matrix and read column by column; any other layout (other spacing, other
    decimals) goes through a whitespace tokenizer, also vectorised, which also words the errors.
    ``first``: the number of lines before ``raw[start:]`` in the file (``col_line`` when it follows the
    column line; more for a later block of :class:`IagaBlocks`), for the line numbers of errors.
    """
    data = np.frombuffer(raw, dtype=np.uint8)[start:]
    if data.size and data[-1] != 10:
        data = np.concatenate([data, np.array([10], np.uint8)])
    fixed = _fixed_width(data, ncols)
    if fixed is not None:
        time, values = fixed
        dt = np.diff(time.astype(np.int64))
        if not (dt <= 0).any():
            return time, values
    return _tokenized(data, col_line, ncols, src, names, col_line if first is None else first)


def _digits_value(d: np.ndarray, cols: tuple[int, ...]) -> np.ndarray:
    """The decimal integer of digit values ``d[:, cols]`` (most significant first), int64, by Horner's rule
    on whole columns."""
    acc = d[:, cols[0]].astype(np.int64)
    for c in cols[1:]:
        acc *= 10
        acc += d[:, c]
    return acc


def _isdig(c: np.ndarray) -> np.ndarray:
    """ASCII digits among bytes (uint8: one subtraction, wrapping below '0', and one comparison)."""
    if c.dtype == np.uint8:
        return (c - np.uint8(48)) < 10
    return (c >= 48) & (c <= 57)


def _dig(c: np.ndarray) -> np.ndarray:
    """Digit values of ASCII bytes; blanks, '-', '.' (all below '0') give 0."""
    return np.maximum(c, 48) - 48


#: The fixed columns of a standard data row before its values ('d': a digit).
_ROW = np.frombuffer(b"dddd-dd-dd dd:dd:dd.ddd ddd   ", np.uint8)


def _fixed_width(data: np.ndarray, ncols: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The standard layout read as a byte matrix, or None when any row departs from it (then the
    tokenizer reads the file and names the first bad field).

    Each value field is ``%10.2f``: the decimal point in its eighth column, digits around it, blanks
    and at most one minus sign (just before the first digit) in the six leading columns.
    """
    width = 30 + 10 * ncols
    if data.size == 0 or data.size % (width + 1):
        return None
    n = data.size // (width + 1)
    m = data.reshape(n, width + 1)
    if not (m[:, width] == 10).all():
        return None
    digit = _ROW == ord("d")
    prefix = m[:, :30]
    if not (((prefix == _ROW) | digit).all() and (_isdig(prefix) | ~digit).all()):
        return None
    times = _times(m[:, 0:10], m[:, 11:23], m[:, 24:27], np.full(n, 3), None)
    if times is None:
        return None
    values = np.empty((n, ncols), dtype=np.float64)
    for a in range(0, n, _BLOCK_ROWS):
        f = np.ascontiguousarray(m[a:a + _BLOCK_ROWS, 30:width]).reshape(-1, 10)
        if not ((f[:, 7] == 46).all() and _isdig(f[:, 6]).all() and _isdig(f[:, 8]).all() and _isdig(f[:, 9]).all()):
            return None
        lead = f[:, :6]
        if not ((lead == 32) | (lead == 45) | _isdig(lead)).all():
            return None
        cls = (lead >= 45).view(np.uint8) + (lead >= 48).view(np.uint8)  # 0 blank, 1 minus, 2 digit
        minus = cls == 1
        # blanks, then a minus sign or none, then digits: non-decreasing classes put the minus signs side by
        # side, so "at most one" is "no two adjacent"
        if not ((cls[:, 1:] >= cls[:, :-1]).all() and not (minus[:, 1:] & minus[:, :-1]).any()):
            return None
        # the digits' integer (exact in int64 and in float64, < 2^53), then one rounding: float(text)
        v = _digits_value(_dig(f), (0, 1, 2, 3, 4, 5, 6, 8, 9)).astype(np.float64) / 100.0
        v[rows_any(minus)] *= -1.0
        values[a:a + _BLOCK_ROWS] = v.reshape(-1, ncols)
    return times, values


def _tokenized(data: np.ndarray, col_line: int, ncols: int, src: str,
               names: list[str], first: int) -> tuple[np.ndarray, np.ndarray]:
    """Any whitespace-separated layout: tokens found by byte classes, one row per non-blank line."""
    if data.size == 0:
        raise InputError(src, None, "data rows after the column line", "none")
    nl = np.flatnonzero(data == 10)
    space = (data == 32) | (data == 9) | (data == 10)
    prev = np.concatenate([[True], space[:-1]])
    nxt = np.concatenate([space[1:], [True]])
    tok_start = np.flatnonzero(~space & prev)
    tok_end = np.flatnonzero(~space & nxt) + 1
    line_of_tok = np.searchsorted(nl, tok_start)
    per_line = np.bincount(line_of_tok, minlength=nl.size)
    want = 3 + ncols
    bad = np.flatnonzero((per_line != want) & (per_line != 0))
    if bad.size:
        i = int(bad[0])
        raise InputError(src, f"line {first + 1 + i}",
                         f"{want} fields (DATE TIME DOY and the {ncols} columns of line {col_line})",
                         f"{int(per_line[i])} fields", "the header must describe the columns the file holds")
    rows = np.flatnonzero(per_line)  # blank lines are skipped
    n = rows.size
    if n == 0:
        raise InputError(src, None, "data rows after the column line", "none")
    starts = tok_start.reshape(n, want)
    lens = (tok_end - tok_start).reshape(n, want)
    line_numbers = first + 1 + rows

    def text(i: int, k: int) -> str:
        return bytes(data[starts[i, k]:starts[i, k] + lens[i, k]]).decode("ascii", "replace")

    ok_len = (lens[:, 0] == 10) & (lens[:, 1] == 12) & (lens[:, 2] <= 3)
    bad = np.flatnonzero(~ok_len)
    if bad.size:
        i = int(bad[0])
        k = 0 if lens[i, 0] != 10 else 1 if lens[i, 1] != 12 else 2
        what = ("a date YYYY-MM-DD", "a time hh:mm:ss.sss", "a day of year (1-366)")[k]
        raise InputError(src, f"line {int(line_numbers[i])}, column {('DATE', 'TIME', 'DOY')[k]!r}", what,
                         repr(text(i, k)))
    err = (src, line_numbers, text)
    time = _times(_chars(data, starts[:, 0], 10), _chars(data, starts[:, 1], 12), _chars(data, starts[:, 2], 3),
                  lens[:, 2], err)
    if time is None:  # pragma: no cover - with ``err`` given, _times raises on a bad field instead
        raise RuntimeError("IAGA-2002 times unparsed without an error")
    values = np.empty((n, ncols), dtype=np.float64)
    for a in range(0, n, _BLOCK_ROWS):
        b = min(n, a + _BLOCK_ROWS)
        values[a:b] = _parse_numbers(data, starts[a:b, 3:], lens[a:b, 3:], line_numbers[a:b], src, names)
    dt = np.diff(time.astype(np.int64))
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise InputError(src, f"line {int(line_numbers[i])}, column 'TIME'", "strictly increasing times",
                         "a repeated time" if dt[i - 1] == 0 else "an earlier time")
    return time, values


def _chars(data: np.ndarray, starts: np.ndarray, width: int) -> np.ndarray:
    idx = starts[:, None] + np.arange(width)
    return data[np.minimum(idx, data.size - 1)]


def days_from_civil(y: np.ndarray, m: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Days since 1970-01-01 of proleptic Gregorian dates (vectorised; H. Hinnant's algorithm)."""
    y = y - (m <= 2)
    era = np.floor_divide(y, 400)
    yoe = y - era * 400
    doy = (153 * (m + np.where(m > 2, -3, 9)) + 2) // 5 + d - 1
    doe = yoe * 365 + yoe // 4 - yoe // 100 + doy
    return era * 146097 + doe - 719468


def civil_from_days(z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Year, month, day of days since 1970-01-01 (vectorised inverse of :func:`days_from_civil`)."""
    z = z + 719468
    era = np.floor_divide(z, 146097)
    doe = z - era * 146097
    yoe = (doe - doe // 1460 + doe // 36524 - doe // 146096) // 365
    y = yoe + era * 400
    doy = doe - (365 * yoe + yoe // 4 - yoe // 100)
    mp = (5 * doy + 2) // 153
    d = doy - (153 * mp + 2) // 5 + 1
    m = mp + np.where(mp < 10, 3, -9)
    return y + (m <= 2), m, d


def _times(d: np.ndarray, t: np.ndarray, doy_c: np.ndarray, doy_w: np.ndarray, err) -> np.ndarray | None:
    """UTC times of the DATE (n, 10), TIME (n, 12) and DOY (n, 3) characters.

    ``err`` is ``(source, line_numbers, text(i, k))`` to raise the one-line error on the first bad
    field, or None to return None instead (the fixed-width reader then hands over to the tokenizer).
    The date is checked and converted once per run of equal dates (a month of second data has thirty).
    """
    n = d.shape[0]
    change = np.empty(n, dtype=bool)
    change[:1] = True
    np.any(d[1:] != d[:-1], axis=1, out=change[1:])
    first = np.flatnonzero(change)
    inv = np.cumsum(change) - 1
    du = d[first]
    ok_d = _isdig(du[:, [0, 1, 2, 3, 5, 6, 8, 9]]).all(axis=1) & (du[:, 4] == 45) & (du[:, 7] == 45)
    D = _dig(du).astype(np.int64)
    y = D[:, 0] * 1000 + D[:, 1] * 100 + D[:, 2] * 10 + D[:, 3]
    mo, dd = D[:, 5] * 10 + D[:, 6], D[:, 8] * 10 + D[:, 9]
    leap = ((y % 4 == 0) & (y % 100 != 0)) | (y % 400 == 0)
    mdays = np.array([31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31])[np.clip(mo - 1, 0, 11)] + (leap & (mo == 2))
    ok_d &= (mo >= 1) & (mo <= 12) & (dd >= 1) & (dd <= mdays) & (y >= 1678) & (y <= 2261)
    days_u = days_from_civil(y, mo, dd)
    doy_u = days_u - days_from_civil(y, np.ones_like(y), np.ones_like(y)) + 1
    td = _dig(t)  # hh:mm:ss.sss digits, column by column (a (N, 12) @ (12, 4) product costs 10-30x more)
    hh, mi, ss, ms = (_digits_value(td, cols) for cols in ((0, 1), (3, 4), (6, 7), (9, 10, 11)))
    leap = (ss == 60) & (hh == 23) & (mi == 59)  # 23:59:60.sss: valid on a day that ends with a leap second
    if leap.any():
        from fluxcal.io.tt2000 import day_ends_with_leap_second

        rows = np.flatnonzero(leap)
        leap[rows] = [day_ends_with_leap_second(int(days_u[inv[r]])) for r in rows.tolist()]
    ok_t = ((hh < 24) & (mi < 60) & ((ss < 60) | leap) & _isdig(t[:, [0, 1, 3, 4, 6, 7, 9, 10, 11]]).all(axis=1)
            & (t[:, 2] == 58) & (t[:, 5] == 58) & (t[:, 8] == 46))
    mask = np.arange(3) < doy_w[:, None]
    okc = np.where(mask, _isdig(doy_c), True).all(axis=1) & (doy_w >= 1)
    pw = np.where(mask, doy_w[:, None] - 1 - np.arange(3), 0)
    doy = np.where(mask, _dig(doy_c).astype(np.int64) * np.array([1, 10, 100])[pw], 0).sum(axis=1)
    ok_doy = okc & (doy == doy_u[inv])
    ok_d = ok_d[inv]
    if err is None:
        if not (ok_d.all() and ok_t.all() and ok_doy.all()):
            return None
    else:
        src, line_numbers, text = err
        t_what = "a time hh:mm:ss.sss (UTC, seconds below 60; 60 only in 23:59:60 of a day ending with a leap second)"
        for ok, k, what in ((ok_d, 0, "a date YYYY-MM-DD"), (ok_t, 1, t_what), (ok_doy, 2, None)):
            bad = np.flatnonzero(~ok)
            if bad.size:
                i = int(bad[0])
                u = inv[i]
                if what is None:
                    what = f"the day of year of {y[u]:04d}-{mo[u]:02d}-{dd[u]:02d} ({int(doy_u[u]):03d})"
                raise InputError(src, f"line {int(line_numbers[i])}, column {('DATE', 'TIME', 'DOY')[k]!r}", what,
                                 repr(text(i, k)))
    # a leap second's sample gets its day's last ns (UTC ns have no 23:59:60; fluxcal.io.tt2000)
    sod = np.minimum(((hh * 60 + mi) * 60 + ss) * 1_000_000_000 + ms * 1_000_000, _NS_PER_DAY - 1)
    return (days_u[inv] * _NS_PER_DAY + sod).astype("datetime64[ns]")


def _parse_numbers(data: np.ndarray, starts: np.ndarray, lens: np.ndarray, line_numbers: np.ndarray, src: str,
                   names: list[str]) -> np.ndarray:
    """Decimal numbers ``[+-]digits[.digits]`` of the value fields, exactly as ``float()`` reads them.

    The digits (at most 15) make a mantissa exact in a double and the value is mantissa / 10**decimals:
    one correctly rounded division, the same double that ``float(text)`` gives.
    """
    n, k = starts.shape
    w = int(lens.max()) if lens.size else 1
    flat_s, flat_l = starts.ravel(), lens.ravel()
    if w > 20:
        i = int(np.argmax(flat_l > 20))
        raise _bad_number(data, flat_s, flat_l, i, k, line_numbers, src, names)
    c = _chars(data, flat_s, w)
    col = np.arange(w)
    inside = col < flat_l[:, None]
    isdig = (c >= 48) & (c <= 57) & inside
    isdot = (c == 46) & inside
    sign = ((c[:, 0] == 45) | (c[:, 0] == 43))
    neg = c[:, 0] == 45
    valid = (isdig | isdot | ((col == 0) & sign[:, None]) | ~inside).all(axis=1)
    ndig = isdig.sum(axis=1)
    valid &= (isdot.sum(axis=1) <= 1) & (ndig >= 1) & (ndig <= 15)  # 15 digits: an exact double mantissa
    bad = np.flatnonzero(~valid)
    if bad.size:
        raise _bad_number(data, flat_s, flat_l, int(bad[0]), k, line_numbers, src, names)
    right = np.cumsum(isdig[:, ::-1], axis=1)[:, ::-1] - 1  # digits to the right of each digit
    mant = np.where(isdig, _dig(c).astype(np.int64) * _POW10[np.clip(right, 0, 18)], 0).sum(axis=1)
    dotpos = np.where(isdot.any(axis=1), np.argmax(isdot, axis=1), w)
    ndec = (isdig & (col > dotpos[:, None])).sum(axis=1)
    v = mant / _POW10F[ndec]
    v = np.where(neg, -v, v)
    return v.reshape(n, k)


def _bad_number(data: np.ndarray, s: np.ndarray, ln: np.ndarray, i: int, k: int, line_numbers: np.ndarray,
                src: str, names: list[str]) -> InputError:
    found = bytes(data[s[i]:s[i] + ln[i]]).decode("ascii", "replace")
    return InputError(src, f"line {int(line_numbers[i // k])}, column {names[i % k]!r}",
                      "a decimal number such as 20799.04 (99999.00 when missing)", repr(found))


# ----------------------------------------------------------------------------------------------- writer


def _header_line(key: str, value: str) -> str:
    return f" {key:<23}{value:<45}|"


def _digit_table(count: int, width: int) -> np.ndarray:
    """(count, width) ASCII digits of 0..count-1, zero-padded."""
    x = np.arange(count, dtype=np.int64)
    out = np.empty((count, width), dtype=np.uint8)
    for j in range(width - 1, -1, -1):
        out[:, j] = 48 + x % 10
        x //= 10
    return out


_TABLES: dict[str, np.ndarray] = {}


def _tables(rows: int = 1_000_000) -> dict[str, np.ndarray]:
    """Lookup tables of the writer: the last digits ``d.dd`` of a value in cents (1000 rows) and the integer
    part above them right-aligned in six columns, unsigned and with its minus sign, for at least ``rows``
    integer parts (0 .. rows-1).  Built once per process at the next power of ten (a geomagnetic field in nT
    needs 10^4 of the 10^6 rows: the full table would cost every run ~50 ms); rebuilt larger when needed."""
    if not _TABLES or len(_TABLES["top"]) < rows:
        size = 10 ** max(1, min(6, math.ceil(math.log10(max(rows, 2)))))
        low = _digit_table(1000, 3)
        tail = np.empty((1000, 4), dtype=np.uint8)
        tail[:, 0], tail[:, 1], tail[:, 2:] = low[:, 0], 46, low[:, 1:]
        top = _digit_table(size, 6)
        lead = np.cumsum(top != 48, axis=1) == 0  # leading zeros: blanks
        top[lead] = 32
        neg = top.copy()
        ndig = 6 - lead.sum(axis=1)
        signed = np.flatnonzero(ndig < 6)
        neg[signed, 5 - ndig[signed]] = 45
        _TABLES.update(tail=tail, top=top, neg=neg)
    return _TABLES


def _format_values(v: np.ndarray) -> np.ndarray:
    """``%10.2f`` of each value as a (N, 10) byte matrix, vectorised (NaN -> 99999.00).

    The same text as Python's ``f"{x:10.2f}"``: values whose scaled fraction lies near a half (where
    rounding v*100 and rounding the exact decimal expansion might differ) are formatted by Python.
    """
    v = np.where(np.isnan(v), MISSING, v)
    neg = np.signbit(v)
    wide = ~np.isfinite(v) | (np.abs(v) >= np.where(neg, 99_999.995, 9_999_999.995))
    if wide.any():
        raise InputError("IAGA-2002 output", None, "values that fit the format's 10 columns (-1e5 < v < 1e7)",
                         repr(float(v[wide][0])))
    t = np.abs(v) * 100.0
    a = np.rint(t).astype(np.int64)
    near = np.abs(t - np.floor(t) - 0.5) < 1e-6
    for i in np.flatnonzero(near):
        a[i] = abs(int(f"{v[i]:.2f}".replace(".", "")))
    hi = a // 1000
    tb = _tables(int(hi.max()) + 1 if hi.size else 1)
    out = np.empty((v.size, 10), dtype=np.uint8)
    out[:, 6:] = tb["tail"][a % 1000]
    out[:, :6] = np.where(neg[:, None], tb["neg"][hi], tb["top"][hi])
    return out


_LEVEL_TYPES = {"1": "variation", "2": "provisional", "3": "quasi-definitive", "4": "definitive"}


def iaga_header(series: GeomagSeries, interval_s: float | None = None) -> tuple[dict[str, str], tuple[str, ...]]:
    """The header lines and comments to write: an IAGA-2002 series' own, or those an ImagCDF's global
    attributes give (institution, observatory, IAGA code, position, orientation, publication level as
    data type, ``Data Interval Type`` from the median sample interval: ``series.interval_s`` unless
    ``interval_s`` gives it, s; its ``Comments`` attribute as comment lines)."""
    if series.format != "ImagCDF":
        return dict(series.header), tuple(series.comments)
    import textwrap

    h = series.header_value
    step = series.interval_s if interval_s is None else interval_s
    interval = {60.0: "1-minute", 1.0: "1-second", 3600.0: "1-hour", 86400.0: "1-day"}.get(step or 0.0, "")
    header = {"Format": "IAGA-2002", "Source of Data": str(h("Institution") or ""),
              "Station Name": str(h("ObservatoryName") or ""), "IAGA Code": series.station,
              "Geodetic Latitude": str(h("Latitude") or ""), "Geodetic Longitude": str(h("Longitude") or ""),
              "Elevation": str(h("Elevation") or ""), "Reported": "",
              "Sensor Orientation": str(h("VectorSensOrient") or ""),
              "Digital Sampling": str(h("DigitalSampling") or ""), "Data Interval Type": interval,
              "Data Type": _LEVEL_TYPES.get(str(h("PublicationLevel") or "").strip(), "")}
    comments = tuple(textwrap.wrap(str(h("Comments") or ""), 66)) + tuple(series.comments)
    return header, comments


def write_iaga2002(path: str | os.PathLike[str], series: GeomagSeries) -> None:
    """Write ``series`` as IAGA-2002, atomically (never a partial file).

    Parameters
    ----------
    path : path-like
        The output file.
    series : GeomagSeries
        Its header is written in its own order (missing standard keys added, ``Reported`` set to the
        layout), then its comments, the column line (IAGA code + element code) and one row per
        sample: UTC time to the millisecond, the day of year, each element with two decimals (D, I
        converted to minutes of arc), NaN as 99999.00. At most four columns; fewer are padded with
        ``NUL`` columns.

    Raises
    ------
    InputError
        More than four elements, an element without a code of the format, times before 1678 or
        after 2261, a value that does not fit ten columns.
    """
    from fluxcal.io.atomic import atomic_write

    layout = iaga_layout(path, series)
    head = iaga_head(series, layout)
    buf = iaga_rows(path, series, layout)
    with atomic_write(path, "wb") as fh:
        fh.write(head)
        fh.write(buf.data)


def iaga_layout(path: str | os.PathLike[str], series: GeomagSeries) -> list[str]:
    """The four column codes :func:`write_iaga2002` writes for ``series`` (padded with ``NUL``).

    Raises
    ------
    InputError
        More than four elements, or an element without a code of the format.
    """
    layout = list(series.layout or series.elements)
    if len(layout) > 4:
        raise InputError(str(path), None, "at most four IAGA-2002 columns", f"{len(layout)} ({''.join(layout)})",
                         "write the other elements to another file")
    for code in layout:
        if code not in _CODES:
            raise InputError(str(path), None, f"element codes among {', '.join(_CODES)}", repr(code))
    return layout + ["NUL"] * (4 - len(layout))


def iaga_head(series: GeomagSeries, layout: list[str], interval_s: float | None = None) -> bytes:
    """The header block (header lines, comments, column line) that :func:`write_iaga2002` writes, ASCII bytes;
    ``layout`` from :func:`iaga_layout`, ``interval_s`` as for :func:`iaga_header`."""
    station = series.station.upper() or "XXX"
    header, comments = iaga_header(series, interval_s)
    present = {_norm(k): k for k in header}
    for key in _STANDARD_KEYS:
        if _norm(key) not in present:
            header[key] = {"Format": "IAGA-2002", "IAGA Code": station}.get(key, "")
            present[_norm(key)] = key
    header[present["reported"]] = "".join(layout)
    lines = [_header_line(k, str(v)) for k, v in header.items()]
    lines += [f" # {c:<66}|" for c in comments]
    names = [station + code for code in layout]
    lines.append("DATE       TIME         DOY     " + "".join(f"{nm:<10}" for nm in names[:-1]) + f"{names[-1]:<7}|")
    return ("\n".join(lines) + "\n").encode("ascii", "replace")


def iaga_rows(path: str | os.PathLike[str], series: GeomagSeries, layout: list[str]) -> np.ndarray:
    """The data rows of ``series`` as :func:`write_iaga2002` writes them: a (N, 71) uint8 array (each row its
    line with the LF); row by row, so the rows of consecutive pieces of a series are the rows of the whole.

    Raises
    ------
    InputError
        Times before 1678 or after 2261, a value that does not fit ten columns.
    """
    n = series.time.shape[0]
    ns = series.time.astype("datetime64[ns]").astype(np.int64)
    days = np.floor_divide(ns, _NS_PER_DAY)
    buf = np.empty((n, 71), dtype=np.uint8)
    buf[:, 70] = 10
    if n:
        d0 = int(days.min())
        span = np.arange(d0, int(days.max()) + 1)
        y, mo, d = civil_from_days(span)
        if y.min() < 1678 or y.max() > 2261:
            raise InputError(str(path), None, "times between 1678 and 2261", f"year {int(y.min())}..{int(y.max())}")
        doy = span - days_from_civil(y, np.ones_like(y), np.ones_like(y)) + 1
        text = np.array([f"{a:04d}-{b:02d}-{c:02d} " for a, b, c in zip(y, mo, d, strict=True)], dtype="S11")
        day_tab = np.frombuffer(text.tobytes(), np.uint8).reshape(-1, 11)
        doy_tab = np.frombuffer(np.array([f" {q:03d}   " for q in doy], dtype="S7").tobytes(), np.uint8).reshape(-1, 7)
        k = days - d0
        buf[:, 0:11] = day_tab[k]
        buf[:, 23:30] = doy_tab[k]
        ms = (ns - days * _NS_PER_DAY) // 1_000_000
        sod, frac = ms // 1000, ms % 1000
        hh, rest = sod // 3600, sod % 3600
        two = _digit_table(60, 2)
        buf[:, 11:13] = two[hh]
        buf[:, 13] = 58
        buf[:, 14:16] = two[rest // 60]
        buf[:, 16] = 58
        buf[:, 17:19] = two[rest % 60]
        buf[:, 19] = 46
        buf[:, 20:23] = _digit_table(1000, 3)[frac]
        last = np.flatnonzero(ns - days * _NS_PER_DAY == _NS_PER_DAY - 1)  # a leap second's sample (as read)
        if last.size:
            from fluxcal.io.tt2000 import day_ends_with_leap_second

            for r in last.tolist():
                if day_ends_with_leap_second(int(days[r])):
                    buf[r, 11:23] = np.frombuffer(b"23:59:60.000", np.uint8)
    for j, code in enumerate(layout):
        if code == "NUL":
            vals = np.full(n, np.nan)
        else:
            vals = np.asarray(series.elements[code], dtype=np.float64)
            if code in ANGLE_ELEMENTS:
                vals = vals * 60.0
        buf[:, 30 + 10 * j:40 + 10 * j] = _format_values(vals)
    return buf

