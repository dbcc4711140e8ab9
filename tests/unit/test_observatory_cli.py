"""`fluxcal observatory absolutes` and the IBFV 2.00 baseline file (issue 23)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fluxcal.observatory.absolutes import reduce_readings
from fluxcal.observatory.baselines import adopted_daily, baseline_series, read_ibfv
from fluxcal.observatory.readings import parse_readings, read_readings
from tests.catalogue.harness import run_cli

DATA = Path(__file__).resolve().parents[1] / "data" / "observatory" / "usgs-bou"


def test_absolutes_command_writes_readings_with_absolutes_and_ibfv(tmp_path):
    out, blv = tmp_path / "abs.json", tmp_path / "BOU2019.blv"
    res = run_cli(["observatory", "absolutes", DATA / "BOU20191001.json", "--out", out, "--ibfv", blv])
    assert res.code == 0, res.stderr
    assert "80 of 84 readings reduced" in res.stdout and "readings 41, 42, 43, 74" in res.stdout
    doc = json.loads(out.read_text())
    assert len(doc) == 84
    # the output is a reading file again (USGS's layout), with the contract's absolutes
    again = parse_readings(doc, "abs.json")
    usgs = read_readings(DATA / "BOU20191001.json")
    a, u = again[0].absolute("H"), usgs[0].absolute("H")
    assert a.baseline == pytest.approx(u.baseline, abs=1e-3) and a.sigma > 0
    contract_keys = {"element", "absolute", "baseline", "sigma", "starttime", "endtime", "valid"}
    assert doc[0]["absolutes"][0]["element"] == "D"
    assert set(doc[0]["absolutes"][0]) == contract_keys | {"baseline_usgs"}  # D: USGS's convention beside
    assert set(doc[0]["absolutes"][1]) == contract_keys
    assert doc[41]["reduction"]["status"] == "blank" and doc[41]["absolutes"][1]["baseline"] is None
    # IBFV 2.00: fixed line lengths, the observed baselines of 2019 (D in minutes), adopted days
    lines = blv.read_text().splitlines()
    assert lines[0] == "HDZF 20737 51790 BOU 2019"
    sep = [i for i, ln in enumerate(lines) if ln == "*"]
    assert len(sep) == 2 and all(len(ln) == 43 for ln in lines[1:sep[0]])
    assert all(len(ln) == 53 for ln in lines[sep[0] + 1:sep[1]]) and sep[1] - sep[0] - 1 == 365
    assert all(len(ln) <= 53 for ln in lines[sep[1] + 1:])
    ib = read_ibfv(blv)
    red = reduce_readings(usgs)
    series = baseline_series(red)
    in_2019 = [i for i, t in enumerate(series.time) if t.year == 2019]
    assert ib["observed"].shape[0] == len(in_2019)
    first = in_2019[0]
    assert ib["observed"][0, 1] == pytest.approx(series.baseline["H"][first], abs=0.005)
    assert ib["observed"][0, 2] == pytest.approx(series.baseline["D"][first] * 60, abs=0.005)
    assert np.isnan(ib["observed"][:, 4]).all()  # scalar F baseline: not observed
    adopted = adopted_daily(series, 2019)
    np.testing.assert_allclose(ib["adopted"][:, 1], np.round(adopted["H"], 2), atol=0.006)
    assert np.isnan(ib["adopted"][0, 1]) and not np.isnan(ib["adopted"][-1, 1])  # Jan 2019 before any reading


def test_json_and_overwrite(tmp_path):
    out = tmp_path / "abs.json"
    argv = ["observatory", "absolutes", DATA / "BOU20190702.json", "--out", out, "--json"]
    res = run_cli(argv)
    assert res.code == 0 and json.loads(res.stdout)[0]["reduction"]["sigma_basis"] == "session: 4 sets, 9 dof"
    again = run_cli(argv)
    assert again.code == 2 and "--overwrite" in again.stderr
    assert run_cli([*argv, "--overwrite"]).code == 0


def test_adopted_baseline_is_linear_between_observed_days():
    red = reduce_readings(read_readings(DATA / "BOU20191001.json"))
    s = baseline_series(red)
    ad = adopted_daily(s, 2019)
    # on an observed day the adopted value is that day's mean of valid observations
    day = s.time[0].timetuple().tm_yday
    same = [i for i, t in enumerate(s.time) if t.date() == s.time[0].date() and s.valid["Z"][i]]
    assert ad["Z"][day - 1] == pytest.approx(np.mean(s.baseline["Z"][same]))


def test_report_has_the_observatory_section(tmp_path):
    pytest.importorskip("matplotlib")
    res = run_cli(["report", "--out", tmp_path / "rep", "--readings", DATA / "BOU20190702.json"])
    assert res.code == 0, res.stderr
    page = (tmp_path / "rep" / "report.html").read_text()
    assert "Observatory baselines from DI-flux readings (BOU20190702.json)" in page
    assert "fluxcal against the absolutes stored in the file" in page and "Observed baselines" in page
    assert (tmp_path / "rep" / "figures" / "observatory_baselines.png").stat().st_size > 10_000


def test_info_names_readings_absolutes_and_ibfv(tmp_path):
    out, blv = tmp_path / "abs.json", tmp_path / "BOU2019.blv"
    assert run_cli(["observatory", "absolutes", DATA / "BOU20190702.json", "--out", out, "--ibfv", blv]).code == 0
    res = run_cli(["info", DATA / "BOU20190702.json", "--json"])
    d = json.loads(res.stdout)
    assert d["kind"] == "observatory DI-flux readings (READINGS.json)" and d["summary"]["readings"] == 4
    d = json.loads(run_cli(["info", out, "--json"]).stdout)
    assert d["kind"].startswith("observatory absolutes") and d["summary"]["reduced_by_fluxcal"] == 4
    d = json.loads(run_cli(["info", blv, "--json"]).stdout)
    assert d["kind"] == "INTERMAGNET baseline file (IBFV 2.00)" and d["summary"]["year"] == 2019
    assert d["summary"]["observed"] == 4 and d["summary"]["adopted_days"] == 365
