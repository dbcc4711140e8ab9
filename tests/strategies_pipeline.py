"""Shared helpers of the pipeline and store tests: small contract fixture files and strategies."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import strategies as st

from fluxcal.calibration import Calibration
from fluxcal.calibration.selene import from_documents
from fluxcal.simulate.telemetry import TelemetryTruth, calibration_dicts, true_calibration

AXES = ("x", "y", "z")


def fixture_dicts(alignment_series: bool = False, temperature_model: bool = True) -> dict[str, dict[str, Any]]:
    """RESULT/OFFSETS/ALIGNMENT contents of the contract formats (as the other areas write them)."""
    d = calibration_dicts(true_calibration(temperature_model=temperature_model))
    if alignment_series:
        d["alignment"]["series"] = [
            {"event": "e1", "time": "2008-01-01T00:00:00Z", "valid_from": "2007-12-31T12:00:00Z",
             "valid_to": "2008-01-01T12:00:00Z", "alpha_deg": 0.0, "beta_deg": 0.0, "gamma_deg": 0.0,
             "sigma": {"alpha_deg": 0.07, "beta_deg": 0.18, "gamma_deg": 0.1}},
            {"event": "e2", "time": "2008-01-02T00:00:00Z", "valid_from": "2008-01-01T12:00:00Z",
             "valid_to": "2008-01-02T12:00:00Z", "alpha_deg": 2.0, "beta_deg": -1.0, "gamma_deg": 4.0,
             "sigma": {"alpha_deg": 0.07, "beta_deg": 0.18, "gamma_deg": 0.1}},
        ]
    return d


def write_fixtures(folder: Path, **kw: Any) -> dict[str, Path]:
    """Write the fixture JSON files into ``folder``; returns their paths by kind."""
    d = fixture_dicts(**kw)
    out = {}
    for k, name in (("ground", "RESULT.json"), ("offsets", "OFFSETS.json"), ("alignment", "ALIGNMENT.json")):
        out[k] = folder / name
        out[k].write_text(json.dumps(d[k], indent=1))
    return out


def calibration(**kw: Any) -> Calibration:
    """The model of the fixture documents (what ``load_calibration`` gives for their files)."""
    d = fixture_dicts(**kw)
    return from_documents(d["ground"], d["offsets"], d["alignment"], "selene-lmag")


def truth(temperature_model: bool = True) -> TelemetryTruth:
    """The parameters the fixture documents were written from (the simulator's truth; ``.model`` applies it)."""
    return true_calibration(temperature_model=temperature_model)


def write_l0_csv_rows(path: Path, rows: list[tuple[Any, ...]], header: str = "time,range,mx,my,mz") -> Path:
    """A hand-written L0 CSV (for bad-sample cases)."""
    path.write_text(header + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")
    return path


def good_rows(n: int = 10, range_index: int = 0, start_s: int = 0) -> list[tuple[Any, ...]]:
    t0 = np.datetime64("2008-01-01T00:00:00", "ns")
    return [(f"{np.datetime_as_string(t0 + np.timedelta64((start_s * 32 + i) * 31_250_000, 'ns'), unit='ns')}Z",
             range_index, 1000 + i, -2000 + i, 3000 - i) for i in range(n)]


#: a field vector well inside a range's dynamic range, and that range
@st.composite
def field_in_range(draw: Any) -> tuple[np.ndarray, int]:
    r = draw(st.integers(0, 3))
    span = [60.0, 240.0, 1000.0, 60000.0][r]
    b = np.array([draw(st.floats(-span, span, allow_nan=False)) for _ in AXES]) / np.sqrt(3)
    return b, r
