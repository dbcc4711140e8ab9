"""Reading natural-field time series: CSV (``time, bx, by, bz[, f]``), CDF, IAGA-2002 or ImagCDF.

INTERMAGNET files, known by content (IAGA-2002's ``Format`` line, ImagCDF's ``FormatDescription``) and
read by :mod:`fluxcal.io.geomag`: the vector is X, Y, Z or H, E, Z as recorded, the scalar F (or S);
a sample missing (99999/88888, ``FILLVAL``) in a used element drops the row (counted).

CDF files are read with :mod:`cdflib` directly.  Variables are found by name:

* the vector field: a variable of shape (N, 3) (the L1 CDF of CONTRACT §5: a name containing
  ``sensor`` is preferred, then ``mag``/``b``), or three scalar variables whose names end in
  ``x, y, z`` / ``h, e, z`` / ``h, d, z`` (INTERMAGNET ImagCDF: ``GeomagneticFieldH`` ...);
* the scalar reference: a variable named ``f``/``s``/``scalar``/``b_total``/``*FieldF``/``*FieldS``;
* the time: the field variable's ``DEPEND_0``, else ``Epoch``/``time``/``DataTimes``.

``--field``/``--scalar`` override the choice.  CDF fill values (``FILLVAL``, NaN) mark missing
samples, which are dropped and counted; a NaN in a CSV file is an error.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fluxcal.errors import InputError
from fluxcal.io.tables import Column, parse_times_exact, read_csv

__all__ = ["NaturalData", "read_natural"]


@dataclass(frozen=True)
class NaturalData:
    """A time series of vector (and optionally scalar) field samples.

    Attributes
    ----------
    time : ndarray, shape (N,), datetime64[ns]
        Strictly increasing sample times (UTC).
    b : ndarray, shape (N, 3), nT
        Vector readings.
    f : ndarray, shape (N,), nT, or None
        Scalar reference intensity.
    source : str
        The file.
    dropped : int
        Samples dropped because a CDF marked them as fill (missing) or not good (L1 quality).
    field_names : tuple of str
        The variables or columns the vector came from.
    tt2000 : ndarray, shape (N,), int64, or None
        The same instants exactly, as TT2000 ns: a CDF's ``CDF_TIME_TT2000`` times, a CSV's where one of
        them lies inside a leap second (``23:59:60.…Z``, as fluxcal's L1 CSV writes it); None: ``time`` is
        exact.  UTC ``time`` (86,400 s a day) gives a leap second's samples the day's last ns.
    """

    time: np.ndarray
    b: np.ndarray
    f: np.ndarray | None
    source: str
    dropped: int = 0
    field_names: tuple[str, ...] = ("bx", "by", "bz")
    tt2000: np.ndarray | None = None

    def exact_ns(self) -> np.ndarray:
        """Sample times as int64 ns that order and subtract exactly (:func:`fluxcal.io.tt2000.exact_ns`), (N,)."""
        from fluxcal.io.tt2000 import exact_ns

        return exact_ns(self.time, self.tt2000)

    @property
    def seconds(self) -> np.ndarray:
        """SI seconds since the first sample (a leap second inside the data counted), shape (N,)."""
        t = self.exact_ns()
        return (t - t[0]).astype(np.float64) * 1e-9


#: Largest plausible field component or intensity (nT): the strongest planetary surface field is
#: ~6.5e4 nT and no fluxgate range reaches 1e6 nT, so a larger value is a corrupt sample.
MAX_FIELD_NT = 1.0e6


def read_natural(path: str | os.PathLike[str], need_scalar: bool = False, min_rows: int = 2,
                 field: str | None = None, scalar: str | None = None,
                 range_index: int | None = None) -> NaturalData:
    """Read a CSV or CDF natural-field file and check it.

    Parameters
    ----------
    path : path-like
        ``*.csv`` (columns ``time, bx, by, bz`` and, for scalar calibration, ``f``; or the L1 CSV of
        CONTRACT §5, whose ``*_sensor`` columns are used and whose samples with ``quality`` ≠ 0 are
        dropped) or ``*.cdf``.
    need_scalar : bool
        Require the scalar reference.
    min_rows : int
        Least number of samples.
    field, scalar : str, optional
        CDF variable names to use (comma-separated three names for a split vector).
    range_index : int, optional
        Keep only samples of this measurement range when the file has a ``range`` column or
        variable (an L1 file); the others count as dropped.

    Raises
    ------
    InputError
        Missing file/column/variable, non-finite values, times not strictly increasing,
        too few samples, non-positive scalar intensity.
    """
    p = Path(path)
    src = str(p)
    if not p.exists():
        raise InputError(src, None, "an existing CSV or CDF file", "no such file")
    from fluxcal.io.geomag import sniff

    if not (field or scalar) and sniff(p):  # IAGA-2002 or ImagCDF, by content
        data = _read_geomag(p, need_scalar)
    elif p.suffix.lower() == ".cdf":
        data = _read_cdf(p, need_scalar, field, scalar, range_index)
    else:
        names = ("bx", "by", "bz")
        header = _csv_header(p)
        l1 = not set(names) <= header and {"bx_sensor", "by_sensor", "bz_sensor"} <= header
        if l1:  # the L1 CSV of CONTRACT §5: the sensor-mirror-frame columns and the quality flag
            names = ("bx_sensor", "by_sensor", "bz_sensor")
        cols = [Column("time", "str"), *(Column(c) for c in names)]
        if l1 and "quality" in header:
            cols.append(Column("quality", "int"))
        if range_index is not None and "range" in header:
            cols.append(Column("range", "int"))
        if need_scalar:
            cols.append(Column("f"))
        tab = read_csv(p, cols, min_rows=1)
        b = np.column_stack([tab[c] for c in names])
        (t, tt), f, dropped = parse_times_exact(tab["time"], src, "time"), tab.get("f"), 0  # exact in a leap second
        good = np.ones(t.shape[0], dtype=bool)
        if "quality" in tab:
            good &= tab["quality"] == 0
        if "range" in tab:
            good &= tab["range"] == range_index
        if not good.all():
            dropped = int((~good).sum())
            t, b, f = t[good], b[good], None if f is None else f[good]
            tt = None if tt is None else tt[good]
        data = NaturalData(t, b, f, src, dropped, names, tt)
    _check(data, min_rows, need_scalar)
    return data


def _read_geomag(p: Path, need_scalar: bool) -> NaturalData:
    """INTERMAGNET IAGA-2002 (``.sec``/``.min``) or ImagCDF, read by :func:`fluxcal.io.geomag.read_geomag`.

    The vector is (X, Y, Z) or (H, E, Z) as recorded (nT); the scalar is F (else S). Samples missing
    (99999/88888, ``FILLVAL``) in a used element are dropped and counted. D (an angle) and ΔF (G)
    are not field components: a file with only those is refused.
    """
    from fluxcal.io.geomag import read_geomag

    s = read_geomag(p)
    src = str(p)
    for want in (("X", "Y", "Z"), ("H", "E", "Z")):
        if all(w in s.elements for w in want):
            break
    else:
        raise InputError(src, "Reported" if s.format == "IAGA-2002" else "ElementsRecorded",
                         "components X, Y, Z or H, E, Z", "".join(s.layout),
                         "convert D (an angle) to E = H sin D first")
    fkey = next((k for k in ("F", "S") if k in s.elements), None)
    if need_scalar and (fkey is None or (s.scalar_time is not None)):
        raise InputError(src, "Reported" if s.format == "IAGA-2002" else "ElementsRecorded",
                         "an F (or S) element on the vector's times (the scalar reference)", "".join(s.layout))
    b = np.column_stack([s.elements[w] for w in want])
    f = s.elements[fkey] if (fkey is not None and s.scalar_time is None) else None
    good = np.isfinite(b).all(axis=1)
    if f is not None:
        good &= np.isfinite(f)
    names = tuple((f"GeomagneticField{w}" if s.format == "ImagCDF" else f"{s.station}{w}") for w in want)
    return NaturalData(s.time[good], b[good], None if f is None else f[good], src, int((~good).sum()), names)


def _csv_header(p: Path) -> set[str]:
    import csv

    try:
        with open(p, newline="", encoding="utf-8") as fh:
            return {h.strip() for h in next(csv.reader(fh), [])}
    except (OSError, UnicodeDecodeError, csv.Error):
        return set()  # read_csv reports the problem


def _check(d: NaturalData, min_rows: int, need_scalar: bool) -> None:
    n = d.time.shape[0]
    if n < min_rows:
        raise InputError(d.source, None, f"at least {min_rows} samples", f"{n}",
                         "supply a longer time series")
    if np.isnat(d.time).any():
        i = int(np.flatnonzero(np.isnat(d.time))[0])
        raise InputError(d.source, _row(d, i, "time"), "a valid time", "NaT")
    dt = np.diff(d.exact_ns())
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        what = "a repeated time" if dt[bad[0]] == 0 else "an earlier time"
        raise InputError(d.source, _row(d, i, "time"), "strictly increasing times", what,
                         "sort the samples by time and remove duplicates")
    bad = np.flatnonzero(~np.isfinite(d.b).all(axis=1))
    if bad.size:
        i = int(bad[0])
        raise InputError(d.source, _row(d, i, "bx/by/bz"), "finite field components", repr(d.b[i].tolist()))
    bad = np.flatnonzero((np.abs(d.b) > MAX_FIELD_NT).any(axis=1))
    if bad.size:
        i = int(bad[0])
        raise InputError(d.source, _row(d, i, "bx/by/bz"), f"field components within ±{MAX_FIELD_NT:g} nT",
                         repr(d.b[i].tolist()), "a larger value is a corrupt sample, not a magnetic field")
    if need_scalar:
        if d.f is None:  # pragma: no cover - guarded by the readers
            raise InputError(d.source, None, "a scalar column 'f'", "none")
        _check_f(d, ~np.isfinite(d.f) | (d.f <= 0))
        check_scalar_unit(d)  # the unit (F against |B|) before the per-sample limit: F in pT is the clearer cause
        _check_f(d, d.f > MAX_FIELD_NT)


def _check_f(d: NaturalData, bad: np.ndarray) -> None:
    """Refuse the first scalar sample marked ``bad``, naming its row."""
    idx = np.flatnonzero(bad)
    if idx.size and d.f is not None:
        i = int(idx[0])
        raise InputError(d.source, _row(d, i, "f"), f"a finite, positive scalar intensity up to {MAX_FIELD_NT:g} nT",
                         repr(float(d.f[i])))


#: The scalar reference's median over the vector magnitude's median must lie within these factors: a
#: calibrated vector's scale error is far below 2x (SCALAR.json's scales are bounded to 0.9..1.1), while a
#: reference in another unit is off by 1e-3 (µT), 1e3 (pT), 1e-5 (gauss), 1e-9 (tesla) or 1e-2 (mG).
SCALAR_RATIO_LIMITS = (0.5, 2.0)
#: Unit mix-ups of a scalar reference F read as nT: the factor F(nT) is multiplied by, and the unit.
_UNITS = ((1e-9, "T"), (1e-5, "G (gauss)"), (1e-3, "µT"), (1e-2, "mG"), (1e3, "pT"))


def check_scalar_unit(d: NaturalData) -> float:
    """Refuse a scalar reference in another unit than the vector's (nT): its magnitude against the vector's.

    Parameters
    ----------
    d : NaturalData
        With ``f`` (N,) and ``b`` (N, 3), both meant in nT.

    Returns
    -------
    float
        ``median(F) / median(|B|)``.

    Raises
    ------
    InputError
        The ratio outside :data:`SCALAR_RATIO_LIMITS`, naming the file, the ratio and the likely unit of F
        (e.g. F in µT gives a ratio of about 0.001: a scalar fit would write scales of 0.001).
    """
    if d.f is None or d.f.size == 0:
        return float("nan")
    bmag = float(np.median(np.sqrt(np.sum(d.b * d.b, axis=1))))
    fmed = float(np.median(d.f))
    ratio = fmed / bmag if bmag > 0 else float("inf")
    lo, hi = SCALAR_RATIO_LIMITS
    if lo <= ratio <= hi:
        return ratio
    if math.isfinite(ratio) and ratio > 0:
        factor, unit = min(_UNITS, key=lambda u: abs(math.log10(ratio) - math.log10(u[0])))
        hint = (f"F looks like it is in {unit} (x{factor:g}), the vector in nT: convert F to nT"
                if abs(math.log10(ratio / factor)) < 0.5 else "F and the vector are not the same field in nT")
    else:
        hint = "the vector is zero: F and the vector are not the same field in nT"
    col = "f" if not d.source.lower().endswith(".cdf") else "the scalar variable"
    raise InputError(d.source, f"column {col!r} against the vector" if col == "f" else f"{col} against the vector",
                     f"a scalar reference F in nT, median F / median |B| within {lo:g}..{hi:g}",
                     f"ratio {ratio:.3g} (median F {fmed:.6g}, median |B| {bmag:.6g})", hint)


def _row(d: NaturalData, i: int, col: str) -> str:
    if d.source.lower().endswith(".cdf"):
        return f"record {i} (after dropping fill), variable {col!r}"
    return f"line {i + 2}, column {col!r}"


_SPLIT_SUFFIXES = (("x", "y", "z"), ("h", "e", "z"), ("h", "d", "z"), ("n", "e", "d"))
_SCALAR_NAMES = ("f", "s", "scalar", "b_total", "btotal", "f_nt", "babs", "b_abs")


#: The first four bytes of a CDF file (version 3, and version 2.6+ uncompressed/compressed).
_CDF_MAGIC = (b"\xcd\xf3\x00\x01", b"\xcd\xf2\x60\x02", b"\x00\x00\xff\xff")


def _head(p: Path) -> bytes:
    try:
        with open(p, "rb") as fh:
            return fh.read(4)
    except OSError:
        return b""


def _read_cdf(p: Path, need_scalar: bool, field: str | None, scalar: str | None,
              range_index: int | None = None) -> NaturalData:
    src = str(p)
    try:
        import cdflib
    except ImportError:  # pragma: no cover
        raise InputError(src, None, "the cdflib package to read CDF files", "not installed",
                         "pip install cdflib") from None
    try:
        cdf = cdflib.CDF(str(p))
        info = cdf.cdf_info()
    except Exception as exc:  # cdflib raises assorted errors on a non-CDF file
        what = "a corrupt or truncated CDF" if _head(p) in _CDF_MAGIC else "a non-CDF file"
        raise InputError(src, None, "a readable CDF file", f"{what} ({type(exc).__name__}: {exc})",
                         "re-create or re-transfer the file") from None
    names = list(info.zVariables) + list(info.rVariables)

    def get(v: str) -> np.ndarray:
        try:
            return np.asarray(cdf.varget(v))
        except Exception as exc:
            raise InputError(src, f"variable {v!r}", "a readable variable", f"{exc}") from None

    def fill_of(v: str) -> float | None:
        try:
            att = cdf.varattsget(v)
        except Exception:
            return None
        fv = att.get("FILLVAL")
        try:
            return float(np.asarray(fv).ravel()[0]) if fv is not None else None
        except (TypeError, ValueError, IndexError):
            return None

    def lower_map() -> dict[str, str]:
        return {n.lower(): n for n in names}

    # --- the vector
    vec_vars: list[str]
    if field:
        vec_vars = [s.strip() for s in field.split(",")]
        for v in vec_vars:
            if v not in names:
                raise InputError(src, "--field", f"a variable among {', '.join(names)}", repr(v))
        if len(vec_vars) not in (1, 3):
            raise InputError("--field", None, "one (N, 3) variable or three comma-separated names", repr(field))
    else:
        three = []
        for v in names:
            try:
                shape = get(v).shape
            except InputError:
                continue
            lv = v.lower()
            if any(w in lv for w in ("sigma", "err", "labl", "unc")):
                continue
            if len(shape) == 2 and shape[1] == 3 and np.issubdtype(get(v).dtype, np.floating):
                three.append(v)

        def rank(v: str) -> int:
            lv = v.lower()
            return 0 if "sensor" in lv else 1 if ("mag" in lv or lv.startswith("b")) else 2
        three.sort(key=rank)
        vec_vars = three[:1]
        if not vec_vars:
            low = lower_map()
            for suf in _SPLIT_SUFFIXES:
                for stem in sorted({n[:-1] for n in low if n.endswith(suf[0])}):
                    cand = [stem + s for s in suf]
                    if all(c in low for c in cand):
                        vec_vars = [low[c] for c in cand]
                        break
                if vec_vars:
                    break
        if not vec_vars:
            raise InputError(src, None, "a 3-component field variable (shape N x 3) or three variables "
                             "named ...x/...y/...z or ...H/...E/...Z", f"variables {', '.join(names)}",
                             "name it with --field")
    if len(vec_vars) == 1:
        b = get(vec_vars[0]).astype(np.float64)
        if b.ndim != 2 or b.shape[1] != 3:
            raise InputError(src, f"variable {vec_vars[0]!r}", "shape (N, 3)", f"shape {b.shape}")
    else:
        parts = [get(v).astype(np.float64).ravel() for v in vec_vars]
        if len({q.shape for q in parts}) != 1:
            raise InputError(src, f"variables {', '.join(vec_vars)}", "equal lengths",
                             f"{[q.shape[0] for q in parts]}")
        b = np.column_stack(parts)
    fills = [fill_of(v) for v in vec_vars]
    # --- the scalar
    f = None
    svar = None
    if need_scalar or scalar:
        if scalar:
            if scalar not in names:
                raise InputError(src, "--scalar", f"a variable among {', '.join(names)}", repr(scalar))
            svar = scalar
        else:
            for v in names:
                lv = v.lower()
                if v in vec_vars:
                    continue
                if lv in _SCALAR_NAMES or lv.endswith(("fieldf", "fields", "_f", "_magnitude", "scalar")):
                    svar = v
                    break
        if svar is None:
            raise InputError(src, None, "a scalar-intensity variable (named F, S, scalar, ...FieldF or "
                             "...FieldS)", f"variables {', '.join(names)}", "name it with --scalar")
        f = get(svar).astype(np.float64).ravel()
        if f.shape[0] != b.shape[0]:
            raise InputError(src, f"variable {svar!r}", f"{b.shape[0]} records like the field", f"{f.shape[0]}")
    # --- the time
    tvar = None
    try:
        dep = cdf.varattsget(vec_vars[0]).get("DEPEND_0")
    except Exception:
        dep = None
    if isinstance(dep, str) and dep in names:
        tvar = dep
    else:
        low = lower_map()
        for cand in ("epoch", "time", "datatimes", "epoch_time"):
            if cand in low:
                tvar = low[cand]
                break
    if tvar is None:
        raise InputError(src, None, "a time variable (DEPEND_0 of the field, Epoch or time)",
                         f"variables {', '.join(names)}")
    raw_t = get(tvar)
    try:
        t = np.asarray(cdflib.cdfepoch.to_datetime(raw_t), dtype="datetime64[ns]").ravel()
    except Exception as exc:
        raise InputError(src, f"variable {tvar!r}", "CDF_EPOCH, CDF_EPOCH16 or CDF_TIME_TT2000 times",
                         f"{exc}") from None
    if t.shape[0] != b.shape[0]:
        raise InputError(src, f"variable {tvar!r}", f"{b.shape[0]} records like the field", f"{t.shape[0]}")
    try:  # TT2000 counts leap seconds: kept exactly (the samples inside one are distinct and in order)
        tt = np.asarray(raw_t, np.int64).ravel() if cdf.varinq(tvar).Data_Type == 33 else None
    except Exception:
        tt = None
    if tt is not None:
        from fluxcal.io.tt2000 import TimeError, tt2000_to_datetime64

        try:
            t = tt2000_to_datetime64(tt)
        except TimeError as exc:
            raise InputError(src, f"variable {tvar!r}, record {exc.index}", exc.expected, exc.shown) from None
    # --- fill values mark missing samples: drop them
    missing = ~np.isfinite(b).all(axis=1)
    for j, fv in enumerate(fills):
        if fv is not None and np.isfinite(fv):
            missing |= b[:, j] == fv
    if f is not None:
        missing |= ~np.isfinite(f)
        fv = fill_of(svar) if svar else None
        if fv is not None and np.isfinite(fv):
            missing |= f == fv
    # an L1 file's quality flag (CONTRACT §5): only good samples (0) are used
    low = lower_map()
    if "quality" in low:
        q = get(low["quality"]).ravel()
        if q.shape[0] == b.shape[0]:
            missing |= q != 0
    if range_index is not None and "range" in low:
        rv = get(low["range"]).ravel()
        if rv.shape[0] == b.shape[0]:
            missing |= rv != range_index
    keep = ~missing
    return NaturalData(t[keep], b[keep], None if f is None else f[keep], src, int(missing.sum()),
                       tuple(vec_vars), None if tt is None else tt[keep])
