"""The one reader/writer of RESULT/OFFSETS/ALIGNMENT/SCALAR.json (fluxcal.calibration.documents).

Layers: hand-computed values of small documents (the sensitivity choice, the covariance and sigma
rules), byte-exact round trips of real fitter output, the bad-input suite for every document kind,
and Hypothesis round trips of generated documents.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fluxcal.calibration.documents import (
    DOCUMENTS,
    AlignmentDocument,
    GroundDocument,
    OffsetsDocument,
    ScalarDocument,
    check_instrument,
    parse_time,
    read_json,
)
from fluxcal.errors import InputError
from fluxcal.io import write_json

XYZ = ("x", "y", "z")
SENS = ("phi_x", "phi_y", "phi_z", "theta_x", "theta_y", "theta_z")
COIL = ("varphi_x", "varphi_y", "varphi_z", "lambda_x", "lambda_y", "lambda_z")


def _xyz(*v: float) -> dict[str, float]:
    return dict(zip(XYZ, v, strict=True))


def _ground(at_average: bool = True, covariance: bool = False, avg_sigma: bool = True) -> dict[str, Any]:
    ang = dict(zip(SENS, [0.3, -0.1, 0.2, 0.4, 0.2, -0.3], strict=True))
    r: dict[str, Any] = {
        "sensitivity_nT_per_digit": _xyz(0.0023, 0.0024, 0.0025),
        "sensitivity_sigma": _xyz(1e-6, 2e-6, 3e-6),
        "sensor_angles_deg": ang, "sensor_angles_sigma_deg": dict.fromkeys(SENS, 0.02),
        "coil_angles_deg": dict.fromkeys(COIL, 0.0), "coil_angles_sigma_deg": dict.fromkeys(COIL, 0.01),
        "min_correlation": 0.99999, "used_in_average": True, "status": "ok"}
    if at_average:
        r["sensitivity_at_average_angles_nT_per_digit"] = _xyz(0.00231, 0.00241, 0.00251)
        r["sensitivity_at_average_angles_sigma"] = _xyz(4e-6, 5e-6, 6e-6)
    if covariance:
        r["covariance"] = {"parameters": ["A_x", "A_y", "phi_x", "A_z"], "matrix": [
            [1e-12, 2e-13, 0.5, 3e-13], [2e-13, 4e-12, 0.0, 5e-13], [0.5, 0.0, 1.0, 0.0], [3e-13, 5e-13, 0.0, 9e-12]]}
    r2 = copy.deepcopy(r)
    r2["sensor_angles_sigma_deg"] = dict.fromkeys(SENS, 0.04)
    avg: dict[str, Any] = {"ranges_used": [0, 1], "sensor_angles_deg": ang, "coil_angles_deg": dict.fromkeys(COIL, 0.0)}
    if avg_sigma:
        avg["sensor_angles_sigma_deg"] = dict.fromkeys(SENS, 0.01)
    return {"instrument": "selene-lmag", "fluxcal_version": "x", "ranges": {"0": r, "1": r2}, "average": avg,
            "interaxis_deg": {"sensor": {"xy": 90, "yz": 90, "zx": 90}, "coil": {"xy": 90, "yz": 90, "zx": 90}}}


def _offsets() -> dict[str, Any]:
    return {"instrument": "selene-lmag", "ranges": {"0": {
        "offset_nT": _xyz(0.1, -0.5, -1.7), "offset_sigma_nT": _xyz(0.1, -0.2, 0.3),
        "temperature_slope_nT_per_C": _xyz(0.01, 0.0, 0.0), "temperature_slope_sigma": _xyz(0.001, 0.001, 0.001),
        "temperature_dependence_significant": {"x": True, "y": False, "z": False},
        "temperature_model": {"reference_C": 14.7, "offset_slope_nT_per_C": _xyz(0.01, 0, 0)}}},
        "valid_from": "2008-01-01T00:00:00Z", "valid_to": "2008-01-02T00:00:00Z", "method": "sensor flips"}


def _alignment(series: bool = True) -> dict[str, Any]:
    d: dict[str, Any] = {"instrument": "selene-lmag", "alpha_deg": 0.1, "beta_deg": -0.2, "gamma_deg": 0.3,
                         "dx_m": 0.01, "sigma": {"alpha_deg": 0.07, "beta_deg": 0.18, "gamma_deg": 0.1, "dx_m": 0.01},
                         "chi2_reduced": 1.1, "events": [], "free": ["alpha_deg", "beta_deg", "gamma_deg", "dx_m"]}
    if series:
        d["series"] = [
            {"event": "e1", "time": "2008-01-01T00:00:00Z", "valid_from": None, "valid_to": "2008-01-01T12:00:00Z",
             "alpha_deg": 0.0, "beta_deg": 0.0, "gamma_deg": 0.0, "sigma": {"alpha_deg": 0.07}},
            {"event": "e2", "time": "2008-01-02T00:00:00Z", "valid_from": "2008-01-01T12:00:00Z", "valid_to": None,
             "alpha_deg": 2.0, "beta_deg": -1.0, "gamma_deg": 4.0}]
        d["trend"] = {"points": [{"alpha_deg": 0.5, "beta_deg": 0.5, "gamma_deg": 0.5, "sigma": {"alpha_deg": 0.01}},
                                 {"alpha_deg": 1.5, "beta_deg": -0.5, "gamma_deg": 3.5}]}
    return d


def _scalar() -> dict[str, Any]:
    keys = ScalarDocument.NAMES
    vals = [1.001, 0.999, 1.0, 0.5, -0.2, 0.1, 0.01, -0.02, 0.03]
    return {"parameters": dict(zip(keys, vals, strict=True)), "sigma": {**dict.fromkeys(keys, 0.001), "scale_z": None},
            "condition_number": 12.5, "undetermined": [], "residual_std_nT_before": 3.0,
            "residual_std_nT_after": 0.1, "residual_mean_nT_before": 1.0, "residual_mean_nT_after": 0.0}


# --------------------------------------------------------------------------- the sensitivity choice
def test_sensitivity_is_the_at_average_refit_when_present():
    """Table 6 practice: the sensitivity refitted at the average angles goes with Cε(average)."""
    g = GroundDocument.from_dict(_ground())
    np.testing.assert_array_equal(g.ranges[0].sensitivity, [0.00231, 0.00241, 0.00251])
    np.testing.assert_array_equal(g.ranges[0].sensitivity_sigma, [4e-6, 5e-6, 6e-6])
    assert g.ranges[0].sensitivity_source == "at_average_angles"
    np.testing.assert_array_equal(g.ranges[0].sensitivity_fit, [0.0023, 0.0024, 0.0025])
    g2 = GroundDocument.from_dict(_ground(at_average=False))
    np.testing.assert_array_equal(g2.ranges[0].sensitivity, [0.0023, 0.0024, 0.0025])
    np.testing.assert_array_equal(g2.ranges[0].sensitivity_sigma, [1e-6, 2e-6, 3e-6])
    assert g2.ranges[0].sensitivity_source == "range_fit"
    arr = g.sensitivity_array(4)
    assert arr.shape == (4, 3) and np.isnan(arr[2:]).all() and arr[1, 2] == 0.00251


def test_sensitivity_keys_name_the_chosen_values():
    """The raw-document helper and the parsed property make the same choice."""
    from fluxcal.calibration.documents import sensitivity_keys

    for d in (_ground(), _ground(at_average=False)):
        g = GroundDocument.from_dict(d)
        for r, tab in d["ranges"].items():
            k, s = sensitivity_keys(tab)
            np.testing.assert_array_equal(g.ranges[int(r)].sensitivity, [tab[k][a] for a in XYZ])
            np.testing.assert_array_equal(g.ranges[int(r)].sensitivity_sigma, [tab[s][a] for a in XYZ])
    assert sensitivity_keys({}) == ("sensitivity_nT_per_digit", "sensitivity_sigma")


def test_at_average_without_its_sigma_uses_the_fit_sigma():
    d = _ground()
    del d["ranges"]["0"]["sensitivity_at_average_angles_sigma"]
    g = GroundDocument.from_dict(d)
    np.testing.assert_array_equal(g.ranges[0].sensitivity_sigma, [1e-6, 2e-6, 3e-6])


def test_sensitivity_covariance_takes_the_a_block_of_the_joint_covariance():
    g = GroundDocument.from_dict(_ground(covariance=True))
    c = g.ranges[0].sensitivity_covariance
    # A_x, A_y, A_z sit at rows 0, 1, 3 of the document's matrix (phi_x in between)
    np.testing.assert_array_equal(c, [[1e-12, 2e-13, 3e-13], [2e-13, 4e-12, 5e-13], [3e-13, 5e-13, 9e-12]])
    # without a covariance: diag(sigma^2) of the chosen sensitivity
    np.testing.assert_allclose(GroundDocument.from_dict(_ground()).ranges[0].sensitivity_covariance,
                               np.diag(np.array([4e-6, 5e-6, 6e-6]) ** 2), rtol=0, atol=0)


def test_average_angles_sigma_given_or_propagated():
    g = GroundDocument.from_dict(_ground())
    np.testing.assert_array_equal(g.sensor_angles_sigma_deg, np.full(6, 0.01))
    g2 = GroundDocument.from_dict(_ground(avg_sigma=False))
    # standard error of the mean of ranges 0 (0.02) and 1 (0.04): sqrt(0.02² + 0.04²) / 2
    np.testing.assert_allclose(g2.sensor_angles_sigma_deg, np.full(6, np.hypot(0.02, 0.04) / 2), rtol=1e-15)
    np.testing.assert_allclose(np.diag(g2.sensor_angles_cov), np.radians(np.full(6, np.hypot(0.02, 0.04) / 2)) ** 2)


def test_c_epsilon_is_eq3_of_the_average_angles():
    g = GroundDocument.from_dict(_ground())
    p, t = np.radians([0.3, -0.1, 0.2]), np.radians([0.4, 0.2, -0.3])
    # eq. (3) written out independently
    expect = np.array([[np.cos(t[0]) * np.cos(p[0]), np.cos(t[0]) * np.sin(p[0]), np.sin(t[0])],
                       [np.cos(t[1]) * np.sin(p[1]), np.cos(t[1]) * np.cos(p[1]), np.sin(t[1])],
                       [np.cos(t[2]) * np.sin(p[2]), np.sin(t[2]), np.cos(t[2]) * np.cos(p[2])]])
    # products of two sin/cos values (|entry| <= 1), each within 1 ulp on any numpy loop: 4 eps, not one CPU's 1e-16
    np.testing.assert_allclose(g.c_epsilon, expect, atol=4 * np.finfo(float).eps)
    np.testing.assert_array_equal(g.sensor_angles_rad, np.radians([0.3, -0.1, 0.2, 0.4, 0.2, -0.3]))


def test_parsed_arrays_are_read_only():
    g = GroundDocument.from_dict(_ground())
    with pytest.raises(ValueError):
        g.ranges[0].sensitivity[0] = 1.0
    with pytest.raises(ValueError):
        g.c_epsilon[0, 0] = 1.0


# --------------------------------------------------------------------------- offsets, alignment, scalar
def test_offsets_fields_and_validity():
    o = OffsetsDocument.from_dict(_offsets(), "OFFSETS.json")
    r = o.ranges[0]
    np.testing.assert_array_equal(r.offset_nT, [0.1, -0.5, -1.7])
    np.testing.assert_array_equal(r.offset_sigma_nT, [0.1, 0.2, 0.3])  # |sigma|
    assert r.temperature_dependence_significant == (True, False, False)
    assert r.temperature_model is not None and r.temperature_model.reference_C == 14.7
    np.testing.assert_array_equal(r.temperature_model.sensitivity_rel_slope_per_C, [0, 0, 0])
    assert o.valid_from_ns == parse_time("2008-01-01T00:00:00Z", "t", None)
    assert o.valid_to_ns - o.valid_from_ns == 86_400 * 10**9
    assert o.method == "sensor flips" and o.valid_to == "2008-01-02T00:00:00Z"
    minimal = OffsetsDocument.from_dict({"ranges": {"1": {"offset_nT": _xyz(0, 0, 0)}}})
    np.testing.assert_array_equal(minimal.ranges[1].offset_sigma_nT, np.zeros(3))
    assert minimal.ranges[1].temperature_model is None and minimal.valid_from_ns is None
    with pytest.raises(InputError, match=r"ranges\.0\.offset_nT"):
        minimal.range(0)


def test_alignment_joint_series_and_selection():
    a = AlignmentDocument.from_dict(_alignment())
    np.testing.assert_array_equal(a.deviation_deg, [0.1, -0.2, 0.3])
    np.testing.assert_array_equal(a.sigma_deg, [0.07, 0.18, 0.1])
    assert a.position_deviation_m == {"dx_m": 0.01} and a.chi2_reduced == 1.1
    assert a.is_series and len(a.series) == 2
    e1, e2 = a.series
    assert e1.valid_from_ns is None and e2.valid_to_ns is None
    assert e2.time_ns - e1.time_ns == 86_400 * 10**9
    np.testing.assert_array_equal(e1.sigma_deg, [0.07, 0.0, 0.0])
    assert a.select("events") is a
    j = a.select("joint")
    assert j.series is None and "trend" not in j.raw and "series" not in j.raw
    t = a.select("trend")
    np.testing.assert_array_equal(t.series[0].deviation_deg, [0.5, 0.5, 0.5])
    np.testing.assert_array_equal(t.series[0].sigma_deg, [0.01, 0.0, 0.0])
    np.testing.assert_array_equal(t.series[1].deviation_deg, [1.5, -0.5, 3.5])
    assert t.series[1].valid_from_ns == e2.valid_from_ns  # validity kept
    with pytest.raises(InputError, match="--alignment-source"):
        a.select("median")


def test_alignment_series_without_times_falls_back_to_joint():
    d = _alignment()
    for e in d["series"]:
        e["time"] = None
    a = AlignmentDocument.from_dict(d)
    assert not a.is_series
    assert a.select("events").series is None
    d["series"][0]["time"] = "2008-01-01T00:00:00Z"   # mixed: the untimed event is named
    with pytest.raises(InputError, match=r"series\[1\]\.time"):
        AlignmentDocument.from_dict(d).select("events")


def test_alignment_held_angles_need_the_free_list():
    d = _alignment(series=False)
    del d["gamma_deg"]
    d["free"] = ["alpha_deg", "beta_deg", "dx_m"]
    assert AlignmentDocument.from_dict(d).deviation_deg[2] == 0.0
    del d["free"]
    with pytest.raises(InputError, match="gamma_deg"):
        AlignmentDocument.from_dict(d)


def test_scalar_parameters_in_contract_order():
    s = ScalarDocument.from_dict(_scalar())
    np.testing.assert_array_equal(s.parameters, [1.001, 0.999, 1.0, 0.5, -0.2, 0.1, 0.01, -0.02, 0.03])
    assert np.isnan(s.sigma[2]) and s.sigma[0] == 0.001 and s.condition_number == 12.5 and s.undetermined == ()


def test_profile_bounds():
    """Sensitivities within a factor 10 of the profile's, offsets within the range's dynamic range."""
    from fluxcal.profile import load_profile

    prof = load_profile("selene-lmag")
    GroundDocument.from_dict(_ground()).check_bounds(prof)        # 0.0023 vs nominal 0.00229 (range 0)
    d = _ground()
    d["ranges"]["1"]["sensitivity_at_average_angles_nT_per_digit"]["y"] = 0.5   # range 1 nominal 0.0093
    with pytest.raises(InputError, match=r"ranges\.1\.sensitivity_at_average_angles_nT_per_digit\.y'.*factor 10"):
        GroundDocument.from_dict(d, "RESULT.json").check_bounds(prof)
    o = _offsets()
    o["ranges"]["0"]["offset_nT"]["x"] = 100.0                                     # range 0 spans +-64 nT
    with pytest.raises(InputError, match=r"ranges\.0\.offset_nT.*64 nT"):
        OffsetsDocument.from_dict(o).check_bounds(prof)


def test_ground_bounds_applied_while_parsing(monkeypatch):
    """With a profile, RESULT.json is bounded as each value is parsed (one pass, no walk of the raw dict
    first); a value outside the bounds is refused naming its component, as the walk over a parsed document
    (``check_bounds``) names it."""
    from fluxcal.profile import load_profile

    prof = load_profile("selene-lmag")

    def no_second_walk(*_a: Any) -> None:
        raise AssertionError("check_raw_bounds walked the raw dict")

    d = _ground()
    d["ranges"]["1"]["sensitivity_at_average_angles_nT_per_digit"]["y"] = 0.5   # range 1 nominal 0.0093
    d["average"]["coil_angles_deg"]["lambda_y"] = 11.0
    with monkeypatch.context() as m:
        m.setattr(GroundDocument, "check_raw_bounds", classmethod(no_second_walk))
        g = GroundDocument.from_checked(_ground(), "RESULT.json", prof)
        with pytest.raises(InputError, match=r"ranges\.1\.sensitivity_at_average_angles_nT_per_digit\.y'.*factor 10"):
            GroundDocument.from_checked(d, "RESULT.json", prof)
        d["ranges"]["1"]["sensitivity_at_average_angles_nT_per_digit"]["y"] = 0.0094
        with pytest.raises(InputError, match=r"average\.coil_angles_deg\.lambda_y'.*10 degrees"):
            GroundDocument.from_checked(d, "RESULT.json", prof)
    with pytest.raises(InputError, match=r"average\.coil_angles_deg\.lambda_y'.*10 degrees"):
        GroundDocument.from_dict(d, "RESULT.json").check_bounds(prof)   # the same rule on a parsed document
    assert g.to_dict() == GroundDocument.from_dict(_ground()).to_dict()
    # without a profile, the instrument-independent limits only: 0.5 nT/digit passes, 1e7 does not
    d["average"]["coil_angles_deg"]["lambda_y"] = 0.0
    d["ranges"]["1"]["sensitivity_at_average_angles_nT_per_digit"]["y"] = 0.5
    GroundDocument.from_dict(d)
    d["ranges"]["1"]["sensitivity_at_average_angles_nT_per_digit"]["y"] = 1e7
    with pytest.raises(InputError, match=r"ranges\.1\.sensitivity_at_average_angles_nT_per_digit'.*1e\+06"):
        GroundDocument.from_dict(d)


def test_model_keeps_the_documents_sensitivity():
    """The model's range holds the document's parsed sensitivity array itself (no copy between them), and it
    cannot be written through either."""
    from fluxcal.calibration.selene import from_documents

    g = GroundDocument.from_dict(_ground(), "RESULT.json")
    cal = from_documents(g, _offsets())
    sensor = cal.sensor(None)
    for r, rg in g.ranges.items():
        assert sensor.ranges[r].gain is rg.sensitivity
        np.testing.assert_array_equal(sensor.ranges[r].gain_cov, rg.sensitivity_covariance)
    with pytest.raises(ValueError, match="read-only"):
        sensor.ranges[0].gain[0] = 1.0


def test_check_instrument():
    g = GroundDocument.from_dict(_ground(), "RESULT.json")
    check_instrument(g, "selene-lmag")
    with pytest.raises(InputError, match=r"RESULT\.json: key 'instrument'.*'selene-lmag'"):
        check_instrument(g, "other-mag")
    check_instrument(GroundDocument.from_dict({**_ground(), "instrument": None}), "other-mag")


# --------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("kind,make", [("ground", _ground), ("offsets", _offsets), ("alignment", _alignment),
                                       ("scalar", _scalar)])
def test_to_json_writes_the_bytes_of_write_json(kind, make, tmp_path: Path):
    d = make()
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    write_json(a, d)
    doc = DOCUMENTS[kind].from_dict(d, "x.json")
    doc.to_json(b)
    assert a.read_bytes() == b.read_bytes()
    back = DOCUMENTS[kind].from_json(b)
    assert back.to_dict() == json.loads(a.read_text())
    out = doc.to_dict()
    out["extra"] = 1  # a copy: the document does not change
    assert "extra" not in doc.raw


def test_real_ground_fit_round_trips_byte_for_byte(tmp_path: Path):
    """RESULT.json of a real (simulated, seeded) ground fit, written before and through the document."""
    from fluxcal.ground import GroundFitter, load_campaign
    from fluxcal.simulate.ground import simulate_ground

    camp = simulate_ground("selene-lmag", seed=5, ranges=[1, 2]).write(tmp_path / "g")
    res = GroundFitter().fit(load_campaign(camp))
    write_json(tmp_path / "old.json", res.to_dict())
    g = GroundDocument.from_result(res)
    g.to_json(tmp_path / "new.json")
    assert (tmp_path / "old.json").read_bytes() == (tmp_path / "new.json").read_bytes()
    for r, fit in res.ranges.items():
        np.testing.assert_array_equal(g.ranges[r].sensitivity, res.sensitivity_at_average[r][0])
        np.testing.assert_array_equal(g.ranges[r].sensitivity_fit, fit.params[:3])
    np.testing.assert_allclose(g.sensor_angles_rad, res.average[:6], rtol=1e-15, atol=1e-18)


def _rand_ground(draw: Any) -> dict[str, Any]:
    pos = st.floats(1e-6, 1e3, allow_nan=False)
    ang = st.floats(-5, 5, allow_nan=False)
    nr = draw(st.integers(1, 4))
    d = {"ranges": {}, "average": {"sensor_angles_deg": {k: draw(ang) for k in SENS}}}
    for r in range(nr):
        tab: dict[str, Any] = {"sensitivity_nT_per_digit": {a: draw(pos) for a in XYZ}}
        if draw(st.booleans()):
            tab["sensitivity_at_average_angles_nT_per_digit"] = {a: draw(pos) for a in XYZ}
        d["ranges"][str(r)] = tab
    return d


@given(st.data())
@settings(max_examples=40, deadline=None)
def test_generated_ground_documents_round_trip(data):
    d = _rand_ground(data.draw)
    g = GroundDocument.from_dict(d)
    assert GroundDocument.from_dict(json.loads(json.dumps(g.to_dict()))).to_dict() == d
    for r, tab in d["ranges"].items():
        want = tab.get("sensitivity_at_average_angles_nT_per_digit", tab["sensitivity_nT_per_digit"])
        np.testing.assert_array_equal(g.ranges[int(r)].sensitivity, [want[a] for a in XYZ])


# --------------------------------------------------------------------------- bad input
def _set(path: str, value: Any):
    def f(d: dict[str, Any]) -> None:
        *head, last = path.split(".")
        for k in head:
            d = d[k]
        if value is _DEL:
            del d[last]
        else:
            d[last] = value
    return f


_DEL = object()

BAD = [
    ("ground", _ground, _set("ranges.0.sensitivity_nT_per_digit", _DEL), ("ranges.0.sensitivity_nT_per_digit",
                                                                          "missing")),
    ("ground", _ground, _set("ranges.0.sensitivity_nT_per_digit.y", -1.0), ("sensitivity_nT_per_digit.y", "positive")),
    ("ground", _ground, _set("ranges.1.sensitivity_at_average_angles_nT_per_digit.x", 0),
     ("sensitivity_at_average_angles_nT_per_digit.x", "positive")),
    ("ground", _ground, _set("ranges.0.sensitivity_sigma.z", "big"), ("sensitivity_sigma.z", "finite number")),
    ("ground", _ground, _set("ranges.0.sensor_angles_deg.theta_x", None), ("ranges.0.sensor_angles_deg.theta_x",)),
    ("ground", _ground, _set("ranges.0.used_in_average", "yes"), ("used_in_average", "true or false")),
    ("ground", _ground, _set("ranges.0.covariance", {"parameters": ["A_x"], "matrix": [[1, 2]]}), ("covariance",)),
    ("ground", _ground, _set("ranges", {}), ("'ranges'", "per-range")),
    ("ground", _ground, _set("ranges.x", {}), ("ranges.x", "range number")),
    ("ground", _ground, _set("average", _DEL), ("'average'", "missing")),
    ("ground", _ground, _set("average.sensor_angles_deg", _DEL), ("average.sensor_angles_deg",)),
    ("ground", _ground, _set("average.sensor_angles_deg.phi_y", float("nan")), ("phi_y", "finite")),
    ("ground", _ground, _set("average.ranges_used", "1,2"), ("ranges_used",)),
    ("ground", _ground, _set("instrument", 7), ("'instrument'",)),
    ("ground", _ground, _set("ranges.0.sensitivity_nT_per_digit.x", 1e300), ("sensitivity_nT_per_digit", "1e+06")),
    ("ground", _ground, _set("average.sensor_angles_deg.theta_z", 45.0), ("average.sensor_angles_deg", "10 deg")),
    ("offsets", _offsets, _set("ranges.0.offset_nT", _DEL), ("ranges.0.offset_nT", "missing")),
    ("offsets", _offsets, _set("ranges.0.offset_nT.z", True), ("offset_nT.z", "finite number")),
    ("offsets", _offsets, _set("ranges.0.temperature_dependence_significant.y", 1), ("significant.y", "true")),
    ("offsets", _offsets, _set("ranges.0.temperature_model.reference_C", _DEL), ("reference_C",)),
    ("offsets", _offsets, _set("ranges.0.offset_covariance_nT2", [[1, 0], [0, 1]]), ("offset_covariance_nT2", "3x3")),
    ("offsets", _offsets, _set("valid_to", "2007-12-31T00:00:00Z"), ("valid_to", "later")),
    ("offsets", _offsets, _set("valid_to", "3000-01-01T00:00:00Z"), ("valid_to", "2261")),
    ("offsets", _offsets, _set("ranges.0.offset_nT.y", -1e300), ("ranges.0.offset_nT", "1e+06")),
    ("offsets", _offsets, _set("ranges.0.temperature_model.sensitivity_rel_slope_per_C", _xyz(0, 0.5, 0)),
     ("sensitivity_rel_slope_per_C", "0.01")),
    ("offsets", _offsets, _set("valid_from", "yesterday"), ("valid_from", "ISO 8601")),
    ("alignment", lambda: _alignment(series=False), _set("alpha_deg", _DEL), ("alpha_deg",)),
    ("alignment", _alignment, _set("sigma", 0.1), ("'sigma'",)),
    ("alignment", _alignment, _set("beta_deg", 30.0), ("'beta_deg'", "10 deg")),
    ("alignment", _alignment, _set("series", []), ("'series'", "non-empty")),
    ("alignment", _alignment, lambda d: d["series"][0].update(time="soon"), ("series[0].time",)),
    ("alignment", _alignment, lambda d: d["series"][1].pop("beta_deg"), ("series[1].beta_deg",)),
    ("scalar", _scalar, _set("parameters.offset_y_nT", _DEL), ("parameters.offset_y_nT",)),
    ("scalar", _scalar, _set("parameters.scale_x", -1.0), ("scale_", "positive")),
    ("scalar", _scalar, _set("sigma.scale_x", "0.1"), ("sigma.scale_x",)),
    ("scalar", _scalar, _set("undetermined", "none"), ("undetermined",)),
]


@pytest.mark.parametrize("kind,make,edit,fragments", BAD, ids=[f"{b[0]}-{i}" for i, b in enumerate(BAD)])
def test_bad_documents_are_refused_with_file_and_key(kind, make, edit, fragments, tmp_path: Path):
    d = make()
    edit(d)
    p = tmp_path / f"{kind.upper()}.json"
    p.write_text(json.dumps(d))
    with pytest.raises(InputError) as exc:
        doc = DOCUMENTS[kind].from_json(p)
        if kind == "alignment":
            doc.select("events")
    msg = str(exc.value)
    assert msg.startswith(str(p)) and "expected" in msg and "\n" not in msg
    for f in fragments:
        assert f in msg, (f, msg)


@pytest.mark.parametrize("content,fragment", [
    (None, "no such file"), (b"{not json", "valid JSON"), (b"[1, 2]", "a JSON object"), (b"\xff\xfe", "UTF-8")])
def test_unreadable_files(content, fragment, tmp_path: Path):
    p = tmp_path / "RESULT.json"
    if content is not None:
        p.write_bytes(content)
    with pytest.raises(InputError, match=fragment):
        GroundDocument.from_json(p)
    if content is not None:
        with pytest.raises(InputError, match=fragment):
            read_json(p)


def test_documents_of_fits_in_memory_round_trip(tmp_path: Path):
    """Offsets and alignment fitted in memory give the documents the CLI writes (no file in between)."""
    from fluxcal import __version__
    from fluxcal.inflight import alignment_document, fit_events
    from fluxcal.offsets.campaign import fit_shield_campaign, load_sensitivities, offsets_document, read_shield_campaign
    from fluxcal.simulate.samc import simulate_samc
    from fluxcal.simulate.shield import simulate_shield, write_shield_campaign

    data, truth = simulate_shield("selene-lmag", ranges=(1,), seed=4)
    camp = read_shield_campaign(write_shield_campaign(tmp_path / "shield", data, truth))
    cal = load_sensitivities(camp.profile, None, [1])
    res = fit_shield_campaign(camp, cal)
    o = OffsetsDocument.from_results(res, camp.profile, cal, version=__version__)
    assert o.to_dict() == json.loads(json.dumps(offsets_document(res, camp.profile, cal, None, version=__version__),
                                                default=float))
    np.testing.assert_allclose(o.ranges[1].offset_nT, truth.offset_nT[1], atol=5 * o.ranges[1].offset_sigma_nT.max())
    sim = simulate_samc(n_events=3, seed=2)
    fit = fit_events(sim.columns, "selene-lmag")
    a = AlignmentDocument.from_fit(fit, "selene-lmag", __version__)
    ref = alignment_document(fit, "selene-lmag", __version__)
    np.testing.assert_array_equal(a.deviation_deg, [ref["alpha_deg"], ref["beta_deg"], ref["gamma_deg"]])
    a.to_json(tmp_path / "ALIGNMENT.json")
    assert AlignmentDocument.from_json(tmp_path / "ALIGNMENT.json").to_dict() == json.loads(
        (tmp_path / "ALIGNMENT.json").read_text())
