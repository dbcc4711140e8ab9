"""Figures of calibrated telemetry: the L1 overview (field, quality, sigma) and the truth comparison.

Both take an :class:`~fluxcal.pipeline.l1.L1Data` (and, for the comparison, an
:class:`~fluxcal.experiments.telemetry.EndToEndAccuracy`) and draw against UTC.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from fluxcal._optional import require
from fluxcal.pipeline.quality import BITS
from fluxcal.report.timeaxis import format_utc_axis

if TYPE_CHECKING:
    from fluxcal.experiments.telemetry import EndToEndAccuracy
    from fluxcal.pipeline.l1 import L1Data

__all__ = ["figure_l1", "figure_truth_comparison"]

_C = ("tab:blue", "tab:orange", "tab:green")


def _figure(**kw: Any) -> Any:
    matplotlib = require("matplotlib", "the report's figures")
    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    return Figure(**kw)


def _stride(n: int, points: int = 6000) -> int:
    return max(1, n // points)


def _legend_outside(ax: Any) -> None:
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def figure_l1(l1: L1Data) -> Any:
    """Three panels against UTC: B_sc (good samples), the quality bits set, and the reported σ per component."""
    fig = _figure(figsize=(10, 7.5), layout="constrained")
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True, height_ratios=(3, 1.4, 2))
    t = l1.time
    k = _stride(t.size)
    good = l1.good
    for i, c in enumerate("xyz"):
        ax1.plot(t[::k], np.where(good, l1.b_sc[:, i], np.nan)[::k], lw=0.7, color=_C[i], label=f"B{c}")
        ax3.plot(t[::k], np.where(good, l1.sigma_sc[:, i], np.nan)[::k], lw=0.8, color=_C[i], label=f"σ B{c}")
    ax1.set_ylabel("B, spacecraft frame (nT)")
    ax1.set_title("Calibrated field, quality = 0 samples")
    _legend_outside(ax1)
    names = list(BITS)
    for j, bit in enumerate(BITS.values()):
        sel = (l1.quality & bit) != 0
        if sel.any():
            ax2.plot(t[sel], np.full(int(sel.sum()), j), "|", ms=9, color="tab:red")
    ax2.set_yticks(range(len(names)), [n.lower().replace("_", " ") for n in names], fontsize=7)
    ax2.set_ylim(-0.5, len(names) - 0.5)
    ax2.set_title(f"Quality flags: {int((~good).sum()):,} of {good.size:,} samples flagged", fontsize=10)
    ax2.grid(axis="y", alpha=0.3)
    ax3.set_ylabel("reported σ (nT)")
    _legend_outside(ax3)
    format_utc_axis(ax3)
    return fig


def figure_truth_comparison(l1: L1Data, acc: EndToEndAccuracy, zoom_s: float = 1800.0) -> Any:
    """The calibrated field over the truth (a day and a zoom of ``zoom_s``), and the error's 1-min means."""
    fig = _figure(figsize=(10, 9), layout="constrained")
    ax1, ax2, ax3 = fig.subplots(3, 1)
    t, good, truth = l1.time, l1.good, acc.truth_sc
    k = _stride(t.size)
    z = t < t[0] + np.timedelta64(int(zoom_s * 1e9), "ns")
    kz = _stride(int(z.sum()), 3000)
    for ax, sel, step in ((ax1, slice(None), k), (ax2, z, kz)):
        tt = t[sel][::step]
        for i, c in enumerate("xyz"):
            ax.plot(tt, np.where(good, l1.b_sc[:, i], np.nan)[sel][::step], lw=3.0, alpha=0.45, color=_C[i],
                    label=f"B{c} calibrated")
            ax.plot(tt, truth[sel, i][::step], lw=0.8, ls="--", color="k", label="truth" if i == 0 else None)
        ax.set_ylabel("B (nT)")
        _legend_outside(ax)
        format_utc_axis(ax)
    ax1.set_title("Calibrated field (thick, coloured) and the truth (thin, dashed black), spacecraft frame")
    ax2.set_title(f"The first {zoom_s / 60:g} minutes", fontsize=10)
    rate = 1.0 / max(float(np.median(np.diff(t[: 1000]).astype(np.int64))) * 1e-9, 1e-9) if t.size > 1 else 1.0
    m = max(int(acc.average_s * rate), 1)
    e = np.where(good[:, None], l1.b_sc - truth, np.nan)
    nb = len(e) // m
    if nb:
        em = np.nanmean(e[: nb * m].reshape(nb, m, 3), axis=1)
        tm = t[: nb * m: m] + np.timedelta64(int(acc.average_s / 2 * 1e9), "ns")
        for i, c in enumerate("xyz"):
            ax3.plot(tm, em[:, i], lw=0.8, color=_C[i], label=f"B{c}")
    for y in (0.1, -0.1):
        ax3.axhline(y, color="k", ls=":", lw=0.8, label="±0.1 nT goal" if y > 0 else None)
    ax3.set_ylabel(f"error, {acc.average_s:g}-s mean (nT)")
    _legend_outside(ax3)
    format_utc_axis(ax3)
    return fig
