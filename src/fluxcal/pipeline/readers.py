"""Chunked readers of L0 telemetry: CSV and ISTP CDF (contract section 5).

L0 content: ``time`` (UTC), ``range`` (0-3), ``mx, my, mz`` (16-bit digits) and an optional
``temperature_C``.  Readers yield :class:`L0Chunk` objects of at most ``chunk_size``
records, so a file larger than memory streams through in bounded memory.

Structural problems refuse the file (:class:`~fluxcal.errors.InputError`, exit 2): a
missing column or variable, an unreadable or truncated file, a time that does not parse,
times that are not strictly increasing (unsorted or duplicate).  Problems of single
samples (fill, digits beyond 16 bits, non-integer or out-of-range values, a bad range
number) are *not* refused: the values come through as read (NaN for empty or
non-numeric fields) and the pipeline flags them in ``quality``.

L0 CDF layout (as written by ``fluxcal simulate telemetry``): a TT2000 ``Epoch``; the
digits either as one ``(N, 3)`` variable ``digits`` (or ``M``) or as three variables
``mx, my, mz``; ``range``; optional ``temperature_C``.  A variable's ``FILLVAL`` marks fill.

Input kinds of the one file driver
----------------------------------
:func:`fluxcal.pipeline.run.apply_file` (and so ``apply_directory``, the store and ``fluxcal apply``)
reads every kind of input through an :class:`InputReader`: this module's :class:`L0Reader` for
fluxcal's L0 CSV/CDF, :class:`fluxcal.pipeline.imap_l1a.ImapL1AReader` for IMAP MAG L1A CDFs
(:func:`reader_for` picks one from the file).  A new input kind (an observatory or spinner format)
subclasses :class:`InputReader` and overrides what differs; the driver then gives it the store,
folder mode, progress, provenance and the never-destroy rules unchanged.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypedDict

import numpy as np

from fluxcal.errors import InputError
from fluxcal.io.tt2000 import TimeError, tt2000_to_datetime64

if TYPE_CHECKING:
    from fluxcal.calibration.model import Calibration, SensorCalibration

__all__ = ["InputReader", "L0Chunk", "L0Reader", "auto_chunk", "count_records", "iter_l0", "iter_l0_cdf",
           "iter_l0_csv", "l0_format", "reader_for", "with_epoch"]

DEFAULT_CHUNK = 1 << 18
#: the smallest chunk :func:`auto_chunk` picks (below it a chunk's fixed costs show)
MIN_AUTO_CHUNK = 1 << 14
#: chunks :func:`auto_chunk` aims at in a file of fewer than that many DEFAULT_CHUNK records
AUTO_CHUNKS = 4


def auto_chunk(records: int | None) -> int:
    """Records per chunk for a file of ``records`` records (None: unknown): :data:`DEFAULT_CHUNK`, but a
    file of fewer than :data:`AUTO_CHUNKS` such chunks is cut into about :data:`AUTO_CHUNKS`, each at least
    :data:`MIN_AUTO_CHUNK` records, so that the writer's thread (which converts, deflates and writes one
    chunk) runs beside the reading and calibrating of the next one instead of after the whole file.  The
    output does not depend on the chunk size."""
    if records is None or records <= 0:
        return DEFAULT_CHUNK
    return int(min(DEFAULT_CHUNK, max(MIN_AUTO_CHUNK, -(-int(records) // AUTO_CHUNKS))))


@dataclass(frozen=True)
class L0Chunk:
    """A block of consecutive L0 records.

    Attributes
    ----------
    start : int
        Index of the first record in the file.
    time_ns : ndarray, shape (N,), int64
        UTC ns since 1970 (86 400 s a day: a sample inside a leap second has its day's last ns,
        :mod:`fluxcal.io.tt2000`).
    range : ndarray, shape (N,), float64
        Range numbers as read (NaN where empty or non-numeric).
    digits : ndarray, shape (N, 3), float64
        Raw readings (NaN for fill, empty or non-numeric fields).
    temperature_C : ndarray, shape (N,), float64, or None
    epoch_tt2000 : ndarray, shape (N,), int64, or None
        The exact time as TT2000 ns (leap seconds counted): a CDF's epoch as stored, or a CSV chunk's
        times when one of them is a leap second (23:59:60); None: ``time_ns`` is exact.  The order
        check and the CDF writers use it; the calibration's time shift is added to it as to ``time_ns``.
    """

    start: int
    time_ns: np.ndarray
    range: np.ndarray
    digits: np.ndarray
    temperature_C: np.ndarray | None
    epoch_tt2000: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.time_ns.shape[0])


def l0_format(path: str | os.PathLike[str]) -> str:
    """``"cdf"`` or ``"csv"`` from the file's magic number / name."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            head = fh.read(4)
    except FileNotFoundError:
        raise InputError(str(p), None, "an existing L0 file (CSV or CDF)", "no such file") from None
    except OSError as exc:
        raise InputError(str(p), None, "a readable L0 file", str(exc.strerror or exc)) from None
    if head in (b"\xcd\xf3\x00\x01", b"\xcd\xf2\x60\x02", b"\x00\x00\xff\xff") or p.suffix.lower() == ".cdf":
        return "cdf"
    return "csv"


def iter_l0(path: str | os.PathLike[str], chunk_size: int = DEFAULT_CHUNK) -> Iterator[L0Chunk]:
    """Iterate over an L0 file (CSV or CDF, detected) in chunks, checking time order."""
    fmt = l0_format(path)
    it = iter_l0_cdf(path, chunk_size) if fmt == "cdf" else iter_l0_csv(path, chunk_size)
    yield from _check_order(it, str(path), fmt)


class InputReader:
    """One kind of input file, as the one file driver (:func:`fluxcal.pipeline.run.apply_file`) reads it.

    The driver calls, in order: :meth:`sensor` and :meth:`metadata` once per file (before anything
    is written), then for each chunk of :meth:`chunks` the pipeline's ``calibrate_arrays`` with the
    quality bits of :meth:`flags`, and :meth:`finish` on its result before the writer gets it.  The
    defaults are those of fluxcal's L0 (:class:`L0Reader`); a subclass overrides what its format adds.
    A chunk is an :class:`L0Chunk` (``time_ns`` UTC ns, ``range``, ``digits`` (N, 3) raw counts,
    ``temperature_C`` °C or None), optionally with ``rescale`` (N,) (a per-sample count factor).
    """

    #: Named in messages and in the output's provenance.
    kind = "fluxcal L0"
    #: Spinner data, calibrated by SPIN.json intervals only (the driver refuses either kind on the other).
    spin = False

    def records(self, path: Path) -> int | None:
        """The file's record count for a progress bar's total (None: unknown)."""
        from fluxcal.io.inspect import estimate_records

        return estimate_records(path)

    def sensor(self, path: Path, sets: Sequence[Calibration]) -> str | None:
        """The sensor of the calibrations that this file's counts come from (None: their only sensor).

        Raises
        ------
        InputError
            A calibration that does not hold the file's sensor.
        """
        return None

    def metadata(self, path: Path, sets: Sequence[Calibration], meta: dict[str, Any],
                 sensor: SensorCalibration) -> dict[str, Any]:
        """The writer's metadata: ``meta`` is the driver's (instrument, provenance of the calibrations,
        input name and SHA-256, generation date, store attributes); a format adds or replaces keys."""
        return meta

    def chunks(self, path: Path, chunk_size: int) -> Iterator[L0Chunk]:
        """The file's records in order, at most ``chunk_size`` per chunk (structural problems: InputError)."""
        return iter_l0(path, chunk_size)

    def flags(self, chunk: L0Chunk, sensor: SensorCalibration) -> np.ndarray | None:
        """Quality bits (N,) uint16 the format knows before calibration (None: the pipeline's own flags only)."""
        return None

    def finish(self, out: dict[str, np.ndarray], chunk: L0Chunk, sensor: SensorCalibration,
               with_sigma: bool) -> dict[str, np.ndarray]:
        """The calibrated chunk (``time_ns``, ``b_sensor``, ``b_sc``, sigmas, ``quality``, ``range``) as the
        writer gets it; a format may add columns (e.g. its own epoch) or blank what it does not define.

        The default passes the chunk's exact ``epoch_tt2000`` on, shifted as ``time_ns`` was (by the
        calibration's time shift, in SI ns), so the writers keep leap seconds exact.
        """
        return with_epoch(out, chunk)


def with_epoch(out: dict[str, np.ndarray], chunk: L0Chunk) -> dict[str, np.ndarray]:
    """``out`` with ``epoch_tt2000``: the chunk's TT2000 plus the shift ``out["time_ns"] - chunk.time_ns``
    (the calibration's time shift per sample); ``out`` unchanged when the chunk has no TT2000."""
    tt = getattr(chunk, "epoch_tt2000", None)
    if tt is not None and "epoch_tt2000" not in out:
        out["epoch_tt2000"] = np.asarray(tt, np.int64) + (np.asarray(out["time_ns"], np.int64)
                                                          - np.asarray(chunk.time_ns, np.int64))
    return out


class L0Reader(InputReader):
    """fluxcal's L0 telemetry: CSV or ISTP CDF (the module docstring)."""


def reader_for(path: str | os.PathLike[str]) -> InputReader:
    """The :class:`InputReader` of a file: IMAP MAG L1A (its ``Logical_source``), spinner data (a
    ``spin_phase_deg`` column: :class:`fluxcal.pipeline.spin_reader.SpinReader`), else fluxcal's L0."""
    if is_imap_l1a(path):  # the reader's module only when it is needed
        from fluxcal.pipeline.imap_l1a import ImapL1AReader

        return ImapL1AReader()
    if is_spin_data(path):
        from fluxcal.pipeline.spin_reader import SpinReader

        return SpinReader()
    return L0Reader()


def _logical_source(g: dict[str, Any] | None) -> str | None:
    """The ``Logical_source`` global attribute of a CDF's ``globalattsget()`` (None: absent)."""
    v = (g or {}).get("Logical_source")
    if isinstance(v, list | tuple):
        v = v[0] if v else None
    return None if v is None else str(v).strip()


def is_imap_l1a(path: str | os.PathLike[str]) -> bool:
    """True if ``path`` is a CDF whose ``Logical_source`` starts with ``imap_`` (an IMAP product); the
    header is read once per process (:mod:`fluxcal.io.cdfhead`)."""
    try:
        with open(path, "rb") as fh:
            if fh.read(4) not in (b"\xcd\xf3\x00\x01", b"\xcd\xf2\x60\x02"):
                return False
        from fluxcal.io.cdfhead import global_attrs

        ls = _logical_source(global_attrs(path))
    except Exception:
        return False
    return ls is not None and ls.lower().startswith("imap_")


def is_spin_data(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` holds spinner data: a CSV whose header has ``spin_phase_deg`` and ``bx``, or a CDF
    with a ``spin_phase_deg`` variable (:class:`fluxcal.pipeline.spin_reader.SpinReader` reads it)."""
    p = Path(path)
    if not p.is_file():
        return False
    try:
        if l0_format(p) == "cdf":
            from fluxcal.io.cdfhead import cdf_info

            info = cdf_info(p)
            return "spin_phase_deg" in list(info.zVariables) + list(info.rVariables)
        with open(p, encoding="utf-8", newline="") as fh:
            names = {h.strip() for h in fh.readline().rstrip("\r\n").split(",")}
    except Exception:  # unreadable: not recognised here; the L0 reader then names the problem
        return False
    return {"spin_phase_deg", "bx", "by", "bz"} <= names


def _order_key(ch: L0Chunk, last_tt: int | None) -> np.ndarray:
    """The times the order is checked on: TT2000 when the chunk has it (a leap second is a later time
    than 23:59:59), else UTC ns -- converted to TT2000 when the previous chunk's key was TT2000."""
    if ch.epoch_tt2000 is not None:
        return np.asarray(ch.epoch_tt2000, np.int64)
    if last_tt is None:
        return ch.time_ns
    from fluxcal.io.tt2000 import datetime64_to_tt2000

    try:
        return datetime64_to_tt2000(ch.time_ns.astype("datetime64[ns]"))
    except TimeError:  # before 1708, after a chunk of TT2000 times (from 1972 on): earlier than all of them
        return np.where(ch.time_ns < 0, np.iinfo(np.int64).min + 1, ch.time_ns)


def _check_order(it: Iterator[L0Chunk], src: str, fmt: str) -> Iterator[L0Chunk]:
    from fluxcal.io.tt2000 import datetime64_to_tt2000, tt2000_to_iso

    last = None
    last_is_tt = False
    for ch in it:
        if ch.epoch_tt2000 is not None and last is not None and not last_is_tt:
            try:
                last = int(datetime64_to_tt2000(np.array([last], "datetime64[ns]"))[0])
            except TimeError:  # before 1708: earlier than any TT2000
                last = np.iinfo(np.int64).min + 1
            last_is_tt = True
        t = _order_key(ch, last if last_is_tt else None)
        is_tt = ch.epoch_tt2000 is not None or last_is_tt
        if t.size:
            ext = t if last is None else np.concatenate([[last], t])
            d = np.diff(ext)
            bad = np.flatnonzero(d <= 0)
            if bad.size:
                k = int(bad[0]) + (0 if last is None else -1) + 1  # index within chunk of the offender
                rec = ch.start + k
                where = f"line {rec + 2}, column 'time'" if fmt == "csv" else f"record {rec}, variable 'Epoch'"
                kind = "a duplicate time" if d[bad[0]] == 0 else "a time earlier than the previous record"
                prev = ext[bad[0]]
                pair = np.array([t[k], prev], np.int64)
                a, b = (tt2000_to_iso(pair) if is_tt else np.datetime_as_string(pair.astype("datetime64[ns]")))
                raise InputError(src, where, "strictly increasing times", f"{kind} ({a} after {b})",
                                 "sort the records and remove duplicates")
            last = int(t[-1])
            last_is_tt = is_tt
        yield ch


# --------------------------------------------------------------------------- CSV
_CSV_COLS = ("time", "range", "mx", "my", "mz")
#: UTC ns of 1678-01-01 and 2262-01-01 (the years fluxcal's times hold, :mod:`fluxcal.io.tt2000`).
_NS_LO, _NS_HI = -9_214_560_000_000_000_000, 9_214_646_400_000_000_000


def _csv_block(chunk_size: int) -> int:
    """Bytes of CSV text per pyarrow block: about 4 bytes per record of a chunk, 64 KiB to 1 MiB.

    Bounded memory: pyarrow's streaming reader reads up to 32 blocks ahead of its consumer (its
    background read-ahead queue), so the block size bounds the read-ahead: at most 32 MiB of text
    at the default chunk, whatever the file's length (16 MiB blocks held 762 MiB of a 1.1-GB file),
    and at most a few chunks' worth at small chunks.  1 MiB blocks parse no slower than 16 MiB ones
    (2e6 records: 0.43 s vs 0.59 s, use_threads on 2 cores).
    """
    return int(min(max(4 * chunk_size, 1 << 16), 1 << 20))


def iter_l0_csv(path: str | os.PathLike[str], chunk_size: int = DEFAULT_CHUNK) -> Iterator[L0Chunk]:
    """Chunks of an L0 CSV file (header row; extra columns ignored; column order free).

    Well-formed files are parsed by pyarrow's CSV reader into typed columns (float64 numbers,
    ISO 8601 times parsed to ns); a file it does not take as is (text in a number column, a
    blank-padded field, a missing time, a row of the wrong width, pyarrow not installed) is
    read from that chunk on by the exact pandas path, which gives the same values and names
    the offending line.  Chunks hold exactly ``chunk_size`` records (the last one fewer).
    """
    src = str(path)
    try:
        with open(path, encoding="utf-8", newline="") as fh:
            header = fh.readline()
            first = fh.readline()
    except FileNotFoundError:
        raise InputError(src, None, "an existing L0 CSV file", "no such file") from None
    except UnicodeDecodeError:
        raise InputError(src, None, "UTF-8 CSV text", "undecodable bytes") from None
    names = [h.strip() for h in header.rstrip("\r\n").split(",")]
    if not header.strip():
        raise InputError(src, None, "a header row and data rows", "an empty file")
    twice = sorted({h for h in names if names.count(h) > 1})
    if twice:  # which copy would be meant? refuse, as every fluxcal CSV reader does
        raise InputError(src, "header", "unique column names", f"{twice[0]!r} twice")
    missing = [c for c in _CSV_COLS if c not in names]
    if missing:
        raise InputError(src, "header", f"a column {missing[0]!r}", f"columns {', '.join(map(repr, names))}")
    has_t = "temperature_C" in names
    done = 0
    fast = _iter_csv_arrow(path, names, has_t, chunk_size, first)
    if fast is not None:
        try:
            for ch in fast:
                yield ch
                done += len(ch)
            if done:
                return
        except _Fallback:
            pass
    for ch in _iter_csv_exact(path, has_t, chunk_size):
        if ch.start >= done:
            yield ch


class _Fallback(Exception):
    """The fast CSV path met something it does not decide; the exact path takes over."""


def _iter_csv_arrow(path, names: list[str], has_t: bool, chunk_size: int,
                    first_line: str) -> Iterator[L0Chunk] | None:
    """The pyarrow path (None when pyarrow is missing or the header is unusual)."""
    try:
        import pyarrow as pa
        import pyarrow.csv as pcsv
    except ImportError:
        return None
    if len(set(names)) != len(names) or '"' in ",".join(names):
        return None
    cols = [*_CSV_COLS, "temperature_C"] if has_t else list(_CSV_COLS)
    try:
        t0 = first_line.split(",")[names.index("time")].strip()
    except (IndexError, ValueError):
        return None
    zoned = t0.endswith(("Z", "z")) or (len(t0) > 19 and t0[-6] in "+-" and t0[-3] == ":")
    types = {c: pa.float64() for c in cols}
    types["time"] = pa.timestamp("ns", tz="UTC") if zoned else pa.timestamp("ns")
    ropt = pcsv.ReadOptions(column_names=names, skip_rows=1, use_threads=True, block_size=_csv_block(chunk_size))
    copt = pcsv.ConvertOptions(column_types=types, include_columns=cols, strings_can_be_null=False,
                               quoted_strings_can_be_null=False)
    try:
        reader = pcsv.open_csv(path, read_options=ropt, convert_options=copt)
    except (pa.ArrowInvalid, OSError, ValueError):
        return None

    def gen() -> Iterator[L0Chunk]:
        pend: list[dict[str, np.ndarray]] = []
        npend = 0
        start = 0
        while True:
            try:
                batch = reader.read_next_batch()
            except StopIteration:
                break
            except (pa.ArrowInvalid, pa.ArrowException, OSError, ValueError):
                raise _Fallback from None
            if batch.num_rows == 0:
                continue
            tcol = batch.column("time")
            if tcol.null_count:
                raise _Fallback
            arr = {"time": _arrow_values(tcol, np.int64)}
            if not (_NS_LO <= int(arr["time"].min()) and int(arr["time"].max()) < _NS_HI):
                raise _Fallback  # a year outside 1678-2261: the exact path names its line
            for c in cols[1:]:
                arr[c] = _arrow_values(batch.column(c), np.float64)
            pend.append(arr)
            npend += batch.num_rows
            while npend >= chunk_size:
                ch, pend, npend = _take(pend, npend, chunk_size, start, has_t)
                yield ch
                start += chunk_size
        if npend:
            ch, pend, npend = _take(pend, npend, npend, start, has_t)
            yield ch

    return gen()


def _arrow_values(col: Any, dtype: Any) -> np.ndarray:
    """A copy of an Arrow column's values (``dtype``: int64 for a timestamp's ns, float64), read from its
    data buffer when it has no nulls; a column with nulls (empty number fields: NaN) goes through
    ``to_numpy``.  The buffer is read directly because ``to_numpy()`` and ``view()`` import pandas on
    first use, 0.3 s of a small file's run, for the same numbers."""
    if col.null_count == 0:
        item = np.dtype(dtype).itemsize
        return np.frombuffer(col.buffers()[1], dtype, len(col), col.offset * item).copy()
    return np.asarray(col.to_numpy(zero_copy_only=False), dtype)


def _take(pend: list[dict[str, np.ndarray]], npend: int, n: int, start: int,
          has_t: bool) -> tuple[L0Chunk, list[dict[str, np.ndarray]], int]:
    """The first ``n`` pending records as a chunk, and the rest."""
    keys = pend[0].keys()
    whole = {k: (np.concatenate([p[k] for p in pend]) if len(pend) > 1 else pend[0][k]) for k in keys}
    head = {k: v[:n] for k, v in whole.items()}
    rest = [{k: v[n:] for k, v in whole.items()}] if npend > n else []
    dig = np.stack([head["mx"], head["my"], head["mz"]], axis=1)
    ch = L0Chunk(start, np.ascontiguousarray(head["time"]), np.ascontiguousarray(head["range"]), dig,
                 np.ascontiguousarray(head["temperature_C"]) if has_t else None)
    return ch, rest, npend - n


def _iter_csv_exact(path: str | os.PathLike[str], has_t: bool, chunk_size: int) -> Iterator[L0Chunk]:
    """The exact path: every field as text, stripped and converted (pandas); names the bad line."""
    import pandas as pd

    src = str(path)
    usecols = [*_CSV_COLS, "temperature_C"] if has_t else list(_CSV_COLS)
    try:
        reader = pd.read_csv(path, usecols=lambda c: c.strip() in usecols, dtype=str, chunksize=chunk_size,
                             skipinitialspace=True, keep_default_na=False, na_filter=False, engine="c")
        start = 0
        for df in reader:
            df.columns = [c.strip() for c in df.columns]
            n = len(df)
            t, tt = _parse_csv_times(df["time"].to_numpy(dtype=object), src, start)
            range_index = _to_float(df["range"])
            dig = np.stack([_to_float(df[c]) for c in ("mx", "my", "mz")], axis=1)
            temp = _to_float(df["temperature_C"]) if has_t else None
            yield L0Chunk(start, t, range_index, dig, temp, tt)
            start += n
        if start == 0:
            raise InputError(src, None, "at least 1 data row", "0")
    except InputError:
        raise
    except (pd.errors.ParserError, ValueError, UnicodeDecodeError) as exc:
        raise InputError(src, None, "well-formed CSV", " ".join(str(exc).split())[:160]) from None


def _to_float(col) -> np.ndarray:
    import pandas as pd

    return pd.to_numeric(col.str.strip(), errors="coerce").to_numpy(dtype=np.float64, na_value=np.nan)


def _parse_csv_times(raw: np.ndarray, src: str, start: int) -> tuple[np.ndarray, np.ndarray | None]:
    """UTC ns of the chunk's ISO times, and their TT2000 when one is a leap second (else None).

    pandas parses the usual chunk; a chunk it refuses (a leap second 23:59:60, a year outside
    1678-2261, a malformed time or offset) is parsed by :func:`fluxcal.io.tt2000.parse_iso_array`, which
    converts offsets, takes a leap second on a day that ends with one and names the first bad line.
    """
    import pandas as pd

    from fluxcal.io.tt2000 import _DAY_HI, _DAY_LO, _DAY_NS, TimeError, parse_iso_array

    try:
        t = pd.to_datetime(raw, format="ISO8601", utc=True)
        ns = np.asarray(t.as_unit("ns").asi8 if hasattr(t, "as_unit") else t.asi8, np.int64)
        if ns.size and not ((ns >= _DAY_LO * _DAY_NS) & (ns < _DAY_HI * _DAY_NS)).all():
            raise ValueError("outside 1678-2261")
        return ns, None
    except (ValueError, TypeError, OverflowError):
        pass
    try:
        return parse_iso_array(raw)
    except TimeError as exc:
        raise InputError(src, f"line {start + exc.index + 2}, column 'time'", exc.expected, exc.shown) from None


# --------------------------------------------------------------------------- CDF
def _check_cdf_length(path: str | os.PathLike[str]) -> None:
    """Refuse an uncompressed CDF (v3) shorter than the end-of-file offset its GDR records."""
    src = str(path)
    try:
        size = os.path.getsize(path)
        with open(path, "rb") as fh:
            head = fh.read(28)
            if len(head) < 28 or head[:4] != b"\xcd\xf3\x00\x01" or head[4:8] != b"\x00\x00\xff\xff":
                return  # not v3 uncompressed: leave it to cdflib
            gdr = int.from_bytes(head[20:28], "big", signed=True)
            fh.seek(gdr + 36)
            raw = fh.read(8)
    except OSError:
        return
    if len(raw) < 8:
        raise InputError(src, None, "a complete CDF file", f"a truncated file ({size} bytes, header cut)",
                         "re-create or re-transfer the file")
    eof = int.from_bytes(raw, "big", signed=True)
    if size < eof:
        raise InputError(src, None, "a complete CDF file", f"a truncated file ({size} of {eof} bytes)",
                         "re-create or re-transfer the file")


def use_fast_inflate() -> bool:
    """Have cdflib inflate compressed CDF records with ISA-L (``isal.igzip.decompress``) when it is installed.

    cdflib inflates each gzip-compressed block with its module-level ``cdflib.cdfread.gzip_inflate``
    (libdeflate's where that is installed, else :func:`gzip.decompress`).  ISA-L, which fluxcal already
    uses to deflate its L1 CDFs (:func:`fluxcal.pipeline.writers.deflate_block`), inflates 2.2x faster than
    zlib: 12.8 -> 5.8 ms for the 53 blocks of a 1e5-vector IMAP MAG L1A.  A gzip stream has one
    decompressed content, so the values read are the same bytes whichever library inflates them; a corrupt
    block still raises (ISA-L's own error type), which the readers turn into their one-line refusal.  Set
    once per process; libdeflate, where cdflib found it, is kept.

    Returns
    -------
    bool
        Whether ISA-L inflates (False: isal missing, or cdflib uses libdeflate).
    """
    import cdflib.cdfread as cdfread

    current = getattr(cdfread, "gzip_inflate", None)
    if current is _FAST_INFLATE[0] and current is not None:
        return True
    if getattr(current, "__module__", "") not in ("gzip", None):  # libdeflate (or another caller's choice)
        return False
    try:
        from isal import igzip
    except ImportError:  # an installation without the isal wheel: zlib's inflate
        return False
    _FAST_INFLATE[0] = cdfread.gzip_inflate = igzip.decompress
    return True


#: the inflater :func:`use_fast_inflate` put into cdflib (None: not yet)
_FAST_INFLATE: list[Any] = [None]


def _open_cdf(path: str | os.PathLike[str]):
    import cdflib

    use_fast_inflate()
    src = str(path)
    _check_cdf_length(path)
    try:
        cdf = cdflib.CDF(str(path))
        info = cdf.cdf_info()
    except FileNotFoundError:
        raise InputError(src, None, "an existing CDF file", "no such file") from None
    except Exception as exc:  # cdflib raises many kinds on corrupt files
        raise InputError(src, None, "a readable CDF file", f"a corrupt or truncated file ({type(exc).__name__})",
                         "re-create or re-transfer the file") from None
    return cdf, info


class _CdfLayout(TypedDict):
    """Where an L0 CDF keeps its columns: the epoch variable, the digits (None: ``mx, my, mz``), the
    temperature (None: absent), and the record count."""

    epoch: str
    digits: str | None
    temp: str | None
    nrec: int


def _cdf_layout(cdf, info, src: str) -> _CdfLayout:
    names = list(info.zVariables) + list(info.rVariables)
    epoch = next((n for n in ("Epoch", "epoch", "time", "Time") if n in names), None)
    if epoch is None:
        raise InputError(src, "variables", "a TT2000 time variable 'Epoch'", f"variables {names}")
    dig = next((n for n in ("digits", "M") if n in names), None)
    if dig is None and not all(n in names for n in ("mx", "my", "mz")):
        raise InputError(src, "variables", "the digits: a variable 'digits' (N, 3) or 'mx', 'my', 'mz'",
                         f"variables {names}")
    if "range" not in names:
        raise InputError(src, "variables", "a variable 'range'", f"variables {names}")
    try:
        einq = cdf.varinq(epoch)
    except Exception as exc:
        raise InputError(src, f"variable {epoch!r}", "a readable CDF variable", type(exc).__name__) from None
    if einq.Data_Type_Description not in ("CDF_TIME_TT2000",):
        raise InputError(src, f"variable {epoch!r}", "CDF_TIME_TT2000 epochs", einq.Data_Type_Description)
    return {"epoch": epoch, "digits": dig, "temp": "temperature_C" if "temperature_C" in names else None,
            "nrec": int(einq.Last_Rec) + 1}


def count_records(path: str | os.PathLike[str]) -> int | None:
    """Number of records of an L0 CDF (None for CSV, unknown without reading)."""
    if l0_format(path) != "cdf":
        return None
    cdf, info = _open_cdf(path)
    return int(_cdf_layout(cdf, info, str(path))["nrec"])


def _fillval(cdf, name: str) -> float | None:
    try:
        att = cdf.varattsget(name)
    except Exception:
        return None
    v = att.get("FILLVAL")
    if v is None:
        return None
    try:
        return float(np.asarray(v).ravel()[0])
    except (TypeError, ValueError, IndexError):
        return None


def iter_l0_cdf(path: str | os.PathLike[str], chunk_size: int = DEFAULT_CHUNK) -> Iterator[L0Chunk]:
    """Chunks of an L0 ISTP CDF (record ranges read with ``varget(startrec, endrec)``)."""
    src = str(path)
    cdf, info = _open_cdf(path)
    lay = _cdf_layout(cdf, info, src)
    nrec = int(lay["nrec"])
    if nrec <= 0:
        raise InputError(src, f"variable {lay['epoch']!r}", "at least 1 record", "0")
    names = [lay["digits"]] if lay["digits"] else ["mx", "my", "mz"]
    fills = {n: _fillval(cdf, n) for n in [*names, "range"] + ([lay["temp"]] if lay["temp"] else [])}
    size = os.path.getsize(path)
    readers = {n: _RecordReader(cdf, n) for n in [lay["epoch"], *names, "range"] + ([lay["temp"]] if lay["temp"]
                                                                                   else [])}
    for start in range(0, nrec, chunk_size):
        end = min(start + chunk_size, nrec) - 1
        n = end - start + 1
        try:
            tt = np.asarray(readers[lay["epoch"]].read(start, end), dtype=np.int64).reshape(-1)
            if lay["digits"]:
                dig = np.asarray(readers[lay["digits"]].read(start, end)).reshape(n, 3)
                dig = _apply_fill(dig.astype(np.float64), fills[lay["digits"]])
            else:
                dig = np.stack([_apply_fill(np.asarray(readers[c].read(start, end), np.float64).reshape(-1), fills[c])
                                for c in names], axis=1)
            range_index = _apply_fill(np.asarray(readers["range"].read(start, end), np.float64).reshape(-1),
                                      fills["range"])
            temp = None
            if lay["temp"]:
                temp = _apply_fill(np.asarray(readers[lay["temp"]].read(start, end), np.float64).reshape(-1),
                                   fills[lay["temp"]])
        except InputError:
            raise
        except Exception as exc:
            raise InputError(src, f"records {start}-{end}", "complete variable data",
                             f"a truncated or corrupt file ({type(exc).__name__}; {size} bytes)",
                             "re-create or re-transfer the file") from None
        if (tt.shape[0] != n or dig.shape[0] != n or range_index.shape[0] != n
                or (temp is not None and temp.shape[0] != n)):
            raise InputError(src, f"records {start}-{end}", f"{n} records in every variable",
                             "fewer (a truncated file)", "re-create or re-transfer the file")
        fill_t = tt == np.iinfo(np.int64).min
        if fill_t.any():
            k = int(np.flatnonzero(fill_t)[0])
            raise InputError(src, f"record {start + k}, variable {lay['epoch']!r}", "a valid time", "the fill value")
        try:
            t = tt2000_to_datetime64(tt).astype(np.int64)
        except TimeError as exc:  # before any arithmetic: no year wraps
            raise InputError(src, f"record {start + exc.index}, variable {lay['epoch']!r}", exc.expected,
                             exc.shown) from None
        yield L0Chunk(start, t, range_index, dig, temp, tt)


_CDF_DTYPES = {1: "i1", 2: "i2", 4: "i4", 8: "i8", 11: "u1", 12: "u2", 14: "u4", 21: "f4", 22: "f8", 31: "f8",
               33: "i8", 41: "i1", 44: "f4", 45: "f8"}


class _RecordReader:
    """Read a record range of an uncompressed, non-sparse CDF v3 variable straight from its VVRs.

    ``cdflib``'s ``varget(startrec, endrec)`` reads a whole VVR block and slices it; with the
    usual one block per variable that is the whole variable for every chunk.  This reader
    seeks to the records of the chunk only (bounded memory, linear time) and falls back to
    ``varget`` for layouts it does not handle (compressed or sparse variables).
    """

    def __init__(self, cdf, name: str) -> None:
        self.cdf, self.name = cdf, name
        self.fast = False
        try:
            vdr = cdf.vdr_info(name)
            if cdf.cdfversion != 3 or vdr.sparse != 0 or vdr.data_type not in _CDF_DTYPES:
                return
            offs, st, en = cdf._read_vxrs(vdr.head_vxr, vvr_offsets=[], vvr_start=[], vvr_end=[])
            end = ">" if cdf._endian() == "big-endian" else "<"
            self.dtype = np.dtype(end + _CDF_DTYPES[vdr.data_type])
            self.dims = [d for d, v in zip(vdr.dim_sizes, vdr.dim_vary) if v]
            self.nval = int(np.prod(self.dims)) if self.dims else 1
            self.blocks = []
            f = cdf._f
            for o, a, b in zip(offs, st, en):
                f.seek(int(o))
                head = f.read(12)
                if len(head) < 12 or int.from_bytes(head[8:12], "big") != 7:  # not a plain VVR
                    return
                self.blocks.append((int(o) + 12, int(a), int(b)))
            self.fast = True
        except Exception:
            self.fast = False

    def read(self, start: int, end: int) -> np.ndarray:
        if not self.fast:
            return np.asarray(self.cdf.varget(self.name, startrec=start, endrec=end))
        parts = []
        rec_bytes = self.dtype.itemsize * self.nval
        f = self.cdf._f
        for data_off, a, b in self.blocks:
            lo, hi = max(a, start), min(b, end)
            if lo > hi:
                continue
            f.seek(data_off + (lo - a) * rec_bytes)
            nbytes = (hi - lo + 1) * rec_bytes
            buf = f.read(nbytes)
            if len(buf) != nbytes:
                raise ValueError("short read")
            parts.append(np.frombuffer(buf, dtype=self.dtype))
        arr = np.concatenate(parts) if len(parts) != 1 else parts[0]
        if arr.size != (end - start + 1) * self.nval:
            raise ValueError("records missing")
        return arr.astype(self.dtype.newbyteorder("="), copy=False).reshape((end - start + 1, *self.dims))


def _apply_fill(a: np.ndarray, fill: float | None) -> np.ndarray:
    if fill is not None:
        a = a.copy() if not a.flags.writeable else a
        a[a == fill] = np.nan
    return a
