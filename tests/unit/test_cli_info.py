"""``fluxcal info FILE`` describes every kind of file fluxcal reads or writes (issue 13, item 4)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fluxcal.cli._describe import describe
from fluxcal.io.inspect import estimate_records
from tests.catalogue._fixtures import inputs
from tests.catalogue.harness import run_cli


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """One file of every kind fluxcal reads or writes, each made by fluxcal's own commands (or the test
    fixtures of the formats it reads: IMAP MAG L1A, IAGA-2002)."""
    import shutil

    import numpy as np

    from fluxcal.calibration.imap import builtin_calibration_path
    from fluxcal.io.geomag import read_geomag, write_geomag
    from tests.imap_fixtures import write_imap_l1a

    d = tmp_path_factory.mktemp("info")
    f = inputs(d)
    for suffix in ("cdf", "nc"):
        res = run_cli(["apply", f["l0"], "--ground", f["ground"], "--offsets", f["offsets"],
                       "--out", d / f"l1.{suffix}"])
        assert res.code == 0, res.stderr
    runs = [
        ["simulate", "telemetry", "--out", d / "l0.cdf", "--samples", "300", "--calibration-dir", d / "sim",
         "--truth", d / "truth.csv"],
        ["scalar", "fit", f["scalar"], "--out", d / "SCALAR.json"],
        ["offset", "temperature", f["sweep"], "--out", d / "SENS.json"],
        ["simulate", "spinner", "--out", d / "sp", "--hours", "0.1"],
        ["spin", "fit", d / "sp" / "outboard.csv", "--out", d / "SPIN.json"],
        ["spin", "gradiometry", d / "sp" / "outboard.csv", d / "sp" / "inboard.csv", "--out", d / "GRAD.json"],
        ["simulate", "solarwind", "--out", d / "sw.csv", "--duration-s", "600", "--truth", d / "sw-truth.json"],
        ["coil", "field", f["model"], "--at", "1,0,0", "--out", d / "field.json"],
    ]
    for argv in runs:
        res = run_cli(argv)
        assert res.code == 0, (argv, res.stderr)
    write_imap_l1a(d / "l1a.cdf", np.array([[1, 2, 3, 0], [4, 5, 6, 1], [7, 8, 9, 2], [10, 11, 12, 3]]))
    res = run_cli(["apply", d / "l1a.cdf", "--calibration", builtin_calibration_path(), "--out", d / "l1b.cdf"])
    assert res.code == 0, res.stderr
    shutil.copy(builtin_calibration_path(), d / "imap-cal.cdf")
    iaga = ROOT / "tests" / "data" / "observatory" / "usgs-bou" / "BOU202005vmin.min"
    shutil.copy(iaga, d / "bou.min")
    write_geomag(d / "bou.cdf", read_geomag(iaga))
    return {**f, "l1_cdf": d / "l1.cdf", "l1_nc": d / "l1.nc", "l0_cdf": d / "l0.cdf", "truth_csv": d / "truth.csv",
            "scalar_json": d / "SCALAR.json", "sens": d / "SENS.json", "spin": d / "SPIN.json",
            "grad": d / "GRAD.json", "spinner": d / "sp" / "outboard.csv", "spinner_truth": d / "sp" / "truth.json",
            "sw_truth": d / "sw-truth.json", "field": d / "field.json", "l1a": d / "l1a.cdf", "l1b": d / "l1b.cdf",
            "imap_cal": d / "imap-cal.cdf", "iaga": d / "bou.min", "imagcdf": d / "bou.cdf",
            "ground_truth": d / "g" / "truth.json", "shield_truth": d / "sh" / "truth.json",
            "sweep_truth": d / "sw" / "truth.json", "map_truth": d / "cm" / "truth.json",
            "samc_truth": d / "events-truth.json"}


ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name, kind, key, value", [
    ("l0", "L0 CSV (raw digits)", "records", 200),
    ("l0_cdf", "L0 CDF (raw digits)", "records", 300),
    ("l1_cdf", "L1 CDF (calibrated field)", "records", 200),
    ("l1_nc", "L1 NetCDF", "records", 200),
    ("truth_csv", "simulated true field CSV (--truth of simulate telemetry)", "records", 300),
    ("events", "SAM-C events CSV", None, None),
    ("solarwind", "field data CSV", None, None),
    ("scalar", "vector and scalar data CSV", "records", 300),
    ("spinner", "spinner field data CSV (data of spin fit)", None, None),
    ("ground_csv", "ground coil-facility readings CSV (data of ground fit)", None, None),
    ("shield_csv", "shield flip readings CSV (data of offset fit)", None, None),
    ("sweep_csv", "sensitivity sweep readings CSV (data of offset temperature)", None, None),
    ("map_csv", "coil turntable map CSV (data of coil fit)", None, None),
    ("ground", "ground calibration (RESULT.json)", "instrument", "selene-lmag"),
    ("offsets", "zero offsets (OFFSETS.json)", "instrument", "selene-lmag"),
    ("alignment", "in-flight alignment (ALIGNMENT.json)", "instrument", "selene-lmag"),
    ("scalar_json", "scalar calibration (SCALAR.json)", None, None),
    ("sens", "sensitivity against temperature (output of offset temperature)", "instrument", "selene-lmag"),
    ("spin", "spin calibration (SPIN.json)", None, None),
    ("grad", "gradiometry (GRAD.json)", None, None),
    ("field", "coil field at a point (output of coil field)", None, None),
    ("ground_truth", "simulated ground campaign truth (truth.json of simulate ground)", "instrument", "selene-lmag"),
    ("shield_truth", "simulated shield truth (truth.json of simulate shield)", None, None),
    ("sweep_truth", "simulated sensitivity sweep truth (truth.json of simulate sensitivity)", None, None),
    ("map_truth", "simulated coil map truth (truth.json of simulate coilmap)", None, None),
    ("samc_truth", "simulated SAM-C truth (truth JSON of simulate samc)", None, None),
    ("sw_truth", "simulated solar-wind truth (truth of simulate solarwind)", None, None),
    ("spinner_truth", "simulated spinner truth (truth.json of simulate spinner)", None, None),
    ("l1a", "IMAP MAG L1A CDF (raw vectors)", "records", 4),
    ("l1b", "IMAP MAG L1B CDF", "records", 4),
    ("imap_cal", "IMAP MAG L1B calibration CDF", None, None),
    ("iaga", "IAGA-2002 observatory data", "station", "BOU"),
    ("imagcdf", "ImagCDF observatory data", "station", "BOU"),
    ("db", "calibration store (SQLite)", "sets", 1),
    ("campaign", "ground campaign TOML (ground fit)", None, None),
    ("shield", "shield flip campaign TOML (offset fit)", None, None),
    ("sweep", "sensitivity sweep TOML (offset temperature)", None, None),
    ("map", "coil turntable map TOML (coil fit)", None, None),
    ("model", "coil model TOML", None, None),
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


def test_info_never_names_a_kind_by_its_container_alone(files):
    """No description is the bare container ("CDF CDF", "JSON document" of a file fluxcal wrote)."""
    for name, path in files.items():
        if name == "root" or not Path(path).is_file():
            continue
        kind = describe(path)["kind"]
        assert kind not in ("CDF CDF", "CDF", "JSON document", "JSON", "CSV", "TOML document"), (name, kind)


@pytest.mark.slow
def test_info_describes_the_report(files, tmp_path):
    pytest.importorskip("matplotlib")
    res = run_cli(["report", "--out", tmp_path / "rep", "--ground", files["ground"]])
    assert res.code == 0, res.stderr
    d = describe(tmp_path / "rep" / "report.html")
    assert d["kind"] == "calibration report (report.html of fluxcal report/demo)"
    assert d["summary"]["tables"] >= 1 and "fluxcal" in d["summary"]["title"]
    res = run_cli(["info", tmp_path / "rep" / "report.html"])
    assert res.code == 0 and "title: fluxcal" in res.stdout, res.stdout


def test_info_time_span_and_generation_date(files):
    d = describe(files["l1_cdf"])
    assert d["time_span"][0].startswith("2008-01-01T00:00:00")
    assert "Generation_date" in d["global_attributes"]


def test_record_estimates_for_the_progress_bar(files):
    assert estimate_records(files["l0_cdf"]) == 300  # exact from the CDF header
    est = estimate_records(files["l0"])
    assert est is not None and abs(est - 200) <= 20  # CSV: from the size and the first lines


def test_calibration_show_reads_a_store_as_apply_would_use_it(files, tmp_path):
    """``calibration show STORE``: the layered calibration of the store's instrument equals the view of the
    same documents given as files; ``--set ID`` shows one set (a spin set: one calibration per interval)."""
    a = run_cli(["calibration", "show", files["db"], "--json"])
    b = run_cli(["calibration", "show", files["ground"], "--offsets", files["offsets"], "--alignment",
                 files["alignment"], "--json"])
    assert a.code == 0 and b.code == 0, (a.stderr, b.stderr)
    (seg,) = json.loads(a.stdout)["segments"]
    ref = json.loads(b.stdout)
    for name, sensor in ref["sensors"].items():
        for r, rg in sensor["ranges"].items():
            if rg is None:
                continue
            got = seg["sensors"][name]["ranges"][r]
            assert got["gain"] == rg["gain"] and got["matrix"] == rg["matrix"], r
    db = tmp_path / "spin.sqlite"
    assert run_cli(["store", "import", "--store", db, "--spin", files["spin"]]).code == 0
    res = run_cli(["calibration", "show", db, "--set", "1", "--json"])
    assert res.code == 0, res.stderr
    n = len(json.loads(Path(files["spin"]).read_text())["intervals"])
    assert len(json.loads(res.stdout)["segments"]) == n
    text = run_cli(["calibration", "show", db, "--set", "1"]).stdout
    assert text.startswith("calibration: store set 1 (")
