"""fluxcal's calibration file, CAL.json (``"format": "fluxcal-calibration"``): the codec of the model.

``calibration_to_dict`` / ``calibration_from_dict`` (and the per-part functions) turn a
:class:`~fluxcal.calibration.model.Calibration` into plain JSON content and back exactly (floats to
the last bit; times as ISO 8601 UTC, open bounds as null); ``calibration_to_json`` writes the text
atomically, ``calibration_from_json`` reads a path (bounded by :mod:`fluxcal.io.limits`) or JSON text.
The model's ``to_dict``/``from_dict``/``to_json``/``from_json`` methods are these functions.  Bad content
raises :class:`~fluxcal.errors.InputError` naming the file and the key.  Units as in the model: nT,
nT/count, radians, °C, int64 ns since 1970 (UTC).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fluxcal.calibration.model import (
    _SRC,
    FORMAT,
    FORMAT_VERSION,
    NEVER,
    ROTATION_KINDS,
    Calibration,
    RangeCalibration,
    RotationStage,
    SensorCalibration,
    _arr,
    _opt_cov,
    _time_ns,
)
from fluxcal.errors import InputError

__all__ = ["calibration_from_dict", "calibration_from_json", "calibration_to_dict", "calibration_to_json",
           "range_from_dict", "range_to_dict", "sensor_from_dict", "sensor_to_dict", "stage_from_dict",
           "stage_to_dict"]


def _iso(t_ns: int, open_value: int) -> str | None:
    if t_ns == open_value:
        return None
    return str(np.datetime_as_string(np.datetime64(int(t_ns), "ns"), unit="ns")) + "Z"


def _cov_list(a: NDArray[np.float64] | None) -> list[list[float]] | None:
    return None if a is None else a.tolist()


def _jsonable(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if x is None or isinstance(x, (str, int, float, bool)):
        return x
    return str(x)


def range_to_dict(rc: RangeCalibration) -> dict[str, Any]:
    """JSON-ready content (plain lists; exact float round trip)."""
    d: dict[str, Any] = {"gain": rc.gain.tolist(), "matrix": rc.matrix.tolist(),
                         "offset_before": rc.offset_before.tolist(),
                         "offset_before_unit": rc.offset_before_unit,
                         "offset_after": rc.offset_after.tolist()}
    if rc.has_temperature_model:
        d["temperature_model"] = {"reference_C": rc.temperature_reference_C,
                                  "gain_slope_per_C": rc.gain_slope_per_C.tolist(),
                                  "offset_before_slope_per_C": rc.offset_before_slope_per_C.tolist()}
        if rc.has_matrix_slope:
            d["temperature_model"]["matrix_slope_per_C"] = rc.matrix_slope_per_C.tolist()
    cov = {k: _cov_list(getattr(rc, f"{k}_cov"))
           for k in ("gain", "offset_before", "matrix", "offset_after", "matrix_slope")}
    cov = {k: v for k, v in cov.items() if v is not None}
    if cov:
        d["covariance"] = cov
    d["quantization_counts"] = rc.quantization_counts
    return d


def range_from_dict(d: Mapping[str, Any], src: str = _SRC, where: str = "range") -> RangeCalibration:
    """Inverse of :meth:`to_dict` (InputError naming the key on bad content)."""
    if not isinstance(d, Mapping):
        raise InputError(src, where, "an object", type(d).__name__)
    if "matrix" not in d:
        raise InputError(src, f"{where}.matrix", "this key to be present", "it is missing")
    tm = d.get("temperature_model")
    cov = d.get("covariance") or {}
    if not isinstance(cov, Mapping):
        raise InputError(src, f"{where}.covariance", "an object", type(cov).__name__)
    if tm is not None and not isinstance(tm, Mapping):
        raise InputError(src, f"{where}.temperature_model", "an object or null", type(tm).__name__)
    try:
        return RangeCalibration(
            matrix=_arr(d["matrix"], (3, 3), f"{where}.matrix", src),
            gain=_arr(d.get("gain", [1.0, 1.0, 1.0]), (3,), f"{where}.gain", src),
            offset_before=_arr(d.get("offset_before", [0.0] * 3), (3,), f"{where}.offset_before", src),
            offset_before_unit=str(d.get("offset_before_unit", "nT")),
            offset_after=_arr(d.get("offset_after", [0.0] * 3), (3,), f"{where}.offset_after", src),
            temperature_reference_C=None if tm is None else tm.get("reference_C"),
            gain_slope_per_C=_arr((tm or {}).get("gain_slope_per_C", [0.0] * 3), (3,),
                                  f"{where}.temperature_model.gain_slope_per_C", src),
            offset_before_slope_per_C=_arr((tm or {}).get("offset_before_slope_per_C", [0.0] * 3), (3,),
                                           f"{where}.temperature_model.offset_before_slope_per_C", src),
            gain_cov=_opt_cov(cov.get("gain"), 3, f"{where}.covariance.gain", src),
            offset_before_cov=_opt_cov(cov.get("offset_before"), 3, f"{where}.covariance.offset_before", src),
            matrix_cov=_opt_cov(cov.get("matrix"), 9, f"{where}.covariance.matrix", src),
            offset_after_cov=_opt_cov(cov.get("offset_after"), 3, f"{where}.covariance.offset_after", src),
            quantization_counts=d.get("quantization_counts", 0.0),
            matrix_slope_per_C=_arr((tm or {}).get("matrix_slope_per_C", [[0.0] * 3] * 3), (3, 3),
                                    f"{where}.temperature_model.matrix_slope_per_C", src),
            matrix_slope_cov=_opt_cov(cov.get("matrix_slope"), 9, f"{where}.covariance.matrix_slope", src),
        )
    except InputError as exc:
        if exc.source == _SRC and src != _SRC:
            raise InputError(src, f"{where}.{exc.where}", exc.expected, exc.found) from None
        raise


def stage_to_dict(st: RotationStage) -> dict[str, Any]:
    d: dict[str, Any] = {"name": st.name, "from": st.from_frame, "to": st.to_frame, "kind": st.kind,
                         "times": None if st.is_constant else [_iso(int(x), NEVER[0] - 1) for x in st.times_ns]}
    assert st.angle_sigma_rad is not None and st.valid_from_ns is not None and st.valid_to_ns is not None
    if st.is_euler:
        assert st.angles_rad is not None  # every Euler kind has its angles (__post_init__)
        d["angles_rad"] = st.angles_rad.tolist()
        d["angle_sigma_rad"] = st.angle_sigma_rad.tolist()
    else:
        d["matrices"] = st.matrices.tolist()
    d["valid_from"] = [_iso(int(x), NEVER[0]) for x in st.valid_from_ns]
    d["valid_to"] = [_iso(int(x), NEVER[1]) for x in st.valid_to_ns]
    d["restricted"] = st.restricted
    return d


def stage_from_dict(d: Mapping[str, Any], src: str = _SRC, where: str = "rotation") -> RotationStage:
    if not isinstance(d, Mapping):
        raise InputError(src, where, "an object", type(d).__name__)
    kind = d.get("kind")
    if kind not in ROTATION_KINDS:
        raise InputError(src, f"{where}.kind", f"one of {', '.join(ROTATION_KINDS)}", repr(kind))
    times = d.get("times")
    if times is not None and not isinstance(times, list):
        raise InputError(src, f"{where}.times", "a list of ISO 8601 times or null", repr(times)[:60])
    body = d.get("angles_rad") if kind != "matrix" else d.get("matrices")
    if not isinstance(body, list) or not body:
        key = "angles_rad" if kind != "matrix" else "matrices"
        raise InputError(src, f"{where}.{key}", "a non-empty list", repr(body)[:60])
    k = len(body)
    t = np.zeros(k, np.int64) if times is None else np.array(
        [_time_ns(x, src, f"{where}.times[{i}]", 0) for i, x in enumerate(times)], np.int64)
    if t.size != k:
        raise InputError(src, f"{where}.times", f"{k} times (one per key)", str(t.size))

    def bounds(key: str, default: int) -> NDArray[np.int64]:
        v = d.get(key)
        if v is None:
            return np.full(k, default, np.int64)
        if not isinstance(v, list) or len(v) != k:
            raise InputError(src, f"{where}.{key}", f"a list of {k} times or nulls", repr(v)[:60])
        return np.array([_time_ns(x, src, f"{where}.{key}[{i}]", default) for i, x in enumerate(v)], np.int64)

    name = str(d.get("name", "rotation"))
    try:
        if kind == "matrix":
            return RotationStage(name, str(d.get("from", "")), str(d.get("to", "")), kind, t,
                                 _arr(body, (k, 3, 3), f"{where}.matrices", src), None, None,
                                 bounds("valid_from", NEVER[0]), bounds("valid_to", NEVER[1]),
                                 bool(d.get("restricted")))
        sig = d.get("angle_sigma_rad")
        return RotationStage(name, str(d.get("from", "")), str(d.get("to", "")), kind, t, np.zeros((k, 3, 3)),
                             _arr(body, (k, 3), f"{where}.angles_rad", src),
                             None if sig is None else _arr(sig, (k, 3), f"{where}.angle_sigma_rad", src),
                             bounds("valid_from", NEVER[0]), bounds("valid_to", NEVER[1]), bool(d.get("restricted")))
    except InputError as exc:
        if exc.source == _SRC and src != _SRC:
            raise InputError(src, f"{where}: {exc.where}", exc.expected, exc.found) from None
        raise


def sensor_to_dict(sc: SensorCalibration) -> dict[str, Any]:
    assert sc.count_min is not None and sc.count_max is not None  # derived by __post_init__
    return {"frame": sc.frame, "n_ranges": sc.n_ranges, "adc_bits": sc.adc_bits,
            "count_min": sc.count_min if math.isfinite(sc.count_min) else None,
            "count_max": sc.count_max if math.isfinite(sc.count_max) else None,
            "integer_counts": sc.integer_counts, "time_shift_s": sc.time_shift_s,
            "noise_level_nT": sc.noise_level_nT,
            "ranges": {str(r): range_to_dict(rc) for r, rc in sc.ranges.items()},
            "rotations": [stage_to_dict(st) for st in sc.rotations]}


def sensor_from_dict(name: str, d: Mapping[str, Any], src: str = _SRC) -> SensorCalibration:
    w = f"sensors.{name}"
    if not isinstance(d, Mapping):
        raise InputError(src, w, "an object", type(d).__name__)
    ranges_obj = d.get("ranges")
    if not isinstance(ranges_obj, Mapping):
        raise InputError(src, f"{w}.ranges", "an object of per-range calibrations", repr(ranges_obj)[:60])
    ranges: dict[int, RangeCalibration] = {}
    keys: dict[int, str] = {}
    for k, v in ranges_obj.items():
        try:
            r = int(k)
        except ValueError:
            raise InputError(src, f"{w}.ranges.{k}", "an integer range number", repr(k)) from None
        if r in keys:  # "1" and "01" (or " 1") are the same range: never keep one of them silently
            raise InputError(src, f"{w}.ranges", f"one key per range number (range {r})",
                             f"both {keys[r]!r} and {k!r}", "keep one of them")
        keys[r] = str(k)
        ranges[r] = range_from_dict(v, src, f"{w}.ranges.{k}")
    rots = d.get("rotations") or []
    if not isinstance(rots, list):
        raise InputError(src, f"{w}.rotations", "a list of rotation stages", repr(rots)[:60])
    stages = tuple(stage_from_dict(x, src, f"{w}.rotations[{i}]") for i, x in enumerate(rots))
    try:
        return SensorCalibration(name, ranges, d.get("n_ranges"), d.get("adc_bits"), d.get("count_min"),
                                 d.get("count_max"), bool(d.get("integer_counts", True)), d.get("time_shift_s", 0.0),
                                 str(d.get("frame", "sensor")), stages, d.get("noise_level_nT", 0.0))
    except InputError as exc:
        if exc.source == _SRC and src != _SRC:
            raise InputError(src, f"{w}: {exc.where}", exc.expected, exc.found) from None
        raise


def calibration_to_dict(cal: Calibration) -> dict[str, Any]:
    """fluxcal's calibration file content (``"format": "fluxcal-calibration"``)."""
    return {"format": FORMAT, "format_version": FORMAT_VERSION, "instrument": cal.instrument,
            "version": cal.version, "valid_from": _iso(cal.valid_from_ns, NEVER[0]),
            "valid_to": _iso(cal.valid_to_ns, NEVER[1]),
            "sensors": {k: sensor_to_dict(v) for k, v in cal.sensors.items()},
            "provenance": _jsonable(cal.provenance)}


def calibration_from_dict(d: Mapping[str, Any], source: str = "CAL.json", profile: Any = None) -> Calibration:
    """Inverse of :meth:`to_dict`; InputError(source, key, expected, found) on bad content.

    Every range is bounded by the model's instrument-independent limits (:class:`RangeCalibration`) and,
    against ``profile`` (default: the built-in profile named by ``instrument``, when there is one), by
    :meth:`Calibration.check_bounds` — the same checks wherever a CAL.json is read (``store import``,
    ``apply``, ``calibration show``).
    """
    if not isinstance(d, Mapping):
        raise InputError(source, None, "a JSON object", type(d).__name__)
    if d.get("format") != FORMAT:
        raise InputError(source, "key 'format'", f"{FORMAT!r} (a fluxcal calibration file)", repr(d.get("format")))
    fv = d.get("format_version", 1)
    if not isinstance(fv, int) or fv > FORMAT_VERSION:
        raise InputError(source, "key 'format_version'", f"a version <= {FORMAT_VERSION}", repr(fv),
                         "upgrade fluxcal")
    inst = d.get("instrument")
    if not isinstance(inst, str) or not inst:
        raise InputError(source, "key 'instrument'", "an instrument name", repr(inst))
    sens = d.get("sensors")
    if not isinstance(sens, Mapping) or not sens:
        raise InputError(source, "key 'sensors'", "an object with at least one sensor", repr(sens)[:60])
    sensors = {str(k): sensor_from_dict(str(k), v, source) for k, v in sens.items()}
    prov = d.get("provenance") or {}
    if not isinstance(prov, Mapping):
        raise InputError(source, "key 'provenance'", "an object", type(prov).__name__)
    cal = Calibration(inst, sensors, _time_ns(d.get("valid_from"), source, "key 'valid_from'", NEVER[0]),
                      _time_ns(d.get("valid_to"), source, "key 'valid_to'", NEVER[1]), str(d.get("version", "1")),
                      dict(prov))
    if profile is None:
        from fluxcal.profile import builtin_profiles, load_profile

        if inst in builtin_profiles():
            profile = load_profile(inst)
    if profile is not None:
        cal.check_bounds(profile, source)
    return cal


def calibration_to_json(cal: Calibration, path: str | os.PathLike[str] | None = None) -> str:
    """JSON text of :meth:`to_dict`; written atomically to ``path`` when given."""
    text = json.dumps(calibration_to_dict(cal), indent=1, allow_nan=False)
    if path is not None:
        from fluxcal.io import atomic_write

        with atomic_write(path) as fh:
            fh.write(text + "\n")
    return text


def calibration_from_json(path_or_text: str | os.PathLike[str]) -> Calibration:
    """Read fluxcal's calibration file (a path, or JSON text starting with ``{``)."""
    from fluxcal.io.limits import load_json, parse_json

    s = str(path_or_text)
    if isinstance(path_or_text, str) and s.lstrip().startswith("{"):
        src, data = "CAL.json", parse_json(s, "CAL.json")
    else:  # size, nesting and file-kind limits of fluxcal.io.limits
        src, data = str(Path(s)), load_json(s, "calibration file")
    return calibration_from_dict(data, src)
