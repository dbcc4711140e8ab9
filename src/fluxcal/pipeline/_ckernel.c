/*
 * The fused correction kernel of fluxcal's telemetry chain, in C, compiled when the package is built
 * (setup.py: setuptools' build_ext, no -ffast-math, -ffp-contract=off).
 *
 * One function, ``correct``, with the arguments of fluxcal.pipeline._kernels._correct in the same
 * order (see fluxcal.pipeline.chain._run_kernel, which builds them) and the same arithmetic, written
 * in the same operation order as that source, so that it gives the numba kernel's numbers to
 * rounding (strict IEEE 754 here: no contraction into FMA, no reassociation).  The math, frames and
 * sign conventions are those of fluxcal.pipeline.chain (module docstring) and docs/pipeline.md:
 * B_sensor = Mx u + offset_after in the sensor frame, B_out = M(t) B_sensor in the output frame, nT.
 *
 * The arguments are checked (buffer formats, shapes, every index into the tables) before the GIL is
 * dropped; a mismatch raises ValueError or TypeError and writes nothing.  The loop runs without the
 * GIL, so several calls on disjoint slices run side by side on threads.
 *
 * Copyright (c) the fluxcal authors; BSD-3-Clause (see LICENSE).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* Two doubles side by side (SSE2 on x86-64, NEON on arm64: both in the baseline, no -march): GCC's and
 * Clang's vector extensions; each lane's arithmetic is the scalar's, operation for operation (IEEE 754 per
 * lane), so the numbers do not change.  Other compilers take the scalar code, as does a build with
 * -DFLUXCAL_NO_V2D (tests/unit/test_ckernel_simd.py: both builds give the same bits). */
#if (defined(__GNUC__) || defined(__clang__)) && !defined(FLUXCAL_NO_V2D)
#define HAVE_V2D 1
typedef double v2d __attribute__((vector_size(16)));
typedef double v2d_u __attribute__((vector_size(16), aligned(8))); /* an unaligned load or store */
#endif

/* x is an integer (x finite or infinite, not NaN): floor(x) == x without libm's floor (x86-64's baseline has
 * no rounding instruction, so GCC calls it): every double of magnitude >= 2^52 is an integer, and below it
 * truncation to int64 is exact for integers and changes every non-integer. */
static inline int integral(double x)
{
    return !(fabs(x) < 4503599627370496.0) || (double)(int64_t)x == x;
}

/* The argument layout: fluxcal.pipeline.chain checks it before it uses this module. */
#define KERNEL_ABI 1
/* The SHA-256 of this file as built (setup.py defines it; "" for a build by other means). */
#ifndef KERNEL_SOURCE_SHA256
#define KERNEL_SOURCE_SHA256 ""
#endif

/* Quality bits: fluxcal.pipeline.quality (checked against it at load time). */
#define SATURATED (1u << 0)
#define FILL (1u << 1)
#define RANGE_SWITCH (1u << 2)
#define OUTSIDE_VALIDITY (1u << 3)
#define TEMPERATURE_BAD (1u << 4)
#define INVALID_DIGITS (1u << 5)
#define INVALID_RANGE (1u << 6)
#define UNCALIBRATED_RANGE (1u << 7)
#define NAN_MASK (FILL | INVALID_DIGITS | INVALID_RANGE | UNCALIBRATED_RANGE) /* the rows left NaN */

#define NARGS 52
/* The per-calibration constants of the out-frame sigma of a fixed rotation, set once per call (set_t):
 * SET_XX + 3 k + p, the products of row p of rot0 (x0 x0, x1 x1, x2 x2, x0 x1, x0 x2, x1 x2)[k];
 * SET_DV + 9 ax + 3 k + p = drot0[ax][p][k]; rows p = 0, 1 side by side. */
#define SET_XX 0
#define SET_DV 18
#define SET_T 45
/* Per calibration and range (pairs_t), set once per call: PAIRS_T + 6 q + p, the terms of the six pair sums
 * of Sigma_B (w6[p][q], then mc6[p][q - 6] for q >= 6); MX_T + 2 k + p = mx[p][k] (rows 0, 1 side by
 * side); COV_T: gcov's (00, 11, 22, 01, 02, 12) entries, then obcov's. */
#define PAIRS_T 0
#define MX_T 72
#define COV_T 78
#define SR_T 90

typedef struct {
    Py_buffer view;
    int held;
} arg_buf;

/* Take a C-contiguous buffer of ``ndim`` dimensions of the element kind ``kind`` ('d' float64,
 * 'q' int64, 'H' uint16, '?' bool); ``writable`` asks for a writable one. */
static int take(PyObject *obj, arg_buf *b, const char *name, char kind, int ndim, int writable)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, &b->view, flags) != 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "correct: %s must be a C-contiguous%s array", name,
                     writable ? " writable" : "");
        return -1;
    }
    b->held = 1;
    const char *f = b->view.format ? b->view.format : "B";
    if (*f == '@' || *f == '=' || *f == '<') {
        f++;
    }
    Py_ssize_t size;
    int ok;
    switch (kind) {
    case 'd': ok = (*f == 'd'); size = 8; break;
    case 'q': ok = (*f == 'q' || *f == 'l'); size = 8; break;
    case 'H': ok = (*f == 'H'); size = 2; break;
    default: ok = (*f == '?'); size = 1; break;
    }
    ok = ok && f[1] == '\0' && b->view.itemsize == size;
    if (!ok || b->view.ndim != ndim) {
        PyErr_Format(PyExc_TypeError, "correct: %s must be a %d-d array of %s, found format %s with %d dims",
                     name, ndim, kind == 'd' ? "float64" : kind == 'q' ? "int64" : kind == 'H' ? "uint16" : "bool",
                     b->view.format ? b->view.format : "B", b->view.ndim);
        return -1;
    }
    return 0;
}

/* The shape of ``b`` must be ``want`` (``ndim`` entries). */
static int shape_is(const arg_buf *b, const char *name, int ndim, const Py_ssize_t *want)
{
    for (int k = 0; k < ndim; k++) {
        if (b->view.shape[k] != want[k]) {
            PyErr_Format(PyExc_ValueError, "correct: %s has length %zd along axis %d, expected %zd", name,
                         b->view.shape[k], k, want[k]);
            return -1;
        }
    }
    return 0;
}

/* ------------------------------------------------------------------------------------------ helpers */
/* The arc of one key interval, set up once per interval: the slerp between the unit quaternions q0 and q1
 * (shortest arc, half angle om = atan2(|s q1 - d q0|, d), d = |q0 . q1|, s its sign) written as
 *     q(f) = cos(f om) q0 + sin(f om) u,      u = (s q1 - d q0) / |s q1 - d q0|   (unit, orthogonal to q0),
 * which is sin((1 - f) om)/sin(om) q0 + sin(f om)/sin(om) s q1 (the slerp's weights) rewritten, and its
 * rotation matrix, quadratic in q, as
 *     M(f) = H(q0, q0) + cos(f om) sin(f om) 2 H(q0, u) + sin^2(f om) (H(u, u) - H(q0, q0))
 * with H the symmetric bilinear form of the quaternion's rotation matrix (H(q, q) = M(q) for a unit q),
 * using cos^2 = 1 - sin^2.  Per sample: one sine and one cosine (on an arc up to ARC_POLY rad, an
 * alignment's usual steps, by their Taylor series: 5 terms each, the first omitted term under 1e-22 of the
 * value; no libm call), 9 entries of two products each; no normalisation (|q(f)| = 1 by construction).  An arc under 1e-12 rad keeps the normalised linear
 * weights (1 - f, f) of the reference (``lin``). */
#define ARC_POLY 0.03125 /* arcs up to this half angle (rad) take sin and cos from their Taylor series */

typedef struct {
    int lin;            /* om < 1e-12: q(f) = normalise((1 - f) q0 + f s q1) */
    int poly;           /* om <= ARC_POLY: sin and cos by their series (to rounding there: next terms < 1e-22) */
    double sgn, om;     /* the sign taking the short way, the half angle (rad) */
    double inv_dt;      /* 1 / the interval's length (ns): f = (t - t_j) inv_dt */
    double ma[9], mb[9], mc[9]; /* M(f) = ma + cos sin mb + sin^2 mc (row-major) */
} arc_t;

/* H(p, q), row-major into m: the polarisation of the homogeneous quadratic form of the rotation matrix of a
 * unit quaternion (x, y, z, w), M = [[1 - 2(y^2 + z^2), 2(xy - zw), 2(xz + yw)], ...] (v' = M v). */
static void quat_bilinear(const double *p, const double *q, double *m)
{
    double px = p[0], py = p[1], pz = p[2], pw = p[3], qx = q[0], qy = q[1], qz = q[2], qw = q[3];
    m[0] = px * qx - py * qy - pz * qz + pw * qw;
    m[1] = (px * qy + py * qx) - (pz * qw + pw * qz);
    m[2] = (px * qz + pz * qx) + (py * qw + pw * qy);
    m[3] = (px * qy + py * qx) + (pz * qw + pw * qz);
    m[4] = -px * qx + py * qy - pz * qz + pw * qw;
    m[5] = (py * qz + pz * qy) - (px * qw + pw * qx);
    m[6] = (px * qz + pz * qx) - (py * qw + pw * qy);
    m[7] = (py * qz + pz * qy) + (px * qw + pw * qx);
    m[8] = -px * qx - py * qy + pz * qz + pw * qw;
}

static void arc_setup(const double *q0, const double *q1, arc_t *arc)
{
    double d = q0[0] * q1[0] + q0[1] * q1[1] + q0[2] * q1[2] + q0[3] * q1[3];
    double s = 1.0;
    if (d < 0.0) {
        d = -d;
        s = -1.0;
    }
    double u[4], pp = 0.0;
    for (int k = 0; k < 4; k++) {
        u[k] = s * q1[k] - d * q0[k];
        pp += u[k] * u[k];
    }
    double perp = sqrt(pp);
    arc->sgn = s;
    arc->om = atan2(perp, d);
    arc->lin = arc->om < 1e-12;
    arc->poly = arc->om <= ARC_POLY;
    if (arc->lin) {
        return;
    }
    for (int k = 0; k < 4; k++) {
        u[k] /= perp;
    }
    double huu[9];
    quat_bilinear(q0, q0, arc->ma);
    quat_bilinear(q0, u, arc->mb);
    quat_bilinear(u, u, huu);
    for (int k = 0; k < 9; k++) {
        arc->mb[k] = 2.0 * arc->mb[k];
        arc->mc[k] = huu[k] - arc->ma[k];
    }
}

/* M at fraction f of the arc, row-major into m. */
static void arc_matrix(const arc_t *arc, const double *q0, const double *q1, double f, double *m)
{
    if (arc->lin) {
        double q[4], nrm = 0.0;
        for (int k = 0; k < 4; k++) {
            q[k] = (1.0 - f) * q0[k] + f * arc->sgn * q1[k];
            nrm += q[k] * q[k];
        }
        nrm = sqrt(nrm);
        for (int k = 0; k < 4; k++) {
            q[k] /= nrm;
        }
        m[0] = 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]);
        m[1] = 2.0 * (q[0] * q[1] - q[2] * q[3]);
        m[2] = 2.0 * (q[0] * q[2] + q[1] * q[3]);
        m[3] = 2.0 * (q[0] * q[1] + q[2] * q[3]);
        m[4] = 1.0 - 2.0 * (q[0] * q[0] + q[2] * q[2]);
        m[5] = 2.0 * (q[1] * q[2] - q[0] * q[3]);
        m[6] = 2.0 * (q[0] * q[2] - q[1] * q[3]);
        m[7] = 2.0 * (q[1] * q[2] + q[0] * q[3]);
        m[8] = 1.0 - 2.0 * (q[0] * q[0] + q[1] * q[1]);
        return;
    }
    double x = f * arc->om, sn, cs;
    if (arc->poly) {
        double x2 = x * x;
#ifdef HAVE_V2D
        /* the two series side by side, sine's one level shorter: its innermost 1/362880 + x2 * 0 is 1/362880
         * exactly, so each lane is the scalar Horner scheme below, operation for operation */
        v2d z = {x2, x2}, p = {0.0, -1.0 / 3628800.0};
        p = (v2d){1.0 / 362880.0, 1.0 / 40320.0} + z * p;
        p = (v2d){-1.0 / 5040.0, -1.0 / 720.0} + z * p;
        p = (v2d){1.0 / 120.0, 1.0 / 24.0} + z * p;
        p = (v2d){-1.0 / 6.0, -0.5} + z * p;
        p = (v2d){x, 1.0} + (v2d){x * x2, x2} * p;
        sn = p[0];
        cs = p[1];
#else
        sn = x + x * x2 * (-1.0 / 6.0 + x2 * (1.0 / 120.0 + x2 * (-1.0 / 5040.0 + x2 * (1.0 / 362880.0))));
        cs = 1.0 + x2 * (-0.5 + x2 * (1.0 / 24.0 + x2 * (-1.0 / 720.0 + x2 * (1.0 / 40320.0 + x2 * (-1.0 / 3628800.0)))));
#endif
    } else {
        sn = sin(x);
        cs = cos(x);
    }
    double a = cs * sn, b = sn * sn;
    int k0 = 0;
#ifdef HAVE_V2D
    v2d aa = {a, a}, bb = {b, b};
    for (; k0 < 8; k0 += 2) {
        *(v2d_u *)(m + k0) = *(const v2d_u *)(arc->ma + k0) + aa * *(const v2d_u *)(arc->mb + k0)
                             + bb * *(const v2d_u *)(arc->mc + k0);
    }
#endif
    for (int k = k0; k < 9; k++) {
        m[k] = arc->ma[k] + a * arc->mb[k] + b * arc->mc[k];
    }
}

/* ------------------------------------------------------------------------------------------ kernel */
typedef struct {
    /* per sample */
    const double *counts; double *rescale; int64_t *range_index; const double *temp; const int64_t *t_out;
    uint16_t *quality; const int64_t *set_idx;
    /* tables (S, R, ...) */
    const double *gain, *gslope, *tref, *ob, *obslope; const uint8_t *obcnt;
    const double *mx, *oa, *gcov, *obcov, *w6, *mc6, *oa6, *quant;
    double *pairs_t; /* (S, R, SR_T) (correct() fills it): per calibration and range, PAIRS_T, MX_T, COV_T */
    double *set_t;   /* (S, SET_T): per calibration, from rot0 and drot0 (correct() fills it; see SET_XX, SET_DV) */
    /* rotation stage (S, ...) */
    const int64_t *nstage, *kind, *nkeys, *t0; const double *key_t, *key_q, *key_sig, *rot0, *drot0, *sig0;
    const double *noise2;
    int with_sigma;
    double *b_m, *b_o, *s_m, *s_o, *t_m, *t_o;
    int do_flags; const double *r_raw; const double *count_min, *count_max; const uint8_t *integer;
    const int64_t *n_ranges; const uint8_t *calibrated;
    double lo_t, hi_t; int has_prev; double prev_r; int has_next; double next_r;
    Py_ssize_t n, S, R, K;
} kargs;

/* The flags of sample i (as fluxcal.pipeline._kernels._flag_one with switch=True). */
static void flag_one(const kargs *a, Py_ssize_t i)
{
    Py_ssize_t n = a->n;
    int64_t s = a->set_idx[i];
    double lo = a->count_min[s], hi = a->count_max[s];
    int fill = 0, bad = 0, sat = 0;
    const double *cx = a->counts + 3 * i;
    int integer = a->integer[s];
#ifdef HAVE_V2D
    /* the usual case first, components 0 and 1 side by side: every component strictly inside the limits
     * (so not NaN) and an integer where the ADC gives integers; then none of the three flags is set */
    v2d X = *(const v2d_u *)cx, LO = {lo, lo}, HI = {hi, hi}, big = {4503599627370496.0, 4503599627370496.0};
    __typeof__(X > LO) in = (X > LO) & (X < HI); /* lanes -1 (true) or 0 */
    if (integer) {
        v2d ax = {fabs(X[0]), fabs(X[1])};
        in &= (ax >= big) | ((ax + big) - big == ax);
    }
    double x2 = cx[2];
    if ((in[0] & in[1]) && x2 > lo && x2 < hi && (!integer || integral(x2))) {
        goto counts_done;
    }
#endif
    for (int j = 0; j < 3; j++) {
        double x = cx[j];
        if (isnan(x)) {
            fill = 1;
        } else if (x < lo || x > hi || (integer && !integral(x))) {
            bad = 1;
        } else if (x == lo || x == hi) {
            sat = 1;
        }
    }
#ifdef HAVE_V2D
counts_done:
#endif
    ;
    double k = a->rescale[i];
    if (!isfinite(k)) {
        bad = 1;
        a->rescale[i] = 1.0;
    }
    unsigned qi = a->quality[i];
    if (fill) qi |= FILL;
    if (bad) qi |= INVALID_DIGITS;
    if (sat) qi |= SATURATED;
    double x = a->r_raw[i];
    double pa = i > 0 ? a->r_raw[i - 1] : (a->has_prev ? a->prev_r : x);
    double pb = i < n - 1 ? a->r_raw[i + 1] : (a->has_next ? a->next_r : x);
    if (pa != x || pb != x) { /* NaN != NaN: a NaN range counts as a change */
        qi |= RANGE_SWITCH;
    }
    if (isfinite(x) && x >= 0.0 && x <= (double)(a->n_ranges[s] - 1) && integral(x)) {
        int64_t rr = (int64_t)x;
        a->range_index[i] = rr;
        if (!a->calibrated[s * a->R + rr]) {
            qi |= UNCALIBRATED_RANGE;
        }
        if (!isnan(a->tref[s * a->R + rr])) {
            double tt = a->temp[i];
            if (!(tt >= a->lo_t && tt <= a->hi_t)) { /* NaN too */
                qi |= TEMPERATURE_BAD;
            }
        }
    } else {
        a->range_index[i] = 0;
        qi |= INVALID_RANGE;
    }
    a->quality[i] = (uint16_t)qi;
}

/* The chain on every sample; returns the first sample with an index outside the tables, or -1. */
static Py_ssize_t run(const kargs *a)
{
    const Py_ssize_t R = a->R, K = a->K;
    double rq[9], rs[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    int64_t s_prev = -1, jc = 0; /* the key interval of the previous sample (rotation series) and its arc */
    arc_t arc;
    memset(&arc, 0, sizeof arc);
    for (Py_ssize_t i = 0; i < a->n; i++) {
        int64_t s = a->set_idx[i];
        if (s < 0 || s >= a->S) {
            return i;
        }
        if (a->do_flags) {
            flag_one(a, i);
        }
        unsigned qi = a->quality[i];
        double *bm = a->b_m + 3 * i, *bo = a->b_o + 3 * i, *sm = a->s_m + 3 * i, *so = a->s_o + 3 * i;
        double *tm = a->t_m + 3 * i, *to = a->t_o + 3 * i;
        if (qi & NAN_MASK) {
            for (int j = 0; j < 3; j++) {
                bm[j] = bo[j] = sm[j] = so[j] = tm[j] = to[j] = NAN;
            }
            continue;
        }
        int64_t r = a->range_index[i];
        if (r < 0 || r >= R) {
            return i;
        }
        Py_ssize_t sr = s * R + r;
        double k = a->rescale[i];
        double dt = 0.0;
        double tr = a->tref[sr];
        if (!isnan(tr) && !(qi & TEMPERATURE_BAD)) {
            dt = a->temp[i] - tr;
        }
        int cnt = a->obcnt[sr];
        const double *gs = a->gslope + 3 * sr, *gn = a->gain + 3 * sr, *obb = a->ob + 3 * sr;
        const double *obs = a->obslope + 3 * sr, *m = a->mx + 9 * sr, *oa = a->oa + 3 * sr;
        const double *ci = a->counts + 3 * i;
        /* component 2 here; components 0 and 1 below, side by side where there are vectors */
        double f1, g1, w1, w2, u0, u1, u2, b0, b1, b2;
        double f2 = 1.0 + gs[2] * dt;
        double g2 = gn[2] * f2;
        double o2 = obb[2] + obs[2] * dt;
        double c2 = ci[2] * k;
        if (cnt) {
            w2 = c2 - o2;
            u2 = g2 * w2;
        } else {
            w2 = c2;
            u2 = g2 * c2 - o2;
        }
#ifdef HAVE_V2D
        const double *mt = a->pairs_t + SR_T * sr + MX_T;
        v2d dd = {dt, dt}, one = {1.0, 1.0}, kk = {k, k};
        v2d F = one + *(const v2d_u *)gs * dd;
        v2d G = *(const v2d_u *)gn * F;
        v2d O = *(const v2d_u *)obb + *(const v2d_u *)obs * dd;
        v2d C = *(const v2d_u *)ci * kk;
        v2d W, U;
        if (cnt) {
            W = C - O;
            U = G * W;
        } else {
            W = C;
            U = G * C - O;
        }
        v2d uu0 = {U[0], U[0]}, uu1 = {U[1], U[1]}, uu2 = {u2, u2};
        v2d B = *(const v2d_u *)mt * uu0 + *(const v2d_u *)(mt + 2) * uu1 + *(const v2d_u *)(mt + 4) * uu2
                + *(const v2d_u *)oa;
        f1 = F[1]; g1 = G[1]; w1 = W[1];
        u0 = U[0]; u1 = U[1]; b0 = B[0]; b1 = B[1];
#else
        double f0 = 1.0 + gs[0] * dt, w0;
        f1 = 1.0 + gs[1] * dt;
        double g0 = gn[0] * f0;
        g1 = gn[1] * f1;
        double o0 = obb[0] + obs[0] * dt;
        double o1 = obb[1] + obs[1] * dt;
        double c0 = ci[0] * k, c1 = ci[1] * k;
        if (cnt) {
            w0 = c0 - o0; w1 = c1 - o1;
            u0 = g0 * w0; u1 = g1 * w1;
        } else {
            w0 = c0; w1 = c1;
            u0 = g0 * c0 - o0; u1 = g1 * c1 - o1;
        }
        b0 = m[0] * u0 + m[1] * u1 + m[2] * u2 + oa[0];
        b1 = m[3] * u0 + m[4] * u1 + m[5] * u2 + oa[1];
#endif
        b2 = m[6] * u0 + m[7] * u1 + m[8] * u2 + oa[2];
        bm[0] = b0;
        bm[1] = b1;
        bm[2] = b2;
        int has_rot = a->nstage[s] > 0;
        int fixed = a->nkeys[s] == 1;
        int64_t kd = a->kind[s];
        const double *r0 = a->rot0 + 9 * s;
        double r00 = r0[0], r01 = r0[1], r02 = r0[2];
        double r10 = r0[3], r11 = r0[4], r12 = r0[5];
        double r20 = r0[6], r21 = r0[7], r22 = r0[8];
        double sa0 = a->sig0[3 * s], sa1 = a->sig0[3 * s + 1], sa2 = a->sig0[3 * s + 2];
        /* cos, sin of the interpolated rotation's alpha times cos(beta) (Euler kinds), and 1 / cos^2(beta) */
        double ca = 1.0, sn = 0.0, hb = 1.0;
        if (has_rot && !fixed) {
            int64_t nk = a->nkeys[s];
            const double *kt = a->key_t + s * K;
            double tq = (double)(int64_t)((uint64_t)a->t_out[i] - (uint64_t)a->t0[s]);
            double last = kt[nk - 1];
            if (tq < 0.0) {
                tq = 0.0;
            } else if (tq > last) {
                tq = last;
            }
            int64_t j0;
            if (s == s_prev && kt[jc] <= tq && (tq < kt[jc + 1] || jc == nk - 2)) {
                j0 = jc; /* the previous sample's key interval (samples come in time order): same arc */
            } else {
                int64_t lo = 0, hi = nk; /* searchsorted(side="right"): the keys <= tq */
                while (lo < hi) {
                    int64_t mid = lo + (hi - lo) / 2;
                    if (kt[mid] <= tq) {
                        lo = mid + 1;
                    } else {
                        hi = mid;
                    }
                }
                j0 = lo - 1;
                if (j0 < 0) {
                    j0 = 0;
                } else if (j0 > nk - 2) {
                    j0 = nk - 2;
                }
                arc_setup(a->key_q + 4 * (s * K + j0), a->key_q + 4 * (s * K + j0 + 1), &arc);
                arc.inv_dt = 1.0 / (kt[j0 + 1] - kt[j0]);
            }
            s_prev = s;
            jc = j0;
            double f = (tq - kt[j0]) * arc.inv_dt;
            /* the keys are quaternions of M (kind 0) or of R (Euler kinds; M = R^T for kind 2) */
            arc_matrix(&arc, a->key_q + 4 * (s * K + j0), a->key_q + 4 * (s * K + j0 + 1), f, rq);
            if (kd == 2) {
                rs[0] = rq[0]; rs[1] = rq[3]; rs[2] = rq[6];
                rs[3] = rq[1]; rs[4] = rq[4]; rs[5] = rq[7];
                rs[6] = rq[2]; rs[7] = rq[5]; rs[8] = rq[8];
            } else {
                memcpy(rs, rq, sizeof rs);
            }
            if (kd == 0) {
                sa0 = sa1 = sa2 = 0.0;
            } else {
                const double *ks0 = a->key_sig + 3 * (s * K + j0), *ks1 = a->key_sig + 3 * (s * K + j0 + 1);
                sa0 = ks0[0] + (ks1[0] - ks0[0]) * f;
                sa1 = ks0[1] + (ks1[1] - ks0[1]) * f;
                sa2 = ks0[2] + (ks1[2] - ks0[2]) * f;
                /* the interpolated R's alpha = atan2(R01, R00): (R00, R01) = cos(beta) (cos alpha, sin alpha), kept
                 * unnormalised (no square root, no division per component): dv_b below is cos(beta) times its
                 * value, and its term is weighted by 1 / cos^2(beta) = 1 / (R00^2 + R01^2) */
                double h2 = rq[0] * rq[0] + rq[1] * rq[1];
                if (h2 > 0.0) {
                    ca = rq[0];
                    sn = rq[1];
                    hb = 1.0 / h2;
                }
            }
            r00 = rs[0]; r01 = rs[1]; r02 = rs[2];
            r10 = rs[3]; r11 = rs[4]; r12 = rs[5];
            r20 = rs[6]; r21 = rs[7]; r22 = rs[8];
        }
        double e0, e1, e2; /* B_out */
        if (has_rot) {
            e0 = r00 * b0 + r01 * b1 + r02 * b2;
            e1 = r10 * b0 + r11 * b1 + r12 * b2;
            e2 = r20 * b0 + r21 * b1 + r22 * b2;
        } else {
            e0 = b0;
            e1 = b1;
            e2 = b2;
        }
        bo[0] = e0;
        bo[1] = e1;
        bo[2] = e2;
        if (!a->with_sigma) {
            for (int j = 0; j < 3; j++) {
                tm[j] = NAN;
                to[j] = NAN;
            }
            continue;
        }
        /* Sigma_u on the pairs (00, 11, 22, 01, 02, 12): gain covariance, offset covariance, quantization */
        double h1 = cnt ? g1 : 1.0, h2 = cnt ? g2 : 1.0; /* the offsets' factors: the gain, or 1 */
        double v1 = w1 * f1, v2 = w2 * f2;
        double qk = a->quant[sr] * k;
        qk = qk * qk * (1.0 / 12.0);
        const double *gc = a->gcov + 9 * sr, *oc = a->obcov + 9 * sr;
        double cu[6], e[6], cb[6];
#ifdef HAVE_V2D
        { /* (cu0, cu1) and (cu3, cu4) side by side, from gcov's and obcov's entries by pair (COV_T) */
            const double *cv = a->pairs_t + SR_T * sr + COV_T;
            v2d V = W * F, H = cnt ? G : one, qq = {qk, qk};
            v2d d01 = V * V * *(const v2d_u *)cv + H * H * *(const v2d_u *)(cv + 6) + G * G * qq;
            v2d vx = {V[0], V[0]}, vy = {V[1], v2}, hx = {H[0], H[0]}, hy = {H[1], h2};
            v2d x34 = vx * vy * *(const v2d_u *)(cv + 3) + hx * hy * *(const v2d_u *)(cv + 9);
            cu[0] = d01[0];
            cu[1] = d01[1];
            cu[3] = x34[0];
            cu[4] = x34[1];
        }
#else
        double h0 = cnt ? g0 : 1.0, v0 = w0 * f0;
        cu[0] = v0 * v0 * gc[0] + h0 * h0 * oc[0] + g0 * g0 * qk;
        cu[1] = v1 * v1 * gc[4] + h1 * h1 * oc[4] + g1 * g1 * qk;
        cu[3] = v0 * v1 * gc[1] + h0 * h1 * oc[1];
        cu[4] = v0 * v2 * gc[2] + h0 * h2 * oc[2];
#endif
        cu[2] = v2 * v2 * gc[8] + h2 * h2 * oc[8] + g2 * g2 * qk;
        cu[5] = v1 * v2 * gc[5] + h1 * h2 * oc[5];
        e[0] = u0 * u0; e[1] = u1 * u1; e[2] = u2 * u2; e[3] = u0 * u1; e[4] = u0 * u2; e[5] = u1 * u2;
        /* Sigma_B = Mx Sigma_u Mx^T + J_M Sigma_M J_M^T + Sigma_oa on the same pairs (pair_tables) */
        const double *oa6 = a->oa6 + 6 * sr;
        /* each cb[p] summed in the numba kernel's order (oa6, then w6 . cu, then mc6 . e), the six sums side by
         * side: six chains of 12 dependent additions instead of one of 72, two sums to a vector register where
         * the compiler has them (strict IEEE 754 keeps each sum's order; only the independent sums are
         * interleaved), from the tables transposed once per call (pairs_t: term q of the six sums contiguous) */
        const double *pt = a->pairs_t + SR_T * sr + PAIRS_T;
#ifdef HAVE_V2D
        v2d a01 = {oa6[0], oa6[1]}, a23 = {oa6[2], oa6[3]}, a45 = {oa6[4], oa6[5]};
#define PAIR_STEP(q, c)                                                                                   \
        do {                                                                                              \
            double c_ = (c);                                                                              \
            v2d cc_ = {c_, c_};                                                                           \
            const double *t_ = pt + 6 * (q);                                                              \
            a01 = a01 + *(const v2d_u *)t_ * cc_;                                                         \
            a23 = a23 + *(const v2d_u *)(t_ + 2) * cc_;                                                   \
            a45 = a45 + *(const v2d_u *)(t_ + 4) * cc_;                                                   \
        } while (0)
#else
        double a0 = oa6[0], a1 = oa6[1], a2 = oa6[2], a3 = oa6[3], a4 = oa6[4], a5 = oa6[5];
#define PAIR_STEP(q, c)                                                                                   \
        do {                                                                                              \
            double c_ = (c);                                                                              \
            const double *t_ = pt + 6 * (q);                                                              \
            a0 = a0 + t_[0] * c_; a1 = a1 + t_[1] * c_; a2 = a2 + t_[2] * c_;                             \
            a3 = a3 + t_[3] * c_; a4 = a4 + t_[4] * c_; a5 = a5 + t_[5] * c_;                             \
        } while (0)
#endif
        PAIR_STEP(0, cu[0]); PAIR_STEP(1, cu[1]); PAIR_STEP(2, cu[2]);
        PAIR_STEP(3, cu[3]); PAIR_STEP(4, cu[4]); PAIR_STEP(5, cu[5]);
        PAIR_STEP(6, e[0]); PAIR_STEP(7, e[1]); PAIR_STEP(8, e[2]);
        PAIR_STEP(9, e[3]); PAIR_STEP(10, e[4]); PAIR_STEP(11, e[5]);
#undef PAIR_STEP
#ifdef HAVE_V2D
        double a0 = a01[0], a1 = a01[1], a2 = a23[0], a3 = a23[1], a4 = a45[0], a5 = a45[1];
#endif
        cb[0] = a0; cb[1] = a1; cb[2] = a2; cb[3] = a3; cb[4] = a4; cb[5] = a5;
        sm[0] = sqrt(cb[0]);
        sm[1] = sqrt(cb[1]);
        sm[2] = sqrt(cb[2]);
        double nz = a->noise2[s]; /* the total sigma adds the sensor noise in quadrature */
        tm[0] = sqrt(cb[0] + nz);
        tm[1] = sqrt(cb[1] + nz);
        tm[2] = sqrt(cb[2] + nz);
        if (!has_rot) {
            for (int j = 0; j < 3; j++) {
                so[j] = sm[j];
                to[j] = tm[j];
            }
            continue;
        }
        /* dv[ax] = (dM/da_ax) B_sensor, the angle derivatives of B_out.  Fixed stage: from the table's
         * derivative matrices.  Series (Euler kinds): from M itself, with R = R1(gamma) R2(beta) R3(alpha)
         * of eq. (12): dR/dalpha = R A, dR/dgamma = G R, dR/dbeta = R R3^T B R3 (A, G, B the constant
         * generators; docs/pipeline.md), so that only cos and sin of alpha are needed (here both times cos beta,
         * dv_b with them, its variance over cos^2 beta):
         *   kind 1 (M = R):   dv_a = M (b1, -b0, 0), dv_b = M (-ca b2, -sa b2, ca b0 + sa b1), dv_g = (0, e2, -e1)
         *   kind 2 (M = R^T): dv_a = (-e1, e0, 0), dv_b = (ca e2, sa e2, -(ca e0 + sa e1)), dv_g = M (0, -b2, b1)
         * with e = B_out = M B_sensor. */
        if (fixed) { /* a fixed rotation: its per-calibration products (set_t), rows 0 and 1 side by side */
            const double *st = a->set_t + SET_T * s;
            const double *xx = st + SET_XX, *d = st + SET_DV;
            const double s2[3] = {sa0 * sa0, sa1 * sa1, sa2 * sa2}; /* the angles' variances (hb = 1 here) */
            double dv[3][3], vv[3];
            for (int ax = 0; ax < 3; ax++) { /* dv[ax][p] = drot0[ax][p] . B_sensor */
                const double *dk = d + 9 * ax;
#ifdef HAVE_V2D
                v2d bb0 = {b0, b0}, bb1 = {b1, b1}, bb2 = {b2, b2};
                v2d d01 = *(const v2d_u *)dk * bb0 + *(const v2d_u *)(dk + 3) * bb1 + *(const v2d_u *)(dk + 6) * bb2;
                dv[ax][0] = d01[0];
                dv[ax][1] = d01[1];
#else
                dv[ax][0] = dk[0] * b0 + dk[3] * b1 + dk[6] * b2;
                dv[ax][1] = dk[1] * b0 + dk[4] * b1 + dk[7] * b2;
#endif
                dv[ax][2] = dk[2] * b0 + dk[5] * b1 + dk[8] * b2;
            }
            /* v = x0 x0 cb0 + x1 x1 cb1 + x2 x2 cb2 + 2 (x0 x1 cb3 + x0 x2 cb4 + x1 x2 cb5) + sum_ax s2 dv^2 with
             * (x0, x1, x2) row p of rot0, in that order (the products from set_t, formed as below) */
#ifdef HAVE_V2D
            {
                v2d c0 = {cb[0], cb[0]}, c1 = {cb[1], cb[1]}, c2 = {cb[2], cb[2]};
                v2d c3 = {cb[3], cb[3]}, c4 = {cb[4], cb[4]}, c5 = {cb[5], cb[5]}, two = {2.0, 2.0};
                v2d v01 = (*(const v2d_u *)xx * c0 + *(const v2d_u *)(xx + 3) * c1 + *(const v2d_u *)(xx + 6) * c2
                           + two * (*(const v2d_u *)(xx + 9) * c3 + *(const v2d_u *)(xx + 12) * c4
                                    + *(const v2d_u *)(xx + 15) * c5));
                for (int ax = 0; ax < 3; ax++) {
                    double w = s2[ax];
                    if (w != 0.0) {
                        v2d ww = {w, w}, dd = {dv[ax][0], dv[ax][1]};
                        v01 = v01 + ww * dd * dd;
                    }
                }
                vv[0] = v01[0];
                vv[1] = v01[1];
            }
            for (int p = 2; p < 3; p++) {
#else
            for (int p = 0; p < 3; p++) {
#endif
                double v = (xx[p] * cb[0] + xx[3 + p] * cb[1] + xx[6 + p] * cb[2]
                            + 2.0 * (xx[9 + p] * cb[3] + xx[12 + p] * cb[4] + xx[15 + p] * cb[5]));
                for (int ax = 0; ax < 3; ax++) {
                    double w = s2[ax];
                    if (w != 0.0) {
                        double dd = dv[ax][p];
                        v += w * dd * dd;
                    }
                }
                vv[p] = v;
            }
            for (int p = 0; p < 3; p++) {
                so[p] = sqrt(vv[p]);
                to[p] = sqrt(vv[p] + nz);
            }
            continue;
        }
        double dv[3][3]; /* a series */
        if (kd == 1) {
            double y0 = -ca * b2, y1 = -sn * b2, y2 = ca * b0 + sn * b1;
            dv[0][0] = r00 * b1 - r01 * b0;
            dv[0][1] = r10 * b1 - r11 * b0;
            dv[0][2] = r20 * b1 - r21 * b0;
            dv[1][0] = r00 * y0 + r01 * y1 + r02 * y2;
            dv[1][1] = r10 * y0 + r11 * y1 + r12 * y2;
            dv[1][2] = r20 * y0 + r21 * y1 + r22 * y2;
            dv[2][0] = 0.0;
            dv[2][1] = e2;
            dv[2][2] = -e1;
        } else if (kd == 2) {
            dv[0][0] = -e1;
            dv[0][1] = e0;
            dv[0][2] = 0.0;
            dv[1][0] = ca * e2;
            dv[1][1] = sn * e2;
            dv[1][2] = -(ca * e0 + sn * e1);
            dv[2][0] = r02 * b1 - r01 * b2;
            dv[2][1] = r12 * b1 - r11 * b2;
            dv[2][2] = r22 * b1 - r21 * b2;
        } else {
            memset(dv, 0, sizeof dv); /* a matrix series: no angle sigmas (sa = 0) */
        }
        const double s2[3] = {sa0 * sa0, sa1 * sa1 * hb, sa2 * sa2}; /* the angles' variances (beta's over cos^2) */
        for (int p = 0; p < 3; p++) {
            double x0, x1, x2;
            if (p == 0) {
                x0 = r00; x1 = r01; x2 = r02;
            } else if (p == 1) {
                x0 = r10; x1 = r11; x2 = r12;
            } else {
                x0 = r20; x1 = r21; x2 = r22;
            }
            double v = (x0 * x0 * cb[0] + x1 * x1 * cb[1] + x2 * x2 * cb[2]
                        + 2.0 * (x0 * x1 * cb[3] + x0 * x2 * cb[4] + x1 * x2 * cb[5]));
            for (int ax = 0; ax < 3; ax++) {
                double w = s2[ax];
                if (w != 0.0) {
                    double dd = dv[ax][p];
                    v += w * dd * dd;
                }
            }
            so[p] = sqrt(v);
            to[p] = sqrt(v + nz);
        }
    }
    return -1;
}

/* ------------------------------------------------------------------------------------------ binding */
static int as_bool(PyObject *o, int *out, const char *name)
{
    int v = PyObject_IsTrue(o);
    if (v < 0) {
        PyErr_Format(PyExc_TypeError, "correct: %s must be a bool", name);
        return -1;
    }
    *out = v;
    return 0;
}

static int as_double(PyObject *o, double *out, const char *name)
{
    double v = PyFloat_AsDouble(o);
    if (v == -1.0 && PyErr_Occurred()) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "correct: %s must be a float", name);
        return -1;
    }
    *out = v;
    return 0;
}

/* The positional arguments that are arrays: index, name, element kind, dimensions, written. */
typedef struct {
    int index;
    const char *name;
    char kind;
    int ndim;
    int writable;
} arg_spec;

static const arg_spec SPECS[] = {
    {0, "counts", 'd', 2, 0}, {1, "rescale", 'd', 1, 1}, {2, "range_index", 'q', 1, 1}, {3, "temp", 'd', 1, 0},
    {4, "t_out", 'q', 1, 0}, {5, "quality", 'H', 1, 1}, {6, "set_idx", 'q', 1, 0},
    {7, "gain", 'd', 3, 0}, {8, "gslope", 'd', 3, 0}, {9, "tref", 'd', 2, 0}, {10, "ob", 'd', 3, 0},
    {11, "obslope", 'd', 3, 0}, {12, "obcnt", '?', 2, 0}, {13, "mx", 'd', 4, 0}, {14, "oa", 'd', 3, 0},
    {15, "gcov", 'd', 4, 0}, {16, "obcov", 'd', 4, 0}, {17, "w6", 'd', 4, 0}, {18, "mc6", 'd', 4, 0},
    {19, "oa6", 'd', 3, 0}, {20, "quant", 'd', 2, 0},
    {21, "nstage", 'q', 1, 0}, {22, "kind", 'q', 1, 0}, {23, "nkeys", 'q', 1, 0}, {24, "t0", 'q', 1, 0},
    {25, "key_t", 'd', 2, 0}, {26, "key_q", 'd', 3, 0}, {27, "key_sig", 'd', 3, 0}, {28, "rot0", 'd', 3, 0},
    {29, "drot0", 'd', 4, 0}, {30, "sig0", 'd', 2, 0}, {31, "noise2", 'd', 1, 0},
    {33, "b_m_out", 'd', 2, 1}, {34, "b_o_out", 'd', 2, 1}, {35, "s_m_out", 'd', 2, 1},
    {36, "s_o_out", 'd', 2, 1}, {37, "t_m_out", 'd', 2, 1}, {38, "t_o_out", 'd', 2, 1},
    {40, "r_raw", 'd', 1, 0}, {41, "count_min", 'd', 1, 0}, {42, "count_max", 'd', 1, 0},
    {43, "integer", '?', 1, 0}, {44, "n_ranges", 'q', 1, 0}, {45, "calibrated", '?', 2, 0},
};
#define NSPECS ((int)(sizeof SPECS / sizeof SPECS[0]))

static const char *name_of(int index)
{
    for (int j = 0; j < NSPECS; j++) {
        if (SPECS[j].index == index) {
            return SPECS[j].name;
        }
    }
    return "argument";
}

static PyObject *correct(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    if (nargs != NARGS) {
        PyErr_Format(PyExc_TypeError, "correct: expected %d positional arguments, got %zd", NARGS, nargs);
        return NULL;
    }
    arg_buf bufs[NARGS];
    memset(bufs, 0, sizeof bufs);
    PyObject *result = NULL;
    kargs a;
    memset(&a, 0, sizeof a);
    for (int j = 0; j < NSPECS; j++) {
        const arg_spec *sp = &SPECS[j];
        if (take(args[sp->index], &bufs[sp->index], sp->name, sp->kind, sp->ndim, sp->writable) != 0) {
            goto done;
        }
    }
    if (as_bool(args[32], &a.with_sigma, "with_sigma") || as_bool(args[39], &a.do_flags, "do_flags")
        || as_double(args[46], &a.lo_t, "lo_t") || as_double(args[47], &a.hi_t, "hi_t")
        || as_bool(args[48], &a.has_prev, "has_prev") || as_double(args[49], &a.prev_r, "prev_r")
        || as_bool(args[50], &a.has_next, "has_next") || as_double(args[51], &a.next_r, "next_r")) {
        goto done;
    }
#define SHAPE(idx, ...)                                                                                   \
    do {                                                                                                  \
        const Py_ssize_t want_[] = {__VA_ARGS__};                                                         \
        if (shape_is(&bufs[idx], name_of(idx), (int)(sizeof want_ / sizeof want_[0]), want_) != 0) {     \
            goto done;                                                                                    \
        }                                                                                                 \
    } while (0)
    {
        Py_ssize_t n = bufs[0].view.shape[0], S = bufs[7].view.shape[0], R = bufs[7].view.shape[1];
        Py_ssize_t K = bufs[25].view.shape[1];
        a.n = n; a.S = S; a.R = R; a.K = K;
        SHAPE(0, n, 3);
        SHAPE(1, n); SHAPE(2, n); SHAPE(3, n); SHAPE(4, n); SHAPE(5, n); SHAPE(6, n);
        SHAPE(7, S, R, 3); SHAPE(8, S, R, 3); SHAPE(9, S, R); SHAPE(10, S, R, 3); SHAPE(11, S, R, 3);
        SHAPE(12, S, R); SHAPE(13, S, R, 3, 3); SHAPE(14, S, R, 3); SHAPE(15, S, R, 3, 3); SHAPE(16, S, R, 3, 3);
        SHAPE(17, S, R, 6, 6); SHAPE(18, S, R, 6, 6); SHAPE(19, S, R, 6); SHAPE(20, S, R);
        SHAPE(21, S); SHAPE(22, S); SHAPE(23, S); SHAPE(24, S); SHAPE(25, S, K); SHAPE(26, S, K, 4);
        SHAPE(27, S, K, 3); SHAPE(28, S, 3, 3); SHAPE(29, S, 3, 3, 3); SHAPE(30, S, 3); SHAPE(31, S);
        for (int j = 33; j <= 38; j++) {
            SHAPE(j, n, 3);
        }
        if (a.do_flags) {
            SHAPE(40, n);
        }
        SHAPE(41, S); SHAPE(42, S); SHAPE(43, S); SHAPE(44, S); SHAPE(45, S, R);
    }
#undef SHAPE
#define P(idx) (bufs[idx].view.buf)
    a.counts = P(0); a.rescale = P(1); a.range_index = P(2); a.temp = P(3); a.t_out = P(4); a.quality = P(5);
    a.set_idx = P(6); a.gain = P(7); a.gslope = P(8); a.tref = P(9); a.ob = P(10); a.obslope = P(11);
    a.obcnt = P(12); a.mx = P(13); a.oa = P(14); a.gcov = P(15); a.obcov = P(16); a.w6 = P(17); a.mc6 = P(18);
    a.oa6 = P(19); a.quant = P(20); a.nstage = P(21); a.kind = P(22); a.nkeys = P(23); a.t0 = P(24);
    a.key_t = P(25); a.key_q = P(26); a.key_sig = P(27); a.rot0 = P(28); a.drot0 = P(29); a.sig0 = P(30);
    a.noise2 = P(31); a.b_m = P(33); a.b_o = P(34); a.s_m = P(35); a.s_o = P(36); a.t_m = P(37); a.t_o = P(38);
    a.r_raw = P(40); a.count_min = P(41); a.count_max = P(42); a.integer = P(43); a.n_ranges = P(44);
    a.calibrated = P(45);
#undef P
    for (Py_ssize_t s = 0; s < a.S; s++) { /* every index the loop takes from the tables stays inside them */
        int64_t nk = a.nkeys[s], nr = a.n_ranges[s], kd = a.kind[s];
        if (nk < 1 || nk > a.K || nr < 0 || nr > a.R || kd < 0 || kd > 2) {
            PyErr_Format(PyExc_ValueError, "correct: calibration %zd has n_keys %lld (1..%zd), n_ranges %lld "
                         "(0..%zd), kind %lld (0..2)", s, (long long)nk, a.K, (long long)nr, a.R, (long long)kd);
            goto done;
        }
    }
    /* the tables by calibration and range, rearranged (PAIRS_T, MX_T, COV_T) */
    a.pairs_t = malloc(sizeof(double) * (SR_T * (size_t)a.S * (size_t)a.R + SET_T * (size_t)a.S + 1));
    if (a.pairs_t == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    a.set_t = a.pairs_t + SR_T * a.S * a.R;
    for (Py_ssize_t s = 0; s < a.S; s++) { /* the products of rot0's rows and drot0 transposed (SET_XX, SET_DV) */
        const double *r0 = a.rot0 + 9 * s, *d = a.drot0 + 27 * s;
        double *st = a.set_t + SET_T * s;
        for (int p = 0; p < 3; p++) {
            const double *x = r0 + 3 * p;
            st[SET_XX + p] = x[0] * x[0];
            st[SET_XX + 3 + p] = x[1] * x[1];
            st[SET_XX + 6 + p] = x[2] * x[2];
            st[SET_XX + 9 + p] = x[0] * x[1];
            st[SET_XX + 12 + p] = x[0] * x[2];
            st[SET_XX + 15 + p] = x[1] * x[2];
            for (int ax = 0; ax < 3; ax++) {
                for (int k = 0; k < 3; k++) {
                    st[SET_DV + 9 * ax + 3 * k + p] = d[9 * ax + 3 * p + k];
                }
            }
        }
    }
    for (Py_ssize_t sr = 0; sr < a.S * a.R; sr++) {
        for (int p = 0; p < 6; p++) {
            for (int q = 0; q < 6; q++) {
                a.pairs_t[SR_T * sr + PAIRS_T + 6 * q + p] = a.w6[36 * sr + 6 * p + q];
                a.pairs_t[SR_T * sr + PAIRS_T + 6 * (q + 6) + p] = a.mc6[36 * sr + 6 * p + q];
            }
        }
        static const int pair_idx[6] = {0, 4, 8, 1, 2, 5}; /* (00, 11, 22, 01, 02, 12) of a row-major 3x3 */
        for (int k = 0; k < 3; k++) {
            a.pairs_t[SR_T * sr + MX_T + 2 * k] = a.mx[9 * sr + k];
            a.pairs_t[SR_T * sr + MX_T + 2 * k + 1] = a.mx[9 * sr + 3 + k];
        }
        for (int j = 0; j < 6; j++) {
            a.pairs_t[SR_T * sr + COV_T + j] = a.gcov[9 * sr + pair_idx[j]];
            a.pairs_t[SR_T * sr + COV_T + 6 + j] = a.obcov[9 * sr + pair_idx[j]];
        }
    }
    Py_ssize_t bad;
    Py_BEGIN_ALLOW_THREADS
    bad = run(&a);
    Py_END_ALLOW_THREADS
    if (bad >= 0) {
        PyErr_Format(PyExc_ValueError, "correct: sample %zd has set index %lld (0..%zd) or range index %lld "
                     "(0..%zd) outside the tables", bad, (long long)a.set_idx[bad], a.S - 1,
                     (long long)a.range_index[bad], a.R - 1);
        goto done;
    }
    result = Py_None;
    Py_INCREF(result);
done:
    free(a.pairs_t);
    for (int j = 0; j < NARGS; j++) {
        if (bufs[j].held) {
            PyBuffer_Release(&bufs[j].view);
        }
    }
    return result;
}

static PyMethodDef methods[] = {
    {"correct", (PyCFunction)(void (*)(void))correct, METH_FASTCALL,
     "correct(counts, rescale, ..., next_r): the fused kernel on one chunk, in place (the 52 arguments of "
     "fluxcal.pipeline._kernels._correct, in its order); drops the GIL while it runs."},
    {NULL, NULL, 0, NULL},
};

static int exec_module(PyObject *m)
{
    if (PyModule_AddIntConstant(m, "KERNEL_ABI", KERNEL_ABI) < 0) return -1;
    if (PyModule_AddIntConstant(m, "NAN_MASK", NAN_MASK) < 0) return -1;
    if (PyModule_AddStringConstant(m, "SOURCE_SHA256", KERNEL_SOURCE_SHA256) < 0) return -1;
    PyObject *bits = Py_BuildValue("{s:I,s:I,s:I,s:I,s:I,s:I,s:I,s:I}", "SATURATED", SATURATED, "FILL", FILL,
                                   "RANGE_SWITCH", RANGE_SWITCH, "OUTSIDE_VALIDITY", OUTSIDE_VALIDITY,
                                   "TEMPERATURE_BAD", TEMPERATURE_BAD, "INVALID_DIGITS", INVALID_DIGITS,
                                   "INVALID_RANGE", INVALID_RANGE, "UNCALIBRATED_RANGE", UNCALIBRATED_RANGE);
    if (bits == NULL || PyModule_AddObject(m, "BITS", bits) < 0) {
        Py_XDECREF(bits);
        return -1;
    }
    return 0;
}

static PyModuleDef_Slot slots[] = {
    {Py_mod_exec, exec_module},
    {0, NULL},
};

static struct PyModuleDef moduledef = {
    PyModuleDef_HEAD_INIT, "_ckernel",
    "The fused correction kernel of fluxcal.pipeline.chain, compiled at build time (see _ckernel.c).",
    0, methods, slots, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__ckernel(void)
{
    return PyModuleDef_Init(&moduledef);
}
