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
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal.errors import InputError
from fluxcal.io.geomag import ANGLE_ELEMENTS, GeomagSeries

__all__ = ["FILL", "read_imagcdf", "write_imagcdf"]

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


def write_imagcdf(path: str | os.PathLike[str], series: GeomagSeries, compression: int | None = None) -> None:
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
    from fluxcal.io.cdfwriter import linking_cdf_class

    C = cdflib.cdfwrite.CDF
    try:
        spec = {"Majority": "Row_major", "Compressed": False, "Checksum": False, "rDim_sizes": []}
        cdf = linking_cdf_class()(tmp, cdf_spec=spec, delete=True)
        try:
            g = imagcdf_header(series)
            cdf.write_globalattrs({k: {0: _attr(v)} for k, v in g.items() if str(v).strip()})
            comp = {"Compress": int(compression)} if compression else {}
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
                    cdf.write_var({**_spec(tname, C.CDF_TIME_TT2000), **comp},
                                  {"FIELDNAM": tname, "UNITS": "ns"}, np.ascontiguousarray(tt, dtype=np.int64))
            for c in codes:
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
