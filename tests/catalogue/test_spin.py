"""Bad inputs of the spin commands (`spin fit`, `spin gradiometry`, `simulate spinner`; CONTRACT §8)."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

from fluxcal.simulate.spinner import simulate_spinner
from tests.catalogue.harness import BadInput, run_case

HEADER = "time,bx,by,bz,spin_phase_deg"


@functools.lru_cache(maxsize=4)
def _rows(sensor: str = "outboard", hours: float = 0.3, heater: float = 0.03) -> tuple[str, ...]:
    sim = simulate_spinner(hours=hours, spin_period_s=10.0, seed=7, gaps=0, heater_moment=heater)
    ts = np.datetime_as_string(sim.time.astype("datetime64[us]"), unit="us")
    return tuple(f"{t}Z,{b[0]:.5f},{b[1]:.5f},{b[2]:.5f},{p:.5f}"
                 for t, b, p in zip(ts, sim.m[sensor], sim.phase_deg, strict=True))


def _write(tmp: Path, name: str, rows, header: str = HEADER) -> Path:
    p = tmp / name
    p.write_text(header + "\n" + "\n".join(rows) + "\n")
    return p


def _edit(rows, i: int, col: int, value: str) -> list[str]:
    rows = list(rows)
    parts = rows[i].split(",")
    parts[col] = value
    rows[i] = ",".join(parts)
    return rows


def _fit(rows_fn, header: str = HEADER, extra=()):
    def build(tmp: Path):
        p = _write(tmp, "spin.csv", rows_fn(), header)
        out = tmp / "SPIN.json"
        return ["spin", "fit", str(p), "--out", str(out), *extra], [out]
    return build


def _no_phase():
    return [",".join(r.split(",")[:4]) for r in _rows()]


def _backwards():
    rows = list(_rows())
    p = float(rows[100].split(",")[4])
    return _edit(rows, 101, 4, f"{(p - 3.0) % 360:.5f}")


def _constant():
    return [",".join([*r.split(",")[:4], "42.0"]) for r in _rows()]


def _grad(out_rows, in_rows, same_file: bool = False, extra=()):
    def build(tmp: Path):
        o = _write(tmp, "outboard.csv", out_rows())
        i = o if same_file else _write(tmp, "inboard.csv", in_rows())
        out = tmp / "GRAD.json"
        outs = [out] + [tmp / "corrected.csv"] * ("--apply" in extra)
        return ["spin", "gradiometry", str(o), str(i), "--out", str(out), *extra], outs
    return build


def _inboard_phase_off():
    rows = list(_rows("inboard"))
    p = float(rows[50].split(",")[4])
    return _edit(rows, 50, 4, f"{(p + 30.0) % 360:.5f}")


def _spin_json(tmp: Path, intervals=None) -> Path:
    """A SPIN.json of one interval over the first 10 minutes of :func:`_rows` (or the intervals given)."""
    import json

    iv = {"start": _rows()[0].split(",")[0], "end": "2000-01-01T00:10:00Z", "n_samples": 600, "n_spins": 60,
          "spin_period_s": 10.0, "offset_nT": {"x": 1.0, "y": -1.0, "z": None},
          "offset_sigma_nT": {"x": 0.05, "y": 0.05, "z": None},
          "matrix": {"k_yx": 0.01, "k_yy": 1.02, "k_zx": 0.0, "k_zy": 0.0},
          "matrix_sigma": {"k_yx": 0.01, "k_yy": 0.01, "k_zx": 0.01, "k_zy": 0.01},
          "determined": ["x", "y", "k_yx", "k_yy", "k_zx", "k_zy"], "undetermined": ["z"], "sigma_method": "test"}
    iv["end"] = iv["start"][:14] + "10:00Z"
    p = tmp / "SPIN.json"
    p.write_text(json.dumps({"instrument": "spinner", "fluxcal_version": "test", "method": "test",
                             "intervals": [iv] if intervals is None else intervals}))
    return p


def _apply_spin_on_l0(tmp: Path):
    from tests.catalogue._fixtures import inputs

    f = inputs(tmp)
    out = tmp / "L1.csv"
    return ["apply", str(f["l0"]), "--calibration", str(_spin_json(tmp)), "--out", str(out)], [out]


def _apply_ground_on_spinner(tmp: Path):
    from tests.catalogue._fixtures import inputs

    f = inputs(tmp)
    data = _write(tmp, "spin.csv", _rows())
    out = tmp / "L1.csv"
    return ["apply", str(data), "--ground", str(f["ground"]), "--offsets", str(f["offsets"]), "--out", str(out)], [out]


def _store_spin_no_intervals(tmp: Path):
    db = tmp / "s.sqlite"
    return ["store", "import", "--db", str(db), "--spin", str(_spin_json(tmp, []))], [db]


def _store_spin_with_ground(tmp: Path):
    from tests.catalogue._fixtures import inputs

    f = inputs(tmp)
    db = tmp / "s.sqlite"
    return ["store", "import", "--db", str(db), "--spin", str(_spin_json(tmp)), "--ground", str(f["ground"])], [db]


def _store_telemetry_on_spinner(tmp: Path):
    from tests.catalogue._fixtures import inputs

    f = inputs(tmp)  # its cal.sqlite holds SELENE's telemetry sets only
    data = _write(tmp, "spin.csv", _rows())
    out = tmp / "L1.csv"
    return ["apply", str(data), "--store", str(f["db"]), "--instrument", "selene-lmag", "--out", str(out)], [out]


CASES = [
    BadInput("apply-spin-on-telemetry", "apply", "a SPIN.json applied to another instrument's L0 telemetry",
             _apply_spin_on_l0, ("SPIN.json", "spinner data only")),
    BadInput("apply-telemetry-on-spinner", "apply", "a ground calibration (RESULT/OFFSETS.json) applied to spinner "
             "data", _apply_ground_on_spinner, ("spin.csv", "spin calibration (SPIN.json)")),
    BadInput("store-import-spin-no-intervals", "store import", "store import --spin naming a SPIN.json without "
             "intervals", _store_spin_no_intervals, ("SPIN.json", "intervals")),
    BadInput("store-import-spin-with-ground", "store import", "store import --spin together with --ground",
             _store_spin_with_ground, ("--spin", "alone")),
    BadInput("apply-store-no-spin-set", "apply", "apply --store on spinner data with a store holding no spin "
             "calibration", _store_telemetry_on_spinner, ("spin calibrations (SPIN.json)", "selene-lmag")),
    BadInput("spin-no-phase", "spin fit", "spin-fit DATA without a spin_phase_deg column",
             _fit(_no_phase, "time,bx,by,bz"), ("spin.csv", "spin_phase_deg")),
    BadInput("spin-phase-nan", "spin fit", "a spin phase that is NaN",
             _fit(lambda: _edit(_rows(), 40, 4, "nan")), ("spin.csv", "spin_phase_deg")),
    BadInput("spin-few-spins", "spin fit", "fewer than five whole spins of data",
             _fit(lambda: _rows()[:30]), ("spin.csv", "at least 5 whole spins")),
    BadInput("spin-phase-backwards", "spin fit", "a spin phase that goes backwards",
             _fit(_backwards), ("spin.csv", "line 103", "goes backwards")),
    BadInput("spin-phase-constant", "spin fit", "a spin phase that does not change (no spin)",
             _fit(_constant), ("spin.csv", "grows with time")),
    BadInput("spin-times-not-increasing", "spin fit", "spin-fit DATA whose times do not increase",
             _fit(lambda: _edit(_rows(), 20, 0, _rows()[18].split(",")[0])), ("spin.csv", "line 22", "time")),
    BadInput("spin-interval-zero", "spin fit", "a non-positive --interval-hours",
             _fit(_rows, extra=("--interval-hours", "0")), ("--interval-hours", "positive")),
    BadInput("spin-missing-file", "spin fit", "a spin-fit DATA file that does not exist",
             lambda tmp: (["spin", "fit", str(tmp / "none.csv"), "--out", str(tmp / "S.json")], [tmp / "S.json"]),
             ("none.csv", "no such file")),
    BadInput("grad-length-mismatch", "spin gradiometry", "an inboard file with other sample times than the outboard",
             _grad(_rows, lambda: _rows("inboard")[:-10]), ("inboard.csv", "same sample times")),
    BadInput("grad-same-file", "spin gradiometry", "the same sensor file given as outboard and inboard",
             _grad(_rows, _rows, same_file=True), ("outboard.csv", "not OUTBOARD again")),
    BadInput("grad-same-sensor", "spin gradiometry", "an inboard file that holds the outboard sensor's data",
             _grad(_rows, _rows), ("inboard.csv", "same sensor")),
    BadInput("grad-phase-mismatch", "spin gradiometry", "an inboard spin phase that differs from the outboard's",
             _grad(_rows, _inboard_phase_off), ("inboard.csv", "spin_phase_deg")),
    BadInput("grad-apply-undetermined", "spin gradiometry",
             "--apply when no time-varying spacecraft field fixes kappa",
             _grad(lambda: _rows(heater=0.0), lambda: _rows("inboard", heater=0.0), extra=("--apply",
                   "corrected.csv")), ("outboard.csv", "kappa")),
    BadInput("simulate-spinner-bad-hours", "simulate spinner", "a non-positive --hours",
             lambda tmp: (["simulate", "spinner", "--hours", "0", "--out", str(tmp / "sim")], [tmp / "sim"]),
             ("--hours", "positive")),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: BadInput, tmp_path: Path) -> None:
    run_case(case, tmp_path)
