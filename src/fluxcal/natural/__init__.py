"""Calibration from the natural field.

* :mod:`fluxcal.natural.davis_smith` — zero offsets in flight from solar-wind rotations at nearly
  constant magnitude (Davis–Smith and Belcher-style variance minimisation, automatic interval
  selection, robust combination, honest uncertainties).
* :mod:`fluxcal.natural.scalar` — scales, offsets and non-orthogonality angles from a scalar
  reference (nonlinear least squares, analytic Jacobian, identifiability analysis).
"""

from fluxcal.natural._data import NaturalData, read_natural
from fluxcal.natural._longrun import LongRun, long_run_covariance
from fluxcal.natural.davis_smith import (
    METHODS,
    IntervalEstimate,
    OffsetResult,
    belcher_offset,
    davis_smith_offset,
    estimate_offsets,
    interval_offset,
    split_intervals,
)
from fluxcal.natural.scalar import (
    NOMINAL,
    PARAMETER_NAMES,
    ScalarCalibration,
    apply_scalar_calibration,
    axis_matrix,
    fit_scalar,
    invert_scalar_calibration,
    scalar_jacobian,
    scalar_residuals,
)

__all__ = [
    "METHODS",
    "NOMINAL",
    "PARAMETER_NAMES",
    "IntervalEstimate",
    "LongRun",
    "NaturalData",
    "OffsetResult",
    "ScalarCalibration",
    "apply_scalar_calibration",
    "axis_matrix",
    "belcher_offset",
    "davis_smith_offset",
    "estimate_offsets",
    "fit_scalar",
    "interval_offset",
    "invert_scalar_calibration",
    "long_run_covariance",
    "read_natural",
    "scalar_jacobian",
    "scalar_residuals",
    "split_intervals",
]
