"""IMAP MAG past L1B: the L1D and L2 application steps of imap-processing 1.0.40, in fluxcal (issue 22 item 4).

Read from ``imap_processing/mag/l1d/mag_l1d_data.py`` and ``mag/l2/mag_l2_data.py`` (1.0.40), the oracle
of ``tests/unit/test_imap_l1cd_oracle.py``.  Every function here works on IMAP's L1B/L1C field
vectors, nT, in the frame named per function; IMAP's SPICE frame rotations (sensor -> SRF -> DSRF,
GSE, RTN) are not applied here (the oracle patches them to identity, as IMAP's own tests do).

L1D (per sensor ``s`` = 0 MAGo / 1 MAGi, range ``r``)::

    B1 = M_s[:, :, r] B + O[s, r]          matrices URFTOORFO/URFTOORFI (3, 3, 4), offsets (2, 4, 3), nT
    B2 = B1 − f (o_x, o_y, 0)_k            spin-average offsets (SRF x, y) of the interval k holding t, f the
                                           spin_average_application_factor
    B3 = B_o − κ (B_i(t_o) − B_o)          gradiometry (DSRF), B_i linearly interpolated to MAGo's epochs

IMAP applies its gradiometer factor *transposed*: ``np.apply_along_axis(np.dot, 1, d, K)`` is
``d K = (Kᵀ d)ᵀ``, so IMAP's L1D is ``B_o − Kᵀ d``.  fluxcal's :func:`apply_gradiometry` applies
``K d`` (the factor as a matrix acting on the difference vector, the convention of
:mod:`fluxcal.spin` and contract section 8); ``imap_compat=True`` reproduces IMAP's ``Kᵀ d``.  The
two agree only for a symmetric (e.g. diagonal or scalar) K.

L2 (per vector ``n``, from an offsets CDF with ``offsets`` (N, 3) nT and ``timedeltas`` (N,) s)::

    B' = B + offsets[n]
    t' = t + timedeltas[n] · 1e9           TT2000 ns

IMAP computes ``t'`` in float64 (``epoch + timedelta * 1e9``), whose spacing at TT2000 ~ 8e17 ns is
128 ns: its L2 times are rounded to 128 ns.  fluxcal adds ``round(timedelta · 1e9)`` ns in int64
(exact to the nanosecond); ``imap_compat=True`` reproduces IMAP's float64 sum (rounded back to int64).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluxcal.errors import InputError

__all__ = [
    "IMAP_FILLVAL",
    "apply_gradiometry",
    "apply_l1d_calibration",
    "apply_l2_offsets",
    "apply_spin_offsets",
    "interpolate_linear",
    "spin_l1d_calibration",
    "spin_l2_offsets",
    "write_l1d_calibration_cdf",
    "write_l2_offsets_cdf",
]

#: IMAP MAG's FILLVAL of its L1D/L2 vectors (``imap_processing.mag.constants.FILLVAL``)
IMAP_FILLVAL = -1e31
_SRC = "imap-l2"


def _vectors(v: ArrayLike, k: int, name: str) -> NDArray[np.float64]:
    a = np.asarray(v, np.float64)
    if a.ndim != 2 or a.shape[1] != k:
        raise InputError(_SRC, name, f"shape (N, {k})", str(a.shape))
    return a


def apply_l1d_calibration(vectors: ArrayLike, matrices: ArrayLike | None, offsets: ArrayLike,
                          sensor: str) -> NDArray[np.float64]:
    """IMAP's L1D first step: ``M[:, :, r] B + O[s, r]`` per vector (``_calibrate_and_offset_vectors``).

    Parameters
    ----------
    vectors : array_like, shape (N, 4)
        L1B/L1C ``vectors``: B x, y, z (nT, URFO/URFI) and the range 0-3.
    matrices : array_like, shape (3, 3, 4), or None
        The L1D/L2 calibration matrices of the sensor (URFTOORFO/URFTOORFI: unit reference frame ->
        the sensor's ORF); None: identity.
    offsets : array_like, shape (2, 4, 3), nT
        Per sensor (0 MAGo, 1 MAGi), range and axis, added after the matrix (ORF).
    sensor : {"MAGo", "MAGi"}

    Returns
    -------
    ndarray, shape (N, 3), nT, ORF
    """
    v = _vectors(vectors, 4, "vectors")
    o = np.asarray(offsets, np.float64)
    if o.shape != (2, 4, 3):
        raise InputError(_SRC, "offsets", "shape (2, 4, 3): sensor, range, axis", str(o.shape))
    if sensor not in ("MAGo", "MAGi"):
        raise InputError(_SRC, "sensor", "MAGo or MAGi", repr(sensor))
    r = v[:, 3]
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r) & (r == np.round(r)) & (r >= 0) & (r <= 3)
    if not ok.all():
        k = int(np.flatnonzero(~ok)[0])
        raise InputError(_SRC, f"vectors row {k}, range", "an integer 0-3", repr(float(r[k])))
    ri = r.astype(np.int64)
    b = v[:, :3]
    if matrices is not None:
        m = np.asarray(matrices, np.float64)
        if m.shape != (3, 3, 4):
            raise InputError(_SRC, "matrices", "shape (3, 3, 4)", str(m.shape))
        b = np.einsum("nij,nj->ni", np.moveaxis(m, 2, 0)[ri], b)
    return b + o[int(sensor == "MAGi"), ri]


def apply_spin_offsets(epoch: ArrayLike, vectors: ArrayLike, offset_epoch: ArrayLike, x_offset: ArrayLike,
                       y_offset: ArrayLike, factor: float) -> NDArray[np.float64]:
    """Subtract spin-average offsets from the spin-plane components (SRF x, y), as IMAP's ``apply_spin_offsets``.

    Interval ``k`` (k = 0 .. K−2) is ``[offset_epoch[k], offset_epoch[k+1])``, the first opened down to
    ``epoch[0]``, the last (k = K−2) closed up to ``epoch[-1]``; it gets ``factor · (x_offset[k], y_offset[k])``.
    As in IMAP: the last offset (k = K−1) starts no interval of its own; with fewer than two offsets no
    vector is corrected; x, y of a vector in no interval, or whose x is IMAP's FILLVAL, are FILLVAL; z is
    passed through.

    Parameters
    ----------
    epoch : array_like, shape (N,), int64 TT2000 ns (increasing)
    vectors : array_like, shape (N, 3), nT, SRF
    offset_epoch : array_like, shape (K,), TT2000 ns
    x_offset, y_offset : array_like, shape (K,), nT
    factor : float
        ``spin_average_application_factor``.
    """
    t = np.asarray(epoch, np.int64).reshape(-1)
    v = _vectors(vectors, 3, "vectors")
    te = np.asarray(offset_epoch, np.int64).reshape(-1)
    ox, oy = np.asarray(x_offset, np.float64).reshape(-1), np.asarray(y_offset, np.float64).reshape(-1)
    if v.shape[0] != t.size or ox.shape != te.shape or oy.shape != te.shape:
        raise InputError(_SRC, "spin offsets", "epoch (N,), vectors (N, 3), offsets (K,) each",
                         f"{t.shape}, {v.shape}, {te.shape}, {ox.shape}, {oy.shape}")
    out = np.full(v.shape, IMAP_FILLVAL)
    out[:, 2] = v[:, 2]
    k_n = te.size
    if k_n < 2 or t.size == 0:
        return out
    lo = te[:-1].copy()
    hi = te[1:].copy()
    lo[0] = t[0]
    hi[-1] = t[-1] + 1
    # IMAP's loop: a later interval overwrites an earlier one where they overlap; take the last that holds t
    k = np.full(t.size, -1, np.int64)
    for j in range(k_n - 1):
        k[(t >= lo[j]) & (t < hi[j])] = j
    m = (k >= 0) & (v[:, 0] != IMAP_FILLVAL)
    out[m, 0] = v[m, 0] - ox[k[m]] * factor
    out[m, 1] = v[m, 1] - oy[k[m]] * factor
    return out


def interpolate_linear(t_in: ArrayLike, v_in: ArrayLike, t_out: ArrayLike, exact_time: bool = True
                       ) -> NDArray[np.float64]:
    """Piecewise-linear interpolation of ``v_in`` (N, 3) at ``t_out``, extrapolated by the end segments.

    ``exact_time``: the weights from int64 differences of the TT2000 ns (exact); False: from the times as
    float64, as IMAP's ``make_interp_spline(k=1)`` on int64 epochs (spacing 128 ns near 8e17 ns).
    """
    ti = np.asarray(t_in, np.int64).reshape(-1)
    to = np.asarray(t_out, np.int64).reshape(-1)
    v = _vectors(v_in, 3, "vectors")
    if ti.size < 2 or v.shape[0] != ti.size or np.any(np.diff(ti) <= 0):
        raise InputError(_SRC, "MAGi epoch", "at least 2 strictly increasing times, one per vector",
                         f"{ti.size} times for {v.shape[0]} vectors")
    j = np.clip(np.searchsorted(ti, to, side="right") - 1, 0, ti.size - 2)
    if exact_time:
        w = (to - ti[j]).astype(np.float64) / (ti[j + 1] - ti[j]).astype(np.float64)
    else:
        tf, tof = ti.astype(np.float64), to.astype(np.float64)
        w = (tof - tf[j]) / (tf[j + 1] - tf[j])
    return v[j] * (1.0 - w)[:, None] + v[j + 1] * w[:, None]


def apply_gradiometry(mago_epoch: ArrayLike, mago: ArrayLike, magi_epoch: ArrayLike, magi: ArrayLike,
                      kappa: ArrayLike, imap_compat: bool = False) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gradiometry: ``B_o − κ (B_i(t_o) − B_o)`` on MAGo's epochs (DSRF), MAGi interpolated linearly.

    Parameters
    ----------
    mago_epoch, magi_epoch : array_like, int64 TT2000 ns
    mago, magi : array_like, shape (N, 3) / (M, 3), nT, the same frame (IMAP: DSRF)
    kappa : array_like, scalar or (3, 3)
        The spacecraft-field factor: fluxcal applies ``K d`` (matrix times the difference vector).
    imap_compat : bool
        Reproduce imap-processing 1.0.40: ``Kᵀ d`` (its ``np.dot(d, K)`` row-vector product) and the
        interpolation weights from float64 times (:func:`interpolate_linear`).

    Returns
    -------
    corrected : ndarray (N, 3), nT
    difference : ndarray (N, 3), nT
        ``B_i(t_o) − B_o`` (IMAP's ``gradiometer_offsets``).
    """
    bo = _vectors(mago, 3, "MAGo vectors")
    to = np.asarray(mago_epoch, np.int64).reshape(-1)
    if to.size != bo.shape[0]:
        raise InputError(_SRC, "MAGo epoch", f"{bo.shape[0]} times, one per vector", str(to.size))
    k = np.asarray(kappa, np.float64)
    if k.ndim == 0:
        k = k * np.eye(3)
    if k.shape != (3, 3):
        raise InputError(_SRC, "kappa", "a scalar or a 3x3 matrix", str(k.shape))
    d = interpolate_linear(magi_epoch, magi, to, exact_time=not imap_compat) - bo
    corr = d @ k if imap_compat else d @ k.T
    return bo - corr, d


def apply_l2_offsets(epoch: ArrayLike, vectors: ArrayLike, offsets: ArrayLike, timedeltas_s: ArrayLike,
                     imap_compat: bool = False) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """IMAP's L2 offsets: ``B + offsets[n]``, ``t + timedeltas[n]`` per vector.

    Parameters
    ----------
    epoch : array_like, shape (N,), int64 TT2000 ns
    vectors : array_like, shape (N, 3), nT (the frame of the input: ORF/SRF before IMAP's rotations)
    offsets : array_like, shape (N, 3), nT
    timedeltas_s : array_like, shape (N,), s (positive: later)
    imap_compat : bool
        The time as IMAP computes it, in float64 (``epoch + timedelta · 1e9``, 128 ns steps), rounded to
        int64; default: ``epoch + round(timedelta · 1e9)`` exactly in int64.

    Returns
    -------
    epoch : ndarray (N,), int64 TT2000 ns
    vectors : ndarray (N, 3), nT
    """
    t = np.asarray(epoch, np.int64).reshape(-1)
    v = _vectors(vectors, 3, "vectors")
    o = _vectors(offsets, 3, "offsets")
    td = np.asarray(timedeltas_s, np.float64).reshape(-1)
    if not (t.size == v.shape[0] == o.shape[0] == td.size):
        raise InputError(_SRC, "offsets", "the same number of epochs, vectors, offsets and timedeltas",
                         f"{t.size}, {v.shape[0]}, {o.shape[0]}, {td.size}")
    if not np.isfinite(td).all():
        k = int(np.flatnonzero(~np.isfinite(td))[0])
        raise InputError(_SRC, f"timedeltas row {k}", "a finite time delta in s", repr(float(td[k])))
    if imap_compat:
        t2 = np.round(t + td * 1e9).astype(np.int64)
    else:
        t2 = t + np.round(td * 1e9).astype(np.int64)
    return t2, v + o


def spin_l2_offsets(spin: Mapping[str, Any] | str | os.PathLike[str], epoch_tt2000: ArrayLike,
                    vectors: ArrayLike) -> dict[str, NDArray[Any]]:
    """fluxcal's spin calibration (SPIN.json) as IMAP's L2 per-vector offsets for one data file.

    fluxcal's correction of a vector ``m`` (nT, the spinning sensor frame) in interval ``j`` is
    ``s = K_j⁻¹ (m − O_j)`` (:func:`fluxcal.calibration.spin.calibrations_from_spin`); IMAP's L2 adds a
    per-vector offset after one matrix per day, so with its L2 matrix the identity the offsets are
    ``s − m``: ``−O_j`` where only offsets are determined (``K = I``), ``(K_j⁻¹ − I) m − K_j⁻¹ O_j`` with
    the matrix terms.  Time deltas are 0 (a spin calibration has no timing term).

    Parameters
    ----------
    spin : mapping or path-like
        The SPIN.json document (``fluxcal spin fit``).
    epoch_tt2000 : array_like, shape (N,), int64 TT2000 ns
    vectors : array_like, shape (N, 3), nT

    Returns
    -------
    dict
        ``offsets`` (N, 3) nT, ``timedeltas`` (N,) s, ``quality_flag`` (N,) int8 (1: the vector is in no
        interval of the SPIN.json, offset 0), ``quality_bitmask`` (N,) uint8 (0), ``corrected`` (N, 3):
        fluxcal's own L2, ``m + offsets``.
    """
    from fluxcal.calibration.spin import calibrations_from_spin
    from fluxcal.io.tt2000 import TimeError, tt2000_to_datetime64

    tt = np.asarray(epoch_tt2000, np.int64).reshape(-1)
    m = _vectors(vectors, 3, "vectors")
    if m.shape[0] != tt.size:
        raise InputError(_SRC, "vectors", f"{tt.size} vectors, one per epoch", str(m.shape[0]))
    try:  # before any arithmetic: an epoch past 2261 would wrap in UTC ns
        t = tt2000_to_datetime64(tt).astype(np.int64)
    except TimeError as exc:
        raise InputError(_SRC, f"epoch, record {exc.index}", exc.expected, exc.shown) from None
    s = np.array(m, copy=True)
    done = np.zeros(tt.size, bool)
    for cal in calibrations_from_spin(spin):
        k = cal.covers(t) & ~done
        if k.any():
            s[k] = cal.apply(m[k], np.zeros(int(k.sum())), t[k], with_sigma=False)["b_sensor"]
            done |= k
    off = s - m
    return {"offsets": off, "timedeltas": np.zeros(tt.size), "quality_flag": (~done).astype(np.int8),
            "quality_bitmask": np.zeros(tt.size, np.uint8), "corrected": m + off}


def write_l2_offsets_cdf(path: str | os.PathLike[str], epoch_tt2000: ArrayLike, offsets: ArrayLike,
                         timedeltas_s: ArrayLike, quality_flag: ArrayLike | None = None,
                         quality_bitmask: ArrayLike | None = None, source: str = "fluxcal",
                         generation_date: str | None = None) -> Path:
    """Write IMAP MAG's L2 offsets CDF (what imap-processing's ``mag_l2`` reads), atomically.

    Variables: ``epoch`` (CDF_TIME_TT2000, must equal the L1B/L1C file's), ``offsets`` (N, 3) CDF_DOUBLE nT
    (added to the vectors), ``timedeltas`` (N,) CDF_DOUBLE s (added to the epochs), ``quality_flag`` (N,)
    CDF_INT1, ``quality_bitmask`` (N,) CDF_UINT1; global ``Logical_source`` ``imap_mag_l2-offsets``.
    ``Generation_date`` (:func:`_date_attrs`): ``generation_date`` or ``$SOURCE_DATE_EPOCH``, never the
    clock (without either the file has no date, and reruns write the same bytes).
    """
    import cdflib

    tt = np.asarray(epoch_tt2000, np.int64).reshape(-1)
    n = tt.size
    o = _vectors(offsets, 3, "offsets")
    td = np.asarray(timedeltas_s, np.float64).reshape(-1)
    qf = np.zeros(n, np.int8) if quality_flag is None else np.asarray(quality_flag, np.int8).reshape(-1)
    qb = np.zeros(n, np.uint8) if quality_bitmask is None else np.asarray(quality_bitmask, np.uint8).reshape(-1)
    if not (o.shape[0] == td.size == qf.size == qb.size == n):
        raise InputError(_SRC, "offsets", f"{n} offsets, timedeltas and flags, one per epoch",
                         f"{o.shape[0]}, {td.size}, {qf.size}, {qb.size}")
    C = cdflib.cdfwrite.CDF
    spec = {"Var_Type": "zVariable", "Num_Elements": 1, "Rec_Vary": True, "Compress": 0, "Sparse": "no_sparse"}

    dates = _date_attrs(generation_date)

    def fill(f: Any) -> None:
        f.write_globalattrs({"Logical_source": {0: "imap_mag_l2-offsets"}, "Generated_by": {0: source},
                             "TEXT": {0: "per-vector offsets (nT, added) and time deltas (s, added) of IMAP "
                                         "MAG L2, written by fluxcal"}, **dates})
        for name, dtype, dims, data, units in (
                ("epoch", C.CDF_TIME_TT2000, [], tt, "ns"), ("offsets", C.CDF_DOUBLE, [3], o, "nT"),
                ("timedeltas", C.CDF_DOUBLE, [], td, "s"), ("quality_flag", C.CDF_INT1, [], qf, " "),
                ("quality_bitmask", C.CDF_UINT1, [], qb, " ")):
            attrs = {"FIELDNAM": name, "UNITS": units, "VAR_TYPE": "support_data" if name == "epoch" else "data"}
            if name != "epoch":
                attrs["DEPEND_0"] = "epoch"
            f.write_var({**spec, "Variable": name, "Data_Type": dtype, "Dim_Sizes": dims}, attrs, data)

    out = _write_cdf_atomic(path, fill)
    return out


def spin_l1d_calibration(spin_mago: Mapping[str, Any] | str | os.PathLike[str],
                         spin_magi: Mapping[str, Any] | str | os.PathLike[str], kappa: ArrayLike = 0.0,
                         spin_average_application_factor: float = 0.0, number_of_spins: int = 240,
                         quality_flag_threshold: float = float("inf")) -> dict[str, NDArray[Any]]:
    """fluxcal's spin calibrations of MAGo and MAGi (one interval each) and κ as IMAP's L1D calibration values.

    Per sensor ``s = K⁻¹ (m − O) = K⁻¹ m − K⁻¹ O`` becomes IMAP's L1D ``M B + O_imap`` with
    ``URFTOORF* = K⁻¹`` and ``offsets = −K⁻¹ O`` for every range 0-3 (a spin fit does not separate ranges:
    fit each range's data apart to give them their own).  IMAP applies its gradiometer factor transposed
    (``Kᵀ d``), so ``gradiometer_factor = κᵀ``: IMAP's code then subtracts fluxcal's ``κ d``.
    ``spin_average_application_factor`` 0 (default) leaves IMAP's own spin-average offsets out (fluxcal's
    offsets are already in ``offsets``).

    Returns
    -------
    dict
        ``URFTOORFO``, ``URFTOORFI`` (3, 3, 4); ``offsets`` (2, 4, 3) nT; ``gradiometer_factor`` (3, 3);
        ``number_of_spins``, ``quality_flag_threshold``, ``spin_average_application_factor`` (0-d).
    """
    from fluxcal.calibration.spin import calibrations_from_spin

    mats, offs = [], []
    for name, sp in (("MAGo", spin_mago), ("MAGi", spin_magi)):
        cals = calibrations_from_spin(sp)
        if len(cals) != 1:
            raise InputError(str(sp) if not isinstance(sp, Mapping) else f"SPIN.json of {name}", "intervals",
                             "one interval (IMAP's L1D calibration is one set per day; use the L2 offsets for more)",
                             f"{len(cals)} intervals")
        rc = next(iter(cals[0].sensors.values())).ranges[0]
        kinv = rc.matrix
        mats.append(np.repeat(kinv[:, :, None], 4, axis=2))
        offs.append(np.repeat((-(kinv @ rc.offset_before))[None], 4, axis=0))
    k = np.asarray(kappa, np.float64)
    k = k * np.eye(3) if k.ndim == 0 else k
    if k.shape != (3, 3):
        raise InputError(_SRC, "kappa", "a scalar or a 3x3 matrix", str(k.shape))
    return {"URFTOORFO": mats[0], "URFTOORFI": mats[1], "offsets": np.array(offs), "gradiometer_factor": k.T.copy(),
            "number_of_spins": np.array(int(number_of_spins)),
            "quality_flag_threshold": np.array(float(quality_flag_threshold)),
            "spin_average_application_factor": np.array(float(spin_average_application_factor))}


def write_l1d_calibration_cdf(path: str | os.PathLike[str], values: Mapping[str, ArrayLike],
                              generation_date: str | None = None) -> Path:
    """Write IMAP MAG's L1D calibration CDF (what imap-processing's ``MagAncillaryCombiner`` and
    ``MagL1dConfiguration`` read), atomically: the non-record variables of :func:`spin_l1d_calibration`.
    ``Generation_date`` as in :func:`write_l2_offsets_cdf` (never the clock).

    Name the file as IMAP's ancillary rule wants it (``imap_mag_l1d-calibration_YYYYMMDD[_YYYYMMDD]_vNNN.cdf``:
    valid from the first date to the second, or open-ended).
    """
    import cdflib

    need = {"URFTOORFO": (3, 3, 4), "URFTOORFI": (3, 3, 4), "offsets": (2, 4, 3), "gradiometer_factor": (3, 3),
            "number_of_spins": (), "quality_flag_threshold": (), "spin_average_application_factor": ()}
    arrs = {}
    for k, shape in need.items():
        if k not in values:
            raise InputError(_SRC, k, "this L1D calibration value", "it is missing")
        a = np.asarray(values[k])
        if a.shape != shape:
            raise InputError(_SRC, k, f"shape {shape}", str(a.shape))
        arrs[k] = a
    C = cdflib.cdfwrite.CDF
    dates = _date_attrs(generation_date)

    def fill(f: Any) -> None:
        f.write_globalattrs({"Logical_source": {0: "imap_mag_l1d-calibration"}, "Generated_by": {0: "fluxcal"},
                             **dates})
        for k, a in arrs.items():
            integer = k == "number_of_spins"
            f.write_var({"Variable": k, "Var_Type": "zVariable", "Num_Elements": 1, "Rec_Vary": False,
                         "Data_Type": C.CDF_INT8 if integer else C.CDF_DOUBLE, "Dim_Sizes": list(a.shape),
                         "Compress": 0, "Sparse": "no_sparse"},
                        {"FIELDNAM": k, "VAR_TYPE": "support_data"}, a.astype(np.int64 if integer else np.float64))

    out = _write_cdf_atomic(path, fill)
    return out


def _date_attrs(generation_date: str | None) -> dict[str, dict[int, str]]:
    """The ``Generation_date`` global attribute (cdflib's entry form): ``generation_date`` when given, else
    ``$SOURCE_DATE_EPOCH`` as ``YYYY-MM-DDThh:mm:ssZ``, else none; never the clock (a malformed
    ``$SOURCE_DATE_EPOCH`` raises :class:`InputError` before the file is created)."""
    from fluxcal.io.dates import format_utc, source_date_epoch

    if generation_date is None:
        epoch = source_date_epoch()
        if epoch is None:
            return {}
        generation_date = format_utc(epoch)
    return {"Generation_date": {0: str(generation_date)}}


def _write_cdf_atomic(path: str | os.PathLike[str], fill: Any) -> Path:
    """Create a CDF beside ``path``, let ``fill(cdf)`` write it, and rename it into place (nothing left on error)."""
    import cdflib

    out = Path(path)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.part.cdf")
    tmp.unlink(missing_ok=True)
    try:
        f = cdflib.cdfwrite.CDF(str(tmp), cdf_spec={"Majority": "Row_major"}, delete=True)
        try:
            fill(f)
        finally:
            f.close()
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return out
