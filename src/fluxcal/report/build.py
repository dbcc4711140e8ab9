"""The calibration report: every section drawn from one :class:`~fluxcal.experiments.results.CalibrationResults`.

:func:`build_report` lays out a report a mission team signs: the provenance (date, fluxcal
version, input checksums, seeds, settings), the pass/fail overview of every requirement, the
adopted calibration (one table per range), then one section per calibration step with its
tables, residual plots and χ²/dof, and the calibrated telemetry. The sections only draw: the
numbers come from the result objects of :mod:`fluxcal.experiments` and the contract's documents.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fluxcal.calibration.documents import sensitivity_keys
from fluxcal.experiments.requirements import chi2_limit, lack_of_fit_dof
from fluxcal.paper import CITATION
from fluxcal.report import coils as rc
from fluxcal.report import ground as rg
from fluxcal.report import inflight as ri
from fluxcal.report import inflight_offsets as rio
from fluxcal.report import offsets as ro
from fluxcal.report import telemetry as rt
from fluxcal.report.html import Badge, Figure, Report, Section, Table, drop_empty_columns
from fluxcal.report.numbers import number, value_sigma
from fluxcal.report.tables import (
    alignment_table,
    angle_tables,
    gauss_table,
    interaxis_table,
    offset_table,
    sensitivity_table,
)

if TYPE_CHECKING:
    from fluxcal.experiments.requirements import Requirement
    from fluxcal.experiments.results import CalibrationResults

__all__ = ["HEADERS", "adopted_calibration_section", "alignment_section", "build_report", "coils_section",
           "ground_section", "inflight_offsets_section", "mean_reported_sigmas", "offsets_section", "overview_section",
           "provenance_section", "rows_table", "scalar_section", "telemetry_section"]

#: Column headers for the keys of the row dicts of :mod:`fluxcal.experiments` and :mod:`fluxcal.report`.
HEADERS = {"quantity": "quantity", "unit": "unit", "paper": "paper", "ours": "ours", "difference": "ours − paper",
           "agrees": "agrees with the print", "note": "note", "ratio": "ours / paper", "assumption": "assumption",
           "noise_nT": "noise per component (nT)", "max_rel_deviation": "largest relative deviation",
           "reproduces": "reproduces eqs. 24-25", "table": "table", "row": "row", "ours_sigma": "ours σ",
           "difference_sigma": "difference / σ", "parameter": "parameter", "sigma": "σ",
           "sigma_nT_equivalent": "σ (nT equivalent)", "held": "held at the prior"}


def rows_table(caption: str, rows: list[dict[str, Any]], note: str = "", fmt: str | None = None) -> Table:
    """A Table from row dicts: keys become human column headers (first-seen order), empty columns dropped."""
    keys: list[str] = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    t = Table(caption, [HEADERS.get(k, k.replace("_", " ")) for k in keys], [[r.get(k) for k in keys] for r in rows],
              fmt=fmt, note=note)
    return drop_empty_columns(t)


def _fig(sec: Section, name: str, caption: str, fig: Any) -> None:
    sec.figure(Figure.from_matplotlib(name, caption, fig))


def _intro(sec: Section, res: CalibrationResults, key: str) -> None:
    if res.notes.get(key):
        sec.text(res.notes[key])


# ----------------------------------------------------------------------------- header
def provenance_section(report: Report, res: CalibrationResults) -> Section:
    """Date, fluxcal version, input files with SHA-256, seeds and settings."""
    p = res.provenance
    sec = report.section("Provenance", anchor="provenance")
    rows: list[list[Any]] = [["created (UTC)", p.created_utc], ["fluxcal version", p.fluxcal_version],
                             ["Python", p.python], ["instrument", res.instrument],
                             ["data", "simulated (truth: the seed paper's values)" if res.simulated
                              else "the user's calibration files"]]
    rows += [[f"seed: {k}", str(v)] for k, v in p.seeds.items()]
    for k, v in p.settings.items():
        rows.append([f"setting: {k}", "; ".join(f"{a} = {b}" for a, b in v.items()) if isinstance(v, dict)
                     else str(v)])
    sec.table(Table("Report provenance", ["item", "value"], rows))
    if p.inputs:
        sec.table(Table("Input files and their SHA-256 checksums", ["role", "file", "bytes", "SHA-256"],
                        [[f.role, Path(f.path), f.size_bytes, f.sha256] for f in p.inputs],
                        note="Paths are relative to the folder of this report."))
    sec.text(f"Seed paper: {CITATION}.", "note")
    return sec


def overview_section(report: Report, requirements: tuple[Requirement, ...]) -> Section:
    """The pass/fail overview: each requirement, its measured value and its limit."""
    sec = report.section("Pass/fail overview", anchor="overview")
    kinds = {"pass": ("PASS", "pass"), "fail": ("FAIL", "fail"), "not resolved": ("NOT RESOLVED", "unresolved")}
    n = {k: sum(1 for r in requirements if r.status == k) for k in kinds}
    sec.text(f"{n['pass']} of {len(requirements)} requirements pass, {n['fail']} fail, {n['not resolved']} cannot be "
             "decided by the data.", "summary")
    cmp = {"<=": "≤", ">=": "≥"}
    rows = [[r.area, r.name, f"{number(r.measured, 3)}\u00a0{r.unit}".strip(),
             f"{cmp.get(r.comparison, r.comparison)}\u00a0{number(r.limit, 3)}\u00a0{r.unit}".strip(),
             Badge(*kinds[r.status]), r.basis] for r in requirements]
    sec.table(Table("Requirements", ["step", "requirement", "measured", "limit", "status", "basis of the limit"],
                    rows))
    return sec


def _nominal_offset(instrument: str, range_index: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The profile's nominal zero offset of a range and its σ (nT, sensor-mirror frame), or None."""
    from fluxcal.errors import InputError
    from fluxcal.profile import load_profile

    try:
        spec = load_profile(instrument).ranges.get(range_index)
    except InputError:
        return None
    return None if spec is None else (spec.offset_nT, spec.offset_sigma_nT)


def adopted_calibration_section(report: Report, res: CalibrationResults) -> Section | None:
    """The adopted calibration: one table per range (sensitivity, offset, its temperature slope)."""
    g, o = res.ground, res.offsets
    if g is None and o is None:
        return None
    sec = report.section("Adopted calibration", anchor="adopted")
    sec.text("The values `fluxcal apply` uses, ± one standard deviation: per range the sensitivity A of "
             "RESULT.json and the zero offset of OFFSETS.json (sensor-mirror frame), with the offset's temperature "
             "slope; the sensor-mirror angles of the average (Cε) and the in-flight alignment are common to all "
             "ranges.")
    ranges = sorted({*(g or {}).get("ranges", {}), *(o or {}).get("ranges", {})}, key=int)
    for r in ranges:
        gv = (g or {}).get("ranges", {}).get(r, {})
        ov = (o or {}).get("ranges", {}).get(r, {})
        rows: list[list[Any]] = []
        if gv:  # the sensitivity that goes with Cε of the average angles: the one `apply` uses
            skey, sigkey = sensitivity_keys(gv)
            rows.append(["sensitivity A (nT/digit)",
                         *[value_sigma(gv[skey][a], gv.get(sigkey, {}).get(a)) for a in "xyz"]])
        if ov:
            rows.append(["zero offset (nT)", *[value_sigma(ov["offset_nT"][a], ov.get("offset_sigma_nT", {}).get(a))
                                               for a in "xyz"]])
            sl = ov.get("temperature_slope_nT_per_C")
            if sl:
                rows.append(["offset temperature slope (nT/°C)",
                             *[value_sigma(sl[a], ov.get("temperature_slope_sigma", {}).get(a)) for a in "xyz"]])
        ref = (o or {}).get("reference_C")
        note = f"Offsets refer to {ref:g} °C." if isinstance(ref, (int, float)) and ov else ""
        if not ov:  # no measured offset: apply takes the profile's nominal one, and the table says so
            nominal = _nominal_offset(res.instrument, int(r))
            where = "OFFSETS.json has no offset for this range" if o is not None else "no OFFSETS.json was given"
            if nominal is not None:
                rows.append(["zero offset (nT), the profile's nominal value",
                             *[value_sigma(float(v), float(e)) for v, e in zip(*nominal, strict=True)]])
            note += (f" {where}: `fluxcal apply` uses the nominal offset of the instrument profile "
                     f"{res.instrument} (not a measurement).")
        if gv and not gv.get("used_in_average", True):
            note += " This range's angles are not in the average (their σ exceeds the selection limit)."
        sec.table(Table(f"Range {r}", ["quantity", "x", "y", "z"], rows, note=note.strip()))
    if g is not None and "sensor_angles_deg" in g.get("average", {}):
        from fluxcal.report.tables import _angle_label

        avg = g["average"]
        sig = avg.get("sensor_angles_sigma_deg", {})
        sec.table(Table(f"Sensor-mirror angles of Cε (deg), average of ranges "
                        f"{', '.join(str(u) for u in avg.get('ranges_used', []))}",
                        ["angle", "value ± 1σ"], [[_angle_label(k), value_sigma(v, sig.get(k))]
                                                  for k, v in avg["sensor_angles_deg"].items()]))
    if res.alignment is not None:
        from fluxcal.report.tables import PARAMETER_LABELS

        a = res.alignment
        sec.table(Table("In-flight alignment (joint estimate of all events; `fluxcal apply` interpolates the events "
                        "or their trend)", ["parameter (deviation from nominal)", "value ± 1σ"],
                        [[lab, value_sigma(a[k], a.get("sigma", {}).get(k))] for k, lab in PARAMETER_LABELS.items()
                         if k in a]))
    return sec


# ----------------------------------------------------------------------------- steps
def ground_section(report: Report, res: CalibrationResults) -> Section:
    """Tables 3-6 and the fit quality from RESULT.json; Fig. 3 when the campaign is given."""
    g = res.ground
    assert g is not None
    sec = report.section("Ground calibration: sensitivity and alignment (Tables 3-6, Fig. 3)", anchor="ground")
    _intro(sec, res, "ground")
    sec.text(f"Ranges entering the average, chosen from their uncertainties: {g['average']['ranges_used']}.")
    for t in angle_tables(g):
        sec.table(t)
    sec.table(interaxis_table(g))
    sec.table(sensitivity_table(g))

    rows = []
    for r, v in sorted(g["ranges"].items()):
        if "dof" not in v:
            continue
        per = v.get("residual_rms_digits_per_axis", {})
        noise = v.get("level_noise_digits", {})
        lof_dof = lack_of_fit_dof(v)
        rows.append([f"range-{r}", v.get("n_samples"), v.get("dof"),
                     ", ".join(number(per[a], 3) for a in "xyz" if a in per) or None,
                     ", ".join(number(noise[a], 3) for a in "xyz" if a in noise) or None,
                     v.get("lack_of_fit_chi2_reduced"), lof_dof, None if lof_dof is None else chi2_limit(lof_dof),
                     v.get("status")])
    if rows:
        sec.table(drop_empty_columns(Table(
            "Ground fit quality per range", ["range", "samples", "degrees of freedom",
                                             "residual rms x, y, z (digits)", "level noise x, y, z (digits)",
                                             "χ²/dof of the slopes about the model", "its degrees of freedom",
                                             "χ²/dof limit (3σ)", "status"], rows,
            note="The slopes of every run line are compared with the 15-parameter model, with the noise taken "
                 "from the scatter about the run lines alone.")))
    if res.ground_campaign is not None:
        camp = res.ground_campaign
        r = 1 if 1 in camp.ranges else sorted(camp.ranges)[0]
        _fig(sec, "fig3_linearity", f"Fig. 3 redrawn: output M against applied B, range-{r}",
             rg.linearity_figure(camp, range_index=r))
    if all("linearity" in v for v in g["ranges"].values()):
        _fig(sec, "ground_nonlinearity", "Residuals of the straight-line fits: residual non-linearity per run "
             "against the 1e-3 specification", rg.residual_figure(g))
    return sec


def offsets_section(report: Report, res: CalibrationResults) -> Section:
    """Table 7 and the fit quality from OFFSETS.json; Figs. 5-6 from the refit campaign files, when given."""
    o = res.offsets
    assert o is not None
    sec = report.section("Zero offsets and temperature dependence (Table 7, Figs. 5-6)", anchor="offsets")
    _intro(sec, res, "offsets")
    sec.table(offset_table(o))
    rows = []
    for r, v in sorted(o.get("ranges", {}).items()):
        nb = v.get("noise", {}).get("block_mean_nT", {})
        p = v.get("temperature_slope_p_value", {})
        rows.append([f"range-{r}", v.get("n_samples"), v.get("n_blocks"),
                     ", ".join(number(nb[a], 3) for a in "xyz" if a in nb) or None,
                     ", ".join(number(p[a], 2) for a in "xyz" if isinstance(p, dict) and a in p) or None,
                     v.get("condition_number"), v.get("status")])
    if rows:
        sec.table(drop_empty_columns(Table(
            "Offset fit quality per range", ["range", "samples", "blocks", "block-mean noise x, y, z (nT)",
                                             "slope p-value x, y, z", "condition number", "status"], rows,
            note="The block-mean noise is the scatter of the block means about the fit: the fit's "
                               "residual per block, which sets the offsets' σ.")))
    refit = res.offset_refit
    if refit is not None and refit.fits is not None:
        _fig(sec, "fig5_offset_temperature", "Fig. 5 redrawn: offsets against temperature (points: each "
             "temperature step's mean with 1σ; lines: the fit, whose residuals the points show)",
             ro.offset_temperature_figure(refit.fits))
    if refit is not None and refit.sweep is not None:
        sec.text(f"Relative sensitivity against temperature (reference {refit.sweep.reference_C:g} °C): diagnosis "
                 f"'{refit.diagnosis}'. {res.notes.get('sweep', '')}".strip())
        sec.table(rows_table("Sensitivity against temperature: ours and the paper's", ro.sensitivity_rows(refit.sweep)))
        _fig(sec, "fig6_sensitivity_temperature", "Fig. 6 redrawn: relative sensitivity against temperature",
             ro.sensitivity_figure(refit.sweep))
    return sec


def coils_section(report: Report, res: CalibrationResults) -> Section:
    """Table 9 per model, eqs. 8/9/19 against the paper, Fig. 8 (truncation), fit residuals, Fig. 9."""
    sec = report.section("SAM-C coil field models (eq. 7, Tables 8-9, Figs. 8-9, eqs. 8, 9, 19)", anchor="coils")
    _intro(sec, res, "coils")
    for coil, model in res.coil_models.items():
        if coil in ("A", "B"):
            sec.table(gauss_table(model, coil))
    for coil, fit in res.coil_fits.items():
        sec.text(f"Coil {coil}: degree-{fit.degree} fit, {fit.dof} degrees of freedom, rms residual "
                 f"{fit.rms_residual_nT:.3g} nT per component, χ²/dof = {fit.chi2_reduced:.3g}"
                 + (" (the noise σ is estimated from these residuals, so χ²/dof is 1 by construction)."
                    if fit.noise_estimated else "."))
        _fig(sec, f"coil_{coil.lower()}_residuals", f"Residuals of the coil {coil} map fit against turntable angle",
             rc.figure_fit_residuals(fit.residuals_nT, fit.coil_map, fit.degree, fit.noise_sigma_nT,
                                     title=f"Coil {coil}: |observed − fitted| per sample, degree {fit.degree}"))
    if res.coil_paper is not None:
        sec.text("Fields at the nominal position (11.724, 0, 0) m from Table 9, against eqs. (8), (9) and (19). "
                 "The printed SAM-C(A) values follow exactly if g20 is +4.2798 instead of the printed -4.2798, "
                 "and the printed F of SAM-C(B) does not follow from its own printed components; see "
                 "docs/paper-reproduction.md.")
        sec.table(rows_table("Eqs. 8, 9 and 19 from Table 9", list(res.coil_paper.rows)))
    tr = res.truncation
    if tr is not None and tr.rows:
        mags = ["1", "2", "3", "4"]
        sec.table(Table("Fig. 8 as a table: rms misfit of |B| (%) against truncation degree, magnetometers 1-4",
                        ["degree N", *[f"magnetometer {m}" for m in mags]],
                        [[n, *[tr.misfit(n, m) for m in mags]] for n in tr.degrees],
                        note=f"Simulated map of {tr.truth} (seed {tr.seed}, noise {tr.noise_nT:g} nT). The paper: "
                             "degree 4 fits magnetometers 1-4 to better than 3 %."))
        _fig(sec, "fig8_truncation", "Fig. 8 redrawn: misfit of intensity against truncation degree at "
             "magnetometers 1-4", rc.figure_truncation(list(tr.rows)))
    if res.coil_models:
        from fluxcal.profile import load_profile

        label, model = next(iter(res.coil_models.items()))
        pos = load_profile(res.instrument).position_m
        centre = rc.NOMINAL if pos is None else tuple(float(x) for x in pos)
        _fig(sec, "fig9_field_map", f"Fig. 9 redrawn: field of coil {label} around the magnetometer position "
             f"({', '.join(f'{x:g}' for x in centre)}) m", rc.figure_field_map(model, n=res.field_map_points,
                                                                              centre_m=centre))
    return sec


def alignment_section(report: Report, res: CalibrationResults) -> Section:
    """The error budget against eqs. 24-27 (when computed) and the alignment with its time series and residuals."""
    doc = res.alignment
    assert doc is not None
    sec = report.section("In-flight alignment with SAM-C (eqs. 10-27)", anchor="alignment")
    b = res.budget
    if b is not None:
        sec.text("Error budget of the linearized inversion at the nominal attitude with the Table 9 models: "
                 "condition numbers and one-sigma errors, ours beside the printed values (eqs. 24-27). The printed "
                 "errors follow from a per-component noise of 0.1/√2 nT; see docs/paper-reproduction.md.")
        sec.table(rows_table("Error budget: ours and the paper's", list(b.rows)))
        sec.table(rows_table("Which noise assumption reproduces eqs. 24-25", list(b.noise_candidates),
                             note="Noise implied by each printed value of eqs. 24-25 (printed σ over ours at 1 nT): "
                                  + ", ".join(f"{k} {v:.4f} nT" for k, v in b.implied_noise_nT.items())))
    _intro(sec, res, "alignment")
    truth = res.alignment_truth
    mean_truth = None
    if truth is not None:
        mean_truth = {k: float(np.mean(v)) for k, v in truth.items()
                      if k in ("alpha_deg", "beta_deg", "gamma_deg", "dx_m", "dy_m", "dz_m")}
    sec.table(alignment_table(doc, mean_truth))
    if isinstance(doc.get("series"), list) and doc["series"] and "trend" in doc:
        _fig(sec, "inflight_alignment_series", "Recovered alignment time series"
             + (" with the simulated truth" if truth else ""), ri.figure_alignment_series(doc, truth))
    if any("joint_residual_nT_per_A" in e for e in doc.get("events", [])):
        _fig(sec, "inflight_alignment_residuals", "Residuals of the joint fit per event: observed minus modelled "
             "coil field per ampere", ri.figure_alignment_residuals(doc))
    return sec


def inflight_offsets_section(report: Report, res: CalibrationResults) -> Section:
    """In-flight zero offsets from the natural field (OFFSETS.json of ``fluxcal offset inflight``)."""
    d = res.inflight_offsets
    assert d is not None
    sec = report.section("In-flight zero offsets from the natural field", anchor="inflight-offsets")
    _intro(sec, res, "inflight_offsets")
    sec.text(f"Method {d.get('method', '?')}: {d.get('intervals_used', '?')} of {d.get('intervals_total', '?')} "
             f"intervals of {number(d.get('interval_s'), 3)} s combined, valid {d.get('valid_from', '?')} to "
             f"{d.get('valid_to', '?')}; Birge ratio (χ²/dof of the intervals about the mean, as a ratio of "
             f"standard deviations) {number(d.get('birge_ratio'), 3)}. {d.get('message', '')}".strip())
    rows = [[f"range-{r} {a}", value_sigma(v["offset_nT"][a], v.get("offset_sigma_nT", {}).get(a))]
             for r, v in sorted(d.get("ranges", {}).items()) for a in "xyz"]
    sec.table(Table("In-flight zero offsets (nT), in the frame of the input vectors", ["", "offset ± 1σ"], rows))
    if isinstance(d.get("intervals"), list) and d["intervals"]:
        _fig(sec, "inflight_offset_intervals", "Offset of each interval (used and rejected) with the combined value "
             "and its ±3σ band: the residuals of the combination", rio.figure_offset_document(d))
    return sec


def scalar_section(report: Report, res: CalibrationResults) -> Section:
    """The scalar calibration (SCALAR.json): parameters, determined combinations, |B| − F before and after."""
    d = res.scalar
    assert d is not None
    sec = report.section("Scalar calibration against a scalar reference", anchor="scalar")
    _intro(sec, res, "scalar")
    sec.text(f"{d.get('samples', '?')} samples, {d.get('valid_from', '?')} to {d.get('valid_to', '?')}; condition "
             f"number {number(d.get('condition_number'), 3)}. {d.get('message', '')}".strip())
    free = set(d.get("free", []))
    rows = [[k, value_sigma(v, d.get("sigma", {}).get(k)), k in free] for k, v in d.get("parameters", {}).items()]
    sec.table(Table("Scalar-calibration parameters", ["parameter", "value ± 1σ", "free"], rows))
    keys = ("residual_mean_nT_before", "residual_std_nT_before", "residual_mean_nT_after", "residual_std_nT_after")
    if all(k in d for k in keys):
        sec.table(Table("|B| − F before and after the calibration (nT)", ["", "mean", "standard deviation"],
                        [["before", d[keys[0]], d[keys[1]]], ["after", d[keys[2]], d[keys[3]]]]))
    det = d.get("determined") or []
    if det:
        sec.table(Table("Parameter combinations the data determine (nT equivalent)", ["combination", "value ± 1σ"],
                        [[" ".join(f"{c:+.2f}·{k}" for k, c in x["combination"].items()),
                          value_sigma(x["value_nT"], x["sigma_nT"])] for x in det]))
    if d.get("undetermined"):
        sec.text(f"{len(d['undetermined'])} parameter combination(s) the data cannot determine are held at their "
                 "prior values.", "note")
    return sec


def mean_reported_sigmas(l1: Any) -> tuple[np.ndarray, np.ndarray | None]:
    """Mean reported one-sigma of the good samples, spacecraft frame, nT, shape (3,) each.

    Returns the calibration-only σ (``B_sc_sigma``; the pass/fail overview's quantity) and the total
    σ (``B_sc_sigma_total``: calibration and sensor noise; None when the L1 carries none).
    """
    good = l1.good
    cal = np.nanmean(np.asarray(l1.sigma_sc)[good], axis=0)
    tot = getattr(l1, "sigma_total_sc", None)
    return cal, (None if tot is None else np.nanmean(np.asarray(tot)[good], axis=0))


def telemetry_section(report: Report, res: CalibrationResults) -> Section:
    """The L1 plot (field, quality, sigma) and, with a known truth, the end-to-end accuracy."""
    l1 = res.l1
    assert l1 is not None
    acc = res.accuracy
    sec = report.section("End-to-end accuracy: a calibrated day of orbit telemetry" if acc is not None
                         else "Calibrated telemetry (L1)", anchor="telemetry")
    _intro(sec, res, "telemetry")
    good = l1.good
    flags = l1.flag_counts()
    sec.table(Table("Quality flags", ["flag", "samples"], [[k, v] for k, v in flags.items()]
                    + [["good (quality = 0)", int(good.sum())], ["all samples", int(good.size)]]))
    _fig(sec, "l1_overview", "The calibrated L1 file: field (spacecraft frame), quality flags and reported σ "
         "against UTC", rt.figure_l1(l1))
    if acc is not None:
        cal_sigma, total_sigma = mean_reported_sigmas(l1)
        header = ["component", "rms error (all)", f"systematic rms ({acc.average_s:g}-s means)",
                  "mean reported σ, calibration only (B_sc_sigma)"]
        cols = [cal_sigma]
        if total_sigma is not None:
            header.append("mean reported σ, total: calibration and sensor noise (B_sc_sigma_total)")
            cols.append(total_sigma)
        sec.table(Table("End-to-end accuracy of the calibrated field in the spacecraft frame, quality = 0 samples "
                        "(nT)", [*header, "goal"],
                        [[c, float(acc.rms_nT[i]), float(acc.systematic_rms_nT[i]), *[float(v[i]) for v in cols],
                          0.1] for i, c in enumerate("xyz")], fmt="{:.4f}",
                        note=f"{acc.good:,} good samples of {acc.samples:,}; flagged: {flags}. Computed from the "
                             "output file against the simulation's truth, not typed in. The pass/fail overview's "
                             "mean reported σ is the largest calibration-only one; the rms error, which includes "
                             "the sensor noise, compares with the total one."))
        pulls = [("std of (L1 − truth) / σ_total", getattr(acc, "pull_std_total", None),
                  "total error (calibration and sensor noise) against the total σ"),
                 ("std of (L1 − truth − sensor noise) / σ_calibration", getattr(acc, "pull_std_calibration", None),
                  "calibration-only error (the simulated sensor noise removed) against the calibration-only σ; "
                  "the day shares one draw of the calibration errors, so its spread over the day is no coverage "
                  "test (over demo seeds: python -m fluxcal.demo_sigma)")]
        rows = [[name, *[float(v[i]) for i in range(3)], meaning] for name, v, meaning in pulls
                if v is not None and np.all(np.isfinite(v))]
        if rows:
            sec.table(Table("Sigma checks: standardized errors of the good samples, spacecraft frame (total: near 1 "
                            "when the σ is honest)", ["check", "x", "y", "z", "what it checks"], rows, fmt="{:.3f}",
                            note="The truth and the simulated sensor noise are written beside the inputs "
                                 "(inputs/telemetry/truth.npz)."))
        _fig(sec, "telemetry_day", "Calibrated field (spacecraft frame) against the truth, and its error",
             rt.figure_truth_comparison(l1, acc))
    return sec


def build_report(res: CalibrationResults, intro: str = "") -> Report:
    """The whole report of ``res``: provenance, overview, adopted calibration, then one section per step."""
    rep = Report(res.title, intro)
    provenance_section(rep, res)
    overview_section(rep, res.requirements)
    adopted_calibration_section(rep, res)
    if res.ground is not None:
        ground_section(rep, res)
    if res.offsets is not None:
        offsets_section(rep, res)
    if res.coil_models or res.truncation is not None or res.coil_paper is not None:
        coils_section(rep, res)
    if res.alignment is not None:
        alignment_section(rep, res)
    if res.inflight_offsets is not None:
        inflight_offsets_section(rep, res)
    if res.scalar is not None:
        scalar_section(rep, res)
    if res.l1 is not None:
        telemetry_section(rep, res)
    return rep
