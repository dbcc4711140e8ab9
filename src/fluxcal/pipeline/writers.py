"""Streaming, atomic writers of L1 data: CSV, ISTP CDF and NetCDF.

Every writer writes to a temporary file beside the target (``.NAME.<pid>.part...``) and
renames it into place only in :meth:`L1Writer.close`; :meth:`L1Writer.abort` (or a
crash) leaves the target untouched.  A rerun after a kill removes the stale temporary
files of dead processes and writes the complete result.

L1 content per record: ``time``, ``b_sensor`` (3, nT, orthogonal sensor-mirror frame),
``b_sc`` (3, nT, spacecraft frame), ``sigma_sensor``/``sigma_sc`` (3, nT, one standard
deviation), ``quality`` (uint16 bit mask, :mod:`fluxcal.pipeline.quality`), ``range``.  The CDF
writer stores the sigmas as float32, leaves the spacecraft-frame block out where there is no
spacecraft frame and deflates each chunk at :data:`DEFAULT_COMPRESSION` unless told otherwise.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal import __version__
from fluxcal.errors import InputError
from fluxcal.io.cdfwriter import linking_cdf_class
from fluxcal.io.tt2000 import TimeError, datetime64_to_tt2000, tt2000_to_iso
from fluxcal.pipeline.quality import BITS, rows_any

__all__ = ["CDFWriter", "CSVWriter", "L1Writer", "NetCDFWriter", "open_writer"]

CSV_COLUMNS = ("time", "bx_sensor", "by_sensor", "bz_sensor", "bx_sc", "by_sc", "bz_sc", "quality",
               "sigma_bx_sensor", "sigma_by_sensor", "sigma_bz_sensor", "sigma_bx_sc", "sigma_by_sc", "sigma_bz_sc",
               "range",
               # total sigma: calibration and the sensor's noise level (sigma_* above: calibration only)
               "sigma_total_bx_sensor", "sigma_total_by_sensor", "sigma_total_bz_sensor", "sigma_total_bx_sc",
               "sigma_total_by_sc", "sigma_total_bz_sc")
#: optional chunk keys (the total sigma); a chunk without them writes NaN
TOTAL_SIGMA_KEYS = ("sigma_total_sensor", "sigma_total_sc")
FILL_F8 = -1.0e31
#: The gzip level of an L1 CDF's record data when none is given (``--compress``; 0: uncompressed).  Level 1,
#: chosen by measurement (docs/pipeline.md, "Output size and compression"): on an IMAP L1A -> L1B of 1e6
#: vectors levels 2-9 shrink the file by at most 2 % more, at 1.1x (level 2) to 13x (level 9) its deflate time.
DEFAULT_COMPRESSION = 1
#: The chunk keys of the spacecraft-frame block, left out of a CDF whose calibration has no spacecraft
#: frame (``meta["spacecraft_frame"]`` False: e.g. IMAP MAG without a rotation chain)
SC_KEYS = ("b_sc", "sigma_sc", "sigma_total_sc")
#: The chunk keys of the one-sigma blocks, stored as CDF_FLOAT (float32: a relative precision of 6e-8, far
#: below any sigma's own uncertainty)
SIGMA_KEYS = ("sigma_sensor", "sigma_sc", "sigma_total_sensor", "sigma_total_sc")
FILL_U2 = 65535
FILL_I1 = -128
VALID_NT = 1.0e5


def _stale_cleanup(target: Path) -> None:
    """Remove temporary files of ``target`` left by killed processes."""
    from fluxcal.io.guard import temp_stem

    stem = temp_stem(target.name)
    for p in target.parent.glob(f".{stem}.*.part*"):
        parts = p.name[len(stem) + 2:].split(".")
        try:
            pid = int(parts[0])
        except (ValueError, IndexError):
            continue
        if pid == os.getpid():
            continue
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            import shutil

            if p.is_dir():
                shutil.rmtree(p, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    p.unlink()
        except PermissionError:
            pass


def _publish(tmp: Path, target: Path) -> None:
    """Give the temporary file the usual permissions (0666 & ~umask) and rename it into place."""
    from fluxcal.io.guard import publish

    publish(tmp, target)  # now, or with the command's other outputs (fluxcal.io.guard)


class L1Writer:
    """Base class: a temporary file beside ``path``, renamed on :meth:`close`."""

    suffix = ".part"

    def __init__(self, path: str | os.PathLike[str], meta: dict[str, Any] | None = None) -> None:
        self.path = Path(path)
        self.meta = dict(meta or {})
        from fluxcal.io.guard import check_output, register_temporary, temp_stem

        check_output(self.path)  # refuses an input, a device node, an existing file without --overwrite
        folder = self.path.parent if str(self.path.parent) else Path(".")
        _stale_cleanup(self.path)
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{temp_stem(self.path.name)}.{os.getpid()}.", suffix=self.suffix,
                                       dir=folder)
        except OSError as exc:
            raise InputError(str(self.path), None, "a writable output folder", f"{exc.strerror or exc}",
                             "choose another --out") from None
        os.close(fd)
        self.tmp = Path(tmp)
        register_temporary(tmp)
        self.n = 0
        self._closed = False

    def write(self, chunk: dict[str, np.ndarray]) -> None:
        """Append one chunk (keys ``time_ns``, ``b_sensor``, ``b_sc``, ``sigma_*``, ``quality``, ``range``)."""
        raise NotImplementedError

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Every writer's ``write`` also takes the :class:`xarray.Dataset` of :func:`fluxcal.pipeline.calibrate`."""
        super().__init_subclass__(**kwargs)
        if "write" in cls.__dict__:
            import functools

            raw = cls.__dict__["write"]

            @functools.wraps(raw)
            def write(self, chunk, _raw=raw):
                if hasattr(chunk, "data_vars"):
                    from fluxcal.pipeline.chain import dataset_chunk

                    chunk = dataset_chunk(chunk)
                return _raw(self, chunk)

            setattr(cls, "write", write)  # noqa: B010 (mypy: a method assigned on the class)

    def _finish(self) -> None:
        pass

    def close(self) -> None:
        """Finish the file, fsync it and move it into place."""
        if self._closed:
            return
        try:
            self._finish()
            with open(self.tmp, "rb") as fh:
                os.fsync(fh.fileno())
            _publish(self.tmp, self.path)
        except OSError as exc:
            self.abort()
            raise InputError(str(self.path), None, "room to write the output", f"{exc.strerror or exc}",
                             "free disk space or choose another --out") from None
        except BaseException:
            self.abort()
            raise
        self._closed = True

    def abort(self) -> None:
        """Remove the temporary file; the target is untouched."""
        from fluxcal.io.guard import forget_temporary

        self._closed = True
        with contextlib.suppress(OSError):
            self.tmp.unlink()
        forget_temporary(self.tmp)

    def __enter__(self) -> L1Writer:
        return self

    def __exit__(self, et, ev, tb) -> None:
        if et is None:
            self.close()
        else:
            self.abort()


def _epoch(chunk: dict[str, np.ndarray], path: Path, variable: str = "Epoch") -> np.ndarray:
    """The chunk's TT2000 epochs: its exact ``epoch_tt2000`` (a CDF input's, leap seconds kept) when it
    has one, else its UTC ``time_ns`` converted (a time before 1708, which TT2000 cannot hold, refused,
    naming the output's ``variable``)."""
    tt = chunk.get("epoch_tt2000") if hasattr(chunk, "get") else None
    if tt is not None:
        return np.asarray(tt, np.int64)
    try:
        return datetime64_to_tt2000(np.asarray(chunk["time_ns"], np.int64).astype("datetime64[ns]"))
    except TimeError as exc:
        raise InputError(str(path), f"variable '{variable}'", exc.expected, exc.shown) from None


def _iso_times(chunk: dict[str, np.ndarray], path: Path) -> np.ndarray:
    """ISO 8601 UTC text (ns digits, no ``Z``) of the chunk's times: from its exact ``epoch_tt2000`` when it
    has one (a leap second written ``23:59:60.…``), else from ``time_ns``."""
    tt = chunk.get("epoch_tt2000") if hasattr(chunk, "get") else None
    if tt is None:
        return np.datetime_as_string(np.asarray(chunk["time_ns"], np.int64).astype("datetime64[ns]"), unit="ns")
    try:
        return tt2000_to_iso(np.asarray(tt, np.int64), unit="ns")
    except TimeError as exc:
        raise InputError(str(path), "column 'time'", exc.expected, exc.shown) from None


class CSVWriter(L1Writer):
    """CSV with the contract's columns (``time, bx_sensor, ..., quality``) plus sigmas and range."""

    def __init__(self, path, meta=None) -> None:
        super().__init__(path, meta)
        self._fh = open(self.tmp, "w", encoding="utf-8", newline="")
        self._fh.write(",".join(CSV_COLUMNS) + "\n")

    def write(self, chunk):
        t = _iso_times(chunk, self.path)
        n = len(t)
        bfmt = str(self.meta.get("csv_b_format", "%.6f"))  # (HA2, additive) "repr": exact round trip (IMAP)
        bspec = "%r" if bfmt == "repr" else bfmt
        cols: list[list[Any]] = [t.tolist()]
        specs = ["%sZ"]
        for key in ("b_sensor", "b_sc"):
            cols += [_finite_or_nan(chunk[key][:, j]) for j in range(3)]
            specs += [bspec] * 3
        cols.append(np.asarray(chunk["quality"]).astype(np.int64).tolist())
        specs.append("%d")
        for key in ("sigma_sensor", "sigma_sc"):
            cols += [_finite_or_nan(chunk[key][:, j]) for j in range(3)]
            specs += ["%.4g"] * 3
        r = np.asarray(chunk["range"], np.float64)
        ok = np.isfinite(r) & (np.abs(r) < 1e9)  # an absurd range value is written empty, not cast
        cols.append(np.where(ok, np.where(ok, r, 0.0).astype(np.int64).astype(str), "").tolist())
        specs.append("%s")
        for key in TOTAL_SIGMA_KEYS:
            a = _total_sigma(chunk, key, n)
            cols += [_finite_or_nan(a[:, j]) for j in range(3)]
            specs += ["%.4g"] * 3
        # one %-format per row (Python's float formatting, as np.char.mod did per value: the same bytes)
        row = ",".join(specs)
        self._fh.write("".join([row % values + "\n" for values in zip(*cols)]))
        self.n += n

    def _finish(self):
        self._fh.close()

    def abort(self):
        with contextlib.suppress(Exception):
            self._fh.close()
        super().abort()


def _write_back_early(fh: Any) -> None:
    """Start writing the blocks written so far to disk now, and drop them from the page cache once
    written (``posix_fadvise(DONTNEED)``: the kernel starts the write-back without waiting for it).

    The final fsync of :meth:`L1Writer.close` then waits for little, and an archive-sized output does
    not fill the page cache (nor the kernel's dirty-page limit, which stalls every writer).  On a
    system without ``posix_fadvise`` nothing happens.
    """
    if not hasattr(os, "posix_fadvise"):
        return
    fh.flush()
    with contextlib.suppress(OSError):
        os.posix_fadvise(fh.fileno(), 0, 0, os.POSIX_FADV_DONTNEED)


def _fill_nonfinite(a: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``a`` (owned, C-contiguous float64) with FILL_F8 for every non-finite value, in place: the given
    rows first, then one read-only pass (a sum) to see whether any other non-finite value is left."""
    if not (a.flags.c_contiguous and a.flags.writeable and a.dtype == np.float64):
        return np.where(np.isfinite(a), a, FILL_F8)
    if rows.size:
        a[rows] = FILL_F8
    if not np.isfinite(a.sum()):  # others (e.g. all-NaN sigmas without uncertainty, or an overflowed sum)
        np.copyto(a, FILL_F8, where=~np.isfinite(a))
    return a


def _sigma_f4(a: np.ndarray) -> np.ndarray:
    """A sigma block as stored: float32 (little-endian), FILL_F8 (as float32) for every value that is not
    finite or beyond float32's range (one cast and one read-only pass, a sum, when there is none)."""
    with np.errstate(over="ignore", invalid="ignore"):
        out = np.array(a, dtype="<f4")  # a copy: the caller's array is not changed
    if not np.isfinite(out.sum(dtype=np.float64)):
        np.copyto(out, np.float32(FILL_F8), where=~np.isfinite(out))
    return out


def _total_sigma(chunk: Any, key: str, n: int) -> np.ndarray:
    """The chunk's total sigma ``key`` (N, 3), NaN when the chunk has none."""
    a = chunk.get(key) if hasattr(chunk, "get") else None
    return np.full((n, 3), np.nan) if a is None else np.asarray(a, np.float64)


def _finite_or_nan(x: np.ndarray) -> list[float]:
    """Python floats of ``x``, every non-finite value NaN (written ``nan``)."""
    x = np.asarray(x, np.float64)
    return np.where(np.isfinite(x), x, np.nan).tolist()


class NetCDFWriter(L1Writer):
    """NetCDF-4 (HDF5 via h5netcdf), appending along an unlimited ``time`` dimension.

    Readable with ``xarray.open_dataset(path, engine="h5netcdf")``.  ``time`` is UTC in ns since 1970 (86,400
    s a day, CF's ``proleptic_gregorian``: a sample inside a leap second takes the day's last ns);
    ``epoch_tt2000`` is the same instant exactly, as the L1 CDF's ``Epoch`` (TT2000: SI ns since J2000, leap
    seconds counted), so samples inside a leap second stay distinct and in order.  The field is float64
    (nT); the sigmas are float32 (a 1-sigma needs no float64, as in the L1 CDF), NaN where not computed.
    """

    suffix = ".part.nc"

    def __init__(self, path, meta=None) -> None:
        super().__init__(path, meta)
        import h5netcdf

        from fluxcal.io.guard import ensure_room

        try:
            ensure_room(self.tmp, 0)  # HDF5 may crash the process on a failed write: ask first (full disk)
        except OSError:
            self.abort()
            raise
        self._f = h5netcdf.File(self.tmp, "w")
        f = self._f
        f.dimensions = {"time": None, "component": 3}
        tv = f.create_variable("time", ("time",), np.int64, chunks=(8192,))
        tv.attrs.update({"units": "nanoseconds since 1970-01-01T00:00:00", "calendar": "proleptic_gregorian",
                         "standard_name": "time", "long_name": "sample time (UTC)"})
        ev = f.create_variable("epoch_tt2000", ("time",), np.int64, chunks=(8192,))
        # no "units: ... since ..." (xarray would decode it as a UTC calendar, which has no leap seconds)
        ev.attrs.update({"units": "ns", "reference_epoch": "2000-01-01T12:00:00 TT (J2000)",
                         "time_standard": "CDF TT2000: SI ns since J2000 TT, leap seconds counted",
                         "long_name": "sample time as CDF TT2000 (exact inside a leap second, as the L1 CDF's "
                                      "Epoch)"})
        cv = f.create_variable("component", ("component",), "S1")
        cv[:] = np.array([b"x", b"y", b"z"])
        self._vars = {}
        self._ds: dict[str, Any] | None = None
        for name, frame, what in (("b_sensor", "orthogonal sensor-mirror frame", "calibrated field"),
                                  ("b_sc", "spacecraft frame", "calibrated field"),
                                  ("sigma_sensor", "orthogonal sensor-mirror frame",
                                   "1-sigma uncertainty of the field"),
                                  ("sigma_sc", "spacecraft frame", "1-sigma uncertainty of the field"),
                                  ("sigma_total_sensor", "orthogonal sensor-mirror frame",
                                   "1-sigma total uncertainty (calibration and sensor noise)"),
                                  ("sigma_total_sc", "spacecraft frame",
                                   "1-sigma total uncertainty (calibration and sensor noise)")):
            dt = np.float64 if name.startswith("b_") else np.float32  # sigmas at the precision they carry
            v = f.create_variable(name, ("time", "component"), dt, chunks=(8192, 3), fillvalue=dt(np.nan))
            v.attrs.update({"units": "nT", "long_name": f"{what}, {frame}", "coordinate_system": frame})
            self._vars[name] = v
        q = f.create_variable("quality", ("time",), np.uint16, chunks=(8192,))
        q.attrs.update({"long_name": "quality bit mask (0 = good)", "flag_masks": np.array(list(BITS.values()),
                                                                                              np.uint16),
                        "flag_meanings": " ".join(n.lower() for n in BITS)})
        rv = f.create_variable("range", ("time",), np.int8, chunks=(8192,), fillvalue=np.int8(FILL_I1))
        rv.attrs["long_name"] = "measurement range in use"
        sv = f.create_variable("calibration_set", ("time",), np.int16, chunks=(8192,), fillvalue=np.int16(-1))
        sv.attrs["long_name"] = SET_INDEX_DESCRIPTION
        self._vars.update({"quality": q, "range": rv, "time": tv, "epoch_tt2000": ev, "calibration_set": sv})
        # the global attributes are written once, when the file closes (the driver completes them then)

    def write(self, chunk):
        from fluxcal.io.guard import ensure_room

        n = len(chunk["time_ns"])
        ensure_room(self.tmp, 120 * n)  # ~117 bytes per record; HDF5 may crash on a failed write: ask first
        lo, hi = self.n, self.n + n
        self._f.resize_dimension("time", hi)
        # the slices go to the HDF5 datasets themselves: through h5netcdf's Variable each assignment looks
        # the dataset up by path and checks the unlimited dimension's length over every variable (about 2/3
        # of a small file's write time), for the same bytes
        ds = self._datasets()
        ds["time"][lo:hi] = np.asarray(chunk["time_ns"], np.int64)
        ds["epoch_tt2000"][lo:hi] = _epoch(chunk, self.path, "epoch_tt2000")
        for k in ("b_sensor", "b_sc", "sigma_sensor", "sigma_sc"):
            ds[k][lo:hi, :] = chunk[k]
        for k in TOTAL_SIGMA_KEYS:
            ds[k][lo:hi, :] = _total_sigma(chunk, k, n)
        ds["quality"][lo:hi] = chunk["quality"]
        r = np.asarray(chunk["range"], np.float64)
        ok = np.isfinite(r) & (np.abs(r) < 127)
        ds["range"][lo:hi] = np.where(ok, np.where(ok, r, 0.0), FILL_I1).astype(np.int8)
        ds["calibration_set"][lo:hi] = _set_index(chunk, n)
        self.n = hi

    def _datasets(self) -> dict[str, Any]:
        """The h5py datasets of the record variables (h5netcdf's ``Variable._h5ds``), looked up once."""
        if self._ds is None:
            self._ds = {k: v._h5ds for k, v in self._vars.items()}
        return self._ds

    def _finish(self):
        # the global attributes, once: the driver completes Calibration_warnings once the records are through
        self._f.attrs.update(_global_attrs(self.meta, as_lists=False))
        self._f.close()

    def abort(self):
        with contextlib.suppress(Exception):
            self._f.close()
        super().abort()


def append_block(fh: Any, raw: memoryview | bytes, compression: int = 0, deflated: bytes | None = None) -> int:
    """Append one CDF v3 VVR holding ``raw`` (or a gzip CVVR when ``compression`` > 0 and it is smaller).

    ``fh`` is the CDF file open for writing at its end; ``deflated``: :func:`deflate_block` of ``raw`` at
    ``compression`` when the caller made it already; returns the block's offset (for :func:`link_blocks`).
    """
    import struct

    off = fh.tell()
    if compression:
        c = deflated if deflated is not None else deflate_block(raw, compression)
        if len(c) < len(raw):
            fh.write(struct.pack(">qiiq", 24 + len(c), 13, 0, len(c)))  # CVVR: size, type, rfuA, cSize
            fh.write(c)
            return off
    fh.write(struct.pack(">qi", 12 + len(raw), 7))  # VVR: size, type
    fh.write(raw)
    return off


#: gzip levels deflated by ISA-L (``isal.isal_zlib``, its levels 1-3) when it is installed; higher levels by
#: zlib.  On L1 blocks ISA-L's level 1 deflates 5-8x faster than zlib's level 1 at a ratio within 0.03-0.1 of
#: it (docs/pipeline.md, "Output size and compression")
ISAL_LEVELS = (1, 2, 3)


def _deflater(level: int) -> Any:
    """The zlib-compatible module that deflates gzip ``level``: ``isal.isal_zlib`` for :data:`ISAL_LEVELS`
    when it imports, else the standard ``zlib``."""
    if level in ISAL_LEVELS:
        try:
            from isal import isal_zlib
        except ImportError:  # (an installation without the isal wheel: zlib's deflate, another byte stream)
            pass
        else:
            return isal_zlib
    import zlib

    return zlib


def deflate_block(raw: memoryview | bytes, level: int) -> bytes:
    """``raw`` deflated at gzip ``level`` in a gzip container (what a CDF CVVR holds; cdflib and the CDF
    library inflate it with zlib: the format is the same whichever deflater made it).

    Levels 1-3 use ISA-L when installed (:func:`_deflater`), the others zlib.  Both release the GIL while
    they deflate, so the writer thread of :func:`fluxcal.pipeline.run.write_behind` deflates one chunk while
    the calibrating thread makes the next; the gzip header is constant (no time stamp, no name), so the same
    data give the same bytes with the same deflater."""
    z = _deflater(level)
    co = z.compressobj(level, z.DEFLATED, 31)  # wbits 31: the gzip container (mtime 0)
    return co.compress(raw) + co.flush()


def link_blocks(cdf: Any, f: Any, name: str, blocks: list[tuple[int, int, int]]) -> None:
    """Index the data blocks of zVariable ``name`` of a cdflib writer ``cdf`` with one VXR.

    ``blocks``: (first record, last record, file offset) of each VVR/CVVR, in record order;
    ``f``: the file open ``r+b``.  Sets the VDR's VXR head/tail and MaxRec.
    """
    import struct

    if not blocks:
        return
    vdr = cdf.zvarsinfo[cdf.zvars.index(name)][1]
    ne = len(blocks)
    vxr = cdf._write_vxr(f, numEntries=ne)
    f.seek(vxr + 24)
    f.write(struct.pack(">i", ne))  # NusedEntries, then First[], Last[], Offset[]
    f.write(struct.pack(f">{ne}i", *(b[0] for b in blocks)) + struct.pack(f">{ne}i", *(b[1] for b in blocks))
            + struct.pack(f">{ne}q", *(b[2] for b in blocks)))
    cdf._update_vdr_vxrheadtail(f, vdr, vxr)
    cdf._update_offset_value(f, vdr + 24, 4, blocks[-1][1])  # MaxRec


class CDFWriter(L1Writer):
    """ISTP-compliant CDF (CDF v3, row major, little-endian), streamed: each chunk written once.

    Every :meth:`write` appends one VVR (or, with ``compression``, one gzip CVVR) per
    record-varying variable at the end of the temporary file and remembers its offset;
    :meth:`close` then writes the global attributes, the variable descriptors with their
    attributes (through cdflib, so the headers are cdflib's) and one VXR per variable
    indexing its blocks.  Nothing is re-read and memory holds one chunk: the output is
    the same variables and attributes as a one-call cdflib write, in more blocks.

    Parameters
    ----------
    path, meta : see :class:`L1Writer`
    compression : int, optional
        gzip level 0-9 of the record data (0: none; default :data:`DEFAULT_COMPRESSION`), each chunk's
        blocks deflated by :meth:`write_prepared` (the writer thread of
        :func:`fluxcal.pipeline.run.write_behind`).  A block that does not shrink is stored
        uncompressed, as cdflib does.

    The one-sigma blocks (``B_sensor_sigma``, ``B_sc_sigma`` and their ``_total``) are CDF_FLOAT
    (float32: relative precision 6e-8); the fields and times keep their full precision.  With
    ``meta["spacecraft_frame"]`` False (a calibration without a rotation chain: no spacecraft frame, the
    B_sc block would be all fill) ``B_sc``, ``B_sc_sigma`` and ``B_sc_sigma_total`` are left out.

    IMAP MAG input (``meta["imap_l1b"]``, set by :class:`fluxcal.pipeline.imap_l1a.ImapL1AReader`) writes IMAP's
    own L1B layout with fluxcal's sigma, quality, range and set variables beside it, so that imap_processing's
    ``mag_l1c`` (and ``mag_l1d``/``mag_l2``) take the file: ``Logical_source``
    ``imap_mag_l1b_{norm,burst}-{mago,magi}`` (fluxcal's ``Logical_source`` is replaced; its other attributes
    stay), the L1A's ``is_mago``, ``is_active``, ``all_vectors_primary``, ``missing_sequences`` and
    ``vectors_per_second`` (its times + the time shift), and the variables ``epoch`` (CDF_TIME_TT2000, the shifted
    epoch, = ``Epoch``: its index points at Epoch's data blocks, stored once), ``vectors`` (N, 4) CDF_DOUBLE =
    B_sensor x, y, z (nT, URFO/URFI) and the range (IMAP's FILLVAL 9.223372036854776e18 where fluxcal's B is fill;
    fluxcal's own ``B_sensor`` is not written: it would hold the same numbers again and double the file, and
    :func:`fluxcal.pipeline.l1.read_l1` takes ``vectors[:, :3]`` for it, NaN at the fill), ``compression_flags``
    (N, 2) CDF_INT1 as in the L1A (−128 where a flag is not an int8), and IMAP's non-record support ``direction``
    (4), ``compression`` (2), ``direction_label``, ``compression_label``.
    """

    suffix = ".part.cdf"
    #: the extra record variables of IMAP's L1B layout (same tuple form as ``_VARS``)
    _IMAP_VARS = (("imap_epoch", "epoch", "<i8", 1), ("imap_vectors", "vectors", "<f8", 4),
                  ("imap_compression_flags", "compression_flags", "<i1", 2))
    #: IMAP's ``vectors`` FILLVAL (its attribute manager's 2^63 − 1 cast to float64)
    IMAP_FILL_F8 = 9.223372036854775807e18
    #: (chunk key, CDF name, little-endian dtype, values per record)
    _VARS = (("epoch", "Epoch", "<i8", 1), ("b_sensor", "B_sensor", "<f8", 3), ("b_sc", "B_sc", "<f8", 3),
             ("sigma_sensor", "B_sensor_sigma", "<f4", 3), ("sigma_sc", "B_sc_sigma", "<f4", 3),
             ("quality", "quality", "<u2", 1), ("range", "range", "<i1", 1),
             ("sigma_total_sensor", "B_sensor_sigma_total", "<f4", 3),
             ("sigma_total_sc", "B_sc_sigma_total", "<f4", 3),
             ("set_index", "calibration_set", "<i2", 1))  # (HG) the calibration segment of each record
    #: record variables whose blocks are another's (IMAP's ``epoch`` holds the same TT2000 values as
    #: ``Epoch``): their index points at that variable's blocks, nothing more is written
    _SHARED: tuple[tuple[str, str], ...] = (("imap_epoch", "epoch"),)

    def __init__(self, path, meta=None, compression: int | None = None) -> None:
        if compression is None:
            compression = DEFAULT_COMPRESSION
        if not isinstance(compression, int) or not 0 <= compression <= 9:
            raise InputError("--compress", None, "a gzip level 0-9", repr(compression))
        super().__init__(path, meta)
        self.compression = compression
        self.tmp.unlink()  # cdflib creates the file itself (CDR and GDR)
        self._cdf = linking_cdf_class()(str(self.tmp), cdf_spec={"Majority": "Row_major", "Compressed": False,
                                                                  "Checksum": False, "rDim_sizes": []}, delete=True)
        if self._cdf._encoding != self._cdf.IBMPC_ENCODING:  # pragma: no cover - IBM PC everywhere but SunOS SPARC
            raise RuntimeError("the streaming CDF writer writes little-endian (IBMPC) CDFs only")
        self._fh = open(self.tmp, "r+b")
        self._fh.seek(0, 2)
        self._imap = (self.meta or {}).get("imap_l1b") or None
        #: False: no spacecraft frame (the calibration has no rotation chain): no B_sc block in the file
        self.spacecraft_frame = bool((self.meta or {}).get("spacecraft_frame", True))
        #: fluxcal's variables left out of this file: the B_sc block without a spacecraft frame, and with
        #: IMAP's layout ``B_sensor``, whose numbers are ``vectors[:, :3]`` (stored once, as IMAP stores them)
        self._omit = (frozenset(() if self.spacecraft_frame else SC_KEYS)
                      | frozenset(("b_sensor",) if self._imap else ()))
        self._vars = tuple(v for v in self._VARS if v[0] not in self._omit) + (
            self._IMAP_VARS if self._imap else ())
        self._blocks: dict[str, list[tuple[int, int, int]]] = {k: [] for k, *_ in self._vars}
        self._tmin: int | None = None
        self._tmax: int | None = None
        self._max_chunk = 1
        self._pool: Any = None  # the deflating threads (_deflate_in_parallel), made at the first chunk

    def write(self, chunk):
        self.write_prepared(self.prepare(chunk))

    def prepare(self, chunk: dict[str, np.ndarray], owned: bool = False) -> dict[str, np.ndarray]:
        """The record blocks of one chunk as written (TT2000 times, fill values, the file's types).

        No writer state changes: :func:`fluxcal.pipeline.run.write_behind` calls it in the calibrating
        thread and :meth:`write_prepared` in its writer thread; :meth:`write` does both.  ``owned``:
        the chunk's float arrays belong to the caller's pipeline and may be changed, so non-finite
        values become the fill value in place (the usual chunk has none or a few rows of them; one
        read-only pass finds out) instead of in a new array.
        """
        t = np.asarray(chunk["time_ns"], np.int64)
        n = int(t.shape[0])
        if n == 0:
            return {}
        tt = _epoch(chunk, self.path)
        r = np.asarray(chunk["range"], np.float64)
        ok = np.isfinite(r) & (np.abs(r) < 127)
        data = {"epoch": tt, "quality": np.asarray(chunk["quality"]),
                "range": np.where(ok, np.where(ok, r, 0.0), FILL_I1).astype(np.int8),
                "set_index": _set_index(chunk, n)}
        bad_rows = None
        if owned and "quality" in chunk:  # the rows the chain leaves NaN
            from fluxcal.pipeline.quality import NAN_MASK

            bad_rows = np.flatnonzero((np.asarray(chunk["quality"]) & NAN_MASK) != 0)
        if self._imap:  # before the fill values of fluxcal's variables (an owned chunk is filled in place)
            vec = np.empty((n, 4))
            vec[:, :3] = np.asarray(chunk["b_sensor"], np.float64).reshape(n, 3)
            vec[:, 3] = r
            data["imap_epoch"] = tt  # written once: its blocks are Epoch's (_SHARED)
            unfinished = rows_any(~np.isfinite(vec))
            if unfinished.any():  # a row that is not all finite is IMAP's fill, whole
                vec[unfinished] = self.IMAP_FILL_F8
            data["imap_vectors"] = vec
            fl = chunk.get("compression_flags") if hasattr(chunk, "get") else None
            fl = np.zeros((n, 2)) if fl is None else np.asarray(fl, np.float64).reshape(n, 2)
            with np.errstate(invalid="ignore"):
                ok8 = np.isfinite(fl) & (fl == np.round(fl)) & (fl >= -127) & (fl <= 127)
            data["imap_compression_flags"] = np.where(ok8, np.where(ok8, fl, 0), FILL_I1).astype(np.int8)
        for k in ("b_sensor", "b_sc", "sigma_sensor", "sigma_sc", *TOTAL_SIGMA_KEYS):
            if k in self._omit:
                continue
            a = _total_sigma(chunk, k, n) if k in TOTAL_SIGMA_KEYS else np.asarray(chunk[k], np.float64)
            if k in SIGMA_KEYS:
                data[k] = _sigma_f4(a)
                continue
            data[k] = _fill_nonfinite(a, bad_rows) if bad_rows is not None else np.where(np.isfinite(a), a, FILL_F8)
        for k, _name, dt, nval in self._vars:
            a = np.ascontiguousarray(data[k], dtype=dt)
            if a.size != n * nval:
                raise ValueError(f"chunk variable {k!r} has {a.size} values, expected {n * nval}")
            data[k] = a
        return data

    def write_prepared(self, data: dict[str, np.ndarray]) -> None:
        """Append the blocks of :meth:`prepare` (one VVR/CVVR per variable) and index them."""
        if not data:
            return
        tt = data["epoch"]
        n = int(tt.shape[0])
        lo, hi = int(tt.min()), int(tt.max())
        self._tmin = lo if self._tmin is None else min(self._tmin, lo)
        self._tmax = hi if self._tmax is None else max(self._tmax, hi)
        first, last = self.n, self.n + n - 1
        shared = dict(self._SHARED)
        raws = {k: data[k].data.cast("B") for k, *_ in self._vars if k not in shared}  # the arrays' own bytes
        done = self._deflate_in_parallel(raws)
        for k, *_ in self._vars:
            if k in shared:  # the blocks of another variable (written just before)
                self._blocks[k].append(self._blocks[shared[k]][-1])
                continue
            deflated = done[k].result() if k in done else None
            self._blocks[k].append((first, last, append_block(self._fh, raws[k], self.compression, deflated)))
        self._max_chunk = max(self._max_chunk, n)
        self.n += n
        _write_back_early(self._fh)

    #: blocks smaller than this are deflated where they are written (a thread's hand-over costs more)
    PARALLEL_MIN_BYTES = 1 << 16

    def _deflate_in_parallel(self, raws: dict[str, memoryview]) -> dict[str, Any]:
        """Futures of the chunk's large blocks deflated at once on a small thread pool (zlib releases the
        GIL: on more than one core the blocks of one chunk deflate side by side while the calibrating
        thread makes the next chunk); ``{}`` without compression or on one core.  The bytes are those
        of deflating each block in turn."""
        if not self.compression or (os.cpu_count() or 1) < 2:
            return {}
        big = {k: r for k, r in raws.items() if r.nbytes >= self.PARALLEL_MIN_BYTES}
        if len(big) < 2:
            return {}
        if self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(max_workers=min(4, os.cpu_count() or 1),
                                            thread_name_prefix="fluxcal-deflate")
        pool = self._pool
        order = sorted(big, key=lambda k: -big[k].nbytes)  # the largest first: the pool ends together
        return {k: pool.submit(deflate_block, big[k], self.compression) for k in order}

    def _stop_pool(self) -> None:
        pool, self._pool = getattr(self, "_pool", None), None
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)

    def _finish(self):
        import cdflib

        self._stop_pool()
        self._fh.close()
        C = cdflib.cdfwrite.CDF
        cdf = self._cdf
        try:
            ga = _global_attrs(self.meta, as_lists=True)
            if self._imap:
                ga.update(_imap_global_attrs(self._imap))
            cdf.write_globalattrs(ga)
            cdf.write_var(_spec("component", C.CDF_INT4, dims=[3], rec_vary=False),
                          {"FIELDNAM": "component", "CATDESC": "vector component index (0 = x, 1 = y, 2 = z)",
                           "VAR_TYPE": "support_data", "UNITS": " ", "LABLAXIS": "component", "FORMAT": "I1",
                           "FILLVAL": [np.int32(-2147483648), "CDF_INT4"], "VALIDMIN": [np.int32(0), "CDF_INT4"],
                           "VALIDMAX": [np.int32(2), "CDF_INT4"]},
                          np.array([0, 1, 2], np.int32))
            ext = np.array([self._tmin if self._tmin is not None else 0, self._tmax if self._tmax is not None else 0],
                           np.int64)
            data_spec = {"Compress": self.compression, "Block_Factor": self._max_chunk} if self.compression else {}
            cdf.write_var({**_spec("Epoch", C.CDF_TIME_TT2000), **data_spec}, _epoch_attrs(ext))
            sframe = str(self.meta.get("sensor_frame", "orthogonal sensor-mirror frame"))  # e.g. IMAP's URFO/URFI
            for k, label, frame, coord in (
                    ("b_sensor", "B_sensor", sframe, "SENSOR_MIRROR"),
                    ("b_sc", "B_sc", "spacecraft frame", "SC"),
                    ("sigma_sensor", "B_sensor_sigma", sframe, "SENSOR_MIRROR"),
                    ("sigma_sc", "B_sc_sigma", "spacecraft frame", "SC"),
                    ("sigma_total_sensor", "B_sensor_sigma_total", sframe, "SENSOR_MIRROR"),
                    ("sigma_total_sc", "B_sc_sigma_total", "spacecraft frame", "SC")):
                if k in self._omit:
                    continue
                sigma = k.startswith("sigma")
                cdf.write_var({**_spec(label, C.CDF_FLOAT if sigma else C.CDF_DOUBLE, dims=[3]), **data_spec},
                              _vector_attrs(label, frame, coord, sigma=sigma))
                lab = np.array([f"{c}_{'sensor' if coord != 'SC' else 'sc'}" for c in ("Bx", "By", "Bz")])
                if k.startswith("sigma"):
                    pre = "sigma_total_" if "total" in k else "sigma_"  # (np.char would import numpy.char: 2 ms)
                    lab = np.array([pre + s for s in lab])
                cdf.write_var(_spec(f"{label}_labl", C.CDF_CHAR, num_elements=16, rec_vary=False, dims=[3]),
                              {"FIELDNAM": f"{label} labels", "CATDESC": f"component labels of {label}",
                               "VAR_TYPE": "metadata", "FORMAT": "A16"},
                              np.array([s.ljust(16) for s in lab]))
            cdf.write_var({**_spec("quality", C.CDF_UINT2), **data_spec}, _quality_attrs())
            cdf.write_var({**_spec("range", C.CDF_INT1), **data_spec}, _range_attrs(self.meta))
            cdf.write_var({**_spec("calibration_set", C.CDF_INT2), **data_spec}, _set_index_attrs())
            if self._imap:
                _write_imap_vars(cdf, data_spec, ext)
            with open(self.tmp, "r+b") as f:
                for k, name, *_ in self._vars:
                    link_blocks(cdf, f, name, self._blocks[k])
        finally:
            cdf.close()

    def abort(self):
        with contextlib.suppress(Exception):
            self._stop_pool()
        with contextlib.suppress(Exception):
            self._fh.close()
        super().abort()


def _imap_global_attrs(imap: dict[str, Any]) -> dict[str, Any]:
    """IMAP's L1B global attributes over fluxcal's (cdflib's entry form)."""
    mode, sensor = str(imap.get("mode", "norm")), str(imap.get("sensor", "MAGo"))
    rate = "normal" if mode == "norm" else "burst"
    g: dict[str, Any] = {"Logical_source": {0: str(imap["logical_source"])},
                         "Data_type": {0: f"L1B_{mode}-{sensor.lower()}>Level 1B {sensor} {rate} rate"}}
    for k, vals in (imap.get("attributes") or {}).items():
        g[str(k)] = {i: _attr_entry(v) for i, v in enumerate(vals)}
    return g


def _attr_entry(v: Any) -> Any:
    """One global-attribute entry in cdflib's typed form (a text, or [value, CDF type] for numbers)."""
    if isinstance(v, str):
        return v
    a = np.asarray(v)
    if a.dtype.kind in "iub":
        return [a.astype(np.int64), "CDF_INT8"]
    return [a.astype(np.float64), "CDF_DOUBLE"]


def _write_imap_vars(cdf: Any, data_spec: dict[str, Any], ext: np.ndarray) -> None:
    """The variable descriptors of IMAP's L1B layout (:class:`CDFWriter`); record data linked by the caller."""
    import cdflib

    C = cdflib.cdfwrite.CDF
    ep = _epoch_attrs(ext)
    ep.update({"FIELDNAM": "epoch", "LABLAXIS": "epoch", "DICT_KEY": "time>epoch",
               "CATDESC": "sample time, TT2000 (IMAP's L1B name; equal to Epoch)"})
    cdf.write_var({**_spec("epoch", C.CDF_TIME_TT2000), **data_spec}, ep)
    fill = CDFWriter.IMAP_FILL_F8
    cdf.write_var({**_spec("vectors", C.CDF_DOUBLE, dims=[4]), **data_spec},
                  {"FIELDNAM": "Magnetic Field", "CATDESC": "B x, y, z (nT, URFO/URFI) and range: IMAP's L1B vectors",
                   "VAR_TYPE": "data", "DEPEND_0": "epoch", "DEPEND_1": "direction", "LABL_PTR_1": "direction_label",
                   "UNITS": " ", "FORMAT": "F12.5", "DISPLAY_TYPE": "time_series",
                   "FILLVAL": [np.float64(fill), "CDF_DOUBLE"], "VALIDMIN": [np.float64(-fill), "CDF_DOUBLE"],
                   "VALIDMAX": [np.float64(fill), "CDF_DOUBLE"]})
    cdf.write_var({**_spec("compression_flags", C.CDF_INT1, dims=[2]), **data_spec},
                  {"FIELDNAM": "compression_flags", "CATDESC": "compressed flag and compression width, as in the L1A",
                   "VAR_TYPE": "support_data", "DEPEND_0": "epoch", "DEPEND_1": "compression",
                   "LABL_PTR_1": "compression_label", "UNITS": " ", "FORMAT": "I4", "DISPLAY_TYPE": "no_plot",
                   "FILLVAL": [np.int8(FILL_I1), "CDF_INT1"], "VALIDMIN": [np.int8(-127), "CDF_INT1"],
                   "VALIDMAX": [np.int8(127), "CDF_INT1"]})
    for name, n, what in (("direction", 4, "x, y, z, range"), ("compression", 2, "compressed flag, width")):
        cdf.write_var(_spec(name, C.CDF_INT8, dims=[n], rec_vary=False),
                      {"FIELDNAM": name, "CATDESC": f"index of the {name} axis ({what})", "VAR_TYPE": "support_data",
                       "UNITS": " ", "FORMAT": "I3", "FILLVAL": [np.int64(-9223372036854775808), "CDF_INT8"],
                       "VALIDMIN": [np.int64(0), "CDF_INT8"], "VALIDMAX": [np.int64(n - 1), "CDF_INT8"]},
                      np.arange(n, dtype=np.int64))
        cdf.write_var(_spec(f"{name}_label", C.CDF_CHAR, num_elements=1, dims=[n], rec_vary=False),
                      {"FIELDNAM": f"{name} labels", "CATDESC": f"labels of the {name} axis", "VAR_TYPE": "metadata",
                       "FORMAT": "A1"}, np.array([str(i) for i in range(n)]))


def _spec(name: str, dtype: int, dims: list[int] | None = None, num_elements: int = 1,
          rec_vary: bool = True) -> dict[str, Any]:
    return {"Variable": name, "Var_Type": "zVariable", "Data_Type": dtype, "Num_Elements": num_elements,
            "Rec_Vary": rec_vary, "Dim_Sizes": dims or [], "Compress": 0, "Sparse": "no_sparse"}


def _epoch_attrs(ep: np.ndarray) -> dict[str, Any]:
    lo = int(ep.min()) if ep.size else 0
    hi = int(ep.max()) if ep.size else 0
    return {"FIELDNAM": "Epoch", "CATDESC": "sample time, TT2000", "VAR_TYPE": "support_data",
            "UNITS": "ns", "LABLAXIS": "Epoch", "MONOTON": "INCREASE", "TIME_BASE": "J2000",
            "TIME_SCALE": "Terrestrial Time", "REFERENCE_POSITION": "Rotating Earth Geoid",
            "SCALETYP": "linear", "FORMAT": "A30",
            "FILLVAL": [np.int64(-9223372036854775808), "CDF_TIME_TT2000"],
            "VALIDMIN": [np.int64(lo), "CDF_TIME_TT2000"], "VALIDMAX": [np.int64(hi), "CDF_TIME_TT2000"],
            "DICT_KEY": "time>Epoch"}


def _vector_attrs(label: str, frame: str, coord: str, sigma: bool) -> dict[str, Any]:
    """ISTP attributes of a field (CDF_DOUBLE) or sigma (CDF_FLOAT, ``sigma``) block."""
    what = "1-sigma uncertainty of the calibrated field" if sigma else "calibrated magnetic field"
    t, f = ("CDF_FLOAT", np.float32) if sigma else ("CDF_DOUBLE", np.float64)
    return {"FIELDNAM": label, "CATDESC": f"{what}, {frame}", "VAR_TYPE": "support_data" if sigma else "data",
            "DEPEND_0": "Epoch", "DEPEND_1": "component", "LABL_PTR_1": f"{label}_labl", "UNITS": "nT",
            "SI_conversion": "1.0E-9>T",
            "FILLVAL": [f(FILL_F8), t], "VALIDMIN": [f(0.0 if sigma else -VALID_NT), t],
            "VALIDMAX": [f(VALID_NT), t], "FORMAT": "E14.6", "DISPLAY_TYPE": "time_series",
            "SCALETYP": "linear", "COORDINATE_SYSTEM": coord, "FRAME": frame,
            "REPRESENTATION_1": "Cartesian", "TENSOR_ORDER": [1, "CDF_INT4"],
            **({} if sigma else {"DELTA_PLUS_VAR": f"{label}_sigma", "DELTA_MINUS_VAR": f"{label}_sigma"})}


def _quality_attrs() -> dict[str, Any]:
    bits = "; ".join(f"bit {v.bit_length() - 1} ({v}) {n}" for n, v in BITS.items())
    return {"FIELDNAM": "quality", "CATDESC": "quality bit mask, 0 = good", "VAR_TYPE": "support_data",
            "DEPEND_0": "Epoch", "UNITS": " ", "LABLAXIS": "quality", "FORMAT": "I5",
            "FILLVAL": [np.uint16(FILL_U2), "CDF_UINT2"], "VALIDMIN": [np.uint16(0), "CDF_UINT2"],
            "VALIDMAX": [np.uint16(65534), "CDF_UINT2"], "DISPLAY_TYPE": "time_series", "VAR_NOTES": bits}


#: (HG) What the per-record ``calibration_set`` variable means.
SET_INDEX_DESCRIPTION = ("index of the calibration applied to the record: 'set k' of the Calibration_provenance "
                         "attribute (with --store, segment k of Calibration_segments); -1 unknown")


def _set_index(chunk: Any, n: int) -> np.ndarray:
    """The chunk's ``set_index`` as int16 (-1 where the chunk has none)."""
    a = chunk.get("set_index") if hasattr(chunk, "get") else None
    if a is None:
        return np.full(n, -1, np.int16)
    a = np.asarray(a)
    return np.where((a >= 0) & (a < 32767), a, -1).astype(np.int16)


def _set_index_attrs() -> dict[str, Any]:
    return {"FIELDNAM": "calibration_set", "CATDESC": SET_INDEX_DESCRIPTION[:80], "VAR_NOTES": SET_INDEX_DESCRIPTION,
            "VAR_TYPE": "support_data", "DEPEND_0": "Epoch", "UNITS": " ", "LABLAXIS": "calibration set",
            "FORMAT": "I5", "FILLVAL": [np.int16(-1), "CDF_INT2"], "VALIDMIN": [np.int16(0), "CDF_INT2"],
            "VALIDMAX": [np.int16(32766), "CDF_INT2"], "DISPLAY_TYPE": "time_series"}


def _range_attrs(meta: dict[str, Any] | None = None) -> dict[str, Any]:
    """Attributes of the ``range`` variable; VALIDMAX is the instrument profile's highest range (3 without one)."""
    from fluxcal.errors import InputError
    from fluxcal.profile import peek_profile

    top = 3
    try:
        top = max(peek_profile(str((meta or {}).get("instrument"))).ranges)
    except InputError:
        pass
    return {"FIELDNAM": "range", "CATDESC": "measurement range in use (0 most sensitive)", "VAR_TYPE": "support_data",
            "DEPEND_0": "Epoch", "UNITS": " ", "LABLAXIS": "range", "FORMAT": "I3",
            "FILLVAL": [np.int8(FILL_I1), "CDF_INT1"], "VALIDMIN": [np.int8(0), "CDF_INT1"],
            "VALIDMAX": [np.int8(top), "CDF_INT1"], "DISPLAY_TYPE": "time_series"}


def _instrument_metadata(inst: str) -> dict[str, str]:
    """The ``[output]`` metadata of the instrument's profile; generic metadata *of that name* when the
    name is not a loadable profile (never another instrument's)."""
    from fluxcal.errors import InputError
    from fluxcal.profile import OutputMetadata, peek_profile

    try:
        return peek_profile(inst).metadata.to_dict()
    except InputError:
        return OutputMetadata.default(inst).to_dict()


def _global_attrs(meta: dict[str, Any], as_lists: bool) -> dict[str, Any]:
    inst = str(meta.get("instrument", "unknown"))
    if not meta.get("generation_date"):  # never the clock: $SOURCE_DATE_EPOCH, else 1970-01-01T00:00:00Z
        from fluxcal.io.dates import reproducible_date

        meta = {**meta, "generation_date": reproducible_date()}
    now = str(meta["generation_date"])
    om = {**_instrument_metadata(inst), **{k: str(v) for k, v in meta.items() if isinstance(v, str)}}
    g = {
        "Project": "ISTP>International Solar-Terrestrial Physics",
        "Source_name": om["source_name"],
        "Discipline": om["discipline"],
        "Data_type": om["data_type"],
        "Descriptor": om["descriptor"],
        "Data_version": str(meta.get("data_version", "1")),
        "Logical_file_id": Path(str(meta.get("output", "l1"))).stem,
        "Logical_source": om["logical_source"],
        "Logical_source_description": om["logical_source_description"],
        "PI_name": om["pi_name"],
        "PI_affiliation": om["pi_affiliation"],
        "TEXT": om["text"],
        "Instrument_type": om["instrument_type"],
        "Mission_group": om["mission_group"],
        "Generated_by": f"fluxcal {__version__}",
        "Generation_date": now,
        "Software_version": __version__,
        "Calibration_provenance": str(meta.get("provenance", "")),
        "Input_file": str(meta.get("input", "")),
        "Input_sha256": str(meta.get("input_sha256", "")),
        "Quality_bits": "; ".join(f"{v}={n}" for n, v in BITS.items()),
    }
    # (HG, additive) extra attributes, e.g. the calibration store's layering (fluxcal.pipeline.run)
    g.update({str(k): str(v) for k, v in (meta.get("attributes") or {}).items() if k not in g})
    if as_lists:
        return {k: {0: v} for k, v in g.items()}
    return g


def open_writer(path: str | os.PathLike[str], meta: dict[str, Any] | None = None,
                compression: int | None = None) -> L1Writer:
    """The writer for ``path`` by its suffix: ``.csv``, ``.cdf`` or ``.nc``/``.nc4``/``.netcdf``.

    ``compression``: gzip level 0-9 of a CDF's record data (0: none; None: :data:`DEFAULT_COMPRESSION`;
    ignored for other formats).
    """
    suf = Path(path).suffix.lower()
    if suf == ".csv":
        return CSVWriter(path, meta)
    if suf == ".cdf":
        return CDFWriter(path, meta, compression)
    if suf in (".nc", ".nc4", ".netcdf", ".h5"):
        return NetCDFWriter(path, meta)
    raise InputError("--out", None, "an output name ending in .csv, .cdf or .nc", repr(str(path)))
