"""Report sections built from calibration result files (the demo and ``fluxcal report`` share them).

Each ``*_section`` function reads the contract's files (and, where given, the raw campaign
files that a figure needs), adds one section to a :class:`~fluxcal.report.html.Report`,
and returns the parsed result so callers can summarise it.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal.report.html import Figure, Report, Table

__all__ = ["alignment_section", "coils_section", "ground_section", "offsets_section", "rows_table",
           "telemetry_section"]

PathLike = str | os.PathLike[str]


def rows_table(caption: str, rows: list[dict[str, Any]], note: str = "") -> Table:
    """A Table from a list of row dicts (keys become columns, in first-seen order)."""
    keys: list[str] = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    return Table(caption, keys, [[r.get(k) for k in keys] for r in rows], note=note)


def _json(path: PathLike) -> dict[str, Any]:
    from fluxcal.pipeline.calibration import read_json

    return read_json(path)


def ground_section(report: Report, result_path: PathLike, campaign_path: PathLike | None = None,
                   intro: str = "") -> dict[str, Any]:
    """Tables 3-6 from RESULT.json; Fig. 3 when the campaign (CAMPAIGN.toml) is given."""
    from fluxcal.report import ground as rg
    from fluxcal.report.tables import angle_tables, interaxis_table, sensitivity_table

    res = _json(result_path)
    sec = report.section("Ground calibration: sensitivity and alignment (Tables 3-6, Fig. 3)")
    if intro:
        sec.text(intro)
    sec.text(f"Ranges entering the average, chosen from their uncertainties: {res['average']['ranges_used']}.")
    for t in angle_tables(res):
        sec.table(t)
    sec.table(interaxis_table(res))
    sec.table(sensitivity_table(res))
    if campaign_path is not None:
        from fluxcal.ground import load_campaign

        camp = load_campaign(campaign_path)
        r = 1 if 1 in camp.ranges else sorted(camp.ranges)[0]
        sec.figure(Figure.from_matplotlib("fig3_linearity", f"Fig. 3 redrawn: output M against applied B, "
                                          f"range-{r}", rg.linearity_figure(camp, range_index=r)))
    if all("linearity" in v for v in res["ranges"].values()):
        sec.figure(Figure.from_matplotlib("ground_nonlinearity", "Residual non-linearity per run against the 1e-3 "
                                          "specification", rg.residual_figure(res)))
    return res


def offsets_section(report: Report, offsets_path: PathLike, ground_path: PathLike | None = None,
                    shield_campaign: PathLike | None = None, sweep_campaign: PathLike | None = None,
                    sensitivity_path: PathLike | None = None, intro: str = "",
                    sweep_note: str = "") -> dict[str, Any]:
    """Table 7 from OFFSETS.json; Fig. 5 from the shield campaign and Fig. 6 from the sweep, when given."""
    from fluxcal.report import offsets as ro
    from fluxcal.report.tables import offset_table

    offs = _json(offsets_path)
    sec = report.section("Zero offsets and temperature dependence (Table 7, Figs. 5-6)")
    if intro:
        sec.text(intro)
    sec.table(offset_table(offs))
    if shield_campaign is not None or sweep_campaign is not None:
        from fluxcal.offsets.campaign import (
            analyse_sweep,
            fit_shield_campaign,
            load_calibration,
            read_shield_campaign,
            read_sweep_campaign,
        )
        from fluxcal.profile import load_profile

        inst = offs.get("instrument", "selene-lmag")
        cal = load_calibration(load_profile(inst), ground_path)
        if shield_campaign is not None:
            fits = fit_shield_campaign(read_shield_campaign(shield_campaign), cal)
            sec.figure(Figure.from_matplotlib("fig5_offset_temperature", "Fig. 5 redrawn: offsets against "
                                              "temperature", ro.offset_temperature_figure(fits)))
        if sweep_campaign is not None:
            result = analyse_sweep(read_sweep_campaign(sweep_campaign), cal)
            diag = _json(sensitivity_path).get("diagnosis") if sensitivity_path else result.diagnosis
            sec.text(f"Relative sensitivity against temperature (reference {result.reference_C:g} °C): diagnosis "
                     f"'{diag}'. {sweep_note}")
            sec.table(rows_table("Sensitivity against temperature: ours and the paper's",
                                 ro.sensitivity_rows(result)))
            sec.figure(Figure.from_matplotlib("fig6_sensitivity_temperature", "Fig. 6 redrawn: relative "
                                              "sensitivity against temperature", ro.sensitivity_figure(result)))
    return offs


def coils_section(report: Report, models: dict[str, PathLike], intro: str = "", paper: bool = True,
                  truncation: list[dict[str, Any]] | None = None, field_map_points: int = 61) -> dict[str, Any]:
    """Table 9 for each fitted model (``{"A": path, "B": path}``), eqs. 8/9/19, Figs. 8 and 9."""
    from fluxcal.report import coils as rc
    from fluxcal.report.tables import gauss_table

    sec = report.section("SAM-C coil field models (eq. 7, Tables 8-9, Figs. 8-9, eqs. 8, 9, 19)")
    if intro:
        sec.text(intro)
    docs = {}
    for coil, path in models.items():
        doc = tomllib.loads(Path(path).read_text(encoding="utf-8"))
        docs[coil] = doc
        if coil in ("A", "B"):
            sec.table(gauss_table(doc, coil))
    if paper:
        sec.text("Fields at the nominal position (11.724, 0, 0) m from Table 9, against eqs. (8), (9) and (19). "
                 "The printed SAM-C(A) values follow exactly if g20 is +4.2798 instead of the printed -4.2798, "
                 "and the printed F of SAM-C(B) does not follow from its own printed components; see "
                 "docs/paper-reproduction.md.")
        sec.table(rows_table("Eqs. 8, 9 and 19 from Table 9", rc.nominal_field_rows()))
    if truncation:
        mags = ["1", "2", "3", "4"]
        degrees = sorted({int(r["degree"]) for r in truncation})
        cell = {(int(r["degree"]), str(r["magnetometer"])): r.get("rms_misfit_percent") for r in truncation}
        sec.table(Table("Fig. 8 as a table: rms misfit of |B| (%) against truncation degree, magnetometers 1-4",
                        ["degree N", *[f"magnetometer {m}" for m in mags]],
                        [[n, *[cell.get((n, m)) for m in mags]] for n in degrees], fmt="{:.3g}",
                        note="The paper: degree 4 fits magnetometers 1-4 to better than 3 %."))
        sec.figure(Figure.from_matplotlib("fig8_truncation", "Fig. 8 redrawn: misfit of intensity against "
                                          "truncation degree at magnetometers 1-4", rc.figure_truncation(truncation)))
    first = next(iter(models.values()), None)
    if first is not None:
        label = next(iter(models))
        sec.figure(Figure.from_matplotlib("fig9_field_map", f"Fig. 9 redrawn: field of coil {label} around the "
                                          "magnetometer position", rc.figure_field_map(str(first),
                                                                                       n=field_map_points)))
    return docs


def alignment_section(report: Report, alignment_path: PathLike, truth: dict[str, Any] | None = None,
                      budget: bool = True, intro: str = "") -> dict[str, Any]:
    """The in-flight error budget (eqs. 24-27) and the alignment of ALIGNMENT.json with its time series."""
    from fluxcal.report import inflight as ri
    from fluxcal.report.tables import alignment_table

    doc = _json(alignment_path)
    sec = report.section("In-flight alignment with SAM-C (eqs. 10-27)")
    if budget:
        sec.text("Error budget of the linearized inversion at the nominal attitude with the Table 9 models: "
                 "condition numbers and one-sigma errors, ours beside the printed values (eqs. 24-27). The printed "
                 "errors follow from a per-component noise of 0.1/√2 nT; see docs/paper-reproduction.md.")
        sec.table(rows_table("Error budget: ours and the paper's", ri.budget_rows()))
        cand = ri.noise_candidate_rows()
        implied = cand[0].get("implied_noise_nT", {}) if cand else {}
        sec.table(rows_table("Which noise assumption reproduces eqs. 24-25",
                             [{k: v for k, v in r.items() if k != "implied_noise_nT"} for r in cand],
                             note="Noise implied by each printed value of eqs. 24-25 (printed σ over ours at 1 nT): "
                                  + ", ".join(f"{k} {v:.4f} nT" for k, v in implied.items())))
    if intro:
        sec.text(intro)
    mean_truth = None
    if truth is not None:
        mean_truth = {k: float(np.mean(v)) for k, v in truth.items()
                      if k in ("alpha_deg", "beta_deg", "gamma_deg", "dx_m", "dy_m", "dz_m")}
    sec.table(alignment_table(doc, mean_truth))
    if isinstance(doc.get("series"), list) and doc["series"] and "trend" in doc:
        sec.figure(Figure.from_matplotlib("inflight_alignment_series", "Recovered alignment time series"
                                          + (" with the simulated truth" if truth else ""),
                                          ri.figure_alignment_series(doc, truth)))
    return doc


def telemetry_section(report: Report, l1_path: PathLike, truth_sc: np.ndarray | None = None,
                      intro: str = "", rate_Hz: float = 32.0) -> dict[str, Any]:
    """Quality flags of an L1 CDF and, with the true field, the end-to-end accuracy (computed, not typed)."""
    import cdflib

    from fluxcal.pipeline.quality import BITS

    cdf = cdflib.CDF(str(l1_path))
    q = np.asarray(cdf.varget("quality")).astype(np.int64)
    out_sc = np.asarray(cdf.varget("B_sc"), float)
    sig_sc = np.asarray(cdf.varget("B_sc_sigma"), float)
    for arr, var in ((out_sc, "B_sc"), (sig_sc, "B_sc_sigma")):
        fill = cdf.varattsget(var).get("FILLVAL", -1e31)
        arr[arr == float(np.ravel(fill)[0])] = np.nan
    good = q == 0
    flagged = {name: int(np.count_nonzero(q & bit)) for name, bit in BITS.items() if np.any(q & bit)}
    title = ("End-to-end accuracy: a calibrated day of orbit telemetry" if truth_sc is not None
             else "Calibrated telemetry")
    sec = report.section(title)
    if intro:
        sec.text(intro)
    summary: dict[str, Any] = {"samples": int(q.size), "good": int(good.sum()), "flagged": flagged,
                               "mean_reported_sigma_nT": np.nanmean(sig_sc[good], axis=0).tolist()}
    if truth_sc is None:
        sec.table(Table("Quality flags", ["flag", "samples"], [[k, v] for k, v in flagged.items()]
                        + [["good (quality = 0)", int(good.sum())]]))
        return summary
    err = out_sc[good] - truth_sc[good]
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    m = int(60 * rate_Hz)
    nb = err.shape[0] // m
    sys_rms = np.sqrt(np.mean(err[: nb * m].reshape(nb, m, 3).mean(axis=1) ** 2, axis=0)) if nb else rms
    summary.update(rms_nT=rms.tolist(), systematic_rms_nT=sys_rms.tolist())
    sec.table(Table("End-to-end accuracy of the calibrated field in the spacecraft frame, quality = 0 samples (nT)",
                    ["component", "rms error (all)", "systematic rms (1-min means)", "mean reported σ", "goal"],
                    [[c, float(rms[i]), float(sys_rms[i]), float(summary["mean_reported_sigma_nT"][i]), 0.1]
                     for i, c in enumerate("xyz")], fmt="{:.4f}",
                    note=f"{int(good.sum()):,} good samples of {q.size:,}; flagged: {flagged}. Computed from the "
                         "output CDF against the simulation's truth, not typed in."))
    t_s = np.arange(q.size) / rate_Hz
    sec.figure(Figure.from_matplotlib("telemetry_day", "Calibrated field (spacecraft frame) and its error against "
                                      "the truth", _telemetry_figure(t_s, truth_sc, out_sc, good, rate_Hz)))
    return summary


def _telemetry_figure(t_s: np.ndarray, truth: np.ndarray, out: np.ndarray, good: np.ndarray, rate: float) -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure as MplFigure

    fig = MplFigure(figsize=(9, 6))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    step = max(1, int(rate * 10))
    h = t_s[::step] / 3600.0
    m = int(60 * rate)
    e = np.where(good[:, None], out - truth, np.nan)
    nb = len(e) // m
    em = np.nanmean(e[: nb * m].reshape(nb, m, 3), axis=1)
    for i, c in enumerate("xyz"):
        ax1.plot(h, np.where(good, out[:, i], np.nan)[::step], lw=0.7, color=f"C{i}", label=f"B{c} calibrated")
        ax1.plot(h, truth[::step, i], lw=0.5, ls="--", color="k")
        ax2.plot(np.arange(nb) * m / rate / 3600.0 + 0.5 / 60, em[:, i], lw=0.8, color=f"C{i}", label=f"B{c}")
    for y in (0.1, -0.1):
        ax2.axhline(y, color="k", ls=":", lw=0.8)
    ax1.set_ylabel("B (nT)")
    ax1.legend(fontsize=7, ncol=3)
    ax1.set_title("Calibrated field (solid) and truth (dashed), spacecraft frame")
    ax2.set_ylabel("error, 1-min mean (nT)")
    ax2.set_xlabel("time (h)")
    ax2.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    return fig

