"""The report's observatory section: the baselines of a DI-flux reading file, as a table and a plot.

Drawing only: the numbers come from :mod:`fluxcal.observatory` (the reduction, the baseline
series, the adopted daily baselines and the comparison with the absolutes stored in the file).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from fluxcal._optional import require
from fluxcal.observatory.absolutes import compare_with_stored
from fluxcal.observatory.baselines import adopted_daily, baseline_series
from fluxcal.report.html import Figure, Report, Section, Table
from fluxcal.report.numbers import value_sigma

__all__ = ["figure_baselines", "observatory_section"]


def _figure(**kw: Any) -> Any:
    matplotlib = require("matplotlib", "the report's figures")
    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure as MplFigure

    return MplFigure(**kw)


def figure_baselines(series: Any, adopted: dict[int, dict[str, np.ndarray]] | None = None) -> Any:
    """D (minutes of arc), H and Z (nT) baselines against UTC, with 1-sigma bars.

    Parameters
    ----------
    series : fluxcal.observatory.baselines.BaselineSeries
    adopted : dict of year -> (dict of element -> ndarray of daily values), optional
        Adopted daily baselines (:func:`fluxcal.observatory.baselines.adopted_daily`), drawn as lines.
    """
    from datetime import UTC, datetime, timedelta

    fig = _figure(figsize=(7.5, 6.5))
    axes = fig.subplots(3, 1, sharex=True)
    t = [x.replace(tzinfo=None) for x in series.time]
    for ax, (e, scale, unit) in zip(axes, (("D", 60.0, "arcmin"), ("H", 1.0, "nT"), ("Z", 1.0, "nT")), strict=True):
        b = series.baseline[e] * scale
        s = np.nan_to_num(series.sigma[e] * scale)
        ok = series.valid[e]
        ax.errorbar([x for x, v in zip(t, ok, strict=True) if v], b[ok], yerr=s[ok], fmt="o", ms=3, lw=0.8,
                    color="#2a5d8f", label="observed (valid), ±1σ")
        if (~ok).any():
            ax.plot([x for x, v in zip(t, ok, strict=True) if not v], b[~ok], "o", ms=4, mfc="none", color="#999",
                    label="observed, marked not valid")
        first_year = min(adopted) if adopted else None
        for year, vals in (adopted or {}).items():
            days = [datetime(year, 1, 1, 12, tzinfo=UTC).replace(tzinfo=None) + timedelta(days=i)
                    for i in range(vals[e].size)]
            ax.plot(days, vals[e] * scale, "-", color="#c0504d", lw=0.9,
                    label="adopted (IBFV section two)" if year == first_year else None)
        ax.set_ylabel(f"{e} baseline ({unit})")
        ax.grid(alpha=0.3)
    lo, hi = min(t), max(t)
    pad = (hi - lo) * 0.03 if hi > lo else timedelta(hours=6)
    axes[-1].set_xlim(lo - pad, hi + pad)
    axes[0].legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("UTC")
    fig.autofmt_xdate()
    fig.suptitle(f"{series.station} baselines (absolute − variometer ordinate)", fontsize=10)
    return fig


def observatory_section(report: Report, reduced: Sequence[Any], source: str) -> Section:
    """The section of a reading file: the comparison with its stored absolutes, the baseline table and plot."""
    series = baseline_series(reduced)
    blank = [r.reading.index for r in reduced if r.status == "blank"]
    sec = report.section(f"Observatory baselines from DI-flux readings ({source})", anchor="observatory")
    sec.text(f"{len(series)} of {len(reduced)} readings reduced"
             + (f"; {len(blank)} saved without times or ordinates were not (readings "
                f"{', '.join(map(str, blank))})" if blank else "")
             + ". Baseline = absolute − variometer ordinate: D in degrees east of north (drawn in minutes of "
               "arc), H and Z in nT (Z down). σ: the repeatability of the instrument-error contrasts of the "
               "sets of one session (docs/observatory.md); the scalar magnetometer's and the pier correction's "
               "errors are not in it.")
    cmp_rows = compare_with_stored(reduced)
    if cmp_rows:
        sec.table(Table("fluxcal against the absolutes stored in the file (USGS's own for BOU files)",
                        ["element", "unit", "readings", "max |Δ| absolute", "max |Δ| baseline", "median σ",
                         "largest σ"],
                        [[r["element"], r["unit"], r["readings"], r["max_abs_diff_absolute"],
                          r["max_abs_diff_baseline"], r["median_sigma"], r["max_sigma"]] for r in cmp_rows],
                        fmt="{:.3g}", note="USGS's own test reproduces them with numpy's decimal=1 (|Δ| < 0.15)."))
    rows = []
    for i, t in enumerate(series.time):
        rows.append([int(series.index[i]), t.strftime("%Y-%m-%d %H:%M"),
                     value_sigma(series.baseline["D"][i] * 60.0, _finite(series.sigma["D"][i] * 60.0)),
                     value_sigma(series.baseline["H"][i], _finite(series.sigma["H"][i])),
                     value_sigma(series.baseline["Z"][i], _finite(series.sigma["Z"][i])),
                     "".join(e for e in "DHZ" if series.valid[e][i]) or "none"])
    sec.table(Table("Observed baselines (± 1σ)", ["reading", "UTC", "D (arcmin)", "H (nT)", "Z (nT)", "valid"], rows))
    years = sorted({t.year for t in series.time})
    adopted = {y: adopted_daily(series, y) for y in years}
    sec.figure(Figure.from_matplotlib("observatory_baselines", "Observed baselines with ±1σ and the adopted daily "
                                      "baselines (linear between observed days, as written to IBFV 2.00)",
                                      figure_baselines(series, adopted)))
    return sec


def _finite(x: float) -> float | None:
    return None if not np.isfinite(x) else float(x)
