"""Streaming, atomic writers of L1 data: CSV, ISTP CDF and NetCDF.

Every writer writes to a temporary file beside the target (``.NAME.<pid>.part...``) and
renames it into place only in :meth:`L1Writer.close`; :meth:`L1Writer.abort` (or a
crash) leaves the target untouched.  A rerun after a kill removes the stale temporary
files of dead processes and writes the complete result.

L1 content per record: ``time``, ``b_sensor`` (3, nT, orthogonal sensor-mirror frame),
``b_sc`` (3, nT, spacecraft frame), ``sigma_sensor``/``sigma_sc`` (3, nT, one standard
deviation), ``quality`` (uint16 bit mask, :mod:`fluxcal.pipeline.quality`), ``range``.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal import __version__
from fluxcal.errors import InputError
from fluxcal.pipeline._time import datetime64_to_tt2000
from fluxcal.pipeline.quality import BITS

__all__ = ["CDFWriter", "CSVWriter", "L1Writer", "NetCDFWriter", "open_writer"]

CSV_COLUMNS = ("time", "bx_sensor", "by_sensor", "bz_sensor", "bx_sc", "by_sc", "bz_sc", "quality",
               "sigma_bx_sensor", "sigma_by_sensor", "sigma_bz_sensor", "sigma_bx_sc", "sigma_by_sc", "sigma_bz_sc",
               "range")
FILL_F8 = -1.0e31
FILL_U2 = 65535
FILL_I1 = -128
VALID_NT = 1.0e5


def _stale_cleanup(target: Path) -> None:
    """Remove temporary files of ``target`` left by killed processes."""
    for p in target.parent.glob(f".{target.name}.*.part*"):
        parts = p.name[len(target.name) + 2:].split(".")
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
    mask = os.umask(0)
    os.umask(mask)
    with contextlib.suppress(OSError):
        os.chmod(tmp, 0o666 & ~mask)
    os.replace(tmp, target)


class L1Writer:
    """Base class: a temporary file beside ``path``, renamed on :meth:`close`."""

    suffix = ".part"

    def __init__(self, path: str | os.PathLike[str], meta: dict[str, Any] | None = None) -> None:
        self.path = Path(path)
        self.meta = dict(meta or {})
        folder = self.path.parent if str(self.path.parent) else Path(".")
        if not folder.is_dir():
            raise InputError(str(self.path), None, "an output path in an existing folder",
                             f"no folder {str(folder)!r}", "create the folder first")
        _stale_cleanup(self.path)
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.{os.getpid()}.", suffix=self.suffix, dir=folder)
        except OSError as exc:
            raise InputError(str(self.path), None, "a writable output folder", f"{exc.strerror or exc}",
                             "choose another --out") from None
        os.close(fd)
        self.tmp = Path(tmp)
        self.n = 0
        self._closed = False

    def write(self, chunk: dict[str, np.ndarray]) -> None:
        """Append one chunk (keys ``time_ns``, ``b_sensor``, ``b_sc``, ``sigma_*``, ``quality``, ``range``)."""
        raise NotImplementedError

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
        self._closed = True
        with contextlib.suppress(OSError):
            self.tmp.unlink()

    def __enter__(self) -> L1Writer:
        return self

    def __exit__(self, et, ev, tb) -> None:
        if et is None:
            self.close()
        else:
            self.abort()


class CSVWriter(L1Writer):
    """CSV with the contract's columns (``time, bx_sensor, ..., quality``) plus sigmas and range."""

    def __init__(self, path, meta=None) -> None:
        super().__init__(path, meta)
        self._fh = open(self.tmp, "w", encoding="utf-8", newline="")
        self._fh.write(",".join(CSV_COLUMNS) + "\n")

    def write(self, chunk):
        t = np.datetime_as_string(np.asarray(chunk["time_ns"], np.int64).astype("datetime64[ns]"), unit="ns")
        cols = [np.char.add(t, "Z")]
        for key in ("b_sensor", "b_sc"):
            cols += [_fmt(chunk[key][:, j]) for j in range(3)]
        cols.append(np.asarray(chunk["quality"]).astype(np.int64).astype(str))
        for key in ("sigma_sensor", "sigma_sc"):
            cols += [_fmt(chunk[key][:, j], "%.4g") for j in range(3)]
        r = np.asarray(chunk["range"], np.float64)
        ok = np.isfinite(r) & (np.abs(r) < 1e9)  # an absurd range value is written empty, not cast
        cols.append(np.where(ok, np.where(ok, r, 0.0).astype(np.int64).astype(str), ""))
        lines = cols[0].astype(object)
        for c in cols[1:]:
            lines = lines + "," + c.astype(object)
        self._fh.write("\n".join(lines.tolist()))
        self._fh.write("\n")
        self.n += len(t)

    def _finish(self):
        self._fh.close()

    def abort(self):
        with contextlib.suppress(Exception):
            self._fh.close()
        super().abort()


def _fmt(x: np.ndarray, spec: str = "%.6f") -> np.ndarray:
    x = np.asarray(x, np.float64)
    out = np.char.mod(spec, np.nan_to_num(x))
    return np.where(np.isfinite(x), out, "nan")


class NetCDFWriter(L1Writer):
    """NetCDF-4 (HDF5 via h5netcdf), appending along an unlimited ``time`` dimension.

    Readable with ``xarray.open_dataset(path, engine="h5netcdf")``.
    """

    suffix = ".part.nc"

    def __init__(self, path, meta=None) -> None:
        super().__init__(path, meta)
        import h5netcdf

        self._f = h5netcdf.File(self.tmp, "w")
        f = self._f
        f.dimensions = {"time": None, "component": 3}
        tv = f.create_variable("time", ("time",), np.int64, chunks=(8192,))
        tv.attrs.update({"units": "nanoseconds since 1970-01-01T00:00:00", "calendar": "proleptic_gregorian",
                         "standard_name": "time", "long_name": "sample time (UTC)"})
        cv = f.create_variable("component", ("component",), "S1")
        cv[:] = np.array([b"x", b"y", b"z"])
        self._vars = {}
        for name, frame, what in (("b_sensor", "orthogonal sensor-mirror frame", "calibrated field"),
                                  ("b_sc", "spacecraft frame", "calibrated field"),
                                  ("sigma_sensor", "orthogonal sensor-mirror frame",
                                   "1-sigma uncertainty of the field"),
                                  ("sigma_sc", "spacecraft frame", "1-sigma uncertainty of the field")):
            v = f.create_variable(name, ("time", "component"), np.float64, chunks=(8192, 3), fillvalue=np.nan)
            v.attrs.update({"units": "nT", "long_name": f"{what}, {frame}", "coordinate_system": frame})
            self._vars[name] = v
        q = f.create_variable("quality", ("time",), np.uint16, chunks=(8192,))
        q.attrs.update({"long_name": "quality bit mask (0 = good)", "flag_masks": np.array(list(BITS.values()),
                                                                                              np.uint16),
                        "flag_meanings": " ".join(n.lower() for n in BITS)})
        rv = f.create_variable("range", ("time",), np.int8, chunks=(8192,), fillvalue=np.int8(FILL_I1))
        rv.attrs["long_name"] = "measurement range in use"
        self._vars.update({"quality": q, "range": rv, "time": tv})
        f.attrs.update(_global_attrs(self.meta, as_lists=False))

    def write(self, chunk):
        n = len(chunk["time_ns"])
        lo, hi = self.n, self.n + n
        self._f.resize_dimension("time", hi)
        self._vars["time"][lo:hi] = np.asarray(chunk["time_ns"], np.int64)
        for k in ("b_sensor", "b_sc", "sigma_sensor", "sigma_sc"):
            self._vars[k][lo:hi, :] = chunk[k]
        self._vars["quality"][lo:hi] = chunk["quality"]
        r = np.asarray(chunk["range"], np.float64)
        ok = np.isfinite(r) & (np.abs(r) < 127)
        self._vars["range"][lo:hi] = np.where(ok, np.where(ok, r, 0.0), FILL_I1).astype(np.int8)
        self.n = hi

    def _finish(self):
        self._f.close()

    def abort(self):
        with contextlib.suppress(Exception):
            self._f.close()
        super().abort()


class CDFWriter(L1Writer):
    """ISTP-compliant CDF (cdflib).

    cdflib writes each variable in one call, so chunks are spooled to raw binary files in
    a temporary folder beside the output and each variable is written from there at
    :meth:`close` — memory holds one variable at a time, not the whole data set.
    """

    suffix = ".part.cdf"

    def __init__(self, path, meta=None) -> None:
        super().__init__(path, meta)
        self.tmp.unlink()  # cdflib creates the file itself
        self._spool = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.{os.getpid()}.spool.part",
                                            dir=self.tmp.parent))
        self._files = {}
        self._dtypes = {"epoch": np.int64, "b_sensor": np.float64, "b_sc": np.float64, "sigma_sensor": np.float64,
                        "sigma_sc": np.float64, "quality": np.uint16, "range": np.int8}
        for k in self._dtypes:
            self._files[k] = open(self._spool / f"{k}.bin", "wb")

    def write(self, chunk):
        tt = datetime64_to_tt2000(np.asarray(chunk["time_ns"], np.int64).astype("datetime64[ns]"))
        self._files["epoch"].write(tt.tobytes())
        for k in ("b_sensor", "b_sc", "sigma_sensor", "sigma_sc"):
            a = np.asarray(chunk[k], np.float64)
            self._files[k].write(np.where(np.isfinite(a), a, FILL_F8).tobytes())
        self._files["quality"].write(np.asarray(chunk["quality"], np.uint16).tobytes())
        r = np.asarray(chunk["range"], np.float64)
        ok = np.isfinite(r) & (np.abs(r) < 127)
        self._files["range"].write(np.where(ok, np.where(ok, r, 0.0), FILL_I1).astype(np.int8).tobytes())
        self.n += len(tt)

    def _load(self, k: str, shape: tuple[int, ...]) -> np.ndarray:
        self._files[k].close()
        a = np.fromfile(self._spool / f"{k}.bin", dtype=self._dtypes[k])
        return a.reshape(shape)

    def _finish(self):
        import cdflib

        n = self.n
        cdf = cdflib.cdfwrite.CDF(str(self.tmp), cdf_spec={"Majority": "Row_major", "Compressed": False,
                                                            "Checksum": False, "rDim_sizes": []}, delete=True)
        try:
            cdf.write_globalattrs(_global_attrs(self.meta, as_lists=True))
            cdf.write_var(_spec("component", cdflib.cdfwrite.CDF.CDF_INT4, dims=[3], rec_vary=False),
                          {"FIELDNAM": "component", "CATDESC": "vector component index (0 = x, 1 = y, 2 = z)",
                           "VAR_TYPE": "support_data", "UNITS": " ", "LABLAXIS": "component", "FORMAT": "I1",
                           "FILLVAL": [np.int32(-2147483648), "CDF_INT4"], "VALIDMIN": [np.int32(0), "CDF_INT4"],
                           "VALIDMAX": [np.int32(2), "CDF_INT4"]},
                          np.array([0, 1, 2], np.int32))
            ep = self._load("epoch", (n,))
            cdf.write_var(_spec("Epoch", cdflib.cdfwrite.CDF.CDF_TIME_TT2000),
                          _epoch_attrs(ep), ep)
            del ep
            for k, label, frame, coord in (
                    ("b_sensor", "B_sensor", "orthogonal sensor-mirror frame", "SENSOR_MIRROR"),
                    ("b_sc", "B_sc", "spacecraft frame", "SC"),
                    ("sigma_sensor", "B_sensor_sigma", "orthogonal sensor-mirror frame", "SENSOR_MIRROR"),
                    ("sigma_sc", "B_sc_sigma", "spacecraft frame", "SC")):
                data = self._load(k, (n, 3))
                cdf.write_var(_spec(label, cdflib.cdfwrite.CDF.CDF_DOUBLE, dims=[3]),
                              _vector_attrs(label, frame, coord, sigma=k.startswith("sigma")), data)
                del data
                lab = np.array([f"{c}_{'sensor' if coord != 'SC' else 'sc'}" for c in ("Bx", "By", "Bz")])
                if k.startswith("sigma"):
                    lab = np.char.add("sigma_", lab)
                cdf.write_var(_spec(f"{label}_labl", cdflib.cdfwrite.CDF.CDF_CHAR, num_elements=16, rec_vary=False,
                                    dims=[3]),
                              {"FIELDNAM": f"{label} labels", "CATDESC": f"component labels of {label}",
                               "VAR_TYPE": "metadata", "FORMAT": "A16"},
                              np.array([s.ljust(16) for s in lab]))
            q = self._load("quality", (n,))
            cdf.write_var(_spec("quality", cdflib.cdfwrite.CDF.CDF_UINT2), _quality_attrs(), q)
            r = self._load("range", (n,))
            cdf.write_var(_spec("range", cdflib.cdfwrite.CDF.CDF_INT1), _range_attrs(), r)
        finally:
            cdf.close()
            self._rm_spool()

    def _rm_spool(self):
        for fh in self._files.values():
            with contextlib.suppress(Exception):
                fh.close()
        import shutil

        shutil.rmtree(self._spool, ignore_errors=True)

    def abort(self):
        self._rm_spool()
        super().abort()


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
    what = "1-sigma uncertainty of the calibrated field" if sigma else "calibrated magnetic field"
    return {"FIELDNAM": label, "CATDESC": f"{what}, {frame}", "VAR_TYPE": "support_data" if sigma else "data",
            "DEPEND_0": "Epoch", "DEPEND_1": "component", "LABL_PTR_1": f"{label}_labl", "UNITS": "nT",
            "SI_conversion": "1.0E-9>T",
            "FILLVAL": [FILL_F8, "CDF_DOUBLE"], "VALIDMIN": [0.0 if sigma else -VALID_NT, "CDF_DOUBLE"],
            "VALIDMAX": [VALID_NT, "CDF_DOUBLE"], "FORMAT": "E14.6", "DISPLAY_TYPE": "time_series",
            "SCALETYP": "linear", "COORDINATE_SYSTEM": coord, "FRAME": frame,
            "REPRESENTATION_1": "Cartesian", "TENSOR_ORDER": [1, "CDF_INT4"],
            **({} if sigma else {"DELTA_PLUS_VAR": f"{label}_sigma", "DELTA_MINUS_VAR": f"{label}_sigma"})}


def _quality_attrs() -> dict[str, Any]:
    bits = "; ".join(f"bit {v.bit_length() - 1} ({v}) {n}" for n, v in BITS.items())
    return {"FIELDNAM": "quality", "CATDESC": "quality bit mask, 0 = good", "VAR_TYPE": "support_data",
            "DEPEND_0": "Epoch", "UNITS": " ", "LABLAXIS": "quality", "FORMAT": "I5",
            "FILLVAL": [np.uint16(FILL_U2), "CDF_UINT2"], "VALIDMIN": [np.uint16(0), "CDF_UINT2"],
            "VALIDMAX": [np.uint16(65534), "CDF_UINT2"], "DISPLAY_TYPE": "time_series", "VAR_NOTES": bits}


def _range_attrs() -> dict[str, Any]:
    return {"FIELDNAM": "range", "CATDESC": "measurement range in use (0 most sensitive)", "VAR_TYPE": "support_data",
            "DEPEND_0": "Epoch", "UNITS": " ", "LABLAXIS": "range", "FORMAT": "I3",
            "FILLVAL": [np.int8(FILL_I1), "CDF_INT1"], "VALIDMIN": [np.int8(0), "CDF_INT1"],
            "VALIDMAX": [np.int8(3), "CDF_INT1"], "DISPLAY_TYPE": "time_series"}


def _global_attrs(meta: dict[str, Any], as_lists: bool) -> dict[str, Any]:
    inst = str(meta.get("instrument", "selene-lmag"))
    now = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    g = {
        "Project": "ISTP>International Solar-Terrestrial Physics",
        "Source_name": meta.get("source_name", "SELENE>SELenological and ENgineering Explorer"),
        "Discipline": "Space Physics>Magnetospheric Science",
        "Data_type": "L1>Level 1 calibrated magnetic field",
        "Descriptor": f"{inst.upper()}>fluxgate magnetometer",
        "Data_version": str(meta.get("data_version", "1")),
        "Logical_file_id": Path(str(meta.get("output", "l1"))).stem,
        "Logical_source": f"{inst.replace('-', '_')}_l1",
        "Logical_source_description": "calibrated fluxgate magnetometer field, sensor-mirror and spacecraft frames",
        "PI_name": str(meta.get("pi_name", "unknown")),
        "PI_affiliation": str(meta.get("pi_affiliation", "unknown")),
        "TEXT": "Calibrated with fluxcal: B_mirror = Ceps^-1 (A M - B_offset), B_sc = R^T B_mirror "
                "(Shimizu et al., SELENE LMAG ground calibration, eqs. 2, 3, 12).",
        "Instrument_type": "Magnetic Fields (space)",
        "Mission_group": str(meta.get("mission_group", "SELENE")),
        "Generated_by": f"fluxcal {__version__}",
        "Generation_date": now,
        "Software_version": __version__,
        "Calibration_provenance": str(meta.get("provenance", "")),
        "Input_file": str(meta.get("input", "")),
        "Input_sha256": str(meta.get("input_sha256", "")),
        "Quality_bits": "; ".join(f"{v}={n}" for n, v in BITS.items()),
    }
    if as_lists:
        return {k: {0: v} for k, v in g.items()}
    return g


def open_writer(path: str | os.PathLike[str], meta: dict[str, Any] | None = None) -> L1Writer:
    """The writer for ``path`` by its suffix: ``.csv``, ``.cdf`` or ``.nc``/``.nc4``/``.netcdf``."""
    suf = Path(path).suffix.lower()
    if suf == ".csv":
        return CSVWriter(path, meta)
    if suf == ".cdf":
        return CDFWriter(path, meta)
    if suf in (".nc", ".nc4", ".netcdf", ".h5"):
        return NetCDFWriter(path, meta)
    raise InputError("--out", None, "an output name ending in .csv, .cdf or .nc", repr(str(path)))
