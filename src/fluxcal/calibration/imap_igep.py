"""Temperature-dependent matrices of IMAP MAG from its ground-calibration tables (IGEP, issue 22 item 6).

The tables (package data ``fluxcal/data/imap/igep/``, MIT licence of Imperial College's
MAG-Data-Visualization beside them) give, per flight model (FM5 = MAGo outboard, FM4 = MAGi
inboard), range 0-3 and three temperatures (room, cool, cold), the lower-triangular "reduced
transfer matrix" ``T`` (misalignment and scale together, dimensionless) that IMAP's L1B matrix is
made of::

    M[:, :, r] = T_room(sensor, r) · s_r          s = 2.13618, 0.072, 0.01854, 0.00453 nT/count

(``MFOTOURFO``/``MFITOURFI`` of ``imap_mag_l1b-calibration_20240229_v002.cdf`` equal this product
bit for bit in float64; :func:`igep_table` checks it).  Frames and signs are IMAP's L1B:
``B = M c'`` maps counts on the measurement axes (MFO/MFI) to the sensor's unit reference frame
(URFO/URFI) in nT.

Temperature model (per element ``(p, j)``, anchored at the room point)::

    M(T) = M_room + K (T − T_room)        K = s_r · Σ_k d_k (T_k − T_room) / Σ_k d_k²,   d_k = T_k − T_room

over the non-room points ``k`` (cool, cold) that are real measurements.  Why linear and anchored:
three temperatures are three points per element; a quadratic passes through all three, leaves no
residual and so no sigma, and would be a confident curve on no evidence; a straight line through
the room point (which must stay IMAP's L1B matrix exactly, the calibration IMAP flies) and
least squares over the other two leaves one degree of freedom, whose residual gives the sigma::

    Σ_K[pj, ql] = (Σ_k e_k,pj e_k,ql) / (n − 1) / Σ_k d_k²      (e: residuals, n = number of non-room points)

One degree of freedom makes that sigma itself uncertain (a χ² with 1 dof: the true value may be
several times larger or smaller); the nominal temperatures of the tables (about 20/−10/−20 °C for FM5,
26/0/−30 °C for FM4) have no stated uncertainty, which is not in the sigma.  Identity placeholder
files (scale 1, identity matrix, zero offsets: FM4 r0 cold and cool, FM4 r1 cool, FM5 r0 and r1
cold) are not measurements and are excluded, not fitted: with one real non-room point the slope is
the two-point line and its sigma is undetermined (no covariance, named in the provenance); with
none (FM4 range 0) the range has no matrix term.  The structural zeros (upper triangle) stay zero.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal.errors import InputError

__all__ = [
    "FLIGHT_MODELS",
    "FULL_SCALE_COUNTS",
    "NOMINAL_SCALE_NT",
    "TEMPERATURES_C",
    "IgepRangeFit",
    "IgepTable",
    "builtin_igep_dir",
    "fit_range",
    "format_igep_table",
    "igep_calibration",
    "igep_fits",
    "igep_table",
    "read_igep_table",
]

#: IMAP sensor -> flight model of the tables
FLIGHT_MODELS = {"MAGo": "fm5", "MAGi": "fm4"}
#: nominal scale per range, nT/count (the table's dimensionless matrix times this is IMAP's L1B matrix)
NOMINAL_SCALE_NT = (2.13618, 0.072, 0.01854, 0.00453)
#: the tables' nominal temperatures, °C (their README: "approx.")
TEMPERATURES_C = {"MAGo": {"room": 20.0, "cool": -10.0, "cold": -20.0},
                  "MAGi": {"room": 26.0, "cool": 0.0, "cold": -30.0}}
#: magnitude of a full-scale count of the 16-bit ADC
FULL_SCALE_COUNTS = 32768.0
_POINTS = ("room", "cool", "cold")


@dataclass(frozen=True)
class IgepTable:
    """One IGEP file: ``scale`` (3,) per-axis scale, ``matrix`` (3, 3) reduced transfer matrix (dimensionless),
    ``offsets`` (3,); ``placeholder`` True for an identity file (scale 1, identity, zero offsets)."""

    source: str
    scale: np.ndarray
    matrix: np.ndarray
    offsets: np.ndarray

    @property
    def placeholder(self) -> bool:
        return bool(np.all(self.scale == 1) and np.all(self.matrix == np.eye(3)) and np.all(self.offsets == 0))


def builtin_igep_dir() -> Path:
    """The folder of the tables shipped in fluxcal's package data."""
    return Path(str(resources.files("fluxcal.data") / "imap" / "igep"))


def read_igep_table(path: str | os.PathLike[str]) -> IgepTable:
    """Read one ``fm{4,5}_r{0..3}_t{room,cool,cold}.txt`` file (five lines of three comma-separated numbers).

    Raises
    ------
    InputError
        Naming the file and line when a line is missing or not three finite numbers, or the matrix is not
        lower-triangular, or the scale is not (1, 1, 1) (the matrix carries the scale).
    """
    src = str(path)
    try:
        lines = [ln for ln in Path(path).read_text().splitlines() if ln.strip()]
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(src, None, "a readable text file", type(exc).__name__) from None
    if len(lines) != 5:
        raise InputError(src, None, "5 lines (scale, three matrix rows, offsets)", f"{len(lines)} lines")
    rows = []
    for i, ln in enumerate(lines, 1):
        parts = [p.strip() for p in ln.split(",")]
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise InputError(src, f"line {i}", "three comma-separated numbers", ln.strip()) from None
        if len(vals) != 3 or not all(np.isfinite(vals)):
            raise InputError(src, f"line {i}", "three finite comma-separated numbers", ln.strip())
        rows.append(vals)
    a = np.array(rows)
    t = IgepTable(src, a[0], a[1:4], a[4])
    if np.any(np.triu(t.matrix, 1) != 0):
        raise InputError(src, "lines 2-4", "a lower-triangular matrix", "non-zero entries above the diagonal")
    if np.any(t.scale != 1):
        raise InputError(src, "line 1", "the per-axis scale 1,1,1", lines[0].strip())
    return t


@dataclass(frozen=True)
class IgepRangeFit:
    """The temperature model of one sensor and range (all matrices in nT/count, frames MFO/MFI -> URFO/URFI).

    Attributes
    ----------
    sensor, range_index
    reference_C : float
        The room temperature (the anchor).
    matrix : ndarray (3, 3)
        ``T_room · s_r``: IMAP's L1B matrix.
    slope : ndarray (3, 3), nT/count/°C
    slope_cov : ndarray (9, 9) or None
        Row-major covariance of ``slope``; None where undetermined (fewer than two real non-room points).
    dof : int
        Residual degrees of freedom (1 with both cool and cold, else 0).
    points : dict
        ``label -> (T °C, matrix (3, 3))`` of the points used (room included).
    excluded : tuple of str
        The placeholder points left out.
    residuals : dict
        ``label -> (3, 3)`` data − model at each non-room point used, nT/count.
    """

    sensor: str
    range_index: int
    reference_C: float
    matrix: np.ndarray
    slope: np.ndarray
    slope_cov: np.ndarray | None
    dof: int
    points: dict[str, tuple[float, np.ndarray]]
    excluded: tuple[str, ...]
    residuals: dict[str, np.ndarray]

    def matrix_at(self, temperature_C: float) -> np.ndarray:
        """``M(T)`` (3, 3), nT/count."""
        return self.matrix + self.slope * (float(temperature_C) - self.reference_C)

    def full_scale_change(self, temperature_C: float) -> tuple[float, float]:
        """Largest change of an L1B component at full scale, ``max_c max_p |(M(T) − M_room) c|_p`` over the
        corners ``c = (±32768, ±32768, ±32768)`` counts, and its sigma at that corner (NaN where undetermined), nT."""
        dm = self.slope * (float(temperature_C) - self.reference_C)
        p = int(np.argmax(np.abs(dm).sum(axis=1)))
        c = FULL_SCALE_COUNTS * np.where(dm[p] < 0, -1.0, 1.0)
        change = float(abs(dm[p] @ c))
        if self.slope_cov is None:
            return change, float("nan")
        j = np.zeros(9)
        j[3 * p:3 * p + 3] = c * (float(temperature_C) - self.reference_C)
        return change, float(np.sqrt(max(j @ self.slope_cov @ j, 0.0)))


def fit_range(sensor: str, range_index: int, tables: dict[str, IgepTable],
              temperatures_C: dict[str, float] | None = None) -> IgepRangeFit:
    """The anchored linear temperature model of one sensor and range (module docstring), from its tables.

    Parameters
    ----------
    sensor : {"MAGo", "MAGi"}
    range_index : int, 0-3
    tables : dict
        ``"room"``, ``"cool"``, ``"cold"`` -> :class:`IgepTable` (room required).
    temperatures_C : dict, optional
        The points' temperatures (default :data:`TEMPERATURES_C` of the sensor).
    """
    temps = TEMPERATURES_C[sensor] if temperatures_C is None else temperatures_C
    scale = NOMINAL_SCALE_NT[range_index]
    room = tables["room"]
    if room.placeholder:
        raise InputError(room.source, None, "a measured room-temperature table", "an identity placeholder")
    m0 = room.matrix * scale
    t0 = float(temps["room"])
    used = [k for k in _POINTS[1:] if k in tables and not tables[k].placeholder]
    excluded = tuple(k for k in _POINTS[1:] if k in tables and tables[k].placeholder)
    d = np.array([float(temps[k]) - t0 for k in used])
    y = np.array([tables[k].matrix * scale - m0 for k in used]).reshape(len(used), 9)
    slope = np.zeros(9)
    cov = None
    resid: dict[str, np.ndarray] = {}
    if used:
        sdd = float(d @ d)
        slope = (d @ y) / sdd
        e = y - d[:, None] * slope[None]
        resid = {k: e[i].reshape(3, 3) for i, k in enumerate(used)}
        if len(used) > 1:
            cov = (e.T @ e) / (len(used) - 1) / sdd
    points = {"room": (t0, m0), **{k: (float(temps[k]), tables[k].matrix * scale) for k in used}}
    return IgepRangeFit(sensor, range_index, t0, m0, slope.reshape(3, 3), cov, max(len(used) - 1, 0), points,
                        excluded, resid)


def igep_fits(directory: str | os.PathLike[str] | None = None) -> dict[str, dict[int, IgepRangeFit]]:
    """Every sensor's and range's :class:`IgepRangeFit` from the tables in ``directory`` (default: package data)."""
    base = builtin_igep_dir() if directory is None else Path(directory)
    out: dict[str, dict[int, IgepRangeFit]] = {}
    for sensor, fm in FLIGHT_MODELS.items():
        out[sensor] = {}
        for r in range(len(NOMINAL_SCALE_NT)):
            tabs = {}
            for k in _POINTS:
                p = base / f"{fm}_r{r}_t{k}.txt"
                if p.exists():
                    tabs[k] = read_igep_table(p)
                elif k == "room":
                    raise InputError(str(p), None, "the room-temperature table of this sensor and range", "no file")
            out[sensor][r] = fit_range(sensor, r, tabs)
    return out


def igep_calibration(directory: str | os.PathLike[str] | None = None,
                     l1b_calibration: str | os.PathLike[str] | None = None) -> Any:
    """A fluxcal :class:`~fluxcal.calibration.model.Calibration` of IMAP MAG whose matrix depends on temperature.

    Everything but the matrices (sensors, frames, count limits, time shifts OTS/ITS, validity, version) is
    that of IMAP's L1B calibration CDF ``l1b_calibration`` (default: the one shipped with fluxcal); per
    range ``matrix`` is the room table times the nominal scale (equal to the CDF's), with
    ``temperature_reference_C`` the room temperature, ``matrix_slope_per_C`` and ``matrix_slope_cov`` the
    anchored linear fit (module docstring).  A range without a real non-room point keeps no matrix term.
    At ``T = T_room`` (or without a temperature) it applies exactly as the CDF does.
    """
    from dataclasses import replace

    from fluxcal.calibration.imap import builtin_calibration_path, from_imap_cdf

    base = from_imap_cdf(builtin_calibration_path() if l1b_calibration is None else l1b_calibration)
    fits = igep_fits(directory)
    sensors = {}
    undetermined, no_term, excluded = [], [], []
    for name, sc in base.sensors.items():
        ranges = {}
        for r, rc in sc.ranges.items():
            f = fits[name][r]
            excluded += [f"{name} r{r} {k}" for k in f.excluded]
            if f.dof == 0 and not f.residuals:
                no_term.append(f"{name} r{r}")
                ranges[r] = replace(rc, matrix=f.matrix)
                continue
            if f.slope_cov is None:
                undetermined.append(f"{name} r{r}")
            ranges[r] = replace(rc, matrix=f.matrix, temperature_reference_C=f.reference_C,
                                matrix_slope_per_C=f.slope, matrix_slope_cov=f.slope_cov)
        sensors[name] = replace(sc, ranges=ranges)
    prov = dict(base.provenance)
    prov.update({"kind": "IMAP MAG L1B calibration with IGEP ground temperature model",
                 "temperature_model": "M(T) = M_room + K (T - T_room), K by least squares through the room point "
                                      "over the cool and cold tables; sigma from the residual (1 dof)",
                 "igep_tables": str(builtin_igep_dir() if directory is None else directory),
                 "igep_temperatures_C": {k: dict(v) for k, v in TEMPERATURES_C.items()},
                 "placeholders_excluded": excluded,
                 "slope_sigma_undetermined": undetermined,
                 "no_temperature_term": no_term})
    return replace(base, sensors=sensors, provenance=prov)


def igep_table(directory: str | os.PathLike[str] | None = None,
               l1b_calibration: str | os.PathLike[str] | None = None,
               at_C: float = -20.0) -> list[dict[str, Any]]:
    """Per sensor and range: the room point against IMAP's L1B CDF, the residuals, sigmas and the change at ``at_C``.

    Rows: ``sensor``, ``range``, ``points`` (used), ``excluded``, ``room_max_abs_diff`` (nT/count, model at
    T_room − CDF matrix), ``room_exact`` (bitwise), ``resid_ppm`` (label -> max |residual| / s_r · 1e6, i.e.
    in ppm of the nominal scale), ``slope_ppm_per_C`` (max |K| / s_r · 1e6), ``sigma_ppm_per_C`` (max σ_K /
    s_r · 1e6, NaN where undetermined), ``full_scale_nT`` (32768 · s_r), ``change_nT``, ``change_sigma_nT``
    at ``at_C`` (:meth:`IgepRangeFit.full_scale_change`).
    """
    from fluxcal.calibration.imap import builtin_calibration_path, read_imap_calibration_cdf

    cdf = read_imap_calibration_cdf(builtin_calibration_path() if l1b_calibration is None else l1b_calibration)
    rows = []
    for sensor, per in igep_fits(directory).items():
        for r, f in per.items():
            s = NOMINAL_SCALE_NT[r]
            mc = cdf.sensors[sensor].matrices[r]
            m_room = f.matrix_at(f.reference_C)
            sig = float("nan") if f.slope_cov is None else float(np.sqrt(np.diag(f.slope_cov)).max())
            ch, chs = f.full_scale_change(at_C)
            rows.append({"sensor": sensor, "range": r, "points": tuple(f.points), "excluded": f.excluded,
                         "room_max_abs_diff": float(np.abs(m_room - mc).max()),
                         "room_exact": bool(np.array_equal(m_room, mc)),
                         "resid_ppm": {k: float(np.abs(e).max() / s * 1e6) for k, e in f.residuals.items()},
                         "slope_ppm_per_C": float(np.abs(f.slope).max() / s * 1e6),
                         "sigma_ppm_per_C": sig / s * 1e6, "full_scale_nT": FULL_SCALE_COUNTS * s,
                         "change_nT": ch, "change_sigma_nT": chs})
    return rows


def format_igep_table(rows: list[dict[str, Any]] | None = None) -> str:
    """:func:`igep_table` as a Markdown table (the one in docs/imap.md)."""
    import math

    rows = igep_table() if rows is None else rows
    out = ["| sensor | range | points used (excluded placeholders) | room point − L1B CDF | "
           "max residual, ppm of scale (cool / cold) | max slope, ppm/°C | max σ(slope), ppm/°C | "
           "full scale, nT | ΔB at −20 °C at full scale, nT (σ) |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        res = " / ".join(f"{r['resid_ppm'][k]:.0f}" if k in r["resid_ppm"] else "—" for k in ("cool", "cold"))
        sig = "undetermined" if math.isnan(r["sigma_ppm_per_C"]) else f"{r['sigma_ppm_per_C']:.1f}"
        chs = "undetermined" if math.isnan(r["change_sigma_nT"]) else f"{r['change_sigma_nT']:.3f}"
        room = "0.0 (bitwise)" if r["room_exact"] else f"{r['room_max_abs_diff']:.3g}"
        ch = "no term" if len(r["points"]) == 1 else f"{r['change_nT']:.3f} ({chs})"
        sens = f"{r['sensor']} ({FLIGHT_MODELS[r['sensor']].upper()})"
        out.append(f"| {sens} | {r['range']} | {', '.join(r['points'])} ({', '.join(r['excluded']) or 'none'}) | "
                   f"{room} | {res} | {r['slope_ppm_per_C']:.1f} | {sig} | {r['full_scale_nT']:.1f} | {ch} |")
    return "\n".join(out)
