"""Bad zero-offset inputs (CONTRACT §2, `offset fit`; `offset temperature`): each gives one clear
stderr line, exit 2 and no output file."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import pytest

from tests.catalogue.harness import BadInput, run_case

FLIPS = {"s1_0": "[[1, 0, 0], [0, 1, 0], [0, 0, 1]]", "s1_180": "[[1, 0, 0], [0, -1, 0], [0, 0, -1]]",
         "s2_0": "[[0, 1, 0], [-1, 0, 0], [0, 0, 1]]", "s2_180": "[[0, 1, 0], [1, 0, 0], [0, 0, -1]]"}


@functools.lru_cache(maxsize=1)
def _csv_text() -> str:
    import numpy as np

    from fluxcal.simulate.shield import simulate_shield

    ors = {k: np.array(json.loads(v), dtype=float) for k, v in FLIPS.items()}
    data, _ = simulate_shield(ranges=(0,), orientations=ors, temperatures_C=(-30.0, 0.0, 30.0),
                              samples_per_block=3, seed=9)
    lines = ["orientation,range,temperature_C,mx,my,mz"]
    for o, r, t, m in zip(data.orientation, data.range, data.temperature_C, data.digits):
        lines.append(f"{o},{r},{t:.3f},{int(m[0])},{int(m[1])},{int(m[2])}")
    return "\n".join(lines) + "\n"


def _rows(edit) -> str:
    lines = _csv_text().splitlines()
    return "\n".join([lines[0]] + [x for x in (edit(ln) for ln in lines[1:]) if x is not None]) + "\n"


def _first_row(edit) -> str:
    lines = _csv_text().splitlines()
    return "\n".join([lines[0], edit(lines[1]), *lines[2:]]) + "\n"


def _col(line: str, i: int, value: str) -> str:
    c = line.split(",")
    c[i] = value
    return ",".join(c)


def _write(tmp: Path, ors: dict[str, str] | None = None, csv: str | None = None, extra: list[str] | None = None,
           header: str | None = None, toml: str | None = None) -> tuple[list[str], list[Path]]:
    o = FLIPS if ors is None else ors
    body = header if header is not None else 'instrument = "selene-lmag"\ndata = "offset.csv"\n'
    body += "[orientations]\n" + "".join(f'"{k}" = {v}\n' for k, v in o.items())
    (tmp / "CAMPAIGN.toml").write_text(body if toml is None else toml)
    (tmp / "offset.csv").write_text(_csv_text() if csv is None else csv)
    out = tmp / "OFFSETS.json"
    return ["offset", "fit", str(tmp / "CAMPAIGN.toml"), "--out", str(out), *(extra or [])], [out]


def _ground(tmp: Path, doc: object, raw: str | None = None) -> tuple[list[str], list[Path]]:
    g = tmp / "RESULT.json"
    g.write_text(raw if raw is not None else json.dumps(doc))
    return _write(tmp, extra=["--ground", str(g)])


_ANGLES = {"phi_x": 0.328, "phi_y": -0.035, "phi_z": -0.377, "theta_x": 0.481, "theta_y": 0.324, "theta_z": -0.041}


def _sweep(tmp: Path, reference: float = 14.7, setup: str | None = None) -> tuple[list[str], list[Path]]:
    import numpy as np

    from fluxcal.simulate.shield import simulate_sensitivity, write_sweep_campaign

    data, _ = simulate_sensitivity(samples_per_block=4, seed=3, setup=None if setup is None else np.eye(3))
    toml = write_sweep_campaign(tmp / "sw", data)
    text = toml.read_text().replace("reference_C = 14.7", f"reference_C = {reference}")
    toml.write_text(text)
    out = tmp / "SENS.json"
    return ["offset", "temperature", str(toml), "--out", str(out)], [out]


CASES = [
    BadInput("one-orientation", "offset fit", "a single orientation cannot separate offset from residual field",
             lambda t: _write(t, ors={"s1_0": FLIPS["s1_0"]},
                              csv=_rows(lambda ln: ln if ln.startswith("s1_0,") else None)),
             ("CAMPAIGN.toml", "range 0", "cannot separate", "offset_x_nT - residual_x_nT")),
    BadInput("no-z-flip", "offset fit", "orientations that never reverse one sensor axis",
             lambda t: _write(t, csv=_rows(lambda ln: ln if ln.startswith(("s1_0,", "s2_0,")) else None)),
             ("cannot separate", "offset_z_nT - residual_z_nT")),
    BadInput("one-temperature", "offset fit", "all readings at one temperature (slope not separable from offset)",
             lambda t: _write(t, csv=_rows(lambda ln: _col(ln, 2, "20.0"))),
             ("cannot separate the offsets from their temperature slopes", "--no-temperature-fit")),
    BadInput("no-temperature-column", "offset fit", "offset.csv lacks the temperature_C column",
             lambda t: _write(t, csv=_rows(lambda ln: ln).replace("temperature_C", "temp")),
             ("offset.csv", "temperature_C")),
    BadInput("empty-temperature", "offset fit", "a reading without a temperature",
             lambda t: _write(t, csv=_first_row(lambda ln: _col(ln, 2, ""))),
             ("offset.csv", "line 2", "temperature_C", "a number")),
    BadInput("nan-temperature", "offset fit", "a NaN temperature",
             lambda t: _write(t, csv=_first_row(lambda ln: _col(ln, 2, "nan"))),
             ("line 2", "temperature_C", "finite")),
    BadInput("nan-reading", "offset fit", "a NaN reading in an offset.csv digit column",
             lambda t: _write(t, csv=_first_row(lambda ln: _col(ln, 4, "NaN"))),
             ("line 2", "my", "finite")),
    BadInput("reading-out-of-adc", "offset fit", "a shield reading outside the 16-bit ADC range",
             lambda t: _write(t, csv=_first_row(lambda ln: _col(ln, 5, "40000"))),
             ("line 2", "mz", "32767")),
    BadInput("unknown-orientation", "offset fit", "a row names an orientation that [orientations] does not define",
             lambda t: _write(t, csv=_first_row(lambda ln: _col(ln, 0, "s3_90"))),
             ("offset.csv", "line 2", "orientation", "s3_90")),
    BadInput("unknown-range", "offset fit", "a row names a range the instrument does not have",
             lambda t: _write(t, csv=_first_row(lambda ln: _col(ln, 1, "7"))),
             ("line 2", "range", "'7'")),
    BadInput("orientation-not-rotation", "offset fit", "an orientation matrix that is not a rotation",
             lambda t: _write(t, ors={**FLIPS, "s2_0": "[[0, 2, 0], [-1, 0, 0], [0, 0, 1]]"}),
             ("CAMPAIGN.toml", "orientation 's2_0'", "rotation matrix")),
    BadInput("orientation-improper", "offset fit", "an orientation matrix that is a reflection (det -1)",
             lambda t: _write(t, ors={**FLIPS, "s2_180": "[[0, 1, 0], [1, 0, 0], [0, 0, 1]]"}),
             ("orientation 's2_180'", "determinant")),
    BadInput("orientation-not-3x3", "offset fit", "an orientation that is not a 3x3 matrix",
             lambda t: _write(t, ors={**FLIPS, "s1_0": "[[1, 0], [0, 1]]"}),
             ("orientation 's1_0'", "3x3")),
    BadInput("no-orientations-table", "offset fit", "CAMPAIGN.toml without an [orientations] table",
             lambda t: _write(t, toml='instrument = "selene-lmag"\ndata = "offset.csv"\n'),
             ("CAMPAIGN.toml", "orientations", "missing")),
    BadInput("ground-lacks-range", "offset fit", "--ground RESULT.json without the data's range",
             lambda t: _ground(t, {"ranges": {"1": {"sensitivity_nT_per_digit": {"x": 0.00917, "y": 0.00932,
                                                                                 "z": 0.00914}}},
                                   "average": {"sensor_angles_deg": _ANGLES}}),
             ("RESULT.json", "ranges.0", "missing")),
    BadInput("ground-bad-sensitivity", "offset fit", "--ground RESULT.json with a non-positive sensitivity",
             lambda t: _ground(t, {"ranges": {"0": {"sensitivity_nT_per_digit": {"x": 0.00229, "y": -1, "z": 1}}},
                                   "average": {"sensor_angles_deg": _ANGLES}}),
             ("RESULT.json", "sensitivity_nT_per_digit.y", "positive")),
    BadInput("ground-not-json", "offset fit", "--ground file that is not JSON",
             lambda t: _ground(t, None, raw="{not json"), ("RESULT.json", "valid JSON")),
    BadInput("sweep-no-reference-step", "offset temperature", "a sensitivity sweep without a step at reference_C",
             lambda t: _sweep(t, reference=17.0), ("sweep.csv", "reference 17")),
    BadInput("sweep-not-oblique", "offset temperature", "a sensitivity sweep whose field misses a sensor axis",
             lambda t: _sweep(t, setup="identity"), ("sweep.csv", "axis", "oblique")),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case, tmp_path):
    run_case(case, tmp_path)
