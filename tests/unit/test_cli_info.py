"""``fluxcal info FILE`` describes every kind of file fluxcal reads or writes (issue 13, item 4)."""

from __future__ import annotations

import json

import pytest

from fluxcal.cli._describe import describe
from fluxcal.io.inspect import estimate_records
from tests.catalogue._fixtures import inputs
from tests.catalogue.harness import run_cli


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("info")
    f = inputs(d)
    for suffix in ("cdf", "nc"):
        res = run_cli(["apply", f["l0"], "--ground", f["ground"], "--offsets", f["offsets"],
                       "--out", d / f"l1.{suffix}"])
        assert res.code == 0, res.stderr
    assert run_cli(["simulate", "telemetry", "--out", d / "l0.cdf", "--samples", "300", "--calibration-dir",
                    d / "sim"]).code == 0
    return {**f, "l1_cdf": d / "l1.cdf", "l1_nc": d / "l1.nc", "l0_cdf": d / "l0.cdf"}


@pytest.mark.parametrize("name, kind, key, value", [
    ("l0", "L0 CSV (raw digits)", "records", 200),
    ("l0_cdf", "L0 CDF", "records", 300),
    ("l1_cdf", "L1 CDF", "records", 200),
    ("l1_nc", "L1 NetCDF", "records", 200),
    ("events", "SAM-C events CSV", None, None),
    ("solarwind", "field data CSV", None, None),
    ("ground", "ground calibration (RESULT.json)", "instrument", "selene-lmag"),
    ("offsets", "zero offsets (OFFSETS.json)", "instrument", "selene-lmag"),
    ("alignment", "in-flight alignment (ALIGNMENT.json)", "instrument", "selene-lmag"),
    ("db", "calibration store (SQLite)", "sets", 1),
    ("campaign", "campaign / map TOML", None, None),
])
def test_info_describes_every_kind(files, name, kind, key, value):
    d = describe(files[name])
    assert d["kind"] == kind
    if key is not None:
        assert d[key] == value
    res = run_cli(["info", files[name]])
    assert res.code == 0 and res.stdout.startswith(f"{files[name]}: {kind}"), res.stdout
    res = run_cli(["info", files[name], "--json"])
    assert json.loads(res.stdout)["kind"] == kind


def test_info_time_span_and_generation_date(files):
    d = describe(files["l1_cdf"])
    assert d["time_span"][0].startswith("2008-01-01T00:00:00")
    assert "Generation_date" in d["global_attributes"]


def test_record_estimates_for_the_progress_bar(files):
    assert estimate_records(files["l0_cdf"]) == 300  # exact from the CDF header
    est = estimate_records(files["l0"])
    assert est is not None and abs(est - 200) <= 20  # CSV: from the size and the first lines
