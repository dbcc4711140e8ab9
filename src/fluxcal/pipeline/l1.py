"""Reading L1 files back: the counterpart of :mod:`fluxcal.pipeline.writers`.

:func:`read_l1` reads what ``fluxcal apply`` writes — ISTP CDF, CSV or NetCDF — into one
:class:`L1Data` with the writers' names and frames; fill values become NaN.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fluxcal.errors import InputError
from fluxcal.pipeline.quality import BITS

__all__ = ["L1Data", "read_l1"]


@dataclass(frozen=True)
class L1Data:
    """Calibrated field samples of one L1 file.

    Attributes
    ----------
    time : ndarray, shape (N,), datetime64[ns]
        Sample times, UTC.
    b_sensor, b_sc : ndarray, shape (N, 3), nT
        Calibrated field in the orthogonal sensor-mirror frame and in the spacecraft frame (NaN where the
        calibration has no spacecraft frame: a CDF without ``B_sc``).
    sigma_sensor, sigma_sc : ndarray, shape (N, 3), nT
        One-standard-deviation uncertainty per component (NaN where not computed; a CDF stores them as
        float32, read back as float64).
    quality : ndarray, shape (N,), int64
        Quality bit mask (0 = good; bits of :data:`fluxcal.pipeline.quality.BITS`).
    range_index : ndarray, shape (N,), int64
        Measurement range in use (-1 where unknown).
    source : str
        The file read.
    sigma_total_sensor, sigma_total_sc : ndarray, shape (N, 3), nT, or None
        Total one-sigma uncertainty (calibration and the sensor's noise level), when the file carries it;
        ``sigma_sensor``/``sigma_sc`` are the calibration-only part.
    """

    time: np.ndarray
    b_sensor: np.ndarray
    b_sc: np.ndarray
    sigma_sensor: np.ndarray
    sigma_sc: np.ndarray
    quality: np.ndarray
    range_index: np.ndarray
    source: str
    sigma_total_sensor: np.ndarray | None = None
    sigma_total_sc: np.ndarray | None = None

    @property
    def good(self) -> np.ndarray:
        """Samples with ``quality == 0``, shape (N,), bool."""
        return self.quality == 0

    def flag_counts(self) -> dict[str, int]:
        """Samples carrying each quality bit (only the bits that occur)."""
        return {name: int(np.count_nonzero(self.quality & bit)) for name, bit in BITS.items()
                if np.any(self.quality & bit)}


def _cdf(path: Path) -> L1Data:
    import cdflib

    from fluxcal.io.tt2000 import tt2000_to_datetime64
    from fluxcal.pipeline.readers import use_fast_inflate

    use_fast_inflate()  # the L1's deflated blocks inflated by ISA-L
    cdf = cdflib.CDF(str(path))

    def vec(name: str) -> np.ndarray:
        if name.startswith("B_sc") and name not in names:  # no spacecraft frame (e.g. IMAP MAG): NaN
            return np.full((n, 3), np.nan)
        if name == "B_sensor" and name not in names and "vectors" in names:
            # IMAP's L1B layout: B_sensor is stored once, as vectors[:, :3] (IMAP's FILLVAL where not computed)
            v = np.asarray(cdf.varget("vectors"), float).reshape(-1, 4)[:, :3].copy()
            fill = cdf.varattsget("vectors").get("FILLVAL", 9.223372036854775807e18)
            v[v == float(np.ravel(fill)[0])] = np.nan
            return v
        a = np.asarray(cdf.varget(name), float).reshape(-1, 3)
        fill = cdf.varattsget(name).get("FILLVAL", -1e31)
        a[a == float(np.ravel(fill)[0])] = np.nan
        return a

    try:
        names = set(cdf.cdf_info().zVariables)
        t = tt2000_to_datetime64(np.asarray(cdf.varget("Epoch"), np.int64))
        n = t.shape[0]
        range_index = np.asarray(cdf.varget("range"), np.int64)
        # the total sigma when the file carries it (the spacecraft frame's NaN where the file has no B_sc)
        has_total = "B_sensor_sigma_total" in names
        total = [vec(v) if has_total and (v in names or "B_sc" not in names) else None
                 for v in ("B_sensor_sigma_total", "B_sc_sigma_total")]
        out = L1Data(t, vec("B_sensor"), vec("B_sc"), vec("B_sensor_sigma"), vec("B_sc_sigma"),
                     np.asarray(cdf.varget("quality"), np.int64), np.where(range_index < 0, -1, range_index), str(path),
                     *total)
    except (ValueError, KeyError) as e:
        raise InputError(str(path), None, "an L1 CDF of `fluxcal apply` (Epoch, B_sensor or IMAP's vectors, B_sc, "
                         "their sigmas, quality, range)", str(e)) from None
    return out


def _csv(path: Path) -> L1Data:
    from fluxcal.io.tables import Column, read_csv

    names = ("bx_sensor", "by_sensor", "bz_sensor", "bx_sc", "by_sc", "bz_sc")
    sig = tuple(f"sigma_{n}" for n in names)
    tot = tuple(f"sigma_total_{n}" for n in names)
    # the writer marks a value it could not compute as "nan" and an unknown range as empty
    cols = [Column("time", "time"), *(Column(n, finite=False) for n in names), Column("quality", "int"),
            *(Column(n, finite=False, required=False) for n in (*sig, *tot)), Column("range", "str", required=False)]
    tab = read_csv(path, cols, min_rows=1)
    n = tab["time"].shape[0]

    def stack(keys: tuple[str, ...]) -> np.ndarray:
        return np.column_stack([tab[k] if k in tab else np.full(n, np.nan) for k in keys])

    range_index = np.full(n, -1, np.int64)
    if "range" in tab:
        raw = np.asarray(tab["range"], str)
        range_index = np.array([int(v) if v.strip() else -1 for v in raw], np.int64)
    total = [stack(k) if all(c in tab for c in k) else None for k in (tot[:3], tot[3:])]
    return L1Data(tab["time"].astype("datetime64[ns]"), stack(names[:3]), stack(names[3:]), stack(sig[:3]),
                  stack(sig[3:]), np.asarray(tab["quality"], np.int64), range_index, str(path), *total)


def _netcdf(path: Path) -> L1Data:
    import h5netcdf

    with h5netcdf.File(path, "r") as f:
        r = np.asarray(f["range"][:], np.int64)
        total = [np.asarray(f[k][:], float) if k in f.variables else None
                 for k in ("sigma_total_sensor", "sigma_total_sc")]
        return L1Data(np.asarray(f["time"][:], np.int64).astype("datetime64[ns]"), np.asarray(f["b_sensor"][:], float),
                      np.asarray(f["b_sc"][:], float), np.asarray(f["sigma_sensor"][:], float),
                      np.asarray(f["sigma_sc"][:], float), np.asarray(f["quality"][:], np.int64),
                      np.where(r < 0, -1, r), str(path), *total)


def read_l1(path: str | os.PathLike[str]) -> L1Data:
    """Read an L1 file of ``fluxcal apply`` (``.cdf``, ``.csv`` or ``.nc``).

    Raises
    ------
    InputError
        No such file, an unknown suffix, or a file without the L1 variables/columns.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(str(p), None, "an existing L1 file", "no such file")
    suf = p.suffix.lower()
    if suf == ".cdf":
        return _cdf(p)
    if suf == ".csv":
        return _csv(p)
    if suf in (".nc", ".nc4", ".netcdf", ".h5"):
        return _netcdf(p)
    raise InputError(str(p), None, "an L1 file ending in .cdf, .csv or .nc", repr(p.suffix))
