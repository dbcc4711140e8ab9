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

import contextlib
import hashlib
import math
import os
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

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
    adjusted, outside, sig = _adjust_parts(series, state)
    info: dict[str, Any] = {"outside": outside, "sigma_nT": None}
    if sig is not None:
        info["sigma_nT"] = {e: (float(np.nanmedian(sig[r])) if np.isfinite(sig[r]).any() else None)
                            for r, e in enumerate(state.outputs)}
    return adjusted, info


def _block_template(reader: Any, state: AdjustedState) -> GeomagSeries:
    """The output layout of a block reader's series (its head adjusted); where the state refuses the
    elements, every block is read first, so that a fault of the data is refused before, as when the file
    is read whole."""
    try:
        return _adjust_parts(reader.head, state)[0]
    except InputError:
        for _ in reader:
            pass
        raise


def _adjust_parts(series: GeomagSeries, state: AdjustedState) -> tuple[GeomagSeries, int, np.ndarray | None]:
    """:func:`adjust` before the summary: the adjusted series, the samples outside the schedule and the
    per-sample 1-sigma (shape (len(outputs), N), NaN where none; None without a covariance).

    Every output sample is a function of its own input sample alone, and the same double whether the
    series is whole or one block of it: the matrix product is taken over all the block's columns (numpy's
    product with BLAS gives each column the same double for any number of columns from two up, but a
    one-column product rounds otherwise, so a single sample is doubled), the 1-sigma's quadratic form is
    elementwise (``einsum``), the rest elementwise.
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
    vv = np.repeat(v, 2, axis=1) if n == 1 else v
    out = np.full((len(need), n), np.nan)
    f_add = np.full(n, np.nan)
    with_sigma = any(p.covariance is not None for p in state.pieces)
    sig = np.full((len(need), n), np.nan) if with_sigma else None
    t = series.time.astype("datetime64[ns]").astype(np.int64)
    covered = np.zeros(n, dtype=bool)
    for p in state.pieces:
        sel = np.ones(n, dtype=bool)
        if p.start_ns is not None:
            sel &= t >= p.start_ns
        if p.end_ns is not None:
            sel &= t < p.end_ns
        sel &= ~covered
        if not sel.any():
            continue
        covered |= sel
        out[:, sel] = (p.matrix @ vv)[:-1, :n][:, sel]
        f_add[sel] = p.pier_correction
        if p.covariance is not None and sig is not None:
            vs = v[:, sel]
            for r in range(3):
                block = p.covariance[4 * r:4 * r + 4, 4 * r:4 * r + 4]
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
    return series.with_elements(elements, tuple(layout)), int((~covered).sum()), sig


_OUT_SUFFIXES = (".min", ".sec", ".hor", ".day", ".txt", ".iaga", ".cdf")


def apply_adjusted_file(vario: str | os.PathLike[str], calibration: str | os.PathLike[str],
                        out: str | os.PathLike[str], version: str, compression: int | None = None,
                        block_rows: int | None = None) -> dict[str, Any]:
    """``fluxcal apply VARIO --calibration ADJUSTED.json --out ADJUSTED``: read, adjust, write, summarise.

    ``VARIO`` is IAGA-2002 or ImagCDF (by content); the output format follows ``out``'s name
    (``.cdf``: ImagCDF, ``.min``/``.sec``: IAGA-2002). The output header says what was done:
    ``Reported`` XYZF (for a HEZ matrix), ``Data Type`` adjusted (ImagCDF ``PublicationLevel`` 2), and
    comment lines naming the calibration, its SHA-256 and fluxcal's version.

    IAGA-2002 to IAGA-2002 goes in blocks of ``block_rows`` data lines (None: the default
    :data:`fluxcal.io.iaga2002.BLOCK_ROWS`; memory bounded by the block, not the file), and so does every
    other pair without ``compression`` where an ImagCDF input is one :class:`fluxcal.io.imagcdf.ImagcdfBlocks`
    takes (uncompressed variables, scalar elements on the vector's times): the same output bytes and summary
    as the whole file at once (``block_rows=0``). The other cases (a compressed CDF, F on times of its own,
    ``compression``) read and write the whole file.

    Returns
    -------
    dict
        ``input``, ``output``, ``calibration``, ``records``, ``missing`` per output element,
        ``outside_schedule``, ``sigma_nT`` (median per element, or None), ``pier_correction``.
    """
    from fluxcal.io.geomag import output_format, read_geomag, sniff, write_geomag

    fmt = output_format(out)  # a name that says the format, before any work
    state = AdjustedState.from_json(calibration)
    kind = sniff(vario) if block_rows != 0 and not compression else None
    if kind is not None:
        from fluxcal.io.iaga2002 import BLOCK_ROWS, IagaBlocks
        from fluxcal.io.imagcdf import ImagcdfBlocks

        rows = block_rows or BLOCK_ROWS
        reader: Any = (ImagcdfBlocks.open(vario, rows) if kind == "ImagCDF"
                       else IagaBlocks(vario, rows) if kind == "IAGA-2002" else None)
        if reader is not None:
            if fmt == "IAGA-2002":
                return _apply_iaga_blocks(reader, vario, calibration, out, version, state)
            return _apply_imagcdf_blocks(reader, vario, calibration, out, version, state)
    series = read_geomag(vario)
    adjusted, info = adjust(series, state)
    header, comments = _output_header(adjusted, series.format, state, info["sigma_nT"], calibration, version)
    adjusted = adjusted.with_elements(adjusted.elements, adjusted.layout, header=header, comments=comments,
                                      source="")
    write_geomag(out, adjusted, compression=compression)
    return _summary(vario, out, calibration, state, int(adjusted.time.shape[0]),
                    [c for c in adjusted.layout if c != "NUL"], adjusted.missing(), info)


def _output_header(adjusted: GeomagSeries, fmt: str, state: AdjustedState, sigma: dict[str, Any] | None,
                   calibration: str | os.PathLike[str], version: str) -> tuple[dict[str, Any], tuple[str, ...]]:
    """The output's header (``Data Type`` adjusted / ``PublicationLevel`` 2) and comments (the input's and
    the note of what was done: calibration, its SHA-256, fluxcal's version, the median 1-sigma)."""
    name = Path(str(calibration)).name
    how = ("[X,Y,Z,1] = M [H,E,Z,1]" if not state.horizontal else "[H',E',1] = M [H,E,1]")
    note = (f"Adjusted by fluxcal {version}: {how} with {name} (sha256 {state.sha256[:16]}), "
            f"F + pier correction {state.pier_correction:g} nT.")
    if sigma:
        note += " Median 1-sigma from the matrix covariance: " + ", ".join(
            f"{k} {v:.2g} nT" for k, v in sigma.items() if v is not None) + "."
    header = dict(adjusted.header)
    if fmt == "IAGA-2002":
        key = next((k for k in header if k.replace(" ", "").lower() == "datatype"), "Data Type")
        header[key] = "adjusted"
    else:
        header["PublicationLevel"] = "2"
    return header, tuple(adjusted.comments) + tuple(textwrap.wrap(note, 66))


def _summary(vario: str | os.PathLike[str], out: str | os.PathLike[str], calibration: str | os.PathLike[str],
             state: AdjustedState, records: int, elements: list[str], missing: dict[str, int],
             info: dict[str, Any]) -> dict[str, Any]:
    return {"input": str(vario), "output": str(out), "calibration": str(calibration), "calibration_kind": state.kind,
            "records": records, "elements": elements, "missing": missing, "outside_schedule": info["outside"],
            "sigma_nT": info["sigma_nT"], "pier_correction": state.pier_correction}


def _apply_iaga_blocks(reader: Any, vario: str | os.PathLike[str], calibration: str | os.PathLike[str],
                       out: str | os.PathLike[str], version: str, state: AdjustedState) -> dict[str, Any]:
    """IAGA-2002 out, a block of rows at a time (``reader``: :class:`fluxcal.io.iaga2002.IagaBlocks` or
    :class:`fluxcal.io.imagcdf.ImagcdfBlocks`).

    From IAGA-2002 without a covariance the header is known before the data: it is written, then each
    block's rows, to the temporary output file (:func:`fluxcal.io.atomic.atomic_write`: renamed into place
    only when complete). With one, the header's note holds the median 1-sigma over all samples (and from
    ImagCDF, its ``Data Interval Type`` the median sample interval): the rows go to an unnamed spool file
    and each element's finite 1-sigmas (the sample intervals) as float64 to another, the medians are
    selected exactly from those files (:func:`_spooled_median`), then the header and the spooled rows are
    copied into the output. Faults are refused in the whole-file path's order where they are of different
    kinds: the data's (every block read) before a missing input element or a value too wide to write.
    """
    import shutil
    import tempfile

    from fluxcal.io.atomic import atomic_write
    from fluxcal.io.iaga2002 import iaga_head, iaga_layout, iaga_rows

    with reader:
        template = _block_template(reader, state)
        elements = [c for c in template.layout if c != "NUL"]
        missing = dict.fromkeys(template.elements, 0)
        layout = iaga_layout(out, template)
        with_sigma = any(p.covariance is not None for p in state.pieces)
        info: dict[str, Any] = {"outside": 0, "sigma_nT": None}
        records = 0
        late: InputError | None = None  # a value the format cannot hold: refused after the data are read

        from_cdf = template.format == "ImagCDF"
        last: int | None = None  # the previous block's last time (ns), for the sample intervals
        steps = 0

        def finish(sigma: dict[str, Any] | None, interval_s: float | None = None) -> bytes:
            header, comments = _output_header(template, template.format, state, sigma, calibration, version)
            return iaga_head(template.with_elements(template.elements, template.layout, header=header,
                                                    comments=comments, source=""), layout, interval_s)

        with atomic_write(out, "wb") as fh, contextlib.ExitStack() as spools:
            rows_fh: IO[Any] = fh
            folder = Path(out).absolute().parent  # beside the output (made by atomic_write when new)
            if with_sigma or from_cdf:
                rows_fh = spools.enter_context(tempfile.TemporaryFile(dir=folder))
                sig_fh = [spools.enter_context(tempfile.TemporaryFile(dir=folder)) for _ in state.outputs]
                sig_n = [0] * len(state.outputs)
                step_fh = spools.enter_context(tempfile.TemporaryFile(dir=folder))
            else:
                fh.write(finish(None))
            for block in reader:
                if from_cdf and block.time.shape[0]:
                    ti = block.time.astype(np.int64)
                    d = np.diff(ti) if last is None else np.diff(np.concatenate([[last], ti]))
                    step_fh.write(d.astype(np.float64).data)
                    steps += d.shape[0]
                    last = int(ti[-1])
                adjusted, outside, sig = _adjust_parts(block, state)
                records += block.time.shape[0]
                info["outside"] += outside
                for key, count in adjusted.missing().items():
                    missing[key] += count
                if late is None:
                    try:
                        rows_fh.write(iaga_rows(out, adjusted, layout).data)
                    except InputError as exc:
                        late = exc
                if sig is not None:
                    for r, f in enumerate(sig_fh):
                        good = sig[r][np.isfinite(sig[r])]
                        f.write(good.data)
                        sig_n[r] += good.shape[0]
            if late is not None:
                raise late
            if with_sigma or from_cdf:
                if with_sigma:
                    info["sigma_nT"] = {e: _spooled_median(f, m) for e, f, m in zip(state.outputs, sig_fh, sig_n,
                                                                                     strict=True)}
                step = _spooled_median(step_fh, steps) if from_cdf else None  # the median sample interval, ns
                fh.write(finish(info["sigma_nT"], None if step is None else step / 1e9))
                rows_fh.seek(0)
                shutil.copyfileobj(rows_fh, fh, 1 << 20)
    return _summary(vario, out, calibration, state, records, elements, missing, info)


def _apply_imagcdf_blocks(reader: Any, vario: str | os.PathLike[str], calibration: str | os.PathLike[str],
                          out: str | os.PathLike[str], version: str, state: AdjustedState) -> dict[str, Any]:
    """ImagCDF out, a block of records at a time (``reader``: :class:`fluxcal.io.imagcdf.ImagcdfBlocks` or
    :class:`fluxcal.io.iaga2002.IagaBlocks`).

    A CDF's global attributes come before its variables, and the note of what was done (with the median
    1-sigma) is one of them: each output variable (the TT2000 times, each element with ``FILLVAL`` for a
    missing sample) and each element's finite 1-sigmas are spooled to unnamed files beside the output; then
    :func:`fluxcal.io.imagcdf.write_imagcdf` writes the file from them, one data block per variable as for
    arrays (the same bytes). Refusal order as :func:`_apply_iaga_blocks`.
    """
    import tempfile

    from fluxcal.io.imagcdf import FILL, _Spooled, write_imagcdf
    from fluxcal.io.tt2000 import TimeError, datetime64_to_tt2000

    with reader, contextlib.ExitStack() as spools:
        template = _block_template(reader, state)
        folder = Path(out).absolute().parent
        where = str(folder) if folder.is_dir() else None

        def spool() -> Any:
            return spools.enter_context(tempfile.TemporaryFile(dir=where))

        codes = [c for c in template.layout if c != "NUL"]
        files = {"time": spool(), **{c: spool() for c in codes}}
        with_sigma = any(p.covariance is not None for p in state.pieces)
        sig_fh = [spool() for _ in state.outputs] if with_sigma else []
        sig_n = [0] * len(sig_fh)
        missing = dict.fromkeys(template.elements, 0)
        info: dict[str, Any] = {"outside": 0, "sigma_nT": None}
        records = 0
        for block in reader:
            adjusted, outside, sig = _adjust_parts(block, state)
            try:
                tt = datetime64_to_tt2000(adjusted.time)
            except TimeError as exc:  # pragma: no cover - times read from TT2000 convert back
                raise InputError(str(out), f"record {records + exc.index}", exc.expected, exc.shown) from None
            files["time"].write(np.ascontiguousarray(tt, dtype=np.int64).data)
            for c in codes:
                v = np.asarray(adjusted.elements[c], dtype=np.float64)
                files[c].write(np.where(np.isnan(v), FILL, v).data)
            records += block.time.shape[0]
            info["outside"] += outside
            for key, count in adjusted.missing().items():
                missing[key] += count
            if sig is not None:
                for r, f in enumerate(sig_fh):
                    good = sig[r][np.isfinite(sig[r])]
                    f.write(good.data)
                    sig_n[r] += good.shape[0]
        if with_sigma:
            info["sigma_nT"] = {e: _spooled_median(f, m) for e, f, m in zip(state.outputs, sig_fh, sig_n, strict=True)}
        header, comments = _output_header(template, template.format, state, info["sigma_nT"], calibration, version)
        result = template.with_elements(template.elements, template.layout, header=header, comments=comments,
                                        source="")
        data = {k: _Spooled(f, np.int64 if k == "time" else np.float64, records) for k, f in files.items()}
        write_imagcdf(out, result, spooled=data)
    return _summary(vario, out, calibration, state, records, codes, missing, info)


#: Values gathered in memory at most to select an order statistic of a spooled array (512 kB).
_SELECT_BUDGET = 1 << 16


def _spooled_median(fh: Any, n: int) -> float | None:
    """The median of the ``n`` finite, non-negative float64 values written to the file ``fh``, exactly
    :func:`numpy.nanmedian`'s (the mean of the two middle values for even ``n``), in bounded memory.

    Each middle order statistic is found by radix selection on the values' bit patterns (monotonic for
    non-negative doubles): 16 bits per pass over the file until at most :data:`_SELECT_BUDGET` candidates
    remain, which are then partitioned in memory.
    """
    if n == 0:
        return None
    picks = [_select(fh, n, k) for k in sorted({(n - 1) // 2, n // 2})]
    return float(np.median(np.array(picks)))


def _spool_pieces(fh: Any) -> Any:
    fh.seek(0)
    while True:
        raw = fh.read(8 << 15)
        if not raw:
            return
        yield np.frombuffer(raw, np.float64)


def _select(fh: Any, n: int, k: int) -> float:
    """The ``k``-th smallest (0-based) of the ``n`` values spooled in ``fh`` (see :func:`_spooled_median`)."""
    shift, prefix, below, count = 64, 0, 0, n  # candidates: keys whose bits above ``shift`` are ``prefix``
    while count > _SELECT_BUDGET and shift > 0:
        shift -= 16
        hist = np.zeros(1 << 16, np.int64)
        for v in _spool_pieces(fh):
            key = (v + 0.0).view(np.uint64)  # -0.0 as +0.0
            if shift < 48:
                key = key[(key >> np.uint64(shift + 16)) == np.uint64(prefix)]
            hist += np.bincount(((key >> np.uint64(shift)) & np.uint64(0xFFFF)).astype(np.intp), minlength=1 << 16)
        cum = np.cumsum(hist)
        b = int(np.searchsorted(cum, k - below, side="right"))
        below += int(cum[b - 1]) if b else 0
        prefix = (prefix << 16) | b
        count = int(hist[b])
    if shift == 0:  # every candidate has this bit pattern: the value itself
        return float(np.array([prefix], np.uint64).view(np.float64)[0])
    gathered = []
    for v in _spool_pieces(fh):
        if shift < 64:
            v = v[((v + 0.0).view(np.uint64) >> np.uint64(shift)) == np.uint64(prefix)]
        gathered.append(v)
    cand = np.concatenate(gathered) if gathered else np.empty(0)
    return float(np.partition(cand, k - below)[k - below])
