"""The telemetry pipeline: truth recovery, chunking, flags, uncertainty, alignment series."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings

from fluxcal.geometry import is_rotation, rotation, rotation_derivatives
from fluxcal.geometry import rotation_matrices as euler_rotations
from fluxcal.pipeline import calibrate, calibrate_l0, load_calibration, quality
from fluxcal.pipeline.chain import make_tables
from fluxcal.pipeline.quality import range_switch_flags
from fluxcal.pipeline.readers import L0Chunk
from fluxcal.pipeline.run import iter_calibrated
from fluxcal.simulate.telemetry import digits_from_field, simulate_telemetry, write_l0_cdf, write_l0_csv
from tests.strategies_pipeline import calibration, field_in_range, truth, write_fixtures

N = 3000


@pytest.fixture(scope="module")
def sim():
    return simulate_telemetry(N, seed=7)


def _quant_bound(sim, cal, q_ok):
    """|error| bound from rounding to integer digits: 0.5 digit through Rᵀ Cε⁻¹, plus 1e-9 nT."""
    m = euler_rotations(cal.alignment.nominal_rad + cal.alignment.deviation_rad[0]).T @ np.linalg.inv(cal.c_eps)
    a = cal.sensitivity[sim.range]
    return 0.5 * np.abs(a[q_ok]) @ np.abs(m).T + 1e-9


@pytest.mark.parametrize("fmt", ["cdf", "csv"])
def test_truth_recovered_all_ranges(sim, tmp_path, fmt):
    """Simulated L0 (all four ranges, switches, saturation) -> output equals the truth within quantization."""
    f = tmp_path / f"l0.{fmt}"
    (write_l0_cdf if fmt == "cdf" else write_l0_csv)(f, sim)
    files = write_fixtures(tmp_path)
    cal = load_calibration(files["ground"], files["offsets"], files["alignment"])
    out = calibrate_l0(f, [cal], chunk_size=777)
    assert set(np.unique(sim.range)) == {0, 1, 2, 3}
    # one output record per input record, in order
    np.testing.assert_array_equal(out["time_ns"], sim.time_ns)
    q = out["quality"]
    sat = (q & quality.SATURATED) != 0
    np.testing.assert_array_equal(sat, sim.saturated)
    sw = np.flatnonzero(np.diff(sim.range))
    assert sw.size >= 6
    expect_sw = np.zeros(N, bool)
    expect_sw[sw] = expect_sw[sw + 1] = True
    np.testing.assert_array_equal((q & quality.RANGE_SWITCH) != 0, expect_sw)
    ok = q == 0
    bound = _quant_bound(sim, sim.calibration, ok)   # the parameters the fixture documents hold
    # CSV stores temperatures with 3 decimals: allow the tiny temperature-model difference
    slack = 1.0 if fmt == "cdf" else 1.02
    assert np.all(np.abs(out["b_sc"][ok] - sim.b_sc[ok]) <= slack * bound + (0 if fmt == "cdf" else 1e-5))
    assert np.all(np.abs(out["b_sensor"][ok] - sim.b_mirror[ok]) <= 2 * bound)
    for r in range(4):  # every range has good samples
        assert np.count_nonzero(ok & (sim.range == r)) > 50


def _perturbed(cal, g):
    """A calibration drawn around the truth by its own sigmas (what a real campaign delivers)."""
    sA = np.sqrt(np.einsum("rii->ri", cal.sensitivity_cov))
    sE = np.sqrt(np.diag(cal.sensor_angles_cov))
    al = cal.alignment
    al2 = dataclasses.replace(al, deviation_rad=al.deviation_rad + g.normal(0, 1, 3) * al.sigma_rad)
    return dataclasses.replace(cal, sensitivity=cal.sensitivity + g.normal(0, 1, sA.shape) * sA,
                               offset=cal.offset + g.normal(0, 1, cal.offset.shape) * cal.offset_sigma,
                               sensor_angles_rad=cal.sensor_angles_rad + g.normal(0, 1, 6) * sE, alignment=al2)


def test_truth_within_calibration_uncertainty_coverage():
    """Monte Carlo (seeded): with calibrations drawn around the truth by their sigmas, the
    reported per-vector sigma is honest: ~68 % / ~95 % of errors within 1σ / 2σ."""
    z = []
    for seed in range(30):
        sim = simulate_telemetry(400, seed=seed)
        g = np.random.default_rng(1000 + seed)
        cal = _perturbed(sim.calibration, g)
        q0 = np.zeros(400, np.uint16)
        out = calibrate(sim.time_ns, sim.range, sim.digits.astype(float), sim.temperature_C, q0, [cal.model])
        ok = ~sim.saturated
        z.append(((out["b_sc"] - sim.b_sc) / out["sigma_sc"])[ok])
    z = np.concatenate(z).ravel()
    c1, c2 = np.mean(np.abs(z) < 1), np.mean(np.abs(z) < 2)
    assert 0.55 < c1 < 0.8, c1
    assert 0.88 < c2 < 0.99, c2


@pytest.mark.slow
def test_sigma_matches_monte_carlo_propagation():
    """First-order propagated sigma equals the spread of outputs over calibrations drawn by the sigmas."""
    cal = truth()
    t = np.zeros(4, np.int64) + np.arange(4)
    range_index = np.array([0, 1, 2, 3])
    dig = np.array([[20000.0, -15000, 9000], [-30000, 12000, 5000], [25000, 25000, -25000], [10000, -20000, 30000]])
    temp = np.array([-20.0, 0.0, 10.0, 30.0])
    q = np.zeros(4, np.uint16)
    ref = calibrate(t, range_index, dig, temp, q, [cal.model])
    g = np.random.default_rng(3)
    outs = np.array([calibrate(t, range_index, dig, temp, q, [_perturbed(cal, g).model], with_sigma=False)["b_sc"]
                     for _ in range(600)])
    spread = outs.std(axis=0)
    # remove the quantization term (not a calibration draw) before comparing
    a = cal.sensitivity[range_index]
    mm = euler_rotations(cal.alignment.nominal_rad + cal.alignment.deviation_rad[0]).T @ np.linalg.inv(cal.c_eps)
    qvar = (np.abs(mm) ** 2 @ (a ** 2 / 12).T).T
    pred = np.sqrt(ref["sigma_sc"] ** 2 - qvar)
    np.testing.assert_allclose(spread, pred, rtol=0.12)


def test_numba_kernel_equals_numpy_reference(sim):
    cal = calibration(alignment_series=True)
    t = np.datetime64("2007-12-31T18:00", "ns").astype(np.int64) + np.arange(N, dtype=np.int64) * 30_000_000_000
    q = quality.digit_flags(sim.digits.astype(float))
    a = calibrate(t, sim.range, sim.digits.astype(float), sim.temperature_C, q, [cal], engine="numba")
    b = calibrate(t, sim.range, sim.digits.astype(float), sim.temperature_C, q, [cal], engine="numpy")
    for k in ("b_sensor", "b_sc", "sigma_sensor", "sigma_sc"):
        np.testing.assert_allclose(a[k], b[k], rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(a["quality"], b["quality"])


def test_chunking_gives_identical_output(sim, tmp_path):
    """Tiny chunks (range switches across chunk borders) give exactly the one-pass result, and
    identical output files."""
    f = write_l0_cdf(tmp_path / "l0.cdf", sim)
    cal = calibration()
    whole = calibrate_l0(f, [cal], chunk_size=10 ** 6)
    for cs in (1, 7, 256):
        part = calibrate_l0(f, [cal], chunk_size=cs) if cs > 1 else None
        if part is None:  # chunk size 1: only a prefix, to keep the test fast
            chunks = [L0Chunk(i, sim.time_ns[i:i + 1], sim.range[i:i + 1].astype(float),
                              sim.digits[i:i + 1].astype(float), sim.temperature_C[i:i + 1]) for i in range(400)]
            parts = list(iter_calibrated(iter(chunks), [cal]))
            q1 = np.concatenate([p["quality"] for p in parts])
            np.testing.assert_array_equal(q1, whole["quality"][:400] & ~np.uint16(
                quality.RANGE_SWITCH * (np.arange(400) == 399)))
            continue
        for k in whole:
            np.testing.assert_array_equal(part[k], whole[k])
    from fluxcal.pipeline import apply_file

    apply_file(f, tmp_path / "a.csv", [cal], chunk_size=13)
    apply_file(f, tmp_path / "b.csv", [cal], chunk_size=10 ** 6)
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


@settings(max_examples=60)
@given(field_in_range())
def test_round_trip_field_digits_field(case):
    """Property: true field -> digits -> field returns the field within half a digit (through Cε⁻¹, Rᵀ)."""
    b, r = case
    cal = truth()
    temp = np.array([5.0])
    dig, sat = digits_from_field(b[None], np.array([r]), temp, cal)
    assert not sat.any()
    out = calibrate(np.zeros(1, np.int64), np.array([r]), dig.astype(float), temp, np.zeros(1, np.uint16),
                    [cal.model])
    m = euler_rotations(cal.alignment.nominal_rad + cal.alignment.deviation_rad[0]).T @ np.linalg.inv(cal.c_eps)
    a = cal.sensitivity[r] * (1 + cal.sensitivity_rel_slope[r] * (5.0 - cal.temperature_reference_C[r]))
    bound = 0.5 * np.abs(m) @ a + 1e-9 * max(1.0, np.abs(b).max())
    assert np.all(np.abs(out["b_sc"][0] - b) <= bound)
    assert out["quality"][0] == 0


# ------------------------------------------------------------------ flags, parametrized
def _one(digits, range_index=0, temp=10.0, t=0, cal=None):
    cal = cal or calibration()
    d = np.asarray([digits], float)
    q = quality.digit_flags(d) | quality.range_flags(np.array([float(range_index)]), np.ones(4, bool))
    return calibrate(np.array([t], np.int64), np.array([float(range_index)]), d,
                     None if temp is None else np.array([temp]), q, [cal])


@pytest.mark.parametrize(("digits", "range_index", "temp", "bit", "nan"), [
    ([40000, 0, 0], 0, 10.0, quality.INVALID_DIGITS, True),
    ([0, -32769, 0], 0, 10.0, quality.INVALID_DIGITS, True),
    ([1.5, 0, 0], 0, 10.0, quality.INVALID_DIGITS, True),
    ([np.nan, 0, 0], 0, 10.0, quality.FILL, True),
    ([32767, 0, 0], 0, 10.0, quality.SATURATED, False),
    ([0, 0, -32768], 0, 10.0, quality.SATURATED, False),
    ([0, 0, 0], 4, 10.0, quality.INVALID_RANGE, True),
    ([0, 0, 0], -1, 10.0, quality.INVALID_RANGE, True),
    ([0, 0, 0], np.nan, 10.0, quality.INVALID_RANGE, True),
    ([0, 0, 0], 0, np.nan, quality.TEMPERATURE_BAD, False),
    ([0, 0, 0], 0, None, quality.TEMPERATURE_BAD, False),
    ([0, 0, 0], 0, 400.0, quality.TEMPERATURE_BAD, False),
])
def test_bad_sample_is_flagged_and_kept(digits, range_index, temp, bit, nan):
    out = _one(digits, range_index, temp)
    assert out["quality"][0] & bit
    assert out["b_sc"].shape == (1, 3)
    assert np.isnan(out["b_sc"]).all() == nan
    assert np.isnan(out["b_sensor"]).all() == nan


def test_uncalibrated_range_and_no_temperature_model():
    cal = truth(temperature_model=False)
    cal = dataclasses.replace(cal, sensitivity=np.where(np.arange(4)[:, None] == 2, np.nan, cal.sensitivity)).model
    assert 2 not in cal.sensor().ranges
    out = _one([100, 100, 100], range_index=2, cal=cal)
    assert out["quality"][0] == quality.UNCALIBRATED_RANGE and np.isnan(out["b_sc"]).all()
    out = _one([100, 100, 100], range_index=1, temp=None, cal=cal)  # no model: a missing temperature is fine
    assert out["quality"][0] == 0


def test_outside_validity_flagged_with_nearest_set():
    base = truth()
    t0 = int(np.datetime64("2008-01-01T00:00", "ns").astype(np.int64))
    day = 86_400 * 10 ** 9
    s1 = dataclasses.replace(base, valid_from_ns=t0, valid_to_ns=t0 + day).model
    s2 = dataclasses.replace(base, valid_from_ns=t0 + 2 * day, valid_to_ns=t0 + 3 * day,
                             offset=base.offset + 1.0).model
    t = np.array([t0 - 1, t0 + 10, t0 + day + 10, t0 + 2 * day + 5, t0 + 4 * day], np.int64)
    n = t.size
    out = calibrate(t, np.zeros(n), np.full((n, 3), 100.0), np.full(n, 10.0), np.zeros(n, np.uint16), [s1, s2])
    flagged = (out["quality"] & quality.OUTSIDE_VALIDITY) != 0
    np.testing.assert_array_equal(flagged, [True, False, True, False, True])
    np.testing.assert_array_equal(out["set_index"], [0, 0, 0, 1, 1])
    assert np.all(np.isfinite(out["b_sc"]))


def test_range_switch_flags_across_chunks():
    r = np.array([0, 0, 1, 1, 1, 2, 2])
    whole = range_switch_flags(r)
    np.testing.assert_array_equal(whole != 0, [0, 1, 1, 0, 1, 1, 0])
    a = range_switch_flags(r[:3], None, r[3])
    b = range_switch_flags(r[3:], r[2], None)
    np.testing.assert_array_equal(np.concatenate([a, b]), whole)


# ------------------------------------------------------------------ geometry pieces
def test_kernel_euler_rotations_match_geometry_and_derivatives():
    """The compiled twin of R(α, β, γ) in the kernel equals fluxcal.geometry's, its derivatives too."""
    from fluxcal.pipeline.chain import euler_kernel

    g = np.random.default_rng(0)
    ang = g.uniform(-1, 1, (5, 3))
    r, d = euler_kernel(ang)
    rt, dt = euler_kernel(ang, transposed=True)
    for k in range(5):
        np.testing.assert_allclose(r[k], rotation(*ang[k]), atol=1e-14)
        np.testing.assert_allclose(d[k], rotation_derivatives(*ang[k]), atol=1e-14)
        np.testing.assert_allclose(rt[k], rotation(*ang[k]).T, atol=1e-14)
        np.testing.assert_allclose(dt[k], np.swapaxes(rotation_derivatives(*ang[k]), -1, -2), atol=1e-14)
    h = 1e-6
    for j in range(3):  # and against central differences
        e = np.zeros(3)
        e[j] = h
        fd = (euler_kernel(ang + e)[0] - euler_kernel(ang - e)[0]) / (2 * h)
        np.testing.assert_allclose(d[:, j], fd, atol=1e-9)


def test_alignment_series_slerp_stays_rotation_and_hits_events():
    """The model's stage sensor-mirror -> spacecraft of an ALIGNMENT.json series: Rᵀ of the nominal attitude
    plus each event's deviation at the events, a rotation between them, the nearest event outside them."""
    from fluxcal.profile import load_profile

    cal = calibration(alignment_series=True)
    st = cal.sensor().rotations[0]
    assert st.kind == "euler-eq12-transposed" and st.n_keys == 2 and st.restricted
    t = np.linspace(st.times_ns[0] - 3600e9, st.times_ns[-1] + 3600e9, 101).astype(np.int64)
    m, _dm, _sig = st.interpolate(t)
    for mk in m:
        assert is_rotation(mk, 1e-12)
    at, _, _ = st.interpolate(st.times_ns)
    nominal = np.radians(load_profile("selene-lmag").attitude_deg)
    dev = np.radians([[0.0, 0.0, 0.0], [2.0, -1.0, 4.0]])   # the fixture's two events
    np.testing.assert_allclose(at, np.swapaxes(euler_rotations(nominal + dev), -1, -2), atol=1e-12)
    # before the first / after the last event the nearest event's rotation holds
    np.testing.assert_allclose(m[0], at[0], atol=1e-12)
    np.testing.assert_allclose(m[-1], at[-1], atol=1e-12)
    out = st.outside(np.array([st.times_ns[0] - 86400 * 10 ** 9, st.times_ns[0]], np.int64))
    np.testing.assert_array_equal(out, [True, False])


def test_tables_stack_sets():
    """Two SELENE sets stacked: the model's tables carry A as gain and Cε⁻¹ as the matrix of every range."""
    from fluxcal.calibration.documents import GroundDocument
    from tests.strategies_pipeline import fixture_dicts

    c = calibration()
    g = GroundDocument.from_dict(fixture_dicts()["ground"])
    t = make_tables([c, c])
    assert t.gain.shape == (2, 4, 3) and t.matrix.shape == (2, 4, 3, 3) and t.matrix_cov.shape == (2, 4, 9, 9)
    np.testing.assert_array_equal(t.gain[1], [g.ranges[r].sensitivity for r in range(4)])
    for r in range(4):
        np.testing.assert_allclose(t.matrix[0, r] @ g.c_epsilon, np.eye(3), atol=1e-14)
    assert t.count_min[0] == -32768 and t.count_max[0] == 32767


def test_parallel_kernel_path_equals_numpy():
    """Chunks above PARALLEL_MIN take the multi-threaded kernel; it agrees with the numpy reference."""
    from fluxcal.pipeline.chain import PARALLEL_MIN

    n = PARALLEL_MIN + 1234
    g = np.random.default_rng(5)
    cal = calibration()
    dig = g.integers(-32768, 32768, (n, 3)).astype(float)
    range_index = g.integers(0, 4, n).astype(float)
    temp = g.uniform(-40, 40, n)
    q = quality.digit_flags(dig)
    t = np.arange(n, dtype=np.int64)
    a = calibrate(t, range_index, dig, temp, q, [cal], engine="numba")
    b = calibrate(t, range_index, dig, temp, q, [cal], engine="numpy")
    for k in ("b_sensor", "b_sc", "sigma_sensor", "sigma_sc"):
        np.testing.assert_allclose(a[k], b[k], rtol=1e-11, atol=1e-9)


def test_format_extras_sensitivity_at_average_angles_and_null_validity():
    """RESULT.json's sensitivities refitted at the average angles are preferred (they belong with Cε
    from those angles); null valid_from/valid_to mean open intervals."""
    from fluxcal.calibration.selene import from_documents
    from fluxcal.profile import load_profile
    from tests.strategies_pipeline import fixture_dicts

    d = fixture_dicts(alignment_series=True)
    d["ground"]["ranges"]["1"]["sensitivity_at_average_angles_nT_per_digit"] = {"x": 0.01, "y": 0.011, "z": 0.012}
    d["ground"]["ranges"]["1"]["sensitivity_at_average_angles_sigma"] = {"x": 1e-6, "y": 1e-6, "z": 1e-6}
    d["offsets"].update(valid_from=None, valid_to=None)
    for ev in d["alignment"]["series"]:
        ev["valid_from"] = ev["valid_to"] = None
    cal = from_documents(d["ground"], d["offsets"], d["alignment"], load_profile("selene-lmag"))
    np.testing.assert_array_equal(cal.sensor().ranges[1].gain, [0.01, 0.011, 0.012])
    assert cal.valid_from_ns < -10 ** 18 and cal.valid_to_ns > 10 ** 18
    assert not cal.sensor().rotations[0].restricted


@pytest.mark.parametrize("bad", ["inf", "1e400", "99999999999999999999", "-1", "4", "1.5"])
@pytest.mark.parametrize("suffix", [".csv", ".nc"])
def test_absurd_range_value_is_flagged_not_cast(tmp_path, bad, suffix):
    """A bad range cell is kept and flagged INVALID_RANGE, for every writer, without numpy warnings."""
    import warnings

    from fluxcal.pipeline.quality import INVALID_RANGE
    from tests.catalogue.harness import run_cli
    from tests.strategies_pipeline import good_rows, write_fixtures, write_l0_csv_rows

    files = write_fixtures(tmp_path)
    rows = good_rows(8)
    rows[3] = (rows[3][0], bad, *rows[3][2:])
    l0 = write_l0_csv_rows(tmp_path / "l0.csv", rows)
    out = tmp_path / f"l1{suffix}"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = run_cli(["apply", l0, "--ground", files["ground"], "--offsets", files["offsets"], "--out", out])
    assert r.code == 0, r.stderr
    assert "Warning" not in r.stderr
    if suffix == ".csv":
        import csv

        q = [int(row["quality"]) for row in csv.DictReader(out.open())]
        assert len(q) == 8 and q[3] & INVALID_RANGE and not any(v & INVALID_RANGE for i, v in enumerate(q) if i != 3)


def test_select_alignment_sources():
    """events: the series as is; trend: smoothed angles at the same events; joint: constant; no times: joint."""
    from fluxcal.calibration.documents import AlignmentDocument
    from fluxcal.errors import InputError

    def select_alignment(d, source):
        return AlignmentDocument.from_dict(d).select(source)

    ev = [{"event": i, "time": f"2008-01-01T0{i}:00:00Z", "valid_from": None, "valid_to": None,
           "alpha_deg": 0.1 * i, "beta_deg": 0.0, "gamma_deg": 0.0, "sigma": {"alpha_deg": 0.1}} for i in range(3)]
    tr = {"points": [{"event": i, "alpha_deg": 0.05 * i, "beta_deg": 0.0, "gamma_deg": 0.0,
                      "sigma": {"alpha_deg": 0.05}} for i in range(3)]}
    doc = {"alpha_deg": 0.1, "beta_deg": 0.0, "gamma_deg": 0.0, "sigma": {}, "series": ev, "trend": tr}
    a = AlignmentDocument.from_dict(doc)
    assert a.select("events") is a
    t = select_alignment(doc, "trend")
    assert [e.deviation_deg[0] for e in t.series] == [0.0, 0.05, 0.1] and t.series[1].time_ns == a.series[1].time_ns
    assert t.series[1].sigma_deg[0] == 0.05
    assert select_alignment(doc, "joint").series is None
    untimed = {**doc, "series": [{**e, "time": None} for e in ev]}
    assert select_alignment(untimed, "events").series is None
    with pytest.raises(InputError, match="trend"):
        select_alignment({**doc, "trend": {"points": tr["points"][:2]}}, "trend")
    with pytest.raises(InputError, match="alignment-source"):
        select_alignment(doc, "median")
