"""Bad inputs of the coil commands (`coil field`, `coil fit`, `coil truncation`, `simulate coilmap`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.catalogue.harness import BadInput, run_case

GOOD_MODEL = """reference_radius_m = 2.1
current_A = 2.0
coefficients = [
  [1, 0, 223.0395, 0.0],
  [1, 1, -155.1038, -0.3778],
]
"""

MAP_TOML = """data = "map.csv"
reference_radius_m = 2.1
[magnetometers]
1 = [1.2, 0.0, 0.0]
2 = [0.0, 1.6, 0.5]
"""


def _map_rows(currents=(2.0, -2.0), angles=(0.0, 90.0, 180.0, 270.0)) -> list[str]:
    rows = []
    for a in angles:
        for i in currents:
            for m in ("1", "2"):
                rows.append(f"{m},{a},{i},{10.0 * i:.3f},{-3.0 * i + a / 100:.3f},{5.0 * i:.3f}")
    return rows


def _model_case(text: str, extra: tuple[str, ...] = ()):
    def build(tmp: Path):
        p = tmp / "model.toml"
        p.write_text(text)
        out = tmp / "field.json"
        return ["coil", "field", str(p), "--at", "11.724,0,0", "--out", str(out), *extra], [out]
    return build


def _fit_case(map_text: str = MAP_TOML, rows=None, header: str = "magnetometer,turntable_deg,current_A,bx,by,bz",
              degree: str = "1", out_name: str = "fit.toml"):
    def build(tmp: Path):
        (tmp / "map.toml").write_text(map_text)
        body = _map_rows() if rows is None else rows
        (tmp / "map.csv").write_text(header + "\n" + "\n".join(body) + "\n")
        out = tmp / out_name
        return ["coil", "fit", str(tmp / "map.toml"), "--degree", degree, "--out", str(out)], [out]
    return build


def _undetermined(tmp: Path):
    from fluxcal.simulate.coilmap import simulate_coil_map

    sim = simulate_coil_map("selene-samc-a", seed=7, angles_deg=[0.0, 180.0],
                            positions={"1": [1.2, 0, 0], "2": [1.6, 0, 0], "3": [2.0, 0, 0], "4": [3.0, 0, 0]})
    files = sim.write(tmp / "m")
    out = tmp / "fit.toml"
    return ["coil", "fit", str(files["map"]), "--degree", "2", "--out", str(out)], [out]


def _field_case(*args: str):
    def build(tmp: Path):
        out = tmp / "field.json"
        return ["coil", "field", *args, "--out", str(out)], [out]
    return build


CASES = [
    BadInput("model-missing-radius", "coil field", "coil model file without reference_radius_m",
             _model_case(GOOD_MODEL.replace("reference_radius_m = 2.1\n", "")), ("model.toml", "reference_radius_m")),
    BadInput("model-missing-coefficients", "coil field", "coil model file without coefficients",
             _model_case("reference_radius_m = 2.1\ncurrent_A = 2.0\n"), ("model.toml", "coefficients")),
    BadInput("model-m-greater-n", "coil field", "coil model row with m > n",
             _model_case(GOOD_MODEL.replace("[1, 1, -155.1038", "[1, 2, -155.1038")), ("model.toml", "row 2", "m = 2")),
    BadInput("model-nonnumeric", "coil field", "coil model row with a non-numeric coefficient",
             _model_case(GOOD_MODEL.replace("223.0395", '"223.0395"')), ("model.toml", "row 1", "a number for g")),
    BadInput("model-short-row", "coil field", "coil model row with three entries instead of [n, m, g, h]",
             _model_case(GOOD_MODEL.replace("[1, 0, 223.0395, 0.0]", "[1, 0, 223.0395]")), ("row 1", "[n, m, g, h]")),
    BadInput("model-degree-zero", "coil field", "coil model row with degree n = 0",
             _model_case(GOOD_MODEL.replace("[1, 0, 223.0395", "[0, 0, 223.0395")), ("row 1", "n >= 1")),
    BadInput("model-duplicate", "coil field", "coil model with the same (n, m) twice",
             _model_case(GOOD_MODEL.replace("[1, 1, -155.1038, -0.3778]", "[1, 0, -155.1038, 0.0]")),
             ("row 2", "each (n, m) once")),
    BadInput("model-h-for-m0", "coil field", "coil model with a non-zero h for m = 0",
             _model_case(GOOD_MODEL.replace("[1, 0, 223.0395, 0.0]", "[1, 0, 223.0395, 1.5]")), ("row 1", "h = 0")),
    BadInput("model-zero-current", "coil field", "coil model with current_A = 0",
             _model_case(GOOD_MODEL.replace("current_A = 2.0", "current_A = 0.0")), ("current_A",)),
    BadInput("model-negative-radius", "coil field", "coil model with a negative reference radius",
             _model_case(GOOD_MODEL.replace("reference_radius_m = 2.1", "reference_radius_m = -2.1")),
             ("reference_radius_m", "positive")),
    BadInput("model-sigma-mismatch", "coil field", "coefficients_sigma without a row for every coefficient",
             _model_case(GOOD_MODEL + "coefficients_sigma = [[1, 0, 0.1, 0.0]]\n"),
             ("coefficients_sigma", "(1, 1)")),
    BadInput("field-at-origin", "coil field", "coil field evaluated at the coil centre (origin)",
             _field_case("selene-samc-a", "--at", "0,0,0"), ("--at", "origin")),
    BadInput("field-bad-point", "coil field", "coil field --at with two coordinates",
             _field_case("selene-samc-a", "--at", "1,2"), ("--at", "3 comma-separated")),
    BadInput("field-unknown-model", "coil field", "coil field with an unknown built-in model name",
             _field_case("selene-samc-z", "--at", "1,2,3"), ("selene-samc-a", "selene-samc-z")),
    BadInput("fit-magnetometer-at-origin", "coil fit", "map with a magnetometer at the coil centre",
             _fit_case(MAP_TOML.replace("2 = [0.0, 1.6, 0.5]", "2 = [0.0, 0.0, 0.0]")),
             ("map.toml", "magnetometers.2", "origin")),
    BadInput("fit-too-few-data", "coil fit", "map with fewer independent data than coefficients",
             _fit_case(degree="5"), ("map.toml", "at least 35 independent data", "24 from 16")),
    BadInput("fit-missing-column", "coil fit", "map CSV without the current_A column",
             _fit_case(header="magnetometer,turntable_deg,current,bx,by,bz"), ("map.csv", "current_A")),
    BadInput("fit-nonnumeric-reading", "coil fit", "map CSV with a non-numeric reading",
             _fit_case(rows=[*_map_rows()[:-1], "2,270.0,-2.0,abc,1.0,1.0"]), ("map.csv", "line 17", "'bx'")),
    BadInput("fit-unknown-magnetometer", "coil fit", "map CSV naming a magnetometer not in MAP.toml",
             _fit_case(rows=[*_map_rows(), "7,0.0,2.0,1.0,1.0,1.0"]), ("map.csv", "line 18", "'7'")),
    BadInput("fit-single-current", "coil fit", "map where a magnetometer and angle has only one current",
             _fit_case(rows=_map_rows(currents=(2.0,))), ("only current 2 A", "+2 A and -2 A")),
    BadInput("fit-missing-data-key", "coil fit", "map TOML without the data key",
             _fit_case(map_text=MAP_TOML.replace('data = "map.csv"\n', "")), ("map.toml", "'data'")),
    BadInput("fit-bad-position", "coil fit", "map TOML with a two-component magnetometer position",
             _fit_case(map_text=MAP_TOML.replace("1 = [1.2, 0.0, 0.0]", "1 = [1.2, 0.0]")),
             ("magnetometers.1", "[x, y, z]")),
    BadInput("fit-undetermined", "coil fit", "map whose positions and angles cannot determine every coefficient",
             _undetermined, ("map.toml", "undetermined combinations", "g_2_0 +0.577·g_2_2", "1·h_2_1")),
    BadInput("fit-infinite-current", "coil fit", "map CSV with an infinite current",
             _fit_case(rows=[*_map_rows()[:-1], "2,270.0,inf,1.0,1.0,1.0"]), ("map.csv", "line 17", "'current_A'")),
    BadInput("fit-degree-zero", "coil fit", "coil fit with --degree 0", _fit_case(degree="0"), ("--degree",)),
    BadInput("fit-out-not-toml", "coil fit", "coil fit --out without a .toml suffix",
             _fit_case(out_name="fit.json"), ("--out", ".toml")),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case, tmp_path):
    run_case(case, tmp_path)
