"""Figures and tables of the coil field models (section 3.2; eqs. 8-9, 19; Figs. 8-9).

Figure functions return matplotlib Figures (Agg, never shown); table functions return row
dicts "ours vs paper".  :func:`coil_capability` runs the capability end to end (simulated
Fig. 7 maps, fits, truncation study, figures, summary) for the demo and the report.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "PAPER",
    "coil_capability",
    "figure_field_map",
    "figure_fit_residuals",
    "figure_truncation",
    "nominal_field_rows",
    "truncation_rows",
]

#: Printed values of the seed paper (eqs. 8, 9, 19), +2 A, at (11.724, 0, 0) m.
PAPER = {
    "selene-samc-a": {"B": (-1.79, 0.00, -1.27), "F": 2.19,
                      "Q": ((4.569e-1, -9.909e-4, 3.248e-1), (-9.909e-4, -2.280e-1, -1.977e-4),
                            (3.248e-1, -1.977e-4, -2.288e-1))},
    "selene-samc-b": {"B": (1.83, 0.03, -1.31), "F": 2.33},
}
NOMINAL = (11.724, 0.0, 0.0)


def _figure(**kw: Any) -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    return Figure(**kw)


def nominal_field_rows() -> list[dict[str, Any]]:
    """Eqs. (8), (9) and (19) from Table 9 against the printed values.

    Returns
    -------
    list of dict
        ``quantity, unit, paper, ours, difference, agrees`` (to the printed digits) and ``note``.
    """
    from fluxcal.coils import CoilModel

    rows: list[dict[str, Any]] = []
    for name, eq in (("selene-samc-a", "8"), ("selene-samc-b", "9")):
        m = CoilModel.builtin(name)
        b, g = m.field_and_gradient(np.array(NOMINAL))
        pub = PAPER[name]
        for i, comp in enumerate("xyz"):
            agrees = round(float(b[i]), 2) == pub["B"][i]
            note = "" if agrees else "follows with g_2^0 = +4.2798 (Table 9: -4.2798)"
            rows.append({"quantity": f"eq. ({eq}) B{comp}, {name}", "unit": "nT", "paper": pub["B"][i],
                         "ours": float(b[i]), "difference": float(b[i]) - pub["B"][i], "agrees": agrees,
                         "note": note})
        F = float(np.linalg.norm(b))
        agrees = round(F, 2) == pub["F"]
        f_printed = float(np.linalg.norm(pub["B"]))
        note = "" if agrees else (f"the printed components give F = {f_printed:.2f}" +
                                  (" (printed F is a misprint)" if round(f_printed, 2) != pub["F"] else
                                   "; consistent with g_2^0 = +4.2798"))
        rows.append({"quantity": f"eq. ({eq}) F, {name}", "unit": "nT", "paper": pub["F"], "ours": F,
                     "difference": F - pub["F"], "agrees": agrees, "note": note})
        if "Q" in pub:
            for i in range(3):
                for j in range(3):
                    p = pub["Q"][i][j]
                    ok = f"{g[i, j]:.3e}" == f"{p:.3e}"
                    rows.append({"quantity": f"eq. (19) dB{'xyz'[i]}/d{'xyz'[j]}, {name}", "unit": "nT/m",
                                 "paper": p, "ours": float(g[i, j]), "difference": float(g[i, j]) - p,
                                 "agrees": ok, "note": "" if ok else "follows with g_2^0 = +4.2798"})
    return rows


def truncation_rows(seed: int = 0, max_degree: int = 8, truth: str = "loops-a",
                    noise_nT: float = 0.05) -> list[dict[str, Any]]:
    """The truncation study of Fig. 8 on a simulated Fig. 7 map (physical loops as truth)."""
    from fluxcal.coils.fit import truncation_study
    from fluxcal.simulate.coilmap import simulate_coil_map

    sim = simulate_coil_map(truth, seed=seed, noise_nT=noise_nT)
    return truncation_study(sim.map, range(1, max_degree + 1), truth=sim.truth)


def figure_truncation(rows: list[dict[str, Any]], key: str = "rms_misfit_percent") -> Any:
    """Fig. 8: misfit of intensity against truncation degree at magnetometers 1-4.

    Open circles, crosses, triangles and squares are magnetometers 1, 2, 3 and 4 as in the paper.
    """
    fig = _figure(figsize=(5.6, 4.0))
    ax = fig.add_subplot(1, 1, 1)
    markers = {"1": ("o", "none"), "2": ("x", None), "3": ("^", "none"), "4": ("s", "none")}
    for mag, (mk, face) in markers.items():
        sel = [r for r in rows if r["magnetometer"] == mag and r.get(key) is not None]
        if not sel:
            continue
        kw: dict[str, Any] = {"marker": mk, "linestyle": "-", "linewidth": 0.8, "label": f"magnetometer {mag}"}
        if face == "none":
            kw["markerfacecolor"] = "none"
        ax.plot([r["degree"] for r in sel], [r[key] for r in sel], **kw)
    ax.axhline(3.0, color="0.5", linestyle=":", linewidth=1)
    degs = [r["degree"] for r in rows]
    if degs:
        ax.text(max(degs), 3.3, "3 % (paper's degree-4 accuracy)", color="0.4", fontsize=8, ha="right",
                va="bottom")
    ax.set_yscale("log")
    ax.set_xlabel("truncation degree N of eq. (7)")
    ax.set_ylabel("misfit of |B| (%)" + (" vs truth" if "truth" in key else " vs observed"))
    ax.set_title("Truncation study (cf. Fig. 8), simulated map")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def figure_field_map(model: str = "selene-samc-a", half_width_m: float = 1.0, n: int = 61,
                     current: float | None = None) -> Any:
    """Fig. 9: SAM-C field components around the nominal magnetometer position.

    Two rows (the x-y plane at z = 0 and the x-z plane at y = 0, centred on (11.724, 0, 0) m),
    three columns (Bx, By, Bz), filled contours in nT at the model's current (2 A).
    """
    from fluxcal.coils import load_coil_model

    m = load_coil_model(model)
    x0 = np.array(NOMINAL)
    u = np.linspace(-half_width_m, half_width_m, n)
    U, W = np.meshgrid(u, u)
    fig = _figure(figsize=(11.0, 6.6), layout="constrained")
    for row, (plane, j) in enumerate((("y", 1), ("z", 2))):
        pts = np.zeros((n, n, 3)) + x0
        pts[..., 0] += U
        pts[..., j] += W
        B = m.field(pts, current=current)
        for c in range(3):
            ax = fig.add_subplot(2, 3, 3 * row + c + 1)
            cs = ax.contourf(x0[0] + U, W, B[..., c], levels=21, cmap="RdBu_r")
            ax.contour(x0[0] + U, W, B[..., c], levels=cs.levels[::4], colors="k", linewidths=0.4)
            ax.plot([x0[0]], [0.0], marker="+", color="k", markersize=10)
            ax.set_xlabel("x (m)")
            ax.set_ylabel(f"{plane} (m)")
            ax.set_title(f"B{'xyz'[c]} (nT), {'z' if plane == 'y' else 'y'} = 0")
            ax.set_aspect("equal")
            fig.colorbar(cs, ax=ax, shrink=0.8)
    cur = m.current_A if current is None else current
    fig.suptitle(f"{m.name}: field around the nominal MGF-S position at {cur:g} A (cf. Fig. 9)")
    return fig


def figure_fit_residuals(fit: Any, cmap: Any) -> Any:
    """Residuals of a map fit against turntable angle, one line per magnetometer (nT)."""
    fig = _figure(figsize=(7.0, 3.8))
    ax = fig.add_subplot(1, 1, 1)
    res = np.linalg.norm(fit.residuals_nT, axis=1)
    for lab in cmap.positions:
        sel = (cmap.magnetometer == lab) & (cmap.current_A > 0)
        ax.plot(cmap.turntable_deg[sel], res[sel], marker=".", linewidth=0.6, label=lab)
    ax.set_xlabel("turntable angle (deg)")
    ax.set_ylabel("|residual| (nT)")
    ax.set_title(f"Degree-{fit.degree} fit residuals (noise sigma {fit.noise_sigma_nT:.3f} nT)")
    ax.legend(fontsize=6, ncol=6)
    ax.grid(True, alpha=0.3)
    return fig


def coil_capability(out_dir: str | os.PathLike[str], seed: int = 0, max_degree: int = 8) -> dict[str, Any]:
    """Run the coil capability end to end and write its outputs to ``out_dir``.

    Simulates the Fig. 7 map with the Table 9 SAM-C(A) coefficients as truth and fits it at
    degree 4 (writing ``samc-a-fit.toml`` with sigmas), simulates the map of a physical coil
    (Biot–Savart loops) for the truncation study (Fig. 8), draws Fig. 9, and writes
    ``coils-summary.json`` with the eqs. (8)/(9)/(19) comparison.

    Returns
    -------
    dict
        The summary (also written), with the paths of the files written.
    """
    from fluxcal import __version__
    from fluxcal.coils.fit import fit_coil_model
    from fluxcal.io import write_json
    from fluxcal.simulate.coilmap import simulate_coil_map

    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    sim = simulate_coil_map("selene-samc-a", seed=seed)
    sim.write(d / "coilmap-table9")
    fit = fit_coil_model(sim.map, 4, name="samc-a-fit")
    fit.model.to_toml(d / "samc-a-fit.toml")
    q = sim.truth.parameters()
    z = (fit.estimates - q) / fit.sigma
    trows = truncation_rows(seed=seed, max_degree=max_degree)
    files = {}
    for name, fig in (("coils-fig8-truncation", figure_truncation(trows)),
                      ("coils-fig8-truncation-vs-truth", figure_truncation(trows, "rms_truth_misfit_percent")),
                      ("coils-fig9-field-map", figure_field_map()),
                      ("coils-fit-residuals", figure_fit_residuals(fit, sim.map))):
        p = d / f"{name}.png"
        fig.savefig(p, dpi=110, bbox_inches="tight")
        files[name] = str(p)
    summary = {"instrument": "selene-lmag", "fluxcal_version": __version__,
               "nominal_field": nominal_field_rows(),
               "fit_back": {"degree": 4, "max_abs_z": float(np.abs(z).max()), "within_3_sigma": bool(np.all(
                   np.abs(z) < 3)), **fit.summary()},
               "truncation": trows, "files": {**files, "model": str(d / "samc-a-fit.toml")}}
    write_json(d / "coils-summary.json", summary)
    return summary
