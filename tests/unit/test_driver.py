"""The one file driver (issue 20): every input kind through ``apply_file`` and its reader.

IMAP MAG L1A goes through the same driver as fluxcal's L0, so a calibration stored with ``store
import --calibration imap_mag_l1b-calibration_...cdf`` applies with ``--store`` (the sensor comes
from each file's ``Logical_source``), to one file or a folder, and gives the L1 of ``--calibration``.
A reader written elsewhere plugs in by subclassing :class:`~fluxcal.pipeline.readers.InputReader`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fluxcal.pipeline.l1 import read_l1
from tests.catalogue.harness import run_cli
from tests.imap_fixtures import write_imap_l1a

KEYS = ("b_sensor", "b_sc", "sigma_sensor", "sigma_sc", "quality", "range_index")


def _vectors(n: int, seed: int) -> np.ndarray:
    g = np.random.default_rng(seed)
    v = np.zeros((n, 4), np.int64)
    v[:, :3] = g.integers(-20000, 20000, (n, 3))
    v[:, 3] = np.repeat([0, 1, 2, 3], -(-n // 4))[:n]   # every range, with range switches
    return v


def _same_l1(a: Path, b: Path) -> None:
    x, y = read_l1(a), read_l1(b)
    np.testing.assert_array_equal(x.time, y.time)
    for k in KEYS:
        np.testing.assert_array_equal(getattr(x, k), getattr(y, k), err_msg=k)


@pytest.fixture
def imap_store(tmp_path):
    """A store holding only IMAP MAG's L1B calibration CDF, and L1A files of both sensors."""
    from fluxcal.calibration.imap import builtin_calibration_path

    db = tmp_path / "imap.sqlite"
    r = run_cli(["store", "import", "--db", db, "--calibration", builtin_calibration_path()])
    assert r.code == 0, r.stderr
    l1a = tmp_path / "l1a"
    l1a.mkdir()
    files = [write_imap_l1a(l1a / "imap_mag_l1a_norm-mago_20250101_v001.cdf", _vectors(300, 1)),
             write_imap_l1a(l1a / "imap_mag_l1a_norm-magi_20250101_v001.cdf", _vectors(200, 2),
                            logical_source="imap_mag_l1a_norm-magi")]
    return {"db": db, "cal": builtin_calibration_path(), "l1a": l1a, "files": files}


@pytest.mark.parametrize("suffix", [".cdf", ".csv"])
def test_imap_l1a_applies_from_the_store_as_with_the_calibration_file(imap_store, tmp_path, suffix):
    """``apply L1A.cdf --store DB --out L1B`` (the bug: 'expected a sensor name (MAGo, MAGi), found none
    given') gives the L1 of ``apply L1A.cdf --calibration CAL.cdf``, for each sensor."""
    for f in imap_store["files"]:
        ref, got = tmp_path / f"ref_{f.stem}{suffix}", tmp_path / f"store_{f.stem}{suffix}"
        r = run_cli(["apply", f, "--calibration", imap_store["cal"], "--out", ref])
        assert r.code == 0, r.stderr
        r = run_cli(["apply", f, "--store", imap_store["db"], "--out", got])
        assert r.code == 0, r.stderr
        assert json.loads(r.stdout)["records"] == read_l1(ref).quality.size
        _same_l1(ref, got)
        sensor = "MAGo" if "mago" in f.name else "MAGi"
        assert np.isfinite(read_l1(got).b_sensor).any()
        if suffix == ".cdf":
            import cdflib

            att = cdflib.CDF(str(got)).globalattsget()
            prov = str(att.get("Calibration_provenance", ""))
            assert f"sensor {sensor}" in prov and f.stem.split("_20")[0] in prov, prov   # its Logical_source


def test_imap_l1a_folder_applies_from_the_store(imap_store, tmp_path):
    """``apply L1A-FOLDER/ --store DB --out DIR/``: one L1 per L1A, each as with ``--calibration``."""
    out = tmp_path / "l1b"
    out.mkdir()
    r = run_cli(["apply", imap_store["l1a"], "--store", imap_store["db"], "--out", out, "--workers", "1"])
    assert r.code == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["files"] == 2 and summary["records"] == 500
    for f in imap_store["files"]:
        ref = tmp_path / f"ref_{f.stem}.cdf"
        assert run_cli(["apply", f, "--calibration", imap_store["cal"], "--out", ref]).code == 0
        _same_l1(ref, out / f"{f.stem}_l1.cdf")
    # never destroy: a second run refuses to overwrite the outputs (as for L0 folders)
    r = run_cli(["apply", imap_store["l1a"], "--store", imap_store["db"], "--out", out, "--workers", "1"])
    assert r.code == 2 and "exist" in r.stderr.lower(), r.stderr


def test_a_reader_of_another_format_plugs_into_the_driver(tmp_path):
    """An InputReader subclass (here: fluxcal's L0 with the records of odd index flagged by the format)
    gets the driver's writer and summary unchanged; its flags and finish hooks are applied."""
    from fluxcal.pipeline import apply_file, quality
    from fluxcal.pipeline.readers import L0Reader
    from fluxcal.simulate.telemetry import simulate_telemetry, write_l0_csv

    tel = simulate_telemetry(n=256, seed=3)
    l0 = write_l0_csv(tmp_path / "l0.csv", tel)
    cal = tel.calibration.model
    seen = []

    class OddFlagged(L0Reader):
        kind = "test format"

        def flags(self, chunk, sensor):
            q = np.zeros(len(chunk), np.uint16)
            q[(chunk.start + np.arange(len(chunk))) % 2 == 1] = quality.TEMPERATURE_BAD
            return q

        def finish(self, out, chunk, sensor, with_sigma):
            seen.append((chunk.start, len(chunk), sensor.name))
            return out

    plain = apply_file(l0, tmp_path / "plain.csv", [cal])
    summary = apply_file(l0, tmp_path / "odd.csv", [cal], chunk_size=100, reader=OddFlagged())
    assert [s[:2] for s in seen] == [(0, 100), (100, 100), (200, 56)] and seen[0][2] == cal.sensor().name
    assert summary.records == plain.records == 256
    q = read_l1(tmp_path / "odd.csv").quality
    assert np.all(q[1::2] & quality.TEMPERATURE_BAD) and summary.bit_counts["TEMPERATURE_BAD"] >= 128
    np.testing.assert_array_equal(q[0::2], read_l1(tmp_path / "plain.csv").quality[0::2])
