"""Bad-input catalogue of folders (issue 21 item 4): `apply L0-FOLDER --out FOLDER` and `demo --out FOLDER`.

Refused before anything is written (exit 2, one line, nothing left): an output folder that is the L0
folder itself or lies inside it, however spelled (a rerun would read the ``*_l1`` outputs as L0
files); a folder without L0 files; two L0 files that would write one output; an output that is a
file or lies below one.  Accepted (exit 0, numbers checked against a single-file run): output
folders that only look like the L0 folder (a sibling whose name starts with it, the parent, a link
that leads outside), and folders whose hidden and non-L0 entries are ignored.  Folders in which only
some files are bad exit 2 with the good outputs written: tests/unit/test_folders_signals.py.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from fluxcal.simulate.telemetry import simulate_telemetry, write_l0_cdf, write_l0_csv
from tests.catalogue.harness import Accepted, BadInput, CliRun, run_case, run_cli
from tests.strategies_pipeline import write_fixtures


def _folder(t: Path, kinds: tuple[str, ...] = ("csv", "cdf"), name: str = "l0", n: int = 64) -> Path:
    """An L0 folder with one simulated file per kind (seeded: file k uses seed k)."""
    d = t / name
    d.mkdir(parents=True, exist_ok=True)
    for k, kind in enumerate(kinds):
        sim = simulate_telemetry(n, seed=k + 1)
        (write_l0_csv if kind == "csv" else write_l0_cdf)(d / f"f{k}.{kind}", sim)
    return d


def _cal(t: Path) -> list[str]:
    (t / "cal").mkdir(exist_ok=True)
    f = write_fixtures(t / "cal")
    return ["--ground", str(f["ground"]), "--offsets", str(f["offsets"]), "--alignment", str(f["alignment"])]


def _apply(t: Path, l0: Path | str, out: Path | str, *extra: str) -> list[str]:
    return ["apply", str(l0), *_cal(t), "--out", str(out), "--no-progress", *extra]


def _outs(d: Path, stems: tuple[str, ...] = ("f0", "f1"), fmt: str = "cdf") -> list[Path]:
    return [d / f"{s}_l1.{fmt}" for s in stems]


# --------------------------------------------------------------------------- refusals
def _out_is_input(kinds: tuple[str, ...], fmt: str = "cdf", spell=lambda d: d, extra: tuple[str, ...] = ()):
    def build(t: Path):
        d = _folder(t, kinds)
        stems = tuple(f"f{k}" for k in range(len(kinds)))
        return _apply(t, d, spell(d), "--format", fmt, *extra), _outs(d, stems, fmt)
    return build


def _out_inside(sub: str, make: bool = False, link: bool = False):
    def build(t: Path):
        d = _folder(t)
        target = d / sub
        if make:
            target.mkdir(parents=True)
        if link:  # a link beside the L0 folder that leads into it
            os.symlink(d / sub, t / "into")
            (d / sub).mkdir(parents=True, exist_ok=True)
            target = t / "into"
        return _apply(t, d, target), _outs(d / sub)
    return build


def _relative_spelling(t: Path) -> tuple[list[str], list[Path]]:
    d = _folder(t)
    cwd = os.getcwd()
    return _apply(t, d, os.path.relpath(d, cwd)), _outs(d)


def _linked_folder(t: Path) -> tuple[list[str], list[Path]]:
    d = _folder(t)
    os.symlink(d, t / "alias")
    return _apply(t, t / "alias", d), _outs(d)


def _no_l0(t: Path, names: tuple[str, ...]) -> tuple[list[str], list[Path]]:
    d = t / "l0"
    d.mkdir()
    for n in names:
        (d / n).write_text("time,range,mx,my,mz\n2008-01-01T00:00:00Z,0,1,2,3\n")
    return _apply(t, d, t / "out"), [t / "out"]


def _same_stem(t: Path) -> tuple[list[str], list[Path]]:
    d = t / "l0"
    d.mkdir()
    sim = simulate_telemetry(64, seed=1)
    write_l0_csv(d / "day.csv", sim)
    write_l0_cdf(d / "day.cdf", sim)
    return _apply(t, d, t / "out"), [t / "out" / "day_l1.cdf"]


def _out_is_file(t: Path) -> tuple[list[str], list[Path]]:
    d = _folder(t)
    (t / "out").write_text("not a folder\n")
    return _apply(t, d, t / "out"), []


def _out_below_file(t: Path) -> tuple[list[str], list[Path]]:
    d = _folder(t)
    (t / "plain").write_text("a file\n")
    return _apply(t, d, t / "plain" / "out"), [t / "plain" / "out"]


def _existing_output(t: Path) -> tuple[list[str], list[Path]]:
    d = _folder(t)
    (t / "out").mkdir()
    (t / "out" / "f1_l1.cdf").write_bytes(b"an earlier output\n")
    return _apply(t, d, t / "out"), [t / "out" / "f0_l1.cdf"]


def _bad_scheduler(t: Path) -> tuple[list[str], list[Path]]:
    d = _folder(t)
    return _apply(t, d, t / "out", "--scheduler", "not an address"), _outs(t / "out")


def _demo_into(kind: str):
    def build(t: Path):
        if kind == "file":
            (t / "demo").write_text("a file\n")
            return ["demo", "--out", str(t / "demo"), "--quick", "--no-progress"], []
        if kind == "below-file":
            (t / "plain").write_text("a file\n")
            return ["demo", "--out", str(t / "plain" / "demo"), "--quick", "--no-progress"], [t / "plain" / "demo"]
        d = t / "demo"  # a folder of someone else's with entries, no --overwrite
        d.mkdir()
        (d / "notes.txt").write_text("mine\n")
        return ["demo", "--out", str(d), "--quick", "--no-progress"], [d / "report.html", d / "summary.json"]
    return build


# --------------------------------------------------------------------------- accepted
def _single(t: Path, l0: Path) -> dict[str, np.ndarray]:
    """The L1 of one file applied alone (the reference numbers of a folder run)."""
    from fluxcal.pipeline.l1 import read_l1

    o = t / "single" / f"{l0.stem}_l1.cdf"
    o.parent.mkdir(exist_ok=True)
    res = run_cli(_apply(t, l0, o))
    assert res.code == 0, res.stderr
    d = read_l1(o)
    return {"b": np.asarray(d.b_sc), "q": np.asarray(d.quality)}


def _same_as_single(out: Path, files: list[Path], t: Path) -> str:
    from fluxcal.pipeline.l1 import read_l1

    n = 0
    for f in files:
        ref = _single(t, f)
        got = read_l1(out / f"{f.stem}_l1.cdf")
        np.testing.assert_array_equal(np.asarray(got.b_sc), ref["b"])
        np.testing.assert_array_equal(np.asarray(got.quality), ref["q"])
        n += len(ref["q"])
    return f"{len(files)} outputs, {n} records equal to single-file runs"


def _lookalike(kind: str):
    def build(t: Path):
        d = _folder(t)
        out = {"prefix": t / "l0-l1", "parent": t, "dotdot": d / ".." / "l1"}.get(kind, t)
        if kind == "link-out":
            (t / "elsewhere").mkdir()
            os.symlink(t / "elsewhere", d / "to-elsewhere")  # a link inside the L0 folder that leads outside
            out = d / "to-elsewhere"
        return _apply(t, d, out), _outs(Path(os.path.realpath(out)))

    def check(t: Path, run: CliRun) -> str:
        d = t / "l0"
        real = {"prefix": t / "l0-l1", "parent": t, "dotdot": t / "l1", "link-out": t / "elsewhere"}[kind]
        return _same_as_single(real, sorted(p for p in d.iterdir() if p.suffix in (".csv", ".cdf")), t)
    return build, check


def _ignored_entries(t: Path) -> tuple[list[str], list[Path]]:
    d = _folder(t)
    (d / ".hidden.csv").write_text("not L0 at all\n")
    (d / "README.txt").write_text("notes\n")
    (d / "sub").mkdir()
    (d / "sub" / "x.csv").write_text("not read\n")
    return _apply(t, d, t / "out"), _outs(t / "out")


def _ignored_check(t: Path, run: CliRun) -> str:
    assert sorted(p.name for p in (t / "out").iterdir()) == ["f0_l1.cdf", "f1_l1.cdf"]
    return _same_as_single(t / "out", [t / "l0" / "f0.csv", t / "l0" / "f1.cdf"], t) + "; hidden, .txt, sub/ skipped"


def _overwrite_rerun(t: Path) -> tuple[list[str], list[Path]]:
    d = _folder(t)
    first = run_cli(_apply(t, d, t / "out"))
    assert first.code == 0, first.stderr
    return _apply(t, d, t / "out", "--overwrite"), _outs(t / "out")


def _rerun_check(t: Path, run: CliRun) -> str:
    return _same_as_single(t / "out", [t / "l0" / "f0.csv", t / "l0" / "f1.cdf"], t) + " after a rerun"


_acc = {k: _lookalike(k) for k in ("prefix", "parent", "dotdot", "link-out")}

CASES = [
    BadInput("folders-out-is-l0-csv", "apply", "--out names the L0 folder itself (a folder of CSV files)",
             _out_is_input(("csv", "csv")), ("--out", "outside the L0 folder", "the L0 folder itself")),
    BadInput("folders-out-is-l0-cdf", "apply", "--out names the L0 folder itself (a folder of L0 CDF files)",
             _out_is_input(("cdf", "cdf")), ("--out", "the L0 folder itself")),
    BadInput("folders-out-is-l0-mixed-csv-format", "apply",
             "--out names the L0 folder itself, CSV and CDF inputs, --format csv (the outputs would be *.csv L0)",
             _out_is_input(("csv", "cdf"), "csv"), ("--out", "the L0 folder itself")),
    BadInput("folders-out-is-l0-nc", "apply", "--out names the L0 folder itself with --format nc",
             _out_is_input(("csv", "cdf"), "nc"), ("--out", "the L0 folder itself")),
    BadInput("folders-out-is-l0-trailing-slash", "apply", "--out is the L0 folder spelled with a trailing slash",
             _out_is_input(("csv", "cdf"), spell=lambda d: str(d) + os.sep), ("--out", "the L0 folder itself")),
    BadInput("folders-out-is-l0-dot", "apply", "--out is the L0 folder spelled L0/. (a dot component)",
             _out_is_input(("csv", "cdf"), spell=lambda d: str(d / ".")), ("--out", "the L0 folder itself")),
    BadInput("folders-out-is-l0-dotdot", "apply", "--out is the L0 folder spelled L0/sub/.. (through a subfolder)",
             _out_is_input(("csv", "cdf"), spell=lambda d: (d / "sub").mkdir() or str(d / "sub" / "..")),
             ("--out", "the L0 folder itself")),
    BadInput("folders-out-is-l0-relative", "apply", "--out is the L0 folder as a path relative to the working folder",
             _relative_spelling, ("--out", "the L0 folder itself")),
    BadInput("folders-out-is-l0-via-link", "apply", "the L0 folder given through a link, --out its real path",
             _linked_folder, ("--out", "the L0 folder itself")),
    BadInput("folders-out-is-l0-overwrite", "apply",
             "--out names the L0 folder itself, --overwrite given (still refused)",
             _out_is_input(("csv", "cdf"), extra=("--overwrite",)), ("--out", "the L0 folder itself")),
    BadInput("folders-out-inside-new", "apply", "--out is a new folder inside the L0 folder (L0/l1)",
             _out_inside("l1"), ("--out", "a folder inside the L0 folder")),
    BadInput("folders-out-inside-existing", "apply", "--out is an existing, empty subfolder of the L0 folder",
             _out_inside("l1", make=True), ("--out", "a folder inside the L0 folder")),
    BadInput("folders-out-inside-deep", "apply", "--out is a folder two levels inside the L0 folder (L0/a/b)",
             _out_inside("a/b"), ("--out", "a folder inside the L0 folder")),
    BadInput("folders-out-inside-via-link", "apply", "--out is a link beside the L0 folder leading into a subfolder",
             _out_inside("l1", link=True), ("--out", "a folder inside the L0 folder")),
    BadInput("folders-empty", "apply", "the L0 folder is empty", lambda t: _no_l0(t, ()),
             ("a folder with L0 files", "none")),
    BadInput("folders-no-l0-suffix", "apply", "the L0 folder holds only files that are not *.csv/*.cdf (.txt, .dat)",
             lambda t: _no_l0(t, ("a.txt", "b.dat")), ("a folder with L0 files",)),
    BadInput("folders-only-hidden", "apply", "the L0 folder holds only hidden L0 files (.a.csv)",
             lambda t: _no_l0(t, (".a.csv", ".b.cdf")), ("a folder with L0 files",)),
    BadInput("folders-same-stem", "apply", "two L0 files day.csv and day.cdf would both write day_l1.cdf",
             _same_stem, ("distinct names", "day_l1.cdf")),
    BadInput("folders-out-is-file", "apply", "--out of a folder run names an existing regular file",
             _out_is_file, ("--out", "an output folder")),
    BadInput("folders-out-below-file", "apply", "--out of a folder run lies below a regular file",
             _out_below_file, ("plain",)),
    BadInput("folders-existing-output", "apply", "one of the folder run's outputs exists already, no --overwrite",
             _existing_output, ("f1_l1.cdf", "--overwrite")),
    BadInput("folders-bad-scheduler", "apply", "--scheduler of a folder run is not an address",
             _bad_scheduler, ("--scheduler",)),
    BadInput("folders-demo-out-is-file", "demo", "demo --out names an existing regular file",
             _demo_into("file"), ("--out",)),
    BadInput("folders-demo-out-below-file", "demo", "demo --out lies below a regular file",
             _demo_into("below-file"), ("plain",)),
    BadInput("folders-demo-foreign-folder", "demo", "demo --out is a folder with other entries, no --overwrite",
             _demo_into("foreign"), ("--out", "--overwrite")),
    Accepted("folders-out-sibling-prefix", "apply",
             "--out is a sibling whose name starts with the L0 folder's (l0-l1 beside l0): not inside it",
             *_acc["prefix"]),
    Accepted("folders-out-parent", "apply", "--out is the parent of the L0 folder (the outputs beside it)",
             *_acc["parent"]),
    Accepted("folders-out-dotdot-sibling", "apply", "--out is spelled L0/../l1 (a sibling reached through L0)",
             *_acc["dotdot"]),
    Accepted("folders-out-link-leads-outside", "apply",
             "--out is a link inside the L0 folder that leads to a folder outside it (judged by its target)",
             *_acc["link-out"]),
    Accepted("folders-ignored-entries", "apply",
             "the L0 folder also holds a hidden .csv, a .txt and a subfolder: only the L0 files are applied",
             _ignored_entries, _ignored_check),
    Accepted("folders-overwrite-rerun", "apply", "a folder run repeated with --overwrite replaces its outputs",
             _overwrite_rerun, _rerun_check),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_folders_catalogue(case, tmp_path):
    run_case(case, tmp_path)
