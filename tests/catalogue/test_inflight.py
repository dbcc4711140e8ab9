"""Bad-input catalogue of the in-flight alignment commands (inflight fit, inflight budget, simulate samc)."""

from __future__ import annotations

import csv
from functools import cache
from pathlib import Path

import pytest

from fluxcal.simulate.samc import simulate_samc
from tests.catalogue.harness import BadInput, run_case

COLS = ["event", "coil", "time_s", "current_A", "bx", "by", "bz", "utc"]


@cache
def _rows() -> tuple[tuple[str, ...], ...]:
    sim = simulate_samc(2, seed=0)
    c = sim.columns
    utc = [str(u)[:23] + "Z" for u in c["utc"]]
    return tuple((str(c["event"][i]), c["coil"][i], f"{c['time_s'][i]:.5f}", f"{c['current_A'][i]:.6f}",
                  f"{c['bx'][i]:.4f}", f"{c['by'][i]:.4f}", f"{c['bz'][i]:.4f}", utc[i])
                 for i in range(c["time_s"].size))


def _events(tmp: Path, edit=None, cols=COLS, name: str = "EVENTS.csv") -> Path:
    rows = [dict(zip(COLS, r)) for r in _rows()]
    if edit is not None:
        rows = edit(rows)
    p = tmp / name
    with open(p, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in rows:
            w.writerow([r.get(k, "") for k in cols])
    return p


def _fit(edit=None, cols=COLS, extra=()):
    def build(tmp: Path):
        ev = _events(tmp, edit, cols)
        out = tmp / "ALIGNMENT.json"
        return ["inflight", "fit", str(ev), "--out", str(out), *extra], [out]
    return build


def _set(rows, pred, key, value):
    for r in rows:
        if pred(r):
            r[key] = value
    return rows


def _no_current(rows):
    return _set(rows, lambda r: r["event"] == "1" and r["coil"] == "B", "current_A", "0")


def _one_coil(rows):
    return [r for r in rows if not (r["event"] == "0" and r["coil"] == "B")]


def _swap_times(rows):
    rows[10]["time_s"], rows[11]["time_s"] = rows[11]["time_s"], rows[10]["time_s"]
    return rows


def _over_limit(rows):
    rows[5]["current_A"] = "2.7"
    return rows


def _unknown_coil(rows):
    rows[3]["coil"] = "C"
    return rows


def _nan(rows):
    rows[7]["bx"] = "nan"
    return rows


def _text(rows):
    rows[2]["current_A"] = "two"
    return rows


def _bad_utc(rows):
    rows[4]["utc"] = "yesterday"
    return rows


def _short_run(rows):
    return [r for r in rows if not (r["event"] == "1" and r["coil"] == "A")] + [
        r for r in rows if r["event"] == "1" and r["coil"] == "A"][:3]


def _budget(*args):
    def build(tmp: Path):
        return ["inflight", "budget", *args], []
    return build


def _missing_file(tmp: Path):
    out = tmp / "A.json"
    return ["inflight", "fit", str(tmp / "nope.csv"), "--out", str(out)], [out]


def _no_folder(tmp: Path):
    ev = _events(tmp)
    (tmp / "plain").write_text("a file, not a folder\n")
    out = tmp / "plain" / "A.json"
    return ["inflight", "fit", str(ev), "--out", str(out)], [out]


def _header_only(tmp: Path):
    ev = _events(tmp, lambda rows: [])
    out = tmp / "A.json"
    return ["inflight", "fit", str(ev), "--out", str(out)], [out]


def _sim_over_limit(tmp: Path):
    out = tmp / "E.csv"
    return ["simulate", "samc", "--out", str(out), "--current", "3.0", "--events", "2"], [out]


CASES = [
    BadInput("no-current", "inflight fit", "an event whose coil run has zero current throughout",
             _fit(_no_current), ("EVENTS.csv", "event 1, coil B", "zero")),
    BadInput("one-coil-five-params", "inflight fit", "an event with coil A only, five free parameters",
             _fit(_one_coil), ("EVENTS.csv", "event 0", "coil A only")),
    BadInput("non-monotonic-time", "inflight fit", "time_s decreasing within a run",
             _fit(_swap_times), ("EVENTS.csv", "line 13", "time_s", "increasing")),
    BadInput("current-above-limit", "inflight fit", "a current above the coil's 2.6 A limit",
             _fit(_over_limit), ("EVENTS.csv", "line 7", "current_A", "2.6 A")),
    BadInput("unknown-coil", "inflight fit", "a coil that the instrument does not have",
             _fit(_unknown_coil), ("EVENTS.csv", "line 5", "coil", "'C'")),
    BadInput("nan-reading", "inflight fit", "a NaN field reading",
             _fit(_nan), ("EVENTS.csv", "line 9", "bx", "finite")),
    BadInput("text-current", "inflight fit", "a non-numeric current",
             _fit(_text), ("EVENTS.csv", "line 4", "current_A", "a number")),
    BadInput("missing-column", "inflight fit", "no bz column",
             _fit(cols=["event", "coil", "time_s", "current_A", "bx", "by"]), ("EVENTS.csv", "'bz'")),
    BadInput("bad-utc", "inflight fit", "an unparseable utc time",
             _fit(_bad_utc), ("EVENTS.csv", "line 6", "utc", "ISO 8601")),
    BadInput("short-run", "inflight fit", "a coil run with 3 samples", _fit(_short_run),
             ("EVENTS.csv", "event 1, coil A", "samples")),
    BadInput("header-only", "inflight fit", "a file with a header and no rows", _header_only,
             ("EVENTS.csv", "data row")),
    BadInput("missing-file", "inflight fit", "the events file does not exist", _missing_file,
             ("nope.csv", "no such file")),
    BadInput("no-output-folder", "inflight fit", "the output's folder is a regular file (it cannot be created)",
             _no_folder, ("plain", "is a file")),
    BadInput("bad-free", "inflight fit", "an unknown parameter in --free", _fit(extra=("--free", "a,b,q")),
             ("--free", "'q'")),
    BadInput("bad-degree", "inflight fit", "a background degree out of range", _fit(extra=("--degree", "42")),
             ("--degree", "0..10")),
    BadInput("unknown-instrument", "inflight fit", "an instrument that is neither built in nor a file",
             _fit(extra=("--instrument", "no-such-mag")), ("instrument", "no-such-mag")),
    BadInput("budget-current-above-limit", "inflight budget", "--current above the coils' limit",
             _budget("--current", "3.0"), ("--current", "2.6 A")),
    BadInput("budget-negative-noise", "inflight budget", "a negative noise level", _budget("--noise-nT", "-1"),
             ("--noise-nT", "positive")),
    BadInput("budget-bad-samples", "inflight budget", "a non-numeric number of samples",
             _budget("--samples", "many"), ("--samples", "'many'")),
    BadInput("budget-bad-attitude", "inflight budget", "an attitude with two angles",
             _budget("--attitude", "0,45"), ("--attitude", "3 comma-separated")),
    BadInput("simulate-current-above-limit", "simulate samc", "an amplitude above the coils' limit",
             _sim_over_limit, ("--current", "2.6 A")),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: BadInput, tmp_path: Path) -> None:
    run_case(case, tmp_path)
