"""Figures of the in-flight alignment (section 3.3; eqs. 17-27).

Figure functions return matplotlib Figures (Agg, never shown) drawn from an ALIGNMENT.json
document or from the results of :mod:`fluxcal.experiments.inflight`, which computes the error
budget, the noise assumptions and the capability run.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fluxcal._optional import require
from fluxcal.report.timeaxis import format_utc_axis, utc_times

__all__ = ["figure_alignment_series", "figure_error_vs_events"]


def _figure(**kw: Any) -> Any:
    matplotlib = require("matplotlib", "the report's figures")
    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    return Figure(**kw)


def figure_alignment_series(doc: dict[str, Any], truth: dict[str, Any] | None = None) -> Any:
    """Per-event α, β, γ with 1σ bars, the smoothed trend and (optionally) the simulated truth.

    Parameters
    ----------
    doc : dict
        An ALIGNMENT.json document (``series`` and ``trend``).
    truth : dict, optional
        ``{"time_s": [...], "alpha_deg": [...], ...}`` (the simulator's truth).
    """
    fig = _figure(figsize=(9, 7), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    ser = doc["series"]
    t = utc_times(ser)
    for ax, k in zip(axes, ("alpha_deg", "beta_deg", "gamma_deg")):
        y = np.array([s[k] for s in ser])
        e = np.array([s["sigma"].get(k, np.nan) for s in ser])
        ax.errorbar(t, y, yerr=e, fmt="o", ms=3, lw=0.8, color="0.4", label="each event (1 sigma)")
        if "trend" in doc:
            pts = doc["trend"]["points"]
            tt = utc_times(pts)
            ty = np.array([p[k] for p in pts])
            ts = np.array([p["sigma"][k] for p in pts])
            ax.plot(tt, ty, color="C0", lw=2, label="trend")
            ax.fill_between(tt, ty - ts, ty + ts, color="C0", alpha=0.2)
        if truth is not None:
            ax.plot(utc_times(ser, np.asarray(truth["time_s"], float)), truth[k], color="C3", lw=1.2, ls="--",
                    label="truth")
        if k in doc:
            ax.axhline(doc[k], color="k", lw=0.8, ls=":", label="joint estimate")
        ax.set_ylabel(k.replace("_deg", " (deg)").replace("alpha", "Δα").replace("beta", "Δβ").replace(
            "gamma", "Δγ"))
    axes[0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    format_utc_axis(axes[-1])
    fig.suptitle("SAM-C in-flight alignment: deviation from the nominal attitude")
    return fig


def figure_error_vs_events(n: list[int], achieved: dict[str, list[float]], predicted: dict[str, list[float]]) -> Any:
    """Achieved (Monte Carlo) and predicted errors of joint fits against the number of events."""
    fig = _figure(figsize=(6, 4))
    ax = fig.subplots()
    for i, k in enumerate(achieved):
        ax.loglog(n, achieved[k], "o", color=f"C{i}", label=f"{k} achieved")
        ax.loglog(n, predicted[k], "-", color=f"C{i}", label=f"{k} predicted")
    ax.axhline(0.1, color="k", ls=":", lw=0.8)
    ax.set_xlabel("events in the joint fit")
    ax.set_ylabel("error (deg)")
    ax.legend(fontsize=7)
    ax.set_title("error falls as 1/sqrt(N)")
    return fig


def figure_alignment_residuals(doc: dict[str, Any]) -> Any:
    """Per-event residual of the joint fit, observed minus modelled coil field per ampere (nT/A), against UTC.

    One panel per coil; the components are the sensor-mirror frame's x, y, z.
    """
    ev = [e for e in doc.get("events", []) if "joint_residual_nT_per_A" in e]
    coils = sorted({c for e in ev for c in e["joint_residual_nT_per_A"]})
    fig = _figure(figsize=(9, 2.4 * max(len(coils), 1) + 0.8), layout="constrained")
    axes = np.atleast_1d(fig.subplots(max(len(coils), 1), 1, sharex=True))
    t = utc_times(ev)
    for ax, c in zip(axes, coils, strict=False):
        r = np.array([e["joint_residual_nT_per_A"].get(c, [np.nan] * 3) for e in ev], float)
        for i, a in enumerate("xyz"):
            ax.plot(t, r[:, i], "o-", ms=3, lw=0.6, color=f"C{i}", label=f"{a}")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel(f"coil {c} (nT/A)")
    axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    format_utc_axis(axes[-1])
    fig.suptitle("Joint-fit residual per event (observed − modelled coil field per ampere)")
    return fig
