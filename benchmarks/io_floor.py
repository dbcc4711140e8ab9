"""The I/O floor of ``fluxcal apply``: read the same input whole and write the same output variables once each.

Usage::

    .venv/bin/python benchmarks/io_floor.py [--durable] [--compress LEVEL] INPUT.(cdf|csv) OUT.(cdf|nc)

No calibration: the input is read in one go (cdflib ``varget`` of every variable, or
``pandas.read_csv`` with typed columns and vectorised ISO time parsing), the output arrays of
the right shapes and types are made from it with one cheap operation each, and each is written
with one call, with no attributes:

* an L0 CDF or CSV -> the record-varying variables of fluxcal's L1 CDF, :data:`L1_VARIABLES`
  (``Epoch``, the (N, 3) doubles ``B_sensor``, ``B_sc``, their four float32 sigmas, ``quality`` UINT2,
  ``range`` INT1, ``calibration_set`` INT2), one cdflib ``write_var`` each, gzip level
  :data:`DEFAULT_COMPRESSION` as ``apply`` writes by default (``--compress LEVEL`` for another, 0 none),
  deflated by the same library as ``apply``'s writer (ISA-L at levels 1-3 when installed);
* an IMAP MAG L1A CDF (``epoch``, ``vectors`` (N, 4), ``compression_flags``) -> the same without the
  spacecraft-frame block (:data:`SC_KEYS`: IMAP has no spacecraft frame, fluxcal leaves it out) and
  without ``B_sensor`` (fluxcal stores it once, as IMAP's ``vectors[:, :3]``), plus IMAP's L1B variables,
  :data:`IMAP_VARIABLES`, but ``epoch`` not written a second time (fluxcal's ``epoch`` shares ``Epoch``'s
  blocks, :data:`SHARED`);
* ``OUT.nc`` -> the variables of fluxcal's NetCDF writer (:data:`NC_VARIABLES`, h5netcdf, chunks of
  8192 records as fluxcal's), one slice assignment each.

``--durable``: the output is written to a temporary file beside ``OUT``, fsynced, renamed into place
and its folder fsynced, as ``fluxcal apply`` publishes every output (``fluxcal.io.atomic``/``guard``);
without it the output stays in the page cache (the page-cache floor, the lower of the two).

It imports numpy, pandas (CSV only), cdflib and h5netcdf (NetCDF only), nothing of fluxcal.
``benchmarks/readme_table.py`` and ``benchmarks/bench_io.py`` run it alternately with
``fluxcal apply`` on the same file and report the ratios.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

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
NC_VARIABLES = (("time", "<i8", 1), ("b_sensor", "<f8", 3), ("b_sc", "<f8", 3), ("sigma_sensor", "<f8", 3),
                ("sigma_sc", "<f8", 3), ("sigma_total_sensor", "<f8", 3), ("sigma_total_sc", "<f8", 3),
                ("quality", "<u2", 1), ("range", "<i1", 1), ("calibration_set", "<i2", 1))


def read_l0(path: Path) -> dict[str, np.ndarray]:
    """The input's columns: ``tt2000`` (int64), ``digits`` (N, 3), ``range`` (and IMAP's ``flags`` (N, 2))."""
    if path.suffix.lower() == ".cdf":
        import cdflib

        cdf = cdflib.CDF(str(path))
        if "vectors" in cdf.cdf_info().zVariables:  # IMAP MAG L1A
            v = np.asarray(cdf.varget("vectors"))
            return {"tt2000": np.asarray(cdf.varget("epoch"), np.int64), "digits": v[:, :3], "range": v[:, 3],
                    "flags": np.asarray(cdf.varget("compression_flags"))}
        return {"tt2000": np.asarray(cdf.varget("Epoch"), np.int64), "digits": np.asarray(cdf.varget("digits")),
                "range": np.asarray(cdf.varget("range")), "temperature_C": np.asarray(cdf.varget("temperature_C"))}
    import pandas as pd

    df = pd.read_csv(path, dtype={"range": np.float64, "mx": np.float64, "my": np.float64, "mz": np.float64,
                                  "temperature_C": np.float64}, engine="c")
    t = pd.to_datetime(df["time"], format="ISO8601", utc=True).dt.as_unit("ns").astype("int64").to_numpy()
    return {"tt2000": t, "digits": df[["mx", "my", "mz"]].to_numpy(), "range": df["range"].to_numpy(),
            "temperature_C": df["temperature_C"].to_numpy()}


def write_l1(path: Path, l0: dict[str, np.ndarray], durable: bool = False,
             compression: int = DEFAULT_COMPRESSION) -> None:
    """Every record-varying variable fluxcal writes for this input, one call each (``.cdf`` or ``.nc``).

    ``durable``: through a temporary file that is fsynced, renamed to ``path`` and its folder fsynced.
    ``compression``: the CDF's gzip level (fluxcal's default; 0 none; NetCDF: not compressed, as fluxcal's).
    """
    tmp = path.with_name(f".{path.name}.floor{path.suffix}") if durable else path
    tmp.unlink(missing_ok=True)
    if path.suffix.lower() == ".nc":
        _write_nc(tmp, l0)
    else:
        _write_cdf(tmp, l0, compression)
    if durable:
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


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    durable = "--durable" in args
    args = [a for a in args if a != "--durable"]
    level = DEFAULT_COMPRESSION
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
    write_l1(Path(args[1]), read_l0(Path(args[0])), durable=durable, compression=level)
    return 0


if __name__ == "__main__":
    sys.exit(main())
