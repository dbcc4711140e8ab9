"""The correction chain: raw digits to calibrated field, with per-vector uncertainty.

For sample ``i`` with range ``r``, calibration set ``s`` and temperature ``T``:

1. temperature model (where RESULT/OFFSETS define one, ``ΔT = T − T_ref``)::

       A_j(T) = A_j (1 + s_j ΔT),     O_j(T) = O_j + k_j ΔT

2. sensitivity and offset of the range in use (eq. 2 solved for the sensor-frame field)::

       u = A(T) M − O(T)                (sensor axes, nT; M in digits)

3. non-orthogonality, Cε of eq. (3) from the ``average`` sensor angles::

       B_mirror = Cε⁻¹ u                (orthogonal sensor-mirror frame)

4. rotation to the spacecraft frame, ``R(t)`` of eq. (12) with the nominal attitude
   composed with the in-flight alignment valid at ``t``::

       B_sc = R(t)ᵀ B_mirror

Uncertainty (first order, per vector)::

    Σ_u   = diag(M) Σ_A diag(M) + diag(σ_O² + A²/12)          (the A²/12 term: 1-digit quantization)
    Σ_m   = Cε⁻¹ Σ_u Cε⁻ᵀ + J_ε Σ_ε J_εᵀ,   J_ε[:, k] = −Cε⁻¹ (∂Cε/∂ε_k) B_mirror
    Σ_sc  = Rᵀ Σ_m R + J_R Σ_R J_Rᵀ,       J_R[:, k] = (∂R/∂a_k)ᵀ B_mirror

and the reported sigmas are the square roots of the diagonals.

:func:`correct_kernel` is the fused numba kernel (one pass, no temporaries);
:func:`correct_numpy` is the plain numpy formulation used as the reference in the tests
and as the naive baseline of the benchmark.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from fluxcal.pipeline.calibration import CalibrationSet, c_epsilon_derivatives, euler_derivatives, euler_rotations
from fluxcal.pipeline.quality import (
    NAN_MASK,
    OUTSIDE_VALIDITY,
    TEMPERATURE_BAD,
    TEMPERATURE_LIMITS_C,
    UNCALIBRATED_RANGE,
)

__all__ = ["Tables", "calibrate", "correct_kernel", "correct_numpy", "make_tables", "select_sets", "sigma_tables"]


@dataclass(frozen=True)
class Tables:
    """Per-set lookup tables for the kernels (S sets, R ranges).

    Attributes
    ----------
    A, O : (S, R, 3)          sensitivity (nT/digit), offset (nT)
    A_cov : (S, R, 3, 3)      sensitivity covariance
    O_sig : (S, R, 3)         offset sigma
    t_ref : (S, R)            temperature reference (NaN: no model)
    o_slope, s_slope : (S, R, 3)
    c_inv : (S, 3, 3)         Cε⁻¹
    g_eps : (S, 6, 3, 3)      −Cε⁻¹ ∂Cε/∂ε_k
    eps_cov : (S, 6, 6)       sensor-angle covariance, rad²
    h_eps : (S, 3, 3, 3, 3)   H[p, m, x, y] = Σ_kl g[k, p, x] Σε[k, l] g[l, m, y], so that
                              (J_ε Σ_ε J_εᵀ)[p, m] = Σ_xy H[p, m, x, y] b_x b_y
    """

    A: np.ndarray
    A_cov: np.ndarray
    O: np.ndarray
    O_sig: np.ndarray
    t_ref: np.ndarray
    o_slope: np.ndarray
    s_slope: np.ndarray
    c_inv: np.ndarray
    g_eps: np.ndarray
    eps_cov: np.ndarray
    h_eps: np.ndarray


def make_tables(sets: list[CalibrationSet]) -> Tables:
    """Stack the calibration sets into kernel tables."""
    c_inv = np.stack([np.linalg.inv(s.c_eps) for s in sets])
    g = np.stack([-np.einsum("ij,kjl->kil", ci, c_epsilon_derivatives(s.sensor_angles_rad))
                  for ci, s in zip(c_inv, sets)])
    eps_cov = np.stack([s.sensor_angles_cov for s in sets])
    h = np.einsum("skpx,skl,slmy->spmxy", g, eps_cov, g)
    return Tables(
        A=np.stack([s.sensitivity for s in sets]), A_cov=np.stack([s.sensitivity_cov for s in sets]),
        O=np.stack([s.offset for s in sets]), O_sig=np.stack([s.offset_sigma for s in sets]),
        t_ref=np.stack([s.temperature_reference_C for s in sets]),
        o_slope=np.stack([s.offset_slope for s in sets]), s_slope=np.stack([s.sensitivity_rel_slope for s in sets]),
        c_inv=c_inv, g_eps=g, eps_cov=eps_cov, h_eps=h)


def _correct(digits, rng, temp, quality, set_idx, rot_idx,
             A, A_cov, O, O_sig, t_ref, o_slope, s_slope, c_inv, w_m, k_m,
             rot, w_sc, k_sc, with_sigma,
             b_m_out, b_sc_out, s_m_out, s_sc_out):  # pragma: no cover - compiled
    """Fused correction kernel (scalar locals only: no allocation per sample).

    The variances are quadratic forms with precomputed coefficients (see :func:`sigma_tables`)::

        var_p = w[p] · (Σu00, Σu11, Σu22, Σu01, Σu02, Σu12) + k[p] · (b0², b1², b2², b0b1, b0b2, b1b2)
    """
    n = digits.shape[0]
    for i in numba.prange(n):
        q = quality[i]
        if q & NAN_MASK:
            for j in range(3):
                b_m_out[i, j] = np.nan
                b_sc_out[i, j] = np.nan
                s_m_out[i, j] = np.nan
                s_sc_out[i, j] = np.nan
            continue
        s = set_idx[i]
        r = rng[i]
        dt = 0.0
        tr = t_ref[s, r]
        if not np.isnan(tr) and not (q & TEMPERATURE_BAD):
            dt = temp[i] - tr
        m0, m1, m2 = digits[i, 0], digits[i, 1], digits[i, 2]
        g0 = 1.0 + s_slope[s, r, 0] * dt
        g1 = 1.0 + s_slope[s, r, 1] * dt
        g2 = 1.0 + s_slope[s, r, 2] * dt
        a0, a1, a2 = A[s, r, 0] * g0, A[s, r, 1] * g1, A[s, r, 2] * g2
        u0 = a0 * m0 - (O[s, r, 0] + o_slope[s, r, 0] * dt)
        u1 = a1 * m1 - (O[s, r, 1] + o_slope[s, r, 1] * dt)
        u2 = a2 * m2 - (O[s, r, 2] + o_slope[s, r, 2] * dt)
        b0 = c_inv[s, 0, 0] * u0 + c_inv[s, 0, 1] * u1 + c_inv[s, 0, 2] * u2
        b1 = c_inv[s, 1, 0] * u0 + c_inv[s, 1, 1] * u1 + c_inv[s, 1, 2] * u2
        b2 = c_inv[s, 2, 0] * u0 + c_inv[s, 2, 1] * u1 + c_inv[s, 2, 2] * u2
        k = rot_idx[i]
        b_m_out[i, 0] = b0
        b_m_out[i, 1] = b1
        b_m_out[i, 2] = b2
        for j in range(3):
            b_sc_out[i, j] = rot[k, 0, j] * b0 + rot[k, 1, j] * b1 + rot[k, 2, j] * b2
        if not with_sigma:
            continue
        # Σ_u: sensitivity covariance scaled by the digits; offset and 1-digit quantization on the diagonal
        mg0, mg1, mg2 = m0 * g0, m1 * g1, m2 * g2
        c00 = mg0 * mg0 * A_cov[s, r, 0, 0] + O_sig[s, r, 0] * O_sig[s, r, 0] + a0 * a0 * (1.0 / 12.0)
        c11 = mg1 * mg1 * A_cov[s, r, 1, 1] + O_sig[s, r, 1] * O_sig[s, r, 1] + a1 * a1 * (1.0 / 12.0)
        c22 = mg2 * mg2 * A_cov[s, r, 2, 2] + O_sig[s, r, 2] * O_sig[s, r, 2] + a2 * a2 * (1.0 / 12.0)
        c01 = mg0 * mg1 * A_cov[s, r, 0, 1]
        c02 = mg0 * mg2 * A_cov[s, r, 0, 2]
        c12 = mg1 * mg2 * A_cov[s, r, 1, 2]
        e00, e11, e22, e01, e02, e12 = b0 * b0, b1 * b1, b2 * b2, b0 * b1, b0 * b2, b1 * b2
        for p in range(3):
            v = (w_m[s, p, 0] * c00 + w_m[s, p, 1] * c11 + w_m[s, p, 2] * c22 + w_m[s, p, 3] * c01
                 + w_m[s, p, 4] * c02 + w_m[s, p, 5] * c12
                 + k_m[s, p, 0] * e00 + k_m[s, p, 1] * e11 + k_m[s, p, 2] * e22 + k_m[s, p, 3] * e01
                 + k_m[s, p, 4] * e02 + k_m[s, p, 5] * e12)
            s_m_out[i, p] = np.sqrt(v)
            v = (w_sc[k, p, 0] * c00 + w_sc[k, p, 1] * c11 + w_sc[k, p, 2] * c22 + w_sc[k, p, 3] * c01
                 + w_sc[k, p, 4] * c02 + w_sc[k, p, 5] * c12
                 + k_sc[k, p, 0] * e00 + k_sc[k, p, 1] * e11 + k_sc[k, p, 2] * e22 + k_sc[k, p, 3] * e01
                 + k_sc[k, p, 4] * e02 + k_sc[k, p, 5] * e12)
            s_sc_out[i, p] = np.sqrt(v)


# fastmath without 'nnan'/'ninf' (the NaN checks must stay): contraction and reassociation only
_FASTMATH = {"contract", "reassoc", "arcp", "nsz"}
_correct_serial = numba.njit(cache=True, nogil=True, fastmath=_FASTMATH)(_correct)
_correct_parallel = numba.njit(parallel=True, cache=True, nogil=True, fastmath=_FASTMATH)(_correct)
PARALLEL_MIN = 50_000


def correct_kernel(digits, *args) -> None:
    """Fused numba kernel of the chain (see the module docstring); writes into the ``*_out`` arrays.

    Arguments, in order: ``digits (N, 3) float64; rng, set_idx, rot_idx (N,) int64; temp (N,)
    float64; quality (N,) uint16; A, A_cov, O, O_sig, t_ref, o_slope, s_slope, c_inv``
    (see :class:`Tables`); ``w_m, k_m (S, 3, 6)``; ``rot (T, 3, 3); w_sc, k_sc (T, 3, 6)``
    (see :func:`sigma_tables`); ``with_sigma; b_m_out, b_sc_out, s_m_out, s_sc_out (N, 3)``.  Chunks of at least
    ``PARALLEL_MIN`` samples run multi-threaded (numba ``prange``), smaller ones serially
    (thread start-up would dominate).
    """
    fn = _correct_parallel if digits.shape[0] >= PARALLEL_MIN else _correct_serial
    fn(digits, *args)


def _quad(m: np.ndarray) -> np.ndarray:
    """Coefficients c (..., 3, 6) with diag(M S Mᵀ)_p = c[p] · (S00, S11, S22, S01, S02, S12) for symmetric S."""
    c = np.empty((*m.shape[:-2], 3, 6))
    c[..., 0], c[..., 1], c[..., 2] = m[..., :, 0] ** 2, m[..., :, 1] ** 2, m[..., :, 2] ** 2
    c[..., 3] = 2 * m[..., :, 0] * m[..., :, 1]
    c[..., 4] = 2 * m[..., :, 0] * m[..., :, 2]
    c[..., 5] = 2 * m[..., :, 1] * m[..., :, 2]
    return c


def _sym6(q: np.ndarray) -> np.ndarray:
    """(..., 3, 3, 3) tensor Q[p, x, y] of quadratic forms b·Q[p]·b -> coefficients (..., 3, 6) on
    (b0², b1², b2², b0b1, b0b2, b1b2)."""
    c = np.empty((*q.shape[:-2], 6))
    c[..., 0], c[..., 1], c[..., 2] = q[..., 0, 0], q[..., 1, 1], q[..., 2, 2]
    c[..., 3] = q[..., 0, 1] + q[..., 1, 0]
    c[..., 4] = q[..., 0, 2] + q[..., 2, 0]
    c[..., 5] = q[..., 1, 2] + q[..., 2, 1]
    return c


def sigma_tables(tables: Tables, rot_set: np.ndarray, rot: np.ndarray, drot: np.ndarray,
                 rot_sig: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Coefficients of the variance quadratic forms used by the fused kernel.

    Parameters
    ----------
    rot_set : (T,) int
        The calibration set of each rotation entry.
    rot, drot, rot_sig : (T, 3, 3), (T, 3, 3, 3), (T, 3)

    Returns
    -------
    w_m, k_m : (S, 3, 6)
        Sensor-mirror frame: ``diag(Cε⁻¹ Σu Cε⁻ᵀ)`` and ``diag(J_ε Σ_ε J_εᵀ)`` coefficients.
    w_sc, k_sc : (T, 3, 6)
        Spacecraft frame: ``diag(Rᵀ Cε⁻¹ Σu Cε⁻ᵀ R)`` and ``diag(Rᵀ J_ε Σ_ε J_εᵀ R + J_R Σ_R J_Rᵀ)``.
    """
    h = tables.h_eps
    w_m = _quad(tables.c_inv)
    k_m = _sym6(np.einsum("sppxy->spxy", h))
    p_sc = np.einsum("tqp,tqx->tpx", rot, tables.c_inv[rot_set])
    w_sc = _quad(p_sc)
    q_sc = np.empty((rot.shape[0], 3, 3, 3))
    for s in np.unique(rot_set):
        m = rot_set == s
        q_sc[m] = np.einsum("tqp,tmp,qmxy->tpxy", rot[m], rot[m], h[s])
    q_sc += np.einsum("tk,tkxp,tkyp->tpxy", rot_sig ** 2, drot, drot)
    return w_m, k_m, w_sc, _sym6(q_sc)


def correct_numpy(digits, rng, temp, quality, set_idx, rot_idx, tables: Tables, rot, drot, rot_sig,
                  with_sigma: bool = True):
    """The chain in plain vectorized numpy (reference implementation and naive baseline).

    Same arguments as :func:`correct_kernel` (tables unpacked from ``tables``); returns
    ``(b_mirror, b_sc, sigma_mirror, sigma_sc)``, each shape (N, 3).
    """
    t = tables
    n = digits.shape[0]
    r = np.asarray(rng, np.int64)
    s = np.asarray(set_idx, np.int64)
    tr = t.t_ref[s, r]
    use_t = np.isfinite(tr) & ((quality & TEMPERATURE_BAD) == 0)
    dt = np.where(use_t, np.nan_to_num(temp - np.nan_to_num(tr)), 0.0)
    gain = 1.0 + t.s_slope[s, r] * dt[:, None]
    a = t.A[s, r] * gain
    u = a * digits - (t.O[s, r] + t.o_slope[s, r] * dt[:, None])
    bm = np.einsum("nij,nj->ni", t.c_inv[s], u)
    R = rot[rot_idx]
    bsc = np.einsum("nji,nj->ni", R, bm)
    sm = ssc = np.full((n, 3), np.nan)
    if with_sigma:
        cu = digits[:, :, None] * digits[:, None, :] * t.A_cov[s, r] * gain[:, :, None] * gain[:, None, :]
        cu = cu + np.einsum("ni,ij->nij", t.O_sig[s, r] ** 2 + a ** 2 / 12.0, np.eye(3))
        ci = t.c_inv[s]
        cm = ci @ cu @ np.swapaxes(ci, 1, 2)
        je = np.einsum("nkij,nj->nik", t.g_eps[s], bm)
        cm = cm + je @ t.eps_cov[s] @ np.swapaxes(je, 1, 2)
        csc = np.swapaxes(R, 1, 2) @ cm @ R
        jr = np.einsum("nkji,nj->nik", drot[rot_idx], bm)
        csc = csc + np.einsum("nik,nk,njk->nij", jr, rot_sig[rot_idx] ** 2, jr)
        sm = np.sqrt(np.einsum("nii->ni", cm))
        ssc = np.sqrt(np.einsum("nii->ni", csc))
    bad = (quality & NAN_MASK) != 0
    for arr in (bm, bsc, sm, ssc):
        arr[bad] = np.nan
    return bm, bsc, sm, ssc


def select_sets(sets: list[CalibrationSet], t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pick the calibration set of each sample: the last set (highest priority) whose
    validity covers it; samples covered by none get the nearest set in time and are flagged.

    Returns
    -------
    set_idx : ndarray, shape (N,), int64
    outside : ndarray, shape (N,), bool
    """
    t = np.asarray(t_ns, np.int64)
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


def calibrate(t_ns: np.ndarray, rng: np.ndarray, digits: np.ndarray, temp: np.ndarray | None,
              quality: np.ndarray, sets: list[CalibrationSet], tables: Tables | None = None,
              with_sigma: bool = True, engine: str = "numba") -> dict[str, np.ndarray]:
    """Calibrate one chunk of samples.

    Parameters
    ----------
    t_ns : ndarray, shape (N,), int64 ns since 1970 (UTC)
    rng : ndarray, shape (N,)
        Range numbers (any invalid ones already flagged in ``quality``).
    digits : ndarray, shape (N, 3), float64
    temp : ndarray, shape (N,), °C, or None
    quality : ndarray, shape (N,), uint16
        Flags found so far (digits, range, range switch); completed here with
        OUTSIDE_VALIDITY, TEMPERATURE_BAD and UNCALIBRATED_RANGE.
    sets : list of CalibrationSet
        In increasing priority (the last covering set wins).
    engine : {"numba", "numpy"}

    Returns
    -------
    dict
        ``b_sensor``, ``b_sc``, ``sigma_sensor``, ``sigma_sc`` (N, 3) nT and ``quality`` (N,).
    """
    tables = tables or make_tables(sets)
    n = t_ns.shape[0]
    q = np.asarray(quality, np.uint16).copy()
    set_idx, outside = select_sets(sets, t_ns)
    q[outside] |= OUTSIDE_VALIDITY
    nr = tables.A.shape[1]
    r = np.asarray(rng, dtype=np.float64)
    valid_r = np.isfinite(r) & (r >= 0) & (r <= nr - 1) & (r == np.round(r))
    ri = np.where(valid_r, r, 0).astype(np.int64)
    uncal = valid_r & np.isnan(tables.A[set_idx, ri]).any(axis=1)
    q[uncal] |= UNCALIBRATED_RANGE
    temp_arr = np.full(n, np.nan) if temp is None else np.asarray(temp, np.float64)
    needs_t = np.isfinite(tables.t_ref[set_idx, ri])
    lo, hi = TEMPERATURE_LIMITS_C
    with np.errstate(invalid="ignore"):
        bad_t = ~np.isfinite(temp_arr) | (temp_arr < lo) | (temp_arr > hi)
    q[needs_t & bad_t] |= TEMPERATURE_BAD
    # rotations
    if all(s.alignment.is_constant for s in sets):
        ang = np.stack([s.alignment.nominal_rad + s.alignment.deviation_rad[0] for s in sets])
        rsig = np.stack([s.alignment.sigma_rad[0] for s in sets])
        rot_idx = set_idx  # constant alignments carry no validity restriction of their own
    else:
        ang = np.empty((n, 3))
        rsig = np.empty((n, 3))
        for k, s in enumerate(sets):
            m = set_idx == k
            if m.any():
                ang[m], rsig[m] = s.alignment.angles_at(t_ns[m])
                q[m & _expand(s.alignment.outside(t_ns[m]), m)] |= OUTSIDE_VALIDITY
        rot_idx = np.arange(n, dtype=np.int64)
    rot = euler_rotations(ang)
    drot = euler_derivatives(ang) if with_sigma else np.zeros((*rot.shape[:1], 3, 3, 3))
    dig = np.ascontiguousarray(digits, dtype=np.float64)
    dig = np.where(np.isfinite(dig), dig, 0.0) if (q & NAN_MASK).any() else dig
    if engine == "numpy":
        bm, bsc, sm, ssc = correct_numpy(dig, ri, temp_arr, q, set_idx, rot_idx, tables, rot, drot, rsig, with_sigma)
    else:
        bm, bsc = np.empty((n, 3)), np.empty((n, 3))
        sm, ssc = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
        rot_set = np.arange(len(sets)) if rot_idx is set_idx else set_idx
        if with_sigma:
            w_m, k_m, w_sc, k_sc = sigma_tables(tables, rot_set, rot, drot, rsig)
        else:
            w_m = k_m = np.zeros((len(sets), 3, 6))
            w_sc = k_sc = np.zeros((rot.shape[0], 3, 6))
        correct_kernel(dig, ri, temp_arr, q, set_idx, rot_idx, tables.A, tables.A_cov, tables.O, tables.O_sig,
                       tables.t_ref, tables.o_slope, tables.s_slope, tables.c_inv, w_m, k_m,
                       rot, w_sc, k_sc, with_sigma, bm, bsc, sm, ssc)
    return {"b_sensor": bm, "b_sc": bsc, "sigma_sensor": sm, "sigma_sc": ssc, "quality": q, "set_index": set_idx}


def _expand(sub: np.ndarray, mask: np.ndarray) -> np.ndarray:
    full = np.zeros(mask.shape, bool)
    full[mask] = sub
    return full
