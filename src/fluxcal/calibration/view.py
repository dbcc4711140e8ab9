"""One neutral view of any calibration fluxcal reads (library side of ``fluxcal calibration show``).

:func:`calibration_view` loads IMAP MAG's L1B calibration CDF, fluxcal's ``CAL.json`` or SELENE's
documents through the instrument-agnostic model and describes it as a plain dictionary;
:func:`format_view` lays that dictionary out as text (the same layout for every kind).
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal.errors import InputError

__all__ = ["calibration_view", "format_view", "load_any_calibration", "model_view"]


def _iso(ns: int | None) -> str | None:
    if ns is None:
        return None
    return str(np.datetime_as_string(np.datetime64(int(ns), "ns"), unit="s")) + "Z"


def _mat(m: np.ndarray) -> list[list[float | None]]:
    return [[None if not math.isfinite(float(x)) else float(x) for x in row] for row in np.asarray(m, float)]


def _vec(v: np.ndarray) -> list[float | None]:
    return [None if not math.isfinite(float(x)) else float(x) for x in np.asarray(v, float)]


def _range_view(rc) -> dict[str, Any]:
    d: dict[str, Any] = {
        "gain": _vec(rc.gain),
        "matrix": _mat(rc.matrix),
        "offset_before": {"convention": "subtracted before the matrix"
                          + (" (from the rescaled counts, before the gain)" if rc.offset_before_unit == "counts"
                             else " (after the gain)"),
                          "unit": rc.offset_before_unit, "value": _vec(rc.offset_before)},
        "offset_after": {"convention": "added after the matrix", "unit": "nT", "value": _vec(rc.offset_after)},
        "temperature": None if not rc.has_temperature_model else {
            "reference_C": rc.temperature_reference_C, "gain_rel_slope_per_C": _vec(rc.gain_slope_per_C),
            "offset_before_slope_per_C": _vec(rc.offset_before_slope_per_C),
            **({"matrix_slope_per_C": _mat(rc.matrix_slope_per_C)} if rc.has_matrix_slope else {})},
        "covariances": [k for k in ("gain", "offset_before", "matrix", "offset_after", "matrix_slope")
                        if getattr(rc, f"{k}_cov") is not None],
        "quantization_counts": rc.quantization_counts,
    }
    if rc.gain_cov is not None:
        d["gain_sigma"] = _vec(np.sqrt(np.diag(rc.gain_cov)))
    if rc.offset_before_cov is not None:
        d["offset_before"]["sigma"] = _vec(np.sqrt(np.diag(rc.offset_before_cov)))
    return d


def _rotation_view(st) -> dict[str, Any]:
    d: dict[str, Any] = {"stage": st.name, "from": st.from_frame, "to": st.to_frame, "kind": st.kind,
                         "keys": int(st.n_keys),
                         "interpolation": "fixed" if st.is_constant else "slerp between keys"}
    if st.angles_rad is not None:
        ang = np.degrees(st.angles_rad)
        sig = np.degrees(st.angle_sigma_rad) if st.angle_sigma_rad is not None else np.zeros_like(ang)
        d["angles_deg"] = _vec(ang[0]) if st.is_constant else [_vec(a) for a in ang]
        d["angle_sigma_deg"] = _vec(sig[0]) if st.is_constant else [_vec(a) for a in sig]
    else:
        d["matrix"] = _mat(st.matrices[0]) if st.is_constant else [_mat(m) for m in st.matrices]
    if not st.is_constant:
        d["key_times"] = [_iso(int(t)) for t in st.times_ns]
    return d


def model_view(cal, kind: str) -> dict[str, Any]:
    """The neutral description of a model :class:`~fluxcal.calibration.model.Calibration`."""
    from fluxcal.calibration.model import NEVER

    sensors = {}
    for name, sc in cal.sensors.items():
        sensors[name] = {
            "frame": sc.frame, "output_frame": sc.output_frame,
            "scaling": {"adc_bits": sc.adc_bits, "count_min": sc.count_min if math.isfinite(sc.count_min) else None,
                        "count_max": sc.count_max if math.isfinite(sc.count_max) else None,
                        "integer_counts": sc.integer_counts,
                        "per_sample_rescale": "c' = c * rescale (e.g. IMAP: 2^(16 - compression width))"},
            "time_shift_s": sc.time_shift_s, "time_shift_ns": sc.time_shift_ns,
            "noise_level_nT": sc.noise_level_nT,
            "rotations": [_rotation_view(st) for st in sc.rotations],
            "n_ranges": sc.n_ranges,
            "ranges": {str(r): _range_view(sc.ranges[r]) if r in sc.ranges else None for r in range(sc.n_ranges)},
        }
    prov = dict(cal.provenance)
    return {"kind": kind, "source": prov.get("sources") or prov.get("source"), "instrument": cal.instrument,
            "version": cal.version,
            "valid_from": None if cal.valid_from_ns == NEVER[0] else _iso(cal.valid_from_ns),
            "valid_to": None if cal.valid_to_ns == NEVER[1] else _iso(cal.valid_to_ns),
            "declared_validity": [prov["declared_valid_from"], prov["declared_valid_to"]]
            if "declared_valid_from" in prov else None,
            "validity_rule": prov.get("validity_rule"),
            "math": "c' = c*rescale; u = gain*(1+gain_slope*dT)*c' - offset_before; B = matrix u + offset_after; "
                    "B_k = M_k(t) B_(k-1); t' = t + time_shift",
            "sensors": sensors}


def load_any_calibration(path: str, offsets: str | None = None, alignment: str | None = None,
                         instrument: str | None = None):
    """``(kind, Calibration)`` of any calibration fluxcal reads (see the module docstring)."""
    from fluxcal.calibration.imap import from_imap_cdf, is_imap_calibration_cdf

    p = Path(path)
    if not p.is_file():
        raise InputError(str(p), None, "an existing calibration file", "no such file")
    if is_imap_calibration_cdf(p):
        if offsets or alignment:
            raise InputError("--offsets/--alignment", None, "no extra files with an IMAP calibration CDF",
                             "given")
        return "IMAP MAG L1B calibration CDF", from_imap_cdf(p, instrument or "imap-mag")
    with open(p, "rb") as fh:
        head = fh.read(4)
    if head in (b"\xcd\xf3\x00\x01", b"\xcd\xf2\x60\x02"):
        from fluxcal.calibration.imap import read_imap_calibration_cdf

        read_imap_calibration_cdf(p)  # names what is missing
    from fluxcal.calibration.documents import read_json

    data = read_json(p)
    from fluxcal.calibration.model import FORMAT, Calibration

    if isinstance(data, dict) and data.get("format") == FORMAT:
        return "fluxcal calibration file (CAL.json)", Calibration.from_dict(data, str(p))
    if isinstance(data, dict) and "ranges" in data and "average" in data:
        from fluxcal.calibration.selene import from_results
        from fluxcal.profile import load_profile

        named = data.get("instrument")
        inst = instrument or (named if isinstance(named, str) else "selene-lmag")
        prof = load_profile(inst)
        if offsets:
            off: Any = offsets
        else:  # the profile's nominal offsets, as apply uses them for a range absent from OFFSETS.json
            off = {"ranges": {str(r): {"offset_nT": dict(zip("xyz", rs.offset_nT.tolist())),
                                       "offset_sigma_nT": dict(zip("xyz", rs.offset_sigma_nT.tolist()))}
                              for r, rs in prof.ranges.items()}}
        cal = from_results(p, off, alignment, prof)
        sources = {"ground": str(p), "offsets": offsets or f"nominal offsets of {prof.name}",
                   "alignment": alignment}
        cal = replace(cal, provenance={**cal.provenance, "sources": sources})
        kind = "SELENE documents (RESULT.json" + (", OFFSETS.json" if offsets else "") + \
            (", ALIGNMENT.json" if alignment else "") + ")"
        return kind, cal
    raise InputError(str(p), None, "a calibration: IMAP's L1B calibration CDF, fluxcal's CAL.json, or RESULT.json "
                     "(with --offsets/--alignment)", "a JSON document of another kind")


def calibration_view(path: str, offsets: str | None = None, alignment: str | None = None,
                     instrument: str | None = None) -> dict[str, Any]:
    """One neutral description of any calibration fluxcal reads (through the model)."""
    kind, cal = load_any_calibration(path, offsets, alignment, instrument)
    return model_view(cal, kind)


def _fmt(x: float | None, spec: str = "% .9g") -> str:
    return "      nan" if x is None else spec % x


def format_view(v: dict[str, Any]) -> str:
    """The text layout of :func:`calibration_view` (the same for every kind of calibration)."""
    src = v["source"] if isinstance(v["source"], str) else json.dumps(v["source"])
    out = [f"calibration: {v['kind']}", f"  source: {src}",
           f"  instrument: {v.get('instrument')}   version: {v.get('version')}",
           f"  valid: {v.get('valid_from') or 'open'} .. {v.get('valid_to') or 'open'}"]
    if v.get("declared_validity"):
        a, b = v["declared_validity"]
        out.append(f"  declared in the file: {a or 'open'} .. {b or 'open'} (rule: {v.get('validity_rule')})")
    out.append(f"  math: {v['math']}")
    for name, s in v.get("sensors", {}).items():
        sc = s["scaling"]
        out.append(f"sensor {name}")
        out.append(f"  frame: {s['frame']} -> output frame: {s['output_frame']}")
        out.append(f"  scaling: ADC {sc['adc_bits']} bit, raw counts {sc['count_min']} .. {sc['count_max']}, "
                   f"integer counts {sc['integer_counts']}; {sc['per_sample_rescale']}")
        out.append(f"  time shift: {s['time_shift_s']!r} s ({s['time_shift_ns']} ns)")
        rots = s.get("rotations") or []
        if not rots:
            out.append("  rotations: none")
        for k, rt in enumerate(rots, 1):
            out.append(f"  rotation {k}: {rt['stage']} ({rt['from']} -> {rt['to']}, {rt['kind']}, {rt['keys']} key(s), "
                       f"{rt['interpolation']})")
            for key in ("angles_deg", "angle_sigma_deg", "matrix", "key_times"):
                if key in rt:
                    out.append(f"    {key}: {json.dumps(rt[key])}")
        for r, rg in s.get("ranges", {}).items():
            if rg is None:
                out.append(f"  range {r}: uncalibrated")
                continue
            out.append(f"  range {r}")
            out.append("    gain (nT/count): " + " ".join(_fmt(x) for x in rg["gain"]))
            out.append("    matrix:")
            for row in rg["matrix"]:
                out.append("      " + " ".join(_fmt(x, "% .10e") for x in row))
            ob, oa = rg["offset_before"], rg["offset_after"]
            for label, o in (("before", ob), ("after", oa)):
                out.append(f"    offset {label} ({o['convention']}, {o['unit']}): "
                           + " ".join(_fmt(x) for x in o["value"]))
            t = rg.get("temperature")
            out.append("    temperature: " + ("none" if not t else json.dumps(t)))
            out.append(f"    covariances: {', '.join(rg['covariances']) or 'none'}; "
                       f"quantization {rg['quantization_counts']:g} count")
    return "\n".join(out)
