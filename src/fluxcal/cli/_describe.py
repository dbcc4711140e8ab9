"""``fluxcal info``: describe any file fluxcal reads or writes: what it is, its size, span, variables and key values.

:func:`describe` returns a JSON-ready dict; :func:`format_description` lays it out for a terminal.
Kinds recognised: L0/L1 ISTP CDF, IMAP MAG L1A/L1B/L1C/L1D/L2 and calibration CDFs (by
``Logical_source``), NetCDF (HDF5), IAGA-2002 and ImagCDF, CSV tables (L0 telemetry, L1, the ground,
shield, sweep and coil-map readings, events, solar-wind, scalar and spinner data), calibration JSON
documents (RESULT, OFFSETS, ALIGNMENT, SCALAR, SPIN, GRAD, general calibration, observatory), the
simulators' truth files, TOML documents (campaigns, maps, sweeps, coil models, profiles), the HTML
report and the SQLite calibration store.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from fluxcal.errors import InputError
from fluxcal.io.inspect import CDF_MAGIC, HDF5_MAGIC, SQLITE_MAGIC
from fluxcal.io.limits import check_input_path

__all__ = ["describe", "format_description"]


def describe(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Describe one file.

    Returns
    -------
    dict
        ``path``, ``bytes``, ``kind`` and kind-specific keys (``records``, ``time_span``,
        ``variables``, ``keys``, ``sets`` ...).

    Raises
    ------
    InputError
        Missing, not a regular file, or a file of no kind fluxcal knows.
    """
    p = Path(path)
    if not p.exists():
        raise InputError(str(p), None, "an existing file", "no such file")
    check_input_path(p, folder_ok=False)
    if p.is_dir():
        raise InputError(str(p), None, "a file", "a folder")
    with open(p, "rb") as fh:
        head = fh.read(16)
    out: dict[str, Any] = {"path": str(p), "bytes": p.stat().st_size}
    from fluxcal.io.geomag import describe_geomag, sniff

    if sniff(p):  # INTERMAGNET IAGA-2002 / ImagCDF, by content (contract section 9)
        out.update(describe_geomag(p))
    elif head[:4] in CDF_MAGIC:
        out.update(_cdf(p))
    elif head[:8] == HDF5_MAGIC:
        out.update(_netcdf(p))
    elif head == SQLITE_MAGIC:
        out.update(_store(p))
    elif p.suffix.lower() == ".json":
        out.update(_json(p))
    elif p.suffix.lower() == ".toml":
        out.update(_toml(p))
    elif p.suffix.lower() == ".blv":
        out.update(_ibfv(p))
    elif p.suffix.lower() in (".csv", ".txt"):
        out.update(_csv(p))
    elif head[:4] == b"PK\x03\x04" and p.suffix.lower() == ".npz":
        out.update(_npz(p))
    elif p.suffix.lower() in (".html", ".htm") or head.lstrip().lower().startswith((b"<!doctype html", b"<html")):
        out.update(_html(p))
    else:
        raise InputError(str(p), None, "a CDF, NetCDF, CSV, JSON, TOML, HTML report, IAGA-2002 or SQLite store file",
                         f"an unknown kind (first bytes {head[:8]!r})")
    return out


def _span(t: Any) -> list[str] | None:
    import numpy as np

    t = np.asarray(t)
    if t.size == 0:
        return None
    return [str(np.datetime_as_string(t.min(), unit="ms")) + "Z", str(np.datetime_as_string(t.max(), unit="ms")) + "Z"]


def _cdf(p: Path) -> dict[str, Any]:
    import cdflib

    try:
        c = cdflib.CDF(str(p))
        info = c.cdf_info()
        g = c.globalattsget()
        variables = {}
        for v in list(info.zVariables) + list(info.rVariables):
            vi = c.varinq(v)
            variables[v] = {"type": vi.Data_Type_Description, "records": int(vi.Last_Rec) + 1,
                            "dims": list(vi.Dim_Sizes)}
        span = None
        for ep in ("Epoch", "epoch", "time"):
            if ep in variables and variables[ep]["records"] > 0:
                raw = c.varget(ep)
                from fluxcal.io.tt2000 import tt2000_to_datetime64

                span = _span(tt2000_to_datetime64(raw))
                break
    except InputError:
        raise
    except Exception as exc:
        raise InputError(str(p), None, "a readable CDF", f"{type(exc).__name__}: {exc}") from None
    attrs = {k: (v[0] if isinstance(v, list) and len(v) == 1 else v) for k, v in g.items()}
    records = max((v["records"] for v in variables.values()), default=0)
    return {"kind": _cdf_kind(str(attrs.get("Logical_source") or ""), set(variables)), "records": records,
            "time_span": span, "variables": variables, "global_attributes": {k: str(v) for k, v in attrs.items()}}


#: IMAP MAG products by the start of their ``Logical_source`` (longest first).
_IMAP_SOURCES = (("imap_mag_l1b-calibration", "IMAP MAG L1B calibration CDF"),
                 ("imap_mag_l1d-calibration", "IMAP MAG L1D calibration CDF"),
                 ("imap_mag_l2-offsets", "IMAP MAG L2 offsets CDF"),
                 ("imap_calibration", "IMAP MAG L1B calibration CDF"),
                 ("imap_mag_l1a", "IMAP MAG L1A CDF (raw vectors)"), ("imap_mag_l1b", "IMAP MAG L1B CDF"),
                 ("imap_mag_l1c", "IMAP MAG L1C CDF"), ("imap_mag_l1d", "IMAP MAG L1D CDF"),
                 ("imap_mag_l2", "IMAP MAG L2 CDF"))


def _cdf_kind(source: str, names: set[str]) -> str:
    """The kind of a CDF from its ``Logical_source`` and variables (never the bare word "CDF")."""
    src = source.lower()
    for start, kind in _IMAP_SOURCES:
        if src.startswith(start):
            return kind
    if {"MFOTOURFO", "MFITOURFI"} & names:
        return "IMAP MAG L1B calibration CDF"
    lower = {n.lower() for n in names}
    if "b_sc" in lower:
        return "L1 CDF (calibrated field)"
    if "digits" in lower:
        return "L0 CDF (raw digits)"
    if "spin_phase_deg" in lower or src.startswith("fluxcal_spin"):
        return "spinner field data CDF (spin fit)"
    return f"CDF of no fluxcal kind (Logical_source {source!r})" if source else "CDF of no fluxcal kind"


def _netcdf(p: Path) -> dict[str, Any]:
    import h5py
    import numpy as np

    try:
        with h5py.File(p, "r") as f:
            variables = {k: {"shape": list(f[k].shape), "dtype": str(f[k].dtype)} for k in f.keys()
                         if isinstance(f[k], h5py.Dataset)}
            attrs = {k: (v.decode() if isinstance(v, bytes) else str(v)) for k, v in f.attrs.items()}
            span = None
            if "time" in f and f["time"].shape and f["time"].shape[0]:
                t = np.asarray(f["time"][()], np.int64).astype("datetime64[ns]")
                span = _span(t)
            records = int(f["time"].shape[0]) if "time" in f and f["time"].shape else 0
    except Exception as exc:
        raise InputError(str(p), None, "a readable NetCDF/HDF5 file", f"{type(exc).__name__}: {exc}") from None
    return {"kind": "L1 NetCDF" if "b_sc" in variables else "NetCDF", "records": records, "time_span": span,
            "variables": variables, "global_attributes": attrs}


def _csv(p: Path) -> dict[str, Any]:
    import numpy as np

    with open(p, encoding="utf-8", errors="replace") as fh:
        header = [h.strip() for h in fh.readline().split(",")]
        n = sum(1 for line in fh if line.strip())
    cols = set(header)
    kind = _csv_kind(cols)
    out: dict[str, Any] = {"kind": kind, "columns": header, "records": n}
    if len(set(header)) != len(header):
        out["warnings"] = ["duplicated column names: fluxcal refuses this file"]
    tcol = next((c for c in ("time", "utc") if c in cols), None)
    if tcol is not None and n:
        from fluxcal.io.tables import Column, read_csv

        try:
            t = read_csv(p, [Column(tcol, "time")])[tcol]
            out["time_span"] = _span(np.asarray(t))
        except InputError as exc:
            out.setdefault("warnings", []).append(str(exc))
    return out


#: CSV kinds by the columns they must hold (first match wins: the more specific first).
_CSV_KINDS = (
    ({"setup", "coil_axis", "applied_nT", "mx", "my", "mz"}, "ground coil-facility readings CSV (data of ground fit)"),
    ({"orientation", "temperature_C", "mx", "my", "mz"}, "shield flip readings CSV (data of offset fit)"),
    ({"temperature_C", "applied_nT", "mx", "my", "mz"}, "sensitivity sweep readings CSV (data of offset temperature)"),
    ({"time", "mx", "my", "mz"}, "L0 CSV (raw digits)"),
    ({"magnetometer", "turntable_deg", "current_A", "bx", "by", "bz"}, "coil turntable map CSV (data of coil fit)"),
    ({"bx_sc", "bx_sensor", "quality"}, "L1 CSV (calibrated field)"),
    ({"bx_sc", "bx_sensor"}, "simulated true field CSV (--truth of simulate telemetry)"),
    ({"bx_sc", "by_sc", "bz_sc"}, "spacecraft-frame field CSV"),
    ({"event", "coil", "current_A"}, "SAM-C events CSV"),
    ({"bx", "by", "bz", "spin_phase_deg"}, "spinner field data CSV (data of spin fit)"),
    ({"bx", "by", "bz", "f"}, "vector and scalar data CSV"),
    ({"bx", "by", "bz"}, "field data CSV"),
)


def _csv_kind(cols: set[str]) -> str:
    for need, kind in _CSV_KINDS:
        if need <= cols:
            return kind
    if {"mx", "my", "mz"} <= cols:
        return "raw digits CSV without a time column (no fluxcal kind)"
    return "CSV of no fluxcal kind"


def _json(p: Path) -> dict[str, Any]:
    from fluxcal.io.limits import load_json

    d = load_json(p)
    readings = d if isinstance(d, list) else [d]
    if readings and all(isinstance(r, dict) and isinstance(r.get("measurements"), list) for r in readings):
        return _readings(readings)
    if not isinstance(d, dict):
        return {"kind": "JSON", "type": type(d).__name__}
    keys = list(d)
    special = _json_special(d)
    if special is not None:
        kind, summary = special
    elif "ranges" in d and isinstance(d["ranges"], dict) and any(
            isinstance(v, dict) and "offset_nT" in v for v in d["ranges"].values()):
        kind = "zero offsets (OFFSETS.json)"
        summary = {r: v.get("offset_nT") for r, v in d["ranges"].items() if isinstance(v, dict)}
    elif "average" in d or ("ranges" in d and isinstance(d["ranges"], dict)):
        kind = "ground calibration (RESULT.json)"
        summary = {"ranges": sorted(d.get("ranges", {})) if isinstance(d.get("ranges"), dict) else None}
    elif "events" in d or "joint" in d:
        kind = "in-flight alignment (ALIGNMENT.json)"
        summary = {"joint": d.get("joint")}
    elif d.get("kind") == "observatory-adjusted":
        kind = "observatory adjusted matrices (ADJUSTED.json)"
        sched = d.get("schedule") if isinstance(d.get("schedule"), list) else None
        stages = (d.get("transform") or {}).get("stages") if isinstance(d.get("transform"), dict) else None
        summary = {"matrices": len(sched) if sched else 1, "starttime": d.get("starttime"),
                   "endtime": d.get("endtime"), "pier_correction": d.get("pier_correction"),
                   "transform": [s.get("name") for s in stages if isinstance(s, dict)] if isinstance(stages, list)
                   else None}
    elif ("matrix" in d and "pier_correction" in d) or ("PC" in d and "M11" in d):
        kind = "USGS adjusted-matrix state"
        summary = {"pier_correction": d.get("pier_correction", d.get("PC"))}
    elif "parameters" in d and "sigma" in d:
        kind = "scalar calibration (SCALAR.json)"
        summary = {"parameters": d.get("parameters"), "condition_number": d.get("condition_number")}
    elif "sensors" in d:
        kind = "calibration (CAL.json)"
        summary = {"sensors": list(d["sensors"]) if isinstance(d["sensors"], (dict, list)) else None}
    else:
        kind = "JSON document"
        summary = {}
    return {"kind": kind, "instrument": d.get("instrument"), "fluxcal_version": d.get("fluxcal_version"),
            "valid_from": d.get("valid_from"), "valid_to": d.get("valid_to"), "keys": keys, "summary": summary}


def _json_special(d: dict[str, Any]) -> tuple[str, dict[str, Any]] | None:
    """The JSON kinds told apart by keys of their own (simulators' truths, the outputs of the commands that
    are not calibrations), before the calibration documents' broader tests; None for the others."""
    k = set(d)
    ranges = d.get("ranges") if isinstance(d.get("ranges"), dict) else {}
    first = next(iter(ranges.values()), None) if ranges else None
    if isinstance(first, dict) and "parameters" in first and {"residual_nT", "settings"} & k:
        return ("simulated ground campaign truth (truth.json of simulate ground)",
                {"ranges": sorted(ranges), "residual_nT": d.get("residual_nT")})
    if {"rotation_deg", "change_below_C", "gain_change"} <= k:
        return ("simulated sensitivity sweep truth (truth.json of simulate sensitivity)",
                {"rotation_deg": d.get("rotation_deg"), "gain_change": d.get("gain_change")})
    if {"reference_C", "block_noise_nT", "ranges"} <= k:
        return ("simulated shield truth (truth.json of simulate shield)",
                {r: (v or {}).get("offset_nT") for r, v in ranges.items() if isinstance(v, dict)})
    if "intervals" in k and isinstance(d.get("intervals"), list) and {"oz_interval_s", "model"} & k:
        return "spin calibration (SPIN.json)", {"intervals": len(d["intervals"]), "method": d.get("method")}
    if {"kappa", "kappa_sigma", "outboard", "inboard"} <= k:
        return "gradiometry (GRAD.json)", {"kind": d.get("kind"), "kappa": d.get("kappa"),
                                           "kappa_sigma": d.get("kappa_sigma"), "determined": d.get("determined")}
    if {"kappa", "sensors", "static_moment_Am2"} <= k:
        return "simulated spinner truth (truth.json of simulate spinner)", {"kappa": d.get("kappa")}
    if {"diagnosis", "temperature_model"} <= k:
        return ("sensitivity against temperature (output of offset temperature)",
                {"range": d.get("range"), "diagnosis": d.get("diagnosis")})
    if {"B_nT", "gradient_nT_per_m", "position_m"} <= k:
        return "coil field at a point (output of coil field)", {"B_nT": d.get("B_nT"), "model": d.get("model")}
    if {"rows", "map"} <= k:
        return "coil truncation study (output of coil truncation)", {"rows": len(d.get("rows") or [])}
    if {"degree", "n_parameters", "rms_residual_nT"} <= k:
        return "coil fit summary (--summary of coil fit)", {"degree": d.get("degree"),
                                                             "rms_residual_nT": d.get("rms_residual_nT")}
    if {"seed", "offsets_nT", "truth"} <= k:
        return "simulated coil map truth (truth.json of simulate coilmap)", {"offsets_nT": d.get("offsets_nT")}
    if {"config", "truth"} <= k:
        return "simulated SAM-C truth (truth JSON of simulate samc)", {}
    if {"event", "alpha_deg", "beta_deg", "gamma_deg"} <= k and isinstance(d.get("event"), list):
        return "simulated SAM-C truth per event (the demo's samc/truth.json)", {"events": len(d["event"])}
    if {"offset_nT", "params"} <= k:
        return "simulated solar-wind truth (truth of simulate solarwind)", {"offset_nT": d.get("offset_nT")}
    if {"parameters", "params"} <= k and "sigma" not in k:
        return "simulated scalar truth (truth of simulate scalar)", {"parameters": d.get("parameters")}
    if {"end_to_end_rms_nT", "telemetry_samples"} <= k:
        return "demo summary (summary.json of fluxcal demo)", {"end_to_end_rms_nT": d.get("end_to_end_rms_nT")}
    return None


def _npz(p: Path) -> dict[str, Any]:
    """A NumPy archive: the demo's telemetry truth (``truth.npz``), or another archive named by its arrays."""
    import numpy as np

    try:
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: list(z[k].shape) for k in z.files}
            t = z["time_ns"] if "time_ns" in z.files else None
            span = _span(np.asarray(t, np.int64).astype("datetime64[ns]")) if t is not None and t.size else None
    except Exception as exc:
        raise InputError(str(p), None, "a readable NumPy archive (.npz)", f"{type(exc).__name__}: {exc}") from None
    truth = {"time_ns", "b_sc_nT", "b_sensor_nT"} <= set(arrays)
    return {"kind": "simulated telemetry truth (the demo's truth.npz)" if truth else "NumPy archive (.npz)",
            "records": arrays.get("time_ns", [None])[0] if truth else None, "time_span": span,
            "variables": {k: {"shape": v} for k, v in arrays.items()}}


def _html(p: Path) -> dict[str, Any]:
    """A report of ``fluxcal report`` / ``fluxcal demo``: its title and how many figures and tables it holds."""
    import re

    text = p.read_text(encoding="utf-8", errors="replace")
    title = re.search(r"<title>(.*?)</title>", text, re.S | re.I)
    figures = len(re.findall(r"<img\b", text, re.I))
    tables = len(re.findall(r"<table\b", text, re.I))
    ours = "fluxcal" in text[:20000].lower()
    kind = "calibration report (report.html of fluxcal report/demo)" if ours else "HTML page (not a fluxcal report)"
    return {"kind": kind, "summary": {"title": " ".join(title.group(1).split()) if title else None,
                                      "figures": figures, "tables": tables}}


def _readings(readings: list[dict[str, Any]]) -> dict[str, Any]:
    """DI-flux readings (USGS's layout; contract section 9), as given or as ``observatory absolutes`` wrote them."""
    times = sorted(str(m["time"]) for r in readings for m in r["measurements"]
                   if isinstance(m, dict) and isinstance(m.get("time"), str))
    reduced = [r for r in readings if isinstance(r.get("reduction"), dict)]
    kind = ("observatory absolutes (ABSOLUTES.json, DI-flux readings reduced by fluxcal)" if reduced
            else "observatory DI-flux readings (READINGS.json)")
    stations = sorted({str((r.get("metadata") or {}).get("station")) for r in readings
                       if isinstance(r.get("metadata"), dict) and (r.get("metadata") or {}).get("station")})
    summary = {"readings": len(readings), "stations": stations,
               "with_absolutes": sum(1 for r in readings if isinstance(r.get("absolutes"), list) and r["absolutes"]),
               "reduced_by_fluxcal": sum(1 for r in reduced if r["reduction"].get("status") == "reduced")}
    version = next((r["reduction"].get("fluxcal_version") for r in reduced), None)
    return {"kind": kind, "fluxcal_version": version, "time_span": [times[0], times[-1]] if times else None,
            "records": len(readings), "summary": summary}


def _ibfv(p: Path) -> dict[str, Any]:
    from fluxcal.observatory.baselines import read_ibfv

    d = read_ibfv(p)
    return {"kind": "INTERMAGNET baseline file (IBFV 2.00)", "records": int(d["observed"].shape[0]),
            "summary": {"components": d["components"], "station": d["station"], "year": d["year"],
                        "observed": int(d["observed"].shape[0]), "adopted_days": int(d["adopted"].shape[0])}}


def _toml(p: Path) -> dict[str, Any]:
    from fluxcal.io.tomlio import load_toml

    d = load_toml(p)
    if "coefficients" in d or "g" in d or ("reference_radius_m" in d and "data" not in d):
        kind = "coil model TOML"
    elif "data" in d and "setups" in d:
        kind = "ground campaign TOML (ground fit)"
    elif "data" in d and "orientations" in d:
        kind = "shield flip campaign TOML (offset fit)"
    elif "data" in d and ("coil_axis" in d or "setup" in d):
        kind = "sensitivity sweep TOML (offset temperature)"
    elif "data" in d and ("magnetometers" in d or "reference_radius_m" in d):
        kind = "coil turntable map TOML (coil fit)"
    elif "data" in d:
        kind = "campaign TOML (instrument and data)"
    elif "ranges" in d and "name" in d:
        kind = "instrument profile TOML"
    else:
        kind = "TOML document"
    return {"kind": kind, "instrument": d.get("instrument"), "keys": list(d)}


def _store(p: Path) -> dict[str, Any]:
    from fluxcal.store import CalibrationStore

    with CalibrationStore(p, create=False) as st:
        sets = [s.to_dict() for s in st.list(None)]
    return {"kind": "calibration store (SQLite)", "sets": len(sets),
            "history": [{k: s.get(k) for k in ("id", "name", "version", "instrument", "valid_from", "valid_to",
                                                  "method")} for s in sets]}


def _text(v: Any) -> str:
    """A value of a description for the terminal: lists and mappings as compact JSON (never a Python repr)."""
    if isinstance(v, (dict, list, tuple)):
        import json

        return json.dumps(v, separators=(", ", ": "), default=str)
    return str(v)


def format_description(d: dict[str, Any]) -> str:
    """A short human-readable layout of :func:`describe`'s dict."""
    lines = [f"{d['path']}: {d['kind']}, {d['bytes']} bytes"]
    for key in ("records", "station", "elements", "interval_s", "data_type", "missing", "instrument",
                "fluxcal_version", "valid_from", "valid_to", "sets"):
        if d.get(key) is not None:
            lines.append(f"  {key}: {_text(d[key])}")
    if d.get("time_span"):
        lines.append(f"  time span: {d['time_span'][0]} .. {d['time_span'][1]}")
    if d.get("columns"):
        lines.append(f"  columns: {', '.join(d['columns'])}")
    for name, v in (d.get("variables") or {}).items():
        lines.append(f"  variable {name}: {', '.join(f'{k} {x}' for k, x in v.items())}")
    for k, v in (d.get("global_attributes") or {}).items():
        if k in ("Generation_date", "Logical_source", "Calibration_provenance", "Input_file", "Software_version",
                 "Data_type", "Generated_by") or k.startswith("Calibration"):
            lines.append(f"  {k}: {v}")
    if d.get("keys"):
        lines.append(f"  keys: {', '.join(map(str, d['keys']))}")
    for k, v in (d.get("summary") or {}).items():
        lines.append(f"  {k}: {_text(v)}")
    for s in d.get("history") or []:
        lines.append(f"  set {s['id']}: {s['name']} v{s['version']} {s['instrument']} "
                     f"[{s['valid_from'] or '-'}, {s['valid_to'] or '-'}) {s['method'] or ''}".rstrip())
    for w in d.get("warnings") or []:
        lines.append(f"  warning: {w}")
    return "\n".join(lines)
