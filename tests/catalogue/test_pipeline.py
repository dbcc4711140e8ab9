"""Bad-input catalogue of the telemetry pipeline (`fluxcal apply`, `fluxcal store ...`, `simulate telemetry`).

Structurally bad inputs are refused (exit 2, one line, no output); bad *samples* inside a
sound file are flagged instead (tests/unit/test_pipeline*.py).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fluxcal.simulate.telemetry import simulate_telemetry, write_l0_cdf
from tests.catalogue.harness import BadInput, run_case
from tests.strategies_pipeline import good_rows, write_fixtures, write_l0_csv_rows


def _apply(tmp: Path, l0: Path, files: dict[str, Path] | None = None, out: str = "l1.cdf",
           extra: list[str] | None = None) -> tuple[list[str], list[Path]]:
    files = files or write_fixtures(tmp)
    o = tmp / out
    argv = ["apply", str(l0), "--ground", str(files["ground"]), "--offsets", str(files["offsets"]),
            "--alignment", str(files["alignment"]), "--out", str(o), *(extra or [])]
    return argv, [o]


def _csv(tmp: Path, rows, header="time,range,mx,my,mz") -> Path:
    return write_l0_csv_rows(tmp / "l0.csv", rows, header)


def _edit(tmp: Path, kind: str, fn) -> dict[str, Path]:
    files = write_fixtures(tmp)
    d = json.loads(files[kind].read_text())
    fn(d)
    files[kind].write_text(json.dumps(d))
    return files


def _swap(rows):
    rows[3], rows[4] = rows[4], rows[3]
    return rows


def _dup(rows):
    rows[4] = rows[3]
    return rows


def _cdf(tmp: Path, cut: int | None = None, **kw) -> Path:
    sim = simulate_telemetry(300, seed=1)
    f = write_l0_cdf(tmp / "l0.cdf", sim)
    if cut is not None:
        data = f.read_bytes()
        f.write_bytes(data[: len(data) - cut])
    return f


def _foreign_cdf(tmp: Path) -> Path:
    import cdflib
    import numpy as np

    f = tmp / "foreign.cdf"
    c = cdflib.cdfwrite.CDF(str(f), delete=True)
    c.write_var({"Variable": "density", "Data_Type": c.CDF_DOUBLE, "Num_Elements": 1, "Rec_Vary": True,
                 "Dim_Sizes": []}, {"UNITS": "cm^-3"}, np.arange(5.0))
    c.close()
    return f


def _dup_cdf(tmp: Path) -> Path:
    import numpy as np

    sim = simulate_telemetry(100, seed=2)
    t = sim.time_ns.copy()
    t[50] = t[49]
    return write_l0_cdf(tmp / "dup.cdf", time_ns=t, range_index=sim.range, digits=sim.digits,
                        temperature_C=np.asarray(sim.temperature_C))


def _del(path: str):
    def fn(d):
        keys = path.split(".")
        for k in keys[:-1]:
            d = d[k]
        del d[keys[-1]]
    return fn


CASES = [
    BadInput("l0-missing-column", "apply", "L0 CSV without the 'mz' column",
             lambda t: _apply(t, _csv(t, [r[:4] for r in good_rows()], "time,range,mx,my")), ("l0.csv", "'mz'")),
    BadInput("l0-unsorted-times", "apply", "L0 CSV with two records out of time order",
             lambda t: _apply(t, _csv(t, _swap(good_rows()))), ("l0.csv", "line 6", "strictly increasing")),
    BadInput("l0-duplicate-times", "apply", "L0 CSV with a repeated time",
             lambda t: _apply(t, _csv(t, _dup(good_rows()))), ("line 6", "duplicate")),
    BadInput("l0-cdf-duplicate-times", "apply", "L0 CDF with a repeated Epoch",
             lambda t: _apply(t, _dup_cdf(t)), ("dup.cdf", "record 50", "duplicate")),
    BadInput("l0-bad-time", "apply", "L0 CSV with a time that is not ISO 8601",
             lambda t: _apply(t, _csv(t, [("yesterday", 0, 1, 2, 3), *good_rows()[1:]])),
             ("line 2", "'time'", "ISO 8601")),
    BadInput("l0-empty", "apply", "empty L0 CSV", lambda t: _apply(t, _csv(t, [], "")), ("l0.csv",)),
    BadInput("l0-header-only", "apply", "L0 CSV with a header and no records",
             lambda t: _apply(t, _csv(t, [])), ("l0.csv", "at least 1")),
    BadInput("l0-truncated-cdf", "apply", "L0 CDF cut short (truncated transfer)",
             lambda t: _apply(t, _cdf(t, cut=700)), ("l0.cdf", "truncated")),
    BadInput("l0-truncated-cdf-header", "apply", "L0 CDF cut inside its header",
             lambda t: _apply(t, _cut_to(t, 40)), ("l0.cdf",)),
    BadInput("l0-foreign-cdf", "apply", "a CDF that is not L0 telemetry (no Epoch, digits, range)",
             lambda t: _apply(t, _foreign_cdf(t)), ("foreign.cdf", "Epoch")),
    BadInput("l0-missing", "apply", "L0 path that does not exist",
             lambda t: _apply(t, t / "nope.cdf"), ("nope.cdf", "no such file")),
    BadInput("ground-other-instrument", "apply", "RESULT.json of another instrument",
             lambda t: _apply(t, _csv(t, good_rows()), _edit(t, "ground", lambda d: d.update(instrument="mag-x"))),
             ("RESULT.json", "instrument", "mag-x")),
    BadInput("offsets-other-instrument", "apply", "OFFSETS.json of another instrument",
             lambda t: _apply(t, _csv(t, good_rows()), _edit(t, "offsets", lambda d: d.update(instrument="mag-x"))),
             ("OFFSETS.json", "mag-x")),
    BadInput("alignment-other-instrument", "apply", "ALIGNMENT.json of another instrument",
             lambda t: _apply(t, _csv(t, good_rows()),
                              _edit(t, "alignment", lambda d: d.update(instrument="mag-x"))), ("ALIGNMENT.json",)),
    BadInput("ground-missing-sensitivity", "apply", "RESULT.json range without sensitivity_nT_per_digit",
             lambda t: _apply(t, _csv(t, good_rows()), _edit(t, "ground", _del("ranges.1.sensitivity_nT_per_digit"))),
             ("RESULT.json", "ranges.1", "sensitivity_nT_per_digit")),
    BadInput("ground-negative-sensitivity", "apply", "RESULT.json with a negative sensitivity",
             lambda t: _apply(t, _csv(t, good_rows()), _edit(
                 t, "ground", lambda d: d["ranges"]["0"]["sensitivity_nT_per_digit"].update(x=-1.0))),
             ("RESULT.json", "positive")),
    BadInput("ground-missing-average-angles", "apply", "RESULT.json without average.sensor_angles_deg",
             lambda t: _apply(t, _csv(t, good_rows()), _edit(t, "ground", _del("average.sensor_angles_deg"))),
             ("RESULT.json", "average.sensor_angles_deg")),
    BadInput("offsets-validity-reversed", "apply", "OFFSETS.json whose valid_to precedes valid_from",
             lambda t: _apply(t, _csv(t, good_rows()), _edit(t, "offsets", lambda d: d.update(
                 valid_from="2008-02-01T00:00:00Z", valid_to="2008-01-01T00:00:00Z"))), ("OFFSETS.json", "valid_to")),
    BadInput("alignment-series-bad-time", "apply", "ALIGNMENT.json series event with an unreadable time",
             lambda t: _apply(t, _csv(t, good_rows()), _edit(t, "alignment", lambda d: d.update(series=[
                 {"event": "e1", "time": "soon", "alpha_deg": 0, "beta_deg": 0, "gamma_deg": 0}]))),
             ("ALIGNMENT.json", "series[0].time")),
    BadInput("ground-not-json", "apply", "RESULT.json that is not JSON",
             lambda t: _apply(t, _csv(t, good_rows()), _garbage(t, "ground")), ("RESULT.json", "valid JSON")),
    BadInput("out-bad-suffix", "apply", "an output name that is not .csv, .cdf or .nc",
             lambda t: _apply(t, _csv(t, good_rows()), out="l1.txt"), ("--out", ".csv")),
    BadInput("compress-bad-level", "apply", "--compress with a level outside 0-9",
             lambda t: _apply(t, _csv(t, good_rows()), extra=["--compress", "12"]), ("--compress", "0-9")),
    BadInput("compress-not-cdf", "apply", "--compress with a CSV output",
             lambda t: _apply(t, _csv(t, good_rows()), out="l1.csv", extra=["--compress", "6"]),
             ("--compress", "a CDF output")),
    BadInput("out-folder-missing", "apply", "an output below a regular file (its folder cannot be created)",
             lambda t: ((t / "plain").write_text("x\n"), _apply(t, _csv(t, good_rows()), out="plain/sub/l1.cdf"))[1],
             ("plain", "is a file")),
    BadInput("offsets-option-missing", "apply", "no --offsets and no --store",
             lambda t: (["apply", str(_csv(t, good_rows())), "--ground", str(write_fixtures(t)["ground"]),
                         "--out", str(t / "o.cdf")], [t / "o.cdf"]), ("--offsets",)),
    BadInput("store-missing", "apply", "--store naming a store that does not exist",
             lambda t: (["apply", str(_csv(t, good_rows())), "--store", str(t / "none.sqlite"), "--out",
                         str(t / "o.cdf")], [t / "o.cdf", t / "none.sqlite"]), ("none.sqlite", "store")),
    BadInput("store-import-other-instrument", "store import", "importing OFFSETS.json of another instrument",
             lambda t: _store_import(t, _edit(t, "offsets", lambda d: d.update(instrument="mag-x"))),
             ("OFFSETS.json", "mag-x")),
    BadInput("store-export-unknown-id", "store export", "exporting a set id that is not stored",
             lambda t: _store_export(t), ("no such set",)),
    BadInput("simulate-bad-suffix", "simulate telemetry", "an L0 name that is neither .csv nor .cdf",
             lambda t: (["simulate", "telemetry", "--out", str(t / "l0.txt")], [t / "l0.txt"]), (".csv or .cdf",)),
]


def _cut_to(t: Path, n: int) -> Path:
    f = _cdf(t)
    f.write_bytes(f.read_bytes()[:n])
    return f


def _garbage(t: Path, kind: str) -> dict[str, Path]:
    files = write_fixtures(t)
    files[kind].write_text("{not json")
    return files


def _store_import(t: Path, files: dict[str, Path]):
    db = t / "s.sqlite"
    return (["store", "import", "--db", str(db), "--ground", str(files["ground"]), "--offsets",
             str(files["offsets"])], [db])


def _store_export(t: Path):
    from fluxcal.store import CalibrationStore

    files = write_fixtures(t)
    db = t / "s.sqlite"
    with CalibrationStore(db) as st:
        st.import_files(files["ground"], files["offsets"])
    out = t / "exp"
    out.mkdir()
    return (["store", "export", "7", "--db", str(db), "--out", str(out)], [out / "RESULT.json"])


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: BadInput, tmp_path: Path) -> None:
    run_case(case, tmp_path)
