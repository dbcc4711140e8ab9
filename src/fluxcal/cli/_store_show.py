"""What ``fluxcal store show`` prints of a set's documents: the key numbers, not only metadata."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["set_numbers", "set_values"]

_SUMMARY_KIND = {"ground": "ground fit", "offsets": "offset fit", "alignment": "inflight fit", "scalar": "scalar fit"}


def _xyz(tab: Any) -> list[float | None] | None:
    if not isinstance(tab, Mapping):
        return None
    out = []
    for k in "xyz":
        v = tab.get(k)
        out.append(float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None)
    return out


def set_numbers(docs: Mapping[str, Any]) -> dict[str, Any]:
    """The key numbers of a set's documents (parsed JSON by kind; ``calibration``: a model Calibration).

    Returns
    -------
    dict
        ``ground``: per range the sensitivities (nT/digit, x y z) and the average sensor angles (deg,
        φx φy φz θx θy θz); ``offsets``: per range the offsets (nT, sensor frame, subtracted);
        ``alignment``: the deviations α, β, γ (deg) with sigmas; ``scalar``: the nine parameters;
        ``calibration``: per sensor and range gain, matrix, offsets, and the rotation stages.
    """
    out: dict[str, Any] = {}
    g = docs.get("ground")
    if isinstance(g, Mapping):
        ranges = {}
        for r, tab in (g.get("ranges") or {}).items():
            if isinstance(tab, Mapping):
                from fluxcal.calibration.documents import sensitivity_keys

                sens = tab.get(sensitivity_keys(tab)[0])  # the one choice of fluxcal.calibration.documents
                ranges[str(r)] = {"sensitivity_nT_per_digit": _xyz(sens)}
        avg = g.get("average") if isinstance(g.get("average"), Mapping) else {}
        out["ground"] = {"ranges": ranges, "sensor_angles_deg": avg.get("sensor_angles_deg")}
    o = docs.get("offsets")
    if isinstance(o, Mapping):
        out["offsets"] = {"ranges": {str(r): {"offset_nT": _xyz(t.get("offset_nT")),
                                              "offset_sigma_nT": _xyz(t.get("offset_sigma_nT"))}
                                     for r, t in (o.get("ranges") or {}).items() if isinstance(t, Mapping)},
                          "valid_from": o.get("valid_from"), "valid_to": o.get("valid_to"), "method": o.get("method")}
    a = docs.get("alignment")
    if isinstance(a, Mapping):
        sig = a.get("sigma") if isinstance(a.get("sigma"), Mapping) else {}
        out["alignment"] = {k: a.get(k) for k in ("alpha_deg", "beta_deg", "gamma_deg")}
        out["alignment"]["sigma_deg"] = {k: sig.get(k) for k in ("alpha_deg", "beta_deg", "gamma_deg")}
        if isinstance(a.get("series"), list):
            out["alignment"]["events"] = len(a["series"])
    s = docs.get("scalar")
    if isinstance(s, Mapping):
        out["scalar"] = {"parameters": s.get("parameters"), "sigma": s.get("sigma")}
    c = docs.get("calibration")
    if c is not None and hasattr(c, "sensors"):
        sensors = {}
        for name, sc in c.sensors.items():
            sensors[name] = {
                "frame": sc.frame, "time_shift_s": sc.time_shift_s,
                "rotations": [{"name": st.name, "kind": st.kind, "keys": int(st.n_keys)} for st in sc.rotations],
                "ranges": {str(r): {"gain": np.asarray(rc.gain, float).tolist(),
                                    "matrix": np.asarray(rc.matrix, float).tolist(),
                                    "offset_before": np.asarray(rc.offset_before, float).tolist(),
                                    "offset_before_unit": rc.offset_before_unit,
                                    "offset_after_nT": np.asarray(rc.offset_after, float).tolist()}
                           for r, rc in sorted(sc.ranges.items())}}
        out["calibration"] = {"instrument": c.instrument, "version": c.version, "sensors": sensors}
    return out


def set_values(docs: Mapping[str, Any]) -> dict[str, list[str]]:
    """Human summary lines per kind (the fits' own summaries; a general calibration's full layout)."""
    from fluxcal.cli._summary import summarize_document

    out: dict[str, list[str]] = {}
    for k, d in docs.items():
        if k == "calibration":
            from fluxcal.calibration.view import format_view, model_view

            out[k] = format_view(model_view(d, "general calibration (CAL.json)")).splitlines()[1:]
        else:
            out[k] = [ln.strip() for ln in summarize_document(d, _SUMMARY_KIND.get(k, k)).splitlines()[1:]]
    return out
