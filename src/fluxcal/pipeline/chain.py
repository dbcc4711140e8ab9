"""The correction chain: raw counts to calibrated field, expressed through the calibration model.

Every calibration (a :class:`fluxcal.calibration.model.Calibration`, or a SELENE
:class:`~fluxcal.pipeline.calibration.CalibrationSet`, converted by
:func:`fluxcal.calibration.selene.from_calibration_set`) is applied with the model's math, per sample
``i`` of range ``r`` with the calibration ``s`` valid at its time and temperature ``T``::

    c'   = c · rescale_i
    g    = gain ⊙ (1 + gain_slope ΔT),   o_b = offset_before + offset_before_slope ΔT     (ΔT = T − T_ref)
    u    = g ⊙ c' − o_b   (offset in nT)      or      u = g ⊙ (c' − o_b)   (offset in counts)
    B_sensor = Mx u + offset_after                       (the L1 ``b_sensor``; SELENE: Cε⁻¹ (A M − O))
    B_out    = M(t) B_sensor                             (the L1 ``b_sc``; SELENE: R(t)ᵀ B_mirror)
    t_out    = t + round(time_shift_s · 1e9) ns

``M(t)`` is the sensor's rotation stage, fixed or slerped between keys *inside the kernel*, with
the derivatives of the Euler angles of eq. (12) computed analytically there.

Uncertainty (first order, per vector, inside the kernel)::

    Σ_u   = diag(w) Σ_gain diag(w) (1 + sΔT)² + Σ_ob (· diag(g) for counts) + diag((g · rescale · q)² / 12)
    Σ_B   = Mx Σ_u Mxᵀ + J_M Σ_M J_Mᵀ + Σ_oa,          J_M[p, 3p + j] = u_j
    Σ_out = M Σ_B Mᵀ + Σ_k σ_k² (∂M/∂a_k B)(∂M/∂a_k B)ᵀ

For SELENE, Σ_M is the Cε-angle covariance propagated to the elements of Cε⁻¹, so
``J_M Σ_M J_Mᵀ = J_ε Σ_ε J_εᵀ`` with ``J_ε[:, k] = −Cε⁻¹ (∂Cε/∂ε_k) B_mirror`` (the paper's chain).
The reported sigmas are the square roots of the diagonals; the *total* sigmas add the sensor's
noise level (``noise_level_nT``) in quadrature.

:func:`calibrate` sets every quality flag from the calibration's own instrument (count limits
from its ADC width, non-integer counts where the instrument requires integers, invalid and
uncalibrated ranges, range switches, validity, temperature) and returns an :class:`xarray.Dataset`.
``engine="numpy"`` applies the model's plain-numpy reference (:meth:`SensorCalibration.apply`)
instead of the fused kernel (used as the reference in the tests).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from fluxcal.calibration.model import Calibration, SensorCalibration
from fluxcal.pipeline.quality import (
    BITS,
    FILL,
    INVALID_DIGITS,
    INVALID_RANGE,
    NAN_MASK,
    OUTSIDE_VALIDITY,
    RANGE_SWITCH,
    SATURATED,
    TEMPERATURE_BAD,
    TEMPERATURE_LIMITS_C,
    UNCALIBRATED_RANGE,
    range_switch_flags,
)

__all__ = ["PARALLEL_MIN", "Tables", "as_calibrations", "calibrate", "calibrate_arrays", "correct_kernel",
           "correct_numpy", "dataset_chunk", "euler_kernel", "make_tables", "select_sets", "slerp_kernel",
           "to_dataset"]

#: Rotation-stage kinds as kernel codes.
_KIND = {"matrix": 0, "euler-eq12": 1, "euler-eq12-transposed": 2}


# --------------------------------------------------------------------------- calibrations -> tables
def as_calibrations(sets: Sequence[Any]) -> list[Calibration]:
    """Calibrations of the model from a list of :class:`Calibration` or SELENE ``CalibrationSet``."""
    out = []
    for s in sets:
        if isinstance(s, Calibration):
            out.append(s)
        elif isinstance(s, SensorCalibration):
            out.append(Calibration("unknown", {s.name: s}))
        else:
            from fluxcal.calibration.selene import from_calibration_set

            out.append(from_calibration_set(s))
    if not out:
        from fluxcal.errors import InputError

        raise InputError("calibration", None, "at least one calibration", "none")
    return out


@dataclass(frozen=True, eq=False)
class Tables:
    """The calibrations stacked for the kernel (S calibrations, R ranges, K rotation keys).

    Attributes
    ----------
    calibrations : tuple of Calibration
    sensors : tuple of SensorCalibration
        The sensor of each calibration that is applied.
    gain, gain_slope, offset_before, offset_before_slope, offset_after : (S, R, 3)
    t_ref : (S, R)                 NaN: no temperature model
    offset_counts : (S, R) bool    offset_before in counts
    matrix : (S, R, 3, 3)
    gain_cov, offset_before_cov, offset_after_cov : (S, R, 3, 3)   zeros where absent
    matrix_cov : (S, R, 9, 9)
    quantization : (S, R)          count step
    calibrated : (S, R) bool
    n_ranges : (S,) int            valid range numbers 0..n_ranges-1
    count_min, count_max : (S,)    raw-count limits
    integer_counts : (S,) bool
    time_shift_ns : (S,) int64
    noise : (S,)                   nT per component
    n_stages : (S,) int            0 or 1 rotation stage in the kernel
    kind : (S,) int                0 matrix, 1 R (eq. 12), 2 Rᵀ
    n_keys : (S,) int
    t0 : (S,) int64                first key time
    key_t : (S, K) float64         key times − t0, ns
    key_q : (S, K, 4)              key quaternions (x, y, z, w) of M (kind 0) or R (kinds 1, 2)
    key_sig : (S, K, 3)            angle sigmas, rad
    rot0 : (S, 3, 3), drot0 : (S, 3, 3, 3), sig0 : (S, 3)    the fixed stage (one key)
    numpy_only : bool              a chain the kernel does not take (more than one stage)
    w6, mc6 : (S, R, 6, 6)         Σ_B[pq] = Σ_k w6[pq, k] Σ_u[k] + mc6[pq, k] (u uᵀ)[k] over the six entries
                                   (00, 11, 22, 01, 02, 12) of the symmetric matrices (see :func:`pair_tables`)
    oa6 : (S, R, 6)                offset_after_cov on the same six entries
    """

    calibrations: tuple[Calibration, ...]
    sensors: tuple[SensorCalibration, ...]
    gain: np.ndarray
    gain_slope: np.ndarray
    t_ref: np.ndarray
    offset_before: np.ndarray
    offset_before_slope: np.ndarray
    offset_counts: np.ndarray
    matrix: np.ndarray
    offset_after: np.ndarray
    gain_cov: np.ndarray
    offset_before_cov: np.ndarray
    matrix_cov: np.ndarray
    offset_after_cov: np.ndarray
    quantization: np.ndarray
    calibrated: np.ndarray
    n_ranges: np.ndarray
    count_min: np.ndarray
    count_max: np.ndarray
    integer_counts: np.ndarray
    time_shift_ns: np.ndarray
    noise: np.ndarray
    n_stages: np.ndarray
    kind: np.ndarray
    n_keys: np.ndarray
    t0: np.ndarray
    key_t: np.ndarray
    key_q: np.ndarray
    key_sig: np.ndarray
    rot0: np.ndarray
    drot0: np.ndarray
    sig0: np.ndarray
    numpy_only: bool
    w6: np.ndarray
    mc6: np.ndarray
    oa6: np.ndarray


def make_tables(sets: Sequence[Any], sensor: str | None = None) -> Tables:
    """Stack calibrations (model or ``CalibrationSet``) into kernel tables for sensor ``sensor``."""
    from fluxcal.calibration.model import _quat_from_matrix

    cals = as_calibrations(sets)
    sens = tuple(c.sensor(sensor) for c in cals)
    ns = len(sens)
    nr = max(s.n_ranges for s in sens)
    gain = np.ones((ns, nr, 3))
    gslope = np.zeros((ns, nr, 3))
    tref = np.full((ns, nr), np.nan)
    ob = np.zeros((ns, nr, 3))
    obs = np.zeros((ns, nr, 3))
    obc = np.zeros((ns, nr), np.bool_)
    mx = np.broadcast_to(np.eye(3), (ns, nr, 3, 3)).copy()
    oa = np.zeros((ns, nr, 3))
    gcov = np.zeros((ns, nr, 3, 3))
    obcov = np.zeros((ns, nr, 3, 3))
    mcov = np.zeros((ns, nr, 9, 9))
    oacov = np.zeros((ns, nr, 3, 3))
    quant = np.zeros((ns, nr))
    calib = np.zeros((ns, nr), np.bool_)
    for i, s in enumerate(sens):
        for r, rc in s.ranges.items():
            calib[i, r] = True
            gain[i, r], ob[i, r], oa[i, r], mx[i, r] = rc.gain, rc.offset_before, rc.offset_after, rc.matrix
            obc[i, r] = rc.offset_before_unit == "counts"
            if rc.has_temperature_model:
                tref[i, r] = rc.temperature_reference_C
                gslope[i, r], obs[i, r] = rc.gain_slope_per_C, rc.offset_before_slope_per_C
            for dst, v in ((gcov, rc.gain_cov), (obcov, rc.offset_before_cov), (mcov, rc.matrix_cov),
                           (oacov, rc.offset_after_cov)):
                if v is not None:
                    dst[i, r] = v
            quant[i, r] = rc.quantization_counts
    numpy_only = any(len(s.rotations) > 1 for s in sens)
    kmax = max([s.rotations[0].n_keys for s in sens if len(s.rotations) == 1] or [1])
    nst = np.array([min(len(s.rotations), 1) for s in sens], np.int64)
    kind = np.zeros(ns, np.int64)
    nkeys = np.ones(ns, np.int64)
    t0 = np.zeros(ns, np.int64)
    key_t = np.zeros((ns, kmax))
    key_q = np.zeros((ns, kmax, 4))
    key_q[..., 3] = 1.0
    key_sig = np.zeros((ns, kmax, 3))
    rot0 = np.broadcast_to(np.eye(3), (ns, 3, 3)).copy()
    drot0 = np.zeros((ns, 3, 3, 3))
    sig0 = np.zeros((ns, 3))
    for i, s in enumerate(sens):
        if len(s.rotations) != 1:
            continue
        st = s.rotations[0]
        kind[i] = _KIND[st.kind]
        nkeys[i] = st.n_keys
        t0[i] = st.times_ns[0]
        key_t[i, :st.n_keys] = (st.times_ns - st.times_ns[0]).astype(np.float64)
        base = np.swapaxes(st.matrices, -1, -2) if st.transposed else st.matrices
        key_q[i, :st.n_keys] = _quat_from_matrix(base)
        key_sig[i, :st.n_keys] = st.angle_sigma_rad
        m, dm, sg = st.interpolate(st.times_ns[:1])
        rot0[i] = m[0]
        if dm is not None:
            drot0[i] = dm[0]
        sig0[i] = sg[0]
    w6, mc6 = pair_tables(mx, mcov)
    return Tables(
        tuple(cals), sens, gain, gslope, tref, ob, obs, obc, mx, oa, gcov, obcov, mcov, oacov, quant, calib,
        np.array([s.n_ranges for s in sens], np.int64), np.array([s.count_min for s in sens]),
        np.array([s.count_max for s in sens]), np.array([s.integer_counts for s in sens], np.bool_),
        np.array([s.time_shift_ns for s in sens], np.int64), np.array([s.noise_level_nT for s in sens]),
        nst, kind, nkeys, t0, key_t, key_q, key_sig, rot0, drot0, sig0, numpy_only, w6, mc6,
        np.ascontiguousarray(oacov[..., list(_PA), list(_PB)]))


def pair_tables(mx: np.ndarray, mcov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients of ``Σ_B = Mx Σ_u Mxᵀ + J_M Σ_M J_Mᵀ`` on the six entries of symmetric matrices.

    Parameters
    ----------
    mx : (..., 3, 3)
    mcov : (..., 9, 9)    covariance of the row-major elements of ``mx``

    Returns
    -------
    w6, mc6 : (..., 6, 6)
        ``Σ_B[pq] = Σ_k w6[pq, k] Σ_u[k] + mc6[pq, k] (u uᵀ)[k]``, pairs ordered (00, 11, 22, 01, 02, 12);
        ``J_M[p, 3p + a] = u_a``, so ``(J_M Σ_M J_Mᵀ)[p, q] = Σ_ab u_a u_b Σ_M[3p + a, 3q + b]``.
    """
    w6 = np.zeros((*mx.shape[:-2], 6, 6))
    mc6 = np.zeros_like(w6)
    for m in range(6):
        p, q = _PA[m], _PB[m]
        for k in range(6):
            a, b = _PA[k], _PB[k]
            w6[..., m, k] = mx[..., p, a] * mx[..., q, b]
            mc6[..., m, k] = mcov[..., 3 * p + a, 3 * q + b]
            if a != b:
                w6[..., m, k] += mx[..., p, b] * mx[..., q, a]
                mc6[..., m, k] += mcov[..., 3 * p + b, 3 * q + a]
    return w6, mc6


# --------------------------------------------------------------------------- kernel pieces (compiled)
_FASTMATH = {"contract", "reassoc", "arcp", "nsz"}  # not 'nnan'/'ninf': the NaN checks must stay
_BLOCK = 1024
#: the six entries (00, 11, 22, 01, 02, 12) of a symmetric 3x3 matrix
_PA = (0, 1, 2, 0, 0, 1)
_PB = (0, 1, 2, 1, 2, 2)
#: Chunks of at least this many samples run multi-threaded (thread start-up would dominate below).
PARALLEL_MIN = 50_000


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, inline="always")
def _slerp(q0, q1, f, out):  # pragma: no cover - compiled
    """Shortest-arc slerp of unit quaternions, half angle ``atan2(|q1 − d q0|, d)`` (accurate when tiny)."""
    d = q0[0] * q1[0] + q0[1] * q1[1] + q0[2] * q1[2] + q0[3] * q1[3]
    sgn = 1.0
    if d < 0.0:
        d = -d
        sgn = -1.0
    pp = 0.0
    for k in range(4):
        x = sgn * q1[k] - d * q0[k]
        pp += x * x
    om = math.atan2(math.sqrt(pp), d)
    if om < 1e-12:
        w0 = 1.0 - f
        w1 = f
    else:
        so = math.sin(om)
        w0 = math.sin((1.0 - f) * om) / so
        w1 = math.sin(f * om) / so
    nrm = 0.0
    for k in range(4):
        out[k] = w0 * q0[k] + w1 * sgn * q1[k]
        nrm += out[k] * out[k]
    nrm = math.sqrt(nrm)
    for k in range(4):
        out[k] /= nrm


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, inline="always")
def _quat_matrix(q, m):  # pragma: no cover - compiled
    x, y, z, w = q[0], q[1], q[2], q[3]
    m[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    m[0, 1] = 2.0 * (x * y - z * w)
    m[0, 2] = 2.0 * (x * z + y * w)
    m[1, 0] = 2.0 * (x * y + z * w)
    m[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    m[1, 2] = 2.0 * (y * z - x * w)
    m[2, 0] = 2.0 * (x * z - y * w)
    m[2, 1] = 2.0 * (y * z + x * w)
    m[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, inline="always")
def _euler_fill(al, be, ga, transposed, m, dm):  # pragma: no cover - compiled
    """R(α, β, γ) of eq. (12) = R1(γ) R2(β) R3(α) and its analytic ∂/∂(α, β, γ), into ``m`` (3, 3) and
    ``dm`` (3, 3, 3) (derivative index first); transposed when ``transposed`` (M = Rᵀ)."""
    ca, sa = math.cos(al), math.sin(al)
    cb, sb = math.cos(be), math.sin(be)
    cg, sg = math.cos(ga), math.sin(ga)
    r00, r01, r02 = cb * ca, cb * sa, -sb
    r10, r11, r12 = sg * sb * ca - cg * sa, sg * sb * sa + cg * ca, sg * cb
    r20, r21, r22 = cg * sb * ca + sg * sa, cg * sb * sa - sg * ca, cg * cb
    # ∂/∂α
    a00, a01, a02 = -cb * sa, cb * ca, 0.0
    a10, a11, a12 = -sg * sb * sa - cg * ca, sg * sb * ca - cg * sa, 0.0
    a20, a21, a22 = -cg * sb * sa + sg * ca, cg * sb * ca + sg * sa, 0.0
    # ∂/∂β
    b00, b01, b02 = -sb * ca, -sb * sa, -cb
    b10, b11, b12 = sg * cb * ca, sg * cb * sa, -sg * sb
    b20, b21, b22 = cg * cb * ca, cg * cb * sa, -cg * sb
    # ∂/∂γ
    g00, g01, g02 = 0.0, 0.0, 0.0
    g10, g11, g12 = cg * sb * ca + sg * sa, cg * sb * sa - sg * ca, cg * cb
    g20, g21, g22 = -sg * sb * ca + cg * sa, -sg * sb * sa - cg * ca, -sg * cb
    vals = ((r00, r01, r02, r10, r11, r12, r20, r21, r22),
            (a00, a01, a02, a10, a11, a12, a20, a21, a22),
            (b00, b01, b02, b10, b11, b12, b20, b21, b22),
            (g00, g01, g02, g10, g11, g12, g20, g21, g22))
    for t in range(4):
        v = vals[t]
        for p in range(3):
            for q in range(3):
                x = v[3 * q + p] if transposed else v[3 * p + q]
                if t == 0:
                    m[p, q] = x
                else:
                    dm[t - 1, p, q] = x


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH)
def _euler_batch(angles, transposed, m, dm):  # pragma: no cover - compiled
    for i in range(angles.shape[0]):
        _euler_fill(angles[i, 0], angles[i, 1], angles[i, 2], transposed, m[i], dm[i])


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH)
def _slerp_batch(q0, q1, f, out):  # pragma: no cover - compiled
    for i in range(f.shape[0]):
        _slerp(q0[i], q1[i], f[i], out[i])


def euler_kernel(angles: np.ndarray, transposed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's R(α, β, γ) and analytic derivatives, exposed for tests: (N, 3) rad -> (N, 3, 3), (N, 3, 3, 3)."""
    a = np.ascontiguousarray(np.atleast_2d(angles), np.float64)
    m = np.empty((a.shape[0], 3, 3))
    dm = np.empty((a.shape[0], 3, 3, 3))
    _euler_batch(a, bool(transposed), m, dm)
    return m, dm


def slerp_kernel(q0: np.ndarray, q1: np.ndarray, f: np.ndarray) -> np.ndarray:
    """The kernel's quaternion slerp, exposed for tests: (N, 4), (N, 4), (N,) -> (N, 4)."""
    f = np.ascontiguousarray(np.atleast_1d(f), np.float64)
    out = np.empty((f.size, 4))
    _slerp_batch(np.ascontiguousarray(q0, np.float64).reshape(-1, 4), np.ascontiguousarray(q1, np.float64).reshape(
        -1, 4), f, out)
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _flag_one(i, c, r, temp, kk, set_idx, count_min, count_max, integer, n_ranges, calibrated, t_ref, q, ri, lo_t,
              hi_t, has_prev, prev_r, has_next, next_r, switch):  # pragma: no cover - compiled
    """The flags of sample ``i`` (OR-ed into ``q[i]``; ``ri[i]`` the valid range or 0; a non-finite
    ``kk[i]`` becomes 1): FILL, INVALID_DIGITS, SATURATED at the set's count limits, INVALID_RANGE,
    UNCALIBRATED_RANGE, TEMPERATURE_BAD, and with ``switch`` RANGE_SWITCH (as
    :func:`~fluxcal.pipeline.quality.range_switch_flags`: a change, NaN included, to either neighbour;
    ``prev_r``/``next_r`` are the neighbours across the chunk's ends when ``has_prev``/``has_next``)."""
    n = c.shape[0]
    s = set_idx[i]
    lo, hi = count_min[s], count_max[s]
    fill = bad = sat = False
    for j in range(3):
        x = c[i, j]
        if np.isnan(x):
            fill = True
        elif x < lo or x > hi or (integer[s] and x != math.floor(x)):
            bad = True
        elif x == lo or x == hi:
            sat = True
    k = kk[i]
    if not np.isfinite(k):
        bad = True
        kk[i] = 1.0
    qi = q[i]
    if fill:
        qi |= FILL
    if bad:
        qi |= INVALID_DIGITS
    if sat:
        qi |= SATURATED
    x = r[i]
    if switch:
        a = r[i - 1] if i > 0 else (prev_r if has_prev else x)
        b = r[i + 1] if i < n - 1 else (next_r if has_next else x)
        if a != x or b != x:  # NaN != NaN: a NaN range counts as a change, as in range_switch_flags
            qi |= RANGE_SWITCH
    if np.isfinite(x) and x >= 0.0 and x <= n_ranges[s] - 1 and x == math.floor(x):
        rr = int(x)
        ri[i] = rr
        if not calibrated[s, rr]:
            qi |= UNCALIBRATED_RANGE
        if not np.isnan(t_ref[s, rr]):
            tt = temp[i]
            if not (tt >= lo_t and tt <= hi_t):  # NaN too
                qi |= TEMPERATURE_BAD
    else:
        ri[i] = 0
        qi |= INVALID_RANGE
    q[i] = qi


def _correct(counts, rescale, range_index, temp, t_out, quality, set_idx,
             gain, gslope, tref, ob, obslope, obcnt, mx, oa,
             gcov, obcov, w6, mc6, oa6, quant,
             nstage, kind, nkeys, t0, key_t, key_q, key_sig, rot0, drot0, sig0, noise2,
             with_sigma, b_m_out, b_o_out, s_m_out, s_o_out, t_m_out, t_o_out,
             do_flags, r_raw, count_min, count_max, integer, n_ranges, calibrated, lo_t, hi_t,
             has_prev, prev_r, has_next, next_r):  # pragma: no cover - compiled
    """Fused kernel of the model's chain (see the module docstring): scalar locals, table views and
    scratch arrays made once per block of samples, nothing allocated per sample.

    With ``do_flags`` the per-sample flags of :func:`_flag_pass` and the range-switch flags are set
    here first (``quality`` OR-ed, ``range_index`` and ``rescale`` written), in the same pass."""
    n = counts.shape[0]
    nblk = (n + _BLOCK - 1) // _BLOCK
    for blk in numba.prange(nblk):
        rq = np.empty((3, 3))
        rs = np.empty((3, 3))
        drs = np.zeros((3, 3, 3))
        qa = np.empty(4)
        lo = blk * _BLOCK
        hi = min(n, lo + _BLOCK)
        for i in range(lo, hi):
            if do_flags:
                _flag_one(i, counts, r_raw, temp, rescale, set_idx, count_min, count_max, integer, n_ranges,
                          calibrated, tref, quality, range_index, lo_t, hi_t, has_prev, prev_r, has_next, next_r,
                          True)
            qi = quality[i]
            if qi & NAN_MASK:
                for j in range(3):
                    b_m_out[i, j] = np.nan
                    b_o_out[i, j] = np.nan
                    s_m_out[i, j] = np.nan
                    s_o_out[i, j] = np.nan
                    t_m_out[i, j] = np.nan
                    t_o_out[i, j] = np.nan
                continue
            s = set_idx[i]
            r = range_index[i]
            k = rescale[i]
            dt = 0.0
            tr = tref[s, r]
            if not np.isnan(tr) and not (qi & TEMPERATURE_BAD):
                dt = temp[i] - tr
            cnt = obcnt[s, r]
            f0 = 1.0 + gslope[s, r, 0] * dt
            f1 = 1.0 + gslope[s, r, 1] * dt
            f2 = 1.0 + gslope[s, r, 2] * dt
            g0, g1, g2 = gain[s, r, 0] * f0, gain[s, r, 1] * f1, gain[s, r, 2] * f2
            o0 = ob[s, r, 0] + obslope[s, r, 0] * dt
            o1 = ob[s, r, 1] + obslope[s, r, 1] * dt
            o2 = ob[s, r, 2] + obslope[s, r, 2] * dt
            c0, c1, c2 = counts[i, 0] * k, counts[i, 1] * k, counts[i, 2] * k
            if cnt:
                w0, w1, w2 = c0 - o0, c1 - o1, c2 - o2
                u0, u1, u2 = g0 * w0, g1 * w1, g2 * w2
            else:
                w0, w1, w2 = c0, c1, c2
                u0, u1, u2 = g0 * c0 - o0, g1 * c1 - o1, g2 * c2 - o2
            b0 = mx[s, r, 0, 0] * u0 + mx[s, r, 0, 1] * u1 + mx[s, r, 0, 2] * u2 + oa[s, r, 0]
            b1 = mx[s, r, 1, 0] * u0 + mx[s, r, 1, 1] * u1 + mx[s, r, 1, 2] * u2 + oa[s, r, 1]
            b2 = mx[s, r, 2, 0] * u0 + mx[s, r, 2, 1] * u1 + mx[s, r, 2, 2] * u2 + oa[s, r, 2]
            b_m_out[i, 0] = b0
            b_m_out[i, 1] = b1
            b_m_out[i, 2] = b2
            has_rot = nstage[s] > 0
            fixed = nkeys[s] == 1
            r00, r01, r02 = rot0[s, 0, 0], rot0[s, 0, 1], rot0[s, 0, 2]
            r10, r11, r12 = rot0[s, 1, 0], rot0[s, 1, 1], rot0[s, 1, 2]
            r20, r21, r22 = rot0[s, 2, 0], rot0[s, 2, 1], rot0[s, 2, 2]
            sa0, sa1, sa2 = sig0[s, 0], sig0[s, 1], sig0[s, 2]
            if has_rot and not fixed:
                nk = nkeys[s]
                tq = float(t_out[i] - t0[s])
                last = key_t[s, nk - 1]
                if tq < 0.0:
                    tq = 0.0
                elif tq > last:
                    tq = last
                j0 = np.searchsorted(key_t[s, :nk], tq, side="right") - 1
                if j0 < 0:
                    j0 = 0
                elif j0 > nk - 2:
                    j0 = nk - 2
                f = (tq - key_t[s, j0]) / (key_t[s, j0 + 1] - key_t[s, j0])
                _slerp(key_q[s, j0], key_q[s, j0 + 1], f, qa)
                kd = kind[s]
                if kd == 0:
                    _quat_matrix(qa, rs)
                    sa0 = sa1 = sa2 = 0.0
                else:
                    sa0 = key_sig[s, j0, 0] + (key_sig[s, j0 + 1, 0] - key_sig[s, j0, 0]) * f
                    sa1 = key_sig[s, j0, 1] + (key_sig[s, j0 + 1, 1] - key_sig[s, j0, 1]) * f
                    sa2 = key_sig[s, j0, 2] + (key_sig[s, j0 + 1, 2] - key_sig[s, j0, 2]) * f
                    _quat_matrix(qa, rq)
                    x = -rq[0, 2]
                    x = 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)
                    _euler_fill(math.atan2(rq[0, 1], rq[0, 0]), math.asin(x), math.atan2(rq[1, 2], rq[2, 2]),
                                kd == 2, rs, drs)
                r00, r01, r02 = rs[0, 0], rs[0, 1], rs[0, 2]
                r10, r11, r12 = rs[1, 0], rs[1, 1], rs[1, 2]
                r20, r21, r22 = rs[2, 0], rs[2, 1], rs[2, 2]
            if has_rot:
                b_o_out[i, 0] = r00 * b0 + r01 * b1 + r02 * b2
                b_o_out[i, 1] = r10 * b0 + r11 * b1 + r12 * b2
                b_o_out[i, 2] = r20 * b0 + r21 * b1 + r22 * b2
            else:
                b_o_out[i, 0] = b0
                b_o_out[i, 1] = b1
                b_o_out[i, 2] = b2
            if not with_sigma:
                for j in range(3):
                    t_m_out[i, j] = np.nan
                    t_o_out[i, j] = np.nan
                continue
            # Σ_u (pairs 00, 11, 22, 01, 02, 12): gain covariance, offset covariance, quantization
            h0, h1, h2 = (g0, g1, g2) if cnt else (1.0, 1.0, 1.0)
            v0, v1, v2 = w0 * f0, w1 * f1, w2 * f2
            qk = quant[s, r] * k
            qk = qk * qk * (1.0 / 12.0)
            cu0 = v0 * v0 * gcov[s, r, 0, 0] + h0 * h0 * obcov[s, r, 0, 0] + g0 * g0 * qk
            cu1 = v1 * v1 * gcov[s, r, 1, 1] + h1 * h1 * obcov[s, r, 1, 1] + g1 * g1 * qk
            cu2 = v2 * v2 * gcov[s, r, 2, 2] + h2 * h2 * obcov[s, r, 2, 2] + g2 * g2 * qk
            cu3 = v0 * v1 * gcov[s, r, 0, 1] + h0 * h1 * obcov[s, r, 0, 1]
            cu4 = v0 * v2 * gcov[s, r, 0, 2] + h0 * h2 * obcov[s, r, 0, 2]
            cu5 = v1 * v2 * gcov[s, r, 1, 2] + h1 * h2 * obcov[s, r, 1, 2]
            e0, e1, e2, e3, e4, e5 = u0 * u0, u1 * u1, u2 * u2, u0 * u1, u0 * u2, u1 * u2
            # Σ_B = Mx Σ_u Mxᵀ + J_M Σ_M J_Mᵀ + Σ_oa on the same pairs (coefficients from pair_tables)
            cb0 = (oa6[s, r, 0] + w6[s, r, 0, 0] * cu0 + w6[s, r, 0, 1] * cu1 + w6[s, r, 0, 2] * cu2
                   + w6[s, r, 0, 3] * cu3 + w6[s, r, 0, 4] * cu4 + w6[s, r, 0, 5] * cu5 + mc6[s, r, 0, 0] * e0
                   + mc6[s, r, 0, 1] * e1 + mc6[s, r, 0, 2] * e2 + mc6[s, r, 0, 3] * e3 + mc6[s, r, 0, 4] * e4
                   + mc6[s, r, 0, 5] * e5)
            cb1 = (oa6[s, r, 1] + w6[s, r, 1, 0] * cu0 + w6[s, r, 1, 1] * cu1 + w6[s, r, 1, 2] * cu2
                   + w6[s, r, 1, 3] * cu3 + w6[s, r, 1, 4] * cu4 + w6[s, r, 1, 5] * cu5 + mc6[s, r, 1, 0] * e0
                   + mc6[s, r, 1, 1] * e1 + mc6[s, r, 1, 2] * e2 + mc6[s, r, 1, 3] * e3 + mc6[s, r, 1, 4] * e4
                   + mc6[s, r, 1, 5] * e5)
            cb2 = (oa6[s, r, 2] + w6[s, r, 2, 0] * cu0 + w6[s, r, 2, 1] * cu1 + w6[s, r, 2, 2] * cu2
                   + w6[s, r, 2, 3] * cu3 + w6[s, r, 2, 4] * cu4 + w6[s, r, 2, 5] * cu5 + mc6[s, r, 2, 0] * e0
                   + mc6[s, r, 2, 1] * e1 + mc6[s, r, 2, 2] * e2 + mc6[s, r, 2, 3] * e3 + mc6[s, r, 2, 4] * e4
                   + mc6[s, r, 2, 5] * e5)
            cb3 = (oa6[s, r, 3] + w6[s, r, 3, 0] * cu0 + w6[s, r, 3, 1] * cu1 + w6[s, r, 3, 2] * cu2
                   + w6[s, r, 3, 3] * cu3 + w6[s, r, 3, 4] * cu4 + w6[s, r, 3, 5] * cu5 + mc6[s, r, 3, 0] * e0
                   + mc6[s, r, 3, 1] * e1 + mc6[s, r, 3, 2] * e2 + mc6[s, r, 3, 3] * e3 + mc6[s, r, 3, 4] * e4
                   + mc6[s, r, 3, 5] * e5)
            cb4 = (oa6[s, r, 4] + w6[s, r, 4, 0] * cu0 + w6[s, r, 4, 1] * cu1 + w6[s, r, 4, 2] * cu2
                   + w6[s, r, 4, 3] * cu3 + w6[s, r, 4, 4] * cu4 + w6[s, r, 4, 5] * cu5 + mc6[s, r, 4, 0] * e0
                   + mc6[s, r, 4, 1] * e1 + mc6[s, r, 4, 2] * e2 + mc6[s, r, 4, 3] * e3 + mc6[s, r, 4, 4] * e4
                   + mc6[s, r, 4, 5] * e5)
            cb5 = (oa6[s, r, 5] + w6[s, r, 5, 0] * cu0 + w6[s, r, 5, 1] * cu1 + w6[s, r, 5, 2] * cu2
                   + w6[s, r, 5, 3] * cu3 + w6[s, r, 5, 4] * cu4 + w6[s, r, 5, 5] * cu5 + mc6[s, r, 5, 0] * e0
                   + mc6[s, r, 5, 1] * e1 + mc6[s, r, 5, 2] * e2 + mc6[s, r, 5, 3] * e3 + mc6[s, r, 5, 4] * e4
                   + mc6[s, r, 5, 5] * e5)
            s_m_out[i, 0] = math.sqrt(cb0)
            s_m_out[i, 1] = math.sqrt(cb1)
            s_m_out[i, 2] = math.sqrt(cb2)
            nz = noise2[s]  # the total sigma adds the sensor noise in quadrature
            t_m_out[i, 0] = math.sqrt(cb0 + nz)
            t_m_out[i, 1] = math.sqrt(cb1 + nz)
            t_m_out[i, 2] = math.sqrt(cb2 + nz)
            if not has_rot:
                for j in range(3):
                    s_o_out[i, j] = s_m_out[i, j]
                    t_o_out[i, j] = t_m_out[i, j]
                continue
            for p in range(3):
                if p == 0:
                    x0, x1, x2 = r00, r01, r02
                elif p == 1:
                    x0, x1, x2 = r10, r11, r12
                else:
                    x0, x1, x2 = r20, r21, r22
                v = (x0 * x0 * cb0 + x1 * x1 * cb1 + x2 * x2 * cb2
                     + 2.0 * (x0 * x1 * cb3 + x0 * x2 * cb4 + x1 * x2 * cb5))
                for a in range(3):
                    sa = sa0 if a == 0 else (sa1 if a == 1 else sa2)
                    if sa != 0.0:
                        if fixed:
                            dd = drot0[s, a, p, 0] * b0 + drot0[s, a, p, 1] * b1 + drot0[s, a, p, 2] * b2
                        else:
                            dd = drs[a, p, 0] * b0 + drs[a, p, 1] * b1 + drs[a, p, 2] * b2
                        v += sa * sa * dd * dd
                s_o_out[i, p] = math.sqrt(v)
                t_o_out[i, p] = math.sqrt(v + nz)


_correct_serial = numba.njit(cache=True, nogil=True, fastmath=_FASTMATH)(_correct)
_correct_parallel = numba.njit(parallel=True, cache=True, nogil=True, fastmath=_FASTMATH)(_correct)


def correct_kernel(counts: np.ndarray, rescale: np.ndarray, range_index: np.ndarray, temp: np.ndarray,
                   t_out: np.ndarray, quality: np.ndarray, set_idx: np.ndarray, tables: Tables, with_sigma: bool = True,
                   total: bool = False) -> tuple[np.ndarray, ...]:
    """Run the fused numba kernel on one chunk.

    Parameters
    ----------
    counts : (N, 3) float64, finite (rows with a NaN-bit in ``quality`` are skipped)
    rescale, temp : (N,) float64
    range_index, set_idx : (N,) int64 (valid indices)
    t_out : (N,) int64 shifted times, ns since 1970
    quality : (N,) uint16
    total : bool
        Also return the total sigmas (the calibration sigma and the sensor's noise level in quadrature).

    Returns
    -------
    b_sensor, b_out, sigma_sensor, sigma_out : (N, 3) nT
        (NaN rows where ``quality`` has a NaN bit; NaN sigmas without ``with_sigma``.)
    sigma_total_sensor, sigma_total_out : (N, 3) nT, only with ``total``
    """
    outs = _run_kernel(counts, rescale, range_index, temp, t_out, quality, set_idx, tables, with_sigma,
                       counts.shape[0] >= PARALLEL_MIN)
    return outs if total else outs[:4]


def _run_kernel(counts: np.ndarray, rescale: np.ndarray, range_index: np.ndarray, temp: np.ndarray,
                t_out: np.ndarray, quality: np.ndarray, set_idx: np.ndarray, tables: Tables, with_sigma: bool,
                parallel: bool, flags: tuple[np.ndarray, float | None, float | None] | None = None
                ) -> tuple[np.ndarray, ...]:
    """Call the kernel (six (N, 3) outputs).  ``flags = (raw ranges (N,) float64, previous range, next
    range)``: the kernel also sets the per-sample flags (``quality`` OR-ed in place, ``range_index``
    (N,) int64 and ``rescale`` written in place); without it ``range_index`` must hold valid ranges."""
    t = tables
    n = counts.shape[0]
    outs = (np.empty((n, 3)), np.empty((n, 3)), *((np.empty((n, 3)), np.empty((n, 3))) if with_sigma else
                                                  (np.full((n, 3), np.nan), np.full((n, 3), np.nan))),
            np.empty((n, 3)), np.empty((n, 3)))
    r_raw, prev_r, next_r = flags if flags is not None else (_NO_RANGES, None, None)
    fn = _correct_parallel if parallel else _correct_serial
    fn(counts, rescale, range_index, temp, t_out, quality, set_idx,
       t.gain, t.gain_slope, t.t_ref, t.offset_before, t.offset_before_slope, t.offset_counts, t.matrix,
       t.offset_after, t.gain_cov, t.offset_before_cov, t.w6, t.mc6, t.oa6, t.quantization,
       t.n_stages, t.kind, t.n_keys, t.t0, t.key_t, t.key_q, t.key_sig, t.rot0, t.drot0, t.sig0,
       np.ascontiguousarray(t.noise, np.float64) ** 2, bool(with_sigma), *outs,
       flags is not None, r_raw, t.count_min, t.count_max, t.integer_counts, t.n_ranges, t.calibrated,
       *TEMPERATURE_LIMITS_C, prev_r is not None, float(prev_r if prev_r is not None else np.nan),
       next_r is not None, float(next_r if next_r is not None else np.nan))
    return outs


_NO_RANGES = np.zeros(0)


def warm_kernels(tables: Tables, with_sigma: bool = True, parallel: bool = True) -> None:
    """Load the compiled kernel :func:`calibrate_arrays` will call (numba's cache; compiled on a miss).

    Runs the fused kernel once on one dummy sample with the argument types of the real calls.  The
    first call of a numba function in a process costs about 0.4 s (numba's target set-up and the cache
    load, mostly holding the GIL); :func:`fluxcal.pipeline.apply_file` runs this on a thread while its
    own thread reads the first chunk (pyarrow's CSV parsing and file reads release the GIL), so the
    two overlap.  ``parallel``: the multi-threaded kernel (chunks of at least ``PARALLEL_MIN`` samples)
    or the serial one.
    """
    one_i = np.zeros(1, np.int64)
    q = np.full(1, NAN_MASK, np.uint16)  # the sample is skipped: only the types matter
    _run_kernel(np.zeros((1, 3)), np.ones(1), one_i, np.zeros(1), one_i, q, one_i, tables, with_sigma, parallel,
                (np.zeros(1), None, None))


def correct_numpy(counts: np.ndarray, rescale: np.ndarray, range_index: np.ndarray, temp: np.ndarray, t_in: np.ndarray,
                  quality: np.ndarray, set_idx: np.ndarray, tables: Tables, with_sigma: bool = True
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The chain by the model's plain-numpy reference (:meth:`SensorCalibration.apply`, full covariance
    matrices): the reference of the kernel in the tests and the naive baseline of the benchmark.

    Same arguments as :func:`correct_kernel` except ``t_in`` (the unshifted times).
    """
    n = counts.shape[0]
    bm, bo = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
    sm, so = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
    c = np.where(((quality & NAN_MASK) != 0)[:, None], np.nan, counts)
    tb = np.where((quality & TEMPERATURE_BAD) != 0, np.nan, temp)
    for k, sens in enumerate(tables.sensors):
        m = set_idx == k
        if not m.any():
            continue
        out = sens.apply(c[m], range_index[m], t_in[m], tb[m], rescale[m], with_sigma)
        bm[m], bo[m] = out["b_sensor"], out["b_out"]
        if with_sigma:
            sm[m], so[m] = out["sigma_sensor"], out["sigma_out"]
    return bm, bo, sm, so


# --------------------------------------------------------------------------- selection, flags, driver
def select_sets(sets: Sequence[Any], t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pick the calibration of each sample: the last one (highest priority) whose validity covers it;
    samples covered by none get the nearest in time and are flagged.

    Returns
    -------
    set_idx : ndarray, shape (N,), int64
    outside : ndarray, shape (N,), bool
    """
    t = np.asarray(t_ns, np.int64)
    if t.size and len(sets) and bool(sets[-1].covers(np.array([t.min(), t.max()], np.int64)).all()):
        # the usual chunk: the highest-priority set covers both ends, so (one interval) all of it
        return np.full(t.shape, len(sets) - 1, np.int64), np.zeros(t.shape, bool)
    idx = np.full(t.shape, -1, np.int64)
    for k, s in enumerate(sets):
        idx[s.covers(t)] = k
    outside = idx < 0
    if outside.any():
        tt = t[outside].astype(np.float64)
        dist = np.stack([np.maximum(np.maximum(float(s.valid_from_ns) - tt, tt - float(s.valid_to_ns)), 0.0)
                         for s in sets])
        idx[outside] = np.argmin(dist, axis=0)
    return idx, outside


@numba.njit(cache=True, nogil=True)
def _flag_pass(c, r, temp, kk, set_idx, count_min, count_max, integer, n_ranges, calibrated, t_ref, q, ri,
               lo_t, hi_t):  # pragma: no cover - compiled
    """One pass of the per-sample flags (counts, rescale, range, temperature); fills ``q`` and ``ri``
    (the numpy engine's pass: RANGE_SWITCH is left to :func:`~fluxcal.pipeline.quality.range_switch_flags`)."""
    for i in range(c.shape[0]):
        _flag_one(i, c, r, temp, kk, set_idx, count_min, count_max, integer, n_ranges, calibrated, t_ref, q, ri,
                  lo_t, hi_t, False, 0.0, False, 0.0, False)


def _flag_restricted(tables: Tables, set_idx: np.ndarray, t_out: np.ndarray, q: np.ndarray) -> None:
    """OUTSIDE_VALIDITY where a rotation stage with its own validity does not cover the (shifted) time
    (not a NaN bit: the chain still runs there)."""
    for k, sens in enumerate(tables.sensors):
        for st in sens.rotations:
            if st.restricted:
                m = set_idx == k
                if m.any():
                    sub = np.zeros(q.shape[0], bool)
                    sub[m] = st.outside(t_out[m])
                    q[sub] |= OUTSIDE_VALIDITY


def calibrate_arrays(t_ns: np.ndarray, range_index: np.ndarray, digits: np.ndarray, temp: np.ndarray | None = None,
                     quality: np.ndarray | None = None, sets: Sequence[Any] = (), tables: Tables | None = None,
                     with_sigma: bool = True, engine: str = "numba", rescale: np.ndarray | None = None,
                     sensor: str | None = None, prev_range: float | None = None,
                     next_range: float | None = None) -> dict[str, np.ndarray]:
    """:func:`calibrate` returning a dict of numpy arrays (the streaming path; see :func:`calibrate`)."""
    tables = tables or make_tables(sets, sensor)
    cals = tables.calibrations
    t_in = np.asarray(t_ns, np.int64).reshape(-1)
    n = t_in.size
    c = np.asarray(digits, np.float64).reshape(n, 3)
    r = np.asarray(range_index, np.float64).reshape(-1)
    q = np.zeros(n, np.uint16) if quality is None else np.asarray(quality, np.uint16).copy()
    set_idx, outside = select_sets(cals, t_in)
    q[outside] |= OUTSIDE_VALIDITY
    if n and set_idx[0] == set_idx[-1] and not outside.any() and (set_idx == set_idx[0]).all():
        t_out = t_in + tables.time_shift_ns[set_idx[0]]  # one set: one shift
    else:
        t_out = t_in + tables.time_shift_ns[set_idx]
    kk = np.ones(n) if rescale is None else np.broadcast_to(np.asarray(rescale, np.float64), (n,)).copy()
    temp_arr = np.full(n, np.nan) if temp is None else np.ascontiguousarray(temp, np.float64).reshape(-1)
    ri = np.empty(n, np.int64)
    if engine not in ("numba", "numpy"):
        from fluxcal.errors import InputError

        raise InputError("engine", None, "'numba' or 'numpy'", repr(engine))
    dig = np.ascontiguousarray(c)  # rows with a NaN bit are skipped by both engines
    r = np.ascontiguousarray(r)
    if engine == "numba" and not tables.numpy_only:  # flags and chain in one pass of the fused kernel
        bm, bo, sm, so, tm, to = _run_kernel(dig, kk, ri, temp_arr, t_out, q, set_idx, tables, with_sigma,
                                             n >= PARALLEL_MIN, (r, prev_range, next_range))
        _flag_restricted(tables, set_idx, t_out, q)
    else:
        _flag_pass(dig, r, temp_arr, kk, set_idx, tables.count_min, tables.count_max, tables.integer_counts,
                   tables.n_ranges, tables.calibrated, tables.t_ref, q, ri, *TEMPERATURE_LIMITS_C)
        if n:
            q |= range_switch_flags(r, prev_range, next_range)
        _flag_restricted(tables, set_idx, t_out, q)
        bm, bo, sm, so = correct_numpy(dig, kk, ri, temp_arr, t_in, q, set_idx, tables, with_sigma)
        noise = tables.noise[set_idx][:, None]
        tm, to = np.sqrt(sm * sm + noise * noise), np.sqrt(so * so + noise * noise)
    return {"time_ns": t_out, "b_sensor": bm, "b_sc": bo, "sigma_sensor": sm, "sigma_sc": so,
            "sigma_total_sensor": tm, "sigma_total_sc": to, "quality": q, "set_index": set_idx, "range": r}


def to_dataset(out: dict[str, np.ndarray], tables: Tables) -> Any:
    """The L1 chunk as an :class:`xarray.Dataset` (dims ``time`` × ``component``; units, frames and the
    quality bits as attributes)."""
    import xarray as xr

    from fluxcal.pipeline.quality import describe_bits

    sens = tables.sensors[0]
    cal = tables.calibrations[0]
    frame_in, frame_out = sens.frame, sens.output_frame
    vec = ("time", "component")
    bits = describe_bits()

    def v(key: str, long: str, frame: str, kind: str) -> Any:
        return xr.Variable(vec, out[key], {"units": "nT", "long_name": long, "frame": frame, "kind": kind})

    ds = xr.Dataset(
        {"b_sensor": v("b_sensor", f"calibrated field, {frame_in} frame", frame_in, "field"),
         "b_sc": v("b_sc", f"calibrated field, {frame_out} frame", frame_out, "field"),
         "sigma_sensor": v("sigma_sensor", "1-sigma uncertainty from the calibration", frame_in, "sigma"),
         "sigma_sc": v("sigma_sc", "1-sigma uncertainty from the calibration", frame_out, "sigma"),
         "sigma_total_sensor": v("sigma_total_sensor", "1-sigma total uncertainty (calibration and sensor noise)",
                                 frame_in, "sigma"),
         "sigma_total_sc": v("sigma_total_sc", "1-sigma total uncertainty (calibration and sensor noise)",
                             frame_out, "sigma"),
         "quality": xr.Variable(("time",), out["quality"],
                                {"long_name": "quality bit mask (0 = good)",
                                 "flag_masks": np.array(list(BITS.values()), np.uint16),
                                 "flag_meanings": " ".join(n.lower() for n in BITS),
                                 "bits": "; ".join(f"bit {b.bit_length() - 1} ({b}) {nm}: {bits[nm]}"
                                                   for nm, b in BITS.items())}),
         "range": xr.Variable(("time",), out["range"], {"long_name": "measurement range in use"}),
         "set_index": xr.Variable(("time",), out["set_index"], {"long_name": "index of the calibration applied"})},
        coords={"time": ("time", np.asarray(out["time_ns"], np.int64).astype("datetime64[ns]"),
                         {"long_name": "sample time (UTC), shifted by the calibration's time shift"}),
                "component": ("component", np.array(["x", "y", "z"]))},
        attrs={"instrument": cal.instrument, "sensor": sens.name, "calibration_version": cal.version,
               "frame_sensor": frame_in, "frame_sc": frame_out,
               "rotation_chain": "; ".join(st.name for st in sens.rotations) or "none",
               "noise_level_nT": sens.noise_level_nT,
               "quality_bits": "; ".join(f"{b}={nm}" for nm, b in BITS.items()),
               "Conventions": "fluxcal L1"})
    return ds


def dataset_chunk(ds: Any) -> dict[str, np.ndarray]:
    """The writers' chunk dict of an L1 :class:`xarray.Dataset` (inverse of :func:`to_dataset`)."""
    out: dict[str, np.ndarray] = {"time_ns": np.asarray(ds["time"].values).astype("datetime64[ns]").astype(np.int64)}
    for k in ("b_sensor", "b_sc", "sigma_sensor", "sigma_sc", "sigma_total_sensor", "sigma_total_sc"):
        if k in ds:
            out[k] = np.asarray(ds[k].transpose("time", "component").values, np.float64)
    out["quality"] = np.asarray(ds["quality"].values, np.uint16)
    out["range"] = np.asarray(ds["range"].values, np.float64) if "range" in ds else np.full(out["time_ns"].size,
                                                                                             np.nan)
    if "set_index" in ds:
        out["set_index"] = np.asarray(ds["set_index"].values)
    return out


def calibrate(t_ns: np.ndarray, range_index: np.ndarray, digits: np.ndarray, temp: np.ndarray | None = None,
              quality: np.ndarray | None = None, sets: Sequence[Any] = (), tables: Tables | None = None,
              with_sigma: bool = True, engine: str = "numba", rescale: np.ndarray | None = None,
              sensor: str | None = None, prev_range: float | None = None, next_range: float | None = None) -> Any:
    """Calibrate one chunk of samples in memory.

    Parameters
    ----------
    t_ns : ndarray, shape (N,), int64 ns since 1970 (UTC)
    range_index : ndarray, shape (N,)
        Range numbers as read (invalid ones are flagged here).
    digits : ndarray, shape (N, 3)
        Raw counts (NaN for fill; non-integer values are valid where the instrument allows them).
    temp : ndarray, shape (N,), °C, or None
    quality : ndarray, shape (N,), uint16, optional
        Flags known beforehand (OR-ed with the flags set here).
    sets : list of Calibration or CalibrationSet
        In increasing priority (the last covering one wins).
    rescale : ndarray, shape (N,), optional
        Per-sample count factor (e.g. a compression width), default 1.
    sensor : str, optional
        Which sensor of the calibrations (default: the only one).
    prev_range, next_range : float, optional
        Range of the samples before/after this chunk (streaming: range switches across chunks).
    engine : {"numba", "numpy"}
        The fused kernel or the model's plain-numpy reference.

    Returns
    -------
    xarray.Dataset
        ``b_sensor``, ``b_sc``, ``sigma_sensor``, ``sigma_sc`` (calibration only), ``sigma_total_sensor``,
        ``sigma_total_sc`` (with the sensor noise) (time, component) nT; ``quality`` (time) uint16 with every
        flag set (SATURATED at the instrument's own count limits, FILL, RANGE_SWITCH, OUTSIDE_VALIDITY,
        TEMPERATURE_BAD, INVALID_DIGITS, INVALID_RANGE, UNCALIBRATED_RANGE); ``range``, ``set_index``;
        coordinate ``time`` (shifted, datetime64[ns]) and ``component``.  Frames and bit meanings are attributes.
    """
    tables = tables or make_tables(sets, sensor)
    out = calibrate_arrays(t_ns, range_index, digits, temp, quality, sets, tables, with_sigma, engine, rescale, sensor,
                           prev_range, next_range)
    return to_dataset(out, tables)
