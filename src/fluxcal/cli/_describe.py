"""``fluxcal info``: describe any file fluxcal reads or writes: what it is, its size, span, variables and key values.

:func:`describe` returns a JSON-ready dict; :func:`format_description` lays it out for a terminal.
Kinds recognised: L0/L1 ISTP CDF, NetCDF (HDF5), CSV tables (L0 telemetry, L1, events, solar-wind,
scalar data), calibration JSON documents (RESULT, OFFSETS, ALIGNMENT, SCALAR, general calibration),
TOML documents (campaigns, coil models, profiles) and the SQLite calibration store.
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
    else:
        raise InputError(str(p), None, "a CDF, NetCDF, CSV, JSON, TOML or SQLite store file",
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
    level = "L1" if "b_sc" in {k.lower() for k in variables} or "B_sc" in variables else (
        "L0" if "digits" in variables else "CDF")
    attrs = {k: (v[0] if isinstance(v, list) and len(v) == 1 else v) for k, v in g.items()}
    records = max((v["records"] for v in variables.values()), default=0)
    return {"kind": f"{level} CDF", "records": records, "time_span": span, "variables": variables,
            "global_attributes": {k: str(v) for k, v in attrs.items()}}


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
    if {"mx", "my", "mz"} <= cols:
        kind = "L0 CSV (raw digits)"
    elif {"bx_sc", "bx_sensor"} <= cols:
        kind = "L1 CSV"
    elif {"event", "coil", "current_A"} <= cols:
        kind = "SAM-C events CSV"
    elif {"bx", "by", "bz", "f"} <= cols:
        kind = "vector and scalar data CSV"
    elif {"bx", "by", "bz"} <= cols:
        kind = "field data CSV"
    else:
        kind = "CSV"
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


def _json(p: Path) -> dict[str, Any]:
    from fluxcal.io.limits import load_json

    d = load_json(p)
    readings = d if isinstance(d, list) else [d]
    if readings and all(isinstance(r, dict) and isinstance(r.get("measurements"), list) for r in readings):
        return _readings(readings)
    if not isinstance(d, dict):
        return {"kind": "JSON", "type": type(d).__name__}
    keys = list(d)
    if "ranges" in d and isinstance(d["ranges"], dict) and any(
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
    elif "data" in d:
        kind = "campaign / map TOML"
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


def format_description(d: dict[str, Any]) -> str:
    """A short human-readable layout of :func:`describe`'s dict."""
    lines = [f"{d['path']}: {d['kind']}, {d['bytes']} bytes"]
    for key in ("records", "station", "elements", "interval_s", "data_type", "missing", "instrument",
                "fluxcal_version", "valid_from", "valid_to", "sets"):
        if d.get(key) is not None:
            lines.append(f"  {key}: {d[key]}")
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
        lines.append(f"  {k}: {v}")
    for s in d.get("history") or []:
        lines.append(f"  set {s['id']}: {s['name']} v{s['version']} {s['instrument']} "
                     f"[{s['valid_from'] or '-'}, {s['valid_to'] or '-'}) {s['method'] or ''}".rstrip())
    for w in d.get("warnings") or []:
        lines.append(f"  warning: {w}")
    return "\n".join(lines)
