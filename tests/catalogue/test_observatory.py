"""Bad inputs of the observatory commands (`observatory absolutes`, ...): contract section 9.

OBS-FORMATS and OBS-ADJUSTED add their cases to ``CASES`` below.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.catalogue.harness import BadInput, run_case

DATA = Path(__file__).resolve().parents[1] / "data" / "observatory" / "usgs-bou"


def _bou(name: str = "BOU20190702.json") -> list:
    return json.loads((DATA / name).read_text())


def _absolutes(edit: Callable[[list], object], extra: tuple[str, ...] = (), raw: str | None = None):
    """A BOU20190702 reading file changed by ``edit`` (or ``raw`` text), reduced by ``observatory absolutes``."""
    def build(tmp: Path):
        p = tmp / "readings.json"
        if raw is not None:
            p.write_text(raw)
        else:
            doc = copy.deepcopy(_bou())
            edit(doc)
            p.write_text(json.dumps(doc))
        out = tmp / "abs.json"
        blv = tmp / "BOU2019.blv"
        return ["observatory", "absolutes", str(p), "--out", str(out), "--ibfv", str(blv), *extra], [out, blv]
    return build


def _drop(types: tuple[str, ...], reading: int = 0):
    def edit(doc: list) -> None:
        doc[reading]["measurements"] = [m for m in doc[reading]["measurements"] if m["measurement_type"] not in types]
    return edit


def _set(reading: int, index: int, **values):
    def edit(doc: list) -> None:
        doc[reading]["measurements"][index].update(values)
    return edit


_MARKS = ("FirstMarkUp", "FirstMarkDown", "SecondMarkUp", "SecondMarkDown")

CASES = [
    BadInput("observatory-absolutes-no-marks", "observatory absolutes", "a DI reading without mark positions",
             _absolutes(_drop(_MARKS, 1)), ("readings.json", "reading 1", "mark positions")),
    BadInput("observatory-absolutes-no-down-mark", "observatory absolutes",
             "a DI reading with mark positions on one face only",
             _absolutes(_drop(("FirstMarkDown", "SecondMarkDown"), 2)), ("reading 2", "FirstMarkDown")),
    BadInput("observatory-absolutes-angle-range", "observatory absolutes", "a DI circle reading above 360 degrees",
             _absolutes(_set(0, 4, angle=369.7)), ("reading 0, measurements[4] (WestDown).angle", "[0, 360]")),
    BadInput("observatory-absolutes-angle-negative", "observatory absolutes", "a negative DI circle reading",
             _absolutes(_set(3, 9, angle=-66.4)), ("reading 3, measurements[9] (NorthUp).angle",)),
    BadInput("observatory-absolutes-missing-ordinate", "observatory absolutes",
             "a DI position without its variometer ordinate z",
             _absolutes(_set(1, 6, z=None)), ("reading 1 (WestUp)", "no z")),
    BadInput("observatory-absolutes-missing-f", "observatory absolutes",
             "an inclination position without the scalar f",
             _absolutes(_set(0, 11, f=None)), ("reading 0 (NorthDown)", "no f")),
    BadInput("observatory-absolutes-missing-position", "observatory absolutes",
             "a DI reading without one of the four inclination positions",
             _absolutes(_drop(("SouthUp",), 2)), ("reading 2", "SouthUp position")),
    BadInput("observatory-absolutes-bad-time", "observatory absolutes", "a malformed DI position time",
             _absolutes(_set(0, 5, time="2019-07-02T16:22:61")), ("(EastDown).time", "ISO 8601")),
    BadInput("observatory-absolutes-time-type", "observatory absolutes", "a DI position time that is a number",
             _absolutes(_set(0, 5, time=1562084520)), ("(EastDown).time", "ISO 8601")),
    BadInput("observatory-absolutes-nan-ordinate", "observatory absolutes", "a NaN variometer ordinate",
             _absolutes(_set(0, 7, h=float("nan"))), ("(EastUp).h", "finite")),
    BadInput("observatory-absolutes-unknown-type", "observatory absolutes", "an unknown DI measurement type",
             _absolutes(_set(0, 4, measurement_type="WestSideways")), ("measurement_type", "WestSideways")),
    BadInput("observatory-absolutes-hemisphere", "observatory absolutes", "a hemisphere other than +1 or -1",
             _absolutes(lambda d: d[0].update(hemisphere=2)), ("reading 0, hemisphere", "1 (north) or -1")),
    BadInput("observatory-absolutes-azimuth", "observatory absolutes", "a mark azimuth that is not a number",
             _absolutes(lambda d: d[0].update(azimuth="199 deg")), ("reading 0, azimuth",)),
    BadInput("observatory-absolutes-residual-large", "observatory absolutes",
             "a fluxgate residual beyond the null method's range",
             _absolutes(_set(0, 8, residual=60000.0)), ("(SouthDown).residual",)),
    BadInput("observatory-absolutes-all-blank", "observatory absolutes",
             "a reading file whose readings have no times or ordinates",
             _absolutes(lambda d: [m.update(time=None, h=None, e=None, z=None, f=None)
                                   for r in d for m in r["measurements"]]), ("only blank readings",)),
    BadInput("observatory-absolutes-empty-list", "observatory absolutes", "an empty list of readings",
             _absolutes(lambda d: d.clear()), ("readings.json", "at least one reading")),
    BadInput("observatory-absolutes-not-json", "observatory absolutes", "a reading file that is not JSON",
             _absolutes(lambda d: None, raw="{measurements: [}"), ("readings.json", "valid JSON")),
    BadInput("observatory-absolutes-ibfv-year", "observatory absolutes", "--ibfv-year without readings in it",
             _absolutes(lambda d: None, extra=("--ibfv-year", "2031")), ("--ibfv-year", "2019")),
]



# ----------------------------------------------------------------------- observatory adjusted fit (OBS-ADJUSTED)

def _adjusted(edit: Callable[[list], object] | None = None, extra: tuple[str, ...] = (), out: str = "adj.json",
              name: str = "BOU20191001.json"):
    """BOU20191001's readings (changed by ``edit``) fitted by ``observatory adjusted fit`` with ``extra`` options."""
    def build(tmp: Path):
        p = tmp / "readings.json"
        doc = _bou(name)
        if edit is not None:
            edit(doc)
        p.write_text(json.dumps(doc))
        target = tmp / out
        return ["observatory", "adjusted", "fit", str(p), "--out", str(target), *extra], [target]
    return build


def _strip_absolutes(doc: list) -> None:
    for r in doc:
        r["absolutes"] = []


def _invalidate(doc: list) -> None:
    for r in doc:
        for a in r["absolutes"]:
            a["valid"] = False


CASES += [
    BadInput("observatory-adjusted-unknown-transform", "observatory adjusted fit", "an unknown --transform",
             _adjusted(extra=("--transform", "rotation-translation-xy+spline")), ("--transform", "'spline'")),
    BadInput("observatory-adjusted-memory-negative", "observatory adjusted fit", "a negative --memory",
             _adjusted(extra=("--memory", "-3")), ("--memory", "positive number of days")),
    BadInput("observatory-adjusted-memory-count", "observatory adjusted fit",
             "more --memory values than stages of --transform",
             _adjusted(extra=("--memory", "100,10,1")), ("--memory", "one per stage")),
    BadInput("observatory-adjusted-interval-zero", "observatory adjusted fit", "an --update-interval of 0 days",
             _adjusted(extra=("--update-interval", "0")), ("--update-interval", "positive number of days")),
    BadInput("observatory-adjusted-bad-start", "observatory adjusted fit", "a --start that is not an ISO 8601 time",
             _adjusted(extra=("--start", "2019-13-01")), ("--start", "ISO 8601")),
    BadInput("observatory-adjusted-start-after-end", "observatory adjusted fit", "a --start after the --end",
             _adjusted(extra=("--start", "2020-01-31", "--end", "2019-11-01")), ("start before the end",)),
    BadInput("observatory-adjusted-no-absolutes", "observatory adjusted fit",
             "readings without absolutes (not reduced yet)",
             _adjusted(_strip_absolutes), ("readings.json", "at least one valid reading", "observatory absolutes")),
    BadInput("observatory-adjusted-partial-absolutes", "observatory adjusted fit",
             "a reading with D and H absolutes but no Z",
             _adjusted(lambda d: d[3].update(absolutes=d[3]["absolutes"][:2])),
             ("reading 3, absolutes", "none for Z")),
    BadInput("observatory-adjusted-all-invalid", "observatory adjusted fit", "readings all flagged invalid",
             _adjusted(_invalidate), ("at least one valid reading", "none of 84")),
    BadInput("observatory-adjusted-no-matrix", "observatory adjusted fit",
             "a causal schedule that ends before the first reading",
             _adjusted(extra=("--start", "2019-01-01", "--end", "2019-02-01")),
             ("readings.json", "determine at least one matrix", "--acausal")),
    BadInput("observatory-adjusted-out-suffix", "observatory adjusted fit", "an --out that is not .json",
             _adjusted(out="adj.txt"), ("--out", ".json")),
    BadInput("observatory-adjusted-blocks-one", "observatory adjusted fit", "--blocks 1 (a spread needs two)",
             _adjusted(extra=("--blocks", "1")), ("--blocks", ">= 2")),
    BadInput("observatory-adjusted-tolerance", "observatory adjusted fit", "a --tolerance-nT of 0",
             _adjusted(extra=("--tolerance-nT", "0")), ("--tolerance-nT", "positive")),
    BadInput("observatory-adjusted-absolute-nan", "observatory adjusted fit", "an H absolute that is NaN",
             _adjusted(lambda d: d[5]["absolutes"][1].update(absolute=float("nan"))),
             ("reading 5, absolutes[1] (H).absolute", "finite")),
]


# --------------------------------------------- IAGA-2002 / ImagCDF and apply --calibration ADJUSTED (OBS-FORMATS)

def _apply_adjusted(old: str = "", new: str = "", state: str = "adjbou_state_HE_.json", out: str = "adj.min",
                    state_text: str | None = None, command: tuple[str, ...] = ("apply",)):
    """BOU202005vmin.min with ``old`` replaced by ``new`` (once), adjusted with a USGS state (or ``state_text``)."""
    def build(tmp: Path):
        text = (DATA / "BOU202005vmin.min").read_text()
        assert old in text
        p = tmp / "vario.min"
        p.write_text(text.replace(old, new, 1))
        s = tmp / "state.json"
        s.write_text(state_text if state_text is not None else (DATA / state).read_text())
        target = tmp / out
        if command == ("apply",):
            return ["apply", str(p), "--calibration", str(s), "--out", str(target)], [target]
        return [*command, str(p), "--out", str(target)], [target]
    return build


CASES += [
    BadInput("observatory-iaga-reported-lies", "apply", "an IAGA-2002 'Reported' that is not the column line",
             _apply_adjusted(" Reported               HENULNUL", " Reported               HEZF    "),
             ("vario.min: line 8, 'Reported'", "(HENULNUL)", "'HEZF'")),
    BadInput("observatory-iaga-row-fields", "apply", "an IAGA-2002 data row with a column fewer",
             _apply_adjusted("141     20799.43    -81.22  99999.00  99999.00", "141     20799.43    -81.22  99999.00"),
             ("vario.min: line 25", "7 fields", "found 6 fields")),
    BadInput("observatory-iaga-bad-date", "apply", "an IAGA-2002 row dated 30 February",
             _apply_adjusted("2020-05-20 16:18", "2020-02-30 16:18"), ("line 26, column 'DATE'", "'2020-02-30'")),
    BadInput("observatory-iaga-bad-doy", "apply", "an IAGA-2002 day of year that is not the date's",
             _apply_adjusted("2020-05-20 16:18:00.000 141", "2020-05-20 16:18:00.000 142"),
             ("line 26, column 'DOY'", "(141)", "'142'")),
    BadInput("observatory-iaga-not-a-number", "apply", "an IAGA-2002 value that is not a number",
             _apply_adjusted("20799.30", "20799,30"), ("line 26, column 'BOUH'", "decimal number")),
    BadInput("observatory-iaga-column-name", "apply", "an IAGA-2002 column not named IAGA code + element",
             _apply_adjusted("BOUE      BOUNUL", "WICE      BOUNUL"), ("line 22, column 'WICE'", "IAGA code 'BOU'")),
    BadInput("observatory-apply-needs-hez", "apply", "a HEZ adjusted matrix for variometer data without Z",
             _apply_adjusted(state="adjbou_state_.json"), ("vario.min", "variometer elements H, E, Z")),
    BadInput("observatory-apply-not-affine", "apply", "an adjusted matrix whose last row is not [0, 0, 0, 1]",
             _apply_adjusted(state_text=json.dumps({"matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0],
                                                               [0, 0, 0, 2]], "pier_correction": 0})),
             ("state.json: key 'matrix'", "last row [0, 0, 0, 1]")),
    BadInput("observatory-apply-legacy-incomplete", "apply", "a legacy USGS state without M33",
             _apply_adjusted(state_text=json.dumps({"PC": -22, "M11": -1, "M12": 0, "M13": 0, "M21": 0, "M22": -1,
                                                    "M23": 0, "M31": 0, "M32": 0})),
             ("state.json: key 'M33'", "every M11 .. M33")),
    BadInput("observatory-apply-out-suffix", "apply", "an adjusted-data --out that names no INTERMAGNET format",
             _apply_adjusted(out="adj.csv"), ("--out", ".min or .sec (IAGA-2002) or .cdf (ImagCDF)")),
    BadInput("observatory-apply-no-calibration", "apply", "observatory data given telemetry calibrations",
             _apply_adjusted(command=("apply", "--ground", "RESULT.json", "--offsets", "OFFSETS.json")),
             ("vario.min", "--calibration ADJUSTED.json", "--ground --offsets")),
    BadInput("observatory-scalar-fit-no-f", "scalar fit",
             "IAGA-2002 variometer data without Z for a scalar calibration",
             _apply_adjusted(command=("scalar", "fit"), out="scalar.json"), ("vario.min", "components X, Y, Z")),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: BadInput, tmp_path: Path) -> None:
    run_case(case, tmp_path)
