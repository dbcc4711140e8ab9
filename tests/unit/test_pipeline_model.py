"""The telemetry pipeline on the calibration model: kernel vs the model's numpy reference, flags from the
instrument's own ADC, the xarray L1, total sigma, and a third instrument described only by a profile file."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fluxcal.calibration.model import Calibration, RangeCalibration, RotationStage, SensorCalibration
from fluxcal.pipeline import calibrate, calibrate_arrays, quality
from tests.unit.test_calibration_model import HOUR, T0, general_calibration, general_sensor

THIRD = Path(__file__).resolve().parents[1] / "data" / "test-fgm20.toml"
KEYS = ("b_sensor", "b_sc", "sigma_sensor", "sigma_sc", "sigma_total_sensor", "sigma_total_sc")


def _stream(n: int, seed: int = 0, lim: float = 5e5):
    g = np.random.default_rng(seed)
    c = g.uniform(-lim, lim, (n, 3))
    rng = np.repeat(g.integers(0, 3, n // 50 + 1), 50)[:n].astype(float)
    t = T0 - 2 * HOUR + np.arange(n, dtype=np.int64) * (10 * HOUR // n)
    return c, rng, t, g.uniform(-60, 60, n), g.choice([1.0, 0.25, 16.0], n)


@pytest.mark.parametrize("n", [3000, 60_000])  # serial and multi-threaded kernels
def test_kernel_equals_model_reference_general(n):
    """Every feature of the model (counts and nT offsets, offset after, temperature, all covariances, slerped
    Euler stage with sigmas, time shift, rescale, uncalibrated range, two calibrations by validity):
    the fused kernel equals the model's plain-numpy apply."""
    s1 = general_sensor()
    late = Calibration("test-fgm", {"S1": general_sensor(series=False)}, valid_from_ns=T0 + 4 * HOUR)
    sets = [general_calibration(), late]
    c, rng, t, temp, k = _stream(n)
    a = calibrate_arrays(t, rng, c, temp, None, sets, rescale=k, sensor="S1")
    b = calibrate_arrays(t, rng, c, temp, None, sets, rescale=k, sensor="S1", engine="numpy")
    np.testing.assert_array_equal(a["quality"], b["quality"])
    assert set(np.unique(a["set_index"])) == {0, 1}
    ok = (a["quality"] & quality.NAN_MASK) == 0
    assert ok.sum() > n // 3 and (~ok).sum() > 0
    for key in KEYS:
        np.testing.assert_allclose(a[key], b[key], rtol=1e-11, atol=1e-9, err_msg=key)
    np.testing.assert_array_equal(a["time_ns"], t + s1.time_shift_ns)
    # the rotation stage's validity: samples outside every key's interval are flagged
    out = (a["quality"] & quality.OUTSIDE_VALIDITY) != 0
    assert out[(t < T0 - HOUR)].all() and not out[(t > T0) & (t < T0 + 3 * HOUR)].any()


def test_kernel_matrix_stage_series_and_no_rotation():
    """A slerped rotation given as matrices (no angles), and a sensor without rotations (b_sc = b_sensor)."""
    from scipy.spatial.transform import Rotation

    mats = Rotation.from_euler("xyz", [[0, 0, 0], [10, 20, 30], [40, -10, 5]], degrees=True).as_matrix()
    st_ = RotationStage("sensor -> despun", "sensor", "despun", "matrix", T0 + np.array([0, 1, 3]) * HOUR, mats)
    rc = RangeCalibration(np.diag([2.0, 1.5, 1.0]), gain_cov=np.eye(3) * 1e-6, quantization_counts=1.0)
    s_rot = SensorCalibration("A", {0: rc}, rotations=(st_,))
    s_none = SensorCalibration("A", {0: rc})
    c, _r, t, temp, _k = _stream(2000, lim=3e4)
    r = np.zeros(2000)
    for s in (s_rot, s_none):
        a = calibrate_arrays(t, r, c, temp, None, [Calibration("x", {"A": s})])
        b = calibrate_arrays(t, r, c, temp, None, [Calibration("x", {"A": s})], engine="numpy")
        for key in KEYS:
            np.testing.assert_allclose(a[key], b[key], rtol=1e-11, atol=1e-9, err_msg=key)
    np.testing.assert_array_equal(a["b_sc"], a["b_sensor"])
    a = calibrate_arrays(st_.times_ns, np.zeros(3), np.ones((3, 3)), None, None, [Calibration("x", {"A": s_rot})])
    np.testing.assert_allclose(a["b_sc"], np.einsum("nij,nj->ni", mats, a["b_sensor"]), atol=1e-12)


@pytest.mark.parametrize(("counts", "bit", "nan"), [
    ([524287, 0, 0], quality.SATURATED, False),
    ([0, -524288, 0], quality.SATURATED, False),
    ([524288, 0, 0], quality.INVALID_DIGITS, True),
    ([40000, -40000, 100000], 0, False),          # beyond 16 bits, fine for 20
    ([1000.5, 0, 0], quality.INVALID_DIGITS, True),  # integer counts required by this instrument
    ([np.nan, 0, 0], quality.FILL, True),
])
def test_flags_from_the_instruments_own_adc(counts, bit, nan):
    """calibrate() itself sets the flags, at the calibration's ADC limits (20 bits here), not 16-bit ones."""
    cal = Calibration.from_profile(THIRD)
    ds = calibrate(np.array([T0]), np.array([0.0]), np.array([counts], float), None, None, [cal])
    assert int(ds["quality"][0]) == bit
    assert bool(np.isnan(ds["b_sensor"].values).all()) == nan


def test_non_integer_counts_valid_where_the_scaling_allows():
    rc = RangeCalibration(np.eye(3) * 0.01)
    s = SensorCalibration("A", {0: rc}, adc_bits=16, integer_counts=False)
    ds = calibrate(np.array([T0, T0 + 1]), np.zeros(2), np.array([[0.25, 1.5, -3.75], [32767.0, 0, 0]]), None, None,
                   [Calibration("x", {"A": s})], rescale=np.array([16.0, 1.0]))
    np.testing.assert_array_equal(ds["quality"].values, [0, quality.SATURATED])
    np.testing.assert_allclose(ds["b_sensor"].values[0], [0.04, 0.24, -0.6], rtol=1e-14)


def test_library_calibrate_sets_saturation_and_range_flags_for_selene():
    """Issue 12: a sample at digit 32767 came out quality 0 from the library; now calibrate() flags it, and
    range switches and invalid ranges too."""
    from tests.strategies_pipeline import calibration

    cal = calibration()
    dig = np.array([[32767, 0, 0], [100, 0, 0], [100, 0, 0], [100, 0, 0], [100, 0, 0]], float)
    ds = calibrate(T0 + np.arange(5), np.array([0, 0, 0, 1, 7.0]), dig, np.full(5, 10.0), None, [cal])
    q = ds["quality"].values
    assert q[0] == quality.SATURATED
    assert q[2] & quality.RANGE_SWITCH and q[3] & quality.RANGE_SWITCH and q[4] & quality.INVALID_RANGE
    assert q[1] == 0


def test_l1_dataset_layout_and_total_sigma():
    """The xarray L1: dims, coordinates, units, frames and bit meanings as attributes; total sigma adds the
    profile's noise level (SELENE: 0.1 nT) in quadrature; the calibration-only sigma keeps its name."""
    from fluxcal.simulate.telemetry import simulate_telemetry
    from tests.strategies_pipeline import calibration

    sim = simulate_telemetry(500, seed=2)
    ds = calibrate(sim.time_ns, sim.range, sim.digits.astype(float), sim.temperature_C, None, [calibration()])
    assert ds["b_sc"].dims == ("time", "component") and list(ds["component"].values) == ["x", "y", "z"]
    assert ds["time"].dtype == np.dtype("datetime64[ns]") and ds.sizes["time"] == 500
    assert ds["b_sensor"].attrs["units"] == "nT" and ds["b_sensor"].attrs["frame"] == "sensor-mirror"
    assert ds["b_sc"].attrs["frame"] == "spacecraft" and ds.attrs["instrument"] == "selene-lmag"
    assert "SATURATED" in ds["quality"].attrs["bits"] and list(ds["quality"].attrs["flag_masks"]) == list(
        quality.BITS.values())
    ok = ds["quality"].values & quality.NAN_MASK == 0
    np.testing.assert_allclose(ds["sigma_total_sc"].values[ok] ** 2, ds["sigma_sc"].values[ok] ** 2 + 0.1 ** 2,
                               rtol=1e-12)
    assert np.all(ds["sigma_total_sensor"].values[ok] > ds["sigma_sensor"].values[ok])


@pytest.mark.parametrize("suffix", [".csv", ".nc", ".cdf"])
def test_writers_consume_the_dataset(tmp_path, suffix):
    from fluxcal.pipeline import open_writer
    from fluxcal.pipeline.l1 import read_l1
    from fluxcal.simulate.telemetry import simulate_telemetry
    from tests.strategies_pipeline import calibration

    sim = simulate_telemetry(300, seed=3)
    ds = calibrate(sim.time_ns, sim.range, sim.digits.astype(float), sim.temperature_C, None, [calibration()])
    out = tmp_path / f"l1{suffix}"
    with open_writer(out, {"instrument": "selene-lmag"}) as w:
        w.write(ds)
    back = read_l1(out)
    np.testing.assert_allclose(back.b_sc, ds["b_sc"].values, rtol=1e-6, atol=1e-6, equal_nan=True)
    np.testing.assert_array_equal(back.quality, ds["quality"].values)
    if suffix == ".csv":
        rows = list(csv.DictReader(out.open()))
        assert float(rows[0]["sigma_total_bx_sc"]) == pytest.approx(float(ds["sigma_total_sc"][0, 0]), rel=1e-3)
    elif suffix == ".nc":
        import xarray as xr

        with xr.open_dataset(out, engine="h5netcdf") as nc:
            np.testing.assert_allclose(nc["sigma_total_sc"].values, ds["sigma_total_sc"].values, equal_nan=True)
    else:
        import cdflib

        v = cdflib.CDF(str(out)).varget("B_sc_sigma_total")
        good = np.isfinite(ds["sigma_total_sc"].values)
        np.testing.assert_allclose(v[good], ds["sigma_total_sc"].values[good])


# --------------------------------------------------------------------------- the third instrument
def _third_documents(folder: Path) -> dict[str, Path]:
    """RESULT/OFFSETS.json of the third instrument in the contract's formats (its profile's nominal values,
    orthogonal axes), as a user of a new instrument writes them."""
    from fluxcal.profile import SENSOR_ANGLE_KEYS, load_profile

    prof = load_profile(THIRD)
    zero = dict.fromkeys(SENSOR_ANGLE_KEYS, 0.0)
    ground = {"instrument": prof.name, "ranges": {}, "average": {"ranges_used": [0, 1], "sensor_angles_deg": zero,
                                                                  "sensor_angles_sigma_deg": zero},
              "interaxis_deg": {"sensor": {"xy": 90.0, "yz": 90.0, "zx": 90.0}}}
    offsets = {"instrument": prof.name, "ranges": {}}
    for r, spec in prof.ranges.items():
        xyz = lambda v: dict(zip("xyz", map(float, v)))  # noqa: E731
        ground["ranges"][str(r)] = {"sensitivity_nT_per_digit": xyz(spec.sensitivity),
                                    "sensitivity_sigma": xyz(spec.sensitivity_sigma), "sensor_angles_deg": zero}
        offsets["ranges"][str(r)] = {"offset_nT": xyz(spec.offset_nT), "offset_sigma_nT": xyz(spec.offset_sigma_nT)}
    files = {"ground": folder / "RESULT.json", "offsets": folder / "OFFSETS.json"}
    files["ground"].write_text(json.dumps(ground))
    files["offsets"].write_text(json.dumps(offsets))
    return files


THIRD_ROWS = [  # (range, mx, my, mz) -> expected quality
    (0, 1000, -2000, 3000, 0),
    (0, 524287, 0, 0, quality.SATURATED),
    (0, 0, -524288, 0, quality.SATURATED),
    (0, 40000, 100000, -300000, 0),
    (0, 600000, 0, 0, quality.INVALID_DIGITS | quality.RANGE_SWITCH),
    (1, 5000, 5000, 5000, quality.RANGE_SWITCH),
    (1, 5000, 5000, 5000, quality.RANGE_SWITCH),
    (2, 5000, 5000, 5000, quality.RANGE_SWITCH | quality.INVALID_RANGE),
]


def test_third_instrument_from_a_profile_through_the_library_and_cli(tmp_path):
    """A 20-bit, two-range instrument without coils or mounting, known only by its profile file: the CLI
    ``fluxcal apply`` and the library give its own saturation limits, its ranges and no spacecraft rotation."""
    from tests.catalogue.harness import run_cli

    files = _third_documents(tmp_path)
    t0 = np.datetime64("2030-01-01T00:00:00", "ns")
    lines = ["time,range,mx,my,mz"] + [
        f"{np.datetime_as_string(t0 + np.timedelta64(i * 125_000_000, 'ns'), unit='ns')}Z,{r},{x},{y},{z}"
        for i, (r, x, y, z, _q) in enumerate(THIRD_ROWS)]
    l0 = tmp_path / "l0.csv"
    l0.write_text("\n".join(lines) + "\n")
    out = tmp_path / "l1.csv"
    res = run_cli(["apply", l0, "--ground", files["ground"], "--offsets", files["offsets"], "--instrument", THIRD,
                   "--out", out])
    assert res.code == 0, res.stderr
    rows = list(csv.DictReader(out.open()))
    expect = [q for *_x, q in THIRD_ROWS]
    assert [int(r["quality"]) for r in rows] == expect
    # library, with the calibration made from the profile alone
    cal = Calibration.from_profile(THIRD)
    dig = np.array([x[1:4] for x in THIRD_ROWS], float)
    rng = np.array([x[0] for x in THIRD_ROWS], float)
    t = t0.astype(np.int64) + np.arange(len(THIRD_ROWS)) * 125_000_000
    ds = calibrate(t, rng, dig, None, None, [cal])
    assert list(ds["quality"].values) == expect
    # the CLI's numbers are the profile calibration's: A M - O, no rotation (no mounting)
    bx = np.array([float(r["bx_sensor"]) if r["bx_sensor"] != "nan" else np.nan for r in rows])
    np.testing.assert_allclose(bx, ds["b_sensor"].values[:, 0], atol=1e-6, equal_nan=True)
    assert ds["b_sensor"].values[0, 0] == pytest.approx(0.000954 * 1000 - 0.5, rel=1e-12)
    np.testing.assert_array_equal(ds["b_sc"].values, ds["b_sensor"].values)
    assert ds.attrs["frame_sc"] == ds.attrs["frame_sensor"]


def test_load_calibration_in_memory_and_unknown_instrument(tmp_path):
    """load_calibration takes paths, the parsed dicts or document objects alike; a RESULT.json naming an
    instrument without a profile is refused naming the file, never replaced by SELENE."""
    from fluxcal.calibration.documents import AlignmentDocument, GroundDocument, OffsetsDocument
    from fluxcal.errors import InputError
    from fluxcal.pipeline import load_calibration
    from tests.strategies_pipeline import fixture_dicts, write_fixtures

    files = write_fixtures(tmp_path, alignment_series=True)
    d = fixture_dicts(alignment_series=True)
    from_files = load_calibration(files["ground"], files["offsets"], files["alignment"])
    from_dicts = load_calibration(d["ground"], d["offsets"], d["alignment"])
    from_docs = load_calibration(GroundDocument.from_dict(d["ground"]), OffsetsDocument.from_dict(d["offsets"]),
                                 AlignmentDocument.from_dict(d["alignment"]))
    c, rng, t, temp, _k = _stream(500, lim=3e4)
    rng = np.minimum(rng, 3)
    ref = calibrate_arrays(t, rng, c, temp, None, [from_files])
    for cal in (from_dicts, from_docs):
        out = calibrate_arrays(t, rng, c, temp, None, [cal])
        for key in KEYS:
            np.testing.assert_array_equal(out[key], ref[key])
    d["ground"]["instrument"] = "mag-x"
    with pytest.raises(InputError, match=r"RESULT\.json: key 'instrument'.*mag-x"):
        load_calibration(d["ground"], d["offsets"])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["nT", "counts"]), st.booleans(), st.booleans())
def test_kernel_equals_reference_for_random_calibrations(seed, unit, temperature, series):
    """Property: for random calibrations of the model (any matrix, gains, offsets either way, covariances,
    temperature terms, fixed or slerped rotations) the fused kernel equals the numpy reference."""
    g = np.random.default_rng(seed)
    a = g.normal(0, 1e-3, (9, 9))
    rc = RangeCalibration(matrix=np.eye(3) + g.normal(0, 0.3, (3, 3)), gain=g.uniform(1e-3, 2.0, 3),
                          offset_before=g.normal(0, 50, 3), offset_before_unit=unit, offset_after=g.normal(0, 5, 3),
                          temperature_reference_C=float(g.uniform(-20, 30)) if temperature else None,
                          gain_slope_per_C=g.normal(0, 1e-4, 3), offset_before_slope_per_C=g.normal(0, 0.1, 3),
                          gain_cov=np.diag(g.uniform(0, 1e-3, 3)) ** 2, offset_before_cov=g.uniform(0, 1, 3),
                          matrix_cov=a @ a.T, offset_after_cov=g.uniform(0, 0.5, 3),
                          quantization_counts=float(g.choice([0.0, 1.0])))
    k = 4 if series else 1
    stage = RotationStage.euler(g.uniform(-1.2, 1.2, (k, 3)), g.uniform(0, 0.01, (k, 3)),
                                T0 + np.sort(g.choice(100, k, replace=False)) * HOUR // 10,
                                transposed=bool(g.integers(2)))
    s = SensorCalibration("A", {0: rc}, adc_bits=None, integer_counts=False, rotations=(stage,),
                          time_shift_s=float(g.uniform(-1, 1)))
    n = 64
    c = g.normal(0, 1e4, (n, 3))
    t = T0 + np.sort(g.integers(-HOUR, 11 * HOUR, n))
    cal = [Calibration("x", {"A": s})]
    temp = g.uniform(-50, 50, n)
    kk = g.uniform(0.1, 10, n)
    x = calibrate_arrays(t, np.zeros(n), c, temp, None, cal, rescale=kk)
    y = calibrate_arrays(t, np.zeros(n), c, temp, None, cal, rescale=kk, engine="numpy")
    from fluxcal.pipeline.chain import compiled_kernel

    z = calibrate_arrays(t, np.zeros(n), c, temp, None, cal, rescale=kk, engine="compiled") \
        if compiled_kernel()[0] is not None else x  # the C kernel where installed (required by the tests below)
    for key in KEYS:
        np.testing.assert_allclose(x[key], y[key], rtol=1e-9, atol=1e-9, err_msg=key)
        np.testing.assert_allclose(z[key], y[key], rtol=1e-9, atol=1e-9, err_msg=key)


@pytest.mark.parametrize("engine", ["numba", "compiled"])
@pytest.mark.parametrize("n", [2000, 60_000])  # serial and multi-threaded kernels (one piece per core)
@pytest.mark.parametrize("neighbours", [(None, None), (0.0, 2.0), (float("nan"), 1.0), (1.0, None)])
def test_fused_flags_equal_the_flag_pass(n, neighbours, engine):
    """The flags the fused kernel sets in its own pass equal the separate flag pass and
    ``range_switch_flags`` of the numpy engine, on samples built to hit every flag: NaN, out-of-limit,
    saturated and non-integer counts, non-finite rescale factors, NaN/negative/too-large/fractional and
    uncalibrated ranges (with switches at the chunk's ends against the given neighbours), NaN and
    out-of-bounds temperatures."""
    g = np.random.default_rng(11)
    cal = general_calibration()
    c = g.integers(-(1 << 19) + 3, (1 << 19) - 3, (n, 3)).astype(float)
    pick = g.uniform(size=(n, 3))
    c[pick < 0.02] = np.nan
    c[(pick > 0.02) & (pick < 0.03)] = (1 << 19) - 1
    c[(pick > 0.03) & (pick < 0.04)] = 1 << 22
    c[(pick > 0.04) & (pick < 0.05)] += 0.5
    rng = np.repeat(g.integers(0, 3, n // 40 + 1), 40)[:n].astype(float)
    rp = g.uniform(size=n)
    rng[rp < 0.01] = np.nan
    rng[(rp > 0.01) & (rp < 0.02)] = -1
    rng[(rp > 0.02) & (rp < 0.03)] = 7
    rng[(rp > 0.03) & (rp < 0.04)] = 0.5
    temp = g.uniform(-60, 60, n)
    temp[g.uniform(size=n) < 0.02] = np.nan
    temp[g.uniform(size=n) < 0.02] = 400.0
    k = g.choice([1.0, 0.25, 16.0, np.nan, np.inf], n, p=[0.6, 0.2, 0.16, 0.02, 0.02])
    t = T0 + np.arange(n, dtype=np.int64) * 1_000_000
    prev, nxt = neighbours
    if engine == "compiled":
        _compiled_or_skip()
    edge = n // 2  # range switches exactly where the compiled kernel splits a chunk (one piece per core)
    rng[edge - 3:edge] = 1.0
    rng[edge:edge + 3] = 2.0
    a = calibrate_arrays(t, rng, c, temp, None, [cal], rescale=k, sensor="S1", prev_range=prev, next_range=nxt,
                         engine=engine)
    b = calibrate_arrays(t, rng, c, temp, None, [cal], rescale=k, sensor="S1", prev_range=prev, next_range=nxt,
                         engine="numpy")
    np.testing.assert_array_equal(a["quality"], b["quality"])
    for bit in ("FILL", "INVALID_DIGITS", "SATURATED", "RANGE_SWITCH", "INVALID_RANGE", "TEMPERATURE_BAD",
                "UNCALIBRATED_RANGE"):
        assert ((a["quality"] & quality.BITS[bit]) != 0).any(), bit  # every flag is exercised
    for key in KEYS:
        np.testing.assert_allclose(a[key], b[key], rtol=1e-11, atol=1e-9, err_msg=key)


def _compiled_or_skip():
    """The C kernel's ``correct``; the test skips only where no C compiler could have built it (the set-up,
    ``pip install -e .``, builds it wherever there is one)."""
    import shutil

    from fluxcal.pipeline.chain import compiled_kernel

    fn, why = compiled_kernel()
    if fn is None and not (shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")):
        pytest.skip(f"no C compiler on this machine to build the compiled kernel ({why})")
    assert fn is not None, why  # scripts/setup-env.sh (pip install -e .) builds it
    return fn


def test_compiled_kernel_equals_the_jit_kernel_and_the_reference():
    """The C kernel (``_ckernel.c``, compiled with the package, strict IEEE arithmetic) gives the numba
    kernel's numbers to rounding and the model's numpy reference to 1e-11, on every feature of the model
    (two calibrations by validity, slerped Euler stage with sigmas, counts and nT offsets, temperature,
    rescale, every flag), in one piece and in one piece per core."""
    _compiled_or_skip()
    sets = [general_calibration(), Calibration("test-fgm", {"S1": general_sensor(series=False)},
                                               valid_from_ns=T0 + 4 * HOUR)]
    for n in (3000, 70_000):  # serial, and one piece per core on threads
        c, rng, t, temp, k = _stream(n, seed=2)
        a = calibrate_arrays(t, rng, c, temp, None, sets, rescale=k, sensor="S1", engine="compiled")
        b = calibrate_arrays(t, rng, c, temp, None, sets, rescale=k, sensor="S1", engine="numba")
        r = calibrate_arrays(t, rng, c, temp, None, sets, rescale=k, sensor="S1", engine="numpy")
        np.testing.assert_array_equal(a["quality"], b["quality"])
        np.testing.assert_array_equal(a["quality"], r["quality"])
        assert set(np.unique(a["set_index"])) == {0, 1}
        for key in KEYS:
            np.testing.assert_allclose(a[key], b[key], rtol=1e-12, atol=1e-10, err_msg=key)
            np.testing.assert_allclose(a[key], r[key], rtol=1e-11, atol=1e-9, err_msg=key)


def test_auto_falls_back_to_the_jit_kernel_without_a_current_build(monkeypatch, capsys):
    """"auto" runs the numba kernel where the C kernel is not installed or is of another argument layout
    (a stale build: said once on stderr), and "compiled" then refuses, saying which."""
    import sys

    from fluxcal.errors import InputError
    from fluxcal.pipeline import chain

    monkeypatch.setattr(chain, "_COMPILED", None)
    monkeypatch.setattr(chain, "_KERNEL_ABI", -1)
    if chain.compiled_kernel()[0] is None and "not installed" in chain.compiled_kernel()[1]:
        pytest.skip("no compiled kernel installed: the stale case cannot be made")
    assert chain.compiled_kernel()[0] is None and "stale" in chain.compiled_kernel()[1]
    assert capsys.readouterr().err.count("fluxcal: note: the installed compiled kernel is stale") == 1
    assert chain.resolve_engine("auto") == "numba"
    with pytest.raises(InputError, match="stale"):
        chain.resolve_engine("compiled")
    monkeypatch.setattr(chain, "_COMPILED", None)
    monkeypatch.setattr(chain, "_KERNEL_ABI", 1)
    monkeypatch.setitem(sys.modules, "fluxcal.pipeline._ckernel", None)  # import fails as if absent
    monkeypatch.delattr(sys.modules["fluxcal.pipeline"], "_ckernel", raising=False)
    assert chain.resolve_engine("auto") == "numba"
    with pytest.raises(InputError, match="not installed"):
        chain.resolve_engine("compiled")
    assert capsys.readouterr().err == ""  # no build installed: nothing to say on every run
    monkeypatch.setattr(chain, "_COMPILED", None)


def test_an_in_place_build_older_than_its_source_is_stale(tmp_path, monkeypatch):
    """The installed build is the one of the C source beside it (``pip install -e .`` rebuilt it after the
    last change); a build whose recorded SHA-256 is not that of the source beside it is not used, one with
    no source beside it (a wheel) is."""
    import hashlib
    import types

    from fluxcal.errors import InputError
    from fluxcal.pipeline import chain

    _compiled_or_skip()
    import fluxcal.pipeline._ckernel as built

    src = Path(built.__file__).with_name("_ckernel.c")
    if src.exists():  # a source checkout: the build is of this very source
        assert built.SOURCE_SHA256 == hashlib.sha256(src.read_bytes()).hexdigest(), "rebuild: pip install -e ."
    (tmp_path / "_ckernel.c").write_bytes(b"int x;\n")
    fake = types.SimpleNamespace(__file__=str(tmp_path / "_ckernel.so"), SOURCE_SHA256="0" * 64)
    assert "built from another _ckernel.c" in chain._stale_source(fake)
    fake.SOURCE_SHA256 = hashlib.sha256(b"int x;\n").hexdigest()
    assert chain._stale_source(fake) is None
    assert chain._stale_source(types.SimpleNamespace(__file__=str(tmp_path / "w" / "_ckernel.so"))) is None
    monkeypatch.setattr(chain, "_COMPILED", None)
    monkeypatch.setattr(chain, "_stale_source", lambda m: "was built from another _ckernel.c (test)")
    assert chain.resolve_engine("auto") == "numba"
    with pytest.raises(InputError, match=r"another _ckernel\.c"):
        chain.resolve_engine("compiled")
    monkeypatch.setattr(chain, "_COMPILED", None)


def test_compiled_kernel_checks_its_arguments():
    """Wrong types, shapes or indices into the tables raise before anything is written (no crash, no
    out-of-bounds read): the C kernel takes no argument on trust."""
    from fluxcal.pipeline.chain import make_tables

    fn = _compiled_or_skip()
    n = 5
    t = make_tables([general_calibration()], "S1")

    def args(**over):
        a = {"counts": np.zeros((n, 3)), "rescale": np.ones(n), "range_index": np.zeros(n, np.int64),
             "temp": np.zeros(n), "t_out": np.full(n, T0, np.int64), "quality": np.zeros(n, np.uint16),
             "set_idx": np.zeros(n, np.int64)}
        a.update(over)
        tab = (t.gain, t.gain_slope, t.t_ref, t.offset_before, t.offset_before_slope, t.offset_counts, t.matrix,
               t.offset_after, t.gain_cov, t.offset_before_cov, t.w6, t.mc6, t.oa6, t.quantization, t.n_stages,
               t.kind, t.n_keys, t.t0, t.key_t, t.key_q, t.key_sig, t.rot0, t.drot0, t.sig0,
               np.ascontiguousarray(t.noise) ** 2, True)
        outs = [np.full((n, 3), -7.0) for _ in range(6)]
        rest = (False, np.zeros(0), t.count_min, t.count_max, t.integer_counts, t.n_ranges, t.calibrated, -150.0,
                150.0, False, np.nan, False, np.nan)
        return (*a.values(), *tab, *outs, *rest), outs

    ok, outs = args()
    fn(*ok)
    assert np.isfinite(outs[0]).all() and (outs[0] != -7.0).all()
    for over, err, msg in ((dict(counts=np.zeros((n, 3), np.float32)), TypeError, "counts must be a 2-d array"),
                           (dict(quality=np.zeros(n, np.int64)), TypeError, "quality"),
                           (dict(counts=np.zeros((n, 2))), ValueError, "counts has length 2"),
                           (dict(temp=np.zeros(n + 1)), ValueError, "temp has length"),
                           (dict(set_idx=np.array([0, 0, 3, 0, 0])), ValueError, "sample 2 has set index 3"),
                           (dict(range_index=np.array([0, 0, 0, -1, 0])), ValueError, "sample 3"),
                           (dict(counts=np.zeros((3, n)).T), TypeError, "C-contiguous")):
        bad, outs = args(**over)
        with pytest.raises(err, match=msg):
            fn(*bad)
    ro = np.zeros(n, np.uint16)
    ro.flags.writeable = False
    bad, _ = args(quality=ro)
    with pytest.raises(TypeError, match="quality must be a C-contiguous writable"):
        fn(*bad)
    with pytest.raises(TypeError, match="52 positional"):
        fn(*ok[:-1])


def test_serial_and_parallel_kernels_have_their_own_cache_entries():
    """numba names cache files after the Python function and indexes them by signature only: the two
    builds of the kernel must be two functions, or the parallel one may load the serial machine code."""
    from fluxcal.pipeline import _kernels

    s, p = _kernels._correct_serial, _kernels._correct_parallel
    assert s.py_func is not p.py_func and s.py_func.__qualname__ != p.py_func.__qualname__
    assert p.targetoptions.get("parallel") and not s.targetoptions.get("parallel")
    assert s.py_func.__code__ is p.py_func.__code__  # the same kernel


def test_numba_cache_goes_to_the_user_cache_not_the_package():
    """The JIT kernel's cache entries are written under ``NUMBA_CACHE_DIR`` (fluxcal's user cache folder,
    or the user's own setting), never into ``__pycache__`` beside the installed source."""
    import os
    from pathlib import Path

    import fluxcal.pipeline as pkg
    from fluxcal.pipeline import _kernels

    root = Path(os.environ["NUMBA_CACHE_DIR"]).resolve()
    for disp in (_kernels._correct_serial, _kernels._correct_parallel, _kernels._flag_pass):
        where = Path(disp._cache._cache_path).resolve()
        assert where.is_relative_to(root), where
        assert not where.is_relative_to(Path(pkg.__file__).resolve().parent), where


def test_compiled_kernel_releases_the_gil():
    """The C kernel drops the GIL while it runs, so the write-behind thread and the kernel's other pieces
    run beside it: a Python thread spinning meanwhile keeps counting through a long call at its own rate
    (holding the GIL, the call would let it run for at most one switch interval, 5 ms)."""
    import threading
    import time

    from fluxcal.pipeline.chain import make_tables

    fn = _compiled_or_skip()
    n = 3_000_000
    t = make_tables([general_calibration()], "S1")
    c = np.random.default_rng(3).integers(-1000, 1000, (n, 3)).astype(float)
    ins = (c, np.ones(n), np.zeros(n, np.int64), np.zeros(n), np.arange(n, dtype=np.int64) + T0,
           np.zeros(n, np.uint16), np.zeros(n, np.int64))
    tab = (t.gain, t.gain_slope, t.t_ref, t.offset_before, t.offset_before_slope, t.offset_counts, t.matrix,
           t.offset_after, t.gain_cov, t.offset_before_cov, t.w6, t.mc6, t.oa6, t.quantization, t.n_stages,
           t.kind, t.n_keys, t.t0, t.key_t, t.key_q, t.key_sig, t.rot0, t.drot0, t.sig0,
           np.ascontiguousarray(t.noise) ** 2, True)
    rest = (False, np.zeros(0), t.count_min, t.count_max, t.integer_counts, t.n_ranges, t.calibrated, -150.0,
            150.0, False, np.nan, False, np.nan)
    outs = [np.empty((n, 3)) for _ in range(6)]
    count, stop = [0], threading.Event()

    def spin():
        while not stop.is_set():
            count[0] += 1

    th = threading.Thread(target=spin)
    th.start()
    try:
        c0, t0 = count[0], time.perf_counter()
        time.sleep(0.1)
        rate = (count[0] - c0) / (time.perf_counter() - t0)  # spins per second with the GIL free
        c1, t1 = count[0], time.perf_counter()
        fn(*ins, *tab, *outs, *rest)
        during, took = count[0] - c1, time.perf_counter() - t1
    finally:
        stop.set()
        th.join()
    assert took > 0.03  # long enough to tell
    assert during > rate * max(0.02, 0.25 * took), (during, rate, took)
