"""The report's building blocks: number formatting, the overview's requirements, the L1 reader,
provenance checksums, human tables, and a whole report drawn from result objects only."""

from __future__ import annotations

import hashlib
import json
import math
import re

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fluxcal._results import covariance_by_name
from fluxcal.experiments.provenance import make_provenance
from fluxcal.experiments.requirements import FAIL, NOT_RESOLVED, PASS, chi2_limit, requirements_of
from fluxcal.experiments.results import CalibrationResults, with_requirements
from fluxcal.pipeline.l1 import read_l1
from fluxcal.report.build import build_report, rows_table
from fluxcal.report.html import Table, drop_empty_columns
from fluxcal.report.numbers import number, value_sigma

_NUM = re.compile(r"^\(?(−?[0-9.]+) ± ([0-9.]+)\)?(?: × 10([⁻⁰¹²³⁴⁵⁶⁷⁸⁹]+))?$")
_SUP = str.maketrans("⁻⁰¹²³⁴⁵⁶⁷⁸⁹", "-0123456789")


def _parse(text: str) -> tuple[float, float]:
    m = _NUM.match(text)
    assert m, text
    scale = 10.0 ** int(m.group(3).translate(_SUP)) if m.group(3) else 1.0
    return float(m.group(1).replace("−", "-")) * scale, float(m.group(2)) * scale


@given(st.floats(-1e6, 1e6, allow_nan=False), st.floats(1e-9, 1e5))
def test_value_sigma_rounds_sigma_to_two_digits_and_the_value_to_match(v, s):
    text = value_sigma(v, s)
    pv, ps = _parse(text)
    # the sigma keeps two significant digits; the value is rounded at the sigma's last digit
    step = 10.0 ** (math.floor(math.log10(s)) - 1)
    assert ps == pytest.approx(s, abs=0.51 * step + 1e-12 * s)
    assert abs(pv - v) <= 0.51 * step + 1e-9 * max(abs(v), s)
    assert ps > 0                                    # never "± 0.000" for a non-zero sigma


@pytest.mark.parametrize(("v", "s", "text"), [
    (0.32700201, 0.01564744, "0.327 ± 0.016"),
    (0.00229115, 2.1e-06, "(2.2912 ± 0.0021) × 10⁻³"),
    (-1.7042, 0.0068, "−1.7042 ± 0.0068"),
    (223.04622, 0.0032066, "223.0462 ± 0.0032"),
    (0.0, 0.0, "0 (held)"),
    (1.5, None, "1.500"),
])
def test_value_sigma_examples(v, s, text):
    assert value_sigma(v, s) == text


def test_number_avoids_raw_exponents():
    assert number(5.68234e-06) == "5.682 × 10⁻⁶"
    assert number(2417.3) == "2417"
    assert number(-0.0229) == "−0.02290"
    assert "e" not in number(1.234e12)


def test_table_cells_print_no_negative_zero_and_no_raw_float():
    t = Table("t", ["a", "b"], [["x", -1e-9], ["y", 3.257e-08]])
    assert t.cell(-1e-9) == "−1 × 10⁻⁹" and t.cell(17.0) == "17" and t.cell(0.07690) == "0.0769"
    assert Table("t", ["a"], [], fmt="{:+.3f}").cell(-1e-9) == "0.000"
    assert "e-08" not in t.cell(3.257e-08)


def test_covariance_by_name():
    cov = np.array([[4.0, 1.5], [1.5, 9.0]])
    assert covariance_by_name(["a", "b"], cov, "a", "b") == 1.5
    assert covariance_by_name(["a", "b"], cov, "b") == 9.0
    with pytest.raises(KeyError, match="parameters: a, b"):
        covariance_by_name(["a", "b"], cov, "c")


def test_empty_columns_are_dropped_and_headers_are_words():
    t = rows_table("c", [{"quantity": "q", "ours": 1.0, "paper": None, "agrees": True}])
    assert t.header == ["quantity", "ours", "agrees with the print"]
    t2 = drop_empty_columns(Table("c", ["", "x", "y"], [["r", None, 1], ["s", None, 2]]))
    assert t2.header == ["", "y"] and t2.rows == [["r", 1], ["s", 2]]


def test_chi2_limit_and_requirement_statuses():
    assert chi2_limit(200) == pytest.approx(1 + 3 * math.sqrt(0.01))
    ground = {"average": {"ranges_used": [1], "sensor_angles_sigma_deg": {"phi_x": 0.02},
                          "coil_angles_sigma_deg": {"varphi_x": 0.15}},
              "ranges": {"0": {"max_nonlinearity": 0.02, "linearity_verdict": "not resolved",
                               "lack_of_fit_chi2_reduced": 3.0, "setups": ["1", "2", "3"]},
                         "1": {"max_nonlinearity": 5e-4, "linearity_verdict": "within spec"},
                         "2": {"max_nonlinearity": 5e-3, "linearity_verdict": "out of spec"}}}
    reqs = requirements_of(ground=ground)
    status = [r.status for r in reqs]
    # angle sigma 0.15 deg > 0.1: fail; range-0 linearity unresolved; its chi2 3.0 > limit: fail; range-1 pass
    assert status == [FAIL, NOT_RESOLVED, FAIL, PASS, FAIL]
    assert reqs[0].measured == 0.15 and reqs[0].limit == 0.1
    assert reqs[2].limit == pytest.approx(chi2_limit(9 * 3 - 15))


def _write_l1(tmp_path, suffix):
    from fluxcal.pipeline.writers import open_writer

    n = 50
    g = np.random.default_rng(3)
    chunk = {"time_ns": np.datetime64("2008-01-01T00:00:00", "ns").astype(np.int64) + np.arange(n) * 31_250_000,
             "b_sensor": g.normal(size=(n, 3)), "b_sc": g.normal(size=(n, 3)),
             "sigma_sensor": np.abs(g.normal(size=(n, 3))), "sigma_sc": np.abs(g.normal(size=(n, 3))),
             "quality": np.where(np.arange(n) % 7 == 0, 1, 0).astype(np.uint16), "range": np.arange(n) % 2}
    chunk["sigma_total_sensor"] = np.hypot(chunk["sigma_sensor"], 0.1)
    chunk["sigma_total_sc"] = np.hypot(chunk["sigma_sc"], 0.1)
    chunk["b_sc"][3] = np.nan
    path = tmp_path / f"l1{suffix}"
    w = open_writer(path)
    w.write(chunk)
    w.close()
    return path, chunk


@pytest.mark.parametrize("suffix", [".cdf", ".csv", ".nc"])
def test_l1_reader_reads_back_what_the_writers_wrote(tmp_path, suffix):
    path, c = _write_l1(tmp_path, suffix)
    d = read_l1(path)
    np.testing.assert_array_equal(d.time.astype(np.int64), c["time_ns"])
    tol = 1e-6 if suffix == ".csv" else 0.0
    np.testing.assert_allclose(d.b_sc, c["b_sc"], atol=tol, equal_nan=True)
    np.testing.assert_allclose(d.b_sensor, c["b_sensor"], atol=tol)
    # sigmas: the CSV's 4 digits; the CDF's and the NetCDF's float32 (half an ulp)
    srtol = 1e-3 if suffix == ".csv" else np.finfo(np.float32).eps / 2
    np.testing.assert_allclose(d.sigma_sc, c["sigma_sc"], rtol=srtol)
    for key in ("sigma_total_sensor", "sigma_total_sc"):  # the total sigma (calibration and sensor noise)
        np.testing.assert_allclose(getattr(d, key), c[key], rtol=srtol)
    np.testing.assert_array_equal(d.quality, c["quality"])
    np.testing.assert_array_equal(d.range_index, c["range"])
    assert d.flag_counts() == {"SATURATED": int(np.count_nonzero(c["quality"]))}


def test_provenance_records_each_file_and_the_data_it_names(tmp_path):
    (tmp_path / "map.csv").write_text("a\n1\n", encoding="utf-8")
    (tmp_path / "map.toml").write_text('data = "map.csv"\n', encoding="utf-8")
    p = make_provenance({"coil map": tmp_path / "map.toml", "none": None}, {"sim": 3}, {"degree": 4})
    assert [f.role for f in p.inputs] == ["coil map", "coil map data"]
    assert p.inputs[1].sha256 == hashlib.sha256(b"a\n1\n").hexdigest()
    assert p.seeds == {"sim": 3} and re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", p.created_utc)


def test_a_report_from_documents_only_has_overview_provenance_and_adopted_calibration(tmp_path):
    angles = ("phi_x", "phi_y", "phi_z", "theta_x", "theta_y", "theta_z")
    coil = ("varphi_x", "varphi_y", "varphi_z", "lambda_x", "lambda_y", "lambda_z")
    ground = {"instrument": "selene-lmag",
              "ranges": {"1": {"sensitivity_nT_per_digit": {"x": 0.00917, "y": 0.00932, "z": 0.00914},
                               "sensitivity_sigma": {"x": 1e-6, "y": 3e-6, "z": 2e-6},
                               "sensor_angles_deg": dict.fromkeys(("phi_x", "phi_y", "phi_z", "theta_x", "theta_y",
                                                                    "theta_z"), 0.1),
                               "sensor_angles_sigma_deg": dict.fromkeys(("phi_x", "phi_y", "phi_z", "theta_x",
                                                                          "theta_y", "theta_z"), 0.01),
                               "coil_angles_deg": dict.fromkeys(("varphi_x", "varphi_y", "varphi_z", "lambda_x",
                                                                  "lambda_y", "lambda_z"), 0.1),
                               "coil_angles_sigma_deg": dict.fromkeys(("varphi_x", "varphi_y", "varphi_z",
                                                                        "lambda_x", "lambda_y", "lambda_z"), 0.01),
                               "used_in_average": True}},
              "average": {"ranges_used": [1], "sensor_angles_deg": dict.fromkeys(angles, 0.1),
                          "sensor_angles_sigma_deg": dict.fromkeys(angles, 0.01),
                          "coil_angles_deg": dict.fromkeys(coil, 0.1),
                          "coil_angles_sigma_deg": dict.fromkeys(coil, 0.01)},
              "interaxis_deg": {"sensor": {"xy": 90.0, "yz": 90.0, "zx": 90.0},
                                "coil": {"xy": 90.0, "yz": 90.0, "zx": 90.0}}}
    f = tmp_path / "RESULT.json"
    f.write_text(json.dumps(ground), encoding="utf-8")
    res = with_requirements(CalibrationResults("t", make_provenance({"ground result": f}), ground=ground))
    html = build_report(res).to_html()
    assert html.find('id="provenance"') < html.find('id="overview"') < html.find('id="adopted"')
    assert hashlib.sha256(f.read_bytes()).hexdigest() in html
    assert "(9.1700 ± 0.0010) × 10⁻³" in html       # the adopted sensitivity of range 1, x
    assert 'class="badge pass"' in html
