"""Geomagnetic observatory time series: the record both INTERMAGNET formats read into, and the dispatch.

:class:`GeomagSeries` is what :func:`fluxcal.io.iaga2002.read_iaga2002` and
:func:`fluxcal.io.imagcdf.read_imagcdf` return and what their writers take. :func:`sniff` tells the
two formats apart by content (the IAGA-2002 header's ``Format`` line, ImagCDF's ``FormatDescription``
global attribute), never only by the file's extension; :func:`read_geomag` and :func:`write_geomag`
dispatch on it. The reader interface (path in, :class:`GeomagSeries` out) is the one a shared file
driver can plug in.

Units and frames, for every element: field components and intensities in nT; the angles D
(declination, east of north, positive east) and I (inclination, positive downward) in **degrees**
(IAGA-2002 stores minutes of arc: the reader divides by 60 and the writer multiplies back). Element
codes follow INTERMAGNET: X geographic north, Y geographic east, Z vertical down; H horizontal
intensity (for a variometer: its magnetic-north-ish ordinate), E the east ordinate; F total intensity
from the scalar instrument (S: the same, independent), G = ΔF; missing samples are NaN.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal.errors import InputError

__all__ = ["ANGLE_ELEMENTS", "GeomagSeries", "describe_geomag", "read_geomag", "sniff", "write_geomag"]

#: Elements that are angles (degrees in a :class:`GeomagSeries`; minutes of arc in IAGA-2002).
ANGLE_ELEMENTS = frozenset({"D", "I"})


@dataclass(frozen=True)
class GeomagSeries:
    """One observatory time series, as INTERMAGNET files hold it.

    Attributes
    ----------
    time : ndarray, shape (N,), datetime64[ns]
        UTC sample times (the start of each sample period), strictly increasing.
    elements : dict of str to ndarray, shape (N,), float64
        Element code (``"H"``, ``"E"``, ``"Z"``, ``"F"``, ``"X"``, ``"Y"``, ``"D"``, ``"I"``,
        ``"G"``, ``"S"``) to its samples; nT, D and I in degrees; NaN where the file marks a sample
        missing (IAGA-2002 99999/88888, ImagCDF ``FILLVAL``).
    header : dict
        The file's own metadata, kept verbatim: IAGA-2002 header lines (key as written, e.g.
        ``"IAGA CODE"``, to the value string); ImagCDF global attributes (name to value).
    comments : tuple of str
        IAGA-2002 comment lines (the text after ``#``, without the closing bar); empty for ImagCDF.
    layout : tuple of str
        The element codes in file order, ``"NUL"`` for an unused IAGA-2002 column (written back as
        missing values).
    source : str
        The file read (empty for a series made in memory).
    format : {"IAGA-2002", "ImagCDF"}
        The format it was read from.
    scalar_time : ndarray, shape (M,), datetime64[ns], or None
        ImagCDF only: the times of the scalar elements (F, S, G) when they differ from ``time``
        (their arrays then have length M).
    """

    time: np.ndarray
    elements: dict[str, np.ndarray]
    header: dict[str, Any] = field(default_factory=dict)
    comments: tuple[str, ...] = ()
    layout: tuple[str, ...] = ()
    source: str = ""
    format: str = "IAGA-2002"
    scalar_time: np.ndarray | None = None

    def header_value(self, *keys: str) -> Any:
        """The first header entry among ``keys`` (matched without regard to case or spaces), or None."""
        norm = {k.replace(" ", "").lower(): v for k, v in self.header.items()}
        for k in keys:
            v = norm.get(k.replace(" ", "").lower())
            if v is not None:
                return v
        return None

    @property
    def station(self) -> str:
        """The IAGA code of the observatory (``""`` when the file names none)."""
        return str(self.header_value("IAGA Code", "IagaCode") or "").strip()

    @property
    def interval_s(self) -> float | None:
        """The median sample interval in seconds (None for fewer than two samples)."""
        if self.time.shape[0] < 2:
            return None
        return float(np.median(np.diff(self.time.astype(np.int64)))) / 1e9

    def missing(self) -> dict[str, int]:
        """Missing (NaN) samples per element."""
        return {k: int(np.isnan(v).sum()) for k, v in self.elements.items()}

    def to_dataset(self) -> Any:
        """The series as an :class:`xarray.Dataset` (the shape of a pipeline stage's input).

        Coordinate ``time`` (UTC, datetime64[ns]); one variable per element with ``units`` nT or degrees
        (D, I); the scalar elements on their own coordinate ``scalar_time`` when they have other times;
        attributes: ``format``, ``station``, ``layout`` (comma-joined), the header entries (as strings,
        prefixed ``header:``) and ``comments`` (newline-joined).
        """
        import xarray as xr

        data = {}
        for code, v in self.elements.items():
            scalar = self.scalar_time is not None and code in ("F", "S", "G")
            dim = "scalar_time" if scalar else "time"
            data[code] = xr.Variable(dim, np.asarray(v, dtype=np.float64),
                                     {"units": "degrees" if code in ANGLE_ELEMENTS else "nT"})
        coords = {"time": self.time}
        if self.scalar_time is not None:
            coords["scalar_time"] = self.scalar_time
        attrs = {"format": self.format, "station": self.station, "layout": ",".join(self.layout),
                 "comments": "\n".join(self.comments), **{f"header:{k}": str(v) for k, v in self.header.items()}}
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def with_elements(self, elements: dict[str, np.ndarray], layout: tuple[str, ...] | None = None,
                      **changes: Any) -> GeomagSeries:
        """A copy with other elements (and layout, header, comments ...); this series is unchanged."""
        return replace(self, elements=dict(elements), layout=tuple(layout if layout is not None else elements),
                       **changes)


def sniff(path: str | os.PathLike[str]) -> str | None:
    """The INTERMAGNET format of a file by its content: ``"IAGA-2002"``, ``"ImagCDF"`` or None
    (:func:`fluxcal.io.inspect.geomag_format`, which needs none of this module's imports)."""
    from fluxcal.io.inspect import geomag_format

    return geomag_format(path)


def read_geomag(path: str | os.PathLike[str]) -> GeomagSeries:
    """Read an IAGA-2002 or ImagCDF file (chosen by :func:`sniff`).

    Raises
    ------
    InputError
        Neither format, or a file that breaks its format (see the readers).
    """
    kind = sniff(path)
    if kind == "IAGA-2002":
        from fluxcal.io.iaga2002 import read_iaga2002

        return read_iaga2002(path)
    if kind == "ImagCDF":
        from fluxcal.io.imagcdf import read_imagcdf

        return read_imagcdf(path)
    if not Path(path).exists():
        raise InputError(str(path), None, "an existing IAGA-2002 or ImagCDF file", "no such file")
    raise InputError(str(path), "line 1", "an IAGA-2002 file (first line 'Format IAGA-2002') or an ImagCDF "
                     "(FormatDescription 'INTERMAGNET CDF Format')", "neither")


def output_format(path: str | os.PathLike[str], option: str = "--out") -> str:
    """The format an output name asks for: ``.cdf`` is ImagCDF; ``.min``, ``.sec``, ``.hor``, ``.day``, ``.txt``,
    ``.iaga`` are IAGA-2002."""
    suffix = Path(path).suffix.lower()
    if suffix == ".cdf":
        return "ImagCDF"
    if suffix in (".min", ".sec", ".hor", ".day", ".txt", ".iaga"):
        return "IAGA-2002"
    raise InputError(option, None, "an output name ending in .min or .sec (IAGA-2002) or .cdf (ImagCDF)",
                     repr(str(path)))


def write_geomag(path: str | os.PathLike[str], series: GeomagSeries, compression: int | None = None) -> None:
    """Write ``series`` in the format its name asks for (:func:`output_format`), atomically."""
    if output_format(path) == "ImagCDF":
        from fluxcal.io.imagcdf import write_imagcdf

        write_imagcdf(path, series, compression=compression)
        return
    if compression:
        raise InputError("--compress", None, "no --compress for an IAGA-2002 (text) output", repr(compression))
    from fluxcal.io.iaga2002 import write_iaga2002

    write_iaga2002(path, series)


def describe_geomag(path: str | os.PathLike[str]) -> dict[str, Any]:
    """``fluxcal info`` of an IAGA-2002 or ImagCDF file: station, elements, interval, span, missing counts.

    Returns
    -------
    dict
        ``kind``, ``station``, ``elements`` (file order, NUL columns included), ``records``,
        ``interval_s`` (median), ``time_span`` (ISO UTC), ``missing`` (per element), ``data_type``
        (IAGA-2002 ``Data Type`` / ImagCDF ``PublicationLevel``), ``header`` (as strings).
    """
    s = read_geomag(path)
    span = None
    if s.time.shape[0]:
        span = [str(np.datetime_as_string(s.time[0], unit="ms")) + "Z",
                str(np.datetime_as_string(s.time[-1], unit="ms")) + "Z"]
    dtype = s.header_value("Data Type") if s.format == "IAGA-2002" else s.header_value("PublicationLevel")
    out: dict[str, Any] = {"kind": f"{s.format} observatory data", "station": s.station, "elements": list(s.layout),
                           "records": int(s.time.shape[0]), "interval_s": s.interval_s, "time_span": span,
                           "missing": s.missing(), "data_type": None if dtype is None else str(dtype),
                           "header": {k: str(v) for k, v in s.header.items()}}
    if s.scalar_time is not None:
        out["scalar_records"] = int(s.scalar_time.shape[0])
    return out
