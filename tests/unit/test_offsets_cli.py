"""`fluxcal offset fit`, `offset temperature`, `simulate shield`, `simulate sensitivity` end to end
(CONTRACT §2 layout, extras, --ground, the merged temperature model)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fluxcal.profile import load_profile
from tests.catalogue.harness import run_cli

XYZ = ("x", "y", "z")


def _contract_problems(doc: dict) -> list[str]:
    """The checks of shared/contract/check_output.py for 'offsets' (copied: tests never read shared/)."""
    problems = []
    if not isinstance(doc.get("ranges"), dict):
        return ["ranges missing"]
    for r, v in doc["ranges"].items():
        for k in ("offset_nT", "offset_sigma_nT", "temperature_slope_nT_per_C", "temperature_slope_sigma"):
            obj = v.get(k)
            if not isinstance(obj, dict) or any(not isinstance(obj.get(a), (int, float)) for a in XYZ):
                problems.append(f"ranges.{r}.{k}")
        sig = v.get("temperature_dependence_significant")
        if not isinstance(sig, dict) or any(not isinstance(sig.get(a), bool) for a in XYZ):
            problems.append(f"ranges.{r}.temperature_dependence_significant")
    return problems


@pytest.fixture(scope="module")
def flips(tmp_path_factory):
    d = tmp_path_factory.mktemp("flips")
    res = run_cli(["simulate", "shield", "--out", str(d / "sim"), "--slope", "0,0,0.01", "--seed", "4",
                   "--samples", "8"])
    assert res.code == 0, res.stderr
    return d


def test_offset_fit_writes_the_contract_and_recovers_the_truth(flips):
    out = flips / "OFFSETS.json"
    res = run_cli(["offset", "fit", str(flips / "sim" / "campaign.toml"), "--out", str(out)])
    assert res.code == 0, res.stderr
    doc = json.loads(out.read_text())
    truth = json.loads((flips / "sim" / "truth.json").read_text())
    assert _contract_problems(doc) == []
    assert doc["instrument"] == "selene-lmag" and doc["fluxcal_version"]
    assert set(doc["ranges"]) == {"0", "1", "2"}
    for r, v in doc["ranges"].items():
        t = truth["ranges"][r]
        for a in XYZ:
            assert abs(v["offset_nT"][a] - t["offset_nT"][a]) < 3 * v["offset_sigma_nT"][a]
            assert abs(v["residual_field_nT"][a] - t["residual_field_nT"][a]) < 3 * v["residual_field_sigma_nT"][a]
        sig = v["temperature_dependence_significant"]
        assert sig["z"] is True
        tm = v["temperature_model"]
        assert tm["reference_C"] == 20.0
        assert set(tm) == {"reference_C", "offset_slope_nT_per_C", "sensitivity_rel_slope_per_C"}
        for a in XYZ:
            # a slope is written only where significant
            if sig[a]:
                assert tm["offset_slope_nT_per_C"][a] != 0.0
            else:
                assert tm["offset_slope_nT_per_C"][a] == 0.0
        assert abs(tm["offset_slope_nT_per_C"]["z"] - 0.01) < 3 * v["temperature_slope_sigma"]["z"]
        assert v["n_samples"] == 12 * 8 * 8 and v["status"] == "ok"
        assert all(x == 0.0 for x in tm["sensitivity_rel_slope_per_C"].values())


def test_ground_result_with_the_profile_values_gives_the_same_offsets(flips):
    prof = load_profile("selene-lmag")
    ground = {"ranges": {str(r): {"sensitivity_nT_per_digit": dict(zip(XYZ, prof.ranges[r].sensitivity.tolist())),
                                  "sensitivity_sigma": dict(zip(XYZ, prof.ranges[r].sensitivity_sigma.tolist()))}
                         for r in (0, 1, 2)},
              "average": {"sensor_angles_deg": prof.sensor_angles_deg}}
    g = flips / "RESULT.json"
    g.write_text(json.dumps(ground))
    a, b = flips / "a.json", flips / "b.json"
    assert run_cli(["offset", "fit", str(flips / "sim" / "campaign.toml"), "--out", str(a)]).code == 0
    assert run_cli(["offset", "fit", str(flips / "sim" / "campaign.toml"), "--ground", str(g),
                    "--out", str(b)]).code == 0
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    assert db["sensitivity_source"].startswith("ground")
    for r in ("0", "1", "2"):
        for a_ in XYZ:
            assert db["ranges"][r]["offset_nT"][a_] == pytest.approx(da["ranges"][r]["offset_nT"][a_], abs=1e-12)


def test_no_temperature_fit_and_reference_option(flips):
    out = flips / "c.json"
    assert run_cli(["offset", "fit", str(flips / "sim" / "campaign.toml"), "--no-temperature-fit",
                    "--reference-C", "0", "--out", str(out)]).code == 0
    v = json.loads(out.read_text())["ranges"]["0"]
    assert v["temperature_fit"] is False
    assert not any(v["temperature_dependence_significant"].values())
    assert v["temperature_model"]["reference_C"] == 0.0


def test_sensitivity_sweep_diagnosis_and_merged_model(tmp_path):
    assert run_cli(["simulate", "sensitivity", "--out", str(tmp_path / "rot"), "--rotation-deg", "1"]).code == 0
    res = run_cli(["offset", "temperature", str(tmp_path / "rot" / "sweep.toml"), "--out", str(tmp_path / "r.json")])
    assert res.code == 0, res.stderr
    assert "rotation" in res.stdout
    rot = json.loads((tmp_path / "r.json").read_text())
    assert rot["diagnosis"] == "rotation" and rot["instrument"] == "selene-lmag"
    assert rot["temperature_model"]["sensitivity_rel_slope_per_C"] == {"x": 0.0, "y": 0.0, "z": 0.0}
    assert rot["component_change_max_percent"] > 1.0 and rot["intensity_change_max_percent"] < 0.34

    assert run_cli(["simulate", "sensitivity", "--out", str(tmp_path / "gain"), "--gain-slope-per-C", "2e-4"]).code == 0
    assert run_cli(["offset", "temperature", str(tmp_path / "gain" / "sweep.toml"),
                    "--out", str(tmp_path / "g.json")]).code == 0
    gain = json.loads((tmp_path / "g.json").read_text())
    assert gain["diagnosis"] == "gain"
    s = gain["temperature_model"]["sensitivity_rel_slope_per_C"]
    assert all(abs(s[a] - 2e-4) < 3 * gain["sensitivity_rel_slope_sigma"][a] for a in XYZ)

    assert run_cli(["simulate", "shield", "--out", str(tmp_path / "fl"), "--ranges", "0", "--samples", "4"]).code == 0
    out = tmp_path / "o.json"
    assert run_cli(["offset", "fit", str(tmp_path / "fl" / "campaign.toml"), "--sensitivity", str(tmp_path / "g.json"),
                    "--out", str(out)]).code == 0
    tm = json.loads(out.read_text())["ranges"]["0"]["temperature_model"]
    # converted from the sweep's 14.7 C reference to the offsets' 20 C: s' = s / (1 + s (20 - 14.7))
    for a in XYZ:
        assert tm["sensitivity_rel_slope_per_C"][a] == pytest.approx(s[a] / (1 + s[a] * (20.0 - 14.7)))


@pytest.mark.parametrize("argv", [["offset", "fit"], ["offset", "temperature"], ["simulate", "shield"],
                                  ["simulate", "sensitivity"]])
def test_help_has_an_example(argv):
    res = run_cli([*argv, "--help"])
    assert res.code == 0 and "example:" in res.stdout and "fluxcal " in res.stdout


def test_simulated_orientations_are_written_as_rotations(flips):
    import tomllib

    tab = tomllib.loads((flips / "sim" / "campaign.toml").read_text())
    for m in tab["orientations"].values():
        a = np.array(m, dtype=float)
        np.testing.assert_allclose(a @ a.T, np.eye(3), atol=1e-12)
