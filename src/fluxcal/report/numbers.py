"""Numbers as a reader wants them: an uncertainty to its significant digits, the value to match.

Examples
--------
>>> value_sigma(0.32700201, 0.01564744)
'0.327 ± 0.016'
>>> value_sigma(0.00229115, 2.1e-06)
'(2.2912 ± 0.0021) × 10⁻³'
>>> value_sigma(-0.0001, 0.00027)
'(−0.10 ± 0.27) × 10⁻³'
>>> value_sigma(0.0, 0.0)
'0 (held)'
>>> number(5.68234e-06)
'5.682 × 10⁻⁶'
>>> number(89.71655)
'89.72'
"""

from __future__ import annotations

import math

__all__ = ["number", "value_sigma"]

_SUP = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _exp(e: int) -> str:
    return f" × 10{str(e).translate(_SUP)}"


def _minus(s: str) -> str:
    return s.replace("-", "−")


def number(v: float | None, digits: int = 4) -> str:
    """A number with ``digits`` significant digits, in ``× 10ⁿ`` form outside 0.001 ≤ |v| < 1e5."""
    if v is None or not math.isfinite(v):
        return "—" if v is None else str(v)
    if v == 0:
        return "0"
    e = math.floor(math.log10(abs(v)))
    if -3 <= e < 5:
        return _minus(f"{v:.{max(digits - 1 - e, 0)}f}")
    m = v / 10.0 ** e
    return _minus(f"{m:.{max(digits - 1, 0)}f}") + _exp(e)


def value_sigma(v: float, s: float | None, sig_digits: int = 2) -> str:
    """``value ± sigma`` with the sigma rounded to ``sig_digits`` and the value to the same decimal.

    A zero sigma with a zero value is a held parameter (``0 (held)``); a missing or non-finite
    sigma prints the value alone. Values below 0.01 in magnitude use a common power of ten.
    """
    if s is None or not math.isfinite(s):
        return number(v)
    if s == 0:
        return "0 (held)" if v == 0 else f"{number(v)} (exact)"
    scale_e = 0
    ref = max(abs(v), s)
    if ref < 0.01 or ref >= 1e5:
        scale_e = 3 * math.floor((math.log10(ref) + 1) / 3)
    vv, ss = v / 10.0 ** scale_e, s / 10.0 ** scale_e
    dec = max(sig_digits - 1 - math.floor(math.log10(ss)), 0)
    body = f"{vv:.{dec}f} ± {ss:.{dec}f}"
    return _minus(f"({body}){_exp(scale_e)}" if scale_e else body)
