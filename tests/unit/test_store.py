"""The calibration store: import/export round trip, versions, selection by time, crash safety."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fluxcal.errors import InputError
from fluxcal.pipeline import calibrate
from fluxcal.store import CalibrationStore
from tests.catalogue.harness import run_cli
from tests.strategies_pipeline import write_fixtures

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def files(tmp_path):
    return write_fixtures(tmp_path)


def test_import_list_export_round_trip(tmp_path, files):
    with CalibrationStore(tmp_path / "s.sqlite") as st:
        a = st.import_files(files["ground"], files["offsets"], files["alignment"], name="lmag",
                            valid_from="2008-01-01T00:00:00Z", method="ground + SAM-C")
        b = st.import_files(files["ground"], files["offsets"], name="lmag")
        assert (a.version, b.version) == (1, 2)
        hist = st.list()
        assert [s.id for s in hist] == [a.id, b.id]
        assert a.method == "ground + SAM-C + in-flight SAM-C alignment"
        assert set(a.sha256) == {"ground", "offsets", "alignment"} and set(b.sha256) == {"ground", "offsets"}
        assert a.software_version and a.created.endswith("Z") and a.sources["ground"].endswith("RESULT.json")
        out = tmp_path / "exp"
        out.mkdir()
        st.export(a.id, out)
    for k, name in (("ground", "RESULT.json"), ("offsets", "OFFSETS.json"), ("alignment", "ALIGNMENT.json")):
        assert (out / name).read_bytes() == files[k].read_bytes()


def test_selection_by_time_and_priority(tmp_path, files):
    off = json.loads(files["offsets"].read_text())
    for r in off["ranges"].values():
        r["offset_nT"] = {"x": 5.0, "y": 5.0, "z": 5.0}
    f2 = tmp_path / "OFFSETS2.json"
    f2.write_text(json.dumps(off))
    with CalibrationStore(tmp_path / "s.sqlite") as st:
        st.import_files(files["ground"], files["offsets"], valid_from="2008-01-01T00:00:00Z",
                        valid_to="2008-01-03T00:00:00Z")
        st.import_files(files["ground"], f2, valid_from="2008-01-02T00:00:00Z", valid_to="2008-01-04T00:00:00Z")
        sets = st.select("selene-lmag")
        assert len(sets) == 2
        assert st.select("selene-lmag", None, int(np.datetime64("2008-01-01T12:00", "ns").astype(np.int64)))
        with pytest.raises(InputError, match="calibration sets of 'selene-lmag'"):
            st.select("selene-lmag", int(np.datetime64("2009-01-01", "ns").astype(np.int64)))
    t = np.array(["2008-01-01T12:00", "2008-01-02T12:00", "2008-01-03T12:00", "2008-01-05T00:00"],
                 dtype="datetime64[ns]").astype(np.int64)
    out = calibrate(t, np.zeros(4), np.zeros((4, 3)), np.full(4, 14.7), np.zeros(4, np.uint16), sets)
    np.testing.assert_array_equal(out["set_index"], [0, 1, 1, 1])  # the later import wins on the overlap
    assert out["quality"][3] & 8 and not out["quality"][:3].any()


def test_other_instrument_refused_nothing_written(tmp_path, files):
    g = json.loads(files["ground"].read_text())
    g["instrument"] = "other-mag"
    f = tmp_path / "R.json"
    f.write_text(json.dumps(g))
    o = json.loads(files["offsets"].read_text())
    o["instrument"] = "other-mag"
    fo = tmp_path / "O.json"
    fo.write_text(json.dumps(o))
    with CalibrationStore(tmp_path / "s.sqlite") as st:
        with pytest.raises(InputError, match="instrument"):
            st.import_files(f, files["offsets"], instrument="selene-lmag")
        with pytest.raises(InputError, match="other-mag"):
            st.import_files(files["ground"], fo)
        assert st.list() == []


def test_store_survives_kill_during_write_and_concurrent_readers(tmp_path, files):
    db = tmp_path / "s.sqlite"
    with CalibrationStore(db) as st:
        st.import_files(files["ground"], files["offsets"])
    code = ("import sys, time; from fluxcal.store import CalibrationStore; "
            f"st = CalibrationStore({str(db)!r}); "
            "hook = lambda: (print('inside', flush=True), time.sleep(60)); "
            f"st.import_files({str(files['ground'])!r}, {str(files['offsets'])!r}, _hook=hook)")
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    p = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
    # wait until the writer holds its transaction (the set row is inserted but not committed)
    assert p.stdout.readline().strip() == "inside"
    with CalibrationStore(db, create=False) as reader:  # a concurrent reader sees the committed state
        assert len(reader.list()) == 1
        assert reader.select("selene-lmag")
    p.send_signal(signal.SIGKILL)
    p.wait()
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert con.execute("SELECT COUNT(*) FROM calibration_set").fetchone()[0] == 1
    assert con.execute("SELECT COUNT(*) FROM calibration_set s WHERE NOT EXISTS "
                       "(SELECT 1 FROM document d WHERE d.set_id = s.id)").fetchone()[0] == 0
    con.close()
    with CalibrationStore(db) as st:  # and it accepts the next write
        assert st.import_files(files["ground"], files["offsets"]).version == 2


def test_store_cli_and_apply_from_store(tmp_path, files):
    db = tmp_path / "s.sqlite"
    r = run_cli(["store", "import", "--db", db, "--ground", files["ground"], "--offsets", files["offsets"],
                 "--alignment", files["alignment"], "--valid-from", "2007-01-01T00:00:00Z"])
    assert r.code == 0, r.stderr
    r = run_cli(["store", "list", "--db", db, "--json"])
    assert r.code == 0 and json.loads(r.stdout)[0]["version"] == 1
    r = run_cli(["store", "list", "--db", db])
    assert "selene-lmag" in r.stdout
    r = run_cli(["store", "show", "1", "--db", db])
    assert json.loads(r.stdout)["id"] == 1
    exp = tmp_path / "exp"
    exp.mkdir()
    assert run_cli(["store", "export", "1", "--db", db, "--out", exp]).code == 0
    assert (exp / "RESULT.json").read_bytes() == files["ground"].read_bytes()
    l0 = tmp_path / "l0.csv"
    assert run_cli(["simulate", "telemetry", "--out", l0, "--samples", "300",   # replaces the same files
                    "--calibration-dir", tmp_path, "--overwrite"]).code == 0
    r1 = run_cli(["apply", l0, "--store", db, "--out", tmp_path / "a.csv"])
    r2 = run_cli(["apply", l0, "--ground", files["ground"], "--offsets", files["offsets"], "--alignment",
                  files["alignment"], "--out", tmp_path / "b.csv"])
    assert r1.code == 0 and r2.code == 0, (r1.stderr, r2.stderr)
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    r = run_cli(["store", "export", "9", "--db", db, "--out", exp])
    assert r.code == 2 and "no such set" in r.stderr
