"""The report says what its numbers are (issue 21 item 5): one name per sigma, paths relative to the
report, no Markdown backticks, a range without a measured offset shown with the profile's nominal one."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from fluxcal.experiments.provenance import make_provenance
from fluxcal.experiments.requirements import l1_requirements
from fluxcal.experiments.results import CalibrationResults, with_requirements
from fluxcal.pipeline.l1 import read_l1
from fluxcal.pipeline.writers import open_writer
from fluxcal.profile import load_profile
from fluxcal.report.build import build_report, mean_reported_sigmas

ANGLES = ("phi_x", "phi_y", "phi_z", "theta_x", "theta_y", "theta_z")
COIL = ("varphi_x", "varphi_y", "varphi_z", "lambda_x", "lambda_y", "lambda_z")


def _ground(ranges: tuple[str, ...]) -> dict:
    prof = load_profile("selene-lmag")
    rng = {}
    for r in ranges:
        s = prof.ranges[int(r)]
        rng[r] = {"sensitivity_nT_per_digit": dict(zip("xyz", s.sensitivity.tolist())),
                  "sensitivity_sigma": dict(zip("xyz", s.sensitivity_sigma.tolist())),
                  "sensor_angles_deg": dict.fromkeys(ANGLES, 0.1),
                  "sensor_angles_sigma_deg": dict.fromkeys(ANGLES, 0.01),
                  "coil_angles_deg": dict.fromkeys(COIL, 0.1), "coil_angles_sigma_deg": dict.fromkeys(COIL, 0.01),
                  "used_in_average": True}
    return {"instrument": "selene-lmag", "ranges": rng,
            "average": {"ranges_used": [int(r) for r in ranges], "sensor_angles_deg": dict.fromkeys(ANGLES, 0.1),
                        "sensor_angles_sigma_deg": dict.fromkeys(ANGLES, 0.01),
                        "coil_angles_deg": dict.fromkeys(COIL, 0.1),
                        "coil_angles_sigma_deg": dict.fromkeys(COIL, 0.01)},
            "interaxis_deg": {"sensor": {"xy": 90.0, "yz": 90.0, "zx": 90.0},
                              "coil": {"xy": 90.0, "yz": 90.0, "zx": 90.0}}}


def _offsets(ranges: tuple[str, ...]) -> dict:
    return {"instrument": "selene-lmag", "reference_C": 20.0,
            "ranges": {r: {"offset_nT": {"x": 0.11, "y": -0.52, "z": -1.73},
                           "offset_sigma_nT": {"x": 0.02, "y": 0.02, "z": 0.03}} for r in ranges}}


def _page(tmp_path: Path, ground: dict, offsets: dict | None) -> tuple[str, Path]:
    src = tmp_path / "inputs" / "deep"
    src.mkdir(parents=True)
    g = src / "RESULT.json"
    g.write_text(json.dumps(ground), encoding="utf-8")
    files = {"ground result": g}
    if offsets is not None:
        o = src / "OFFSETS.json"
        o.write_text(json.dumps(offsets), encoding="utf-8")
        files["offsets"] = o
    res = with_requirements(CalibrationResults("t", make_provenance(files), ground=ground, offsets=offsets,
                                               instrument="selene-lmag"))
    out = tmp_path / "out" / "report"
    page = build_report(res, "Values `fluxcal apply` uses.").write(out)
    return page.read_text(encoding="utf-8"), out


def test_provenance_paths_are_relative_to_the_report_and_no_backtick_reaches_the_page(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path.parent)  # the working folder is neither the inputs' nor the report's
    html, out = _page(tmp_path, _ground(("1", "3")), _offsets(("1",)))
    cells = re.findall(r"<td>([^<]*RESULT\.json|[^<]*OFFSETS\.json)</td>", html)
    assert cells == ["../../inputs/deep/RESULT.json", "../../inputs/deep/OFFSETS.json"]
    assert (out / cells[0]).resolve() == (tmp_path / "inputs" / "deep" / "RESULT.json").resolve()
    assert str(tmp_path) not in html                       # no absolute path anywhere
    assert "`" not in html and "<code>fluxcal apply</code>" in html


def test_a_range_without_a_measured_offset_shows_the_profiles_nominal_and_says_so(tmp_path):
    html, _ = _page(tmp_path, _ground(("1", "3")), _offsets(("1",)))
    r3 = html[html.index("<caption>Range 3</caption>"):]
    r3 = r3[:r3.index("</table>") + 200]
    nominal = load_profile("selene-lmag").ranges[3]
    assert "zero offset (nT), the profile&#x27;s nominal value" in r3
    assert r3.count(f"{nominal.offset_nT[0]:.1f} ± {nominal.offset_sigma_nT[0]:.1f}") == 3   # 0.0 ± 2.0 x, y, z
    assert "OFFSETS.json has no offset for this range" in r3 and "nominal offset of the instrument profile" in r3
    r1 = html[html.index("<caption>Range 1</caption>"):]
    r1 = r1[:r1.index("</table>")]
    assert "nominal" not in r1 and "0.110 ± 0.020" in r1                                     # a measured one
    html2, _ = _page(tmp_path / "b", _ground(("1",)), None)
    assert "no OFFSETS.json was given" in html2 and "the profile&#x27;s nominal value" in html2


def test_the_pass_fail_sigma_is_the_calibration_only_one_and_says_so(tmp_path):
    n = 400
    g = np.random.default_rng(8)
    cal = np.abs(g.normal(0.015, 0.002, size=(n, 3)))
    chunk = {"time_ns": np.datetime64("2008-01-01T00:00:00", "ns").astype(np.int64) + np.arange(n) * 31_250_000,
             "b_sensor": g.normal(size=(n, 3)), "b_sc": g.normal(size=(n, 3)), "sigma_sensor": cal, "sigma_sc": cal,
             "sigma_total_sensor": np.hypot(cal, 0.03), "sigma_total_sc": np.hypot(cal, 0.03),
             "quality": np.where(np.arange(n) % 10 == 0, 1, 0).astype(np.uint16), "range": np.zeros(n, np.int64)}
    path = tmp_path / "l1.cdf"
    w = open_writer(path)
    w.write(chunk)
    w.close()
    l1 = read_l1(path)
    good = chunk["quality"] == 0
    c, t = mean_reported_sigmas(l1)
    # the L1 CDF stores sigmas as float32: each within half an ulp, so their mean too (plus float64 sums)
    rtol = np.finfo(np.float32).eps / 2 + 1e-12
    np.testing.assert_allclose(c, cal[good].mean(axis=0), rtol=rtol)
    np.testing.assert_allclose(t, np.hypot(cal, 0.03)[good].mean(axis=0), rtol=rtol)
    assert np.all(t > c + 0.01)                               # the two sigmas differ: each must be named
    (req,) = l1_requirements(l1)
    assert "calibration-only" in req.name and "B_sc_sigma" in req.name
    assert req.measured == float(np.max(c))
