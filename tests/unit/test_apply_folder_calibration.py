"""``fluxcal apply FOLDER --calibration CAL --out OUT_DIR``: a folder of IMAP MAG L1As (either sensor) through
IMAP's calibration CDF, loaded once, in one process.  The independent computation: each file's own
single-file ``apply`` (the same values to the bit); a file the calibration does not belong to is refused, one
line, and the others' outputs are kept."""

from __future__ import annotations

import json

import cdflib
import numpy as np
import pytest

from fluxcal.calibration.imap import builtin_calibration_path
from tests.catalogue.harness import run_cli
from tests.imap_fixtures import write_imap_l1a


def _vectors(seed: int, n: int = 3000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xyz = np.cumsum(rng.integers(-40, 41, (n, 3)), axis=0)
    rng_col = np.repeat(np.arange(4), -(-n // 4))[:n, None]  # every range, in blocks
    return np.concatenate([xyz, rng_col], axis=1).astype(np.int64)


@pytest.fixture()
def folder(tmp_path):
    d = tmp_path / "l1a"
    d.mkdir()
    write_imap_l1a(d / "imap_mag_l1a_norm-mago_20240615_v001.cdf", _vectors(1))
    write_imap_l1a(d / "imap_mag_l1a_norm-magi_20240615_v001.cdf", _vectors(2), logical_source="imap_mag_l1a_norm-magi")
    write_imap_l1a(d / "imap_mag_l1a_norm-mago_20240616_v001.cdf", _vectors(3), compress=6)
    return d


def _read(path) -> dict[str, np.ndarray]:
    c = cdflib.CDF(str(path))
    return {v: np.asarray(c.varget(v)) for v in c.cdf_info().zVariables}


def test_a_folder_of_l1as_equals_each_files_own_apply(folder, tmp_path):
    cal = builtin_calibration_path()
    out = tmp_path / "l1b"
    out.mkdir()
    res = run_cli(["apply", folder, "--calibration", cal, "--out", out, "--no-progress"])
    assert res.code == 0, res.stderr
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    assert summary["files"] == 3 and summary["records"] == 9000
    for f in sorted(folder.iterdir()):
        one = tmp_path / f"{f.stem}_one.cdf"
        assert run_cli(["apply", f, "--calibration", cal, "--out", one, "--no-progress"]).code == 0
        a, b = _read(out / f"{f.stem}_l1.cdf"), _read(one)
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{f.name}: {k}")
    mago, magi = (_read(out / f"imap_mag_l1a_norm-{s}_20240615_v001_l1.cdf")["vectors"] for s in ("mago", "magi"))
    assert not np.array_equal(mago, magi)  # each sensor through its own matrices (other counts, other field)


def test_a_file_the_calibration_does_not_belong_to_is_refused_and_the_others_kept(folder, tmp_path):
    (folder / "selene_l0.csv").write_text("time,range,mx,my,mz\n2008-01-01T00:00:00Z,0,1,2,3\n"
                                          "2008-01-01T00:00:01Z,0,1,2,3\n")
    out = tmp_path / "l1b"
    out.mkdir()
    res = run_cli(["apply", folder, "--calibration", builtin_calibration_path(), "--out", out, "--no-progress"])
    assert res.code == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("fluxcal: error")]
    assert any("selene_l0.csv" in ln for ln in lines), res.stderr
    kept = sorted(p.name for p in out.iterdir())
    assert kept == sorted(f"{f.stem}_l1.cdf" for f in folder.iterdir() if f.suffix == ".cdf")


def test_a_spin_json_is_refused_for_a_folder_before_any_work(folder, tmp_path):
    spin = tmp_path / "SPIN.json"
    spin.write_text(json.dumps({"fluxcal_version": "0.1", "intervals": []}))
    out = tmp_path / "l1b"
    out.mkdir()
    res = run_cli(["apply", folder, "--calibration", spin, "--out", out, "--no-progress"])
    assert res.code == 2 and "SPIN.json" in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert not any(out.iterdir())
