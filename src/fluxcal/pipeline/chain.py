"""The correction chain: raw counts to calibrated field, expressed through the calibration model.

Every calibration (a :class:`fluxcal.calibration.model.Calibration`, e.g. SELENE's from
:func:`fluxcal.calibration.selene.load_calibration`) is applied with the model's math, per sample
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

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from fluxcal.calibration.model import Calibration, SensorCalibration
from fluxcal.errors import InputError
from fluxcal.pipeline.quality import (
    BITS,
    NAN_MASK,
    OUTSIDE_VALIDITY,
    TEMPERATURE_BAD,
    TEMPERATURE_LIMITS_C,
    range_switch_flags,
)

__all__ = ["PARALLEL_MIN", "Tables", "calibrate", "calibrate_arrays", "correct_kernel",
           "correct_numpy", "dataset_chunk", "euler_kernel", "make_tables", "select_sets", "slerp_kernel",
           "to_dataset"]

#: Rotation-stage kinds as kernel codes.
_KIND = {"matrix": 0, "euler-eq12": 1, "euler-eq12-transposed": 2}


# --------------------------------------------------------------------------- calibrations -> tables
def _calibrations(sets: Sequence[Calibration | SensorCalibration]) -> list[Calibration]:
    """The calibrations of ``sets`` (a bare :class:`SensorCalibration` is wrapped; anything else refused)."""
    out = []
    for s in sets:
        if isinstance(s, Calibration):
            out.append(s)
        elif isinstance(s, SensorCalibration):
            out.append(Calibration("unknown", {s.name: s}))
        else:
            raise InputError("calibration", None, "a fluxcal.calibration.Calibration (e.g. from load_calibration)",
                             type(s).__name__)
    if not out:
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
    numpy_only : bool              a chain the kernel does not take (more than one stage, a matrix slope)
    w6, mc6 : (S, R, 6, 6)         Σ_B[pq] = Σ_k w6[pq, k] Σ_u[k] + mc6[pq, k] (u uᵀ)[k] over the six entries
                                   (00, 11, 22, 01, 02, 12) of the symmetric matrices (see :func:`pair_tables`)
    oa6 : (S, R, 6)                offset_after_cov on the same six entries
    restricted_spans : tuple of (S) tuples of (starts, ends)
                                   per calibration, for each rotation stage with its own validity
                                   (``restricted``), the union of its keys' validity intervals as sorted
                                   disjoint [start, end) int64 ns (what ``RotationStage.outside`` searches)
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
    restricted_spans: tuple[tuple[tuple[np.ndarray, np.ndarray], ...], ...] = ()


def make_tables(sets: Sequence[Any], sensor: str | None = None) -> Tables:
    """Stack calibrations (:class:`Calibration`, in increasing priority) into kernel tables for sensor ``sensor``."""
    from fluxcal.geometry import quaternion_from_matrix

    cals = _calibrations(sets)
    sens = tuple(c.sensor(sensor) for c in cals)
    ns = len(sens)
    nr = max(s.n_ranges or 0 for s in sens)  # n_ranges: set (>= 1) by SensorCalibration.__post_init__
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
    # the kernel has neither a rotation chain nor a temperature-dependent matrix: the numpy reference applies those
    numpy_only = any(len(s.rotations) > 1 or any(rc.has_matrix_slope for rc in s.ranges.values()) for s in sens)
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
        key_q[i, :st.n_keys] = quaternion_from_matrix(base)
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
        np.ascontiguousarray(oacov[..., list(_PA), list(_PB)]),
        tuple(tuple(_validity_union(st) for st in s.rotations if st.restricted) for s in sens))


def _validity_union(st: Any) -> tuple[np.ndarray, np.ndarray]:
    """The union of a rotation stage's key validity intervals, sorted disjoint [start, end) int64 ns."""
    from fluxcal.calibration.model import _interval_union

    assert st.valid_from_ns is not None and st.valid_to_ns is not None  # NEVER by RotationStage.__post_init__
    return _interval_union(st.valid_from_ns, st.valid_to_ns)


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
#: the six entries (00, 11, 22, 01, 02, 12) of a symmetric 3x3 matrix
_PA = (0, 1, 2, 0, 0, 1)
_PB = (0, 1, 2, 1, 2, 2)
#: Chunks of at least this many samples run multi-threaded (thread start-up would dominate below).
PARALLEL_MIN = 50_000
#: The engines of :func:`calibrate_arrays`: numba's JIT kernel, the C build of the same kernel
#: (``fluxcal.pipeline._ckernel``, compiled when the package is built: :func:`compiled_kernel`), "auto"
#: (the C build when it is installed, else the JIT kernel), and the model's plain-numpy reference.
ENGINES = ("numba", "compiled", "auto", "numpy")
#: The argument layout of ``_ckernel.correct`` that :func:`_run_kernel` passes (``KERNEL_ABI`` in
#: ``_ckernel.c``): a build of another layout is not used.
_KERNEL_ABI = 1
_COMPILED: tuple[Any, str] | None = None


def _jit() -> Any:
    """The numba-compiled pieces (:mod:`fluxcal.pipeline._kernels`; imports numba on first use)."""
    from fluxcal.pipeline import _kernels

    return _kernels


def compiled_kernel() -> tuple[Any, str]:
    """The C kernel's ``correct`` function and a sentence about it, or ``(None, why not)``.

    The extension ``fluxcal.pipeline._ckernel`` is compiled by the package's build (``setup.py``; a wheel,
    ``pip install .`` or ``pip install -e .``), never at run time.  It is used only when its argument
    layout and quality bits are those of this chain and, where its C source lies beside it (a source
    checkout: an editable install), it was built from that source as it is now (a stale in-place build
    is not used: ``pip install -e .`` rebuilds it).  Decided once per process; imports neither numba
    nor scipy.  A build that is there but not used is said on stderr (one line, once per process); an
    install without one (no C compiler when it was installed) runs the JIT kernel without a note: the
    same numbers, a slower start.
    """
    global _COMPILED
    if _COMPILED is None and (bad := _unsound_build()) is not None:
        import sys  # a truncated or damaged build would crash the process (SIGBUS) when loaded: never loaded

        _COMPILED = (None, bad)
        print(f"fluxcal: warning: {bad}; engine auto runs the numba JIT kernel (rebuild it with `pip install .`)",
              file=sys.stderr)
    if _COMPILED is None:
        try:
            from fluxcal.pipeline import _ckernel
        except ImportError as exc:
            _COMPILED = (None, f"the compiled kernel is not installed ({exc}; it is built with the package: "
                               "`pip install .` with a C compiler)")
            from fluxcal.pipeline._kernel_file import kernel_path

            if kernel_path() is not None:  # a file is there but does not load (damaged, another platform's)
                import sys

                print(f"fluxcal: warning: the compiled kernel {kernel_path()} does not load "
                      f"({' '.join(str(exc).split())}); engine auto runs the numba JIT kernel (rebuild it with "
                      "`pip install .`)", file=sys.stderr)
        else:
            abi, bits = getattr(_ckernel, "KERNEL_ABI", None), getattr(_ckernel, "BITS", None)
            if abi != _KERNEL_ABI or bits != BITS or getattr(_ckernel, "NAN_MASK", None) != NAN_MASK:
                _COMPILED = (None, f"the installed compiled kernel is stale (layout {abi}, this chain's "
                                   f"{_KERNEL_ABI}; quality bits {'equal' if bits == BITS else 'differ'}, NaN mask "
                                   f"{getattr(_ckernel, 'NAN_MASK', None)}, this chain's {NAN_MASK}): "
                                   "rebuild it with `pip install .` (or `-e .`)")
            elif (src := _stale_source(_ckernel)) is not None:
                _COMPILED = (None, f"the compiled kernel {src}: rebuild it with `pip install -e .`")
            else:
                import os

                _COMPILED = (_ckernel.correct, f"compiled kernel {os.path.basename(_ckernel.__file__)}")
            if _COMPILED[0] is None:  # a build that is there but unusable is a fault of the set-up: said
                import sys

                print(f"fluxcal: note: {_COMPILED[1]}; engine auto runs the numba JIT kernel", file=sys.stderr)
    return _COMPILED


def _unsound_build() -> str | None:
    """Why the compiled kernel's file must not be loaded (:mod:`fluxcal.pipeline._kernel_file`), or None."""
    from fluxcal.pipeline._kernel_file import unsound_build

    return unsound_build()


def _stale_source(module: Any) -> str | None:
    """Why the in-place build ``module`` is older than the ``_ckernel.c`` beside it, or None (current, or no
    source there: an installed wheel)."""
    import hashlib
    import os

    src = os.path.join(os.path.dirname(module.__file__), "_ckernel.c")
    try:
        with open(src, "rb") as f:
            now = hashlib.sha256(f.read()).hexdigest()
    except OSError:
        return None
    built = getattr(module, "SOURCE_SHA256", "")
    return None if built == now else f"was built from another _ckernel.c (SHA-256 {built[:12] or 'unknown'}, " \
                                     f"the source beside it {now[:12]})"


def resolve_engine(engine: str) -> str:
    """``engine`` with "auto" decided: "compiled" when the C kernel is installed and current
    (:func:`compiled_kernel`), else "numba" (the same kernel by numba's JIT, cached in the user's cache
    folder; about 0.5 s more start-up).  An unknown engine, or "compiled" without the build, is refused
    (:class:`~fluxcal.errors.InputError` saying why)."""
    if engine not in ENGINES:
        from fluxcal.errors import InputError

        raise InputError("engine", None, "one of " + ", ".join(ENGINES), repr(engine))
    if engine in ("auto", "compiled"):
        fn, why = compiled_kernel()
        if fn is not None:
            return "compiled"
        if engine == "compiled":
            from fluxcal.errors import InputError

            raise InputError("engine", None, "an installed compiled kernel", why)
        return "numba"
    return engine


def euler_kernel(angles: np.ndarray, transposed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's R(α, β, γ) and analytic derivatives, exposed for tests: (N, 3) rad -> (N, 3, 3), (N, 3, 3, 3)."""
    a = np.ascontiguousarray(np.atleast_2d(angles), np.float64)
    m = np.empty((a.shape[0], 3, 3))
    dm = np.empty((a.shape[0], 3, 3, 3))
    _jit()._euler_batch(a, bool(transposed), m, dm)
    return m, dm


def slerp_kernel(q0: np.ndarray, q1: np.ndarray, f: np.ndarray) -> np.ndarray:
    """The kernel's quaternion slerp, exposed for tests: (N, 4), (N, 4), (N,) -> (N, 4)."""
    f = np.ascontiguousarray(np.atleast_1d(f), np.float64)
    out = np.empty((f.size, 4))
    _jit()._slerp_batch(np.ascontiguousarray(q0, np.float64).reshape(-1, 4),
                        np.ascontiguousarray(q1, np.float64).reshape(-1, 4), f, out)
    return out


def correct_kernel(counts: np.ndarray, rescale: np.ndarray, range_index: np.ndarray, temp: np.ndarray,
                   t_out: np.ndarray, quality: np.ndarray, set_idx: np.ndarray, tables: Tables, with_sigma: bool = True,
                   total: bool = False, engine: str = "numba") -> tuple[np.ndarray, ...]:
    """Run the fused kernel on one chunk (the numba kernel, or with ``engine="compiled"`` the C kernel).

    Parameters
    ----------
    counts : (N, 3) float64, finite (rows with a NaN-bit in ``quality`` are skipped)
    rescale, temp : (N,) float64
    range_index, set_idx : (N,) int64 (valid indices)
    t_out : (N,) int64 shifted times, ns since 1970
    quality : (N,) uint16
    total : bool
        Also return the total sigmas (the calibration sigma and the sensor's noise level in quadrature).
    engine : {"numba", "compiled"}
        The JIT kernel or the C kernel (the same numbers to rounding); "compiled" without the build raises
        :class:`~fluxcal.errors.InputError`.

    Returns
    -------
    b_sensor, b_out, sigma_sensor, sigma_out : (N, 3) nT
        (NaN rows where ``quality`` has a NaN bit; NaN sigmas without ``with_sigma``.)
    sigma_total_sensor, sigma_total_out : (N, 3) nT, only with ``total``
    """
    outs = _run_kernel(counts, rescale, range_index, temp, t_out, quality, set_idx, tables, with_sigma,
                       counts.shape[0] >= PARALLEL_MIN, engine=engine)
    return outs if total else outs[:4]


def _run_kernel(counts: np.ndarray, rescale: np.ndarray, range_index: np.ndarray, temp: np.ndarray,
                t_out: np.ndarray, quality: np.ndarray, set_idx: np.ndarray, tables: Tables, with_sigma: bool,
                parallel: bool, flags: tuple[np.ndarray, float | None, float | None] | None = None,
                engine: str = "numba") -> tuple[np.ndarray, ...]:
    """Call the kernel (six (N, 3) outputs).  ``flags = (raw ranges (N,) float64, previous range, next
    range)``: the kernel also sets the per-sample flags (``quality`` OR-ed in place, ``range_index``
    (N,) int64 and ``rescale`` written in place); without it ``range_index`` must hold valid ranges.
    ``engine``: "numba" (the JIT kernel, multi-threaded with ``parallel``) or "compiled" (the C
    kernel; it drops the GIL, so with ``parallel`` the chunk runs as one piece per core on threads)."""
    t = tables
    n = counts.shape[0]
    outs = (np.empty((n, 3)), np.empty((n, 3)), *((np.empty((n, 3)), np.empty((n, 3))) if with_sigma else
                                                  (np.full((n, 3), np.nan), np.full((n, 3), np.nan))),
            np.empty((n, 3)), np.empty((n, 3)))
    r_raw, prev_r, next_r = flags if flags is not None else (_NO_RANGES, None, None)
    tab = (t.gain, t.gain_slope, t.t_ref, t.offset_before, t.offset_before_slope, t.offset_counts, t.matrix,
           t.offset_after, t.gain_cov, t.offset_before_cov, t.w6, t.mc6, t.oa6, t.quantization,
           t.n_stages, t.kind, t.n_keys, t.t0, t.key_t, t.key_q, t.key_sig, t.rot0, t.drot0, t.sig0,
           np.ascontiguousarray(t.noise, np.float64) ** 2, bool(with_sigma))
    lim = (t.count_min, t.count_max, t.integer_counts, t.n_ranges, t.calibrated, *TEMPERATURE_LIMITS_C)
    pieces = 1
    if engine == "compiled":  # the chunk in one piece per core, run side by side (as prange does)
        fn, why = compiled_kernel()
        if fn is None:
            from fluxcal.errors import InputError

            raise InputError("engine", None, "an installed compiled kernel", why)
        step = max(n, 1)
        pieces = min(_cores(), max(1, n // (PARALLEL_MIN // 2))) if parallel else 1
    else:
        k = _jit()
        fn, step = (k._correct_parallel if parallel else k._correct_serial), max(n, 1)

    def call(lo: int, hi: int) -> None:
        sl = slice(lo, hi)
        p_r = r_raw[lo - 1] if (flags is not None and lo > 0) else prev_r
        n_r = r_raw[hi] if (flags is not None and hi < n) else next_r
        fn(counts[sl], rescale[sl], range_index[sl], temp[sl], t_out[sl], quality[sl], set_idx[sl], *tab,
           *(o[sl] for o in outs), flags is not None, r_raw[sl] if flags is not None else r_raw, *lim,
           p_r is not None, float(p_r if p_r is not None else np.nan),
           n_r is not None, float(n_r if n_r is not None else np.nan))

    if pieces > 1:
        edges = [int(e) for e in np.linspace(0, n, pieces + 1)]
        futures = [_pool().submit(call, edges[j], edges[j + 1]) for j in range(1, pieces)]
        call(edges[0], edges[1])
        for f in futures:
            f.result()  # raises a piece's error here
    else:
        for lo in range(0, max(n, 1), step):
            call(lo, min(n, lo + step))
    return outs


_POOL: Any = None


def _cores() -> int:
    import os

    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _pool() -> Any:
    """The threads that run the compiled kernel's other pieces (one fewer than the cores; they block
    SIGINT/SIGTERM, so an interrupt reaches the main thread)."""
    global _POOL
    if _POOL is None:
        from concurrent.futures import ThreadPoolExecutor

        from fluxcal.io.guard import block_interrupts_in_this_thread

        _POOL = ThreadPoolExecutor(max_workers=max(1, _cores() - 1), thread_name_prefix="fluxcal-kernel",
                                   initializer=block_interrupts_in_this_thread)
    return _POOL


_NO_RANGES = np.zeros(0)


def warm_kernels(tables: Tables, with_sigma: bool = True, parallel: bool = True, engine: str = "numba") -> None:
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
                (np.zeros(1), None, None), engine)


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


def _flag_restricted(tables: Tables, set_idx: np.ndarray, t_out: np.ndarray, q: np.ndarray) -> None:
    """OUTSIDE_VALIDITY where a rotation stage with its own validity does not cover the (shifted) time
    (not a NaN bit: the chain still runs there).

    A stage one of whose validity intervals (``tables.restricted_spans``) holds the chunk's whole time span
    flags nothing and costs two passes (min, max), not a mask, a gather and a search per sample (3 ms of
    a 262,144-sample chunk's 37 ms: a series of events with validities is ``restricted``)."""
    span: tuple[int, int] | None = None
    for k, sens in enumerate(tables.sensors):
        unions = iter(tables.restricted_spans[k]) if len(tables.restricted_spans) > k else iter(())
        for st in sens.rotations:
            if st.restricted:
                union = next(unions, None)
                if union is not None and union[0].size and t_out.size:
                    if span is None:
                        span = (int(t_out.min()), int(t_out.max()))
                    j = int(np.searchsorted(union[0], span[0], side="right")) - 1
                    if j >= 0 and span[1] < int(union[1][j]):
                        continue  # [min, max] inside one [start, end): no sample of this set is outside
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
    engine = resolve_engine(engine)
    dig = np.ascontiguousarray(c)  # rows with a NaN bit are skipped by both engines
    r = np.ascontiguousarray(r)
    if engine != "numpy" and not tables.numpy_only:  # flags and chain in one pass of the fused kernel
        bm, bo, sm, so, tm, to = _run_kernel(dig, kk, ri, temp_arr, t_out, q, set_idx, tables, with_sigma,
                                             n >= PARALLEL_MIN, (r, prev_range, next_range), engine)
        _flag_restricted(tables, set_idx, t_out, q)
    else:
        _jit()._flag_pass(dig, r, temp_arr, kk, set_idx, tables.count_min, tables.count_max, tables.integer_counts,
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
    sets : list of Calibration
        In increasing priority (the last covering one wins).
    rescale : ndarray, shape (N,), optional
        Per-sample count factor (e.g. a compression width), default 1.
    sensor : str, optional
        Which sensor of the calibrations (default: the only one).
    prev_range, next_range : float, optional
        Range of the samples before/after this chunk (streaming: range switches across chunks).
    engine : {"numba", "compiled", "auto", "numpy"}
        The fused kernel (numba's JIT, multi-threaded for chunks of at least ``PARALLEL_MIN``
        samples; the default), its C build (``fluxcal.pipeline._ckernel``, compiled with the package;
        one piece per core, no numba start-up; ``apply`` uses it through "auto"), "auto" (the C build
        when installed, else the JIT kernel) or the model's plain-numpy reference.  The kernels agree
        with each other to 1e-12 and with the reference to 1e-11 relative (tested).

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
