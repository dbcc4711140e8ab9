"""CLI tests of ``fluxcal inflight budget``, ``inflight fit`` and ``simulate samc`` (CONTRACT section 4)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.catalogue.harness import run_cli

PARAMS = ["alpha_deg", "beta_deg", "gamma_deg", "dx_m", "dy_m", "dz_m"]


def _check_alignment(d: dict) -> None:
    """The contract's ALIGNMENT.json keys (mirrors the shared checker, which tests must not read)."""
    free = [k for k in PARAMS if k in d]
    assert {"alpha_deg", "beta_deg", "gamma_deg"} <= set(free)
    for k in free:
        assert isinstance(d[k], float) and isinstance(d["sigma"][k], float)
    assert isinstance(d["chi2_reduced"], float) and isinstance(d["events"], list)
    for e in d["events"]:
        assert "event" in e and all(k in e and k in e["sigma"] for k in free)
    assert d["instrument"] == "selene-lmag" and "fluxcal_version" in d
    assert d["covariance"]["parameters"] == free
    for s in d["series"]:
        assert {"event", "time", "valid_from", "valid_to", "alpha_deg", "beta_deg", "gamma_deg", "sigma"} <= set(s)


def test_budget_prints_the_contract_json() -> None:
    res = run_cli(["inflight", "budget"])
    assert res.code == 0, res.stderr
    d = json.loads(res.stdout)
    assert d["condition_number"] == pytest.approx(16.89, abs=0.01)
    assert len(d["singular_values"]) == 5
    assert set(d["sigma"]) == {"alpha_deg", "beta_deg", "gamma_deg", "dx_m", "dz_m"}
    assert d["noise_nT"] == 0.1 and d["instrument"] == "selene-lmag"


def test_budget_reproduces_eq_26_27_with_the_paper_noise() -> None:
    res = run_cli(["inflight", "budget", "--current", "2.6", "--noise-nT", str(0.1 / np.sqrt(2)),
                   "--samples", "288", "--free", "a,b,g,x,y,z"])
    d = json.loads(res.stdout)
    assert d["condition_number"] == pytest.approx(2417, rel=0.001)
    assert set(d["sigma"]) == set(PARAMS)
    res5 = json.loads(run_cli(["inflight", "budget", "--current", "2.6", "--noise-nT", str(0.1 / np.sqrt(2)),
                               "--samples", "288"]).stdout)
    assert res5["sigma"]["gamma_deg"] == pytest.approx(0.100, abs=0.001)
    assert res5["sigma"]["dx_m"] == pytest.approx(0.0040, abs=0.0001)


@pytest.mark.parametrize("utc", [True, False])
def test_simulate_then_fit(tmp_path: Path, utc: bool) -> None:
    ev = tmp_path / "EVENTS.csv"
    args = ["simulate", "samc", "--out", str(ev), "--events", "8", "--seed", "3"] + ([] if utc else ["--no-utc"])
    res = run_cli(args)
    assert res.code == 0, res.stderr
    truth = json.loads((tmp_path / "EVENTS-truth.json").read_text())
    assert truth["config"]["seed"] == 3 and len(truth["truth"]["alpha_deg"]) == 8
    out = tmp_path / "ALIGNMENT.json"
    res = run_cli(["inflight", "fit", str(ev), "--out", str(out)])
    assert res.code == 0, res.stderr
    d = json.loads(out.read_text())
    _check_alignment(d)
    assert "dy_m" not in d and len(d["events"]) == 8
    t_mean = np.mean(truth["truth"]["beta_deg"])
    assert abs(d["beta_deg"] - t_mean) < 4 * d["sigma"]["beta_deg"]
    if utc:
        assert d["series"][0]["time"].startswith("2008-01-01T00:0") and d["series"][1]["valid_from"].endswith("Z")
    else:
        assert d["series"][0]["time"] is None and d["series"][1]["valid_from_s"] > 0


def test_six_parameters_warn_on_one_line(tmp_path: Path) -> None:
    ev = tmp_path / "E.csv"
    run_cli(["simulate", "samc", "--out", str(ev), "--events", "3"])
    out = tmp_path / "A.json"
    res = run_cli(["inflight", "fit", str(ev), "--out", str(out), "--free", "a,b,g,x,y,z"])
    assert res.code == 0
    warn = [ln for ln in res.stderr.splitlines() if "ill-conditioned" in ln]
    assert len(warn) == 1 and "condition number 24" in warn[0]
    d = json.loads(out.read_text())
    assert set(PARAMS) <= set(d)


def test_help_has_examples() -> None:
    for cmd in (["inflight", "budget"], ["inflight", "fit"], ["simulate", "samc"]):
        res = run_cli([*cmd, "--help"])
        assert res.code == 0 and "example:" in res.stdout
