"""The instrument-agnostic calibration model: serialization, validation, math, derivatives, uncertainty."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fluxcal.calibration.model import (
    NEVER,
    Calibration,
    RangeCalibration,
    RotationStage,
    SensorCalibration,
    quaternion_slerp,
)
from fluxcal.errors import InputError
from fluxcal.geometry import rotation, rotation_derivatives

T0 = int(np.datetime64("2008-01-01T00:00:00", "ns").astype(np.int64))
HOUR = 3_600_000_000_000


def general_sensor(name: str = "S1", series: bool = True) -> SensorCalibration:
    """A sensor using every feature: nT and counts offsets, offset after, temperature model, all covariances,
    a slerped Euler stage with sigmas, a time shift, a 20-bit ADC, non-integer counts, an uncalibrated range."""
    g = np.random.default_rng(4)
    m0 = np.eye(3) + g.normal(0, 0.01, (3, 3))
    m1 = np.diag([2.0, 2.1, 1.9]) + g.normal(0, 0.02, (3, 3))
    a = g.normal(0, 1e-6, (9, 9))
    r0 = RangeCalibration(matrix=m0, gain=[0.0023, 0.00232, 0.00228], offset_before=[0.3, -0.5, 1.7],
                          temperature_reference_C=14.7, gain_slope_per_C=[2e-5, -1e-5, 3e-5],
                          offset_before_slope_per_C=[0.01, 0.02, -0.01], gain_cov=np.diag([2e-6, 4e-6, 5e-6]) ** 2,
                          offset_before_cov=[0.1, 0.2, 0.1], matrix_cov=a @ a.T, offset_after_cov=None,
                          quantization_counts=1.0)
    r1 = RangeCalibration(matrix=m1, gain=[1.0, 1.0, 1.0], offset_before=[12.0, -7.5, 3.25],
                          offset_before_unit="counts", offset_after=[1.5, -2.0, 0.5],
                          offset_before_cov=np.diag([0.5, 0.4, 0.3]) ** 2,
                          offset_after_cov=np.diag([0.2, 0.1, 0.3]) ** 2, gain_cov=np.diag([1e-4, 2e-4, 1e-4]) ** 2)
    if series:
        ang = np.radians([[1.0, -2.0, 3.0], [1.5, -1.0, 2.0], [-0.5, 0.5, 4.0]])
        sig = np.radians([[0.1, 0.2, 0.1], [0.2, 0.1, 0.3], [0.1, 0.1, 0.1]])
        stage = RotationStage.euler(ang, sig, T0 + np.array([0, 2, 5]) * HOUR, transposed=True,
                                    valid_from_ns=T0 + np.array([-1, 1, 3]) * HOUR,
                                    valid_to_ns=T0 + np.array([1, 3, 6]) * HOUR, restricted=True)
    else:
        stage = RotationStage.euler(np.radians([1.0, -2.0, 3.0]), np.radians([0.1, 0.2, 0.1]))
    return SensorCalibration(name, {0: r0, 1: r1}, n_ranges=3, adc_bits=20, integer_counts=False,
                             time_shift_s=0.25, frame="sensor-mirror", rotations=(stage,), noise_level_nT=0.05)


def general_calibration() -> Calibration:
    return Calibration("test-fgm", {"S1": general_sensor("S1"), "S2": general_sensor("S2", series=False)},
                       valid_from_ns="2008-01-01T00:00:00Z", valid_to_ns=None, version="v7",
                       provenance={"producer": "test", "numbers": np.arange(3)})


def _samples(n: int = 200, seed: int = 1):
    g = np.random.default_rng(seed)
    counts = g.uniform(-4e5, 4e5, (n, 3))
    rng = g.integers(0, 2, n)
    t = T0 + np.sort(g.integers(-2 * HOUR, 7 * HOUR, n))
    temp = g.uniform(-40, 40, n)
    rescale = g.choice([1.0, 0.25, 16.0], n)
    return counts, rng, t, temp, rescale


# --------------------------------------------------------------------------- serialization
def test_json_round_trip_is_exact(tmp_path):
    cal = general_calibration()
    path = tmp_path / "CAL.json"
    text = cal.to_json(path)
    back = Calibration.from_json(path)
    assert back.to_dict() == cal.to_dict() == json.loads(text)
    assert Calibration.from_json(text).to_dict() == cal.to_dict()
    assert back.valid_from_ns == T0 and back.valid_to_ns == NEVER[1] and back.version == "v7"
    c, r, t, temp, k = _samples()
    for s in ("S1", "S2"):
        a = cal.apply(c, r, t, temp, k, sensor=s)
        b = back.apply(c, r, t, temp, k, sensor=s)
        for key in ("b_sensor", "b_out", "sigma_sensor", "sigma_out", "time_ns"):
            np.testing.assert_array_equal(a[key], b[key])


def test_selene_calibration_round_trip():
    from tests.strategies_pipeline import calibration

    cal = calibration(alignment_series=True)
    back = Calibration.from_dict(json.loads(cal.to_json()))
    assert back.to_dict() == cal.to_dict()
    s = back.sensor()
    assert s.count_min == -32768 and s.count_max == 32767 and s.integer_counts
    assert s.rotations[0].kind == "euler-eq12-transposed" and s.rotations[0].n_keys == 2


def _bad(**kw):
    base = {"matrix": np.eye(3)}
    base.update(kw)
    return lambda: RangeCalibration(**base)


@pytest.mark.parametrize(("make", "match"), [
    (_bad(matrix=np.eye(2)), "shape"),
    (_bad(matrix=np.zeros((3, 3))), "invertible"),
    (_bad(gain=[1.0, np.nan, 1.0]), "finite"),
    (_bad(offset_before_unit="gauss"), "'nT' or 'counts'"),
    (_bad(gain_cov=[[1, 2, 0], [0, 1, 0], [0, 0, 1]]), "symmetric"),
    (_bad(matrix_cov=np.eye(3)), r"shape \(9, 9\)"),
    (_bad(temperature_reference_C=float("inf")), "finite temperature"),
    (_bad(quantization_counts=-1.0), "count step"),
    (lambda: RotationStage.fixed(np.diag([1.0, 1.0, -1.0])), "proper rotation"),
    (lambda: RotationStage.euler(np.zeros((2, 3)), times_ns=[5, 5]), "increasing"),
    (lambda: RotationStage("x", "a", "b", "quaternion", [0], np.eye(3)[None]), "kind"),
    (lambda: SensorCalibration("S", {0: RangeCalibration(np.eye(3))}, n_ranges=0), "n_ranges"),
    (lambda: SensorCalibration("S", {0: RangeCalibration(np.eye(3))}, adc_bits=1), "adc_bits"),
    (lambda: SensorCalibration("S", {0: "A"}), "RangeCalibration"),
    (lambda: Calibration("x", {}), "at least one"),
    (lambda: Calibration("x", {"S": general_sensor()}, valid_from_ns=10, valid_to_ns=5), "later"),
    (lambda: Calibration("x", {"S": general_sensor()}, valid_from_ns="yesterday"), "ISO 8601"),
])
def test_bad_model_is_refused(make, match):
    with pytest.raises(InputError, match=match):
        make()


@pytest.mark.parametrize(("mutate", "match"), [
    (lambda d: d.update(format="something"), "fluxcal calibration file"),
    (lambda d: d.update(format_version=99), "upgrade"),
    (lambda d: d.pop("sensors"), "sensors"),
    (lambda d: d["sensors"]["S1"]["ranges"]["0"].pop("matrix"), r"sensors\.S1\.ranges\.0\.matrix"),
    (lambda d: d["sensors"]["S1"]["ranges"]["1"].update(gain=[1, 2]), r"ranges\.1\.gain"),
    (lambda d: d["sensors"]["S1"]["rotations"][0].update(kind="spin"), r"rotations\[0\]\.kind"),
    (lambda d: d["sensors"]["S1"]["rotations"][0].update(times=["2008-01-01", "bad", "2008-01-03"]), "times"),
    (lambda d: d.update(valid_from="2008-13-45"), "valid_from"),
])
def test_bad_calibration_file_is_refused_naming_the_key(mutate, match):
    d = general_calibration().to_dict()
    mutate(d)
    with pytest.raises(InputError, match=match) as exc:
        Calibration.from_dict(d, "CAL.json")
    assert str(exc.value).startswith("CAL.json")


def test_bad_json_file(tmp_path):
    p = tmp_path / "CAL.json"
    p.write_text("{not json")
    with pytest.raises(InputError, match="valid JSON"):
        Calibration.from_json(p)
    with pytest.raises(InputError, match="no such file"):
        Calibration.from_json(tmp_path / "missing.json")


# --------------------------------------------------------------------------- the math
def test_apply_by_hand_one_sample():
    """Every term of the model's math, one sample, computed by hand."""
    s = general_sensor(series=False)
    c = np.array([[1000.5, -2000.25, 3000.0]])
    for r, temp in ((0, 30.0), (1, 5.0)):
        rc = s.ranges[r]
        out = s.apply(c, [r], [T0], [temp], [0.5])
        cp = c[0] * 0.5
        dt = temp - rc.temperature_reference_C if rc.has_temperature_model else 0.0
        g = rc.gain * (1 + rc.gain_slope_per_C * dt)
        ob = rc.offset_before + rc.offset_before_slope_per_C * dt
        u = g * (cp - ob) if rc.offset_before_unit == "counts" else g * cp - ob
        b = rc.matrix @ u + rc.offset_after
        np.testing.assert_allclose(out["b_sensor"][0], b, rtol=1e-14)
        np.testing.assert_allclose(out["b_out"][0], rotation(*s.rotations[0].angles_rad[0]).T @ b, rtol=1e-13)
        assert out["time_ns"][0] == T0 + 250_000_000


def test_apply_marks_invalid_and_uncalibrated_nan():
    s = general_sensor()
    out = s.apply(np.ones((5, 3)), [0, 2, 3, -1, 0.5], np.full(5, T0), None, None)
    np.testing.assert_array_equal(out["calibrated"], [True, False, False, False, False])
    assert np.isnan(out["b_out"][1:]).all() and np.isfinite(out["b_out"][0]).all()


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 1), st.floats(-60, 60), st.sampled_from([1.0, 0.0625, 4.0]),
       st.lists(st.floats(-3e5, 3e5, allow_nan=False), min_size=3, max_size=3))
def test_apply_then_invert_recovers_counts(r, temp, rescale, counts):
    """Property: invert(apply(c)) == c for any range, temperature (with or without the model) and rescale."""
    s = general_sensor(series=False)
    c = np.array([counts])
    out = s.apply(c, [r], [T0], [temp], [rescale])
    back = s.invert(out["b_sensor"], [r], [temp], [rescale])
    np.testing.assert_allclose(back, c, rtol=1e-9, atol=1e-6)


def test_quaternion_of_matrix_matches_scipy():
    """The written-out Shepperd conversion against scipy, with every branch (each diagonal element and
    the trace largest) and the 180° rotations about each axis; q and -q are the same rotation."""
    from scipy.spatial.transform import Rotation

    from fluxcal.geometry import matrix_from_quaternion as _matrix_from_quat
    from fluxcal.geometry import quaternion_from_matrix as _quat_from_matrix

    r = Rotation.random(3000, random_state=7)
    m = np.concatenate([r.as_matrix(), np.diag([1.0, -1, -1])[None], np.diag([-1.0, 1, -1])[None],
                        np.diag([-1.0, -1, 1])[None], np.eye(3)[None]])
    q = _quat_from_matrix(m)
    ref = Rotation.from_matrix(m).as_quat()
    err = np.minimum(np.abs(q - ref).max(axis=1), np.abs(q + ref).max(axis=1))
    assert err.max() < 1e-14
    tr = np.trace(m, axis1=1, axis2=2)
    choice = np.argmax(np.column_stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2], tr]), axis=1)
    assert set(choice.tolist()) == {0, 1, 2, 3}  # every branch exercised
    np.testing.assert_allclose(_matrix_from_quat(q), m, atol=1e-14)
    assert _quat_from_matrix(m[:3000].reshape(30, 100, 3, 3)).shape == (30, 100, 4)


# --------------------------------------------------------------------------- rotations
def test_slerp_matches_scipy_and_model():
    from scipy.spatial.transform import Rotation, Slerp

    from fluxcal.pipeline.chain import slerp_kernel

    g = np.random.default_rng(2)
    r0 = Rotation.random(50, random_state=3)
    small = Rotation.from_rotvec(g.normal(0, 1e-7, (50, 3)))
    for r1 in (Rotation.random(50, random_state=4), r0 * small):
        f = g.uniform(0, 1, 50)
        q0, q1 = r0.as_quat(), r1.as_quat()
        q1 = np.where(g.uniform(size=(50, 1)) < 0.5, -q1, q1)  # either sign: the shortest arc is taken
        ref = np.stack([Slerp([0, 1], Rotation.concatenate([r0[i], r1[i]]))(f[i]).as_matrix() for i in range(50)])
        for q in (quaternion_slerp(q0, q1, f), slerp_kernel(q0, q1, f)):
            np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), ref, atol=1e-12)


def test_rotation_stage_keys_hold_and_derivatives():
    st_ = general_sensor().rotations[0]
    m, dm, sig = st_.interpolate(st_.times_ns)
    np.testing.assert_allclose(m, st_.matrices, atol=1e-13)
    np.testing.assert_allclose(sig, st_.angle_sigma_rad, atol=1e-15)
    before, _, _ = st_.interpolate([st_.times_ns[0] - 10 * HOUR, st_.times_ns[-1] + 10 * HOUR])
    np.testing.assert_allclose(before, st_.matrices[[0, -1]], atol=1e-13)
    # the derivative at an interpolated rotation is that of the Euler angles of that rotation
    t = np.array([T0 + HOUR, T0 + 3 * HOUR])
    m, dm, _ = st_.interpolate(t)
    from fluxcal.geometry import rotation_angles_batch

    ang = rotation_angles_batch(np.swapaxes(m, -1, -2))
    for i in range(2):
        np.testing.assert_allclose(m[i], rotation(*ang[i]).T, atol=1e-13)
        np.testing.assert_allclose(dm[i], np.swapaxes(rotation_derivatives(*ang[i]), -1, -2), atol=1e-13)
    np.testing.assert_array_equal(st_.outside(T0 + np.array([-2, 0, 2, 7]) * HOUR), [True, False, False, True])


def test_multi_stage_chain_composes():
    """Two stages apply in order: B_2 = M_2 M_1 B_sensor, with both angle uncertainties."""
    s1 = general_sensor(series=False)
    extra = RotationStage.euler(np.radians([10.0, 0.0, -5.0]), np.radians([0.5, 0.5, 0.5]), transposed=False,
                                name="spacecraft -> despun", from_frame="spacecraft", to_frame="despun")
    s2 = SensorCalibration("S2", s1.ranges, 3, 20, None, None, False, 0.25, "sensor-mirror",
                           (s1.rotations[0], extra), 0.05)
    c, r, t, temp, k = _samples(20)
    a, b = s1.apply(c, r, t, temp, k), s2.apply(c, r, t, temp, k)
    np.testing.assert_allclose(b["b_frames"][0], a["b_out"], rtol=1e-14)
    np.testing.assert_allclose(b["b_out"], a["b_out"] @ rotation(*np.radians([10.0, 0.0, -5.0])).T, rtol=1e-12,
                               atol=1e-9)
    assert np.all(b["sigma_out"] > 0) and s2.output_frame == "despun"


# --------------------------------------------------------------------------- uncertainty
def _flat_params(rc: RangeCalibration, stage: RotationStage) -> tuple[np.ndarray, np.ndarray]:
    p = np.concatenate([rc.gain, rc.offset_before, rc.matrix.ravel(), rc.offset_after, stage.angles_rad[0]])
    cov = np.zeros((21, 21))
    for sl, c in ((slice(0, 3), rc.gain_cov), (slice(3, 6), rc.offset_before_cov), (slice(6, 15), rc.matrix_cov),
                  (slice(15, 18), rc.offset_after_cov)):
        if c is not None:
            cov[sl, sl] = c
    cov[18:, 18:] = np.diag(stage.angle_sigma_rad[0] ** 2)
    return p, cov


def _rebuilt(rc: RangeCalibration, p: np.ndarray) -> SensorCalibration:
    r2 = RangeCalibration(matrix=p[6:15].reshape(3, 3), gain=p[:3], offset_before=p[3:6],
                          offset_before_unit=rc.offset_before_unit, offset_after=p[15:18],
                          temperature_reference_C=rc.temperature_reference_C, gain_slope_per_C=rc.gain_slope_per_C,
                          offset_before_slope_per_C=rc.offset_before_slope_per_C)
    return SensorCalibration("S", {0: r2}, rotations=(RotationStage.euler(p[18:21]),), adc_bits=None,
                             integer_counts=False)


@pytest.mark.parametrize("r", [0, 1])
def test_sigma_is_first_order_propagation_finite_differences(r):
    """Exact cross-check: the model's variances equal diag(J Σ Jᵀ), J by central finite differences of apply
    over all 21 parameters (gain, offset before, matrix, offset after, angles); quantization removed."""
    s = general_sensor(series=False)
    rc = s.ranges[r]
    p, cov = _flat_params(rc, s.rotations[0])
    c = np.array([[81000.0, -52000.5, 37000.0]])
    temp, k = [25.0], [0.5]
    ref = s.apply(c, [r], [T0], temp, k)
    quant = (rc.gain * (1 + rc.gain_slope_per_C * (25.0 - (rc.temperature_reference_C or 25.0))) * 0.5
             * rc.quantization_counts) ** 2 / 12
    jac_s, jac_o = np.zeros((3, 21)), np.zeros((3, 21))
    for i in range(21):
        h = 1e-7 * max(abs(p[i]), 1e-3)
        e = np.zeros(21)
        e[i] = h
        up = _rebuilt(rc, p + e).apply(c, [0], [T0], temp, k)
        dn = _rebuilt(rc, p - e).apply(c, [0], [T0], temp, k)
        jac_s[:, i] = (up["b_sensor"][0] - dn["b_sensor"][0]) / (2 * h)
        jac_o[:, i] = (up["b_out"][0] - dn["b_out"][0]) / (2 * h)
    mq = rc.matrix @ np.diag(quant) @ rc.matrix.T
    var_s = np.diag(jac_s @ cov @ jac_s.T + mq)
    rt = rotation(*s.rotations[0].angles_rad[0]).T
    var_o = np.diag(jac_o @ cov @ jac_o.T + rt @ mq @ rt.T)
    np.testing.assert_allclose(ref["sigma_sensor"][0] ** 2, var_s, rtol=1e-6)
    np.testing.assert_allclose(ref["sigma_out"][0] ** 2, var_o, rtol=1e-6)


def test_sigma_matches_monte_carlo_of_the_parameters():
    """Seeded Monte Carlo: the spread of the output over parameters drawn from their covariances equals the
    propagated sigma (quantization is not a parameter draw and is left out)."""
    s = general_sensor(series=False)
    rc = s.ranges[1]
    rc0 = RangeCalibration(**{**{k: getattr(rc, k) for k in rc.__dataclass_fields__}, "quantization_counts": 0.0})
    s0 = SensorCalibration("S", {0: rc0}, rotations=s.rotations, adc_bits=None, integer_counts=False)
    p, cov = _flat_params(rc0, s.rotations[0])
    c = np.array([[40000.0, -30000.0, 20000.0]])
    ref = s0.apply(c, [0], [T0], [10.0], [1.0])
    g = np.random.default_rng(11)
    draws = g.multivariate_normal(p, cov, 1500)
    outs = np.array([_rebuilt(rc0, d).apply(c, [0], [T0], [10.0], [1.0])["b_out"][0] for d in draws])
    np.testing.assert_allclose(outs.std(axis=0), ref["sigma_out"][0], rtol=0.08)


# --------------------------------------------------------------------------- the SELENE producer
def test_selene_matrix_covariance_equals_paper_angle_term():
    """J_M Σ_M J_Mᵀ (model, Cε⁻¹ element covariance) equals the paper's J_ε Σ_ε J_εᵀ,
    J_ε[:, k] = −Cε⁻¹ (∂Cε/∂ε_k) B_mirror, with ∂Cε/∂ε by finite differences (independent)."""
    from fluxcal.calibration.selene import matrix_covariance
    from fluxcal.geometry import c_epsilon

    ang = np.radians([0.328, -0.035, -0.377, 0.481, 0.324, -0.041]) * 20
    cov_e = np.diag(np.radians([0.01, 0.02, 0.015, 0.01, 0.03, 0.02]) ** 2)
    mx, cov_m = matrix_covariance(ang, cov_e)
    ce = c_epsilon(ang[:3], ang[3:])
    np.testing.assert_allclose(mx @ ce, np.eye(3), atol=1e-14)
    u = np.array([30.0, -12.0, 55.0])
    bm = mx @ u
    jm = np.zeros((3, 9))
    for p in range(3):
        jm[p, 3 * p:3 * p + 3] = u
    model_term = jm @ cov_m @ jm.T
    je = np.zeros((3, 6))
    for k in range(6):
        e = np.zeros(6)
        e[k] = 1e-7
        dce = (c_epsilon((ang + e)[:3], (ang + e)[3:]) - c_epsilon((ang - e)[:3], (ang - e)[3:])) / 2e-7
        je[:, k] = -mx @ dce @ bm
    np.testing.assert_allclose(model_term, je @ cov_e @ je.T, rtol=1e-6)


def test_from_results_in_memory_equals_files(tmp_path):
    """Ground, offsets and alignment fitted in memory -> Calibration.from_results: the same L1 (fields and
    sigmas) as load_calibration on the documents those results write; no calibration file needed."""
    import warnings

    from fluxcal.calibration.documents import GroundDocument
    from fluxcal.ground import GroundFitter
    from fluxcal.inflight import alignment_document, fit_events
    from fluxcal.io import write_json
    from fluxcal.offsets.campaign import (
        fit_shield_campaign,
        load_sensitivities,
        offsets_document,
        read_shield_campaign,
    )
    from fluxcal.pipeline import calibrate
    from fluxcal.pipeline import load_calibration as load_sets
    from fluxcal.profile import load_profile
    from fluxcal.simulate.ground import simulate_ground
    from fluxcal.simulate.samc import simulate_samc
    from fluxcal.simulate.shield import simulate_shield, write_shield_campaign
    from fluxcal.simulate.telemetry import simulate_telemetry

    prof = load_profile("selene-lmag")
    ground = GroundFitter(random_state=0).fit(simulate_ground(prof, seed=3, samples_per_level=16).campaign())
    gpath = tmp_path / "RESULT.json"
    GroundDocument.from_result(ground, str(gpath)).to_json(gpath)
    data, truth = simulate_shield(prof, seed=4, samples_per_block=8)
    camp = read_shield_campaign(write_shield_campaign(tmp_path / "shield", data, truth))
    ocal = load_sensitivities(camp.profile, GroundDocument.from_json(gpath), sorted(set(camp.range.tolist())))
    offsets = fit_shield_campaign(camp, ocal)
    sim = simulate_samc(n_events=6, seed=5, spacing_s=3600.0, start_utc="2008-01-01T00:00:00")
    sim.write_csv(tmp_path / "EVENTS.csv")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        align = fit_events(tmp_path / "EVENTS.csv", prof)
    cal = Calibration.from_results(ground, offsets, align, prof)
    opath, apath = tmp_path / "OFFSETS.json", tmp_path / "ALIGNMENT.json"
    write_json(opath, offsets_document(offsets, prof, ocal, None, version="x"))
    write_json(apath, alignment_document(align, prof.name, "x"))
    sets = [load_sets(gpath, opath, apath)]
    tel = simulate_telemetry(600, seed=9, start="2008-01-01T01:00:00")
    a = calibrate(tel.time_ns, tel.range, tel.digits.astype(float), tel.temperature_C, None, [cal])
    b = calibrate(tel.time_ns, tel.range, tel.digits.astype(float), tel.temperature_C, None, sets)
    for k in ("b_sensor", "b_sc", "sigma_sensor", "sigma_sc", "quality"):
        np.testing.assert_array_equal(a[k].values, b[k].values)
    assert cal.sensor().rotations[0].n_keys == 6
    with pytest.raises(InputError, match="fit result"):
        Calibration.from_results(object(), offsets, align, prof)


def test_rotation_stage_outside_equals_the_interval_by_interval_test():
    """``RotationStage.outside`` (a union of the events' validity intervals and one search per sample)
    equals testing every interval for every sample: overlapping, nested, adjacent, empty and open ones."""
    from fluxcal.calibration.model import _interval_union

    g = np.random.default_rng(8)
    for trial in range(30):
        k = int(g.integers(1, 40))
        lo = np.sort(g.integers(0, 1000, k)) * HOUR
        hi = lo + g.integers(-2, 80, k) * HOUR  # some empty (hi <= lo), some overlapping or nested
        if trial % 5 == 0:
            hi[-1] = NEVER[1]
            lo[0] = NEVER[0]
        t = np.sort(np.concatenate([g.integers(-10, 1100, 500) * HOUR, lo, hi, lo - 1, hi - 1]))
        brute = np.ones(t.shape, bool)
        for a, b in zip(lo, hi):
            brute &= ~((t >= a) & (t < b))
        st_ = RotationStage(name="s", from_frame="a", to_frame="b", kind="euler-eq12", matrices=None,
                            angles_rad=np.zeros((k, 3)), times_ns=np.arange(k) * HOUR, valid_from_ns=lo,
                            valid_to_ns=hi, restricted=True)
        np.testing.assert_array_equal(st_.outside(t), brute)
        starts, ends = _interval_union(lo, hi)
        assert np.all(starts[1:] > ends[:-1])  # disjoint and sorted


def test_a_rotation_series_names_its_first_improper_key():
    """The keys of a rotation series are checked all at once (a series may hold thousands): the first key that
    is not a proper rotation (a reflection, a scaled matrix, an inversion) is named, and the verdict on each key is
    numpy.allclose(M M^T, I, atol=1e-9) and det M > 0, key by key."""
    from fluxcal.geometry import rotation_and_derivatives

    rng = np.random.default_rng(11)
    good = rotation_and_derivatives(rng.uniform(-3, 3, (6, 3)))[0]
    for j, bad in ((3, np.diag([1.0, 1.0, -1.0])), (5, good[5] * (1 + 1e-4)), (1, -good[1])):
        m = good.copy()
        m[j] = bad
        with pytest.raises(InputError, match=f"key {j}.*proper rotation"):
            RotationStage("s", "a", "b", "matrix", np.arange(6, dtype=np.int64), m)
    # off-diagonal errors of M M^T from 0 to a few 1e-9 (atol 1e-9 there; the diagonal also has rtol 1e-5)
    near = good + rng.choice([0.0, 2e-10, 3e-9], size=(6, 1, 1)) * rng.standard_normal((6, 3, 3))
    expected = [bool(np.allclose(k @ k.T, np.eye(3), atol=1e-9) and np.linalg.det(k) > 0) for k in near]
    if all(expected):
        assert RotationStage("s", "a", "b", "matrix", np.arange(6, dtype=np.int64), near).n_keys == 6
    else:
        with pytest.raises(InputError, match=f"key {expected.index(False)}"):
            RotationStage("s", "a", "b", "matrix", np.arange(6, dtype=np.int64), near)
