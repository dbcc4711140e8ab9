"""Report tables built from the contract's result files, set beside the paper's printed values.

Every function takes a parsed result (a contract document of ``docs/contract.md``, or a
:class:`~fluxcal.coils.CoilModel`) and returns :class:`~fluxcal.report.html.Table` objects;
differences are ours minus the paper's. Uncertainties are printed to two significant digits
and the value to the same decimal (:func:`~fluxcal.report.numbers.value_sigma`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from fluxcal.paper import paper_tables
from fluxcal.profile import AXES, COIL_ANGLE_KEYS, SENSOR_ANGLE_KEYS
from fluxcal.report.html import Table
from fluxcal.report.numbers import number, value_sigma

if TYPE_CHECKING:
    from fluxcal.coils.model import CoilModel

__all__ = ["PARAMETER_LABELS", "alignment_table", "angle_tables", "gauss_table", "interaxis_table", "offset_table",
           "sensitivity_table"]

#: Human labels of the alignment parameters of ALIGNMENT.json.
PARAMETER_LABELS = {"alpha_deg": "Δα (deg)", "beta_deg": "Δβ (deg)", "gamma_deg": "Δγ (deg)", "dx_m": "Δx (m)",
                    "dy_m": "Δy (m)", "dz_m": "Δz (m)"}

_ANGLE_LABELS = {"phi": "φ", "theta": "θ", "varphi": "ϕ", "lambda": "λ"}


def _angle_label(key: str) -> str:
    sym, axis = key.split("_")
    return f"{_ANGLE_LABELS.get(sym, sym)}{axis}"


def _fmt_sig(v: float, s: float | None) -> str:
    return value_sigma(v, s)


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
        out.append(Table(title, ["", *[_angle_label(n) for n in names]], rows))
    return out


def interaxis_table(result: dict[str, Any]) -> Table:
    """Table 5: angles between the axes (deg), ours and the paper's."""
    p = paper_tables()["table5_interaxis_deg"]
    rows = []
    for part, label in (("sensor", "MGF-S"), ("coil", "Coil")):
        ours = result.get("interaxis_deg", {}).get(part, {})
        sig = result.get("interaxis_sigma_deg", {}).get(part, {})
        for c, printed in zip(("xy", "yz", "zx"), p[part]):
            val = ours.get(c)
            rows.append([f"{label} {c.upper()}", None if val is None else value_sigma(val, sig.get(c)), printed,
                         None if val is None else val - printed])
    return Table("Table 5: angles between the axes (deg)", ["axes", "ours ± 1σ", "paper", "ours − paper"], rows,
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
            rows.append([f"range-{r} A{a.upper()}", value_sigma(val, sig),
                         None if pv[0] is None else value_sigma(pv[0], pv[1]),
                         None if pv[0] is None else 100.0 * (val - pv[0]) / pv[0]])
    return Table("Table 6: sensitivity (nT/digit)", ["", "ours ± 1σ", "paper ± 1σ", "ours − paper (%)"],
                 rows, fmt="{:+.3f}")


def offset_table(offsets: dict[str, Any]) -> Table:
    """Table 7: zero offsets (nT), ours ± 1σ and the paper's."""
    p = paper_tables()["table7_offset_nT"]
    rows = []
    for r, v in sorted(offsets.get("ranges", {}).items()):
        printed = p.get(f"range{r}")
        for i, a in enumerate(AXES):
            val = v["offset_nT"][a]
            slope = v.get("temperature_slope_nT_per_C", {}).get(a)
            rows.append([f"range-{r} {a}", value_sigma(val, v.get("offset_sigma_nT", {}).get(a)),
                         None if printed is None else printed[i],
                         None if printed is None else val - printed[i],
                         None if slope is None else value_sigma(slope, v.get("temperature_slope_sigma", {}).get(a)),
                         v.get("temperature_dependence_significant", {}).get(a)])
    return Table("Table 7: zero offsets (nT)", ["", "ours ± 1σ", "paper", "ours − paper",
                                                 "temperature slope (nT/°C) ± 1σ", "temperature dependence "
                                                 "significant"], rows, fmt="{:+.3f}")


def gauss_table(model: CoilModel, coil: str) -> Table:
    """Table 9: Gauss coefficients (nT at +2 A), ours ± 1σ and the paper's, for SAM-C(``coil``)."""
    key = {"A": "samc_a", "B": "samc_b"}[coil]
    printed = {(int(n), int(m)): (g, h) for n, m, g, h in paper_tables()["table9_gauss_coefficients_nT"][key]}
    scale = 2.0 / float(model.current_A)
    rows = []
    for k, (n, m) in enumerate(zip(model.degrees.tolist(), model.orders.tolist(), strict=True)):
        pg, ph = printed.get((n, m), (None, None))
        g2, h2 = float(model.g[k]) * scale, float(model.h[k]) * scale
        sg = None if model.g_sigma is None else float(model.g_sigma[k]) * scale
        sh = None if model.h_sigma is None else float(model.h_sigma[k]) * scale
        rows.append([f"({n},{m})", value_sigma(g2, sg), pg, None if pg is None else g2 - pg,
                     value_sigma(h2, sh) if m else None, ph if m else None,
                     None if (ph is None or not m) else h2 - ph])
    return Table(f"Table 9: Gauss coefficients of SAM-C({coil}) at +2 A (nT), a = {model.reference_radius_m:g} m",
                 ["(n, m)", "g ours ± 1σ", "g paper", "g ours − paper", "h ours ± 1σ", "h paper",
                  "h ours − paper"], rows, fmt="{:+.4f}")


def alignment_table(alignment: dict[str, Any], truth: dict[str, float] | None = None) -> Table:
    """The joint in-flight alignment estimate (deviations from nominal) with 1σ and, if known, the truth."""
    keys = [k for k in PARAMETER_LABELS if k in alignment]
    rows = []
    for k in keys:
        t = None if truth is None else truth.get(k)
        v = alignment[k]
        s = alignment.get("sigma", {}).get(k)
        rows.append([PARAMETER_LABELS[k], value_sigma(v, s), None if t is None else number(t),
                     None if t is None else (v - t) / s if s else None])
    chi2 = alignment.get("chi2_reduced")
    dof = alignment.get("dof")
    fit = "" if chi2 is None else f", χ²/dof = {chi2:.3g}" + ("" if dof is None else f" with {dof} dof")
    header = ["parameter (deviation from nominal)", "estimate ± 1σ"] + (["truth", "(estimate − truth)/σ"]
                                                                        if truth is not None else [])
    return Table(f"Joint in-flight alignment from {len(alignment.get('events', []))} events{fit}",
                 header, [r[:len(header)] for r in rows], fmt="{:+.2f}")
