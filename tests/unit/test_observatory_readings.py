"""The DI-flux reading model and parser (issue 23): USGS's BOU files and the one-line refusals."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from fluxcal.errors import InputError
from fluxcal.observatory.readings import (
    DECLINATION_TYPES,
    INCLINATION_TYPES,
    MARK_TYPES,
    parse_readings,
    read_readings,
    reading_to_dict,
)

DATA = Path(__file__).resolve().parents[1] / "data" / "observatory" / "usgs-bou"


def _doc(name: str = "BOU20190702.json") -> list:
    return json.loads((DATA / name).read_text())


def test_reads_both_bou_files_in_full():
    one = read_readings(DATA / "BOU20190702.json")
    many = read_readings(DATA / "BOU20191001.json")
    assert len(one) == 4 and len(many) == 84
    r = one[0]
    assert r.azimuth == pytest.approx(199.1383) and r.hemisphere == 1 and r.pier_correction == -22.0
    assert {m.measurement_type for m in r.measurements} == set(MARK_TYPES + DECLINATION_TYPES + INCLINATION_TYPES)
    wd = r.of_type("WestDown")[0]
    assert wd.has_ordinates and wd.h == pytest.approx(20819.185) and wd.time.isoformat() == "2019-07-02T16:20:46+00:00"
    assert r.absolute("H").baseline == pytest.approx(-76.9417676) and r.absolute("H").valid is False
    # USGS keeps forms saved without times or ordinates: they parse, and say they are blank.
    assert [i for i, x in enumerate(many) if x.is_blank] == [41, 42, 43, 74]


def test_single_object_and_round_trip():
    doc = _doc()[0]
    (r,) = parse_readings(doc, "x.json")
    again = parse_readings(json.loads(json.dumps(reading_to_dict(r))), "y.json")[0]
    assert again == r


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda d: d[1]["measurements"][4].update(angle=361.0), "reading 1, measurements[4] (WestDown).angle"),
        (lambda d: d[0]["measurements"][4].update(time="2019-07-02 25:99"), "(WestDown).time: expected an ISO 8601"),
        (lambda d: d[0]["measurements"][5].update(h="20818"), "(EastDown).h: expected a variometer ordinate"),
        (lambda d: d[0]["measurements"][5].update(measurement_type="EastSideways"), "measurement_type"),
        (lambda d: d[2].update(hemisphere=0), "reading 2, hemisphere: expected 1 (north) or -1 (south)"),
        (lambda d: d[0].update(azimuth=float("nan")), "azimuth: expected a finite"),
        (lambda d: d[0].pop("measurements"), "reading 0, measurements: expected a list"),
        (lambda d: d.clear(), "expected at least one reading"),
    ],
)
def test_bad_input_is_one_line_naming_the_field(edit, needle):
    doc = copy.deepcopy(_doc())
    edit(doc)
    with pytest.raises(InputError) as exc:
        parse_readings(doc, "BOU.json")
    msg = str(exc.value)
    assert msg.startswith("BOU.json") and needle in msg and "\n" not in msg
