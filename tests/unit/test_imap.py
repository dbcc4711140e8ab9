"""IMAP MAG without the oracle: calibration importer, L1A reader, the L1B math, flags, CLI.

Frames: counts on the sensor's measurement axes (MFO/MFI) -> nT in its unit reference frame
(URFO/URFI), ``B = M[:, :, range] @ (c · 2^(16 − width))`` (compressed) or ``M[:, :, range] @ c``;
times TT2000 shifted by ``round(OTS/ITS · 1e9)`` ns.  The comparison with IMAP's own code is
tests/unit/test_imap_oracle.py.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fluxcal.calibration.imap import (
    builtin_calibration_path,
    from_imap_cdf,
    read_imap_calibration_cdf,
)
from fluxcal.calibration.model import Calibration
from fluxcal.pipeline import quality as Q
from fluxcal.pipeline.imap_l1a import (
    ImapL1AChunk,
    calibrate_imap,
    imap_instrument,
    imap_l1a_info,
    iter_imap_l1a,
)
from tests.catalogue.harness import run_cli
from tests.imap_fixtures import DAY_TT2000, write_imap_calibration, write_imap_l1a

CAL = builtin_calibration_path()


def _raw_matrices(path: Path) -> dict[str, np.ndarray]:
    """The (3, 3, 4) matrices as cdflib reads them (independent of fluxcal's importer)."""
    import cdflib

    f = cdflib.CDF(str(path))
    return {"MAGo": np.asarray(f.varget("MFOTOURFO")), "MAGi": np.asarray(f.varget("MFITOURFI"))}


def _expected(vectors: np.ndarray, flags: np.ndarray, m: np.ndarray) -> np.ndarray:
    """IMAP's mag_l1b, one vector at a time (rescale_vector + calibrate_vector)."""
    out = np.empty((len(vectors), 3))
    for i, (v, f) in enumerate(zip(vectors, flags)):
        x = v[:3].astype(np.float64)
        if f[0]:
            x = x * np.float_power(2, 16 - int(f[1]))
        out[i] = np.dot(m[:, :, int(v[3])], x)
    return out


def _block(rng: np.random.Generator, width: int, r: int, n: int) -> np.ndarray:
    lo, hi = -(1 << (width - 1)), (1 << (width - 1)) - 1
    xyz = rng.integers(lo, hi + 1, size=(n, 3))
    xyz[0] = [lo, hi, 0]
    return np.column_stack([xyz, np.full(n, r)])


def _mixed(seed: int = 3, n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    vec, fl = [], []
    for w in (0, 12, 18, 16, 20, 8):
        for r in range(4):
            vec.append(_block(rng, w or 16, r, n))
            fl.append(np.tile([1 if w else 0, w], (n, 1)))
    return np.concatenate(vec), np.concatenate(fl)


def _csv(path: Path):
    import pandas as pd

    return pd.read_csv(path)


# ----------------------------------------------------------------------------- published values
def test_shipped_calibration_values():
    """imap-processing 1.0.40's calibration CDF, as printed by cdflib (MFOTOURFO[row, col, range])."""
    f = read_imap_calibration_cdf(CAL)
    mo, mi = f.sensors["MAGo"].matrices, f.sensors["MAGi"].matrices
    assert mo.shape == (4, 3, 3)
    assert mo[0][0, 0] == pytest.approx(2.29722020e00, rel=1e-8)
    assert mo[0][1, 0] == pytest.approx(3.48624576e-03, rel=1e-8)      # lower triangle: MFO -> URFO
    assert mo[0][0, 1] == 0.0 and mo[0][0, 2] == 0.0 and mo[0][1, 2] == 0.0
    assert mo[3][2, 2] == pytest.approx(4.50945192e-03, rel=1e-8)
    assert mi[3][2, 2] == pytest.approx(4.50216315e-03, rel=1e-8)
    assert mi[1][2, 1] == pytest.approx(-3.73032000e-04, rel=1e-8)
    assert f.sensors["MAGo"].time_shift_s == 0.0 and f.sensors["MAGi"].time_shift_ns == 0
    assert f.version == "v002"
    assert np.datetime64(f.valid_from_ns, "ns") == np.datetime64("2024-02-29T00:00:00")
    assert f.valid_to_ns is None
    assert np.datetime64(f.declared_from_ns, "ns") == np.datetime64("2024-01-01T00:00:00")
    assert np.datetime64(f.declared_to_ns, "ns") == np.datetime64("2024-12-31T00:00:00")


def test_importer_matrix_orientation_matches_cdflib():
    raw = _raw_matrices(CAL)
    f = read_imap_calibration_cdf(CAL)
    for s in ("MAGo", "MAGi"):
        for r in range(4):
            np.testing.assert_array_equal(f.sensors[s].matrices[r], raw[s][:, :, r])


def test_model_calibration_and_cal_json_round_trip(tmp_path):
    cal = from_imap_cdf(CAL)
    assert cal.instrument == "imap-mag" and sorted(cal.sensors) == ["MAGi", "MAGo"]
    s = cal.sensors["MAGo"]
    assert s.frame == "URFO" and not s.rotations and s.n_ranges == 4
    np.testing.assert_array_equal(s.ranges[2].matrix, _raw_matrices(CAL)["MAGo"][:, :, 2])
    assert np.all(s.ranges[0].gain == 1) and np.all(s.ranges[0].offset_after == 0)
    assert Calibration.from_imap_cdf(CAL).to_dict() == cal.to_dict()
    back = Calibration.from_json(cal.to_json(tmp_path / "CAL.json"))
    for name in cal.sensors:
        for r in range(4):
            np.testing.assert_array_equal(back.sensors[name].ranges[r].matrix, cal.sensors[name].ranges[r].matrix)
    assert back.version == "v002" and back.valid_from_ns == cal.valid_from_ns


def test_validity_from_the_file_name_with_an_end_date(tmp_path):
    raw = _raw_matrices(CAL)
    p = write_imap_calibration(tmp_path / "imap_mag_l1b-calibration_20250101_20250131_v007.cdf", raw["MAGo"],
                               raw["MAGi"])
    f = read_imap_calibration_cdf(p)
    assert f.version == "v007"
    assert np.datetime64(f.valid_from_ns, "ns") == np.datetime64("2025-01-01")
    assert np.datetime64(f.valid_to_ns, "ns") == np.datetime64("2025-02-01")  # the end date's day included


# ----------------------------------------------------------------------------- reader
@pytest.mark.parametrize("source,sensor,mode", [("imap_mag_l1a_norm-mago", "MAGo", "norm"),
                                                ("imap_mag_l1a_burst-magi", "MAGi", "burst")])
def test_reader_takes_the_sensor_from_logical_source(tmp_path, source, sensor, mode):
    vec, fl = _mixed(n=5)
    p = write_imap_l1a(tmp_path / "l1a.cdf", vec, fl, logical_source=source)
    info = imap_l1a_info(p)
    assert (info.sensor, info.mode, info.records) == (sensor, mode, len(vec))
    chunks = list(iter_imap_l1a(p, chunk_size=7))
    assert sum(len(c) for c in chunks) == len(vec)
    rescale = np.concatenate([c.rescale for c in chunks])
    np.testing.assert_array_equal(rescale, np.where(fl[:, 0] == 1, 2.0 ** (16 - fl[:, 1]), 1.0))
    np.testing.assert_array_equal(np.concatenate([c.digits for c in chunks]), vec[:, :3])
    assert all(c.sensor == sensor for c in chunks)


# ----------------------------------------------------------------------------- the L1B math
@pytest.mark.parametrize("source,sensor", [("imap_mag_l1a_norm-mago", "MAGo"), ("imap_mag_l1a_norm-magi", "MAGi")])
def test_apply_equals_imap_l1b_per_vector(tmp_path, source, sensor):
    """fluxcal apply (CSV and CDF) against IMAP's per-vector algorithm on the raw cdflib arrays."""
    import cdflib

    vec, fl = _mixed()
    p = write_imap_l1a(tmp_path / "l1a.cdf", vec, fl, logical_source=source)
    want = _expected(vec, fl, _raw_matrices(CAL)[sensor])
    for out in (tmp_path / "l1b.csv", tmp_path / "l1b.cdf"):
        res = run_cli(["apply", p, "--calibration", CAL, "--out", out])
        assert res.code == 0, res.stderr
    df = _csv(tmp_path / "l1b.csv")
    assert len(df) == len(vec)
    assert np.abs(df[["bx_sensor", "by_sensor", "bz_sensor"]].to_numpy() - want).max() <= 1e-9  # repr text: exact
    np.testing.assert_array_equal(df["range"].to_numpy(), vec[:, 3])
    b = np.asarray(cdflib.CDF(str(tmp_path / "l1b.cdf")).varget("vectors"))[:, :3]  # IMAP's layout: B once
    np.testing.assert_allclose(b, want, rtol=1e-13, atol=1e-9)
    assert not np.isnan(b).any()


def test_issue_regressions_compressed_blocks(tmp_path):
    """Issue 12: a width-18 block came out 393 of 400 NaN, a width-12 one off by exactly 16."""
    rng = np.random.default_rng(7)
    vec = np.concatenate([_block(rng, 18, 1, 400), _block(rng, 12, 2, 400)])
    fl = np.concatenate([np.tile([1, 18], (400, 1)), np.tile([1, 12], (400, 1))])
    p = write_imap_l1a(tmp_path / "l1a.cdf", vec, fl)
    parts = [calibrate_imap(c, from_imap_cdf(CAL), imap_instrument()) for c in iter_imap_l1a(p)]
    b = np.concatenate([x["b_sensor"] for x in parts])
    assert not np.isnan(b).any()
    np.testing.assert_allclose(b, _expected(vec, fl, _raw_matrices(CAL)["MAGo"]), rtol=1e-13, atol=1e-9)
    assert np.any(vec[:400, :3] % 4 != 0)  # really non-integer rescaled counts


def test_time_shift_is_rounded_to_ns_and_added_to_tt2000(tmp_path):
    raw = _raw_matrices(CAL)
    cal = write_imap_calibration(tmp_path / "imap_mag_l1b-calibration_20240229_v003.cdf", raw["MAGo"],
                                 raw["MAGi"], ots=0.0123456789, its=-2.5e-10)
    vec, fl = _mixed(n=2)
    for source, shift in (("imap_mag_l1a_norm-mago", 12345679), ("imap_mag_l1a_norm-magi", 0)):
        p = write_imap_l1a(tmp_path / "l1a.cdf", vec, fl, logical_source=source)
        out = tmp_path / f"{source}.cdf"
        assert run_cli(["apply", p, "--calibration", cal, "--out", out]).code == 0
        import cdflib

        f = cdflib.CDF(str(p))
        tt = np.asarray(cdflib.CDF(str(out)).varget("Epoch"), np.int64)
        np.testing.assert_array_equal(tt - np.asarray(f.varget("epoch"), np.int64), shift)
    csv = tmp_path / "l1b.csv"
    p = write_imap_l1a(tmp_path / "l1a.cdf", vec, fl)
    assert run_cli(["apply", p, "--calibration", cal, "--out", csv]).code == 0
    assert _csv(csv)["time"][0] == "2024-06-15T00:00:00.012345679Z"  # DAY_TT2000 + shift, as UTC


def test_chunked_output_equals_one_pass(tmp_path):
    vec, fl = _mixed(n=9)
    p = write_imap_l1a(tmp_path / "l1a.cdf", vec, fl)
    outs = []
    for k in (5, 10_000):
        out = tmp_path / f"l1b-{k}.csv"
        assert run_cli(["apply", p, "--calibration", CAL, "--out", out, "--chunk-size", str(k)]).code == 0
        outs.append(out.read_text())
    assert outs[0] == outs[1]


def test_cal_json_gives_the_same_l1b_as_the_cdf(tmp_path):
    vec, fl = _mixed(n=4)
    p = write_imap_l1a(tmp_path / "l1a.cdf", vec, fl, logical_source="imap_mag_l1a_burst-magi")
    cj = tmp_path / "CAL.json"
    from_imap_cdf(CAL).to_json(cj)
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert run_cli(["apply", p, "--calibration", CAL, "--out", a]).code == 0
    assert run_cli(["apply", p, "--calibration", cj, "--out", b]).code == 0
    assert a.read_text() == b.read_text()


def test_output_columns_and_metadata(tmp_path):
    import cdflib

    vec, fl = _mixed(n=2)
    p = write_imap_l1a(tmp_path / "l1a.cdf", vec, fl)
    assert run_cli(["apply", p, "--calibration", CAL, "--out", tmp_path / "l1b.csv"]).code == 0
    cols = list(_csv(tmp_path / "l1b.csv").columns)
    for c in ("time", "bx_sensor", "by_sensor", "bz_sensor", "bx_sc", "by_sc", "bz_sc", "quality", "range"):
        assert c in cols
    assert run_cli(["apply", p, "--calibration", CAL, "--out", tmp_path / "l1b.cdf"]).code == 0
    g = cdflib.CDF(str(tmp_path / "l1b.cdf")).globalattsget()
    text = json.dumps({k: str(v) for k, v in g.items()})
    assert "IMAP" in str(g["Source_name"]) and str(g["Mission_group"][0]) == "IMAP"
    assert "SELENE" not in text


def test_kernel_numpy_and_model_reference_agree(tmp_path):
    """The pipeline's fused kernel, its numpy path and the model's reference apply: same B, sigma, flags."""
    vec, fl = _mixed(n=11)
    vec[5] = [1, 2, 3, 7]          # an invalid range
    vec[30, 0] = 600000            # beyond every width: IMAP's value, SATURATED
    p = write_imap_l1a(tmp_path / "l1a.cdf", vec, fl, logical_source="imap_mag_l1a_norm-magi")
    cal, inst = from_imap_cdf(CAL), imap_instrument()
    from fluxcal.pipeline.chain import compiled_kernel

    engines = ("numba", "numpy", *(("compiled",) if compiled_kernel()[0] is not None else ()))
    outs = {e: next(calibrate_imap(c, cal, inst, engine=e) for c in iter_imap_l1a(p, chunk_size=1000))
            for e in (*engines, "reference")}
    ref = outs["reference"]
    for e in engines:
        np.testing.assert_array_equal(outs[e]["quality"], ref["quality"])
        np.testing.assert_allclose(outs[e]["b_sensor"], ref["b_sensor"], rtol=1e-13, atol=1e-9, equal_nan=True)
        np.testing.assert_allclose(outs[e]["sigma_sensor"], ref["sigma_sensor"], rtol=1e-9, equal_nan=True)
        np.testing.assert_array_equal(outs[e]["epoch_tt2000"], ref["epoch_tt2000"])
    assert ref["quality"][5] & Q.INVALID_RANGE and ref["quality"][30] & Q.SATURATED
    assert np.isnan(ref["b_sensor"][5]).all() and np.isfinite(ref["b_sensor"][30]).all()
    # quantization sigma: one count (2^(16-w) counts in a compressed block) through the matrix
    m = _raw_matrices(CAL)["MAGi"]
    i = 11 * 6 + 3   # block 6: width 12, range 2 (rescale 16)
    assert fl[i].tolist() == [1, 12] and vec[i, 3] == 2
    want = np.sqrt(((m[:, :, 2] * 16.0) ** 2).sum(axis=1) / 12.0)
    np.testing.assert_allclose(ref["sigma_sensor"][i], want, rtol=1e-12)


# ----------------------------------------------------------------------------- quality
def _one(tmp_path, vectors, flags, epoch=None, cal=CAL):
    p = write_imap_l1a(tmp_path / "l1a.cdf", np.asarray(vectors), np.asarray(flags), epoch=epoch)
    c = from_imap_cdf(cal)
    parts = [calibrate_imap(ch, c, imap_instrument()) for ch in iter_imap_l1a(p)]
    return np.concatenate([x["b_sensor"] for x in parts]), np.concatenate([x["quality"] for x in parts])


@pytest.mark.parametrize("vector,flag,bit,nan", [
    ([32767, 5, 5, 1], [0, 0], Q.SATURATED, False),
    ([-32768, 5, 5, 1], [0, 0], Q.SATURATED, False),
    ([32766, -32767, 5, 1], [0, 0], 0, False),
    ([2047, 0, 0, 2], [1, 12], 0, False),            # 32752: below the ADC limit
    ([-2048, 0, 0, 2], [1, 12], Q.SATURATED, False),  # -32768
    ([131071, 0, 0, 3], [1, 18], Q.SATURATED, False),  # 32767.75
    ([2048, 0, 0, 2], [1, 12], Q.SATURATED, False),  # beyond 12 bits: IMAP's value, flagged
    ([30000, -9, 5, 2], [1, 12], Q.SATURATED, False),  # far beyond 12 bits
    ([40000, 0, 0, 0], [0, 0], Q.SATURATED, False),  # beyond 16 bits
    ([600000, 0, 0, 0], [0, 0], Q.SATURATED, False),  # beyond every width (2^19): IMAP calibrates it
    ([-(2**40), 3, 0, 0], [1, 20], Q.SATURATED, False),  # far beyond int32 (a hand-built L1A)
    ([-1, -1, -1, 1], [0, 0], 0, False),  # -1 is a count, not a fill value
    ([5, 5, 5, 1], [1, 0], Q.SATURATED, False),  # compressed width 0: IMAP's 2^16 rescale
    ([5, 5, 5, 1], [2, 8], 0, False),  # any non-zero compression flag is "compressed"
    ([5, 5, 5, 1], [1, 20], 0, False),  # the widest width IMAP's decoder writes: 2^(16 - 20)
    ([1, 2, 3, 4], [0, 0], Q.INVALID_RANGE, True),
    ([9223372036854775807, 0, 0, 0], [0, 0], Q.FILL, True),
])
def test_sample_flags(tmp_path, vector, flag, bit, nan):
    good = [[10, 20, 30, 1]] * 3
    b, q = _one(tmp_path, [*good, vector, *good], [[0, 0]] * 3 + [flag] + [[0, 0]] * 3)
    assert len(q) == 7
    assert (int(q[3]) & ~Q.RANGE_SWITCH) == bit
    assert np.isnan(b[3]).all() == nan and not np.isnan(b[[0, 1, 2, 4, 5, 6]]).any()
    if not nan and 0 <= vector[3] <= 3:  # every vector IMAP calibrates keeps IMAP's value
        want = _expected(np.array([vector]), np.array([flag]), _raw_matrices(CAL)["MAGo"])[0]
        np.testing.assert_allclose(b[3], want, rtol=1e-13)


def test_outside_validity_and_uncalibrated_range(tmp_path):
    early = DAY_TT2000 - 200 * 86_400_000_000_000 + np.arange(3) * 1_000_000_000  # Nov 2023 < 2024-02-29
    b, q = _one(tmp_path, [[1, 2, 3, 0]] * 3, [[0, 0]] * 3, epoch=early)
    assert np.all(q == Q.OUTSIDE_VALIDITY) and not np.isnan(b).any()
    raw = _raw_matrices(CAL)
    mo = raw["MAGo"].copy()
    mo[:, :, 2] = -1e31  # a fill matrix: range 2 uncalibrated
    cal = write_imap_calibration(tmp_path / "imap_mag_l1b-calibration_20240229_v004.cdf", mo, raw["MAGi"])
    b, q = _one(tmp_path, [[1, 2, 3, 1], [1, 2, 3, 2], [1, 2, 3, 1]], [[0, 0]] * 3, cal=cal)
    assert q[1] & Q.UNCALIBRATED_RANGE and np.isnan(b[1]).all() and not np.isnan(b[[0, 2]]).any()


# ----------------------------------------------------------------------------- hand-built L1A datasets
# imap_processing's write_cdf takes the CDF type from the dataset's numpy dtype and casts the attribute
# manager's FILLVAL (2^63 - 1) into it: int32/int16 vectors carry FILLVAL -1, int8 flags FILLVAL 0.
@pytest.mark.parametrize("vtype,vfill,ftype,etype", [
    ("CDF_INT8", np.int64(2**63 - 1), "CDF_INT1", "CDF_TIME_TT2000"),   # generate_dataset's layout
    ("CDF_INT4", np.int32(-1), "CDF_INT1", "CDF_TIME_TT2000"),
    ("CDF_INT4", np.int32(-2**31), "CDF_INT2", "CDF_TIME_TT2000"),
    ("CDF_DOUBLE", np.float64(2.0**63), "CDF_INT8", "CDF_TIME_TT2000"),
    ("CDF_FLOAT", np.float32(2.0**63), "CDF_INT4", "CDF_INT8"),
    ("CDF_DOUBLE", None, "CDF_INT1", "CDF_TIME_TT2000"),
])
def test_reader_accepts_every_dtype_of_a_hand_built_l1a(tmp_path, vtype, vfill, ftype, etype):
    rng = np.random.default_rng(11)
    vec, fl = _mixed(n=6)
    vec = vec.copy()
    vec[::5, :3] = -1              # the wrapped FILLVAL of int32 vectors: a count
    vec[3, :3] = rng.integers(-3, 3, 3)
    p = write_imap_l1a(tmp_path / "l1a.cdf", vec, fl, vectors_type=vtype, vectors_fill=vfill, flags_type=ftype,
                       epoch_type=etype)
    parts = [calibrate_imap(c, from_imap_cdf(CAL), imap_instrument()) for c in iter_imap_l1a(p, chunk_size=50)]
    b = np.concatenate([x["b_sensor"] for x in parts])
    np.testing.assert_allclose(b, _expected(vec, fl, _raw_matrices(CAL)["MAGo"]), rtol=1e-13, atol=1e-9)
    assert not (np.concatenate([x["quality"] for x in parts]) & Q.NAN_MASK).any()


@pytest.mark.parametrize("value,fill", [(np.nan, None), (2.0**63, np.float64(2.0**63)), (-1e31, np.float64(-1e31))])
def test_fill_in_float_vectors(tmp_path, value, fill):
    vec = np.array([[1.0, 2.0, 3.0, 0], [value, 2.0, 3.0, 1], [1.0, 2.0, 3.0, 1], [1.0, 2.0, 3.0, value]])
    p = write_imap_l1a(tmp_path / "l1a.cdf", vec, vectors_type="CDF_DOUBLE", vectors_fill=fill)
    out = next(calibrate_imap(c, from_imap_cdf(CAL), imap_instrument()) for c in iter_imap_l1a(p))
    assert np.isnan(out["b_sensor"][[1, 3]]).all() and np.isfinite(out["b_sensor"][[0, 2]]).all()
    assert out["quality"][1] & Q.FILL and out["quality"][3] & Q.FILL


def test_non_integer_counts_are_calibrated_as_imap_does(tmp_path):
    """IMAP's rescale_vector/calibrate_vector take any number; so does fluxcal (a hand-built float L1A)."""
    vec = np.array([[1.5, -2.25, 1000.125, 0], [0.1, 0.2, 0.3, 3]])
    fl = np.array([[0, 0], [1, 12]])
    p = write_imap_l1a(tmp_path / "l1a.cdf", vec, fl, vectors_type="CDF_DOUBLE")
    out = next(calibrate_imap(c, from_imap_cdf(CAL), imap_instrument()) for c in iter_imap_l1a(p))
    np.testing.assert_allclose(out["b_sensor"], _expected(vec, fl, _raw_matrices(CAL)["MAGo"]), rtol=1e-14)
    assert np.all(out["quality"] & ~np.uint16(Q.RANGE_SWITCH) == 0)


def test_csv_b_is_the_exact_float64(tmp_path):
    """The IMAP CSV writes B to the last bit (repr): equal to the CDF's B (vectors), even near 75000 nT."""
    import cdflib

    vec = np.array([[32767, -32768, 32767, 0], [-32768, 32767, 1, 0], [12345, -54, 7, 0], [3, 2, 1, 3]])
    fl = np.array([[0, 0], [0, 0], [1, 12], [1, 20]])
    p = write_imap_l1a(tmp_path / "l1a.cdf", vec, fl)
    for out in ("l1b.csv", "l1b.cdf"):
        assert run_cli(["apply", p, "--calibration", CAL, "--out", tmp_path / out]).code == 0
    b_csv = _csv(tmp_path / "l1b.csv")[["bx_sensor", "by_sensor", "bz_sensor"]].to_numpy()
    b_cdf = np.asarray(cdflib.CDF(str(tmp_path / "l1b.cdf")).varget("vectors"))[:, :3]
    assert np.abs(b_cdf).max() > 70000
    np.testing.assert_array_equal(b_csv, b_cdf)
    np.testing.assert_allclose(b_csv, _expected(vec, fl, _raw_matrices(CAL)["MAGo"]), rtol=1e-15, atol=1e-10)


# ----------------------------------------------------------------------------- properties
@given(st.integers(0, 2**32 - 1), st.sampled_from([0, 1, 8, 12, 14, 16, 18, 20]), st.integers(1, 40))
def test_property_model_apply_is_imaps_formula(seed, width, n):
    """Random full matrices, counts, ranges and a compression width: the model's apply is IMAP's formula."""
    from fluxcal.calibration.model import RangeCalibration, SensorCalibration

    rng = np.random.default_rng(seed)
    mats = np.eye(3)[None] * rng.uniform(0.001, 3.0, (4, 1, 1)) + rng.normal(0, 0.01, (4, 3, 3))
    sensor = SensorCalibration("MAGo", {r: RangeCalibration(matrix=mats[r]) for r in range(4)}, n_ranges=4,
                               count_min=-2.0**19, count_max=2.0**19 - 1, frame="URFO")
    cal = Calibration("imap-mag", {"MAGo": sensor})
    w = width or 16
    raw = rng.integers(-(1 << (w - 1)), 1 << (w - 1), size=(n, 3)).astype(float)
    r = rng.integers(0, 4, n).astype(float)
    resc = np.full(n, 2.0 ** (16 - width) if width else 1.0)
    t = DAY_TT2000 + np.arange(n, dtype=np.int64)
    ch = ImapL1AChunk(start=0, time_ns=t, range=r, digits=raw, temperature_C=None, rescale=resc,
                      width=np.full(n, w, np.int64), epoch_tt2000=t, sensor="MAGo")
    out = calibrate_imap(ch, cal, imap_instrument(), with_sigma=False)
    want = np.stack([mats[int(r[i])] @ (raw[i] * resc[i]) for i in range(n)])
    np.testing.assert_allclose(out["b_sensor"], want, rtol=1e-12, atol=1e-12 * np.abs(want).max())


# ----------------------------------------------------------------------------- calibration show
def _show(argv) -> str:
    res = run_cli(["calibration", "show", *map(str, argv)])
    assert res.code == 0, res.stderr
    return res.stdout


def test_calibration_show_one_layout_for_every_kind(tmp_path):
    from tests.strategies_pipeline import write_fixtures

    files = write_fixtures(tmp_path)
    cj = tmp_path / "CAL.json"
    from_imap_cdf(CAL).to_json(cj)
    texts = {"imap": _show([CAL]), "json": _show([cj]), "selene": _show([files["ground"], "--offsets",
                                                                           files["offsets"], "--alignment",
                                                                           files["alignment"]]),
             "result-only": _show([files["ground"]])}
    for kind, t in texts.items():
        for key in ("calibration: ", "  valid: ", "version: ", "  math: ", "sensor ", "  scaling: ", "  time shift: ",
                    "  range 0", "    gain (nT/count): ", "    matrix:", "    offset before (", "    offset after (",
                    "    temperature: ", "    covariances: "):
            assert key in t, f"{kind}: {key!r} missing"
    assert "sensor MAGo" in texts["imap"] and "sensor MAGi" in texts["imap"] and "rotations: none" in texts["imap"]
    assert "2.2972202017e+00" in texts["imap"] and "v002" in texts["imap"]
    assert "rotation 1: sensor-mirror -> spacecraft" in texts["selene"]
    assert texts["imap"].split("\n", 1)[1] == texts["json"].split("\n", 1)[1]  # the same, after the kind line
    v = json.loads(run_cli(["calibration", "show", str(CAL), "--json"]).stdout)
    assert v["sensors"]["MAGi"]["ranges"]["3"]["matrix"][2][2] == pytest.approx(4.50216315e-03)
    assert v["valid_from"] == "2024-02-29T00:00:00Z" and v["valid_to"] is None


@pytest.mark.parametrize("name,valid,version", [
    ("imap_mag_l1b-calibration_20250301_20250315_v012.cdf", ("2025-03-01T00:00:00Z", "2025-03-16T00:00:00Z"), "v012"),
    ("imap_mag_l1b-calibration_20260101_v100.cdf", ("2026-01-01T00:00:00Z", None), "v100"),
    ("my-calibration.cdf", ("2024-01-01T00:00:00Z", "2024-12-31T00:00:00Z"), "01"),  # the declared validity
])
def test_calibration_show_and_apply_of_another_calibration_cdf(tmp_path, name, valid, version):
    """Any file with IMAP's layout: other matrices, OTS/ITS, name, version and validity."""
    rng = np.random.default_rng(5)
    raw = _raw_matrices(CAL)
    mo, mi = (m + rng.normal(0, 0.01, m.shape) for m in (raw["MAGo"], raw["MAGi"]))
    cal = write_imap_calibration(tmp_path / name, mo, mi, ots=-3.3e-3, its=7.77e-4)
    v = json.loads(_show([cal, "--json"]))
    assert (v["valid_from"], v["valid_to"]) == valid and v["version"] == version
    assert v["sensors"]["MAGo"]["time_shift_ns"] == -3300000 and v["sensors"]["MAGi"]["time_shift_s"] == 7.77e-4
    for s, m in (("MAGo", mo), ("MAGi", mi)):
        for r in range(4):
            assert v["sensors"][s]["ranges"][str(r)]["matrix"] == m[:, :, r].tolist()
    text = _show([cal])
    assert f"version: {version}" in text and "time shift: -0.0033 s (-3300000 ns)" in text
    vec, fl = _mixed(n=3)
    p = write_imap_l1a(tmp_path / "l1a.cdf", vec, fl, logical_source="imap_mag_l1a_burst-magi")
    assert run_cli(["apply", p, "--calibration", cal, "--out", tmp_path / "l1b.csv"]).code == 0
    b = _csv(tmp_path / "l1b.csv")[["bx_sensor", "by_sensor", "bz_sensor"]].to_numpy()
    np.testing.assert_allclose(b, _expected(vec, fl, mi), rtol=1e-13, atol=1e-9)


def test_a_calibration_of_one_sensor_only(tmp_path):
    """A file with MFITOURFI/ITS alone calibrates MAGi (as IMAP's L1B does) and refuses a MAGo L1A in one line."""
    raw = _raw_matrices(CAL)
    cal = write_imap_calibration(tmp_path / "imap_mag_l1b-calibration_20240229_v013.cdf", raw["MAGo"], raw["MAGi"],
                                 skip=("MFOTOURFO", "OTS"))
    assert sorted(from_imap_cdf(cal).sensors) == ["MAGi"]
    assert "sensor MAGi" in _show([cal]) and "sensor MAGo" not in _show([cal])
    vec, fl = _mixed(n=2)
    for source, code in (("imap_mag_l1a_norm-magi", 0), ("imap_mag_l1a_norm-mago", 2)):
        p = write_imap_l1a(tmp_path / "l1a.cdf", vec, fl, logical_source=source)
        res = run_cli(["apply", p, "--calibration", cal, "--out", tmp_path / f"{source}.csv"])
        assert res.code == code, res.stderr
    assert "a calibration of MAGo" in res.stderr and not (tmp_path / "imap_mag_l1a_norm-mago.csv").exists()
    assert len(res.stderr.strip().splitlines()) == 1
