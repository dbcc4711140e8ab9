"""Reading the input of ``fluxcal spin fit`` / ``spin gradiometry`` (CONTRACT §8).

CSV: columns ``time`` (ISO 8601 UTC), ``bx, by, bz`` (nT) and ``spin_phase_deg``; extra columns are
ignored.  CDF: ``epoch`` (TT2000; or ``time``/``Epoch``), the field ``b`` (N, 3) nT (or ``bx, by, bz``)
and ``spin_phase_deg``, as ``fluxcal simulate spinner --format cdf`` writes them.  Times must increase
strictly; every value must be finite.

Times are UTC with leap seconds: a CDF's TT2000 epochs, and a CSV's times when one of them lies inside a
leap second (``23:59:60.…Z``), are kept exactly (:attr:`SpinData.tt2000`), so samples inside a leap second
stay distinct and the fits' time axis, :meth:`SpinData.elapsed_s`, counts SI seconds across it (the UTC
``time``, 86,400 s a day, gives them all the day's last ns).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fluxcal.errors import InputError

__all__ = ["SpinData", "read_spin_data"]


@dataclass(frozen=True)
class SpinData:
    """One sensor's series.

    Attributes
    ----------
    time : ndarray, shape (N,), datetime64[ns]
    b : ndarray, shape (N, 3), nT
        Sensor frame (spinning).
    phase_deg : ndarray, shape (N,), degrees
    source : str
    sensor : str
        The sensor named in a CDF's global attributes ("" when not named).
    row_offset : int
        The file's number of sample 0 (2: CSV line; 0: CDF record).
    row_label : str
        ``"line"`` or ``"record"``.
    tt2000 : ndarray, shape (N,), int64, or None
        The same instants exactly, as TT2000 ns (a CDF's epochs; a CSV's where one of its times lies in a
        leap second); None: ``time`` is exact (no leap second).
    """

    time: np.ndarray
    b: np.ndarray
    phase_deg: np.ndarray
    source: str
    sensor: str = ""
    row_offset: int = 2
    row_label: str = "line"
    tt2000: np.ndarray | None = None

    def exact_ns(self) -> np.ndarray:
        """The sample times as int64 ns that order and subtract exactly (:func:`fluxcal.io.tt2000.exact_ns`)."""
        from fluxcal.io.tt2000 import exact_ns

        return exact_ns(self.time, self.tt2000)

    def elapsed_s(self) -> np.ndarray:
        """SI seconds since the first sample (a leap second inside the file counted), shape (N,), s."""
        t = self.exact_ns()
        return (t - t[0]).astype(float) * 1e-9


def read_spin_data(path: str | os.PathLike[str]) -> SpinData:
    """Read and check a spin-fit input file.

    Raises
    ------
    InputError
        Missing file or column (among them ``spin_phase_deg``), non-finite values, times not strictly
        increasing.
    """
    p = Path(path)
    src = str(p)
    if not p.is_file():
        raise InputError(src, None, "an existing CSV or CDF file", "no such file")
    if p.suffix.lower() == ".cdf":
        d = _read_cdf(p)
        row0, unit = 0, "record"
    else:
        from fluxcal.io.tables import Column, parse_times_exact, read_csv

        tab = read_csv(p, [Column("time", "str"), Column("bx"), Column("by"), Column("bz"),
                           Column("spin_phase_deg")], min_rows=2)
        time, tt = parse_times_exact(tab["time"], src, "time")  # exact inside a leap second
        d = SpinData(time, np.column_stack([tab["bx"], tab["by"], tab["bz"]]), tab["spin_phase_deg"], src,
                     tt2000=tt)
        row0, unit = 2, "line"
    bad = np.flatnonzero(np.diff(d.exact_ns()) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise InputError(src, f"{unit} {i + row0}, column 'time'", "strictly increasing times",
                         f"{_shown(d, i)} after {_shown(d, i - 1)}")
    return d


def _shown(d: SpinData, i: int) -> str:
    """Sample ``i``'s time as ISO text (``23:59:60.…`` inside a leap second)."""
    if d.tt2000 is None:
        return str(d.time[i])
    from fluxcal.io.tt2000 import tt2000_to_iso

    return str(tt2000_to_iso(np.asarray(d.tt2000[i:i + 1], np.int64))[0])


def _read_cdf(p: Path) -> SpinData:
    import cdflib

    src = str(p)
    try:
        cdf = cdflib.CDF(str(p))
        info = cdf.cdf_info()
        names = list(info.zVariables) + list(info.rVariables)
        g = cdf.globalattsget()
    except Exception as exc:  # cdflib raises many kinds on a file that is not a CDF
        raise InputError(src, None, "a readable CDF file", f"{type(exc).__name__}: {exc}") from None
    low = {n.lower(): n for n in names}

    def var(*cands: str) -> np.ndarray | None:
        for c in cands:
            if c.lower() in low:
                return np.asarray(cdf.varget(low[c.lower()]))
        return None

    tt = var("epoch", "time")
    if tt is None:
        raise InputError(src, None, "a time variable 'epoch' (TT2000)", f"variables {', '.join(names)}")
    from fluxcal.io.tt2000 import tt2000_to_datetime64

    t = tt2000_to_datetime64(np.asarray(tt, dtype=np.int64))
    b = var("b")
    if b is None:
        parts = [var(c) for c in ("bx", "by", "bz")]
        if any(x is None for x in parts):
            raise InputError(src, None, "a field variable 'b' (N, 3) or 'bx', 'by', 'bz'",
                             f"variables {', '.join(names)}")
        b = np.column_stack(parts)
    ph = var("spin_phase_deg")
    if ph is None:
        raise InputError(src, None, "a variable 'spin_phase_deg' (the spin phase, degrees)",
                         f"variables {', '.join(names)}", "give the spin phase of every sample")
    b = np.asarray(b, dtype=float).reshape(-1, 3)
    ph = np.asarray(ph, dtype=float).reshape(-1)
    if not (b.shape[0] == ph.size == t.size):
        raise InputError(src, None, "equal numbers of records in epoch, b and spin_phase_deg",
                         f"{t.size}, {b.shape[0]}, {ph.size}")
    for name, v in (("b", b), ("spin_phase_deg", ph)):
        bad = np.flatnonzero(~np.isfinite(v).reshape(v.shape[0], -1).all(axis=1))
        if bad.size:
            raise InputError(src, f"record {int(bad[0])}, variable {name!r}", "a finite value", "NaN or infinite")
    sensor = ""
    if isinstance(g, dict) and "Sensor" in g:
        val = g["Sensor"]
        sensor = str(val[0] if isinstance(val, (list, tuple)) else val)
    return SpinData(t, b, ph, src, sensor, 0, "record", np.asarray(tt, dtype=np.int64).reshape(-1))
