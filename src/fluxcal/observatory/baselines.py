"""Baselines over time and INTERMAGNET's baseline file (IBFV 2.00).

The *observed* baselines are those of the reduced readings (:mod:`fluxcal.observatory.absolutes`):
D in degrees (written in minutes of arc in IBFV), H and Z in nT, each with its sigma and the
observer's ``valid`` flag.  The *adopted* baseline of a day (IBFV section two) is, here, the
straight line between the mean observed baselines of the nearest observed days before and after
it (the mean of that day where it was observed), missing (99999.00) before the first and after the
last observed day: a plain, stated adoption, written in the file's comment section.  An observatory
that adopts baselines by another method (a spline, a polynomial, steps at known changes) writes
section two itself; section one is the observation.

IBFV 2.00 (INTERMAGNET Technical Reference Manual, appendix "IBFV2.00"): a header line
``COMP HHHHH FFFFF IDC YEAR``; section one, one 43-character line per observation,
``DDD aaaaaa.aa bbbbbb.bb zzzzzz.zz ssssss.ss`` (format ``I3, 4(1X,F9.2)``); ``*``; section two,
one 53-character line per day of the year, ``DDD AAAAAA.AA BBBBBB.BB ZZZZZZ.ZZ SSSSSS.SS DDDD.DD m``;
``*``; ``Comments:`` and lines of at most 53 characters.  Components HDZF: H (nT), D (minutes of
arc), Z (nT) and the scalar F baseline (absolute F at the pier minus the scalar instrument's F,
nT).  Missing: 99999.00 (D, H, Z, F) and 999.00 (delta F); not observed: 88888.00 and 888.00.
fluxcal does not observe F at the DI pier (the readings carry a pier correction, a stated value,
not an observation) nor the vector-scalar difference delta F, so those columns are written as not
observed.
"""

from __future__ import annotations

import calendar
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import date, datetime

import numpy as np

from fluxcal.errors import InputError
from fluxcal.observatory.absolutes import ReducedReading

__all__ = ["BaselineSeries", "adopted_daily", "baseline_series", "format_ibfv", "read_ibfv", "write_ibfv"]

MISSING = 99999.0
NOT_OBSERVED = 88888.0
DELTA_F_NOT_OBSERVED = 888.0
ELEMENTS = ("D", "H", "Z")


@dataclass(frozen=True)
class BaselineSeries:
    """Observed baselines of a reading file, one row per reduced reading.

    Attributes
    ----------
    time : tuple of datetime
        UTC time of each reading (its first position).
    baseline : dict of str -> ndarray, shape (N,)
        ``"D"`` degrees, ``"H"``, ``"Z"`` nT (absolute - variometer ordinate).
    sigma : dict of str -> ndarray, shape (N,)
        One-sigma uncertainties, same units (NaN where the readings do not determine them).
    valid : dict of str -> ndarray of bool, shape (N,)
        The observer's flag of each element.
    index : ndarray of int, shape (N,)
        Index of the reading in its file.
    station : str
        IAGA code from the readings' metadata (``"XXX"`` when none).
    mean_h, mean_f : float, nT
        Mean absolute H and F of the readings.
    """

    time: tuple[datetime, ...]
    baseline: dict[str, np.ndarray]
    sigma: dict[str, np.ndarray]
    valid: dict[str, np.ndarray]
    index: np.ndarray
    station: str
    mean_h: float
    mean_f: float

    def __len__(self) -> int:
        return len(self.time)

    def rows(self) -> list[dict[str, object]]:
        """One dict per observation (time ISO 8601, D_deg, H_nT, Z_nT, their sigmas and valid flags)."""
        out = []
        for i, t in enumerate(self.time):
            row: dict[str, object] = {"reading": int(self.index[i]), "time": t.strftime("%Y-%m-%dT%H:%M:%SZ")}
            for e, unit in (("D", "deg"), ("H", "nT"), ("Z", "nT")):
                s = float(self.sigma[e][i])
                row[f"{e}_baseline_{unit}"] = float(self.baseline[e][i])
                row[f"{e}_sigma_{unit}"] = None if math.isnan(s) else s
                row[f"{e}_valid"] = bool(self.valid[e][i])
            out.append(row)
        return out


def baseline_series(reduced: Sequence[ReducedReading]) -> BaselineSeries:
    """The observed baselines of the reduced (not blank) readings, in time order.

    Raises
    ------
    InputError
        No reduced reading.
    """
    rs = sorted((r for r in reduced if r.status == "reduced"), key=lambda r: (r.reading.time, r.reading.index))
    if not rs:
        raise InputError("readings", None, "at least one reduced reading", "none")
    base = {e: np.array([r.element(e).baseline for r in rs], float) for e in ELEMENTS}
    sig = {e: np.array([np.nan if r.element(e).sigma is None else r.element(e).sigma for r in rs], float)
           for e in ELEMENTS}
    valid = {e: np.array([r.element(e).valid for r in rs], bool) for e in ELEMENTS}
    stations = [str(r.reading.metadata.get("station") or "") for r in rs]
    station = next((s for s in stations if s), "XXX").upper()[:3]
    times = tuple(t for t in (r.reading.time for r in rs) if t is not None)  # a reduced reading has times
    return BaselineSeries(time=times, baseline=base, sigma=sig, valid=valid,
                          index=np.array([r.reading.index for r in rs]), station=station,
                          mean_h=float(np.mean([r.element("H").absolute for r in rs])),
                          mean_f=float(np.mean([r.f for r in rs])))


def _daily_means(series: BaselineSeries, element: str) -> tuple[np.ndarray, np.ndarray]:
    """Ordinal days (``date.toordinal``) and the mean valid baseline of each observed day."""
    days: dict[int, list[float]] = {}
    for t, v, ok in zip(series.time, series.baseline[element], series.valid[element], strict=True):
        if ok:
            days.setdefault(t.date().toordinal(), []).append(float(v))
    keys = sorted(days)
    return np.array(keys, float), np.array([np.mean(days[k]) for k in keys], float)


def adopted_daily(series: BaselineSeries, year: int) -> dict[str, np.ndarray]:
    """Adopted baselines for every day of ``year`` (see the module docstring for the method).

    Returns
    -------
    dict of str -> ndarray, shape (365 or 366,)
        ``"D"`` degrees, ``"H"``, ``"Z"`` nT; NaN outside the span of valid observations.
    """
    first = date(year, 1, 1).toordinal()
    n = 366 if calendar.isleap(year) else 365
    days = np.arange(first, first + n, dtype=float)
    out = {}
    for e in ELEMENTS:
        x, y = _daily_means(series, e)
        vals = np.full(n, np.nan)
        if x.size:
            inside = (days >= x[0]) & (days <= x[-1])
            vals[inside] = np.interp(days[inside], x, y)
        out[e] = vals
    return out


def _f92(v: float, missing: float = MISSING) -> str:
    x = missing if v is None or not math.isfinite(v) else v
    text = f"{x:9.2f}"
    if len(text) > 9:
        raise InputError("--ibfv", None, "baselines that fit IBFV's F9.2 fields", f"{x}")
    return text


def format_ibfv(series: BaselineSeries, year: int) -> str:
    """The IBFV 2.00 text (components HDZF) of ``series`` for ``year``; LF line ends.

    Raises
    ------
    InputError
        No reading in ``year``, or a value too large for the format's fields.
    """
    obs = [i for i, t in enumerate(series.time) if t.year == year]
    if not obs:
        years = sorted({t.year for t in series.time})
        raise InputError("--ibfv-year", None, "a year with readings (" + ", ".join(map(str, years)) + ")",
                         str(year))
    lines = [f"HDZF {round(series.mean_h):05d} {round(series.mean_f):05d} {series.station:<3.3} {year:04d}"]
    for i in obs:
        doy = series.time[i].timetuple().tm_yday
        vals = [series.baseline["H"][i] if series.valid["H"][i] else MISSING,
                series.baseline["D"][i] * 60.0 if series.valid["D"][i] else MISSING,
                series.baseline["Z"][i] if series.valid["Z"][i] else MISSING]
        lines.append(f"{doy:03d} " + " ".join(_f92(v) for v in vals) + " " + _f92(NOT_OBSERVED))
    lines.append("*")
    adopted = adopted_daily(series, year)
    for d in range(adopted["H"].size):
        vals = [adopted["H"][d], adopted["D"][d] * 60.0, adopted["Z"][d]]
        lines.append(f"{d + 1:03d} " + " ".join(_f92(v) for v in vals) + " " + _f92(NOT_OBSERVED)
                     + f" {DELTA_F_NOT_OBSERVED:7.2f} c")
    lines.append("*")
    from fluxcal import __version__

    comments = [
        "Comments:",
        f"Observed: fluxcal {__version__} DI-flux reduction,",
        "one line per valid reading; D in minutes of arc.",
        "Adopted: linear between the daily means of the",
        "valid observed baselines; 99999.00 outside them.",
        "Scalar F baseline and delta F: not observed.",
    ]
    sig = {e: series.sigma[e][np.isfinite(series.sigma[e])] for e in ELEMENTS}
    if all(s.size for s in sig.values()):
        comments.append(f"Median sigma H {np.median(sig['H']):.2f} nT, Z {np.median(sig['Z']):.2f} nT,")
        comments.append(f"D {np.median(sig['D']) * 60:.3f} min (session repeatability).")
    lines.extend(c[:53] for c in comments)
    return "\n".join(lines) + "\n"


def write_ibfv(path: str | os.PathLike[str], series: BaselineSeries, year: int) -> None:
    """Write :func:`format_ibfv` atomically (see :mod:`fluxcal.io.atomic`)."""
    from fluxcal.io.atomic import write_text

    write_text(path, format_ibfv(series, year))


def read_ibfv(path: str | os.PathLike[str]) -> dict[str, object]:
    """Read an IBFV 2.00 file (HDZF, XYZF, DIF_ or UVZF).

    Returns
    -------
    dict
        ``components``, ``mean_h``, ``mean_f``, ``station``, ``year``; ``observed`` and ``adopted``:
        ndarrays of shape (N, 5) and (M, 6) (day, the four components with missing and not
        observed values as NaN, and for adopted delta F), ``markers`` (the discontinuity letters)
        and ``comments`` (list of str).

    Raises
    ------
    InputError
        A header or line that does not follow the format.
    """
    from fluxcal.observatory.readings import read_text_lines

    src = str(path)
    lines = read_text_lines(path, "an IBFV 2.00 baseline file", "ascii")
    if not lines:
        raise InputError(src, None, "an IBFV 2.00 header line", "an empty file")
    head = lines[0].split()
    if len(head) != 5 or head[0] not in ("HDZF", "XYZF", "DIF_", "UVZF"):
        raise InputError(src, "line 1", "'COMP HHHHH FFFFF IDC YEAR' with COMP HDZF, XYZF, DIF_ or UVZF", lines[0])

    def number(tok: str, lineno: int) -> float:
        try:
            v = float(tok)
        except ValueError:
            raise InputError(src, f"line {lineno}", "a number", tok) from None
        return math.nan if v in (MISSING, NOT_OBSERVED, 999.0, DELTA_F_NOT_OBSERVED) else v

    sections: list[list[tuple[int, str]]] = [[], [], []]
    part = 0
    for i, line in enumerate(lines[1:], start=2):
        if line.strip() == "*" and part < 2:
            part += 1
            continue
        sections[part].append((i, line))
    observed, adopted, markers = [], [], []
    for i, line in sections[0]:
        tok = line.split()
        if len(tok) != 5:
            raise InputError(src, f"line {i}", "'DDD a b z s' (section one)", line)
        observed.append([float(int(tok[0]))] + [number(t, i) for t in tok[1:]])
    for i, line in sections[1]:
        tok = line.split()
        if len(tok) != 7:
            raise InputError(src, f"line {i}", "'DDD A B Z S DF m' (section two)", line)
        adopted.append([float(int(tok[0]))] + [number(t, i) for t in tok[1:6]])
        markers.append(tok[6])
    return {"components": head[0], "mean_h": float(head[1]), "mean_f": float(head[2]), "station": head[3],
            "year": int(head[4]), "observed": np.array(observed, float).reshape(-1, 5),
            "adopted": np.array(adopted, float).reshape(-1, 6), "markers": markers,
            "comments": [line for _, line in sections[2]]}

