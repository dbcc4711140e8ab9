"""The short human summary every fit prints on success (``--json`` prints the document instead).

One layout for every fit: a header line naming the output and what it holds, then the key numbers
with their 1-sigma, the conditioning, and the status and warnings the document records.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

__all__ = ["format_pm", "summarize_document", "summarize_file"]

_XYZ = ("x", "y", "z")


def _num(x: Any) -> float | None:
    if isinstance(x, bool):
        return None
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


def format_pm(value: Any, sigma: Any, unit: str = "") -> str:
    """``value ± sigma`` at the precision of the sigma: two significant digits of the sigma, the value
    rounded to the same decimal (the one rule of every human summary of fluxcal).

    Parameters
    ----------
    value : float
        The estimate, in ``unit``.
    sigma : float or None
        Its 1-sigma, in the same unit. None, NaN or negative: the value alone, to 6 significant digits
        (a sigma that is not determined is not invented); 0: ``± 0`` (a held or exact value).
    unit : str
        Appended after a space (``"nT"``), or nothing.

    Returns
    -------
    str
        Fixed-point digits while the value's magnitude is between 1e-3 and 1e6 (``223.0350 ± 0.0033``,
        ``1.00110000 ± 0.00000016``, ``-12300 ± 1200``); outside it, one power of ten shared by both
        (``(3.200 ± 0.041)e-12``).

    Examples
    --------
    >>> format_pm(223.035, 0.0033, "nT")
    '223.0350 ± 0.0033 nT'
    >>> format_pm(1.0011, 1.6e-07)
    '1.00110000 ± 0.00000016'
    """
    tail = f" {unit}" if unit else ""
    v, sg = _num(value), _num(sigma)
    if v is None:
        return f"{value}{tail}"
    if not math.isfinite(v):
        return f"{v}{tail}"
    if sg is None or not math.isfinite(sg) or sg < 0:
        return f"{v:.6g}{tail}"
    if sg == 0:
        return f"{v:.6g} ± 0{tail}"
    s2 = float(f"{sg:.2g}")                      # two significant digits (0.00996 -> 0.01: then 0.010)
    e = math.floor(math.log10(s2))               # decimal exponent of the sigma's first digit
    ev = math.floor(math.log10(abs(v))) if v != 0 else e
    if -3 <= max(ev, e) < 6:                     # fixed point
        dec = max(0, 1 - e)
        q = 10.0 ** (e - 1)                       # the last kept digit
        vr, sr = round(v / q) * q + 0.0, round(s2 / q) * q  # (+ 0.0: no '-0')
        return f"{vr:.{dec}f} ± {sr:.{dec}f}{tail}"
    x = max(ev, e)                               # the shared power of ten
    dec = x - e + 1
    m, ms = v / 10.0 ** x, s2 / 10.0 ** x
    return f"({m:.{dec}f} ± {ms:.{dec}f})e{x:+03d}{tail}"


def _pm(v: Any, s: Any, fmt: str = ".4g") -> str:
    """``format_pm`` where a sigma is given; a number without one (a statistic) in ``fmt``."""
    if _num(s) is not None:
        return format_pm(v, s)
    x = _num(v)
    return f"{x:{fmt}}" if x is not None else str(v)


def _vec(tab: Any, sig: Any, unit: str = "") -> str:
    if not isinstance(tab, dict):
        return str(tab)
    sig = sig if isinstance(sig, dict) else {}
    return ", ".join(f"{k} {_pm(tab.get(k), sig.get(k))}" for k in tab) + (f" {unit}" if unit else "")


def summarize_document(doc: Any, kind: str, path: str = "") -> str:
    """Summary lines of a fit's output document.

    Parameters
    ----------
    doc : dict
        The parsed document (RESULT, OFFSETS, sensitivity, ALIGNMENT, SCALAR JSON or a coil model TOML).
    kind : str
        The command (``"ground fit"``, ``"offset fit"``, ...).
    path : str
        The output file, for the header line.
    """
    lines = [f"{path}: {kind}" if path else kind]
    if not isinstance(doc, dict):
        return lines[0]
    if kind == "ground fit":
        for r, tab in (doc.get("ranges") or {}).items():
            if not isinstance(tab, dict):
                continue
            from fluxcal.calibration.documents import sensitivity_keys

            skey, sigkey = sensitivity_keys(tab)  # the one choice of fluxcal.calibration.documents
            sens, sig = tab.get(skey), tab.get(sigkey)
            lines.append(f"  range {r}: sensitivity {_vec(sens, sig, 'nT/digit')}; residual rms "
                         f"{_pm(tab.get('residual_rms_digits'), None, '.3g')} digits; "
                         f"{'in' if tab.get('used_in_average') else 'not in'} the average; {tab.get('status', '')}")
            if tab.get("message") and tab.get("status") not in (None, "ok", "converged"):
                lines.append(f"    {tab['message']}")
        avg = doc.get("average") or {}
        if isinstance(avg, dict) and avg.get("sensor_angles_deg"):
            angles = _vec(avg["sensor_angles_deg"], avg.get("sensor_angles_sigma_deg"), "deg")
            lines.append(f"  average sensor angles: {angles}")
    elif kind in ("offset fit", "offset inflight"):
        for r, tab in (doc.get("ranges") or {}).items():
            if not isinstance(tab, dict):
                continue
            extra = ""
            if isinstance(tab.get("temperature_slope_nT_per_C"), dict) and any(
                    (tab.get("temperature_dependence_significant") or {}).values()):
                extra = f"; slopes {_vec(tab['temperature_slope_nT_per_C'], tab.get('temperature_slope_sigma'))} nT/C"
            c = tab.get("condition_number")
            cond = f"; condition {c:.3g}" if isinstance(c, float) else ""
            off = _vec(tab.get("offset_nT"), tab.get("offset_sigma_nT"), "nT")
            lines.append(f"  range {r}: offset {off}{extra}{cond}")
        if kind == "offset inflight":
            lines.append(f"  intervals used {doc.get('intervals_used')} of {doc.get('intervals_total')}; "
                         f"Birge ratio {_pm(doc.get('birge_ratio'), None, '.3g')}; valid [{doc.get('valid_from')}, "
                         f"{doc.get('valid_to')})")
    elif kind == "offset temperature":
        lines.append(f"  range {doc.get('range')}, reference {_pm(doc.get('reference_C'), None, '.4g')} C: "
                     f"diagnosis {doc.get('diagnosis')}")
        slope, sig = doc.get("sensitivity_rel_slope_per_C"), doc.get("sensitivity_rel_slope_sigma")
        signif = doc.get("sensitivity_slope_significant") if isinstance(doc.get("sensitivity_slope_significant"),
                                                                         dict) else {}
        if isinstance(slope, dict):
            sig = sig if isinstance(sig, dict) else {}
            cells = [f"{k} {_pm(v, sig.get(k))}{' (significant)' if signif.get(k) else ''}" for k, v in slope.items()]
            lines.append(f"  relative sensitivity slope: {', '.join(cells)} /C")
        for name, key, unit in (("intensity", "intensity_change_max_percent", "%"),
                                ("direction", "direction_change_max_deg", "deg")):
            test = doc.get(f"{name}_test") if isinstance(doc.get(f"{name}_test"), dict) else {}
            if doc.get(key) is not None:
                lines.append(f"  {name} change up to {_pm(doc.get(key), None, '.3g')} {unit} "
                             f"(p = {_pm(test.get('p_value'), None, '.2g')})")
    elif kind == "inflight fit":
        sig = doc.get("sigma") or {}
        angles = ", ".join(f"{k} {_pm(doc.get(k), sig.get(k))}" for k in ("alpha_deg", "beta_deg", "gamma_deg"))
        pos = ", ".join(f"{k} {_pm(doc.get(k), sig.get(k))}" for k in ("dx_m", "dy_m", "dz_m") if k in doc)
        lines.append(f"  alignment deviation: {angles}" + (f"; position {pos}" if pos else ""))
        lines.append(f"  {doc.get('n_events')} event(s), chi2_reduced {_pm(doc.get('chi2_reduced'), None, '.3g')}, "
                     f"condition {_pm(doc.get('condition_number'), None, '.3g')}, converged {doc.get('converged')}")
    elif kind == "scalar fit":
        sig = doc.get("sigma") or {}
        for k, v in (doc.get("parameters") or {}).items():
            lines.append(f"  {k} {_pm(v, sig.get(k))}")
        lines.append(f"  condition {_pm(doc.get('condition_number'), None, '.3g')}; residual std "
                     f"{_pm(doc.get('residual_std_nT_before'), None, '.3g')} -> "
                     f"{_pm(doc.get('residual_std_nT_after'), None, '.3g')} nT")
        und = doc.get("undetermined") or []
        if und:
            lines.append(f"  warning: {len(und)} undetermined combination(s), held at their prior values")
    elif kind == "coil fit":
        coeffs = doc.get("coefficients") or []
        sig = doc.get("coefficients_sigma") or []
        lines.append(f"  degree {max((int(c[0]) for c in coeffs), default=0)}, {len(coeffs)} (n, m) terms, "
                     f"reference radius {doc.get('reference_radius_m')} m, current {doc.get('current_A')} A")
        for c, s in list(zip(coeffs, sig or [[None] * 4] * len(coeffs), strict=False))[:3]:
            g, h = _pm(c[2], s[2] if s else None), _pm(c[3], s[3] if s else None)
            lines.append(f"  g({c[0]},{c[1]}) {g} nT, h {h} nT")
    status, message = doc.get("status"), doc.get("message")
    if status not in (None, "ok", "converged") and message:
        lines.append(f"  status {status}: {' '.join(str(message).split())}")
    return "\n".join(lines)


def summarize_file(path: str | os.PathLike[str], kind: str) -> str:
    """:func:`summarize_document` of an output file (JSON, or TOML for coil models)."""
    p = Path(path)
    if p.suffix.lower() == ".toml":
        from fluxcal.io.tomlio import load_toml

        doc = load_toml(p)
    else:
        from fluxcal.io.limits import load_json

        doc = load_json(p)
    return summarize_document(doc, kind, str(p))
