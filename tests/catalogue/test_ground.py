"""Bad ground campaigns (CONTRACT §1): each gives one clear stderr line, exit 2 and no RESULT.json."""

from __future__ import annotations

import functools
from pathlib import Path

import pytest

from tests.catalogue.harness import BadInput, run_case

GOOD_SETUPS = {"1": "[[0, 0, -1], [0, 1, 0], [1, 0, 0]]", "2": "[[0, 0, -1], [-1, 0, 0], [0, 1, 0]]",
               "3": "[[0, 1, 0], [-1, 0, 0], [0, 0, 1]]"}


@functools.lru_cache(maxsize=1)
def _csv_text() -> str:
    from fluxcal.simulate.ground import simulate_ground

    sim = simulate_ground(seed=5, ranges=[1], samples_per_level=3)
    t = sim.table
    lines = ["setup,range,coil_axis,applied_nT,mx,my,mz"]
    for i in range(len(t["mx"])):
        lines.append(f"{t['setup'][i]},{t['range'][i]},{t['coil_axis'][i]},{t['applied_nT'][i]:g},"
                     f"{t['mx'][i]},{t['my'][i]},{t['mz'][i]}")
    return "\n".join(lines) + "\n"


def _write(tmp: Path, setups: dict[str, str] | None = None, csv: str | None = None, instrument: str = "selene-lmag",
           data: str = "alignment.csv") -> tuple[list[str], list[Path]]:
    s = GOOD_SETUPS if setups is None else setups
    body = [f'instrument = "{instrument}"', f'data = "{data}"', "[setups]"] + [f'"{k}" = {v}' for k, v in s.items()]
    (tmp / "CAMPAIGN.toml").write_text("\n".join(body) + "\n")
    (tmp / "alignment.csv").write_text(_csv_text() if csv is None else csv)
    out = tmp / "RESULT.json"
    return ["ground", "fit", str(tmp / "CAMPAIGN.toml"), "--out", str(out)], [out]


def _rows(edit) -> str:
    lines = _csv_text().splitlines()
    return "\n".join([lines[0]] + [x for x in (edit(ln) for ln in lines[1:]) if x is not None]) + "\n"


def _first_row(edit) -> str:
    lines = _csv_text().splitlines()
    return "\n".join([lines[0], edit(lines[1]), *lines[2:]]) + "\n"


def _cols(line: str) -> list[str]:
    return line.split(",")


CASES = [
    BadInput("unknown-setup", "ground fit", "a row names a setup that [setups] does not define",
             lambda t: _write(t, csv=_first_row(lambda ln: "9" + ln[1:])), ("alignment.csv", "line 2", "setup")),
    BadInput("k-not-permutation", "ground fit", "a setup's K is neither a signed permutation nor a rotation",
             lambda t: _write(t, setups={**GOOD_SETUPS, "2": "[[1, 1, 0], [0, 1, 0], [0, 0, 1]]"}),
             ("CAMPAIGN.toml", "setups.2", "signed permutation")),
    BadInput("k-improper", "ground fit", "a setup's K is a reflection (det -1)",
             lambda t: _write(t, setups={**GOOD_SETUPS, "3": "[[0, 1, 0], [1, 0, 0], [0, 0, 1]]"}),
             ("setups.3", "det")),
    BadInput("k-shape", "ground fit", "a setup's K is not 3x3",
             lambda t: _write(t, setups={**GOOD_SETUPS, "1": "[[0, 0, -1], [0, 1, 0]]"}), ("setups.1", "3x3")),
    BadInput("missing-coil-axis", "ground fit", "a setup has no runs along coil axis z",
             lambda t: _write(t, csv=_rows(lambda ln: None if ln.startswith("2,1,z,") else ln)),
             ("setup '2'", "coil axes", "only x, y")),
    BadInput("too-few-levels", "ground fit", "a run has only two distinct field levels",
             lambda t: _write(t, csv=_rows(lambda ln: None if (ln.startswith("1,1,x,") and _cols(ln)[3] not in
                                                               ("0", "80")) else ln)),
             ("coil axis 'x'", "at least 3", "2 (0, 80)")),
    BadInput("saturated", "ground fit", "a reading sits at the ADC limit 32767 (saturated)",
             lambda t: _write(t, csv=_first_row(lambda ln: ",".join([*_cols(ln)[:4], "32767", *_cols(ln)[5:]]))),
             ("line 2", "'mx'", "unsaturated", "32767")),
    BadInput("digit-out-of-range", "ground fit", "a reading is outside the 16-bit range",
             lambda t: _write(t, csv=_first_row(lambda ln: ",".join([*_cols(ln)[:5], "40000", *_cols(ln)[6:]]))),
             ("line 2", "'my'", "-32768")),
    BadInput("non-integer-digits", "ground fit", "a reading is not an integer",
             lambda t: _write(t, csv=_first_row(lambda ln: ",".join([*_cols(ln)[:6], "12.5"]))),
             ("line 2", "'mz'", "integer")),
    BadInput("missing-column", "ground fit", "the CSV lacks the mz column",
             lambda t: _write(t, csv="\n".join(",".join(_cols(ln)[:6]) for ln in _csv_text().splitlines()) + "\n"),
             ("alignment.csv", "'mz'")),
    BadInput("bad-coil-axis", "ground fit", "coil_axis is not x, y or z",
             lambda t: _write(t, csv=_first_row(lambda ln: ",".join([*_cols(ln)[:2], "w", *_cols(ln)[3:]]))),
             ("line 2", "coil_axis", "'w'")),
    BadInput("unknown-range", "ground fit", "a row names a range the instrument does not have",
             lambda t: _write(t, csv=_first_row(lambda ln: ",".join([*_cols(ln)[:1], "7", *_cols(ln)[2:]]))),
             ("line 2", "'range'", "7")),
    BadInput("unknown-instrument", "ground fit", "the instrument is neither a built-in profile nor a file",
             lambda t: _write(t, instrument="no-such-magnetometer"),
             ("CAMPAIGN.toml", "'instrument'", "no-such-magnetometer")),
    BadInput("missing-data-file", "ground fit", "the data file named in the campaign does not exist",
             lambda t: _write(t, data="nothere.csv"), ("CAMPAIGN.toml", "'data'", "nothere.csv")),
    BadInput("two-setups", "ground fit", "two setups cannot determine every parameter (identifiability)",
             lambda t: _write(t, setups={k: v for k, v in GOOD_SETUPS.items() if k != "3"},
                              csv=_rows(lambda ln: None if ln.startswith("3,") else ln)),
             ("range 1", "14 of the 15", "undetermined combination", "theta_y")),
    BadInput("one-setup", "ground fit", "one setup cannot determine every parameter (identifiability)",
             lambda t: _write(t, setups={"1": GOOD_SETUPS["1"]},
                              csv=_rows(lambda ln: ln if ln.startswith("1,") else None)),
             ("9 of the 15", "undetermined combinations", "phi_x")),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_ground_campaign(case: BadInput, tmp_path: Path) -> None:
    run_case(case, tmp_path)
