"""The main job end to end (quick size): every step's files, the report, and its accuracy figure."""

from __future__ import annotations

import json
import re
import tomllib

import numpy as np
import pytest

from fluxcal.demo import run_demo
from fluxcal.report.browser import check_in_browser
from tests.catalogue.harness import run_cli
from tests.unit.test_report_html import require_chromium

FIGURES = ["fig3_linearity", "fig5_offset_temperature", "fig6_sensitivity_temperature", "fig8_truncation",
           "fig9_field_map", "inflight_alignment_series", "telemetry_day", "ground_nonlinearity", "coil_a_residuals",
           "coil_b_residuals", "inflight_alignment_residuals", "l1_overview"]
TABLES = ["Table 3", "Table 4", "Table 5", "Table 6", "Table 7", "Table 9: Gauss coefficients of SAM-C(A)",
          "Table 9: Gauss coefficients of SAM-C(B)", "Error budget", "End-to-end accuracy", "Requirements",
          "Report provenance", "Input files and their SHA-256 checksums", "Ground fit quality per range",
          "Offset fit quality per range", "Range 0", "Range 3", "Quality flags"]

# the demo's run (the README's quick start 1, quick size) is the slow tier's (scripts/test.sh)
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    return run_demo(out, seed=2007, quick=True, progress=False)


def test_demo_writes_every_calibration_in_the_contract_format(demo):
    f = demo.files
    res = json.loads(f["ground"].read_text())
    assert set(res) >= {"ranges", "average", "interaxis_deg"} and res["average"]["ranges_used"] == [1, 2, 3]
    offs = json.loads(f["offsets"].read_text())
    assert all(set(v) >= {"offset_nT", "offset_sigma_nT", "temperature_dependence_significant"}
               for v in offs["ranges"].values())
    model = tomllib.loads(f["coil_A"].read_text())
    assert model["reference_radius_m"] == 2.1 and len(model["coefficients_sigma"]) == len(model["coefficients"])
    al = json.loads(f["alignment"].read_text())
    assert {"alpha_deg", "beta_deg", "gamma_deg", "sigma", "chi2_reduced", "events"} <= set(al)
    assert f["l1"].stat().st_size > 0 and f["store"].stat().st_size > 0
    assert json.loads((demo.report.parent / "summary.json").read_text())["telemetry_samples"] > 0


def test_demo_end_to_end_accuracy_is_computed_and_meets_the_goal(demo):
    """The paper's goal: about 0.1 nT. Computed from the output CDF against the simulation's truth."""
    s = demo.summary
    assert len(s["end_to_end_rms_nT"]) == 3
    assert max(s["end_to_end_rms_nT"]) <= 0.1
    assert max(s["end_to_end_systematic_rms_nT"]) <= 0.05
    # every saturated sample the simulator produced is flagged
    assert s["telemetry_flagged"].get("SATURATED", 0) >= s["saturated_samples_simulated"] > 0
    assert s["sensitivity_diagnosis"] == "rotation"


def test_demo_writes_the_telemetry_truth_and_checks_each_sigma_against_its_own_error(demo):
    """inputs/telemetry/truth.npz: the true field (both frames) and the field plus the sensor noise; from the
    file alone the total and the calibration-only pulls are the summary's, and they differ as they must: the
    calibration-only σ against the total error (sensor noise included) is far too small."""
    from fluxcal.pipeline.l1 import read_l1

    tr = np.load(demo.files["l1"].parent.parent / "inputs" / "telemetry" / "truth.npz")
    l1 = read_l1(demo.files["l1"])
    assert np.array_equal(tr["time_ns"], l1.time.astype("datetime64[ns]").astype(np.int64))
    g = l1.good
    # the sensor-mirror truth is the spacecraft truth rotated: same magnitude (float32 storage, ~1e-6 nT)
    np.testing.assert_allclose(np.linalg.norm(tr["b_sensor_nT"], axis=1), np.linalg.norm(tr["b_sc_nT"], axis=1),
                               atol=1e-4)
    noise = (tr["b_sc_seen_nT"] - tr["b_sc_nT"]).astype(float)
    assert abs(noise.std() / float(tr["noise_nT"]) - 1) < 0.01
    total = np.std((l1.b_sc[g] - tr["b_sc_nT"][g]) / l1.sigma_total_sc[g], axis=0)
    cal = np.std((l1.b_sc[g] - tr["b_sc_seen_nT"][g]) / l1.sigma_sc[g], axis=0)
    s = demo.summary
    np.testing.assert_allclose(total, s["pull_std_total"], rtol=1e-4)
    np.testing.assert_allclose(cal, s["pull_std_calibration"], rtol=1e-4)
    assert np.all((total > 0.8) & (total < 1.2)), total
    # the calibration error is systematic (few independent values in a day): within a factor 1.5 of its σ
    # (quick: 0.33 / 0.65 / 0.81; the full day: 1.30 / 0.84 / 0.87)
    assert np.all(cal < 1.5), cal
    wrong = np.std((l1.b_sc[g] - tr["b_sc_nT"][g]) / l1.sigma_sc[g], axis=0)
    assert np.all(wrong > 1.5), wrong                                  # sensor noise is not in σ_calibration
    html = demo.report.read_text() if demo.report.suffix == ".html" else ""
    assert not html or "std of (L1 − truth − sensor noise) / σ_calibration" in html


def test_report_holds_every_table_and_figure(demo):
    html = demo.report.read_text()
    for t in TABLES:
        assert t in html, t
    for name in FIGURES:
        assert (demo.report.parent / "figures" / f"{name}.png").stat().st_size > 1000
        assert f'id="fig-{name}"' in html
    # the accuracy table is the last section of the report; provenance and the overview come first
    assert html.rfind("End-to-end accuracy") > html.rfind("In-flight alignment")
    assert html.find('id="provenance"') < html.find('id="overview"') < html.find('id="adopted"') < html.find("Table 3")
    # no uncertainty printed as zero, no raw exponent floats
    assert "± 0.000<" not in html and "± 0.000 " not in html
    assert not re.search(r"<td[^>]*>[-−]?\d\.\d+e[-+]\d\d", html)


def test_report_overview_states_every_requirement(demo):
    """The pass/fail overview has one row per requirement, with the end-to-end accuracy passing."""
    html = demo.report.read_text()
    overview = html[html.find('id="overview"'):html.find('id="adopted"')]
    assert overview.count("<tr>") - 1 == overview.count('class="badge ')
    assert 'class="badge fail"' not in overview
    assert "calibrated field minus truth" in overview
    for seed in (2007, 2008, 2009, 2010):
        assert re.search(rf"<td[^>]*>{seed}</td>", html), seed


@pytest.mark.browser
def test_report_renders_in_chromium_without_errors(demo, artifacts_dir):
    require_chromium()
    res = check_in_browser(demo.report, artifacts_dir / "demo-report.png")
    assert res.check == "ok"
    assert res.console_errors == []
    # the pass/fail overview and the provenance are on the rendered page
    assert res.overview_rows == demo.report.read_text().split('id="overview"')[1].split("</table>")[0].count("<tr>") - 1
    assert res.overview_rows >= 10 and res.provenance_rows >= 10
    assert res.broken == 0 and res.figures == demo.report.read_text().count("<figure")
    assert res.tables == demo.report.read_text().count("<table>")
    assert res.screenshot is not None and res.screenshot.stat().st_size > 10_000


def test_report_command_rebuilds_from_user_files(demo, tmp_path):
    d = demo.report.parent
    r = run_cli(["report", "--out", tmp_path / "rep", "--ground", d / "calibrations" / "RESULT.json",
                 "--ground-campaign", d / "inputs" / "ground" / "CAMPAIGN.toml",
                 "--offsets", d / "calibrations" / "OFFSETS.json",
                 "--coil-model", f"A={d / 'calibrations' / 'SAMC-A.toml'}",
                 "--alignment", d / "calibrations" / "ALIGNMENT.json", "--l1", d / "l1" / "selene_lmag_l1_day.cdf"])
    assert r.code == 0, r.stderr
    html = (tmp_path / "rep" / "report.html").read_text()
    assert "Table 3" in html and "Table 7" in html and "Quality flags" in html
    assert (tmp_path / "rep" / "figures" / "fig3_linearity.png").exists()
    assert (tmp_path / "rep" / "figures" / "l1_overview.png").exists()
    # provenance: every input file with its checksum
    import hashlib

    for f in ("RESULT.json", "OFFSETS.json", "ALIGNMENT.json", "SAMC-A.toml"):
        digest = hashlib.sha256((d / "calibrations" / f).read_bytes()).hexdigest()
        assert digest in html, f
    assert 'id="overview"' in html and 'class="badge pass"' in html


def test_report_command_refits_with_the_recorded_settings(demo, tmp_path):
    """Figs. 5-6 of `fluxcal report` are refitted with OFFSETS.json's settings: the same offsets as the file."""
    from fluxcal.calibration.documents import read_json
    from fluxcal.experiments.offsets import refit_for_figures

    d = demo.report.parent
    doc = read_json(d / "calibrations" / "OFFSETS.json")
    refit = refit_for_figures(doc, d / "calibrations" / "RESULT.json", d / "inputs" / "shield" / "campaign.toml")
    for r, fit in refit.fits.items():
        np.testing.assert_allclose(fit.reported.offset_nT, [doc["ranges"][str(r)]["offset_nT"][a] for a in "xyz"],
                                   rtol=0, atol=1e-12)


@pytest.mark.browser
def test_user_files_report_renders_in_chromium_with_overview_and_provenance(demo, tmp_path, artifacts_dir):
    """`fluxcal report` on the demo's calibration files, rendered: every figure decodes, no console error,
    the pass/fail overview and the provenance (one row per input file and its data) are on the page."""
    require_chromium()
    d = demo.report.parent
    cal = d / "calibrations"
    r = run_cli(["report", "--out", tmp_path / "rep", "--ground", cal / "RESULT.json",
                 "--offsets", cal / "OFFSETS.json", "--shield-campaign", d / "inputs" / "shield" / "campaign.toml",
                 "--coil-model", f"A={cal / 'SAMC-A.toml'}", "--alignment", cal / "ALIGNMENT.json",
                 "--l1", d / "l1" / "selene_lmag_l1_day.cdf"])
    assert r.code == 0, r.stderr
    page = tmp_path / "rep" / "report.html"
    res = check_in_browser(page, artifacts_dir / "user-files-report.png")
    assert res.check == "ok" and res.console_errors == [] and res.broken == 0
    html = page.read_text()
    assert res.overview_rows == html.split('id="overview"')[1].split("</table>")[0].count("<tr>") - 1 >= 8
    # provenance: the item rows plus one row per input file (the shield campaign brings its data file)
    assert res.provenance_rows >= 5 + 6
    assert res.screenshot is not None and res.screenshot.stat().st_size > 10_000


def test_report_command_refuses_no_input(tmp_path):
    r = run_cli(["report", "--out", tmp_path / "rep"])
    assert r.code == 2 and "at least one of" in r.stderr
    assert not (tmp_path / "rep").exists()


def test_orbit_field_is_deterministic_and_in_range_0():
    from fluxcal.demo import orbit_field

    t = np.arange(0, 7200.0, 1.0)
    a, b = orbit_field(t, 1), orbit_field(t, 1)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a).max() < 64.0
