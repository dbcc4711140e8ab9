"""Bad-input catalogue of the IMAP MAG path (`fluxcal apply L1A.cdf --calibration CAL`, `calibration show`).

Structural problems of the L1A CDF or of the calibration are refused (exit 2, one line, no
output); bad *vectors* inside a sound file are flagged (tests/unit/test_imap.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fluxcal.calibration.imap import builtin_calibration_path
from tests.catalogue.harness import BadInput, run_case
from tests.imap_fixtures import write_imap_calibration, write_imap_l1a

VEC = np.array([[1, 2, 3, 0], [4, 5, 6, 1], [7, 8, 9, 2], [10, 11, 12, 3]])


def _raw() -> dict[str, np.ndarray]:
    import cdflib

    f = cdflib.CDF(str(builtin_calibration_path()))
    return {"MAGo": np.asarray(f.varget("MFOTOURFO")), "MAGi": np.asarray(f.varget("MFITOURFI"))}


def _apply(t: Path, l1a: Path, cal: Path | None = None, out: str = "l1b.csv",
           extra: list[str] | None = None) -> tuple[list[str], list[Path]]:
    o = t / out
    return (["apply", str(l1a), "--calibration", str(cal or builtin_calibration_path()), "--out", str(o),
             *(extra or [])], [o])


def _l1a(t: Path, **kw) -> Path:
    return write_imap_l1a(t / "l1a.cdf", kw.pop("vectors", VEC), **kw)


def _cal(t: Path, **kw) -> Path:
    raw = _raw()
    mago = kw.pop("mago", raw["MAGo"])
    return write_imap_calibration(t / "imap_mag_l1b-calibration_20240229_v009.cdf", mago, raw["MAGi"], **kw)


def _short_flags(t: Path) -> Path:
    """compression_flags with one record fewer than vectors."""
    import cdflib

    p = t / "l1a.cdf"
    cdf = cdflib.cdfwrite.CDF(str(p), cdf_spec={"Majority": "Row_major", "rDim_sizes": []})
    C = cdflib.cdfwrite.CDF
    cdf.write_globalattrs({"Logical_source": {0: "imap_mag_l1a_norm-mago"}})
    for name, dtype, dims, data in (("epoch", C.CDF_TIME_TT2000, [], 771681669184000000 + np.arange(4)),
                                    ("vectors", C.CDF_INT8, [4], VEC),
                                    ("compression_flags", C.CDF_INT1, [2], np.zeros((3, 2), np.int8))):
        cdf.write_var({"Variable": name, "Var_Type": "zVariable", "Data_Type": dtype, "Num_Elements": 1,
                       "Rec_Vary": True, "Dim_Sizes": dims, "Compress": 0, "Sparse": "no_sparse"}, {}, data)
    cdf.close()
    return p


def _selene_cal_json(t: Path) -> Path:
    from fluxcal.calibration.model import Calibration, RangeCalibration, SensorCalibration

    p = t / "CAL.json"
    rc = RangeCalibration(np.eye(3), gain=[0.00229, 0.00232, 0.00228])  # SELENE's range-0 sensitivities
    Calibration("selene-lmag", {"MGF-S": SensorCalibration("MGF-S", {0: rc})}).to_json(p)
    return p


def _csv_l0(t: Path) -> Path:
    p = t / "l0.csv"
    p.write_text("time,range,mx,my,mz\n2024-06-15T00:00:00Z,0,1,2,3\n")
    return p


def _folder_with_spin_json(t: Path) -> tuple[list[str], list[Path]]:
    """A folder of one L1A and a SPIN.json as its calibration (a SPIN.json applies to one spinner file)."""
    import json

    d, out = t / "l1a", t / "out"
    d.mkdir()
    out.mkdir()
    write_imap_l1a(d / "imap_mag_l1a_norm-mago_20240615_v001.cdf", VEC)
    spin = t / "SPIN.json"
    spin.write_text(json.dumps({"fluxcal_version": "0.1", "intervals": []}))
    return (["apply", str(d), "--calibration", str(spin), "--out", str(out)],
            [out / "imap_mag_l1a_norm-mago_20240615_v001_l1.cdf"])


def _not_cal_json(t: Path) -> Path:
    p = t / "other.json"
    p.write_text('{"hello": 1}')
    return p


CASES = [
    BadInput("imap-unknown-source", "apply --calibration", "IMAP L1A CDF with a Logical_source fluxcal does not know",
             lambda t: _apply(t, _l1a(t, logical_source="imap_mag_l1b_norm-mago")),
             ("l1a.cdf", "Logical_source", "imap_mag_l1b_norm-mago")),
    BadInput("imap-other-instrument", "apply --calibration", "L1A CDF of another IMAP instrument (Logical_source)",
             lambda t: _apply(t, _l1a(t, logical_source="imap_swe_l1a_sci")), ("Logical_source", "imap_swe_l1a_sci")),
    BadInput("imap-no-source", "apply --calibration", "IMAP L1A CDF without the Logical_source attribute",
             lambda t: _apply(t, _l1a(t, logical_source=None)), ("Logical_source", "no such attribute")),
    BadInput("imap-no-vectors", "apply --calibration", "IMAP L1A CDF without the 'vectors' variable",
             lambda t: _apply(t, _l1a(t, skip=("vectors",))), ("'vectors'", "no such variable")),
    BadInput("imap-no-epoch", "apply --calibration", "IMAP L1A CDF without the 'epoch' variable",
             lambda t: _apply(t, _l1a(t, skip=("epoch",))), ("'epoch'",)),
    BadInput("imap-vectors-3", "apply --calibration", "IMAP L1A 'vectors' of shape (N, 3) instead of (N, 4)",
             lambda t: _apply(t, _l1a(t, vector_dims=3)), ("'vectors'", "(N, 4)", "(3,)")),
    BadInput("imap-flags-records", "apply --calibration",
             "IMAP L1A 'compression_flags' with fewer records than 'vectors'",
             lambda t: _apply(t, _short_flags(t)), ("same number of records", "compression_flags 3")),
    BadInput("imap-cal-no-mfo", "apply --calibration", "IMAP calibration CDF without MFOTOURFO",
             lambda t: _apply(t, _l1a(t), _cal(t, skip=("MFOTOURFO",))), ("'MFOTOURFO'", "no such variable")),
    BadInput("imap-cal-no-ots", "apply --calibration", "IMAP calibration CDF without the time shift OTS",
             lambda t: _apply(t, _l1a(t), _cal(t, skip=("OTS",))), ("'OTS'",)),
    BadInput("imap-cal-shape", "apply --calibration", "IMAP calibration matrices of shape (3, 3, 3), not (3, 3, 4)",
             lambda t: _apply(t, _l1a(t), _cal(t, mago=_raw()["MAGo"][:, :, :3])), ("'MFOTOURFO'", "(3, 3, 3)")),
    BadInput("imap-cal-other-instrument", "apply --calibration",
             "a CAL.json of another instrument for an IMAP L1A CDF",
             lambda t: _apply(t, _l1a(t), _selene_cal_json(t)), ("imap-mag", "selene-lmag")),
    BadInput("imap-with-ground", "apply --calibration", "--calibration together with --ground",
             lambda t: _apply(t, _l1a(t), extra=["--ground", str(t / "l1a.cdf")]), ("--calibration", "--ground")),
    BadInput("imap-alignment-source", "apply --calibration",
             "--alignment-source with an IMAP calibration CDF (it was silently ignored)",
             lambda t: _apply(t, _l1a(t), extra=["--alignment-source", "trend"]), ("--alignment-source", "'trend'")),
    BadInput("caljson-alignment-source", "apply --calibration",
             "--alignment-source with a CAL.json, whose alignment was chosen when it was built (silently ignored)",
             lambda t: _apply(t, _csv_l0(t), _selene_cal_json(t), extra=["--alignment-source", "events"]),
             ("--alignment-source", "'events'", "CAL")),
    BadInput("imap-csv-input", "apply --calibration", "--calibration with an input that is not a CDF",
             lambda t: _apply(t, _csv_l0(t)), ("l0.csv", "not a CDF")),
    BadInput("imap-epoch-type", "apply --calibration", "IMAP L1A 'epoch' of type CDF_EPOCH (not TT2000 ns)",
             lambda t: _apply(t, _l1a(t, epoch_type="CDF_EPOCH")), ("'epoch'", "CDF_TIME_TT2000", "CDF_EPOCH")),
    BadInput("imap-vectors-type", "apply --calibration", "IMAP L1A 'vectors' stored as CDF_EPOCH times, not numbers",
             lambda t: _apply(t, _l1a(t, vectors_type="CDF_EPOCH", vectors_fill=None)), ("'vectors'", "CDF_EPOCH")),
    BadInput("imap-epoch-fill", "apply --calibration", "IMAP L1A 'epoch' holding the TT2000 fill value",
             lambda t: _apply(t, _l1a(t, epoch=np.array([771681669184000000, -2**63, 771681669184000002,
                                                          771681669184000003]))), ("record 1", "fill value")),
    BadInput("imap-cal-ots-two", "apply --calibration", "IMAP calibration CDF whose OTS holds two numbers",
             lambda t: _apply(t, _l1a(t), _cal(t, ots=np.array([0.1, 0.2]))), ("'OTS'", "one number", "(2,)")),
    BadInput("imap-cal-its-nan", "apply --calibration", "IMAP calibration CDF whose ITS is NaN",
             lambda t: _apply(t, _l1a(t), _cal(t, its=np.nan)), ("'ITS'", "finite")),
    BadInput("imap-cal-two-records", "apply --calibration",
             "IMAP calibration matrices with two records (2, 3, 3, 4): which one applies is unknown",
             lambda t: _apply(t, _l1a(t), _cal(t, mago=np.stack([_raw()["MAGo"]] * 2))),
             ("'MFOTOURFO'", "(2, 3, 3, 4)")),
    BadInput("imap-folder-spin-json", "apply --calibration", "a folder of L1As with a SPIN.json as --calibration",
             _folder_with_spin_json, ("SPIN.json", "an IMAP calibration CDF or a CAL.json for a folder")),
    BadInput("imap-show-no-mfo", "calibration show", "calibration show of an IMAP calibration CDF without MFOTOURFO",
             lambda t: (["calibration", "show", str(_cal(t, skip=("MFOTOURFO",)))], []), ("'MFOTOURFO'",)),
    BadInput("imap-show-other-json", "calibration show", "calibration show of a JSON document that is no calibration",
             lambda t: (["calibration", "show", str(_not_cal_json(t))], []), ("other.json", "calibration")),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: BadInput, tmp_path: Path) -> None:
    run_case(case, tmp_path)
