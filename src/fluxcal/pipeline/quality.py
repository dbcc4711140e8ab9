"""The quality bit mask of L1 records and the per-sample checks that set it.

``quality`` is 0 for a good sample.  Bits (``uint16``):

====  =====================  =============================================================  ========
bit   name                   meaning                                                        value
====  =====================  =============================================================  ========
0     SATURATED              a component at the ADC limit of the instrument (16 bits:       computed
                             −32768 or 32767; from the calibration's count limits)
1     FILL                   a component is a fill value / empty / NaN in the input         NaN
2     RANGE_SWITCH           the sample is adjacent to a range switch (either side)         computed
3     OUTSIDE_VALIDITY       no calibration (set or alignment event) valid at its time;     computed
                             the nearest calibration in time was used
4     TEMPERATURE_BAD        a temperature model applies but the temperature is missing,    computed
                             NaN or outside [−150, 150] °C; no temperature correction
5     INVALID_DIGITS         a component beyond the ADC range, or not an integer where     NaN
                             the instrument's counts are integers (or a bad rescale)
6     INVALID_RANGE          range number outside the instrument's ranges (or not an       NaN
                             integer)
7     UNCALIBRATED_RANGE     a valid range that the calibration files do not cover          NaN
====  =====================  =============================================================  ========

"NaN" bits make the record's field values NaN (the CDF FILLVAL) — the record is kept,
in order; "computed" bits leave a calibrated value that should be used with care.
"""

from __future__ import annotations

import numpy as np

from fluxcal.io.arrays import rows_any

__all__ = [
    "BITS",
    "FILL",
    "INVALID_DIGITS",
    "INVALID_RANGE",
    "NAN_MASK",
    "OUTSIDE_VALIDITY",
    "RANGE_SWITCH",
    "SATURATED",
    "TEMPERATURE_BAD",
    "UNCALIBRATED_RANGE",
    "MEANINGS",
    "describe",
    "describe_bits",
    "digit_flags",
    "range_switch_flags",
    "rows_any",
]

SATURATED = 1 << 0
FILL = 1 << 1
RANGE_SWITCH = 1 << 2
OUTSIDE_VALIDITY = 1 << 3
TEMPERATURE_BAD = 1 << 4
INVALID_DIGITS = 1 << 5
INVALID_RANGE = 1 << 6
UNCALIBRATED_RANGE = 1 << 7

#: name -> bit value, in bit order
BITS = {
    "SATURATED": SATURATED,
    "FILL": FILL,
    "RANGE_SWITCH": RANGE_SWITCH,
    "OUTSIDE_VALIDITY": OUTSIDE_VALIDITY,
    "TEMPERATURE_BAD": TEMPERATURE_BAD,
    "INVALID_DIGITS": INVALID_DIGITS,
    "INVALID_RANGE": INVALID_RANGE,
    "UNCALIBRATED_RANGE": UNCALIBRATED_RANGE,
}

#: name -> meaning (the L1 attributes)
MEANINGS = {
    "SATURATED": "a component at the instrument's ADC limit (value computed, a bound)",
    "FILL": "a component is a fill value, empty or NaN in the input (NaN)",
    "RANGE_SWITCH": "adjacent to a change of the range (value computed)",
    "OUTSIDE_VALIDITY": "no calibration (or rotation key) valid at its time; the nearest was used (value computed)",
    "TEMPERATURE_BAD": "a temperature model applies but the temperature is missing, NaN or outside -150..150 C "
                       "(computed without the model)",
    "INVALID_DIGITS": "a component beyond the ADC range, non-integer where counts are integers, or a bad rescale "
                      "(NaN)",
    "INVALID_RANGE": "range number not one of the instrument's ranges (NaN)",
    "UNCALIBRATED_RANGE": "a valid range that the calibration does not cover (NaN)",
}

#: Bits whose records get NaN field values.
NAN_MASK = FILL | INVALID_DIGITS | INVALID_RANGE | UNCALIBRATED_RANGE

TEMPERATURE_LIMITS_C = (-150.0, 150.0)


def describe(q: int) -> list[str]:
    """Names of the bits set in a quality value."""
    return [n for n, b in BITS.items() if int(q) & b]


def describe_bits() -> dict[str, str]:
    """Bit name -> meaning, in bit order."""
    return dict(MEANINGS)


def digit_flags(digits: np.ndarray, digit_min: float = -32768, digit_max: float = 32767) -> np.ndarray:
    """Flags of the raw digits: FILL (NaN), INVALID_DIGITS (out of range, non-integer), SATURATED.

    Parameters
    ----------
    digits : ndarray, shape (N, 3), float64
        Raw readings; NaN marks fill.
    """
    d = np.asarray(digits, dtype=np.float64)
    q = np.zeros(d.shape[0], np.uint16)
    nan = np.isnan(d)
    with np.errstate(invalid="ignore"):
        bad = ~nan & ((d < digit_min) | (d > digit_max) | (d != np.round(d)))
        sat = ~nan & ~bad & ((d == digit_min) | (d == digit_max))
    q[rows_any(nan)] |= FILL
    q[rows_any(bad)] |= INVALID_DIGITS
    q[rows_any(sat)] |= SATURATED
    return q


def range_flags(range_index: np.ndarray, calibrated: np.ndarray) -> np.ndarray:
    """INVALID_RANGE for range numbers outside ``0..len(calibrated)-1`` (or NaN / non-integer),
    UNCALIBRATED_RANGE for valid ranges with ``calibrated[r]`` False."""
    r = np.asarray(range_index, dtype=np.float64)
    q = np.zeros(r.shape, np.uint16)
    n = len(calibrated)
    with np.errstate(invalid="ignore"):
        invalid = ~np.isfinite(r) | (r < 0) | (r > n - 1) | (r != np.round(r))
    q[invalid] |= INVALID_RANGE
    ri = np.where(invalid, 0, r).astype(np.int64)
    q[~invalid & ~np.asarray(calibrated)[ri]] |= UNCALIBRATED_RANGE
    return q


def range_switch_flags(range_index: np.ndarray, prev_range: float | None = None,
                       next_range: float | None = None) -> np.ndarray:
    """RANGE_SWITCH on both samples adjacent to every change of the range number.

    ``prev_range``/``next_range`` are the neighbours across chunk boundaries (streaming),
    so that chunked processing flags exactly what whole-file processing does.
    """
    r = np.asarray(range_index, dtype=np.float64)
    ext = np.concatenate([[r[0] if prev_range is None else prev_range], r,
                          [r[-1] if next_range is None else next_range]]) if r.size else r
    q = np.zeros(r.shape, np.uint16)
    if r.size == 0:
        return q
    with np.errstate(invalid="ignore"):
        change = ext[1:] != ext[:-1]  # change[k]: between ext[k] and ext[k+1]
    sw = change[:-1] | change[1:]
    q[sw] |= RANGE_SWITCH
    return q
