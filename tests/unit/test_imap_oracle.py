"""IMAP MAG: ``fluxcal apply`` against IMAP's own L1B (imap-processing 1.0.40) on the same L1A CDFs.

imap-processing 1.0.40 is installed beside fluxcal by the test extra (one environment:
requirements/constraints.txt holds xarray 2025.12.0, which both admit); ``tests/oracle/imap_mag_oracle.py``
runs in a child process of the same Python (it patches imap_processing's SPICE time conversion) and
builds MAGo and MAGi L1A CDFs from MAG packets with imap_processing's own L1A processing and CDF
writer (all four ranges, the extremes of every width, uncompressed and compressed blocks of widths
4-24, every ADC extreme per range, range switches inside compressed packets (range-data section),
IMAP's > 60-bit switch to uncompressed vectors, MAGi primary, burst rates, a gap of days with missing
sequences; and four L1A datasets built directly with other dtypes) and runs
imap_processing's ``mag_l1b`` with the calibration CDF it ships, a modified copy (full perturbed
matrices, non-zero OTS/ITS) and another one named with an end date (version v011).  fluxcal then
calibrates the same L1A CDF through its CLI with the same calibration CDF.  Required: max |ΔB| ≤
1e-5 nT per sensor, block and width, no NaN; times equal to 1 µs (CSV: UTC ISO 8601; CDF: TT2000).
Frames: B in the sensor's unit reference frame (URFO/URFI), nT.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.catalogue.harness import run_cli

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "tests" / "oracle" / "imap_mag_oracle.py"
TOL_NT = 1e-5
TOL_NS = 1000


def _oracle_python() -> tuple[str | None, str]:
    exe = os.environ.get("FLUXCAL_IMAP_PYTHON") or sys.executable
    if not Path(exe).is_file():
        return None, f"FLUXCAL_IMAP_PYTHON names no interpreter ({exe})"
    try:
        res = subprocess.run([exe, "-c", "import imap_processing, imap_processing.mag.l1b.mag_l1b as m; "
                                         "print(imap_processing.__version__)"],
                             capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return None, f"the IMAP oracle environment does not run ({type(exc).__name__})"
    if res.returncode != 0:
        return None, (f"imap-processing is not importable in {exe} "
                      "(bash scripts/setup-env.sh test installs it with the test extra)")
    if res.stdout.strip() != "1.0.40":
        return None, f"the oracle needs imap-processing 1.0.40, found {res.stdout.strip()!r}"
    return exe, ""


ORACLE, WHY = _oracle_python()
# the oracle (imap-processing's own code, run in a child process) is the slow tier's (scripts/test.sh)
pytestmark = [pytest.mark.slow, pytest.mark.skipif(ORACLE is None, reason=WHY or "no oracle")]


@pytest.fixture(scope="module")
def oracle(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("imap-oracle")
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    res = subprocess.run([ORACLE, "-W", "ignore", str(SCRIPT), str(out)], capture_output=True, text=True,
                         timeout=600, env=env)
    assert res.returncode == 0, res.stderr[-4000:]
    return out, json.loads((out / "manifest.json").read_text())


def _case(oracle, name: str) -> tuple[Path, dict, dict]:
    root, manifest = oracle
    case = next(c for c in manifest["cases"] if c["dir"] == name)
    d = root / name
    return d, case, dict(np.load(d / "l1b.npz"))


def _utc_ns(tt2000: np.ndarray) -> np.ndarray:
    """TT2000 -> UTC ns since 1970 with cdflib (independent of fluxcal's vectorized conversion)."""
    import cdflib

    return np.asarray(cdflib.cdfepoch.to_datetime(np.asarray(tt2000, np.int64)), "datetime64[ns]").astype(np.int64)


def _read_csv(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    import pandas as pd

    df = pd.read_csv(path)
    t = pd.to_datetime(df["time"], format="ISO8601", utc=True)
    ns = np.asarray(t.dt.tz_localize(None).astype("datetime64[ns]").astype(np.int64))
    return ns, df[["bx_sensor", "by_sensor", "bz_sensor"]].to_numpy(), df["range"].to_numpy(), \
        df["quality"].to_numpy()


PACKET_CASES = [f"{s}-{c}" for s in ("mago", "magi") for c in ("shipped", "modified", "ended")]
DIRECT_CASES = ["mago-direct-int32-int8-burst", "magi-direct-float64-int64-norm", "mago-direct-float32-int16-norm",
                "magi-direct-int64-int32-burst"]
CASES = PACKET_CASES + DIRECT_CASES


def test_oracle_covers_sensors_ranges_widths_and_extremes(oracle):
    """The oracle data hold what the issue asks for (a test of the test)."""
    import cdflib

    _, manifest = oracle
    assert manifest["imap_processing"] == "1.0.40"
    assert sorted(c["dir"] for c in manifest["cases"]) == sorted(CASES)
    for name in CASES:
        d, case, ref = _case(oracle, name)
        labels = np.array(case["labels"])
        want = {f"w{w}-r{r}" for w in (0, 12, 18) for r in range(4)}
        assert want <= set(labels)
        raw = ref["l1a_vectors"]
        for w, lo, hi in ((0, -32768, 32767), (12, -2048, 2047), (18, -131072, 131071)):
            for r in range(4):
                k = labels == f"w{w}-r{r}"
                assert raw[k, :3].min() == lo and raw[k, :3].max() == hi
                assert np.all(raw[k, 3] == r)
        fl = ref["compression_flags"]
        assert set(map(tuple, fl.tolist())) >= {(0, 0), (1, 12), (1, 18)}
        # every ADC extreme of an uncompressed vector in every range (the 8 corners of the cube)
        for r in range(4):
            corners = {tuple(v) for v in raw[labels == f"ext-r{r}", :3].astype(int).tolist()}
            assert corners >= {(x, y, z) for x in (-32768, 32767) for y in (-32768, 32767) for z in (-32768, 32767)}
        # compressed packets with a range-data section: several ranges inside one packet
        for w in (16, 12, 20):
            k = labels == f"rds-w{w}"
            assert k.sum() == 16 and len(set(raw[k, 3].tolist())) >= 3 and np.all(fl[k] == [1, w])
        # a compressed vector longer than 60 bits: the jump that makes IMAP switch to uncompressed vectors
        for w in (16, 18, 20):
            jump = np.abs(np.diff(raw[labels == f"sw60-w{w}", :3], axis=0)).max(axis=1)
            assert jump.max() >= 1 << (w - 3)
        f = cdflib.CDF(str(d / "l1a.cdf"))
        g = f.globalattsget()
        assert str(g["all_vectors_primary"][0]) in ("False", "0")  # MAGi is the primary sensor in some packets
        assert "magipri-w0" in set(labels) and "magipri-w14" in set(labels)
        gap = labels == "gap-w0"
        t = ref["l1a_epoch"]
        assert (t[gap][0] - t[~gap & (np.arange(len(t)) < np.flatnonzero(gap)[0])][-1]) > 3 * 86_400 * 10**9
        assert str(g["missing_sequences"][0]) not in ("None", "")
        # burst rates: 128 vectors/s primary (MAGo), 64 secondary (MAGi)
        step = 7_812_500 if name.startswith("mago") else 15_625_000
        assert np.all(np.diff(t[labels == "burst-w0"]) == step)
        if "direct" in name:
            assert f.varinq("vectors").Data_Type_Description == {
                "int32": "CDF_INT4", "float64": "CDF_DOUBLE", "float32": "CDF_FLOAT", "int64": "CDF_INT8"}[
                name.split("-")[2]]
        if name.split("-")[2:3] == ["int32"]:  # write_cdf cast FILLVAL 2^63 - 1 to -1: a count of -1 must stay a count
            assert int(f.varattsget("vectors")["FILLVAL"]) == -1 and np.any(raw[:, :3] == -1)
    sources = {_case(oracle, n)[1]["logical_source"] for n in CASES}
    assert {s.split("-")[-1] for s in sources} == {"mago", "magi"}
    assert {s.split("_")[-1].split("-")[0] for s in sources} == {"norm", "burst"}


@pytest.mark.parametrize("name", CASES)
def test_fluxcal_apply_reproduces_imap_l1b(oracle, name, tmp_path):
    d, case, ref = _case(oracle, name)
    csv, cdf = tmp_path / "l1b.csv", tmp_path / "l1b.cdf"
    for out in (csv, cdf):
        res = run_cli(["apply", d / "l1a.cdf", "--calibration", d / case["calibration"], "--out", out])
        assert res.code == 0, res.stderr
    t_csv, b_csv, r_csv, q_csv = _read_csv(csv)
    n = len(case["labels"])
    assert len(t_csv) == n == ref["vectors"].shape[0]          # one record per input vector, in order
    np.testing.assert_array_equal(r_csv, ref["vectors"][:, 3])
    labels = np.array(case["labels"])
    for lab in sorted(set(labels)):
        k = labels == lab
        db = np.abs(b_csv[k] - ref["vectors"][k, :3]).max()
        assert db <= TOL_NT, f"{name} {lab}: max |dB| {db:.3g} nT"
    assert np.abs(t_csv - _utc_ns(ref["epoch"])).max() <= TOL_NS
    # shifted by round(shift * 1e9) ns, as IMAP's shift_time
    shift = (ref["epoch"] - ref["l1a_epoch"])[0]
    assert np.all(ref["epoch"] - ref["l1a_epoch"] == shift)
    assert shift == {"shipped": 0, "modified": {"mago": 12345679, "magi": -987654}[case["sensor"]],
                     "ended": {"mago": -500, "magi": 2}[case["sensor"]]}[case["cal"]]
    assert np.all(np.isfinite(b_csv))

    import cdflib

    f = cdflib.CDF(str(cdf))
    tt = np.asarray(f.varget("Epoch"), np.int64)
    b = np.asarray(f.varget("vectors"))[:, :3]  # IMAP's layout: fluxcal's B_sensor is not stored twice
    assert np.abs(tt - ref["epoch"]).max() <= TOL_NS
    assert np.abs(b - ref["vectors"][:, :3]).max() <= TOL_NT
    g = f.globalattsget()
    assert "IMAP" in str(g["Source_name"]) and "IMAP" in str(g["Mission_group"])
    # the ADC extremes are flagged SATURATED (bit 0), the field still IMAP's
    raw = ref["l1a_vectors"]
    w0 = np.char.startswith(labels, "w0-")
    at_limit = ((raw[:, :3] == -32768) | (raw[:, :3] == 32767)).any(axis=1)
    assert at_limit[w0].sum() >= 16
    np.testing.assert_array_equal((q_csv[w0] & 1) != 0, at_limit[w0])


def test_imap_l1b_cdf_matches_its_npz(oracle):
    """The npz reference is what imap_processing wrote into its own L1B CDF."""
    import cdflib

    for name in CASES:
        d, _, ref = _case(oracle, name)
        f = cdflib.CDF(str(d / "l1b.cdf"))
        np.testing.assert_array_equal(np.asarray(f.varget("epoch"), np.int64), ref["epoch"])
        np.testing.assert_array_equal(np.asarray(f.varget("vectors")), ref["vectors"])


def test_shipped_calibration_is_imap_processings_file():
    """fluxcal's package copy of the calibration CDF is byte-identical to the one in imap-processing 1.0.40."""
    from fluxcal.calibration.imap import builtin_calibration_path

    res = subprocess.run([ORACLE, "-c", "import imap_processing.mag.l1b.mag_l1b as m, pathlib; "
                                        "print(pathlib.Path(m.__file__).parent / "
                                        "'imap_mag_l1b-calibration_20240229_v002.cdf')"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    theirs = Path(res.stdout.strip())
    assert theirs.read_bytes() == builtin_calibration_path().read_bytes()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
