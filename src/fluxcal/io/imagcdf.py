"""INTERMAGNET's ImagCDF (the observatory CDF layout, format version 1.2/1.3): reader and writer, through cdflib.

Layout: global attributes ``FormatDescription`` ("INTERMAGNET CDF Format"), ``FormatVersion``,
``Title``, ``IagaCode``, ``ElementsRecorded`` (one letter per element, e.g. ``XYZF``, ``HEZS``),
``PublicationLevel`` (1-4), ``PublicationDate``, ``ObservatoryName``, ``Latitude``, ``Longitude``,
``Elevation``, ``Institution``, ``VectorSensOrient``, ``StandardLevel``, ``Source``, ``TermsOfUse``,
``UniqueIdentifier``, ``ParentIdentifiers``, ``ReferenceLinks`` ...; one zero-dimensional CDF_DOUBLE
variable ``GeomagneticField<E>`` per element (``FIELDNAM`` "Geomagnetic Field Element <E>", ``UNITS``
nT or degrees for D and I, ``FILLVAL`` 99999.0 for a missing sample, ``DEPEND_0`` naming its time
variable); times as CDF_TIME_TT2000 (UTC with leap seconds) in ``GeomagneticVectorTimes`` and
``GeomagneticScalarTimes`` (or one ``DataTimes``), each the start of the sample period.

The reader keeps the global attributes verbatim in :attr:`GeomagSeries.header`; fill values (and
NaN) become NaN; D and I stay in degrees, as the format holds them. The writer writes the vector
elements on ``GeomagneticVectorTimes`` and F/S/G on ``GeomagneticScalarTimes``.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal.errors import InputError
from fluxcal.io.geomag import ANGLE_ELEMENTS, GeomagSeries

__all__ = ["FILL", "ImagcdfBlocks", "read_imagcdf", "write_imagcdf"]

#: ImagCDF's fill value for a missing sample.
FILL = 99999.0
_SCALAR = ("F", "S", "G")
_VALID_CODES = "XYZFHDEIGS"


def _first(v: Any) -> Any:
    if isinstance(v, (list, tuple)) and len(v) == 1:
        return v[0]
    if isinstance(v, np.ndarray) and v.size == 1:
        return v.ravel()[0].item()
    if isinstance(v, np.generic):
        return v.item()
    return v


def read_imagcdf(path: str | os.PathLike[str]) -> GeomagSeries:
    """Read an ImagCDF file.

    Returns
    -------
    GeomagSeries
        The elements named by ``ElementsRecorded`` (nT; D, I in degrees; NaN where ``FILLVAL`` or
        NaN), on the times of their ``DEPEND_0`` (UTC, datetime64[ns], converted from TT2000 with
        leap seconds); the global attributes verbatim in ``header``.

    Raises
    ------
    InputError
        Not a readable CDF; no INTERMAGNET ``FormatDescription``; no ``ElementsRecorded``; an element
        without its ``GeomagneticField<E>`` variable; a time variable missing, of another type or
        length; vector elements on different times; times not strictly increasing.
    """
    import cdflib

    from fluxcal.io.tt2000 import TimeError, tt2000_to_datetime64

    p = Path(path)
    src = str(p)
    if not p.exists():
        raise InputError(src, None, "an existing ImagCDF file", "no such file")
    try:
        cdf = cdflib.CDF(src)
        info = cdf.cdf_info()
        g = {k: _first(v) for k, v in cdf.globalattsget().items()}
    except Exception as exc:
        raise InputError(src, None, "a readable ImagCDF file", f"{type(exc).__name__}: {exc}") from None
    fd = str(g.get("FormatDescription", ""))
    if "intermagnet" not in fd.lower():
        raise InputError(src, "global attribute 'FormatDescription'", "'INTERMAGNET CDF Format'", repr(fd))
    rec = str(g.get("ElementsRecorded", "") or "").strip().upper()
    if not rec or any(c not in _VALID_CODES for c in rec) or len(set(rec)) != len(rec):
        raise InputError(src, "global attribute 'ElementsRecorded'",
                         f"distinct element letters among {_VALID_CODES}", repr(rec))
    names = set(info.zVariables) | set(info.rVariables)

    def var(name: str) -> np.ndarray:
        try:
            return np.asarray(cdf.varget(name))
        except Exception as exc:
            raise InputError(src, f"variable {name!r}", "a readable variable", f"{type(exc).__name__}: {exc}") from None

    times: dict[str, np.ndarray] = {}

    def time_of(name: str, n: int) -> tuple[str, np.ndarray]:
        dep = cdf.varattsget(name).get("DEPEND_0")
        dep = _first(dep)
        cands = [dep] if isinstance(dep, str) and dep else []
        cands += ["GeomagneticScalarTimes" if name[-1] in _SCALAR else "GeomagneticVectorTimes", "DataTimes"]
        tname = next((c for c in cands if c in names), None)
        if tname is None:
            raise InputError(src, f"variable {name!r}", "a time variable (DEPEND_0, GeomagneticVectorTimes or "
                             "DataTimes)", "none")
        if tname not in times:
            vi = cdf.varinq(tname)
            if vi.Data_Type_Description != "CDF_TIME_TT2000":
                raise InputError(src, f"variable {tname!r}", "CDF_TIME_TT2000 times", vi.Data_Type_Description)
            try:  # before any arithmetic: no year wraps
                t = tt2000_to_datetime64(var(tname).astype(np.int64).ravel())
            except TimeError as exc:
                raise InputError(src, f"variable {tname!r}, record {exc.index}", exc.expected, exc.shown) from None
            dt = np.diff(t.astype(np.int64))
            if (dt <= 0).any() or np.isnat(t).any():
                i = int(np.flatnonzero((dt <= 0) | np.isnat(t[1:]))[0]) + 1
                raise InputError(src, f"variable {tname!r}, record {i}", "strictly increasing times",
                                 str(t[i]))
            times[tname] = t
        t = times[tname]
        if t.shape[0] != n:
            raise InputError(src, f"variable {name!r}", f"as many records as its times {tname!r} ({t.shape[0]})",
                             str(n))
        return tname, t

    elements: dict[str, np.ndarray] = {}
    tnames: dict[str, str] = {}
    for code in rec:
        name = f"GeomagneticField{code}"
        if name not in names:
            raise InputError(src, f"variable {name!r}", f"the variable of element {code} (ElementsRecorded {rec!r})",
                             "none")
        v = var(name).astype(np.float64).ravel()
        att = cdf.varattsget(name)
        fill = _first(att.get("FILLVAL"))
        with contextlib.suppress(TypeError, ValueError):
            if fill is not None and np.isfinite(float(fill)):
                v[v == float(fill)] = np.nan
        v[~np.isfinite(v) | (np.abs(v) >= 88888.0)] = np.nan
        tnames[code], _ = time_of(name, v.shape[0])
        elements[code] = v
    vec = [c for c in rec if c not in _SCALAR]
    sca = [c for c in rec if c in _SCALAR]
    vt = {tnames[c] for c in vec}
    if len(vt) > 1:
        raise InputError(src, "variables " + ", ".join(f"GeomagneticField{c}" for c in vec), "one time variable "
                         "for the vector elements", ", ".join(sorted(vt)))
    main = times[next(iter(vt))] if vt else times[tnames[sca[0]]]
    scalar_time = None
    st = {tnames[c] for c in sca}
    if st:
        t_s = times[next(iter(st))]
        if len(st) > 1:
            raise InputError(src, "scalar variables", "one time variable for F, S and G", ", ".join(sorted(st)))
        if not (t_s.shape == main.shape and np.array_equal(t_s, main)):
            scalar_time = t_s
    return GeomagSeries(time=main, elements=elements, header=g, comments=(), layout=tuple(rec), source=src,
                        format="ImagCDF", scalar_time=scalar_time)


_LEVELS = {"variation": "1", "reported": "1", "provisional": "2", "adjusted": "2", "quasi-definitive": "3",
           "definitive": "4"}


def imagcdf_header(series: GeomagSeries) -> dict[str, Any]:
    """The global attributes to write: an ImagCDF series' own (``ElementsRecorded`` updated), or those
    an IAGA-2002 header gives (station, position, institution, orientation, data type as level)."""
    codes = "".join(c for c in (series.layout or tuple(series.elements)) if c != "NUL")
    if series.format == "ImagCDF":
        g = dict(series.header)
    else:
        h = series.header_value
        level = _LEVELS.get(str(h("Data Type") or "").strip().lower(), "1")

        def num(key: str) -> float:
            try:
                return float(h(key))
            except (TypeError, ValueError):
                return 99999.0

        lon = num("Geodetic Longitude")
        g = {"FormatDescription": "INTERMAGNET CDF Format", "FormatVersion": "1.2",
             "Title": "Geomagnetic time series data", "IagaCode": series.station,
             "ElementsRecorded": codes, "PublicationLevel": level,
             "ObservatoryName": str(h("Station Name") or ""), "Latitude": num("Geodetic Latitude"),
             "Longitude": lon, "Elevation": num("Elevation"),
             "Institution": str(h("Source of Data") or ""), "VectorSensOrient": str(h("Sensor Orientation") or ""),
             "StandardLevel": "None", "Source": "INTERMAGNET",
             "TermsOfUse": "as stated by the data source"}
    if series.comments:
        g["Comments"] = " ".join(series.comments)
    g["FormatDescription"] = g.get("FormatDescription") or "INTERMAGNET CDF Format"
    g["ElementsRecorded"] = codes
    return g


def write_imagcdf(path: str | os.PathLike[str], series: GeomagSeries, compression: int | None = None,
                  spooled: dict[str, Any] | None = None) -> None:
    """Write ``series`` as ImagCDF, atomically (a temporary file beside ``path``, renamed when complete).

    Parameters
    ----------
    path : path-like
        The output ``.cdf``.
    series : GeomagSeries
        Elements in nT (D, I in degrees), NaN written as 99999.0 (``FILLVAL``). Vector elements go on
        ``GeomagneticVectorTimes``, F/S/G on ``GeomagneticScalarTimes`` (``series.scalar_time`` when
        set). Global attributes from :func:`imagcdf_header`.
    compression : int, optional
        gzip level 1-9 of every variable (default: none).
    spooled : dict, optional
        The data written to files instead of ``series``' arrays (``series`` then gives the header and
        layout only): ``"time"`` the TT2000 times, each element code its values with ``FILL`` for a missing
        one, as :class:`_Spooled`; written uncompressed, the same bytes as the arrays they hold.

    Raises
    ------
    InputError
        An element code ImagCDF has no variable for; an output that may not be written.
    """
    import cdflib

    from fluxcal.io import guard
    from fluxcal.io.tt2000 import TimeError, datetime64_to_tt2000

    target = guard.check_output(path)
    codes = [c for c in (series.layout or tuple(series.elements)) if c != "NUL"]
    for c in codes:
        if c not in _VALID_CODES:
            raise InputError(str(path), None, f"ImagCDF element codes among {_VALID_CODES}", repr(c))
    if compression is not None and not 0 <= int(compression) <= 9:
        raise InputError("--compress", None, "a gzip level 0-9", repr(compression))
    folder = target.parent if str(target.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{guard.temp_stem(target.name)}.", suffix=".part.cdf", dir=folder)
    except OSError as exc:
        raise InputError(str(target), None, "a writable output folder", f"{exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(tmp)  # cdflib creates the file itself
    guard.register_temporary(tmp)
    C = cdflib.cdfwrite.CDF
    try:
        spec = {"Majority": "Row_major", "Compressed": False, "Checksum": False, "rDim_sizes": []}
        cdf = _streaming_cdf_class()(tmp, cdf_spec=spec, delete=True)
        try:
            g = imagcdf_header(series)
            cdf.write_globalattrs({k: {0: _attr(v)} for k, v in g.items() if str(v).strip()})
            comp = {"Compress": int(compression)} if compression else {}
            vec_t: Any
            sca_t: Any
            if spooled is not None:
                vec_t = sca_t = spooled["time"]
            else:
                try:  # a time before 1708 has no TT2000: refused, never wrapped
                    vec_t = datetime64_to_tt2000(series.time)
                    sca_t = vec_t if series.scalar_time is None else datetime64_to_tt2000(series.scalar_time)
                except TimeError as exc:
                    raise InputError(str(target), f"record {exc.index}", exc.expected, exc.shown) from None
            has_vec = any(c not in _SCALAR for c in codes)
            has_sca = any(c in _SCALAR for c in codes)
            for tname, tt, want in (("GeomagneticVectorTimes", vec_t, has_vec), ("GeomagneticScalarTimes", sca_t,
                                                                                  has_sca)):
                if want:
                    cdf.write_var({**_spec(tname, C.CDF_TIME_TT2000), **comp}, {"FIELDNAM": tname, "UNITS": "ns"},
                                  tt if spooled is not None else np.ascontiguousarray(tt, dtype=np.int64))
            for c in codes:
                if spooled is not None:
                    v = spooled[c]
                else:
                    v = np.asarray(series.elements[c], dtype=np.float64)
                    v = np.where(np.isnan(v), FILL, v)
                angle = c in ANGLE_ELEMENTS
                attrs = {"FIELDNAM": f"Geomagnetic Field Element {c}", "UNITS": "Degrees of arc" if angle else "nT",
                         "FILLVAL": [FILL, "CDF_DOUBLE"], "VALIDMIN": [-360.0 if angle else -79999.0, "CDF_DOUBLE"],
                         "VALIDMAX": [360.0 if angle else 79999.0, "CDF_DOUBLE"],
                         "DEPEND_0": "GeomagneticScalarTimes" if c in _SCALAR else "GeomagneticVectorTimes",
                         "DISPLAY_TYPE": "time_series", "LABLAXIS": c}
                cdf.write_var({**_spec(f"GeomagneticField{c}", C.CDF_DOUBLE), **comp}, attrs, v)
        finally:
            cdf.close()
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        guard.publish(tmp, target)
    except OSError as exc:
        _remove(tmp)
        raise InputError(str(target), None, "room to write the output", f"{exc.strerror or exc}") from None
    except BaseException:
        _remove(tmp)
        raise


class _Spooled:
    """The records of one variable spooled to a file (native byte order), for :func:`write_imagcdf`'s streamed
    data block: written a piece at a time, never whole in memory."""

    def __init__(self, fh: Any, dtype: Any, records: int) -> None:
        self.fh, self.dtype, self.records = fh, np.dtype(dtype), int(records)

    def pieces(self, rows: int = 1 << 16) -> Any:
        self.fh.seek(0)
        left = self.records
        while left > 0:
            m = min(rows, left)
            yield np.frombuffer(self.fh.read(m * self.dtype.itemsize), self.dtype)
            left -= m


_STREAMING: list[Any] = []


def _streaming_cdf_class() -> Any:
    """fluxcal's CDF writer class (:func:`fluxcal.io.cdfwriter.linking_cdf_class`) that also takes a
    :class:`_Spooled` variable: the same one data block (VVR) and index (VXR) that cdflib writes for an
    uncompressed array, its bytes converted a piece at a time by cdflib's own conversion."""
    if _STREAMING:
        return _STREAMING[0]
    import struct

    from fluxcal.io.cdfwriter import linking_cdf_class

    base = linking_cdf_class()

    class StreamingCDF(base):  # type: ignore[misc, valid-type]
        def _write_var_data_nonsparse(self, f: Any, zVar: bool, var: int, dataType: int, numElems: int,
                                      recVary: bool, compression: int, blockingfactor: int, indata: Any) -> int:
            if not isinstance(indata, _Spooled):
                return int(super()._write_var_data_nonsparse(f, zVar, var, dataType, numElems, recVary, compression,
                                                             blockingfactor, indata))
            if compression:  # pragma: no cover - the callers spool only uncompressed outputs
                raise ValueError("a spooled variable is written uncompressed")
            num_values = self._num_values(zVar, var)
            vdr_offset = (self.zvarsinfo if zVar else self.rvarsinfo)[var][1]
            recs = indata.records
            if recs == 0:
                return -1
            size = self._datatype_size(dataType, numElems) * num_values * recs
            f.seek(0, 2)
            offset = f.tell()
            f.write(struct.pack(">q", self.VVR_BASE_SIZE64 + size) + struct.pack(">i", self.VVR_))
            for piece in indata.pieces():
                f.write(self._numpy_to_bytes(dataType, num_values, numElems, piece)[1])
            vxr = self._write_vxr(f)
            self._use_vxrentry(f, vxr, 0, recs - 1, offset)
            self._update_vdr_vxrheadtail(f, vdr_offset, vxr)
            self._update_offset_value(f, vdr_offset + 24, 4, recs - 1)
            return recs - 1

    _STREAMING.append(StreamingCDF)
    return StreamingCDF


class ImagcdfBlocks:
    """An ImagCDF read in blocks of records (uncompressed, non-sparse variables read straight from their data
    blocks), for ``fluxcal apply`` in bounded memory.

    :meth:`open` gives None for a file this reader does not take (a compressed or sparse variable, scalar
    elements on other times than the vector's, or any fault of the layout): :func:`read_imagcdf` then reads
    it whole and words the refusal. Iterating gives :class:`GeomagSeries` of at most ``block_rows`` records,
    whose concatenation is the series :func:`read_imagcdf` returns; times are checked as it checks them (TT2000
    to UTC, strictly increasing, across blocks too) with the same messages.
    """

    def __init__(self, cdf: Any, src: str, block_rows: int, head: GeomagSeries, tname: str,
                 fills: dict[str, float | None], records: int) -> None:
        self._cdf, self.source, self.block_rows = cdf, src, max(1, int(block_rows))
        self.head, self._tname, self._fills, self.records = head, tname, fills, records

    @classmethod
    def open(cls, path: str | os.PathLike[str], block_rows: int) -> ImagcdfBlocks | None:
        """The block reader of ``path``, or None where :func:`read_imagcdf` must read it whole."""
        import cdflib

        src = str(Path(path))
        try:
            cdf = cdflib.CDF(src)
        except Exception:
            return None
        try:
            made = cls._layout(cdf, src, block_rows)
        except Exception:
            made = None
        if made is None:
            with contextlib.suppress(Exception):
                cdf.close()
        return made

    @classmethod
    def _layout(cls, cdf: Any, src: str, block_rows: int) -> ImagcdfBlocks | None:
        info = cdf.cdf_info()
        g = {k: _first(v) for k, v in cdf.globalattsget().items()}
        rec = str(g.get("ElementsRecorded", "") or "").strip().upper()
        if ("intermagnet" not in str(g.get("FormatDescription", "")).lower() or not rec
                or any(c not in _VALID_CODES for c in rec) or len(set(rec)) != len(rec) or cdf.cdfversion != 3):
            return None
        names = set(info.zVariables) | set(info.rVariables)
        tnames, fills = {}, {}
        for code in rec:
            name = f"GeomagneticField{code}"
            if name not in names:
                return None
            dep = _first(cdf.varattsget(name).get("DEPEND_0"))
            cands = [dep] if isinstance(dep, str) and dep else []
            cands += ["GeomagneticScalarTimes" if code in _SCALAR else "GeomagneticVectorTimes", "DataTimes"]
            tname = next((c for c in cands if c in names), None)
            if tname is None or cdf.varinq(tname).Data_Type_Description != "CDF_TIME_TT2000":
                return None
            tnames[code] = tname
            fill = _first(cdf.varattsget(name).get("FILLVAL"))
            try:
                fills[code] = float(fill) if fill is not None and np.isfinite(float(fill)) else None
            except (TypeError, ValueError):
                fills[code] = None
        vec = {tnames[c] for c in rec if c not in _SCALAR}
        sca = {tnames[c] for c in rec if c in _SCALAR}
        if len(vec) > 1 or len(sca) > 1:
            return None
        tname = tnames[rec[0]]  # the one whose faults read_imagcdf names first
        records = None
        for name in [*sorted(vec | sca), *(f"GeomagneticField{c}" for c in rec)]:
            vdr = cdf.vdr_info(name)
            if vdr.sparse != 0 or list(vdr.dim_sizes or []):
                return None
            n = int(vdr.max_rec) + 1
            if records is not None and n != records:
                return None
            records = n
            if not _plain_blocks(cdf, vdr):
                return None
        if not records:
            return None
        if len(vec | sca) > 1:
            first, second = sorted(vec | sca)
            if not _same_times(cdf, first, second, records, block_rows):
                return None  # scalar elements on times of their own
        head = GeomagSeries(time=np.empty(0, "datetime64[ns]"), elements={c: np.empty(0) for c in rec}, header=g,
                            comments=(), layout=tuple(rec), source=src, format="ImagCDF")
        return cls(cdf, src, block_rows, head, tname, fills, int(records or 0))

    def __iter__(self) -> Iterator[GeomagSeries]:
        from fluxcal.io.tt2000 import TimeError, tt2000_to_datetime64

        src, n = self.source, self.block_rows
        last: int | None = None
        for a in range(0, self.records, n):
            b = min(self.records, a + n)
            try:
                t = tt2000_to_datetime64(_read_records(self._cdf, self._tname, a, b, "int64"))
            except TimeError as exc:
                raise InputError(src, f"variable {self._tname!r}, record {a + exc.index}", exc.expected,
                                 exc.shown) from None
            ti = t.astype(np.int64)
            prev = np.concatenate([[last], ti[:-1]]) if last is not None else np.concatenate([[ti[0] - 1], ti[:-1]])
            bad = (ti <= prev) | np.isnat(t)
            if a == 0:
                bad[0] = False  # the first record has no predecessor (NaT first: reported at record 1 as whole)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise InputError(src, f"variable {self._tname!r}, record {a + i}", "strictly increasing times",
                                 str(t[i]))
            last = int(ti[-1])
            elements = {}
            for code in self.head.layout:
                v = _read_records(self._cdf, f"GeomagneticField{code}", a, b, "float64")
                fill = self._fills[code]
                if fill is not None:
                    v[v == fill] = np.nan
                v[~np.isfinite(v) | (np.abs(v) >= 88888.0)] = np.nan
                elements[code] = v
            yield self.head.with_elements(elements, self.head.layout, time=t)

    def close(self) -> None:
        """Close the CDF."""
        with contextlib.suppress(Exception):
            self._cdf.close()

    def __enter__(self) -> ImagcdfBlocks:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_CDF_DTYPES = {31: "f8", 33: "i8", 45: "f8", 22: "f8", 8: "i8"}


def _same_times(cdf: Any, a: str, b: str, records: int, block_rows: int) -> bool:
    """Whether two TT2000 variables of ``records`` records hold the same UTC times (False where one does
    not convert: :func:`read_imagcdf` then words that)."""
    from fluxcal.io.tt2000 import TimeError, tt2000_to_datetime64

    for lo in range(0, records, max(1, block_rows)):
        hi = min(records, lo + max(1, block_rows))
        try:
            ta = tt2000_to_datetime64(_read_records(cdf, a, lo, hi, "int64"))
            tb = tt2000_to_datetime64(_read_records(cdf, b, lo, hi, "int64"))
        except TimeError:
            return False
        if not np.array_equal(ta, tb):
            return False
    return True


def _plain_blocks(cdf: Any, vdr: Any) -> bool:
    """Whether a variable's records lie in plain (uncompressed) data blocks this reader seeks into."""
    if vdr.data_type not in _CDF_DTYPES:
        return False
    offs, _, _ = cdf._read_vxrs(vdr.head_vxr, vvr_offsets=[], vvr_start=[], vvr_end=[])
    f = cdf._f
    for o in offs:
        f.seek(int(o))
        head = f.read(12)
        if len(head) < 12 or int.from_bytes(head[8:12], "big") != 7:  # 7: a VVR (13 would be compressed)
            return False
    return True


def _read_records(cdf: Any, name: str, start: int, end: int, dtype: str) -> np.ndarray:
    """Records ``start .. end-1`` of a zero-dimensional variable in plain data blocks, as ``dtype`` (a copy)."""
    vdr = cdf.vdr_info(name)
    offs, st, en = cdf._read_vxrs(vdr.head_vxr, vvr_offsets=[], vvr_start=[], vvr_end=[])
    order = ">" if cdf._endian() == "big-endian" else "<"
    dt = np.dtype(order + _CDF_DTYPES[vdr.data_type])
    parts = []
    f = cdf._f
    for o, lo_rec, hi_rec in zip(offs, st, en, strict=True):
        lo, hi = max(int(lo_rec), start), min(int(hi_rec), end - 1)
        if lo > hi:
            continue
        f.seek(int(o) + 12 + (lo - int(lo_rec)) * dt.itemsize)
        nbytes = (hi - lo + 1) * dt.itemsize
        buf = f.read(nbytes)
        if len(buf) != nbytes:
            raise InputError(str(getattr(cdf, "file", "")), f"variable {name!r}", "a readable variable",
                             "a short data block")
        parts.append(np.frombuffer(buf, dt))
    arr = np.concatenate(parts) if parts else np.empty(0, dt)
    if arr.size != end - start:
        raise InputError(str(getattr(cdf, "file", "")), f"variable {name!r}", "a readable variable", "records missing")
    return arr.astype(dtype)


def _remove(tmp: str) -> None:
    from fluxcal.io import guard

    with contextlib.suppress(OSError):
        os.unlink(tmp)
    guard.forget_temporary(tmp)


def _attr(v: Any) -> Any:
    if isinstance(v, (bool, np.bool_)):
        return str(v)
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        return [np.int64(v), "CDF_TIME_TT2000"] if abs(int(v)) > 2**40 else [float(v), "CDF_DOUBLE"]
    if isinstance(v, (float, np.floating)):
        return [float(v), "CDF_DOUBLE"]
    if isinstance(v, np.datetime64):
        from fluxcal.io.tt2000 import datetime64_to_tt2000

        return [np.int64(datetime64_to_tt2000(np.array([v]))[0]), "CDF_TIME_TT2000"]
    return str(v)


def _spec(name: str, dtype: int) -> dict[str, Any]:
    return {"Variable": name, "Var_Type": "zVariable", "Data_Type": dtype, "Num_Elements": 1, "Rec_Vary": True,
            "Dim_Sizes": [], "Compress": 0, "Sparse": "no_sparse"}
