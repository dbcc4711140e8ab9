"""Bounds of every calibration kind (issue 21 item 2): just inside a bound accepted, just outside refused,
at load (the document's own class) as at ``store import``.

The bounds are those of :mod:`fluxcal.io.bounds` (factor 10 of the profile's nominal sensitivity, the range's
dynamic range, −150..150 °C, scales 0.9..1.1, compression widths 0-24, a scalar reference in nT).
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fluxcal.calibration.documents import OffsetsDocument, ScalarDocument
from fluxcal.calibration.imap import builtin_calibration_path, from_imap_cdf
from fluxcal.calibration.model import Calibration, RangeCalibration
from fluxcal.calibration.spin import calibrations_from_spin
from fluxcal.errors import InputError
from fluxcal.io import bounds
from fluxcal.store import CalibrationStore
from tests.imap_fixtures import write_imap_calibration, write_imap_l1a

#: MAGo's nominal range-1 sensitivity of the imap-mag profile (nT/count), x axis.
NOM1 = 0.073820016


@pytest.fixture(scope="module")
def imap_cal() -> dict[str, Any]:
    """IMAP's shipped calibration as CAL.json content (instrument imap-mag: gain 1, the matrix carries the scale)."""
    return from_imap_cdf(builtin_calibration_path()).to_dict()


def _edit(d: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    out = copy.deepcopy(d)
    keys = path.split(".")
    tab = out
    for k in keys[:-1]:
        tab = tab[int(k)] if isinstance(tab, list) else tab[k]
    last = keys[-1]
    if isinstance(tab, list):
        tab[int(last)] = value
    else:
        tab[last] = value
    return out


def _load(d: dict[str, Any]) -> Calibration:
    return Calibration.from_dict(json.loads(json.dumps(d)), "CAL.json")


def _store_import(tmp_path: Path, **paths: Path) -> Any:
    with CalibrationStore(tmp_path / "s.sqlite") as st:
        return st.import_files(**paths)


def _raw_matrices() -> dict[str, np.ndarray]:
    import cdflib

    f = cdflib.CDF(str(builtin_calibration_path()))
    return {"MAGo": np.asarray(f.varget("MFOTOURFO")), "MAGi": np.asarray(f.varget("MFITOURFI"))}


# ----------------------------------------------------------------------------- CAL.json
R1 = "sensors.MAGo.ranges.1"


@pytest.mark.parametrize("factor, ok", [(9.9, True), (0.102, True), (10.1, False), (0.098, False), (1e27, False)])
def test_caljson_gain_within_a_factor_10_of_the_profiles_nominal(imap_cal, factor, ok):
    d = _edit(imap_cal, f"{R1}.gain", [factor, 1.0, 1.0])
    if ok:
        assert _load(d).sensors["MAGo"].ranges[1].gain[0] == factor
    else:
        with pytest.raises(InputError, match=r"CAL\.json: .*sensors\.MAGo\.ranges\.1\..*gain"):
            _load(d)


@pytest.mark.parametrize("gain", [0.0, -1.0, 1e300, 1e-320])
def test_caljson_gain_zero_negative_or_absurd_refused_without_a_profile(imap_cal, gain):
    """The instrument-independent bound holds for an instrument with no built-in profile too."""
    d = _edit(_edit(imap_cal, "instrument", "my-own-instrument"), f"{R1}.gain", [gain, 1.0, 1.0])
    with pytest.raises(InputError, match=r"sensors\.MAGo\.ranges\.1\.gain"):
        _load(d)


def test_caljson_matrix_entry_and_conditioning(imap_cal):
    m = np.array(imap_cal["sensors"]["MAGo"]["ranges"]["1"]["matrix"])
    inside = m.copy()
    inside[0, 1] = 5.0 * NOM1  # a cross-term of five nominal gains: column norm ~5x, condition ~5
    assert _load(_edit(imap_cal, f"{R1}.matrix", inside.tolist())) is not None
    for bad in (1e300, 12.0 * NOM1):
        out = m.copy()
        out[0, 1] = bad
        with pytest.raises(InputError, match=r"sensors\.MAGo\.ranges\.1\.matrix"):
            _load(_edit(imap_cal, f"{R1}.matrix", out.tolist()))
    sing = m.copy()
    sing[:, 2] = sing[:, 1]  # two identical axes: singular
    with pytest.raises(InputError, match=r"ranges\.1\.matrix.*(condition|singular)"):
        _load(_edit(imap_cal, f"{R1}.matrix", sing.tolist()))


def test_condition_number_bound_is_gain_factor_squared():
    e = np.diag([1.0, 1.0, 1.0 / 99.0])
    assert bounds.check_condition(e, "f", "k") == pytest.approx(99.0)
    with pytest.raises(InputError, match="condition number at most 100"):
        bounds.check_condition(np.diag([1.0, 1.0, 1.0 / 101.0]), "f", "k")


@pytest.mark.parametrize("key, inside, outside", [("offset_after", 2399.0, 2401.0),
                                                  ("offset_before", -2399.0, -2401.0)])
def test_caljson_offsets_within_the_ranges_dynamic_range(imap_cal, key, inside, outside):
    assert _load(_edit(imap_cal, f"{R1}.{key}", [inside, 0.0, 0.0])) is not None
    with pytest.raises(InputError, match=rf"ranges\.1\.{key}.*2400"):
        _load(_edit(imap_cal, f"{R1}.{key}", [outside, 0.0, 0.0]))


def _with_tm(d: dict[str, Any], **tm: Any) -> dict[str, Any]:
    base = {"reference_C": 20.0, "gain_slope_per_C": [0.0] * 3, "offset_before_slope_per_C": [0.0] * 3}
    return _edit(d, f"{R1}.temperature_model", {**base, **tm})


@pytest.mark.parametrize("ref, ok", [(150.0, True), (-150.0, True), (150.5, False), (-151.0, False), (1e6, False)])
def test_caljson_reference_temperature_within_the_physical_span(imap_cal, ref, ok):
    d = _with_tm(imap_cal, reference_C=ref)
    if ok:
        assert _load(d).sensors["MAGo"].ranges[1].temperature_reference_C == ref
    else:
        with pytest.raises(InputError, match=r"ranges\.1\.temperature_model\.reference_C.*-150\.\.150"):
            _load(d)


@pytest.mark.parametrize("key, inside, outside", [("gain_slope_per_C", 0.0099, 0.0101),
                                                  ("offset_before_slope_per_C", 99.0, 101.0)])
def test_caljson_temperature_slopes(imap_cal, key, inside, outside):
    assert _load(_with_tm(imap_cal, **{key: [inside, 0.0, 0.0]})) is not None
    with pytest.raises(InputError, match=rf"temperature_model\.{key}"):
        _load(_with_tm(imap_cal, **{key: [0.0, -outside, 0.0]}))


@pytest.mark.parametrize("other", ["01", " 1", "001"])
def test_caljson_two_keys_of_one_range_refused_naming_both(imap_cal, other):
    d = copy.deepcopy(imap_cal)
    d["sensors"]["MAGo"]["ranges"][other] = d["sensors"]["MAGo"]["ranges"]["1"]
    with pytest.raises(InputError) as e:
        _load(d)
    assert "'1'" in str(e.value) and repr(other) in str(e.value) and "sensors.MAGo.ranges" in str(e.value)


def test_caljson_bounds_hold_at_store_import(imap_cal, tmp_path):
    good, bad = tmp_path / "good.json", tmp_path / "bad.json"
    good.write_text(json.dumps(_edit(imap_cal, f"{R1}.gain", [9.9, 1.0, 1.0])))
    bad.write_text(json.dumps(_edit(imap_cal, f"{R1}.gain", [0.0, 1.0, 1.0])))
    assert _store_import(tmp_path, calibration=good).version == 1
    with pytest.raises(InputError, match=r"bad\.json: sensors\.MAGo\.ranges\.1\.gain"):
        _store_import(tmp_path, calibration=bad)
    with CalibrationStore(tmp_path / "s.sqlite") as st:
        assert len(st.list()) == 1  # nothing of the refused file was stored


def test_model_constructor_refuses_without_any_file():
    """The model's own constructor holds the instrument-independent bounds (every producer, every loader)."""
    with pytest.raises(InputError, match="gain"):
        RangeCalibration(np.eye(3), gain=[0.0, 1.0, 1.0])
    with pytest.raises(InputError, match="reference_C"):
        RangeCalibration(np.eye(3), temperature_reference_C=1e6)
    with pytest.raises(InputError, match="offset_after"):
        RangeCalibration(np.eye(3), offset_after=[1.0000001e6, 0, 0])
    assert RangeCalibration(np.eye(3), offset_after=[1e6, 0, 0]).offset_after[0] == 1e6


# ----------------------------------------------------------------------------- IMAP calibration CDF
@pytest.mark.parametrize("factor, ok", [(9.5, True), (0.105, True), (10.5, False), (1e27, False)])
def test_imap_cdf_range_matrix_against_the_nominal_gain(tmp_path, factor, ok):
    raw = _raw_matrices()
    mo = raw["MAGo"].astype(float).copy()
    mo[:, :, 1] *= factor
    p = write_imap_calibration(tmp_path / "imap_mag_l1b-calibration_20240229_v009.cdf", mo, raw["MAGi"])
    if ok:
        cal = from_imap_cdf(p)
        np.testing.assert_allclose(cal.sensors["MAGo"].ranges[1].matrix, mo[:, :, 1], rtol=1e-15)
        assert _store_import(tmp_path, calibration=p).version == 1
    else:
        for load in (lambda: from_imap_cdf(p), lambda: _store_import(tmp_path, calibration=p)):
            with pytest.raises(InputError, match=r"v009\.cdf: variable 'MFOTOURFO', range 1"):
                load()


# ----------------------------------------------------------------------------- SCALAR.json
def _scalar(**params: float) -> dict[str, Any]:
    p = {"scale_x": 1.0, "scale_y": 1.0, "scale_z": 1.0, "offset_x_nT": 0.0, "offset_y_nT": 0.0, "offset_z_nT": 0.0,
         "nonorth_xy_deg": 0.0, "nonorth_xz_deg": 0.0, "nonorth_yz_deg": 0.0}
    return {"instrument": "selene-lmag", "parameters": {**p, **params}}


@pytest.mark.parametrize("key, inside, outside", [("scale_x", 1.1, 1.1001), ("scale_z", 0.9, 0.8999),
                                                  ("offset_y_nT", 1e6, 1.0001e6), ("nonorth_xy_deg", 10.0, 10.01)])
def test_scalar_json_parameters_bounded_at_load(key, inside, outside):
    assert ScalarDocument.from_dict(_scalar(**{key: inside}), "SCALAR.json").parameters is not None
    with pytest.raises(InputError, match=rf"SCALAR\.json: key 'parameters\.{key}'"):
        ScalarDocument.from_dict(_scalar(**{key: outside}), "SCALAR.json")


@pytest.mark.parametrize("offset, ok", [(65536.0, True), (65537.0, False)])
def test_scalar_json_offsets_within_the_widest_range_at_store_import(tmp_path, offset, ok):
    p = tmp_path / "SCALAR.json"
    p.write_text(json.dumps(_scalar(offset_x_nT=offset)))
    if ok:
        assert _store_import(tmp_path, scalar=p).version == 1
    else:
        with pytest.raises(InputError, match=r"SCALAR\.json: key 'parameters\.offset_x_nT'.*65536"):
            _store_import(tmp_path, scalar=p)


# ----------------------------------------------------------------------------- OFFSETS.json temperature model
@pytest.mark.parametrize("ref, ok", [(150.0, True), (150.01, False), (1e6, False)])
def test_offsets_json_reference_temperature(ref, ok):
    d = {"instrument": "selene-lmag", "ranges": {"0": {
        "offset_nT": {"x": 0.1, "y": 0.2, "z": 0.3}, "offset_sigma_nT": {"x": 0.1, "y": 0.1, "z": 0.1},
        "temperature_model": {"reference_C": ref, "offset_slope_nT_per_C": {"x": 0.01, "y": 0.0, "z": 0.0}}}}}
    if ok:
        assert OffsetsDocument.from_dict(d, "OFFSETS.json").ranges[0].temperature_model.reference_C == ref
    else:
        with pytest.raises(InputError, match=r"OFFSETS\.json: key 'ranges\.0\.temperature_model\.reference_C'"):
            OffsetsDocument.from_dict(d, "OFFSETS.json")


# ----------------------------------------------------------------------------- SPIN.json
def _spin(**over: Any) -> dict[str, Any]:
    iv = {"start": "2026-01-01T00:00:00Z", "end": "2026-01-01T00:30:00Z",
          "offset_nT": {"x": 1.0, "y": -1.0, "z": 0.5}, "offset_sigma_nT": {"x": 0.1, "y": 0.1, "z": 0.1},
          "matrix": {"k_yx": 0.01, "k_yy": 1.02, "k_zx": -0.02, "k_zy": 0.01},
          "matrix_sigma": {"k_yx": 0.001, "k_yy": 0.001, "k_zx": 0.001, "k_zy": 0.001}}
    for k, v in over.items():
        grp, key = k.split("__")
        iv[grp] = {**iv[grp], key: v}
    return {"instrument": "spinner", "method": "test", "intervals": [iv]}


@pytest.mark.parametrize("over, ok", [({"matrix__k_yy": 9.9}, True), ({"matrix__k_yy": 10.1}, False),
                                      ({"matrix__k_yy": 0.0}, False), ({"matrix__k_zx": 1.0}, True),
                                      ({"matrix__k_zx": -1.01}, False), ({"offset_nT__z": -1e6}, True),
                                      ({"offset_nT__z": 1.0001e6}, False)])
def test_spin_json_bounds_at_load_and_store_import(tmp_path, over, ok):
    d = _spin(**over)
    p = tmp_path / "SPIN.json"
    p.write_text(json.dumps(d))
    key = next(iter(over)).replace("__", ".")
    if ok:
        assert len(calibrations_from_spin(d)) == 1
        assert _store_import(tmp_path, spin=p).version == 1
    else:
        for load in (lambda: calibrations_from_spin(d, ), lambda: _store_import(tmp_path, spin=p)):
            with pytest.raises(InputError, match=rf"intervals\[0\]\.{key}"):
                load()


# ----------------------------------------------------------------------------- IMAP L1A compression widths
@pytest.mark.parametrize("width, ok", [(0, True), (12, True), (20, True), (24, True), (25, False), (64, False),
                                       (200, False), (1e6, False), (12.5, False), (-1, False)])
def test_imap_l1a_compression_widths(tmp_path, width, ok):
    from fluxcal.pipeline.imap_l1a import iter_imap_l1a

    vec = np.array([[1, 2, 3, 1]] * 3)
    flags = np.array([[1, 12], [1, width], [0, 0]], dtype=np.float64)
    p = write_imap_l1a(tmp_path / "l1a.cdf", vec, flags, flags_type="CDF_DOUBLE")
    if ok:
        ch = next(iter(iter_imap_l1a(p)))
        assert ch.rescale[1] == 2.0 ** (16 - width)
    else:
        with pytest.raises(InputError, match=r"l1a\.cdf: record 1, variable 'compression_flags'.*0-24"):
            list(iter_imap_l1a(p))


# ----------------------------------------------------------------------------- scalar reference unit
@pytest.mark.parametrize("factor, unit", [(1.0, None), (0.6, None), (1.9, None), (1e-3, "µT"), (1e3, "pT"),
                                          (1e-5, "G (gauss)"), (1e-9, "T")])
def test_scalar_reference_in_another_unit_is_detected(factor, unit):
    from fluxcal.natural._data import NaturalData, check_scalar_unit

    g = np.random.default_rng(1)
    b = g.normal(0, 30000, (50, 3))
    f = np.linalg.norm(b, axis=1) * factor
    d = NaturalData(np.arange(50).astype("datetime64[s]").astype("datetime64[ns]"), b, f, "scalar.csv")
    if unit is None:
        assert check_scalar_unit(d) == pytest.approx(factor, rel=1e-12)
    else:
        with pytest.raises(InputError) as e:
            check_scalar_unit(d)
        assert f"in {unit}" in str(e.value) and f"ratio {factor:.3g}" in str(e.value)
        assert str(e.value).startswith("scalar.csv")


# ----------------------------------------------------------------------------- sensor, rotation and sigma bounds
def _stage(angle_rad: float) -> dict[str, Any]:
    return {"name": "URFO -> sc", "from": "URFO", "to": "spacecraft", "kind": "euler-eq12", "times": None,
            "angles_rad": [[angle_rad, 0.0, 0.0]], "angle_sigma_rad": [[0.0, 0.0, 0.0]], "valid_from": [None],
            "valid_to": [None], "restricted": False}


@pytest.mark.parametrize("key, inside, outside", [("time_shift_s", -86400.0, 86401.0),
                                                  ("noise_level_nT", 1e6, 1.01e6)])
def test_caljson_sensor_values(imap_cal, key, inside, outside):
    assert _load(_edit(imap_cal, f"sensors.MAGo.{key}", inside)) is not None
    with pytest.raises(InputError, match=rf"CAL\.json: sensors\.MAGo.*{key}"):
        _load(_edit(imap_cal, f"sensors.MAGo.{key}", outside))


def test_caljson_rotation_angles_within_a_turn(imap_cal):
    assert _load(_edit(imap_cal, "sensors.MAGo.rotations", [_stage(np.radians(359.9))])) is not None
    for bad in (np.radians(361.0), 1e300):
        with pytest.raises(InputError, match=r"sensors\.MAGo\.rotations\[0\].*angles_rad"):
            _load(_edit(imap_cal, "sensors.MAGo.rotations", [_stage(bad)]))


def test_caljson_sigmas_no_larger_than_the_values_bound(imap_cal):
    ok = _edit(imap_cal, f"{R1}.covariance", {"offset_after": [1e6, 1.0, 1.0]})
    assert _load(ok).sensors["MAGo"].ranges[1].offset_after_cov[0, 0] == 1e12
    with pytest.raises(InputError, match=r"ranges\.1\.covariance\.offset_after"):
        _load(_edit(imap_cal, f"{R1}.covariance", {"offset_after": [1e150, 1.0, 1.0]}))
    with pytest.raises(InputError, match=r"ranges\.1\.covariance\.gain"):
        _load(_edit(imap_cal, f"{R1}.covariance", {"gain": [11.0, 0.0, 0.0]}))
