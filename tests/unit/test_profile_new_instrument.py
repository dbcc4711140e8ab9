"""A new instrument is a profile file (issue 21 item 6): the user guide's example, run end to end.

``tests/data/acme-fg3.toml`` is a made-up 18-bit, two-range fluxgate, and it is the very text the user
guide shows ("Instrument profiles").  It goes through ``simulate ground`` -> ``ground fit`` ->
``simulate shield`` -> ``offset fit`` -> ``apply`` on an L0 made here from a known field, and the
numbers are checked against the profile's truth with the sigmas each step reports.  Simulators refuse
a profile that does not define its test fields or angles, and say which generic defaults they used.
Frames: ``B_sensor`` of the L1 is the orthogonal sensor-mirror frame, ``B = Cε⁻¹ (A M − B_offset)``.
"""

from __future__ import annotations

import csv
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from fluxcal.profile import load_profile
from tests.catalogue.harness import run_cli

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "tests" / "data" / "acme-fg3.toml"
GUIDE = ROOT / "docs" / "user-guide.md"


def _guide_profile() -> str:
    text = GUIDE.read_text(encoding="utf-8")
    sec = text[text.index("## Instrument profiles"):]
    m = re.search(r"```toml\n(.*?)```", sec, re.S)
    assert m is not None, "the user guide's profile section has no TOML block"
    return m.group(1)


def test_the_user_guides_example_is_the_tested_profile():
    assert _guide_profile().strip() == EXAMPLE.read_text(encoding="utf-8").strip()
    prof = load_profile(EXAMPLE)
    assert (prof.name, prof.adc_bits, sorted(prof.ranges)) == ("acme-fg3", 18, [0, 1])
    assert prof.digit_max == 131071 and "alignment" in prof.capabilities and "ground" in prof.capabilities


def _l0(path: Path, prof, b: np.ndarray, temperature_C: float) -> None:
    """L0 digits of the field ``b`` (sensor-mirror frame, nT) in range 0: M = round((Cε b + B_offset) / A)."""
    s = prof.ranges[0]
    m = np.rint((b @ prof.c_epsilon.T + s.offset_nT) / s.sensitivity).astype(np.int64)
    t0 = np.datetime64("2030-01-01T00:00:00", "ns")
    with path.open("w", encoding="utf-8") as f:
        f.write("time,range,mx,my,mz,temperature_C\n")
        for i, row in enumerate(m):
            t = np.datetime_as_string(t0 + i * np.timedelta64(62_500_000, "ns"), unit="ns")
            f.write(f"{t}Z,0,{row[0]},{row[1]},{row[2]},{temperature_C}\n")


def test_a_new_instrument_goes_through_simulate_ground_fit_and_apply(tmp_path, monkeypatch):
    shutil.copy(EXAMPLE, tmp_path / "acme-fg3.toml")
    monkeypatch.chdir(tmp_path)
    prof = load_profile("acme-fg3.toml")
    res = run_cli(["simulate", "ground", "--instrument", "acme-fg3.toml", "--out", "camp", "--seed", "4"])
    assert res.code == 0, res.stderr
    # the three generic defaults are said on the terminal and written in the outputs
    assert "eq. 6" in res.stderr and "2.5 nT" in res.stderr and "0.05 nT" in res.stderr
    camp = (tmp_path / "camp" / "CAMPAIGN.toml").read_text(encoding="utf-8")
    assert camp.count("# simulated; default used:") == 3 and 'instrument = "../acme-fg3.toml"' in camp
    truth = json.loads((tmp_path / "camp" / "truth.json").read_text(encoding="utf-8"))
    assert len(truth["settings"]["defaults_used"]) == 3
    assert truth["settings"]["levels_nT"] == {"0": [0.0, 500.0, 1000.0, 1500.0], "1": [0.0, 10000.0, 20000.0, 40000.0]}

    assert run_cli(["ground", "fit", "camp/CAMPAIGN.toml", "--out", "RESULT.json"]).code == 0
    doc = json.loads(Path("RESULT.json").read_text(encoding="utf-8"))
    assert doc["instrument"] == "acme-fg3"
    for r in ("0", "1"):
        fit, true = doc["ranges"][r], prof.ranges[int(r)].sensitivity
        for j, a in enumerate("xyz"):
            assert abs(fit["sensitivity_nT_per_digit"][a] - true[j]) <= 4 * fit["sensitivity_sigma"][a]
    avg = doc["average"]
    for k, v in prof.sensor_angles_deg.items():   # the truth is the profile's nominal angles, not SELENE's
        assert abs(avg["sensor_angles_deg"][k] - v) <= 4 * avg["sensor_angles_sigma_deg"][k]

    res = run_cli(["simulate", "shield", "--instrument", "acme-fg3.toml", "--out", "shield", "--ranges", "0,1"])
    assert res.code == 0, res.stderr
    res = run_cli(["offset", "fit", "shield/campaign.toml", "--ground", "RESULT.json", "--out", "OFFSETS.json"])
    assert res.code == 0, res.stderr
    off = json.loads(Path("OFFSETS.json").read_text(encoding="utf-8"))["ranges"]["0"]
    for j, a in enumerate("xyz"):
        assert abs(off["offset_nT"][a] - prof.ranges[0].offset_nT[j]) <= 4 * off["offset_sigma_nT"][a]

    b = np.random.default_rng(1).uniform(-1500.0, 1500.0, size=(64, 3))
    _l0(tmp_path / "l0.csv", prof, b, 22.0)
    res = run_cli(["apply", "l0.csv", "--ground", "RESULT.json", "--offsets", "OFFSETS.json",
                   "--instrument", "acme-fg3.toml", "--out", "l1.csv"])
    assert res.code == 0, res.stderr
    rows = list(csv.DictReader((tmp_path / "l1.csv").open(encoding="utf-8")))
    got = np.array([[float(q[f"b{a}_sensor"]) for a in "xyz"] for q in rows])
    sig = np.array([[float(q[f"sigma_total_b{a}_sensor"]) for a in "xyz"] for q in rows])
    assert [int(q["quality"]) for q in rows] == [0] * 64
    err = got - b
    # the calibrated field is the known one within the uncertainty fluxcal reports (fit and quantization)
    assert np.all(np.abs(err) <= 4 * sig)
    assert float(np.abs(err).max()) < 0.5          # nT, at fields up to 1500 nT: 3e-4 relative at most
    assert np.all(sig < 0.3)


def _without(text: str, start: str, stop: str | None) -> str:
    a = text.index(start)
    b = text.index(stop, a) if stop else len(text)
    return text[:a] + text[b:]


@pytest.mark.parametrize("edit,where", [
    (lambda t: t.replace("applied_field_nT = { 0 = [0, 500, 1000, 1500], 1 = [0, 10000, 20000, 40000] }\n", ""),
     "ground.applied_field_nT"),
    (lambda t: t.replace(", 1 = [0, 10000, 20000, 40000]", ""), "ground.applied_field_nT.1"),
    (lambda t: _without(t, "# Nominal sensor", "# The ground campaign"), "[alignment]"),
])
def test_simulate_ground_refuses_a_profile_without_its_test_fields_or_angles(tmp_path, monkeypatch, edit, where):
    (tmp_path / "p.toml").write_text(edit(EXAMPLE.read_text(encoding="utf-8")), encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    res = run_cli(["simulate", "ground", "--instrument", "p.toml", "--out", "camp"])
    assert res.code == 2 and res.stdout == ""
    assert len(res.stderr.strip().splitlines()) == 1 and where in res.stderr and "p.toml" in res.stderr
    assert not (tmp_path / "camp").exists()


def test_selene_needs_no_default_and_gets_the_papers_levels(tmp_path):
    res = run_cli(["simulate", "ground", "--out", tmp_path / "c", "--ranges", "1", "--samples-per-level", "4"])
    assert res.code == 0 and "warning" not in res.stderr
    truth = json.loads((tmp_path / "c" / "truth.json").read_text(encoding="utf-8"))
    assert truth["settings"]["defaults_used"] == [] and truth["settings"]["levels_nT"] == {"1": [0, 80, 160, 240]}
