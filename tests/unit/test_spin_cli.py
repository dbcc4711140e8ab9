"""The spin commands end to end: simulate spinner -> spin fit (CSV and CDF) -> spin gradiometry --apply."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fluxcal.spin import K_NAMES, read_spin_data
from tests.catalogue.harness import run_cli


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    d = tmp_path_factory.mktemp("spinner")
    res = run_cli(["simulate", "spinner", "--out", str(d / "sim"), "--seed", "5", "--hours", "2",
                   "--spin-period-s", "12"])
    assert res.code == 0, res.stderr
    return d


def test_the_simulator_writes_two_sensors_and_the_truth_and_never_over_a_file(sim):
    names = sorted(p.name for p in (sim / "sim").iterdir())
    assert names == ["inboard.csv", "outboard.csv", "truth.json"]
    before = (sim / "sim" / "outboard.csv").read_bytes()
    res = run_cli(["simulate", "spinner", "--out", str(sim / "sim"), "--seed", "6"])
    assert res.code == 2 and "--overwrite" in res.stderr
    assert (sim / "sim" / "outboard.csv").read_bytes() == before
    truth = json.loads((sim / "sim" / "truth.json").read_text())
    assert set(truth["sensors"]) == {"outboard", "inboard"} and 0 < truth["kappa"] < 1


@pytest.mark.parametrize("fmt", ["csv", "cdf"])
def test_spin_fit_recovers_the_truth_from_either_format(sim, fmt, tmp_path):
    if fmt == "cdf":
        assert run_cli(["simulate", "spinner", "--out", str(tmp_path / "c"), "--seed", "5", "--hours", "2",
                        "--spin-period-s", "12", "--format", "cdf"]).code == 0
        data, truth_file = tmp_path / "c" / "outboard.cdf", tmp_path / "c" / "truth.json"
        d = read_spin_data(data)
        assert d.b.shape == (d.time.size, 3)
    else:
        data, truth_file = sim / "sim" / "outboard.csv", sim / "sim" / "truth.json"
    out = tmp_path / "SPIN.json"
    res = run_cli(["spin", "fit", str(data), "--out", str(out)])
    assert res.code == 0, res.stderr
    doc = json.loads(out.read_text())
    iv = doc["intervals"][0]
    tr = json.loads(truth_file.read_text())["sensors"]["outboard"]
    for c in ("x", "y"):
        assert abs(iv["offset_nT"][c] - tr["effective_offset_nT"][c]) < 5 * iv["offset_sigma_nT"][c]
    for k in K_NAMES:
        assert abs(iv["matrix"][k] - tr["matrix"][k]) < 5 * iv["matrix_sigma"][k]
    assert iv["n_spins"] > 500 and abs(iv["spin_period_s"] - 12) < 0.1


def test_gradiometry_with_both_spin_calibrations_and_apply(sim, tmp_path):
    spins = {}
    for s in ("outboard", "inboard"):
        spins[s] = tmp_path / f"SPIN-{s}.json"
        assert run_cli(["spin", "fit", str(sim / "sim" / f"{s}.csv"), "--out", str(spins[s])]).code == 0
    grad, corr = tmp_path / "GRAD.json", tmp_path / "corrected.csv"
    res = run_cli(["spin", "gradiometry", str(sim / "sim" / "outboard.csv"), str(sim / "sim" / "inboard.csv"),
                   "--spin-outboard", str(spins["outboard"]), "--spin-inboard", str(spins["inboard"]),
                   "--out", str(grad), "--apply", str(corr)])
    assert res.code == 0, res.stderr
    g = json.loads(grad.read_text())
    kappa = json.loads((sim / "sim" / "truth.json").read_text())["kappa"]
    assert g["determined"] and g["static_field_used"]
    assert abs(g["kappa"] - kappa) < 5 * g["kappa_sigma"]
    c = read_spin_data(corr)
    assert c.b.shape[0] == read_spin_data(sim / "sim" / "outboard.csv").b.shape[0]
    assert np.all(np.isfinite(c.b))
