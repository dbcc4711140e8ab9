"""Bad-input catalogue of the layered calibration store (`fluxcal store import|show|export`, `apply --store`).

Each case: exit 2, one stderr line, no traceback, no output left, inputs unchanged (tests/catalogue/harness.py).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from tests.catalogue._fixtures import inputs
from tests.catalogue.harness import BadInput, run_case, run_cli

SCALAR = {"instrument": "selene-lmag",
          "parameters": {"scale_x": 1.0, "scale_y": 1.0, "scale_z": 1.0, "offset_x_nT": 0.0, "offset_y_nT": 0.0,
                         "offset_z_nT": 0.0, "nonorth_xy_deg": 0.0, "nonorth_xz_deg": 0.0, "nonorth_yz_deg": 0.0}}


def _write(tmp: Path, name: str, data: object) -> Path:
    p = tmp / name
    p.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return p


def _import(db: Path, *opts: object) -> list[str]:
    return ["store", "import", "--db", str(db), *[str(o) for o in opts]]


def _nothing(tmp: Path):
    db = tmp / "s.sqlite"
    return _import(db), [db]


def _empty_offsets(tmp: Path):
    db = tmp / "s.sqlite"
    return _import(db, "--offsets", _write(tmp, "OFFSETS.json", ""), "--instrument", "selene-lmag"), [db]


def _fifo_offsets(tmp: Path):
    db = tmp / "s.sqlite"
    fifo = tmp / "pipe.json"
    os.mkfifo(fifo)
    return _import(db, "--offsets", fifo, "--instrument", "selene-lmag"), [db]


def _calibration_with_ground(tmp: Path):
    f = inputs(tmp)
    db = tmp / "s.sqlite"
    return _import(db, "--calibration", f["ground"], "--ground", f["ground"]), [db]


def _calibration_not_cal(tmp: Path):
    f = inputs(tmp)
    db = tmp / "s.sqlite"
    return _import(db, "--calibration", f["offsets"]), [db]


def _unknown_range(tmp: Path):
    f = inputs(tmp)
    o = json.loads(f["offsets"].read_text())
    o["ranges"] = {"7": o["ranges"]["0"]}
    db = tmp / "s.sqlite"
    return _import(db, "--offsets", _write(tmp, "O7.json", o)), [db]


def _scalar_degenerate(tmp: Path):
    s = json.loads(json.dumps(SCALAR))
    s["parameters"].update(nonorth_xz_deg=60.0, nonorth_yz_deg=60.0)
    db = tmp / "s.sqlite"
    return _import(db, "--scalar", _write(tmp, "SCALAR.json", s)), [db]


def _scalar_no_instrument(tmp: Path):
    s = {k: v for k, v in SCALAR.items() if k != "instrument"}
    db = tmp / "s.sqlite"
    return _import(db, "--scalar", _write(tmp, "SCALAR.json", s)), [db]


def _scalar_zero_scale(tmp: Path):
    s = json.loads(json.dumps(SCALAR))
    s["parameters"]["scale_y"] = 0.0
    db = tmp / "s.sqlite"
    return _import(db, "--scalar", _write(tmp, "SCALAR.json", s)), [db]


def _offsets_only_valid_backwards(tmp: Path):
    f = inputs(tmp)
    return _import(f["db"], "--offsets", f["offsets"], "--valid-from", "2008-01-02T00:00:00Z", "--valid-to",
                   "2008-01-01T00:00:00Z"), []


def _apply_offsets_only_store(tmp: Path):
    f = inputs(tmp)
    db = tmp / "only.sqlite"
    assert run_cli(_import(db, "--offsets", f["offsets"])).code == 0
    out = tmp / "l1.cdf"
    return ["apply", str(f["l0"]), "--store", str(db), "--out", str(out)], [out]


def _apply_partial_over_general(tmp: Path):
    from fluxcal.calibration.model import Calibration

    f = inputs(tmp)
    cal = tmp / "CAL.json"
    Calibration.from_results(f["ground"], f["offsets"], f["alignment"]).to_json(cal)
    db = tmp / "g.sqlite"
    assert run_cli(_import(db, "--calibration", cal)).code == 0
    assert run_cli(_import(db, "--offsets", f["offsets"])).code == 0
    out = tmp / "l1.cdf"
    return ["apply", str(f["l0"]), "--store", str(db), "--out", str(out)], [out]


def _damaged(tmp: Path):
    f = inputs(tmp)
    data = bytearray(f["db"].read_bytes())
    data[100:4096] = b"\xa5" * (4096 - 100)  # the header survives, the schema page does not
    bad = tmp / "damaged.sqlite"
    bad.write_bytes(bytes(data))
    return ["store", "show", "1", "--db", str(bad)], []


def _export_blocked(tmp: Path):
    f = inputs(tmp)
    out = tmp / "exp"
    (out / "ALIGNMENT.json").mkdir(parents=True)  # the last of the three cannot be written
    return ["store", "export", "1", "--db", str(f["db"]), "--out", str(out)], [out / "RESULT.json",
                                                                               out / "OFFSETS.json"]


def _show_unknown(tmp: Path):
    f = inputs(tmp)
    return ["store", "show", "5", "--db", str(f["db"])], []


CASES = [
    BadInput("store-import-nothing", "store import", "store import with no document at all",
             _nothing, ("at least one of",)),
    BadInput("store-import-empty-file", "store import", "store import --offsets naming an empty file",
             _empty_offsets, ("OFFSETS.json", "empty file")),
    BadInput("store-import-pipe", "store import", "store import --offsets naming a pipe (FIFO)",
             _fifo_offsets, ("pipe.json", "regular file")),
    BadInput("store-import-general-with-documents", "store import",
             "store import --calibration together with --ground", _calibration_with_ground, ("--calibration",)),
    BadInput("store-import-general-not-cal", "store import", "store import --calibration naming an OFFSETS.json",
             _calibration_not_cal, ("OFFSETS.json", "format")),
    BadInput("store-import-unknown-range", "store import", "an offsets-only set for a range the instrument lacks",
             _unknown_range, ("O7.json", "7")),
    BadInput("store-import-scalar-degenerate", "store import",
             "SCALAR.json whose non-orthogonality angles admit no sensor axes", _scalar_degenerate,
             ("SCALAR.json", "nonorth")),
    BadInput("store-import-scalar-no-instrument", "store import",
             "a scalar-only set naming no instrument (and no --instrument)", _scalar_no_instrument,
             ("SCALAR.json", "instrument")),
    BadInput("store-import-scalar-zero-scale", "store import", "SCALAR.json with a zero scale",
             _scalar_zero_scale, ("SCALAR.json",)),
    BadInput("store-import-validity-backwards", "store import", "an offsets-only set with --valid-to before "
             "--valid-from", _offsets_only_valid_backwards, ("--valid-to",)),
    BadInput("store-apply-no-ground", "apply", "apply --store with a store holding only an offsets set",
             _apply_offsets_only_store, ("ground",)),
    BadInput("store-apply-partial-over-general", "apply",
             "apply --store where an offsets-only set lies on top of a general calibration",
             _apply_partial_over_general, ("general calibration",)),
    BadInput("store-damaged", "store show", "a store whose schema page is damaged (header intact)",
             _damaged, ("damaged.sqlite", "intact")),
    BadInput("store-export-blocked", "store export", "store export where one file cannot be written: none written",
             _export_blocked, ("ALIGNMENT.json",)),
    BadInput("store-show-unknown-id", "store show", "store show of a set id that is not stored",
             _show_unknown, ("no such set",)),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_store_case(case: BadInput, tmp_path: Path) -> None:
    run_case(case, tmp_path)
