"""Progress bars of the long-running commands (issue 13): a known total on stderr with ``--progress``,
nothing without it when stderr is not a terminal (the default output of scripts and tests is unchanged).

One case per command kind: simulators (samples), fits (steps), the report (steps), ``apply`` (records of
one file; files of a folder) and the demo (its steps, with the steps replaced by two trivial ones).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from tqdm import tqdm

from tests.catalogue.harness import run_cli

BAR = re.compile(r"(\S+)/(\S+) \[")


def _final_counts(stderr: str) -> list[tuple[str, str]]:
    """``(n, total)`` of every bar frame tqdm drew (frames are separated by carriage returns)."""
    return BAR.findall(stderr)


def _assert_complete_bar(stderr: str, total: str) -> None:
    frames = _final_counts(stderr)
    assert frames, f"no progress bar on stderr: {stderr!r}"
    assert all(t == total for _, t in frames), f"a bar without the total {total}: {frames}"
    assert frames[-1] == (total, total), f"the bar did not reach its total: {frames[-1]}"
    assert "<" in stderr, "no ETA field ([elapsed<remaining])"


def _run(argv: list[str], progress: bool) -> tuple[str, str]:
    res = run_cli([*argv, "--progress" if progress else "--no-progress"])
    assert res.code == 0, res.stderr
    return res.stdout, res.stderr


def _no_bar(stderr: str) -> None:
    assert not _final_counts(stderr) and "\r" not in stderr, f"a bar without --progress: {stderr!r}"


def test_simulate_telemetry_bar_counts_every_sample(tmp_path: Path) -> None:
    argv = ["simulate", "telemetry", "--out", tmp_path / "l0.csv", "--samples", "5000", "--seed", "1",
            "--calibration-dir", tmp_path]
    out, err = _run(argv, True)
    assert json.loads(out)["samples"] == 5000
    _assert_complete_bar(err, tqdm.format_sizeof(5000))
    # the same command again, without a bar, writes the same bytes (the bar changes nothing else)
    first = (tmp_path / "l0.csv").read_bytes()
    _, err = _run([*argv, "--overwrite"], False)
    _no_bar(err)
    assert (tmp_path / "l0.csv").read_bytes() == first


def test_simulate_samc_bar_counts_every_sample(tmp_path: Path) -> None:
    out, err = _run(["simulate", "samc", "--out", tmp_path / "EVENTS.csv", "--events", "3", "--seed", "1"], True)
    n = int(re.search(r"(\d+) samples", out).group(1))
    assert n > 0
    _assert_complete_bar(err, tqdm.format_sizeof(n))
    rows = (tmp_path / "EVENTS.csv").read_text().count("\n") - 1
    assert rows == n


@pytest.fixture(scope="module")
def events(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("events")
    res = run_cli(["simulate", "samc", "--out", d / "EVENTS.csv", "--events", "8", "--seed", "2"])
    assert res.code == 0, res.stderr
    return d / "EVENTS.csv"


def test_inflight_fit_bar_has_its_steps(events: Path, tmp_path: Path) -> None:
    _, err = _run(["inflight", "fit", events, "--out", tmp_path / "ALIGNMENT.json"], True)
    _assert_complete_bar(err, "2")
    _, err = _run(["inflight", "fit", events, "--out", tmp_path / "A2.json"], False)
    _no_bar(err)


def test_offset_inflight_bar_has_its_steps(tmp_path: Path) -> None:
    sw = tmp_path / "sw.csv"
    _, err = _run(["simulate", "solarwind", "--duration-s", "7200", "--out", sw, "--seed", "3"], True)
    _assert_complete_bar(err, "2")
    _, err = _run(["offset", "inflight", sw, "--out", tmp_path / "O.json"], True)
    _assert_complete_bar(err, "2")
    _, err = _run(["offset", "inflight", sw, "--out", tmp_path / "O2.json"], False)
    _no_bar(err)


def test_scalar_fit_bar_has_its_steps(tmp_path: Path) -> None:
    sc = tmp_path / "sc.csv"
    _, err = _run(["simulate", "scalar", "--out", sc, "--samples", "2000", "--seed", "4"], True)
    _assert_complete_bar(err, "2")
    _, err = _run(["scalar", "fit", sc, "--out", tmp_path / "S.json"], True)
    _assert_complete_bar(err, "2")


def test_report_bar_has_its_steps(events: Path, tmp_path: Path) -> None:
    al = tmp_path / "ALIGNMENT.json"
    assert run_cli(["inflight", "fit", events, "--out", al]).code == 0
    _, err = _run(["report", "--alignment", al, "--out", tmp_path / "report"], True)
    _assert_complete_bar(err, "3")
    assert (tmp_path / "report" / "report.html").is_file()


def _l0_folder(tmp_path: Path, n: int) -> Path:
    d = tmp_path / "l0"
    d.mkdir()
    for i in range(n):
        res = run_cli(["simulate", "telemetry", "--out", d / f"day{i}.csv", "--samples", "300", "--seed", str(i),
                       "--calibration-dir", tmp_path, "--overwrite"])
        assert res.code == 0, res.stderr
    return d


def test_apply_folder_bar_counts_files_and_file_bar_records(tmp_path: Path) -> None:
    d = _l0_folder(tmp_path, 3)
    cal = ["--ground", tmp_path / "RESULT.json", "--offsets", tmp_path / "OFFSETS.json", "--alignment",
           tmp_path / "ALIGNMENT.json"]
    (tmp_path / "l1").mkdir()
    _, err = _run(["apply", d, *cal, "--out", tmp_path / "l1", "--format", "csv", "--workers", "1"], True)
    frames = [f for f in _final_counts(err) if f[1] == "3"]
    assert frames and frames[-1] == ("3", "3"), err
    _, err = _run(["apply", d / "day0.csv", *cal, "--out", tmp_path / "one.csv"], True)
    assert _final_counts(err), err  # a total (estimated from the size for a CSV, corrected at the end)


def test_demo_bar_has_its_steps(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                capsys: pytest.CaptureFixture[str]) -> None:
    """The demo's bar over its steps (the steps are replaced by trivial ones: the real demo is tested
    in test_demo.py)."""
    import fluxcal.demo as demo

    seen: list[str] = []
    monkeypatch.setattr(demo, "STEPS", [("one", lambda ctx: seen.append("one")),
                                        ("two", lambda ctx: seen.append("two"))])
    res = demo.run_demo(tmp_path / "d", quick=True, progress=True)
    assert seen == ["one", "two"] and res.report.is_file()
    _assert_complete_bar(capsys.readouterr().err, "2")
    demo.run_demo(tmp_path / "e", quick=True, progress=False)
    _no_bar(capsys.readouterr().err)
    import argparse

    from fluxcal.cli._progress import wanted

    assert wanted(argparse.Namespace(progress=True)) and not wanted(argparse.Namespace(progress=False))
    assert not wanted(argparse.Namespace(progress=None))  # pytest's stderr is no terminal


def test_apply_imap_bar_counts_the_l1a_records(tmp_path: Path) -> None:
    import numpy as np

    from fluxcal.calibration.imap import builtin_calibration_path
    from tests.imap_fixtures import write_imap_l1a

    vec = np.array([[1, 2, 3, 0], [4, 5, 6, 1], [7, 8, 9, 2], [10, 11, 12, 3], [1, 1, 1, 0]])
    l1a = write_imap_l1a(tmp_path / "l1a.cdf", vec)
    argv = ["apply", l1a, "--calibration", builtin_calibration_path(), "--out", tmp_path / "l1b.csv"]
    out, err = _run(argv, True)
    assert json.loads(out)["records"] == 5
    _assert_complete_bar(err, tqdm.format_sizeof(5))  # unit_scale: "5.00/5.00"
    _, err = _run([*argv, "--overwrite"], False)
    _no_bar(err)


#: Every command that runs a fit, a simulation or a reduction that can take more than a few seconds; the
#: rest (coil field, inflight budget, store list/show/export/import, calibration show, info) answer at once.
LONG = {"coil fit", "coil truncation", "ground fit", "offset fit", "offset temperature", "offset inflight",
        "inflight fit", "scalar fit", "simulate coilmap", "simulate ground", "simulate shield",
        "simulate sensitivity", "simulate samc", "simulate solarwind", "simulate scalar", "simulate telemetry",
        "simulate spinner", "observatory absolutes", "observatory adjusted fit", "spin fit", "spin gradiometry",
        "apply", "demo", "report"}


def test_every_long_step_has_progress():
    from tests.unit.test_cli_help import COMMANDS

    have = {" ".join(c) for c, p in COMMANDS if any("--progress" in a.option_strings for a in p._actions)}
    assert have == LONG


@pytest.mark.parametrize("name, argv, steps", [
    ("ground fit", ["ground", "fit", "{campaign}", "--out", "{root}/R2.json"], "3"),
    ("offset fit", ["offset", "fit", "{shield}", "--out", "{root}/O2.json"], "3"),
    ("offset temperature", ["offset", "temperature", "{sweep}", "--out", "{root}/S2.json"], "3"),
    ("coil fit", ["coil", "fit", "{map}", "--degree", "2", "--out", "{root}/m2.toml"], "2"),
    ("coil truncation", ["coil", "truncation", "{map}", "--max-degree", "3"], "3"),
    ("simulate ground", ["simulate", "ground", "--out", "{root}/g2", "--samples-per-level", "4", "--ranges", "0"],
     "2"),
    ("simulate shield", ["simulate", "shield", "--out", "{root}/sh2", "--ranges", "0", "--samples", "2",
                         "--temperatures", "10,20"], "2"),
    ("simulate sensitivity", ["simulate", "sensitivity", "--out", "{root}/sw2", "--samples", "4"], "2"),
    ("simulate coilmap", ["simulate", "coilmap", "--out", "{root}/cm2"], "2"),
])
def test_the_new_bars_reach_their_total(name, argv, steps, tmp_path):
    from tests.catalogue._fixtures import inputs

    f = {k: str(v) for k, v in inputs(tmp_path).items()}
    full = [a.format(**f) for a in argv]
    _, err = _run(full, True)
    _assert_complete_bar(err, steps)
    assert name in err
