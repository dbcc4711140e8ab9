"""Report tables built from the contract's result files, set beside the paper's printed values.

Every function takes the parsed result (the JSON/TOML of ``../CONTRACT.md``) and returns
:class:`~fluxcal.report.html.Table` objects; differences are ours minus the paper's.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fluxcal.paper import paper_tables
from fluxcal.profile import AXES, COIL_ANGLE_KEYS, SENSOR_ANGLE_KEYS
from fluxcal.report.html import Table

__all__ = ["angle_tables", "interaxis_table", "sensitivity_table", "offset_table", "gauss_table", "alignment_table"]


def _fmt_sig(v: float, s: float | None, digits: int = 3) -> str:
    if s is None or not np.isfinite(s):
        return f"{v:.{digits}f}"
    return f"{v:.{digits}f} ± {s:.{digits}f}"


def angle_tables(result: dict[str, Any]) -> list[Table]:
    """Tables 3 and 4: sensor-mirror and coil-mirror angles per range and their average (deg)."""
    pt = paper_tables()
    out = []
    for key, sig_key, names, ptab, title in (
        ("sensor_angles_deg", "sensor_angles_sigma_deg", SENSOR_ANGLE_KEYS, pt["table3_sensor_angles_deg"],
         "Table 3: sensor-mirror angles (deg), ours ± 1σ, and the paper's"),
        ("coil_angles_deg", "coil_angles_sigma_deg", COIL_ANGLE_KEYS, pt["table4_coil_angles_deg"],
         "Table 4: coil-mirror angles (deg), ours ± 1σ, and the paper's"),
    ):
        rows: list[list[Any]] = []
        for r, v in sorted(result.get("ranges", {}).items()):
            used = v.get("used_in_average")
            rows.append([f"range-{r} (ours{'' if used else ', not averaged'})",
                         *[_fmt_sig(v[key][n], v.get(sig_key, {}).get(n)) for n in names]])
            printed = ptab.get(f"range{r}")
            if printed is not None:
                rows.append([f"range-{r} (paper)", *[f"{x:.3f}" for x in printed]])
        avg = result.get("average", {})
        if key in avg:
            used = ",".join(str(u) for u in avg.get("ranges_used", []))
            rows.append([f"average of {used} (ours)",
                         *[_fmt_sig(avg[key][n], avg.get(sig_key, {}).get(n)) for n in names]])
            rows.append(["average of 1,2,3 (paper)", *[f"{x:.3f}" for x in ptab["average_1_2_3"]]])
        out.append(Table(title, ["", *names], rows))
    return out


def interaxis_table(result: dict[str, Any]) -> Table:
    """Table 5: angles between the axes (deg), ours and the paper's."""
    p = paper_tables()["table5_interaxis_deg"]
    rows = []
    for part, label in (("sensor", "MGF-S"), ("coil", "Coil")):
        ours = result.get("interaxis_deg", {}).get(part, {})
        for c, printed in zip(("xy", "yz", "zx"), p[part]):
            val = ours.get(c)
            rows.append([f"{label} {c.upper()}", val, printed, None if val is None else val - printed])
    return Table("Table 5: angles between the axes (deg)", ["axes", "ours", "paper", "ours − paper"], rows,
                 fmt="{:.3f}")


def sensitivity_table(result: dict[str, Any]) -> Table:
    """Table 6: sensitivities (nT/digit) per range and axis, ours ± 1σ and the paper's."""
    p = paper_tables()["table6_sensitivity_nT_per_digit"]
    rows = []
    for r, v in sorted(result.get("ranges", {}).items()):
        printed = p.get(f"range{r}")
        for i, a in enumerate(AXES):
            val = v["sensitivity_nT_per_digit"][a]
            sig = v.get("sensitivity_sigma", {}).get(a)
            pv = printed[i] if printed else [None, None]
            rows.append([f"range-{r} A{a.upper()}", val, sig, pv[0], pv[1],
                         None if pv[0] is None else (val - pv[0]) / pv[0]])
    return Table("Table 6: sensitivity (nT/digit)", ["", "ours", "ours σ", "paper", "paper ±", "relative diff"],
                 rows, fmt="{:.6g}")


def offset_table(offsets: dict[str, Any]) -> Table:
    """Table 7: zero offsets (nT), ours ± 1σ and the paper's."""
    p = paper_tables()["table7_offset_nT"]
    rows = []
    for r, v in sorted(offsets.get("ranges", {}).items()):
        printed = p.get(f"range{r}")
        for i, a in enumerate(AXES):
            val = v["offset_nT"][a]
            rows.append([f"range-{r} {a}", val, v.get("offset_sigma_nT", {}).get(a),
                         None if printed is None else printed[i],
                         None if printed is None else val - printed[i],
                         v.get("temperature_slope_nT_per_C", {}).get(a),
                         v.get("temperature_dependence_significant", {}).get(a)])
    return Table("Table 7: zero offsets (nT)", ["", "ours", "ours σ", "paper", "ours − paper", "slope (nT/°C)",
                                                 "T-dependence significant"], rows, fmt="{:.3f}")


def gauss_table(model: dict[str, Any], coil: str) -> Table:
    """Table 9: Gauss coefficients (nT at the model's current), ours ± 1σ and the paper's."""
    key = {"A": "samc_a", "B": "samc_b"}[coil]
    printed = {(int(n), int(m)): (g, h) for n, m, g, h in paper_tables()["table9_gauss_coefficients_nT"][key]}
    sig = {(int(n), int(m)): (sg, sh) for n, m, sg, sh in model.get("coefficients_sigma", [])}
    scale = 2.0 / float(model.get("current_A", 2.0))
    rows = []
    for n, m, g, h in model["coefficients"]:
        nm = (int(n), int(m))
        pg, ph = printed.get(nm, (None, None))
        sg, sh = sig.get(nm, (None, None))
        g2, h2 = g * scale, h * scale
        rows.append([f"({nm[0]},{nm[1]})", g2, None if sg is None else sg * scale, pg,
                     None if pg is None else g2 - pg,
                     h2 if nm[1] else None, None if (sh is None or not nm[1]) else sh * scale,
                     ph if nm[1] else None, None if (ph is None or not nm[1]) else h2 - ph])
    return Table(f"Table 9: Gauss coefficients of SAM-C({coil}) at +2 A (nT), a = {model['reference_radius_m']} m",
                 ["(n,m)", "g ours", "σ", "g paper", "diff", "h ours", "σ", "h paper", "diff"], rows, fmt="{:.4f}")


def alignment_table(alignment: dict[str, Any], truth: dict[str, float] | None = None) -> Table:
    """The joint in-flight alignment estimate (deviations from nominal) with 1σ and, if known, the truth."""
    keys = [k for k in ("alpha_deg", "beta_deg", "gamma_deg", "dx_m", "dy_m", "dz_m") if k in alignment]
    rows = []
    for k in keys:
        t = None if truth is None else truth.get(k)
        v = alignment[k]
        s = alignment.get("sigma", {}).get(k)
        rows.append([k, v, s, t, None if t is None else (v - t) / s if s else None])
    return Table(f"Joint in-flight alignment from {len(alignment.get('events', []))} events "
                 f"(χ²/ν = {alignment.get('chi2_reduced', float('nan')):.3g})",
                 ["parameter", "estimate", "σ", "truth", "(est − truth)/σ"], rows, fmt="{:.4g}")
