"""Adjusted data: variometer H, E, Z (IAGA-2002 or ImagCDF) through an adjusted matrix to geographic X, Y, Z.

``fluxcal apply VARIO.min --calibration ADJUSTED.json --out ADJUSTED.min`` (contract section 9). Per
sample::

    [X, Y, Z, 1]^T = M @ [H, E, Z_vario, 1]^T        F_adjusted = F + pier_correction

with ``M`` the 4x4 affine matrix (row-major, nT; last row ``[0, 0, 0, 1]``): H the variometer's
magnetic-north-ish ordinate, E its east ordinate, Z down; X geographic north, Y geographic east, Z
down. This is what USGS geomag-algorithms' ``AdjustedMatrix.process`` computes (its F row replaced by
F plus the pier correction). A sample missing in any input ordinate is missing in every output
component (NaN in, NaN out, written as 99999.00 / ``FILLVAL``); a missing F stays missing.

Calibrations accepted (:meth:`AdjustedState.from_json`):

* fluxcal's ADJUSTED.json (``"kind": "observatory-adjusted"``, from ``fluxcal observatory adjusted
  fit``): ``matrix``, ``pier_correction`` and the ``covariance`` of the 12 affine parameters
  ``M11 .. M34`` (row-major), from which each output sample's 1-sigma follows; with a ``schedule``
  of several matrices each sample takes the matrix of the interval ``[starttime, endtime)`` that
  holds it (a sample in none of them is missing out, and counted);
* USGS's adjusted state (``{"matrix": 4x4, "pier_correction"}``, e.g. ``adjbou_state_.json``);
* USGS's legacy state (``{"PC", "M11" .. "Mnn"}``): n = 4 is the HEZ matrix, n = 3 a horizontal
  one, ``[H', E', 1] = M @ [H, E, 1]`` (e.g. ``adjbou_state_HE_.json``, the reversed polarity of
  H and E: USGS made ``BOU202005adj.min`` with it). A horizontal state keeps the element names H, E
  and passes Z through unchanged, as USGS's algorithm run with in- and output channels H, E does.
"""

from __future__ import annotations

import hashlib
import math
import os
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal.errors import InputError
from fluxcal.io.geomag import GeomagSeries

__all__ = ["AdjustedState", "adjust", "apply_adjusted_file"]

_PARAMS = tuple(f"M{r}{c}" for r in (1, 2, 3) for c in (1, 2, 3, 4))


@dataclass(frozen=True)
class _Piece:
    start_ns: int | None
    end_ns: int | None
    matrix: np.ndarray
    pier_correction: float
    covariance: np.ndarray | None


@dataclass(frozen=True)
class AdjustedState:
    """An adjusted matrix (or a schedule of them) with its pier correction.

    Attributes
    ----------
    matrix : ndarray, shape (4, 4) or (3, 3)
        ``[X, Y, Z, 1] = matrix @ [H, E, Z, 1]`` (nT), or a horizontal ``[H', E', 1] = matrix @ [H, E, 1]``.
    pier_correction : float, nT
        Added to F.
    covariance : ndarray, shape (12, 12), or None
        Of ``M11 .. M34`` (row-major; translations in nT, the rest dimensionless).
    source : str
        The calibration file.
    kind : {"fluxcal", "usgs", "usgs-legacy"}
        Which layout it was read from.
    pieces : tuple
        A schedule's matrices with their intervals (one piece without interval otherwise).
    sha256 : str
        Of the calibration file's bytes.
    """

    matrix: np.ndarray
    pier_correction: float
    covariance: np.ndarray | None
    source: str
    kind: str
    pieces: tuple[_Piece, ...]
    sha256: str = ""

    @property
    def horizontal(self) -> bool:
        """A 3x3 state acting on H, E only."""
        return self.matrix.shape == (3, 3)

    @property
    def inputs(self) -> tuple[str, ...]:
        """The variometer elements the matrix reads."""
        return ("H", "E") if self.horizontal else ("H", "E", "Z")

    @property
    def outputs(self) -> tuple[str, ...]:
        """The elements it gives."""
        return ("H", "E") if self.horizontal else ("X", "Y", "Z")

    @classmethod
    def from_json(cls, path: str | os.PathLike[str]) -> AdjustedState:
        """Read fluxcal's ADJUSTED.json or USGS's adjusted state (current or legacy layout).

        Raises
        ------
        InputError
            Not JSON; neither ``matrix`` + ``pier_correction`` nor ``PC`` + ``M11``...; a matrix not
            4x4 (3x3 legacy) of finite numbers with last row ``[0, ..., 0, 1]``; a covariance not
            12x12 finite symmetric; a schedule entry without valid times.
        """
        from fluxcal.io.limits import load_json, read_document

        src = str(path)
        doc = load_json(path, "adjusted-matrix JSON")
        digest = hashlib.sha256(read_document(path)).hexdigest()
        if not isinstance(doc, dict):
            raise InputError(src, None, "a JSON object (ADJUSTED.json or USGS's adjusted state)",
                             type(doc).__name__)
        if "matrix" in doc and "pier_correction" in doc:
            kind = "fluxcal" if doc.get("kind") == "observatory-adjusted" else "usgs"
            m = _matrix(doc["matrix"], src, "key 'matrix'", (4, 3) if kind == "usgs" else (4,))
            pc = _number(doc["pier_correction"], src, "key 'pier_correction'")
            cov = _covariance(doc.get("covariance"), src, "key 'covariance'") if m.shape == (4, 4) else None
            pieces: list[_Piece] = []
            sched = doc.get("schedule")
            if kind == "fluxcal" and isinstance(sched, list) and len(sched) > 1:
                for i, e in enumerate(sched):
                    where = f"key 'schedule', entry {i}"
                    if not isinstance(e, dict):
                        raise InputError(src, where, "an object", type(e).__name__)
                    if e.get("matrix") is None:
                        continue  # an interval the readings could not determine: its samples are missing out
                    pieces.append(_Piece(_time(e.get("starttime"), src, where + ", 'starttime'"),
                                         _time(e.get("endtime"), src, where + ", 'endtime'"),
                                         _matrix(e["matrix"], src, where + ", 'matrix'", (4,)),
                                         _number(e.get("pier_correction"), src, where + ", 'pier_correction'"),
                                         _covariance(e.get("covariance"), src, where + ", 'covariance'")))
            if not pieces:
                pieces = [_Piece(None, None, m, pc, cov)]
            return cls(m, pc, cov, src, kind, tuple(pieces), digest)
        if "PC" in doc and "M11" in doc:
            n = 4 if "M44" in doc else 3
            try:
                m = np.array([[float(doc[f"M{r + 1}{c + 1}"]) for c in range(n)] for r in range(n)])
            except KeyError as exc:
                raise InputError(src, f"key {exc.args[0]!r}", f"every M11 .. M{n}{n} of a legacy USGS state",
                                 "none") from None
            except (TypeError, ValueError):
                raise InputError(src, "keys 'M11' ..", "numbers", "a non-number") from None
            m = _matrix(m.tolist(), src, "keys 'M11' ..", (4, 3))
            pc = _number(doc["PC"], src, "key 'PC'")
            return cls(m, pc, None, src, "usgs-legacy", (_Piece(None, None, m, pc, None),), digest)
        raise InputError(src, None, "an adjusted matrix: 'matrix' and 'pier_correction' (ADJUSTED.json, USGS's "
                         "state) or 'PC' and 'M11'.. (USGS's legacy state)", f"keys {', '.join(map(str, doc))}")


def _number(v: Any, src: str, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise InputError(src, where, "a finite number (nT)", repr(v))
    return float(v)


def _matrix(v: Any, src: str, where: str, sizes: tuple[int, ...]) -> np.ndarray:
    try:
        m = np.array(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(src, where, "a square matrix of numbers", repr(v)[:60]) from None
    if m.ndim != 2 or m.shape[0] != m.shape[1] or m.shape[0] not in sizes:
        raise InputError(src, where, " or ".join(f"{n}x{n}" for n in sizes) + " (row-major, affine)",
                         f"shape {m.shape}")
    if not np.isfinite(m).all():
        raise InputError(src, where, "finite numbers", "NaN or infinity")
    last = np.zeros(m.shape[0])
    last[-1] = 1.0
    if not np.array_equal(m[-1], last):
        raise InputError(src, where, f"an affine matrix, last row {last.astype(int).tolist()}", m[-1].tolist())
    if abs(np.linalg.det(m[:-1, :-1])) < 1e-6:
        det = np.linalg.det(m[:-1, :-1])
        raise InputError(src, where, "an invertible linear part (|det| >= 1e-6)", f"det {det:.3g}")
    return m


def _covariance(v: Any, src: str, where: str) -> np.ndarray | None:
    if v is None:
        return None
    try:
        c = np.array(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(src, where, "a 12x12 matrix of numbers (M11 .. M34)", repr(v)[:60]) from None
    if c.shape != (12, 12) or not np.isfinite(c).all():
        raise InputError(src, where, "a finite 12x12 covariance of M11 .. M34", f"shape {c.shape}")
    if not np.allclose(c, c.T, rtol=1e-9, atol=0.0) or (np.diag(c) < 0).any():
        raise InputError(src, where, "a symmetric covariance with non-negative variances", "another matrix")
    return c


def _time(v: Any, src: str, where: str) -> int | None:
    if v is None:
        return None
    from fluxcal.io.tt2000 import TimeError, parse_iso

    try:  # offsets converted, a leap second its day's last ns, years outside 1678-2261 refused
        return parse_iso(str(v))[0]
    except TimeError as exc:
        raise InputError(src, where, exc.expected, repr(v)) from None


def adjust(series: GeomagSeries, state: AdjustedState) -> tuple[GeomagSeries, dict[str, Any]]:
    """Adjusted data of one variometer series.

    Parameters
    ----------
    series : GeomagSeries
        With elements H, E, Z (H, E for a horizontal state), nT; F (or S) optional, kept only when on the
        vector's times.
    state : AdjustedState

    Returns
    -------
    GeomagSeries
        X, Y, Z (or H', E', Z) and F (S) + pier correction, on the same times; the header and comments
        of ``series`` (updated by :func:`apply_adjusted_file`).
    dict
        ``outside``: samples in no interval of a schedule (missing out); ``sigma_nT``: per output
        element, the median over samples of the 1-sigma that the matrix covariance gives
        (``sqrt(v^T C_r v)``, v = [H, E, Z, 1]) when the state has a covariance, else None.

    Raises
    ------
    InputError
        An input element the matrix needs is not in the series.
    """
    need = state.inputs
    missing = [e for e in need if e not in series.elements]
    if missing:
        raise InputError(series.source or "VARIO", None,
                         f"variometer elements {', '.join(need)} (Reported {''.join(need)}...)",
                         f"{', '.join(series.elements) or 'no elements'} (columns {''.join(series.layout)})",
                         "adjusted matrices map variometer H, E, Z ordinates; convert D to E = H sin D first")
    n = series.time.shape[0]
    v = np.vstack([np.asarray(series.elements[e], dtype=np.float64) for e in need] + [np.ones(n)])
    out = np.full((len(need), n), np.nan)
    f_add = np.full(n, np.nan)
    sig = np.full((len(need), n), np.nan)
    t = series.time.astype("datetime64[ns]").astype(np.int64)
    covered = np.zeros(n, dtype=bool)
    for p in state.pieces:
        sel = np.ones(n, dtype=bool)
        if p.start_ns is not None:
            sel &= t >= p.start_ns
        if p.end_ns is not None:
            sel &= t < p.end_ns
        sel &= ~covered
        covered |= sel
        out[:, sel] = (p.matrix @ v[:, sel])[:-1]
        f_add[sel] = p.pier_correction
        if p.covariance is not None:
            for r in range(3):
                block = p.covariance[4 * r:4 * r + 4, 4 * r:4 * r + 4]
                vs = v[:, sel]
                sig[r, sel] = np.sqrt(np.clip(np.einsum("in,ij,jn->n", vs, block, vs), 0.0, None))
    elements: dict[str, np.ndarray] = dict(zip(state.outputs, out, strict=True))
    layout = list(state.outputs)
    if state.horizontal and "Z" in series.elements:
        elements["Z"] = np.asarray(series.elements["Z"], dtype=np.float64).copy()
        layout.append("Z")
    for scalar in ("F", "S"):  # the scalar instrument's total field (ImagCDF may call it S)
        if scalar in series.elements and series.scalar_time is None:
            elements[scalar] = np.asarray(series.elements[scalar], dtype=np.float64) + f_add
            layout.append(scalar)
    if state.horizontal:  # keep the file's own column order (USGS's reverse-polarity product)
        layout = [c for c in series.layout if c in elements or c == "NUL"]
    info: dict[str, Any] = {"outside": int((~covered).sum()), "sigma_nT": None}
    if any(p.covariance is not None for p in state.pieces):
        info["sigma_nT"] = {e: (float(np.nanmedian(sig[r])) if np.isfinite(sig[r]).any() else None)
                            for r, e in enumerate(state.outputs)}
    return series.with_elements(elements, tuple(layout)), info


_OUT_SUFFIXES = (".min", ".sec", ".hor", ".day", ".txt", ".iaga", ".cdf")


def apply_adjusted_file(vario: str | os.PathLike[str], calibration: str | os.PathLike[str],
                        out: str | os.PathLike[str], version: str, compression: int | None = None) -> dict[str, Any]:
    """``fluxcal apply VARIO --calibration ADJUSTED.json --out ADJUSTED``: read, adjust, write, summarise.

    ``VARIO`` is IAGA-2002 or ImagCDF (by content); the output format follows ``out``'s name
    (``.cdf``: ImagCDF, ``.min``/``.sec``: IAGA-2002). The output header says what was done:
    ``Reported`` XYZF (for a HEZ matrix), ``Data Type`` adjusted (ImagCDF ``PublicationLevel`` 2), and
    comment lines naming the calibration, its SHA-256 and fluxcal's version.

    Returns
    -------
    dict
        ``input``, ``output``, ``calibration``, ``records``, ``missing`` per output element,
        ``outside_schedule``, ``sigma_nT`` (median per element, or None), ``pier_correction``.
    """
    from fluxcal.io.geomag import output_format, read_geomag, write_geomag

    output_format(out)  # a name that says the format, before any work
    state = AdjustedState.from_json(calibration)
    series = read_geomag(vario)
    adjusted, info = adjust(series, state)
    name = Path(str(calibration)).name
    how = ("[X,Y,Z,1] = M [H,E,Z,1]" if not state.horizontal else "[H',E',1] = M [H,E,1]")
    note = (f"Adjusted by fluxcal {version}: {how} with {name} (sha256 {state.sha256[:16]}), "
            f"F + pier correction {state.pier_correction:g} nT.")
    if info["sigma_nT"]:
        note += " Median 1-sigma from the matrix covariance: " + ", ".join(
            f"{k} {v:.2g} nT" for k, v in info["sigma_nT"].items() if v is not None) + "."
    header = dict(adjusted.header)
    if series.format == "IAGA-2002":
        key = next((k for k in header if k.replace(" ", "").lower() == "datatype"), "Data Type")
        header[key] = "adjusted"
    else:
        header["PublicationLevel"] = "2"
    comments = tuple(adjusted.comments) + tuple(textwrap.wrap(note, 66))
    adjusted = adjusted.with_elements(adjusted.elements, adjusted.layout, header=header, comments=comments,
                                      source="")
    write_geomag(out, adjusted, compression=compression)
    return {"input": str(vario), "output": str(out), "calibration": str(calibration), "calibration_kind": state.kind,
            "records": int(adjusted.time.shape[0]), "elements": [c for c in adjusted.layout if c != "NUL"],
            "missing": adjusted.missing(), "outside_schedule": info["outside"], "sigma_nT": info["sigma_nT"],
            "pier_correction": state.pier_correction}
