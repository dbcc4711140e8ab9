"""The I/O floor of ``fluxcal apply``: read the same input whole and write the same output variables once each.

Usage::

    .venv/bin/python benchmarks/io_floor.py [--durable] [--compress LEVEL] INPUT.(cdf|csv) OUT.(cdf|nc)
    .venv/bin/python benchmarks/io_floor.py [--durable] VARIO.(min|sec) OUT.(min|sec)     (IAGA-2002)
    .venv/bin/python benchmarks/io_floor.py [--durable] [--compress LEVEL] VARIO.cdf OUT.cdf  (ImagCDF)

No calibration: the input is read in one go (cdflib ``varget`` of every variable, or pyarrow's
multithreaded ``pyarrow.csv.read_csv`` with typed columns, ISO times parsed by Arrow, the values taken
from Arrow's buffers: the fastest CSV reader at hand, and the one ``apply`` streams with; pandas'
``read_csv`` and ``to_datetime``, with pandas' 0.3 s import, made a floor ``apply`` now beats), the output arrays of
the right shapes and types are made from it with one cheap operation each, and each is written
with one call, with no attributes:

* an L0 CDF or CSV -> the record-varying variables of fluxcal's L1 CDF, :data:`L1_VARIABLES`
  (``Epoch``, the (N, 3) doubles ``B_sensor``, ``B_sc``, their four float32 sigmas, ``quality`` UINT2,
  ``range`` INT1, ``calibration_set`` INT2), one cdflib ``write_var`` each, gzip level
  :data:`DEFAULT_COMPRESSION` as ``apply`` writes by default (``--compress LEVEL`` for another, 0 none),
  deflated by the same library as ``apply``'s writer (ISA-L at levels 1-3 when installed); a compressed
  input is inflated by the same library as ``apply``'s readers (ISA-L when installed);
* an IMAP MAG L1A CDF (``epoch``, ``vectors`` (N, 4), ``compression_flags``) -> the same without the
  spacecraft-frame block (:data:`SC_KEYS`: IMAP has no spacecraft frame, fluxcal leaves it out) and
  without ``B_sensor`` (fluxcal stores it once, as IMAP's ``vectors[:, :3]``), plus IMAP's L1B variables,
  :data:`IMAP_VARIABLES`, but ``epoch`` not written a second time (fluxcal's ``epoch`` shares ``Epoch``'s
  blocks, :data:`SHARED`);
* ``OUT.nc`` -> the variables of fluxcal's NetCDF writer (:data:`NC_VARIABLES`, h5netcdf, chunks of
  8192 records as fluxcal's), one slice assignment each;
* an IAGA-2002 file (observatory data, ``fluxcal apply VARIO --calibration ADJUSTED.json``) -> IAGA-2002:
  the header copied, the data rows read as the fixed 71-byte rows INTERMAGNET and fluxcal write
  (numpy, no Python loop per row: :func:`read_iaga`), one multiply-add per element (missing kept
  missing), the rows written back with their time columns and the values in ``%10.2f`` (99999.00
  when missing), the same bytes per record as fluxcal's output (:func:`write_iaga`);
* an ImagCDF (``GeomagneticVectorTimes``) -> ImagCDF: cdflib ``varget`` of the times and every
  ``GeomagneticField<E>``, one multiply-add per element, and the variables fluxcal's ImagCDF writer
  writes for an adjusted HEZF input (:data:`IMAGCDF_RENAME`: H, E, Z -> X, Y, Z; F kept), both time
  variables included, uncompressed as fluxcal's default, NaN as the fill value 99999.0, without
  the attributes (:func:`write_imagcdf`).

``--durable``: the output is written to a temporary file beside ``OUT``, fsynced, renamed into place
and its folder fsynced, as ``fluxcal apply`` publishes every output (``fluxcal.io.atomic``/``guard``);
without it the output stays in the page cache (the page-cache floor, the lower of the two).

It imports numpy, pyarrow (CSV only), cdflib and h5netcdf (NetCDF only), nothing of fluxcal.
``--compress LEVEL`` applies to the CDF outputs (an ImagCDF: none unless given, as ``apply``'s).
``benchmarks/readme_table.py`` and ``benchmarks/bench_io.py`` run it alternately with
``fluxcal apply`` on the same file and report the ratios.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

#: The record-varying variables of fluxcal's L1 CDF: (chunk key, CDF name, dtype, values per record).
#: A copy of ``fluxcal.pipeline.writers.CDFWriter._VARS`` (``tests/unit/test_benchmarks.py`` checks
#: they agree, and the three constants below): the floor must not import fluxcal's pipeline, whose
#: import is fluxcal's cost.
L1_VARIABLES = (("epoch", "Epoch", "<i8", 1), ("b_sensor", "B_sensor", "<f8", 3), ("b_sc", "B_sc", "<f8", 3),
                ("sigma_sensor", "B_sensor_sigma", "<f4", 3), ("sigma_sc", "B_sc_sigma", "<f4", 3),
                ("quality", "quality", "<u2", 1), ("range", "range", "<i1", 1),
                ("sigma_total_sensor", "B_sensor_sigma_total", "<f4", 3),
                ("sigma_total_sc", "B_sc_sigma_total", "<f4", 3), ("set_index", "calibration_set", "<i2", 1))
#: ``apply``'s default gzip level of an L1 CDF (``fluxcal.pipeline.writers.DEFAULT_COMPRESSION``)
DEFAULT_COMPRESSION = 1
#: the spacecraft-frame block, not in an IMAP L1B (``fluxcal.pipeline.writers.SC_KEYS``)
SC_KEYS = ("b_sc", "sigma_sc", "sigma_total_sc")
#: variables whose blocks are another's in fluxcal's file (``CDFWriter._SHARED``): not written again
SHARED = (("imap_epoch", "epoch"),)
#: IMAP's L1B variables that fluxcal's CDF writer adds for IMAP MAG L1A input (a copy of
#: ``CDFWriter._IMAP_VARS``, checked by the same test).
IMAP_VARIABLES = (("imap_epoch", "epoch", "<i8", 1), ("imap_vectors", "vectors", "<f8", 4),
                  ("imap_compression_flags", "compression_flags", "<i1", 2))
#: The record-varying variables of fluxcal's NetCDF writer: (name, dtype, values per record).
NC_VARIABLES = (("time", "<i8", 1), ("epoch_tt2000", "<i8", 1), ("b_sensor", "<f8", 3), ("b_sc", "<f8", 3),
                ("sigma_sensor", "<f4", 3), ("sigma_sc", "<f4", 3), ("sigma_total_sensor", "<f4", 3),
                ("sigma_total_sc", "<f4", 3),
                ("quality", "<u2", 1), ("range", "<i1", 1), ("calibration_set", "<i2", 1))


def read_l0(path: Path) -> dict[str, np.ndarray]:
    """The input's columns: ``tt2000`` (int64), ``digits`` (N, 3), ``range`` (and IMAP's ``flags`` (N, 2))."""
    if path.suffix.lower() == ".cdf":
        import cdflib

        _inflate_as_apply()
        cdf = cdflib.CDF(str(path))
        if "vectors" in cdf.cdf_info().zVariables:  # IMAP MAG L1A
            v = np.asarray(cdf.varget("vectors"))
            return {"tt2000": np.asarray(cdf.varget("epoch"), np.int64), "digits": v[:, :3], "range": v[:, 3],
                    "flags": np.asarray(cdf.varget("compression_flags"))}
        return {"tt2000": np.asarray(cdf.varget("Epoch"), np.int64), "digits": np.asarray(cdf.varget("digits")),
                "range": np.asarray(cdf.varget("range")), "temperature_C": np.asarray(cdf.varget("temperature_C"))}
    import pyarrow as pa
    import pyarrow.csv as pcsv

    with open(path, encoding="utf-8") as fh:
        fh.readline()
        zoned = fh.readline().split(",", 1)[0].strip().endswith("Z")
    types = {c: pa.float64() for c in ("range", "mx", "my", "mz", "temperature_C")}
    types["time"] = pa.timestamp("ns", tz="UTC") if zoned else pa.timestamp("ns")
    tab = pcsv.read_csv(path, convert_options=pcsv.ConvertOptions(column_types=types))

    def col(name: str, dtype: Any) -> np.ndarray:  # the values from Arrow's buffer (to_numpy imports pandas)
        a = tab.column(name).combine_chunks()
        return np.frombuffer(a.buffers()[1], dtype, len(a), a.offset * np.dtype(dtype).itemsize)

    return {"tt2000": col("time", np.int64), "digits": np.stack([col(c, np.float64) for c in ("mx", "my", "mz")], 1),
            "range": col("range", np.float64), "temperature_C": col("temperature_C", np.float64)}


def write_l1(path: Path, l0: dict[str, np.ndarray], durable: bool = False,
             compression: int = DEFAULT_COMPRESSION) -> None:
    """Every record-varying variable fluxcal writes for this input, one call each (``.cdf`` or ``.nc``).

    ``durable``: through a temporary file that is fsynced, renamed to ``path`` and its folder fsynced.
    ``compression``: the CDF's gzip level (fluxcal's default; 0 none; NetCDF: not compressed, as fluxcal's).
    """
    tmp = _temporary(path, durable)
    if path.suffix.lower() == ".nc":
        _write_nc(tmp, l0)
    else:
        _write_cdf(tmp, l0, compression)
    if durable:
        _publish(tmp, path)


def _temporary(path: Path, durable: bool) -> Path:
    """Where an output is written first: beside ``path`` when durable, else ``path`` itself."""
    tmp = path.with_name(f".{path.name}.floor{path.suffix}") if durable else path
    tmp.unlink(missing_ok=True)
    return tmp


def _publish(tmp: Path, path: Path) -> None:
    """fsync ``tmp``, rename it to ``path`` and fsync the folder (as ``fluxcal apply`` publishes)."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _values(l0: dict[str, np.ndarray], k: int, dt: str, nval: int) -> np.ndarray:
    """The ``k``-th output variable: times, one cheap operation on the counts (like a calibration's
    output), the range, or zeros."""
    n = l0["digits"].shape[0]
    if dt == "<i8":
        return l0["tt2000"]
    if dt == "<f8":
        d = l0["digits"].astype(np.float64) * (0.1 + k)
        return np.concatenate([d, l0["range"][:, None].astype(np.float64)], axis=1) if nval == 4 else d
    if dt == "<f4":  # a sigma: one value per range and component (as a calibration's, constant in a range)
        r = np.nan_to_num(l0["range"]).astype(np.float32)
        return (0.01 * (1.0 + r[:, None]) * np.float32(0.1 + k) * np.ones(3, np.float32)).astype(np.float32)
    if dt == "<i1" and nval == 1:
        return np.nan_to_num(l0["range"]).astype(np.int8)
    if dt == "<i1":
        return np.asarray(l0["flags"], np.int8)
    return np.zeros((n, nval) if nval > 1 else n, np.dtype(dt))


def _inflate_as_apply() -> None:
    """cdflib inflates compressed input blocks with ISA-L when it is installed, as ``apply``'s readers have it
    do (``fluxcal.pipeline.readers.use_fast_inflate``; not imported: the floor imports nothing of fluxcal)."""
    import cdflib.cdfread as cdfread

    if getattr(cdfread.gzip_inflate, "__module__", "") != "gzip":  # libdeflate: apply keeps it too
        return
    try:
        from isal import igzip
    except ImportError:
        return
    cdfread.gzip_inflate = igzip.decompress


def _isal_gzip(data: bytes, level: int) -> bytes:
    """gzip ``data`` with ISA-L at ``level`` (1-3), as fluxcal's CDF writer deflates its default level."""
    from isal import isal_zlib

    co = isal_zlib.compressobj(level, isal_zlib.DEFLATED, 31)
    return co.compress(data) + co.flush()


def _write_cdf(path: Path, l0: dict[str, np.ndarray], compression: int = DEFAULT_COMPRESSION) -> None:
    import cdflib

    own = cdflib.cdfwrite.gzip_deflate  # cdflib's deflater: libdeflate or the gzip module
    if compression in (1, 2, 3):  # the deflater fluxcal's writer uses at these levels, when installed
        try:
            import isal  # noqa: F401
        except ImportError:
            pass
        else:
            cdflib.cdfwrite.gzip_deflate = _isal_gzip  # for this file only (restored below)
    try:
        _write_cdf_vars(path, l0, compression)
    finally:
        cdflib.cdfwrite.gzip_deflate = own


def _write_cdf_vars(path: Path, l0: dict[str, np.ndarray], compression: int) -> None:
    import cdflib

    imap = "flags" in l0
    shared = {k for k, _ in SHARED}
    variables = tuple(v for v in L1_VARIABLES if not (imap and v[0] in (*SC_KEYS, "b_sensor"))) + (
        tuple(v for v in IMAP_VARIABLES if v[0] not in shared) if imap else ())
    C = cdflib.cdfwrite.CDF
    types = {"<i8": C.CDF_TIME_TT2000, "<f8": C.CDF_DOUBLE, "<u2": C.CDF_UINT2, "<i1": C.CDF_INT1, "<i2": C.CDF_INT2,
             "<i4": C.CDF_INT4, "<u1": C.CDF_UINT1, "<u4": C.CDF_UINT4, "<f4": C.CDF_FLOAT}
    cdf = C(str(path), cdf_spec={"Majority": "Row_major", "Compressed": False}, delete=True)
    try:
        for k, (_key, name, dt, nval) in enumerate(variables):
            cdf.write_var({"Variable": name, "Var_Type": "zVariable", "Data_Type": types[dt], "Num_Elements": 1,
                           "Rec_Vary": True, "Dim_Sizes": [nval] if nval > 1 else [], "Compress": compression},
                          None, _values(l0, k, dt, nval))
    finally:
        cdf.close()


def _write_nc(path: Path, l0: dict[str, np.ndarray]) -> None:
    import h5netcdf

    n = l0["digits"].shape[0]
    with h5netcdf.File(path, "w") as f:
        f.dimensions = {"time": None, "component": 3}
        for name, dt, nval in NC_VARIABLES:
            dims, chunks = (("time", "component"), (8192, 3)) if nval == 3 else (("time",), (8192,))
            f.create_variable(name, dims, np.dtype(dt), chunks=chunks)
        f.resize_dimension("time", n)
        for k, (name, dt, nval) in enumerate(NC_VARIABLES):
            f.variables[name][...] = _values(l0, k, dt, nval)


# ------------------------------------------------------------------------------------- observatory data

#: Bytes of one IAGA-2002 data row: date, time, day of year (30), four ``%10.2f`` values (40), newline.
IAGA_ROW = 71
#: Values at or above this are IAGA-2002's missing markers (88888 not recorded, 99999 missing).
IAGA_MISSING_FROM = 88888.0
#: ImagCDF's fill value.
IMAGCDF_FILL = 99999.0
#: The elements an adjusted HEZ(F) variometer file gives (``fluxcal.observatory.apply.adjust``).
IMAGCDF_RENAME = {"H": "X", "E": "Y", "Z": "Z", "F": "F", "S": "S"}
_SCALAR = ("F", "S", "G")


def is_iaga(path: Path) -> bool:
    """Whether ``path`` starts with IAGA-2002's ``Format IAGA-2002`` header line."""
    with open(path, "rb") as fh:
        first = fh.read(80)
    return first.split(maxsplit=1)[:1] == [b"Format"] and b"IAGA-2002" in first.upper()


def is_imagcdf(path: Path) -> bool:
    """Whether ``path`` is a CDF with ImagCDF's ``GeomagneticVectorTimes``."""
    if path.suffix.lower() != ".cdf":
        return False
    import cdflib

    return "GeomagneticVectorTimes" in cdflib.CDF(str(path)).cdf_info().zVariables


def format_fixed(v: np.ndarray) -> np.ndarray:
    """``%10.2f`` of each value as an (N, 10) byte matrix (NaN -> ``99999.00``), vectorised.

    Parameters
    ----------
    v : ndarray, shape (N,), float64
        Values (nT), ``-1e6 < v < 1e7``, rounded to the cent with ``numpy.rint`` (ties to even; Python's
        ``%10.2f`` rounds the exact binary value: the two differ only for a value at a half cent).
    """
    v = np.where(np.isnan(v), 99999.0, v)
    cents = np.rint(np.abs(v) * 100.0).astype(np.int64)
    out = np.full((v.size, 10), 32, np.uint8)
    out[:, 7] = 46
    out[:, 9] = 48 + cents % 10
    out[:, 8] = 48 + (cents // 10) % 10
    x = cents // 100
    ndig = np.ones(v.size, np.int64)
    t = x // 10
    while t.any():
        ndig += t > 0
        t //= 10
    for j in range(6, -1, -1):  # integer digits right to left, blanks above the number's length
        out[:, j] = np.where(6 - j < ndig, 48 + x % 10, 32)
        x //= 10
    neg = np.flatnonzero(np.signbit(v) & (ndig < 7))
    out[neg, 6 - ndig[neg]] = 45
    return out


def parse_fixed(field: np.ndarray) -> np.ndarray:
    """The values of an (N, 10) byte matrix of ``%10.2f`` fields (blanks, sign, digits, point at column 7)."""
    digit = (field >= 48) & (field <= 57)
    d = np.where(digit, field.astype(np.int64) - 48, 0)
    place = np.array([10 ** 8, 10 ** 7, 10 ** 6, 10 ** 5, 10 ** 4, 10 ** 3, 10 ** 2, 0, 10, 1], np.int64)
    cents = d @ place
    sign = np.where((field == 45).any(axis=1), -1.0, 1.0)
    return sign * cents / 100.0


def read_iaga(path: Path) -> dict:
    """An IAGA-2002 file's header bytes, its element codes and the data rows as an (N, 71) byte matrix,
    with the values parsed (``values``: (N, 4) float64, NaN where missing).

    Raises
    ------
    ValueError
        Rows not of the fixed 71-byte layout (the floor reads only that; fluxcal reads any spacing).
    """
    raw = path.read_bytes()
    col = raw.find(b"\nDATE ")
    end = raw.find(b"\n", col + 1) + 1
    if col < 0 or end <= 0:
        raise ValueError(f"{path}: no column line 'DATE TIME DOY ...'")
    header, body = raw[:end], raw[end:]
    if len(body) % IAGA_ROW:
        raise ValueError(f"{path}: data rows of {IAGA_ROW} bytes expected, {len(body)} bytes of rows found")
    rows = np.frombuffer(body, np.uint8).reshape(-1, IAGA_ROW)
    if rows.size and not (rows[:, -1] == 10).all():
        raise ValueError(f"{path}: data rows of {IAGA_ROW} bytes expected, another layout found")
    values = parse_fixed(rows[:, 30:70].reshape(-1, 10)).reshape(-1, 4)
    values[values >= IAGA_MISSING_FROM] = np.nan
    names = header[col + 1:end].split()[3:]
    station = next((ln.split()[2] for ln in header.split(b"\n") if ln.split()[:2] == [b"IAGA", b"CODE"]), b"")
    codes = [n[len(station):].decode() if station and n.upper().startswith(station.upper()) else "NUL"
             for n in names[:4]]
    return {"header": header, "rows": rows, "values": values, "codes": codes}


def write_iaga(path: Path, data: dict, durable: bool = False) -> None:
    """The header as read, then each row: its time columns and one multiply-add of each value (``%10.2f``,
    missing kept missing), 71 bytes a record as fluxcal writes it; ``durable`` as :func:`write_l1`."""
    rows = data["rows"]
    out = np.empty_like(rows)
    out[:, :30] = rows[:, :30]
    out[:, 70] = 10
    for j in range(4):
        out[:, 30 + 10 * j:40 + 10 * j] = format_fixed(data["values"][:, j] * (1.0 + 1e-4 * j) + 0.5 * j)
    tmp = _temporary(path, durable)
    with open(tmp, "wb") as fh:
        fh.write(data["header"])
        fh.write(out.tobytes())
    if durable:
        _publish(tmp, path)


def read_imagcdf(path: Path) -> dict[str, np.ndarray]:
    """An ImagCDF's times (``vector_times``, ``scalar_times``: TT2000 int64) and every ``GeomagneticField<E>``
    (by element code, float64 with the fill value as NaN), cdflib ``varget`` each."""
    import cdflib

    _inflate_as_apply()
    cdf = cdflib.CDF(str(path))
    names = cdf.cdf_info().zVariables
    out: dict[str, np.ndarray] = {"vector_times": np.asarray(cdf.varget("GeomagneticVectorTimes"), np.int64)}
    if "GeomagneticScalarTimes" in names:
        out["scalar_times"] = np.asarray(cdf.varget("GeomagneticScalarTimes"), np.int64)
    for name in names:
        if name.startswith("GeomagneticField"):
            v = np.asarray(cdf.varget(name), np.float64)
            out[name[len("GeomagneticField"):]] = np.where(v >= IMAGCDF_FILL, np.nan, v)
    return out


def write_imagcdf(path: Path, data: dict[str, np.ndarray], durable: bool = False, compression: int = 0) -> None:
    """The variables fluxcal's ImagCDF writer writes for the adjusted series: both time variables (the
    scalar times are the vector times when the input has none, as fluxcal writes them) and each element
    renamed by :data:`IMAGCDF_RENAME` after one multiply-add, NaN as the fill value; no attributes."""
    import cdflib

    C = cdflib.cdfwrite.CDF
    codes = [c for c in data if c not in ("vector_times", "scalar_times")]
    tmp = _temporary(path, durable)
    cdf = C(str(tmp), cdf_spec={"Majority": "Row_major", "Compressed": False, "Checksum": False, "rDim_sizes": []},
            delete=True)

    def spec(name: str, dtype: int) -> dict:
        return {"Variable": name, "Var_Type": "zVariable", "Data_Type": dtype, "Num_Elements": 1, "Rec_Vary": True,
                "Dim_Sizes": [], "Compress": compression, "Sparse": "no_sparse"}

    try:
        vec = data["vector_times"]
        cdf.write_var(spec("GeomagneticVectorTimes", C.CDF_TIME_TT2000), None, vec)
        if any(c in _SCALAR for c in codes):
            cdf.write_var(spec("GeomagneticScalarTimes", C.CDF_TIME_TT2000), None, data.get("scalar_times", vec))
        for j, c in enumerate(codes):
            v = data[c] * (1.0 + 1e-4 * j) + 0.5 * j
            cdf.write_var(spec(f"GeomagneticField{IMAGCDF_RENAME.get(c, c)}", C.CDF_DOUBLE), None,
                          np.where(np.isnan(v), IMAGCDF_FILL, v))
    finally:
        cdf.close()
    if durable:
        _publish(tmp, path)


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    durable = "--durable" in args
    args = [a for a in args if a != "--durable"]
    level = None
    if "--compress" in args:
        i = args.index("--compress")
        try:
            level = int(args[i + 1])
        except (IndexError, ValueError):
            print(__doc__, file=sys.stderr)
            return 2
        del args[i:i + 2]
    if len(args) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    src, out = Path(args[0]), Path(args[1])
    if is_iaga(src):
        try:
            data = read_iaga(src)
        except ValueError as exc:
            print(exc, file=sys.stderr)
            return 2
        write_iaga(out, data, durable=durable)
    elif is_imagcdf(src):
        write_imagcdf(out, read_imagcdf(src), durable=durable, compression=level or 0)
    else:
        write_l1(out, read_l0(src), durable=durable, compression=DEFAULT_COMPRESSION if level is None else level)
    return 0


if __name__ == "__main__":
    sys.exit(main())
