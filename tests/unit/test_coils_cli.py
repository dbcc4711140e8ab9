"""The coil commands end to end: simulate a map, fit it, evaluate the model (CONTRACT §3 keys)."""

from __future__ import annotations

import json
import tomllib

import numpy as np

from fluxcal.coils import CoilModel
from tests.catalogue.harness import run_cli


def test_simulate_fit_field_round_trip(tmp_path):
    res = run_cli(["simulate", "coilmap", "--out", tmp_path / "m", "--seed", "4", "--truth", "selene-samc-b"])
    assert res.code == 0, res.stderr
    for name in ("map.toml", "map.csv", "truth.toml", "truth.json"):
        assert (tmp_path / "m" / name).exists()
    out = tmp_path / "fit.toml"
    res = run_cli(["coil", "fit", tmp_path / "m" / "map.toml", "--degree", "4", "--out", out,
                   "--summary", tmp_path / "fit.json", "--json"])  # --json: the JSON summary, not the human one
    assert res.code == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["status"] == "ok" and summary["instrument"] == "selene-lmag" and "fluxcal_version" in summary
    doc = tomllib.loads(out.read_text())
    assert {"reference_radius_m", "current_A", "coefficients", "coefficients_sigma"} <= set(doc)
    assert doc["current_A"] == 2.0 and doc["reference_radius_m"] == 2.1
    assert all(len(r) == 4 for r in doc["coefficients"]) and len(doc["coefficients_sigma"]) == 14
    fitted = CoilModel.from_toml(out)
    truth = CoilModel.builtin("selene-samc-b")
    z = (fitted.parameters() - truth.parameters()) / np.array(
        [fitted.g_sigma[i] if k == "g" else fitted.h_sigma[i] for k, i in _index(fitted)])
    assert np.all(np.abs(z) < 4)
    full = json.loads((tmp_path / "fit.json").read_text())
    assert len(full["covariance_nT2"]) == 24

    res = run_cli(["coil", "field", out, "--at", "11.724,0,0", "--current", "2.6"])
    assert res.code == 0, res.stderr
    field = json.loads(res.stdout)
    assert len(field["B_nT"]) == 3 and np.shape(field["gradient_nT_per_m"]) == (3, 3)
    np.testing.assert_allclose(field["B_nT"], 1.3 * truth.field([11.724, 0, 0]), atol=0.01)


def _index(model):
    lut = {(int(n), int(m)): i for i, (n, m) in enumerate(zip(model.degrees, model.orders))}
    from fluxcal.coils import sh

    return [(k, lut[(n, m)]) for k, n, m in sh.parameter_index(model.degree)]


def test_coil_field_builtin_matches_library_and_scales(tmp_path):
    res = run_cli(["coil", "field", "selene-samc-a", "--at", "11.724,0,0", "--out", tmp_path / "f.json"])
    assert res.code == 0
    d = json.loads((tmp_path / "f.json").read_text())
    b, g = CoilModel.builtin("selene-samc-a").field_and_gradient([11.724, 0, 0])
    np.testing.assert_allclose(d["B_nT"], b, rtol=1e-15)
    np.testing.assert_allclose(d["gradient_nT_per_m"], g, rtol=1e-15)
    res2 = json.loads(run_cli(["coil", "field", "selene-samc-a", "--at", "11.724,0,0", "--current", "-1"]).stdout)
    np.testing.assert_allclose(res2["B_nT"], -np.array(b) / 2, rtol=1e-14)


def test_truncation_command(tmp_path):
    assert run_cli(["simulate", "coilmap", "--out", tmp_path, "--truth", "loops-a", "--seed", "2"]).code == 0
    res = run_cli(["coil", "truncation", tmp_path / "map.toml", "--max-degree", "4", "--out", tmp_path / "t.json"])
    assert res.code == 0, res.stderr
    rows = json.loads((tmp_path / "t.json").read_text())["rows"]
    assert len(rows) == 16
    assert rows[-1]["rms_misfit_percent"] < rows[0]["rms_misfit_percent"]


def test_help_has_examples():
    for argv in (["coil", "field", "--help"], ["coil", "fit", "--help"], ["simulate", "coilmap", "--help"],
                 ["coil", "truncation", "--help"]):
        res = run_cli(argv)
        assert res.code == 0 and "example:" in res.stdout
