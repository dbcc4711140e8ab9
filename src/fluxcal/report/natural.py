"""Figures and tables of natural-field calibration (in-flight offsets, scalar calibration).

Every figure function returns a matplotlib Figure (Agg backend, never shown); table functions
return lists of row dicts (the Monte Carlo of in-flight offset accuracy is
:func:`fluxcal.experiments.natural.accuracy_table`).  The seed paper has no natural-field
calibration, so the "paper" column of the rows says so; the SELENE team's in-flight practice
is cited instead.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fluxcal._optional import require

__all__ = [
    "figure_accuracy",
    "figure_offset_intervals",
    "figure_scalar_residuals",
    "format_accuracy_markdown",
    "scalar_rows",
]


def _figure(**kw: Any) -> Any:
    matplotlib = require("matplotlib", "the report's figures")
    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    return Figure(**kw)


def format_accuracy_markdown(rows: list[dict[str, Any]]) -> str:
    """The accuracy table as Markdown."""
    head = ("| method | δ|B|/B | interval (s) | intervals used | rms error (nT) | mean σ (nT) | z std | "
            "within 3σ | hours for 0.1 nT |\n|---|---|---|---|---|---|---|---|---|\n")
    body = "".join(
        f"| {r['method']} | {r['compressibility']:g} | {r['interval_s']:g} | {r['intervals_used']:.1f} | "
        f"{r['rms_error_nT']:.4f} | {r['mean_sigma_nT']:.4f} | {r['z_std']:.2f} | {r['within_3sigma']:.2f} | "
        f"{r['hours_for_0.1nT']:.2g} |\n" for r in rows)
    return head + body


def figure_accuracy(rows: list[dict[str, Any]]) -> Any:
    """RMS offset error against interval length, one line per method and compressibility."""
    fig = _figure(figsize=(6.5, 4.0))
    ax = fig.add_subplot(1, 1, 1)
    keys = sorted({(r["method"], r["compressibility"]) for r in rows})
    for m, c in keys:
        sel = sorted((r for r in rows if r["method"] == m and r["compressibility"] == c),
                     key=lambda r: r["interval_s"])
        ax.loglog([r["interval_s"] for r in sel], [r["rms_error_nT"] for r in sel],
                  "o-" if m == "belcher" else "s--", label=f"{m}, δ|B|/B = {c:g}")
    ax.axhline(0.1, color="k", lw=0.8, ls=":")
    ax.set_xlabel("interval length (s)")
    ax.set_ylabel("rms offset error (nT)")
    ax.set_title("In-flight offsets from simulated solar wind")
    ax.legend(fontsize=7)
    return fig


def figure_offset_intervals(result: Any, truth: np.ndarray | None = None) -> Any:
    """Per-interval offset estimates (used, rejected) with the combined value and its ±3σ band.

    Parameters
    ----------
    result : fluxcal.natural.davis_smith.OffsetResult
    truth : ndarray, shape (3,), optional
    """
    fig = _figure(figsize=(7.0, 6.0))
    used = set(result.used)
    for k, axis in enumerate("xyz"):
        ax = fig.add_subplot(3, 1, k + 1)
        for i, e in enumerate(result.intervals):
            if not np.isfinite(e.offset_nT[k]):
                continue
            t = 0.5 * (e.start_s + e.stop_s) / 3600.0
            ok = i in used
            ax.errorbar(t, e.offset_nT[k], yerr=np.sqrt(abs(e.covariance[k, k])), fmt="o" if ok else "x",
                        color="C0" if ok else "C3", ms=3, lw=0.8)
        o, s = result.offset_nT[k], result.sigma_nT[k]
        ax.axhspan(o - 3 * s, o + 3 * s, color="C1", alpha=0.3)
        ax.axhline(o, color="C1")
        if truth is not None:
            ax.axhline(truth[k], color="k", ls="--", lw=0.8)
        ax.set_ylabel(f"O_{axis} (nT)")
    ax.set_xlabel("time (h)")
    fig.suptitle(f"{result.method}: {result.intervals_used} of {len(result.intervals)} intervals used")
    return fig


def figure_scalar_residuals(time: np.ndarray, before: np.ndarray, after: np.ndarray, title: str = "") -> Any:
    """``|B| − F`` before and after the scalar calibration."""
    fig = _figure(figsize=(7.0, 4.0))
    ax = fig.add_subplot(2, 1, 1)
    ax.plot(time, before, lw=0.5)
    ax.set_ylabel("before (nT)")
    ax.set_title(title or "|B| − F")
    ax = fig.add_subplot(2, 1, 2)
    ax.plot(time, after, lw=0.5, color="C2")
    ax.set_ylabel("after (nT)")
    return fig


def scalar_rows(result: Any) -> list[dict[str, Any]]:
    """One row per parameter: estimate, sigma, whether it is determined (sigma ≤ tolerance)."""
    rows = []
    unit = {"scale": result.f_mean_nT, "offse": 1.0, "nonor": np.deg2rad(1.0) * result.f_mean_nT}
    for n, v, s in zip(result.parameter_names, result.parameters, result.sigma, strict=True):
        rows.append({"parameter": n, "ours": float(v), "sigma": float(s),
                     "sigma_nT_equivalent": float(s * unit[n[:5]]),
                     "held": n not in result.free,
                     "paper": "not in the seed paper (Olsen et al. 2003 model)"})
    return rows
