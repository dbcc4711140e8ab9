"""Figure of in-flight zero offsets from an OFFSETS.json of ``fluxcal offset inflight``."""

from __future__ import annotations

from typing import Any

import numpy as np

from fluxcal._optional import require
from fluxcal.report.timeaxis import format_utc_axis

__all__ = ["figure_offset_document"]


def figure_offset_document(doc: dict[str, Any]) -> Any:
    """Per-interval offsets (used: dots, rejected: crosses) against UTC, the combined value and its ±3σ band.

    ``doc`` is the OFFSETS.json document (its ``intervals`` list and its one range's offsets).
    """
    matplotlib = require("matplotlib", "the report's figures")
    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 6.5), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    iv = doc["intervals"]
    t = np.array([np.datetime64(str(x["start"]).rstrip("Z"), "ms") for x in iv])
    used = np.array([bool(x.get("used")) for x in iv])
    off = np.array([x.get("offset_nT") or [np.nan] * 3 for x in iv], float)
    sig = np.array([x.get("offset_sigma_nT") or [np.nan] * 3 for x in iv], float)
    combined = next(iter(doc.get("ranges", {}).values()), {})
    for k, (ax, a) in enumerate(zip(axes, "xyz", strict=True)):
        ax.errorbar(t[used], off[used, k], yerr=sig[used, k], fmt="o", ms=3, lw=0.7, color="C0", label="used")
        if (~used).any():
            ax.plot(t[~used], off[~used, k], "x", color="C3", label="rejected")
        o = combined.get("offset_nT", {}).get(a)
        s = combined.get("offset_sigma_nT", {}).get(a)
        if o is not None and s is not None:
            ax.axhspan(o - 3 * s, o + 3 * s, color="C1", alpha=0.3, label="combined ±3σ")
            ax.axhline(o, color="C1")
        ax.set_ylabel(f"O{a} (nT)")
    axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    format_utc_axis(axes[-1])
    fig.suptitle(f"In-flight offsets, {doc.get('method', '')}: {int(used.sum())} of {len(iv)} intervals used")
    return fig
