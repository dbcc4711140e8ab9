"""The instrument-agnostic calibration model of a fluxgate magnetometer (issue 12, contract §7).

A :class:`Calibration` holds, for one instrument and one validity interval, one
:class:`SensorCalibration` per sensor; each has one :class:`RangeCalibration` per calibrated
range and an ordered chain of :class:`RotationStage` frame rotations.

Math (per sample ``i`` of sensor ``s`` in range ``r``; counts ``c`` (3,) need not be integers)::

    c'   = c · rescale_i                               per-sample count rescaling (e.g. a compression width)
    ΔT   = T − T_ref                                   (0 without a temperature model, or a bad temperature)
    g    = gain ⊙ (1 + gain_slope ΔT)                  nT/count along the sensor's own axes
    o_b  = offset_before + offset_before_slope ΔT      nT, or counts when offset_before_unit == "counts"
    u    = g ⊙ c' − o_b          (unit "nT")           nT on the sensor's own, non-orthogonal axes
    u    = g ⊙ (c' − o_b)        (unit "counts")
    Mx   = matrix + matrix_slope ΔT                    per element (zero slope without a matrix term)
    B_0  = Mx u + offset_after                         the sensor's orthogonal frame (``frame``), nT
    B_k  = M_k(t) B_(k−1)                              stage k of the rotation chain (k = 1..K)
    t_out = t_in + round(time_shift_s · 1e9) ns

A rotation stage is a fixed matrix or a time series of rotations interpolated by spherical linear
interpolation (the nearest key holds before the first / after the last), ``kind``:

* ``"matrix"``: ``M`` given directly (no angle uncertainty);
* ``"euler-eq12"``: ``M = R(α, β, γ)`` of the seed paper's eq. (12) (``R1(γ) R2(β) R3(α)``);
* ``"euler-eq12-transposed"``: ``M = R(α, β, γ)ᵀ`` — SELENE's sensor-mirror → spacecraft stage,
  ``B_sc = Rᵀ B_mirror`` with ``R`` mapping spacecraft → magnetometer frame.

For the Euler kinds the key rotations are slerped and the angles of the interpolated rotation
carry the stage's angle sigmas (interpolated linearly in time).

Uncertainty (first order; every covariance optional, zero when absent)::

    Σ_u  = diag(w) Σ_gain diag(w) · (1 + gain_slope ΔT)² + Σ_ob' + diag((g · rescale · q)² / 12)
           w = c' (unit nT) or c' − o_b (unit counts);  Σ_ob' = Σ_ob (nT) or diag(g) Σ_ob diag(g) (counts)
           q = quantization_counts (the count step of the ADC: 1 digit for SELENE, 0 to leave it out)
    Σ_0  = Mx Σ_u Mxᵀ + J_M (Σ_M + ΔT² Σ_M') J_Mᵀ + Σ_offset_after,  J_M[p, 3p + j] = u_j
           (Σ_M, Σ_M': row-major elements of matrix and matrix_slope, taken independent)
    Σ_k  = M_k Σ_(k−1) M_kᵀ + Σ_a σ_a² (∂M_k/∂a B_(k−1)) (∂M_k/∂a B_(k−1))ᵀ

The reported sigmas are the square roots of the diagonals (nT).  The *total* sigma adds the
sensor's white noise level ``noise_level_nT`` (per component) in quadrature.

Frames and signs: ``Mx`` maps the sensor's axis readings to its orthogonal frame; the rotation
chain maps that frame onward (names in ``RotationStage.from_frame`` / ``to_frame``).  Angles are
radians; times int64 ns since 1970 (UTC).

:meth:`Calibration.apply` is the plain-numpy reference of this math (full covariance matrices);
the telemetry pipeline's fused kernel (:mod:`fluxcal.pipeline.chain`) implements the same and is
tested against it.  ``to_dict``/``to_json`` write fluxcal's calibration file (``CAL.json``,
``"format": "fluxcal-calibration"``), ``from_dict``/``from_json`` read it back exactly.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fluxcal.errors import InputError
from fluxcal.geometry import (
    matrix_from_quaternion,
    quaternion_from_matrix,
    quaternion_slerp,
    rotation_and_derivatives,
    rotation_angles_batch,
)

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "NEVER",
    "OFFSET_UNITS",
    "ROTATION_KINDS",
    "TEMPERATURE_LIMITS_C",
    "Calibration",
    "RangeCalibration",
    "RotationStage",
    "SensorCalibration",
    "quaternion_slerp",
]

FORMAT = "fluxcal-calibration"
FORMAT_VERSION = 1
#: Open validity bounds (int64 ns since 1970).
NEVER = (int(np.iinfo(np.int64).min), int(np.iinfo(np.int64).max))
OFFSET_UNITS = ("nT", "counts")
ROTATION_KINDS = ("matrix", "euler-eq12", "euler-eq12-transposed")
#: A temperature outside these limits (°C) is implausible: no temperature correction, TEMPERATURE_BAD.
TEMPERATURE_LIMITS_C = (-150.0, 150.0)
#: Largest sensor time shift (s): a clock offset of a day at most (IMAP's OTS/ITS are milliseconds).
MAX_TIME_SHIFT_S = 86400.0

_SRC = "calibration"


# --------------------------------------------------------------------------- validation helpers
def _arr(value: Any, shape: tuple[int, ...], name: str, src: str = _SRC, finite: bool = True) -> NDArray[np.float64]:
    """``value`` as a read-only float64 array of ``shape``: a copy, except for a float64 array that is already
    read-only and owns its memory (e.g. a document's parsed values), which is kept as it is (nobody holds a
    writeable view of it)."""
    if (isinstance(value, np.ndarray) and value.dtype == np.float64 and not value.flags.writeable
            and value.base is None):
        a = value
    else:
        try:
            a = np.array(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(src, name, f"a numeric array of shape {shape}", repr(value)[:60]) from None
    if a.shape != shape:
        raise InputError(src, name, f"shape {shape}", str(a.shape))
    if finite and not np.all(np.isfinite(a)):
        raise InputError(src, name, "finite numbers", "NaN or infinity")
    a.setflags(write=False)
    return a


def _opt_cov(value: Any, n: int, name: str, src: str = _SRC) -> NDArray[np.float64] | None:
    if value is None:
        return None
    a = np.array(value, dtype=np.float64) if not isinstance(value, np.ndarray) else np.asarray(value, np.float64)
    if a.shape == (n,):  # sigmas: a diagonal covariance
        a = np.diag(a ** 2)
    a = _arr(a, (n, n), name, src)
    if not np.allclose(a, a.T, rtol=1e-9, atol=1e-300):
        raise InputError(src, name, "a symmetric covariance matrix", "an asymmetric matrix")
    if np.any(np.diag(a) < 0):
        raise InputError(src, name, "non-negative variances on the diagonal", "a negative variance")
    return a


def _time_ns(value: Any, src: str, where: str | None, default: int) -> int:
    """``None`` -> default; int ns; or an ISO 8601 UTC string."""
    if value is None:
        return default
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return int(value)
    if isinstance(value, str):
        from fluxcal.io.tt2000 import TimeError, parse_iso

        try:  # offsets converted, a leap second its day's last ns, years outside 1678-2261 refused
            return parse_iso(value)[0]
        except TimeError as exc:
            raise InputError(src, where, exc.expected, repr(value)) from None
    raise InputError(src, where, "an ISO 8601 UTC time string, int64 ns or null", repr(value)[:60])


def _interval_union(lo: ArrayLike, hi: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The union of the half-open intervals [lo, hi) as sorted disjoint [start, end) (O(K log K), so that
    a series of thousands of events costs a search per sample, not a pass per event)."""
    a, b = np.asarray(lo, np.int64).reshape(-1), np.asarray(hi, np.int64).reshape(-1)
    keep = a < b
    a, b = a[keep], b[keep]
    if a.size == 0:
        return a, b
    order = np.argsort(a, kind="stable")
    a, b = a[order], b[order]
    reach = np.maximum.accumulate(b)  # the furthest end so far
    new = np.ones(a.size, bool)
    new[1:] = a[1:] > reach[:-1]  # a gap before this interval: a new piece of the union
    first = np.flatnonzero(new)
    last = np.r_[first[1:] - 1, a.size - 1]
    return a[first], reach[last]


# --------------------------------------------------------------------------- range
@dataclass(frozen=True, eq=False)
class RangeCalibration:
    """Calibration of one sensor in one range.

    Attributes
    ----------
    matrix : ndarray, shape (3, 3)
        ``Mx``: gain-corrected axis readings (nT) -> the sensor's orthogonal frame (SELENE: Cε⁻¹).
    gain : ndarray, shape (3,), nT/count
        Diagonal gain (SELENE: the sensitivities A; 1 for an instrument whose matrix carries the scale).
    offset_before : ndarray, shape (3,)
        Subtracted before the matrix, in ``offset_before_unit`` (``"nT"``: after the gain; ``"counts"``:
        from the rescaled counts, before the gain).
    offset_before_unit : {"nT", "counts"}
    offset_after : ndarray, shape (3,), nT
        Added after the matrix (orthogonal frame).
    temperature_reference_C : float or None
        Reference of the linear temperature model; None: no temperature terms.
    gain_slope_per_C : ndarray, shape (3,), 1/°C
        Relative gain slope.
    offset_before_slope_per_C : ndarray, shape (3,), (unit of offset_before)/°C
    gain_cov : ndarray (3, 3) or None, (nT/count)²
    offset_before_cov : ndarray (3, 3) or None
    matrix_cov : ndarray (9, 9) or None
        Covariance of the row-major elements of ``matrix``.
    offset_after_cov : ndarray (3, 3) or None, nT²
    quantization_counts : float
        ADC step in counts whose uniform-rounding variance ``(g · rescale · step)² / 12`` enters Σ_u
        (1 for SELENE's digits; 0 to leave quantization out).
    matrix_slope_per_C : ndarray, shape (3, 3), (unit of matrix)/°C
        Per-element temperature slope of ``matrix``: ``Mx(T) = matrix + matrix_slope_per_C (T − T_ref)``
        (needs ``temperature_reference_C``; e.g. IMAP MAG's ground tables,
        :mod:`fluxcal.calibration.imap_igep`).  A calibration with a non-zero slope is applied by the
        plain-numpy reference (the fused kernel has no matrix term).
    matrix_slope_cov : ndarray (9, 9) or None
        Covariance of the row-major elements of ``matrix_slope_per_C``, ((unit of matrix)/°C)².
    """

    matrix: NDArray[np.float64]
    gain: NDArray[np.float64] = field(default_factory=lambda: np.ones(3))
    offset_before: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    offset_before_unit: str = "nT"
    offset_after: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    temperature_reference_C: float | None = None
    gain_slope_per_C: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    offset_before_slope_per_C: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    gain_cov: NDArray[np.float64] | None = None
    offset_before_cov: NDArray[np.float64] | None = None
    matrix_cov: NDArray[np.float64] | None = None
    offset_after_cov: NDArray[np.float64] | None = None
    quantization_counts: float = 0.0
    matrix_slope_per_C: NDArray[np.float64] = field(default_factory=lambda: np.zeros((3, 3)))
    matrix_slope_cov: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "matrix", _arr(self.matrix, (3, 3), "matrix"))
        if abs(np.linalg.det(self.matrix)) < 1e-300:
            raise InputError(_SRC, "matrix", "an invertible 3x3 matrix", "a singular matrix")
        for k in ("gain", "offset_before", "offset_after", "gain_slope_per_C", "offset_before_slope_per_C"):
            s(self, k, _arr(getattr(self, k), (3,), k))
        if self.offset_before_unit not in OFFSET_UNITS:
            raise InputError(_SRC, "offset_before_unit", "'nT' or 'counts'", repr(self.offset_before_unit))
        if self.temperature_reference_C is not None:
            t = self.temperature_reference_C
            if isinstance(t, bool) or not isinstance(t, (int, float, np.floating)) or not math.isfinite(float(t)):
                raise InputError(_SRC, "temperature_reference_C", "a finite temperature in °C or None", repr(t))
            s(self, "temperature_reference_C", float(t))
        for k, n in (("gain_cov", 3), ("offset_before_cov", 3), ("matrix_cov", 9), ("offset_after_cov", 3),
                     ("matrix_slope_cov", 9)):
            s(self, k, _opt_cov(getattr(self, k), n, k))
        s(self, "matrix_slope_per_C", _arr(self.matrix_slope_per_C, (3, 3), "matrix_slope_per_C"))
        if self.temperature_reference_C is None and (np.any(self.matrix_slope_per_C != 0)
                                                     or self.matrix_slope_cov is not None):
            raise InputError(_SRC, "matrix_slope_per_C", "a temperature_reference_C with a matrix slope",
                             "a matrix slope without a temperature reference")
        q = self.quantization_counts
        if isinstance(q, bool) or not isinstance(q, (int, float, np.floating)) or not (float(q) >= 0):
            raise InputError(_SRC, "quantization_counts", "a count step >= 0", repr(q))
        s(self, "quantization_counts", float(q))
        self._check_physical()

    @property
    def sensitivity_matrix(self) -> NDArray[np.float64]:
        """``E = matrix diag(gain)`` (3, 3), nT/count: counts of axis j (column j) to the orthogonal frame."""
        return self.matrix * self.gain[None, :]

    def _offset_nT(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """An ``offset_before`` (or its slope) in nT: counts times the gain for the unit "counts"."""
        return v * self.gain if self.offset_before_unit == "counts" else v

    def _check_physical(self) -> None:
        """The instrument-independent bounds of :mod:`fluxcal.io.bounds` (no profile needed): gains positive in
        [MIN_GAIN, MAX_GAIN] nT/count; the matrix's condition number at most MAX_CONDITION_ANY and the
        per-axis sensitivities of ``E`` in [MIN_GAIN, MAX_GAIN]; offsets (in nT) within ±MAX_FIELD_NT;
        ``temperature_model.reference_C`` within TEMPERATURE_SPAN_C; gain slopes within ±0.01 /°C, offset
        slopes within ±100 nT/°C, matrix slopes within ±0.01 /°C of the largest matrix element."""
        from fluxcal.io import bounds

        bounds.check_gains(self.gain, _SRC, "gain")
        bounds.check_condition(self.matrix, _SRC, "matrix", bounds.MAX_CONDITION_ANY)
        bounds.check_sensitivity_matrix(self.sensitivity_matrix, _SRC, "matrix")
        unit = " (counts times the gain)" if self.offset_before_unit == "counts" else ""
        bounds.check_offsets(self._offset_nT(self.offset_before), _SRC, "offset_before" + unit)
        bounds.check_offsets(self.offset_after, _SRC, "offset_after")
        if self.temperature_reference_C is not None:
            bounds.check_temperature(self.temperature_reference_C, _SRC, "temperature_model.reference_C")
        bounds.check_slopes(self.gain_slope_per_C, _SRC, "temperature_model.gain_slope_per_C", relative=True)
        bounds.check_slopes(self._offset_nT(self.offset_before_slope_per_C), _SRC,
                            "temperature_model.offset_before_slope_per_C" + unit)
        bounds.check_slopes(self.matrix_slope_per_C / float(np.max(np.abs(self.matrix))), _SRC,
                            "temperature_model.matrix_slope_per_C (relative to the largest matrix element)",
                            relative=True)
        # one-sigma values: no larger than the bound of the value itself (a sigma of 1e150 nT is no estimate)
        g_lim = bounds.GAIN_FACTOR * float(np.max(self.gain))
        m_lim = bounds.GAIN_FACTOR * float(np.max(np.abs(self.matrix)))
        for key, cov, lim in (("gain", self.gain_cov, g_lim), ("matrix", self.matrix_cov, m_lim),
                              ("offset_before", self.offset_before_cov,
                               bounds.MAX_FIELD_NT / (float(np.max(self.gain)) if unit else 1.0)),
                              ("offset_after", self.offset_after_cov, bounds.MAX_FIELD_NT),
                              ("matrix_slope", self.matrix_slope_cov, m_lim)):
            if cov is not None:
                sig = np.sqrt(np.diag(cov))
                if not np.all(sig <= lim):
                    raise InputError(_SRC, f"covariance.{key}", f"one-sigma values within {lim:.3g}",
                                     f"{float(np.max(sig)):.3g}", "the file is corrupt")

    def check_nominal(self, sensitivity: ArrayLike | None, dynamic_range_nT: float | None, source: str,
                      where: str) -> None:
        """Refuse values beyond the bounds of a profile's range (:mod:`fluxcal.io.bounds`).

        Parameters
        ----------
        sensitivity : array_like, shape (3,), nT/count, or None
            The range's nominal sensitivity: each column norm of ``E = matrix diag(gain)`` within a factor
            :data:`~fluxcal.io.bounds.GAIN_FACTOR` of it, every element of ``E`` at most that factor times the
            largest nominal, ``E``'s condition number at most :data:`~fluxcal.io.bounds.MAX_CONDITION`.
        dynamic_range_nT : float or None
            ``offset_before`` (in nT) and ``offset_after`` within ± this.
        source, where : str
            The file and the key prefix of this range (e.g. ``"sensors.MAGo.ranges.1"``) in the messages.

        Raises
        ------
        InputError
            Naming ``source``, the key and the bound.
        """
        from fluxcal.io import bounds

        if sensitivity is not None:
            bounds.check_sensitivity_matrix(self.sensitivity_matrix, source,
                                            f"{where}.matrix x {where}.gain (nT per count)",
                                            np.asarray(sensitivity, np.float64))
        if dynamic_range_nT is not None:
            unit = " (counts times the gain)" if self.offset_before_unit == "counts" else ""
            bounds.check_offsets(self._offset_nT(self.offset_before), source, f"{where}.offset_before{unit}",
                                 dynamic_range_nT)
            bounds.check_offsets(self.offset_after, source, f"{where}.offset_after", dynamic_range_nT)

    @property
    def has_temperature_model(self) -> bool:
        return self.temperature_reference_C is not None

    @property
    def has_matrix_slope(self) -> bool:
        """True when the matrix depends on temperature (a non-zero slope or a slope covariance)."""
        return bool(np.any(self.matrix_slope_per_C != 0)) or self.matrix_slope_cov is not None

    def matrix_at(self, dt: NDArray[np.float64]) -> NDArray[np.float64]:
        """``Mx(T)`` for temperature differences ``dt = T − T_ref`` (°C, shape (N,)) -> (N, 3, 3)."""
        return self.matrix[None] + self.matrix_slope_per_C[None] * np.asarray(dt, np.float64)[:, None, None]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready content (plain lists; exact float round trip;
        :func:`fluxcal.calibration.caljson.range_to_dict`)."""
        from fluxcal.calibration.caljson import range_to_dict

        return range_to_dict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], src: str = _SRC, where: str = "range") -> RangeCalibration:
        """Inverse of :meth:`to_dict` (:func:`fluxcal.calibration.caljson.range_from_dict`)."""
        from fluxcal.calibration.caljson import range_from_dict

        return range_from_dict(d, src, where)


# --------------------------------------------------------------------------- rotation stage
@dataclass(frozen=True, eq=False)
class RotationStage:
    """One stage of the frame-rotation chain: ``B_out = M(t) B_in``.

    Attributes
    ----------
    name : str
        e.g. ``"sensor-mirror -> spacecraft"``.
    from_frame, to_frame : str
    kind : {"matrix", "euler-eq12", "euler-eq12-transposed"}
        How ``M`` is given (see the module docstring).
    times_ns : ndarray, shape (K,), int64
        Key times (K = 1: a fixed rotation; its time is unused).
    matrices : ndarray, shape (K, 3, 3)
        ``M`` at each key (proper rotations); for the Euler kinds computed from ``angles_rad``.
    angles_rad : ndarray, shape (K, 3), rad, or None
        (α, β, γ) of eq. (12) at each key (Euler kinds).
    angle_sigma_rad : ndarray, shape (K, 3), rad
        One-sigma of the angles (Euler kinds; zeros otherwise), interpolated linearly in time.
    valid_from_ns, valid_to_ns : ndarray, shape (K,), int64
        Validity of each key (open bounds :data:`NEVER`); samples outside all are flagged
        OUTSIDE_VALIDITY when ``restricted``.
    restricted : bool
    """

    name: str
    from_frame: str
    to_frame: str
    kind: str
    times_ns: NDArray[np.int64]
    matrices: NDArray[np.float64]
    angles_rad: NDArray[np.float64] | None = None
    angle_sigma_rad: NDArray[np.float64] | None = None
    valid_from_ns: NDArray[np.int64] | None = None
    valid_to_ns: NDArray[np.int64] | None = None
    restricted: bool = False

    def __post_init__(self) -> None:
        s = object.__setattr__
        if self.kind not in ROTATION_KINDS:
            raise InputError(_SRC, f"rotation {self.name!r} kind", f"one of {', '.join(ROTATION_KINDS)}",
                             repr(self.kind))
        t = np.asarray(self.times_ns, dtype=np.int64).reshape(-1)
        k = t.size
        if k == 0:
            raise InputError(_SRC, f"rotation {self.name!r} times", "at least one key", "none")
        if k > 1 and np.any(np.diff(t) <= 0):
            raise InputError(_SRC, f"rotation {self.name!r} times", "strictly increasing key times", "unsorted")
        t.setflags(write=False)
        s(self, "times_ns", t)
        if self.kind == "matrix":
            m = _arr(self.matrices, (k, 3, 3), f"rotation {self.name!r} matrices")
            s(self, "angles_rad", None)
            sig = np.zeros((k, 3))
        else:
            a = _arr(self.angles_rad, (k, 3), f"rotation {self.name!r} angles_rad")
            from fluxcal.io import bounds

            bounds.check_attitude(np.degrees(a), _SRC, f"rotation {self.name!r} angles_rad (in degrees)")
            s(self, "angles_rad", a)
            r, _ = rotation_and_derivatives(a)
            m = np.swapaxes(r, -1, -2) if self.kind == "euler-eq12-transposed" else r
            m = np.ascontiguousarray(m)
            m.setflags(write=False)
            sig = np.zeros((k, 3)) if self.angle_sigma_rad is None else np.abs(np.asarray(self.angle_sigma_rad, float))
        # every key at once (a series may hold thousands): numpy.allclose(M M^T, I, atol=1e-9) and det M > 0
        eye = np.eye(3)
        with np.errstate(invalid="ignore"):
            ortho = (np.abs(m @ np.swapaxes(m, -1, -2) - eye) <= 1e-9 + 1e-5 * eye).all(axis=(1, 2))
            proper = ortho & (np.linalg.det(m) > 0)
        if not proper.all():
            j = int(np.flatnonzero(~proper)[0])
            raise InputError(_SRC, f"rotation {self.name!r} key {j}", "a proper rotation matrix",
                             "a matrix that is not orthonormal with determinant +1")
        s(self, "matrices", m)
        s(self, "angle_sigma_rad", _arr(sig, (k, 3), f"rotation {self.name!r} angle_sigma_rad"))
        vf = np.full(k, NEVER[0], np.int64) if self.valid_from_ns is None else np.asarray(self.valid_from_ns, np.int64)
        vt = np.full(k, NEVER[1], np.int64) if self.valid_to_ns is None else np.asarray(self.valid_to_ns, np.int64)
        if vf.shape != (k,) or vt.shape != (k,):
            raise InputError(_SRC, f"rotation {self.name!r} validity", f"{k} intervals", f"{vf.shape}, {vt.shape}")
        vf.setflags(write=False)
        vt.setflags(write=False)
        s(self, "valid_from_ns", vf)
        s(self, "valid_to_ns", vt)
        s(self, "restricted", bool(self.restricted))

    # ---- constructors
    @classmethod
    def fixed(cls, matrix: ArrayLike, name: str = "rotation", from_frame: str = "sensor",
              to_frame: str = "output") -> RotationStage:
        """A fixed rotation matrix (``B_out = matrix @ B_in``), no uncertainty."""
        return cls(name, from_frame, to_frame, "matrix", np.zeros(1, np.int64), np.asarray(matrix, float)[None])

    @classmethod
    def euler(cls, angles_rad: ArrayLike, sigma_rad: ArrayLike | None = None, times_ns: ArrayLike | None = None,
              transposed: bool = True, name: str = "sensor-mirror -> spacecraft", from_frame: str = "sensor-mirror",
              to_frame: str = "spacecraft", valid_from_ns: ArrayLike | None = None,
              valid_to_ns: ArrayLike | None = None, restricted: bool = False) -> RotationStage:
        """Euler angles of eq. (12), one key (shape (3,)) or a series (shape (K, 3) with ``times_ns``)."""
        a = np.atleast_2d(np.asarray(angles_rad, float))
        t = np.zeros(a.shape[0], np.int64) if times_ns is None else np.asarray(times_ns, np.int64).reshape(-1)
        sig = None if sigma_rad is None else np.atleast_2d(np.asarray(sigma_rad, float))
        kind = "euler-eq12-transposed" if transposed else "euler-eq12"
        return cls(name, from_frame, to_frame, kind, t, np.zeros((a.shape[0], 3, 3)), a, sig,
                   None if valid_from_ns is None else np.asarray(valid_from_ns, np.int64),
                   None if valid_to_ns is None else np.asarray(valid_to_ns, np.int64), restricted)

    # ---- properties
    @property
    def n_keys(self) -> int:
        return int(self.times_ns.size)

    @property
    def is_constant(self) -> bool:
        return self.n_keys == 1

    @property
    def is_euler(self) -> bool:
        return self.kind != "matrix"

    @property
    def transposed(self) -> bool:
        return self.kind == "euler-eq12-transposed"

    @property
    def has_sigma(self) -> bool:
        return self.angle_sigma_rad is not None and bool(np.any(self.angle_sigma_rad > 0))

    # ---- evaluation
    def interpolate(self, t_ns: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64] | None,
                                                    NDArray[np.float64]]:
        """The rotation at each time (slerp between keys, nearest key outside them).

        Returns
        -------
        m : ndarray, shape (N, 3, 3)
            ``M(t)``.
        dm : ndarray, shape (N, 3, 3, 3) or None
            ``∂M/∂(α, β, γ)`` at the interpolated rotation's angles (Euler kinds), derivative index first.
        sigma : ndarray, shape (N, 3), rad
            Angle sigmas interpolated linearly in time.
        """
        t = np.asarray(t_ns, np.int64).reshape(-1)
        n = t.size
        sk = self.angle_sigma_rad
        assert sk is not None  # zeros by __post_init__ where none were given
        if self.is_constant:
            m = np.broadcast_to(self.matrices[0], (n, 3, 3))
            sig = np.broadcast_to(sk[0], (n, 3))
            if not self.is_euler:
                return m.copy(), None, sig.copy()
            assert self.angles_rad is not None  # every Euler kind has its angles (__post_init__)
            ang = np.broadcast_to(self.angles_rad[0], (n, 3))
        else:
            key = (self.times_ns - self.times_ns[0]).astype(np.float64)
            tq = np.clip((t - self.times_ns[0]).astype(np.float64), key[0], key[-1])
            j = np.clip(np.searchsorted(key, tq, side="right") - 1, 0, key.size - 2)
            f = (tq - key[j]) / (key[j + 1] - key[j])
            base = np.swapaxes(self.matrices, -1, -2) if self.transposed else self.matrices
            qk = quaternion_from_matrix(base)
            mq = matrix_from_quaternion(quaternion_slerp(qk[j], qk[j + 1], f))
            s0, s1 = sk[j], sk[j + 1]
            sig = s0 + (s1 - s0) * f[:, None]
            if not self.is_euler:
                return mq, None, sig
            ang = rotation_angles_batch(mq)
        r, d = rotation_and_derivatives(np.asarray(ang))
        if self.transposed:
            return np.swapaxes(r, -1, -2).copy(), np.swapaxes(d, -1, -2).copy(), np.asarray(sig).copy()
        return r, d, np.asarray(sig).copy()

    def outside(self, t_ns: ArrayLike) -> NDArray[np.bool_]:
        """Samples outside every key's validity interval (all False unless ``restricted``)."""
        t = np.asarray(t_ns, np.int64).reshape(-1)
        if not self.restricted:
            return np.zeros(t.shape, bool)
        assert self.valid_from_ns is not None and self.valid_to_ns is not None  # NEVER by __post_init__
        assert self.valid_from_ns is not None and self.valid_to_ns is not None  # NEVER by __post_init__
        starts, ends = _interval_union(self.valid_from_ns, self.valid_to_ns)
        if starts.size == 0:
            return np.ones(t.shape, bool)
        k = np.searchsorted(starts, t, side="right") - 1  # the last union interval starting at or before t
        return ~((k >= 0) & (t < ends[np.maximum(k, 0)]))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready content (:func:`fluxcal.calibration.caljson.stage_to_dict`)."""
        from fluxcal.calibration.caljson import stage_to_dict

        return stage_to_dict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], src: str = _SRC, where: str = "rotation") -> RotationStage:
        """Inverse of :meth:`to_dict` (:func:`fluxcal.calibration.caljson.stage_from_dict`)."""
        from fluxcal.calibration.caljson import stage_from_dict

        return stage_from_dict(d, src, where)


# --------------------------------------------------------------------------- sensor
@dataclass(frozen=True, eq=False)
class SensorCalibration:
    """Calibration of one sensor: per-range terms, count scaling, time shift and frame chain.

    Attributes
    ----------
    name : str
        e.g. ``"MGF-S"``, ``"MAGo"``.
    ranges : dict of int to RangeCalibration
        Calibrated ranges (a valid range not in it is *uncalibrated*: NaN and UNCALIBRATED_RANGE).
    n_ranges : int
        Number of valid range numbers ``0..n_ranges-1`` (a range beyond: INVALID_RANGE).
    adc_bits : int or None
        ADC width; sets the default count limits ``−2^(bits−1) .. 2^(bits−1) − 1``.
    count_min, count_max : float
        Raw-count limits (before rescaling): a component at a limit is SATURATED, beyond it
        INVALID_DIGITS.
    integer_counts : bool
        Whether raw counts must be integers (non-integer counts: INVALID_DIGITS); False where the
        instrument's scaling produces fractional counts.
    time_shift_s : float
        Added to the sample times (``round(time_shift_s · 1e9)`` ns).
    frame : str
        Name of the orthogonal frame after ``Mx`` (the L1 ``*_sensor`` components).
    rotations : tuple of RotationStage
        Ordered frame chain applied after ``Mx``.
    noise_level_nT : float
        White noise per component (the profile's ``noise_level_nT``), added in quadrature to give
        the total sigma.
    """

    name: str
    ranges: dict[int, RangeCalibration]
    n_ranges: int | None = None
    adc_bits: int | None = 16
    count_min: float | None = None
    count_max: float | None = None
    integer_counts: bool = True
    time_shift_s: float = 0.0
    frame: str = "sensor"
    rotations: tuple[RotationStage, ...] = ()
    noise_level_nT: float = 0.0

    def __post_init__(self) -> None:
        s = object.__setattr__
        if not isinstance(self.ranges, Mapping):
            raise InputError(_SRC, f"sensor {self.name!r} ranges", "a mapping of range number to RangeCalibration",
                             type(self.ranges).__name__)
        rr = {}
        for k, v in self.ranges.items():
            if not isinstance(v, RangeCalibration):
                raise InputError(_SRC, f"sensor {self.name!r} range {k}", "a RangeCalibration", type(v).__name__)
            try:
                r = int(k)
            except (TypeError, ValueError):
                raise InputError(_SRC, f"sensor {self.name!r} ranges", "integer range numbers", repr(k)) from None
            if r < 0 or (r != k and str(r) != str(k)):
                raise InputError(_SRC, f"sensor {self.name!r} ranges", "range numbers >= 0", repr(k))
            rr[r] = v
        s(self, "ranges", dict(sorted(rr.items())))
        nr = self.n_ranges if self.n_ranges is not None else (max(rr) + 1 if rr else 0)
        if isinstance(nr, bool) or int(nr) != nr or nr < (max(rr) + 1 if rr else 0) or nr < 1:
            raise InputError(_SRC, f"sensor {self.name!r} n_ranges", "an integer covering every calibrated range",
                             repr(self.n_ranges))
        s(self, "n_ranges", int(nr))
        if self.adc_bits is not None:
            if isinstance(self.adc_bits, bool) or int(self.adc_bits) != self.adc_bits or not 2 <= self.adc_bits <= 53:
                raise InputError(_SRC, f"sensor {self.name!r} adc_bits", "an integer 2-53 or None", repr(self.adc_bits))
            s(self, "adc_bits", int(self.adc_bits))
        lo = self.count_min if self.count_min is not None else (
            -float(1 << (self.adc_bits - 1)) if self.adc_bits else -np.inf)
        hi = self.count_max if self.count_max is not None else (
            float((1 << (self.adc_bits - 1)) - 1) if self.adc_bits else np.inf)
        if not float(lo) < float(hi):
            raise InputError(_SRC, f"sensor {self.name!r} count limits", "count_min < count_max", f"{lo} .. {hi}")
        s(self, "count_min", float(lo))
        s(self, "count_max", float(hi))
        s(self, "integer_counts", bool(self.integer_counts))
        ts = self.time_shift_s
        if isinstance(ts, bool) or not isinstance(ts, (int, float, np.floating)) or not math.isfinite(float(ts)):
            raise InputError(_SRC, f"sensor {self.name!r} time_shift_s", "a finite number of seconds", repr(ts))
        if abs(float(ts)) > MAX_TIME_SHIFT_S:
            raise InputError(_SRC, f"sensor {self.name!r} time_shift_s",
                             f"a time shift within ±{MAX_TIME_SHIFT_S:g} s (a clock offset, not a date)", repr(ts))
        s(self, "time_shift_s", float(ts))
        rot = tuple(self.rotations)
        for st in rot:
            if not isinstance(st, RotationStage):
                raise InputError(_SRC, f"sensor {self.name!r} rotations", "RotationStage objects", type(st).__name__)
        s(self, "rotations", rot)
        nl = self.noise_level_nT
        if isinstance(nl, bool) or not isinstance(nl, (int, float, np.floating)) or not float(nl) >= 0:
            raise InputError(_SRC, f"sensor {self.name!r} noise_level_nT", "a noise level >= 0 nT", repr(nl))
        from fluxcal.io import bounds

        if float(nl) > bounds.MAX_FIELD_NT:
            raise InputError(_SRC, f"sensor {self.name!r} noise_level_nT",
                             f"a noise level within {bounds.MAX_FIELD_NT:g} nT", repr(nl))
        s(self, "noise_level_nT", float(nl))

    @property
    def time_shift_ns(self) -> int:
        """``round(time_shift_s · 1e9)``."""
        return round(self.time_shift_s * 1e9)

    @property
    def output_frame(self) -> str:
        """The frame of the last rotation stage (the sensor frame without rotations)."""
        return self.rotations[-1].to_frame if self.rotations else self.frame

    def calibrated(self) -> NDArray[np.bool_]:
        """Boolean per range number ``0..n_ranges-1``."""
        assert self.n_ranges is not None  # derived from the ranges by __post_init__
        out = np.zeros(self.n_ranges, np.bool_)
        out[list(self.ranges)] = True
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready content (:func:`fluxcal.calibration.caljson.sensor_to_dict`)."""
        from fluxcal.calibration.caljson import sensor_to_dict

        return sensor_to_dict(self)

    @classmethod
    def from_dict(cls, name: str, d: Mapping[str, Any], src: str = _SRC) -> SensorCalibration:
        """Inverse of :meth:`to_dict` (:func:`fluxcal.calibration.caljson.sensor_from_dict`)."""
        from fluxcal.calibration.caljson import sensor_from_dict

        return sensor_from_dict(name, d, src)

    # ---- the math (plain numpy reference)
    def apply(self, counts: ArrayLike, range_index: ArrayLike, t_ns: ArrayLike | None = None,
              temperature_C: ArrayLike | None = None, rescale: ArrayLike | None = None,
              with_sigma: bool = True) -> dict[str, Any]:
        """Calibrate counts with this sensor's calibration (plain numpy; the reference of the kernel).

        Parameters
        ----------
        counts : array_like, shape (N, 3)
            Raw counts (need not be integers); NaN for fill.
        range_index : array_like, shape (N,)
            Range numbers.
        t_ns : array_like, shape (N,), int64 ns since 1970, optional
            Sample times before the time shift (needed for time-series rotations).
        temperature_C : array_like, shape (N,), optional
        rescale : array_like, shape (N,), optional
            Per-sample count factor (default 1).

        Returns
        -------
        dict
            ``time_ns`` (N,) shifted times; ``b_sensor`` (N, 3) nT in :attr:`frame`; ``b_frames`` list of
            (N, 3), one per rotation stage; ``b_out`` the last frame (``b_sensor`` without stages);
            ``sigma_sensor``, ``sigma_frames``, ``sigma_out`` likewise (NaN without ``with_sigma``);
            ``cov_sensor``, ``cov_out`` (N, 3, 3); ``calibrated`` (N,) bool (valid, calibrated range);
            ``temperature_used`` (N,) bool.  Samples whose range is invalid or uncalibrated, or
            whose counts are not finite, are NaN.
        """
        c = np.atleast_2d(np.asarray(counts, np.float64))
        n = c.shape[0]
        if c.shape != (n, 3):
            raise InputError(_SRC, "counts", "shape (N, 3)", str(c.shape))
        r = np.asarray(range_index, np.float64).reshape(-1)
        t = np.zeros(n, np.int64) if t_ns is None else np.asarray(t_ns, np.int64).reshape(-1)
        temp = np.full(n, np.nan) if temperature_C is None else np.asarray(temperature_C, np.float64).reshape(-1)
        k = np.ones(n) if rescale is None else np.asarray(rescale, np.float64).reshape(-1)
        if r.shape != (n,) or t.shape != (n,) or temp.shape != (n,) or k.shape != (n,):
            raise InputError(_SRC, "apply", f"range, times, temperatures and rescale of length {n}",
                             f"{r.shape}, {t.shape}, {temp.shape}, {k.shape}")
        t_out = t + self.time_shift_ns
        assert self.n_ranges is not None  # derived from the ranges by __post_init__
        assert self.n_ranges is not None  # derived from the ranges by __post_init__
        with np.errstate(invalid="ignore"):
            valid_r = np.isfinite(r) & (r >= 0) & (r <= self.n_ranges - 1) & (r == np.round(r))
        ri = np.where(valid_r, r, 0).astype(np.int64)
        ok = valid_r & self.calibrated()[ri] & np.isfinite(c).all(axis=1) & np.isfinite(k)
        bm = np.full((n, 3), np.nan)
        cov = np.full((n, 3, 3), np.nan)
        tused = np.zeros(n, bool)
        lo, hi = TEMPERATURE_LIMITS_C
        for rr, rc in self.ranges.items():
            m = ok & (ri == rr)
            if not m.any():
                continue
            cp = c[m] * k[m, None]
            dt = np.zeros(m.sum())
            if rc.has_temperature_model:
                tt = temp[m]
                with np.errstate(invalid="ignore"):
                    good = np.isfinite(tt) & (tt >= lo) & (tt <= hi)
                dt = np.where(good, tt - rc.temperature_reference_C, 0.0)
                tused[np.flatnonzero(m)[good]] = True
            gf = 1.0 + rc.gain_slope_per_C[None] * dt[:, None]
            g = rc.gain[None] * gf
            ob = rc.offset_before[None] + rc.offset_before_slope_per_C[None] * dt[:, None]
            if rc.offset_before_unit == "counts":
                w = cp - ob
                u = g * w
            else:
                w = cp
                u = g * cp - ob
            bm[m] = u @ rc.matrix.T + rc.offset_after
            if rc.has_matrix_slope:  # Mx(T) u = matrix u + ΔT (slope u): at ΔT = 0 exactly the matrix's
                mxt = rc.matrix_at(dt)
                bm[m] += dt[:, None] * (u @ rc.matrix_slope_per_C.T)
            if with_sigma:
                nm = u.shape[0]
                cu = np.zeros((nm, 3, 3))
                if rc.gain_cov is not None:
                    dw = w * gf
                    cu += dw[:, :, None] * dw[:, None, :] * rc.gain_cov
                if rc.offset_before_cov is not None:
                    if rc.offset_before_unit == "counts":
                        cu += g[:, :, None] * g[:, None, :] * rc.offset_before_cov
                    else:
                        cu += rc.offset_before_cov
                if rc.quantization_counts > 0:
                    qv = (g * k[m, None] * rc.quantization_counts) ** 2 / 12.0
                    cu += qv[:, :, None] * np.eye(3)
                cb = mxt @ cu @ np.swapaxes(mxt, 1, 2) if rc.has_matrix_slope else rc.matrix @ cu @ rc.matrix.T
                if rc.matrix_cov is not None or rc.matrix_slope_cov is not None:
                    jm = np.zeros((nm, 3, 9))
                    for p in range(3):
                        jm[:, p, 3 * p:3 * p + 3] = u
                    if rc.matrix_cov is not None:
                        cb = cb + jm @ rc.matrix_cov @ np.swapaxes(jm, 1, 2)
                    if rc.matrix_slope_cov is not None:
                        cb = cb + (dt * dt)[:, None, None] * (jm @ rc.matrix_slope_cov @ np.swapaxes(jm, 1, 2))
                if rc.offset_after_cov is not None:
                    cb = cb + rc.offset_after_cov
                cov[m] = cb
        frames, sig_frames = [], []
        b, cv = bm, cov
        for st in self.rotations:
            mt, dm, sg = st.interpolate(t_out)
            b_new = np.einsum("nij,nj->ni", mt, b)
            if with_sigma:
                cv = mt @ cv @ np.swapaxes(mt, 1, 2)
                if dm is not None and st.has_sigma:
                    for a in range(3):
                        j = np.einsum("nij,nj->ni", dm[:, a], b)
                        cv = cv + (sg[:, a] ** 2)[:, None, None] * j[:, :, None] * j[:, None, :]
            b = b_new
            frames.append(b)
            sig_frames.append(np.sqrt(np.einsum("nii->ni", cv)) if with_sigma else np.full((n, 3), np.nan))
        s_sensor = np.sqrt(np.einsum("nii->ni", cov)) if with_sigma else np.full((n, 3), np.nan)
        return {"time_ns": t_out, "b_sensor": bm, "b_frames": frames, "b_out": frames[-1] if frames else bm,
                "sigma_sensor": s_sensor, "sigma_frames": sig_frames,
                "sigma_out": sig_frames[-1] if sig_frames else s_sensor,
                "cov_sensor": cov, "cov_out": cv, "calibrated": ok, "temperature_used": tused}

    def invert(self, b_sensor: ArrayLike, range_index: ArrayLike, temperature_C: ArrayLike | None = None,
               rescale: ArrayLike | None = None) -> NDArray[np.float64]:
        """Counts (not rounded) that :meth:`apply` maps to ``b_sensor`` (the forward model of a simulator).

        Parameters
        ----------
        b_sensor : array_like, shape (N, 3), nT, in :attr:`frame`
        range_index : array_like, shape (N,), calibrated range numbers
        temperature_C, rescale : array_like, shape (N,), optional
        """
        b = np.atleast_2d(np.asarray(b_sensor, np.float64))
        n = b.shape[0]
        r = np.asarray(range_index, np.int64).reshape(-1)
        temp = np.full(n, np.nan) if temperature_C is None else np.asarray(temperature_C, np.float64).reshape(-1)
        k = np.ones(n) if rescale is None else np.asarray(rescale, np.float64).reshape(-1)
        out = np.full((n, 3), np.nan)
        lo, hi = TEMPERATURE_LIMITS_C
        for rr, rc in self.ranges.items():
            m = r == rr
            if not m.any():
                continue
            dt = np.zeros(m.sum())
            if rc.has_temperature_model:
                tt = temp[m]
                with np.errstate(invalid="ignore"):
                    good = np.isfinite(tt) & (tt >= lo) & (tt <= hi)
                dt = np.where(good, tt - rc.temperature_reference_C, 0.0)
            g = rc.gain[None] * (1.0 + rc.gain_slope_per_C[None] * dt[:, None])
            ob = rc.offset_before[None] + rc.offset_before_slope_per_C[None] * dt[:, None]
            if rc.has_matrix_slope:
                u = np.linalg.solve(rc.matrix_at(dt), (b[m] - rc.offset_after)[:, :, None])[:, :, 0]
            else:
                u = np.linalg.solve(rc.matrix, (b[m] - rc.offset_after).T).T
            cp = u / g + ob if rc.offset_before_unit == "counts" else (u + ob) / g
            out[m] = cp / k[m, None]
        return out


# --------------------------------------------------------------------------- calibration
@dataclass(frozen=True, eq=False)
class Calibration:
    """An instrument-agnostic calibration: one or more sensors, one validity interval, a version.

    Attributes
    ----------
    instrument : str
        Profile name (e.g. ``"selene-lmag"``, ``"imap-mag"``).
    sensors : dict of str to SensorCalibration
    valid_from_ns, valid_to_ns : int
        ``[valid_from, valid_to)`` int64 ns since 1970 (open: :data:`NEVER`).
    version : str
    provenance : dict
        Sources, hashes, methods (JSON-ready).
    """

    instrument: str
    sensors: dict[str, SensorCalibration]
    valid_from_ns: int = NEVER[0]
    valid_to_ns: int = NEVER[1]
    version: str = "1"
    provenance: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        s = object.__setattr__
        if not isinstance(self.instrument, str) or not self.instrument:
            raise InputError(_SRC, "instrument", "an instrument name", repr(self.instrument))
        if not isinstance(self.sensors, Mapping) or not self.sensors:
            raise InputError(_SRC, "sensors", "at least one SensorCalibration", repr(self.sensors)[:60])
        for k, v in self.sensors.items():
            if not isinstance(v, SensorCalibration):
                raise InputError(_SRC, f"sensors.{k}", "a SensorCalibration", type(v).__name__)
        s(self, "sensors", dict(self.sensors))
        vf = _time_ns(self.valid_from_ns, _SRC, "valid_from", NEVER[0])
        vt = _time_ns(self.valid_to_ns, _SRC, "valid_to", NEVER[1])
        if vt <= vf:
            raise InputError(_SRC, "valid_from/valid_to", "valid_to later than valid_from", f"{vf} .. {vt}")
        s(self, "valid_from_ns", vf)
        s(self, "valid_to_ns", vt)
        s(self, "version", str(self.version))
        s(self, "provenance", dict(self.provenance or {}))

    def check_bounds(self, profile: Any, source: str | None = None) -> None:
        """Refuse a calibration beyond the bounds of the instrument ``profile`` (:mod:`fluxcal.io.bounds`).

        Each sensor's range ``r`` that the profile describes (``[ranges.r]``: ``sensitivity_nT_per_digit``,
        ``dynamic_range_nT``) is checked by :meth:`RangeCalibration.check_nominal`; a range the profile has
        no numbers for keeps the instrument-independent bounds every :class:`RangeCalibration` has.

        Parameters
        ----------
        profile : fluxcal.profile.InstrumentProfile
        source : str, optional
            The file named in the messages (default ``provenance["source"]``).
        """
        from fluxcal.io import bounds

        src = str(source or self.provenance.get("source") or "calibration")
        for name, sc in self.sensors.items():
            for r, rc in sc.ranges.items():
                lim = bounds.range_limits(profile, r)
                rc.check_nominal(lim["sensitivity_nT_per_digit"], lim["dynamic_range_nT"], src,
                                 f"sensors.{name}.ranges.{r}")

    # ---- access
    def sensor(self, name: str | None = None) -> SensorCalibration:
        """The sensor ``name``; without a name the only sensor (InputError if there are several)."""
        if name is None:
            if len(self.sensors) == 1:
                return next(iter(self.sensors.values()))
            raise InputError(_SRC, "sensor", f"a sensor name ({', '.join(self.sensors)})", "none given")
        if name not in self.sensors:
            raise InputError(_SRC, "sensor", f"one of {', '.join(self.sensors)}", repr(name))
        return self.sensors[name]

    def covers(self, t_ns: ArrayLike) -> NDArray[np.bool_]:
        """Whether each time lies in ``[valid_from, valid_to)``."""
        t = np.asarray(t_ns, np.int64)
        return (t >= self.valid_from_ns) & (t < self.valid_to_ns)

    def with_validity(self, valid_from_ns: int | str | None, valid_to_ns: int | str | None) -> Calibration:
        """A copy with another validity interval."""
        return replace(self, valid_from_ns=_time_ns(valid_from_ns, _SRC, "valid_from", NEVER[0]),
                       valid_to_ns=_time_ns(valid_to_ns, _SRC, "valid_to", NEVER[1]))

    def apply(self, counts: ArrayLike, range_index: ArrayLike, t_ns: ArrayLike | None = None,
              temperature_C: ArrayLike | None = None, rescale: ArrayLike | None = None,
              sensor: str | None = None, with_sigma: bool = True) -> dict[str, Any]:
        """The plain-numpy reference of the model's math; see :meth:`SensorCalibration.apply`."""
        return self.sensor(sensor).apply(counts, range_index, t_ns, temperature_C, rescale, with_sigma)

    # ---- serialization
    def to_dict(self) -> dict[str, Any]:
        """fluxcal's calibration file content (``"format": "fluxcal-calibration"``;
        :func:`fluxcal.calibration.caljson.calibration_to_dict`)."""
        from fluxcal.calibration.caljson import calibration_to_dict

        return calibration_to_dict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "CAL.json") -> Calibration:
        """Inverse of :meth:`to_dict`; InputError(source, key, expected, found) on bad content
        (:func:`fluxcal.calibration.caljson.calibration_from_dict`)."""
        from fluxcal.calibration.caljson import calibration_from_dict

        return calibration_from_dict(d, source)

    def to_json(self, path: str | os.PathLike[str] | None = None) -> str:
        """CAL.json text of :meth:`to_dict`; written atomically to ``path`` when given
        (:func:`fluxcal.calibration.caljson.calibration_to_json`)."""
        from fluxcal.calibration.caljson import calibration_to_json

        return calibration_to_json(self, path)

    @classmethod
    def from_json(cls, path_or_text: str | os.PathLike[str]) -> Calibration:
        """Read CAL.json (a path, or JSON text starting with ``{``;
        :func:`fluxcal.calibration.caljson.calibration_from_json`)."""
        from fluxcal.calibration.caljson import calibration_from_json

        return calibration_from_json(path_or_text)

    # ---- producers (defined in their own modules)
    @classmethod
    def from_results(cls, ground_result: Any, offsets_result: Any, alignment_result: Any = None,
                     profile: Any = "selene-lmag", **kwargs: Any) -> Calibration:
        """SELENE's chain (A, Cε, temperature model, R) from fit objects in memory or parsed documents.

        See :func:`fluxcal.calibration.selene.from_results`.
        """
        from fluxcal.calibration.selene import from_results

        return from_results(ground_result, offsets_result, alignment_result, profile, **kwargs)

    @classmethod
    def from_profile(cls, profile: Any) -> Calibration:
        """The nominal calibration of an instrument profile (see :func:`fluxcal.calibration.selene.from_profile`)."""
        from fluxcal.calibration.selene import from_profile

        return from_profile(profile)

    @classmethod
    def from_imap_cdf(cls, path: str | os.PathLike[str], instrument: str = "imap-mag") -> Calibration:
        """IMAP MAG's L1B calibration CDF (``MFOTOURFO``/``MFITOURFI``, ``OTS``/``ITS``) as a Calibration.

        See :func:`fluxcal.calibration.imap.from_imap_cdf`.
        """
        from fluxcal.calibration.imap import from_imap_cdf

        return from_imap_cdf(path, instrument)
