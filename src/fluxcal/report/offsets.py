"""Report pieces of the zero-offset area: Figs. 5 and 6 of the seed paper and Table 7 ours vs paper.

Figures are matplotlib Figures (Agg backend, never shown).  Table rows are dicts
``{"table", "row", "quantity", "ours", "ours_sigma", "paper", "difference", "difference_sigma", "note"}``.
The paper's shield readings are not published, so "ours" is what fluxcal recovers from a
seeded simulation whose truth is the paper's Table 7
(:func:`fluxcal.experiments.offsets.simulated_paper_experiments`); the rows then show
recovery, not an independent measurement.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from fluxcal._optional import require
from fluxcal.offsets.model import AXES
from fluxcal.paper import paper_tables

if TYPE_CHECKING:
    from fluxcal.offsets.fit import OffsetFit
    from fluxcal.offsets.sensitivity import SensitivityTemperatureResult

__all__ = ["offset_temperature_figure", "paper_rows", "sensitivity_figure", "sensitivity_rows",
           "table7_rows"]

_COLORS = {"x": "tab:blue", "y": "tab:orange", "z": "tab:green"}


def _fig(*args: Any, **kw: Any):
    matplotlib = require("matplotlib", "the report's figures")
    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    return Figure(*args, **kw)


def _fit_of(v: Any) -> OffsetFit:
    return v.full if hasattr(v, "full") else v


def offset_temperature_figure(fits: dict[int, Any], paper: bool = True):
    """Fig. 5: offset of each axis against temperature, one panel per axis, one series per range.

    Points: the offset of each temperature step (mean of its blocks' offsets,
    ``ȳ_b − Cε O_b b_res``, with the step's own residual field under the per-step model) with its
    exact one-sigma bar; lines: the fitted ``offset + slope (T − T_ref)``;
    dashed: the paper's Table 7 average.

    Parameters
    ----------
    fits : dict of int to OffsetFit or RangeOffsets
    """
    fig = _fig(figsize=(11, 3.6))
    axs = fig.subplots(1, 3, sharex=True)
    printed = paper_tables()["table7_offset_nT"] if paper else {}
    markers = ["o", "s", "^", "D"]
    for i, (r, v) in enumerate(sorted(fits.items())):
        f = _fit_of(v)
        steps = f.step_temperature_C
        for k in range(3):
            ax = axs[k]
            # error bar = one sigma of the plotted step offset itself (block noise and the fitted
            # residual field(s) propagated; fluxcal.offsets.fit.OffsetFit.step_offset_sigma_nT)
            mean, err = f.step_offset_nT[:, k], f.step_offset_sigma_nT[:, k]
            ax.errorbar(steps, mean, yerr=err, fmt=markers[i % 4], ms=4, capsize=2, label=f"range-{r}",
                        color=f"C{i}")
            tt = np.linspace(steps.min(), steps.max(), 2)
            ax.plot(tt, f.offset_nT[k] + f.slope_nT_per_C[k] * (tt - f.reference_C), color=f"C{i}", lw=1)
            p = printed.get(f"range{r}")
            if p is not None:
                ax.axhline(p[k], color=f"C{i}", ls="--", lw=0.8)
    for k, a in enumerate(AXES):
        axs[k].set_title(f"{a} axis")
        axs[k].set_xlabel("temperature (°C)")
    axs[0].set_ylabel("offset (nT)")
    axs[-1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)  # outside the data
    fig.suptitle("Temperature dependence of the offset (cf. Fig. 5); dashed: Table 7")
    fig.tight_layout()
    return fig


def sensitivity_figure(result: SensitivityTemperatureResult):
    """Fig. 6: relative sensitivity ``A(T)/A(T_ref)`` per axis and the total-intensity ratio."""
    fig = _fig(figsize=(6.5, 4.2))
    ax = fig.subplots()
    t = result.temperatures_C
    for k, a in enumerate(AXES):
        ax.errorbar(t, result.relative_sensitivity[:, k], yerr=result.relative_sensitivity_sigma[:, k], fmt="o-",
                    ms=4, lw=1, capsize=2, color=_COLORS[a], label=f"A{a}(T)/A{a}({result.reference_C:g} °C)")
    ax.plot(t, 1.0 / (1.0 + result.intensity_change), "k*--", lw=1, label="|B| ratio (total intensity)")
    ax.axhline(1.0, color="grey", lw=0.6)
    ax.axvline(result.reference_C, color="grey", lw=0.6, ls=":")
    ax.set_xlabel("temperature (°C)")
    ax.set_ylabel("ratio to the reference")
    ax.set_title(f"Relative sensitivity (cf. Fig. 6): diagnosis = {result.diagnosis}", fontsize=10)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)  # outside the data
    fig.tight_layout()
    return fig


def _row(table: str, row: str, quantity: str, ours: float, sigma: float | None, paper: float | None,
         note: str = "") -> dict[str, Any]:
    diff = None if paper is None else ours - paper
    return {"table": table, "row": row, "quantity": quantity, "ours": ours, "ours_sigma": sigma, "paper": paper,
            "difference": diff, "difference_sigma": sigma if paper is not None else None, "note": note}


def table7_rows(fits: dict[int, Any], note: str = "") -> list[dict[str, Any]]:
    """Table 7 (zero offsets, nT) ours ± 1σ beside the paper's, per range and axis."""
    printed = paper_tables()["table7_offset_nT"]
    rows = []
    for r, v in sorted(fits.items()):
        f = _fit_of(v)
        p = printed.get(f"range{r}")
        for k, a in enumerate(AXES):
            rows.append(_row("Table 7", f"range-{r}", f"offset {a} (nT)", float(f.offset_nT[k]),
                             float(f.offset_sigma_nT[k]), None if p is None else float(p[k]), note))
    return rows


def sensitivity_rows(result: SensitivityTemperatureResult, note: str = "") -> list[dict[str, Any]]:
    """Section 2.2 / Fig. 6 numbers: component and total changes (percent) and the diagnosis."""
    te = paper_tables()["temperature_experiments"]
    comp = 100 * float(np.max(np.abs(result.component_change)))
    tot = 100 * float(np.max(np.abs(result.intensity_change)))
    return [
        _row("Fig. 6", "range-0", "largest component change (%)", comp, None, 100 * te["max_component_change"], note),
        _row("Fig. 6", "range-0", "largest total-intensity change (%)", tot, None, 100 * te["max_total_change"],
             "paper: 'less than'" + (f"; {note}" if note else "")),
        _row("Fig. 6", "range-0", "direction change (deg)", result.rotation_deg_max, None, None,
             f"diagnosis: {result.diagnosis} (paper: a small mechanical movement)"),
    ]


def paper_rows(fits: dict[int, Any], sweep: SensitivityTemperatureResult | None = None) -> list[dict[str, Any]]:
    """All rows of this area (Table 7, and Fig. 6 when a sweep result is given)."""
    rows = table7_rows(fits, "recovered from a seeded simulation with Table 7 as truth")
    if sweep is not None:
        rows += sensitivity_rows(sweep, "simulated 0.7-degree movement of the sensor below 0 °C")
    return rows

