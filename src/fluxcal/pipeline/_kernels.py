"""The compiled pieces of the telemetry chain (numba): the fused kernel and its inline helpers.

Imported only when a numba-compiled function is needed (``fluxcal.pipeline.chain`` itself imports
no numba: the import and the first call cost about 0.5 s of every process).  The same kernel is
written in C in ``_ckernel.c`` (the extension ``fluxcal.pipeline._ckernel``, compiled when the package
is built), which ``apply`` uses without numba when it is installed; the two are kept in step (same
arguments, same operation order) and tested against each other and the numpy reference.
numba's cache goes to the user's cache folder (:func:`fluxcal.io.user_cache.configure_numba_cache`),
never beside this file.

Conventions and the math: :mod:`fluxcal.pipeline.chain` (module docstring) and ``docs/pipeline.md``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from fluxcal.io.user_cache import configure_numba_cache
from fluxcal.pipeline.quality import (
    FILL,
    INVALID_DIGITS,
    INVALID_RANGE,
    NAN_MASK,
    RANGE_SWITCH,
    SATURATED,
    TEMPERATURE_BAD,
    UNCALIBRATED_RANGE,
)

configure_numba_cache()  # before the first cached function below is defined: not into the install

_FASTMATH = {"contract", "reassoc", "arcp", "nsz"}  # not 'nnan'/'ninf': the NaN checks must stay
_BLOCK = 1024


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, inline="always")
def _slerp(q0, q1, f, out):  # pragma: no cover - compiled
    """Shortest-arc slerp of unit quaternions, half angle ``atan2(|q1 − d q0|, d)`` (accurate when tiny)."""
    sgn, om, so = _slerp_arc(q0, q1)
    _slerp_at(q0, q1, f, sgn, om, so, out)


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, inline="always")
def _slerp_arc(q0, q1):  # pragma: no cover - compiled
    """The arc of :func:`_slerp` between two keys: the sign taking the short way, the angle, its sine."""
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
    return sgn, om, math.sin(om)


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, inline="always")
def _slerp_at(q0, q1, f, sgn, om, so, out):  # pragma: no cover - compiled
    """The point at fraction ``f`` of the arc of :func:`_slerp_arc` (normalised)."""
    if om < 1e-12:
        w0 = 1.0 - f
        w1 = f
    else:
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


#: Arcs up to this half angle (rad) take sin and cos from their Taylor series (as ``ARC_POLY`` of _ckernel.c).
_ARC_POLY = 0.03125


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, inline="always")
def _quat_bilinear(p, q, m):  # pragma: no cover - compiled
    """``H(p, q)`` into ``m`` (9,), row-major: the polarisation of the homogeneous quadratic form of
    :func:`_quat_matrix` (``H(q, q)`` is its matrix for a unit ``q``)."""
    px, py, pz, pw, qx, qy, qz, qw = p[0], p[1], p[2], p[3], q[0], q[1], q[2], q[3]
    m[0] = px * qx - py * qy - pz * qz + pw * qw
    m[1] = (px * qy + py * qx) - (pz * qw + pw * qz)
    m[2] = (px * qz + pz * qx) + (py * qw + pw * qy)
    m[3] = (px * qy + py * qx) + (pz * qw + pw * qz)
    m[4] = -px * qx + py * qy - pz * qz + pw * qw
    m[5] = (py * qz + pz * qy) - (px * qw + pw * qx)
    m[6] = (px * qz + pz * qx) - (py * qw + pw * qy)
    m[7] = (py * qz + pz * qy) + (px * qw + pw * qx)
    m[8] = -px * qx - py * qy + pz * qz + pw * qw


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, inline="always")
def _arc_setup(q0, q1, u, huu, ma, mb, mc):  # pragma: no cover - compiled
    """The arc of one key interval, once per interval (as ``arc_setup`` of _ckernel.c): the slerp of
    :func:`_slerp` written as ``q(f) = cos(f ω) q0 + sin(f ω) u`` (``u`` the unit part of the short-way
    ``q1`` orthogonal to ``q0``), whose rotation matrix is ``M(f) = ma + cos sin · mb + sin² · mc``
    (``ma = H(q0, q0)``, ``mb = 2 H(q0, u)``, ``mc = H(u, u) − H(q0, q0)``; ``u``, ``huu`` scratch (4,), (9,)).
    Returns ``(lin, poly, sgn, om)``: ``lin`` for an arc under 1e-12 rad (the normalised linear weights),
    ``poly`` for one up to ``_ARC_POLY`` rad (sin and cos by their series)."""
    d = q0[0] * q1[0] + q0[1] * q1[1] + q0[2] * q1[2] + q0[3] * q1[3]
    sgn = 1.0
    if d < 0.0:
        d = -d
        sgn = -1.0
    pp = 0.0
    for k in range(4):
        u[k] = sgn * q1[k] - d * q0[k]
        pp += u[k] * u[k]
    perp = math.sqrt(pp)
    om = math.atan2(perp, d)
    lin = om < 1e-12
    if not lin:
        for k in range(4):
            u[k] /= perp
        _quat_bilinear(q0, q0, ma)
        _quat_bilinear(q0, u, mb)
        _quat_bilinear(u, u, huu)
        for k in range(9):
            mb[k] = 2.0 * mb[k]
            mc[k] = huu[k] - ma[k]
    return lin, om <= _ARC_POLY, sgn, om


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, inline="always")
def _arc_matrix(poly, om, ma, mb, mc, f, m):  # pragma: no cover - compiled
    """The rotation matrix at fraction ``f`` of an arc of :func:`_arc_setup` of at least 1e-12 rad, into
    ``m`` (3, 3) (a shorter one: :func:`_slerp_at` with ``so = 1``, then :func:`_quat_matrix`)."""
    x = f * om
    if poly:
        x2 = x * x
        sn = x + x * x2 * (-1.0 / 6.0 + x2 * (1.0 / 120.0 + x2 * (-1.0 / 5040.0 + x2 * (1.0 / 362880.0))))
        cs = 1.0 + x2 * (-0.5 + x2 * (1.0 / 24.0 + x2 * (-1.0 / 720.0 + x2 * (1.0 / 40320.0
                                                                       + x2 * (-1.0 / 3628800.0)))))
    else:
        sn = math.sin(x)
        cs = math.cos(x)
    a = cs * sn
    b = sn * sn
    for p in range(3):
        for q in range(3):
            k = 3 * p + q
            m[p, q] = ma[k] + a * mb[k] + b * mc[k]


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, inline="always")
def _euler_fill(al, be, ga, transposed, m, dm):  # pragma: no cover - compiled
    """R(α, β, γ) of eq. (12) = R1(γ) R2(β) R3(α) and its analytic ∂/∂(α, β, γ), into ``m`` (3, 3) and
    ``dm`` (3, 3, 3) (derivative index first); transposed when ``transposed`` (M = Rᵀ)."""
    _euler_fill_sc(math.cos(al), math.sin(al), math.cos(be), math.sin(be), math.cos(ga), math.sin(ga), transposed,
                   m, dm)


@numba.njit(cache=True, nogil=True, fastmath=_FASTMATH, inline="always")
def _euler_fill_sc(ca, sa, cb, sb, cg, sg, transposed, m, dm):  # pragma: no cover - compiled
    """:func:`_euler_fill` from the angles' cosines and sines."""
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
        qa = np.empty(4)
        ua = np.empty(4)
        huu = np.empty(9)
        ma = np.empty(9)
        mb = np.empty(9)
        mc = np.empty(9)
        dv = np.zeros((3, 3))
        s_prev, jc = -1, 0  # the key interval of the previous sample (rotation series) and its arc
        arc_lin, arc_poly, arc_sgn, arc_om, arc_inv_dt = True, False, 1.0, 0.0, 1.0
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
            kd = kind[s]
            r00, r01, r02 = rot0[s, 0, 0], rot0[s, 0, 1], rot0[s, 0, 2]
            r10, r11, r12 = rot0[s, 1, 0], rot0[s, 1, 1], rot0[s, 1, 2]
            r20, r21, r22 = rot0[s, 2, 0], rot0[s, 2, 1], rot0[s, 2, 2]
            sa0, sa1, sa2 = sig0[s, 0], sig0[s, 1], sig0[s, 2]
            ca, sn, hb = 1.0, 0.0, 1.0  # cos, sin of the interpolated α times cos β (Euler kinds); 1 / cos² β
            if has_rot and not fixed:
                nk = nkeys[s]
                tq = float(t_out[i] - t0[s])
                last = key_t[s, nk - 1]
                if tq < 0.0:
                    tq = 0.0
                elif tq > last:
                    tq = last
                if s == s_prev and key_t[s, jc] <= tq and (tq < key_t[s, jc + 1] or jc == nk - 2):
                    j0 = jc  # the previous sample's key interval (samples come in time order): same arc
                else:
                    j0 = np.searchsorted(key_t[s, :nk], tq, side="right") - 1
                    if j0 < 0:
                        j0 = 0
                    elif j0 > nk - 2:
                        j0 = nk - 2
                    arc_lin, arc_poly, arc_sgn, arc_om = _arc_setup(key_q[s, j0], key_q[s, j0 + 1], ua, huu, ma, mb,
                                                                    mc)
                    arc_inv_dt = 1.0 / (key_t[s, j0 + 1] - key_t[s, j0])
                s_prev, jc = s, j0
                f = (tq - key_t[s, j0]) * arc_inv_dt
                # the keys are quaternions of M (kind 0) or of R (Euler kinds; M = Rᵀ for kind 2)
                if arc_lin:
                    _slerp_at(key_q[s, j0], key_q[s, j0 + 1], f, arc_sgn, arc_om, 1.0, qa)
                    _quat_matrix(qa, rq)
                else:
                    _arc_matrix(arc_poly, arc_om, ma, mb, mc, f, rq)
                if kd == 0:
                    sa0 = sa1 = sa2 = 0.0
                else:
                    sa0 = key_sig[s, j0, 0] + (key_sig[s, j0 + 1, 0] - key_sig[s, j0, 0]) * f
                    sa1 = key_sig[s, j0, 1] + (key_sig[s, j0 + 1, 1] - key_sig[s, j0, 1]) * f
                    sa2 = key_sig[s, j0, 2] + (key_sig[s, j0 + 1, 2] - key_sig[s, j0, 2]) * f
                    # the interpolated R's α = atan2(R01, R00): (R00, R01) = cos β (cos α, sin α), kept unnormalised
                    # (dv_β below is cos β times its value, its term weighted by 1 / cos² β = 1 / (R00² + R01²))
                    hh = rq[0, 0] * rq[0, 0] + rq[0, 1] * rq[0, 1]
                    if hh > 0.0:
                        ca, sn, hb = rq[0, 0], rq[0, 1], 1.0 / hh
                if kd == 2:
                    r00, r01, r02 = rq[0, 0], rq[1, 0], rq[2, 0]
                    r10, r11, r12 = rq[0, 1], rq[1, 1], rq[2, 1]
                    r20, r21, r22 = rq[0, 2], rq[1, 2], rq[2, 2]
                else:
                    r00, r01, r02 = rq[0, 0], rq[0, 1], rq[0, 2]
                    r10, r11, r12 = rq[1, 0], rq[1, 1], rq[1, 2]
                    r20, r21, r22 = rq[2, 0], rq[2, 1], rq[2, 2]
            if has_rot:
                bo0 = r00 * b0 + r01 * b1 + r02 * b2
                bo1 = r10 * b0 + r11 * b1 + r12 * b2
                bo2 = r20 * b0 + r21 * b1 + r22 * b2
            else:
                bo0, bo1, bo2 = b0, b1, b2
            b_o_out[i, 0] = bo0
            b_o_out[i, 1] = bo1
            b_o_out[i, 2] = bo2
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
            # dv[a] = (∂M/∂a) B_sensor, the angle derivatives of B_out (as _ckernel.c): a fixed stage's from the
            # table's derivative matrices; a series' (Euler kinds) from M itself, with R = R1(γ) R2(β) R3(α) of
            # eq. (12): ∂R/∂α = R A, ∂R/∂γ = G R, ∂R/∂β = R R3ᵀ B R3 (A, G, B the constant generators), so only
            # cos α and sin α are needed, here both times cos β (dv_β with them; its variance over cos² β)
            # (bo = B_out = M B_sensor):
            #   kind 1 (M = R):  dv_α = M (b1, −b0, 0), dv_β = M (−cα b2, −sα b2, cα b0 + sα b1),
            #                    dv_γ = (0, bo2, −bo1)
            #   kind 2 (M = Rᵀ): dv_α = (−bo1, bo0, 0), dv_β = (cα bo2, sα bo2, −(cα bo0 + sα bo1)),
            #                    dv_γ = M (0, −b2, b1)
            if fixed:
                for a in range(3):
                    for p in range(3):
                        dv[a, p] = drot0[s, a, p, 0] * b0 + drot0[s, a, p, 1] * b1 + drot0[s, a, p, 2] * b2
            elif kd == 1:
                y0, y1, y2 = -ca * b2, -sn * b2, ca * b0 + sn * b1
                dv[0, 0] = r00 * b1 - r01 * b0
                dv[0, 1] = r10 * b1 - r11 * b0
                dv[0, 2] = r20 * b1 - r21 * b0
                dv[1, 0] = r00 * y0 + r01 * y1 + r02 * y2
                dv[1, 1] = r10 * y0 + r11 * y1 + r12 * y2
                dv[1, 2] = r20 * y0 + r21 * y1 + r22 * y2
                dv[2, 0] = 0.0
                dv[2, 1] = bo2
                dv[2, 2] = -bo1
            elif kd == 2:
                dv[0, 0] = -bo1
                dv[0, 1] = bo0
                dv[0, 2] = 0.0
                dv[1, 0] = ca * bo2
                dv[1, 1] = sn * bo2
                dv[1, 2] = -(ca * bo0 + sn * bo1)
                dv[2, 0] = r02 * b1 - r01 * b2
                dv[2, 1] = r12 * b1 - r11 * b2
                dv[2, 2] = r22 * b1 - r21 * b2
            # (a matrix series has no angle sigmas: sa = 0, dv unused)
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
                    w = sa0 * sa0 if a == 0 else (sa1 * sa1 * hb if a == 1 else sa2 * sa2)  # β's over cos² β
                    if w != 0.0:
                        dd = dv[a, p]
                        v += w * dd * dd
                s_o_out[i, p] = math.sqrt(v)
                t_o_out[i, p] = math.sqrt(v + nz)


def _named(fn, name: str):
    """A copy of the Python function ``fn`` under another name.  numba names its cache files after the
    function and indexes them by signature, not by options: the serial and the parallel build of one
    function would share (and overwrite) one cache entry, and the parallel dispatcher would then load
    the serial machine code (half the speed on two cores).  Distinct names give distinct entries."""
    import types

    g = types.FunctionType(fn.__code__, fn.__globals__, name, fn.__defaults__, fn.__closure__)
    g.__qualname__ = name
    g.__doc__ = fn.__doc__
    return g


_correct_serial = numba.njit(cache=True, nogil=True, fastmath=_FASTMATH)(_named(_correct, "_correct_serial"))
_correct_parallel = numba.njit(parallel=True, cache=True, nogil=True, fastmath=_FASTMATH)(
    _named(_correct, "_correct_parallel"))


@numba.njit(cache=True, nogil=True)
def _flag_pass(c, r, temp, kk, set_idx, count_min, count_max, integer, n_ranges, calibrated, t_ref, q, ri,
               lo_t, hi_t):  # pragma: no cover - compiled
    """One pass of the per-sample flags (counts, rescale, range, temperature); fills ``q`` and ``ri``
    (the numpy engine's pass: RANGE_SWITCH is left to :func:`~fluxcal.pipeline.quality.range_switch_flags`)."""
    for i in range(c.shape[0]):
        _flag_one(i, c, r, temp, kk, set_idx, count_min, count_max, integer, n_ranges, calibrated, t_ref, q, ri,
                  lo_t, hi_t, False, 0.0, False, 0.0, False)
