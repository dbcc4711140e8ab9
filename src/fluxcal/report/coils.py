"""Figures of the coil field models (section 3.2; Figs. 8-9 and the fit residuals).

Figure functions return matplotlib Figures (Agg, never shown) drawn from result objects; the
computations (eqs. 8, 9, 19 against the paper, the truncation study, the capability run) are in
:mod:`fluxcal.experiments.coils`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fluxcal._optional import require
from fluxcal.coils import load_coil_model

__all__ = [
    "figure_field_map",
    "figure_fit_residuals",
    "figure_truncation",
]

#: Centre of the Fig. 9 maps: the nominal MGF-S position of the seed paper, spacecraft frame (m).
NOMINAL = (11.724, 0.0, 0.0)


def _figure(**kw: Any) -> Any:
    matplotlib = require("matplotlib", "the report's figures")
    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    return Figure(**kw)


def figure_truncation(rows: list[dict[str, Any]], key: str = "rms_misfit_percent") -> Any:
    """Fig. 8: misfit of intensity against truncation degree at magnetometers 1-4.

    Open circles, crosses, triangles and squares are magnetometers 1, 2, 3 and 4 as in the paper.
    """
    fig = _figure(figsize=(7.2, 4.0), layout="constrained")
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
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    return fig


def figure_field_map(model: Any = "selene-samc-a", half_width_m: float = 1.0, n: int = 61,
                     current: float | None = None, centre_m: tuple[float, float, float] = NOMINAL) -> Any:
    """Fig. 9: SAM-C field components around the nominal magnetometer position.

    Two rows (the x-y plane at z = 0 and the x-z plane at y = 0, centred on (11.724, 0, 0) m),
    three columns (Bx, By, Bz), filled contours in nT at the model's current (2 A).
    ``model`` is a :class:`~fluxcal.coils.CoilModel`, a built-in name or a model file.
    """
    m = load_coil_model(model)
    x0 = np.array(centre_m, float)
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


def figure_fit_residuals(residuals_nT: np.ndarray, cmap: Any, degree: int, noise_sigma_nT: float,
                         title: str = "") -> Any:
    """Residuals of a map fit against turntable angle, one line per magnetometer (nT).

    Parameters
    ----------
    residuals_nT : ndarray, shape (N, 3)
        Observed minus fitted field of every map sample, lab frame (nT).
    cmap : fluxcal.coils.turntable.CoilMap
        The map that was fitted (magnetometer labels, turntable angles, currents).
    degree : int
        Truncation degree of the fit.
    noise_sigma_nT : float
        The fit's noise sigma per component (drawn as a dotted line at its 3-D expectation).
    """
    fig = _figure(figsize=(8.0, 3.8), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    res = np.linalg.norm(residuals_nT, axis=1)
    for lab in cmap.positions:
        sel = (cmap.magnetometer == lab) & (cmap.current_A > 0)
        ax.plot(cmap.turntable_deg[sel], res[sel], marker=".", linewidth=0.6, label=f"magnetometer {lab}")
    ax.axhline(noise_sigma_nT * np.sqrt(3.0), color="k", ls=":", lw=0.8, label="noise σ·√3")
    ax.set_xlabel("turntable angle (deg)")
    ax.set_ylabel("|residual| (nT)")
    ax.set_title(title or f"Degree-{degree} fit residuals (noise σ {noise_sigma_nT:.3g} nT per component)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    ax.grid(True, alpha=0.3)
    return fig
