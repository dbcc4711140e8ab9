"""Physical bounds on calibration values: refuse the absurd where documents are read.

A calibration value far outside what any fluxgate can have is a corrupt or hostile file,
not a calibration: an offset of 1e300 nT, a sensitivity of 1e-320 nT/digit, an angle of
1e308 degrees. The bounds come from the instrument profile where it has the numbers, and
from instrument-independent limits otherwise:

- **zero offsets** (nT): within the range's dynamic range (``dynamic_range_nT`` of the profile;
  :data:`MAX_FIELD_NT` without one);
- **sensitivities / gains** (nT per digit): within a factor :data:`GAIN_FACTOR` of the profile's
  nominal ``sensitivity_nT_per_digit``; without one, positive and within
  [:data:`MIN_GAIN`, :data:`MAX_GAIN`];
- **small angles** (sensor non-orthogonality, coil and alignment deviations, degrees): within
  ±:data:`MAX_ANGLE_DEG`; attitude (Euler) angles within ±360;
- **temperature slopes** (nT/°C): within ±:data:`MAX_SLOPE_NT_PER_C`; relative gain slopes within
  ±:data:`MAX_GAIN_SLOPE_PER_C` per °C;
- **matrices** (e.g. a sensor matrix ``Mx``): finite, with every element within ±:data:`MAX_MATRIX_ELEMENT`
  times the nominal scale and a determinant away from zero;
- **general calibrations** (CAL.json, IMAP's calibration CDF, SPIN.json, :mod:`fluxcal.calibration.model`):
  the count-to-nT matrix ``E = Mx diag(gain)`` of a range has per-axis sensitivities (its column norms)
  within a factor :data:`GAIN_FACTOR` of the profile's nominal and a condition number at most
  :data:`MAX_CONDITION` (= ``GAIN_FACTOR²``: one axis direction at most that many times more sensitive than
  another); without a profile the sensitivities lie in [:data:`MIN_GAIN`, :data:`MAX_GAIN`] and the
  matrix's condition number is at most :data:`MAX_CONDITION_ANY` (beyond it the matrix is numerically
  singular);
- **temperatures** (a temperature model's ``reference_C``): within :data:`TEMPERATURE_SPAN_C`
  (−150..+150 °C, the span a spacecraft or ground instrument can operate in);
- **scalar-calibration scales** (SCALAR.json, dimensionless factors on an already calibrated field):
  within :data:`SCALE_LIMITS` (0.9..1.1: a calibrated fluxgate's scale error is far below 10 %; a
  factor of 1000 or 0.001 is a unit mix-up, not a scale).

Every check raises :class:`~fluxcal.errors.InputError` naming the file and the key.  Which keys of
RESULT, OFFSETS and ALIGNMENT.json are bounded by which rule is each document class's own
``check_raw_bounds`` (:mod:`fluxcal.calibration.documents`), run where the document is read.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from fluxcal.errors import InputError

__all__ = ["GAIN_FACTOR", "MAX_ANGLE_DEG", "MAX_CONDITION", "MAX_CONDITION_ANY", "MAX_FIELD_NT", "SCALE_LIMITS",
           "TEMPERATURE_SPAN_C", "check_angles", "check_attitude", "check_condition", "check_each", "check_gains",
           "check_matrix", "check_offsets", "check_scales", "check_sensitivity_matrix", "check_slopes",
           "check_temperature", "finite_or_inf", "range_limits", "xyz_values"]

#: Largest field magnitude a corrupt-free sample can have, nT (docs/errors.md: ±10⁶ nT).
MAX_FIELD_NT = 1.0e6
#: A sensitivity may differ from the profile's nominal by at most this factor (either way).
GAIN_FACTOR = 10.0
MIN_GAIN = 1.0e-9
MAX_GAIN = 1.0e6
#: Largest small angle (non-orthogonality, misalignment), degrees.
MAX_ANGLE_DEG = 10.0
MAX_SLOPE_NT_PER_C = 100.0
MAX_GAIN_SLOPE_PER_C = 0.01
MAX_MATRIX_ELEMENT = 1.0e3
#: Largest condition number of a range's count-to-nT matrix against a profile (GAIN_FACTOR squared).
MAX_CONDITION = GAIN_FACTOR ** 2
#: Largest condition number of any calibration matrix (without a profile): beyond it, numerically singular.
MAX_CONDITION_ANY = 1.0e6
#: Physical span of temperatures (°C) of an operating instrument (a temperature model's reference).
TEMPERATURE_SPAN_C = (-150.0, 150.0)
#: Scalar-calibration scale factors (dimensionless) on an already calibrated field.
SCALE_LIMITS = (0.9, 1.1)


def _values(values: Any) -> np.ndarray:
    return np.atleast_1d(np.asarray(values, dtype=np.float64))


def _first_bad(source: str, where: str, vals: np.ndarray, ok: np.ndarray, expected: str) -> None:
    if not np.all(ok):
        i = int(np.flatnonzero(~ok.ravel())[0])
        raise InputError(source, where, expected, repr(float(vals.ravel()[i])),
                         "the file is corrupt or of another instrument")


def range_limits(profile: Any, range_index: int) -> dict[str, Any]:
    """The profile's numbers for one range: ``dynamic_range_nT`` and ``sensitivity_nT_per_digit`` (or None)."""
    spec = None
    ranges = getattr(profile, "ranges", None)
    if isinstance(ranges, dict):
        spec = ranges.get(range_index, ranges.get(str(range_index)))
    dyn = getattr(spec, "dynamic_range_nT", None) if spec is not None else None
    sens = getattr(spec, "sensitivity_nT_per_digit", getattr(spec, "sensitivity", None)) if spec is not None else None
    if isinstance(spec, dict):
        dyn, sens = spec.get("dynamic_range_nT"), spec.get("sensitivity_nT_per_digit")
    return {"dynamic_range_nT": None if dyn is None else float(dyn),
            "sensitivity_nT_per_digit": None if sens is None else np.asarray(sens, np.float64)}


def check_offsets(values: Any, source: str, where: str, dynamic_range_nT: float | None = None) -> np.ndarray:
    """Zero offsets (nT): finite and within ±dynamic range (or ±:data:`MAX_FIELD_NT`)."""
    v = _values(values)
    lim = float(dynamic_range_nT) if dynamic_range_nT else MAX_FIELD_NT
    _first_bad(source, where, v, np.isfinite(v) & (np.abs(v) <= lim),
               f"an offset within ±{lim:g} nT (the range's dynamic range)")
    return v


def check_gains(values: Any, source: str, where: str, nominal: Sequence[float] | np.ndarray | None = None,
                factor: float = GAIN_FACTOR) -> np.ndarray:
    """Sensitivities (nT/digit): positive, finite, within ``factor`` of ``nominal`` (or absolute limits)."""
    v = _values(values)
    if nominal is not None:
        nom = np.broadcast_to(np.abs(_values(nominal)), v.shape)
        ok = np.isfinite(v) & (v > nom / factor) & (v < nom * factor)
        lo, hi = float(nom.min() / factor), float(nom.max() * factor)
        _first_bad(source, where, v, ok, f"a positive sensitivity within a factor {factor:g} of the nominal "
                                         f"({lo:.3g}..{hi:.3g} nT/digit)")
    else:
        _first_bad(source, where, v, np.isfinite(v) & (v >= MIN_GAIN) & (v <= MAX_GAIN),
                   f"a positive sensitivity in [{MIN_GAIN:g}, {MAX_GAIN:g}]")
    return v


def check_angles(values: Any, source: str, where: str, limit_deg: float = MAX_ANGLE_DEG) -> np.ndarray:
    """Small angles (degrees): finite and within ±``limit_deg``."""
    v = _values(values)
    _first_bad(source, where, v, np.isfinite(v) & (np.abs(v) <= limit_deg),
               f"an angle within ±{limit_deg:g} degrees")
    return v


def check_attitude(values: Any, source: str, where: str) -> np.ndarray:
    """Euler attitude angles (degrees): finite and within ±360."""
    return check_angles(values, source, where, 360.0)


def check_slopes(values: Any, source: str, where: str, relative: bool = False) -> np.ndarray:
    """Temperature slopes: nT/°C within ±:data:`MAX_SLOPE_NT_PER_C`, or relative per °C within ±0.01."""
    v = _values(values)
    lim = MAX_GAIN_SLOPE_PER_C if relative else MAX_SLOPE_NT_PER_C
    unit = "per degree C" if relative else "nT per degree C"
    _first_bad(source, where, v, np.isfinite(v) & (np.abs(v) <= lim), f"a temperature slope within ±{lim:g} {unit}")
    return v


def check_matrix(values: Any, source: str, where: str, scale: float = 1.0) -> np.ndarray:
    """A 3×3 calibration matrix: finite, elements within ±1000·scale, not singular."""
    m = np.asarray(values, dtype=np.float64)
    if m.shape != (3, 3):
        raise InputError(source, where, "a 3x3 matrix", f"shape {m.shape}")
    lim = MAX_MATRIX_ELEMENT * abs(scale)
    _first_bad(source, where, m, np.isfinite(m) & (np.abs(m) <= lim), f"matrix elements within ±{lim:g}")
    det = float(np.linalg.det(m / max(abs(scale), 1e-300)))
    if not math.isfinite(det) or abs(det) < 1e-6:
        raise InputError(source, where, "a non-singular matrix", f"determinant {det:.3g}")
    return m


def check_temperature(value: Any, source: str, where: str) -> float:
    """A temperature (°C, e.g. a temperature model's ``reference_C``): finite and within
    :data:`TEMPERATURE_SPAN_C`."""
    v = _values(value)
    lo, hi = TEMPERATURE_SPAN_C
    _first_bad(source, where, v, np.isfinite(v) & (v >= lo) & (v <= hi),
               f"a temperature within {lo:g}..{hi:g} degrees C")
    return float(v[0])


def check_scales(values: Any, source: str, where: str) -> np.ndarray:
    """Scalar-calibration scale factors (dimensionless): finite and within :data:`SCALE_LIMITS`."""
    v = _values(values)
    lo, hi = SCALE_LIMITS
    _first_bad(source, where, v, np.isfinite(v) & (v >= lo) & (v <= hi),
               f"a scale factor within {lo:g}..{hi:g} (on an already calibrated field)")
    return v


def check_condition(matrix: Any, source: str, where: str, limit: float = MAX_CONDITION) -> float:
    """A 3×3 matrix whose condition number (2-norm, largest over smallest singular value) is at most
    ``limit``; returns it."""
    m = np.asarray(matrix, dtype=np.float64)
    sv = np.linalg.svd(m, compute_uv=False) if np.all(np.isfinite(m)) else np.array([np.inf, 0.0])
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    if not cond <= limit:
        raise InputError(source, where, f"a matrix with condition number at most {limit:g}",
                         f"condition number {cond:.3g}", "the file is corrupt or of another instrument")
    return cond


def check_sensitivity_matrix(e: Any, source: str, where: str, nominal: Sequence[float] | np.ndarray | None = None,
                             factor: float = GAIN_FACTOR) -> np.ndarray:
    """The count-to-nT matrix ``E`` (3×3, nT/count; column j maps axis j's counts) of one range.

    Its per-axis sensitivities, the column norms, must lie within ``factor`` of ``nominal`` (nT/count, shape
    (3,)), or in [:data:`MIN_GAIN`, :data:`MAX_GAIN`] without one; with a nominal, every element is at most
    ``factor`` times the largest nominal and the condition number at most :data:`MAX_CONDITION`.
    Returns the column norms.
    """
    m = np.asarray(e, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        norms = np.sqrt(np.sum(m * m, axis=0))
    if nominal is None:
        _first_bad(source, where, norms, np.isfinite(norms) & (norms >= MIN_GAIN) & (norms <= MAX_GAIN),
                   f"per-axis sensitivities (column norms) in [{MIN_GAIN:g}, {MAX_GAIN:g}] nT/count")
        return norms
    nom = np.broadcast_to(np.abs(_values(nominal)), (3,))
    lo, hi = float(nom.min() / factor), float(nom.max() * factor)
    _first_bad(source, where, norms, np.isfinite(norms) & (norms > nom / factor) & (norms < nom * factor),
               f"per-axis sensitivities (column norms) within a factor {factor:g} of the profile's nominal "
               f"({lo:.3g}..{hi:.3g} nT/count)")
    _first_bad(source, where, m, np.abs(m) <= hi, f"matrix elements within ±{hi:.3g} nT/count")
    check_condition(m, source, where, MAX_CONDITION)
    return norms


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def xyz_values(tab: Any) -> tuple[list[str], list[float]] | None:
    """The numeric entries of a JSON object (``{"x": .., "y": ..}``) or list, as (keys, floats); an integer
    too large for a float becomes inf (so that the bound refuses it); None for anything else."""
    if isinstance(tab, dict):
        keys = [k for k, v in tab.items() if _num(v)]
        return keys, [float(tab[k]) if abs(tab[k]) < 1e308 or isinstance(tab[k], float) else math.inf for k in keys]
    if isinstance(tab, list):
        keys = [str(i) for i, v in enumerate(tab) if _num(v)]
        return keys, [float(v) if not isinstance(v, int) or abs(v) < 10 ** 308 else math.inf for v in tab if _num(v)]
    return None


def check_each(tab: Any, source: str, where: str, check: Callable[..., Any], *args: Any) -> None:
    """``check`` on each numeric entry of ``tab`` (:func:`xyz_values`), the key named ``where.<entry>``."""
    got = xyz_values(tab)
    if not got:
        return
    for k, v in zip(*got, strict=True):
        check([v], source, f"key '{where}.{k}'", *args)


def finite_or_inf(v: int | float) -> float:
    """``float(v)``, or inf for an integer too large for a float (so that a bound refuses it)."""
    try:
        return float(v)
    except OverflowError:
        return math.inf
