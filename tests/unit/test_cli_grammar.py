"""One command-line grammar (issue 13, item 4-5): negative numbers, defaults in --help, the README's
commands and every --help example typed exactly as written, the README's "typical run" in a fresh folder.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from fluxcal.cli.main import GROUPS, build_parser
from tests.catalogue.harness import run_cli
from tests.unit.test_cli_help import COMMANDS

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text()


def _parse(argv: list[str]) -> argparse.Namespace:
    """Parse like ``fluxcal`` does; a usage error fails the test with argparse's message."""
    try:
        return build_parser().parse_args(argv)
    except SystemExit as exc:  # pragma: no cover - the failure path
        pytest.fail(f"argparse refused {argv}: exit {exc.code}")


def _help_examples() -> list[tuple[str, str]]:
    out = []
    for cmd, parser in COMMANDS:
        epilog = parser.epilog or ""
        for line in epilog.split("example:", 1)[-1].splitlines():
            line = line.strip()
            if line.startswith("fluxcal "):
                out.append((" ".join(cmd), line))
    return out


EXAMPLES = _help_examples()


@pytest.mark.parametrize("example", [e for _, e in EXAMPLES], ids=[c for c, _ in EXAMPLES])
def test_every_help_example_parses_as_written(example):
    args = _parse(shlex.split(example)[1:])
    assert getattr(args, "func", None) is not None


def _readme_commands() -> list[str]:
    """Every ``fluxcal ...`` command of the README: the table's (optional parts ``[...]`` kept, brackets
    removed) and the code blocks' (continuation lines joined)."""
    cmds = [m.group(1) for m in re.finditer(r"`(fluxcal [^`]+)`", README)]
    for block in re.findall(r"```bash\n(.*?)```", README, re.S):
        text = block.replace("\\\n", " ")
        for line in text.splitlines():
            for part in line.split("&&"):
                part = part.split("#", 1)[0].strip()
                if part.startswith("fluxcal "):
                    cmds.append(part)
    cmds = [re.sub(r"\[([^\]]*)\]", r"\1", c).replace("...", "").strip() for c in cmds]
    return [c for c in cmds if len(c.split()) > 2 or c.split()[1] not in GROUPS]  # "fluxcal simulate ..." names a group


README_COMMANDS = _readme_commands()


def test_the_readme_has_commands():
    assert len(README_COMMANDS) >= 12


@pytest.mark.parametrize("command", README_COMMANDS)
def test_every_readme_command_parses_as_written(command, capsys):
    argv = shlex.split(command)[1:]
    if argv[-1] in ("--help", "-h"):  # a help request: argparse prints the help and exits 0
        with pytest.raises(SystemExit) as exc:
            build_parser().parse_args(argv)
        assert exc.value.code == 0 and "usage:" in capsys.readouterr().out
        return
    args = _parse(argv)
    assert getattr(args, "func", None) is not None


@pytest.mark.parametrize("argv, dest, value", [
    (["coil", "field", "selene-samc-a", "--at", "-1.5,0,6"], "at", "-1.5,0,6"),
    (["coil", "field", "selene-samc-a", "--at", "-1e-3,-2,-3", "--current", "-2.6"], "current", -2.6),
    (["simulate", "solarwind", "--offset", "-0.8,-0.5,1.2", "--out", "x.csv"], "offset", "-0.8,-0.5,1.2"),
    (["inflight", "budget", "--attitude", "-1,0,0"], "attitude", "-1,0,0"),
    (["simulate", "shield", "--out", "f", "--slope", "-.01,0,0"], "slope", "-.01,0,0"),
    (["simulate", "shield", "--out", "f", "--temperatures", "-35,-25,5"], "temperatures", "-35,-25,5"),
    (["simulate", "sensitivity", "--out", "f", "--rotation-deg", "-1"], "rotation_deg", -1.0),
])
def test_negative_numbers_are_values(argv, dest, value):
    assert getattr(_parse(argv), dest) == value


def test_negative_coordinates_compute_the_mirror_field():
    """--at -x,y,z and --at x,y,z of an axisymmetric-free model differ, and both run (exit 0)."""
    import json

    a = run_cli(["coil", "field", "selene-samc-a", "--at", "-1.5,0,6"])
    b = run_cli(["coil", "field", "selene-samc-a", "--at=1.5,0,6"])
    assert a.code == 0 and b.code == 0, (a.stderr, b.stderr)
    assert json.loads(a.stdout)["position_m"] == [-1.5, 0.0, 6.0]
    assert json.loads(a.stdout)["B_nT"] != json.loads(b.stdout)["B_nT"]


def test_an_option_is_still_an_option():
    """The negative-number rule does not swallow a real option after an option that takes a value."""
    r = run_cli(["coil", "field", "selene-samc-a", "--at", "--current"])
    assert r.code == 2 and "--at" in r.stderr


@pytest.mark.parametrize("cmd", [c for c, _ in COMMANDS], ids=[" ".join(c) for c, _ in COMMANDS])
def test_help_shows_every_default(cmd):
    """Every option with a default value (not None, not a flag) says it in --help."""
    parser = dict((" ".join(c), p) for c, p in COMMANDS)[" ".join(cmd)]
    text = parser.format_help()
    if " ".join(cmd) in WRITE_NOTHING:  # --overwrite is refused there, and --help says so
        assert "--overwrite" not in text.split("example:")[0] and "--overwrite is refused" in text
    elif " ".join(cmd) == "store import":
        assert "--overwrite" not in text.split("example:")[0] and "never replaces" in text
    else:
        assert "--overwrite" in text and "missing parent folders are created" in text
    for action in parser._actions:
        if not action.option_strings or action.default in (None, argparse.SUPPRESS) \
                or isinstance(action.default, bool) or action.help == argparse.SUPPRESS:
            continue
        shown = parser._get_formatter()._get_help_string(action) % {"default": action.default}
        assert action.help and "default" in shown.lower(), f"{cmd} {action.option_strings}: no default shown"


#: The commands that write no file: they refuse --overwrite (one line, exit 2) instead of ignoring it.
WRITE_NOTHING = {"info", "calibration show", "store list", "store show", "inflight budget"}


def test_the_commands_that_write_nothing_are_the_ones_without_outputs():
    from fluxcal.cli._safety import OUTPUTS

    written = {" ".join(k for k in key if k) for key in OUTPUTS}
    assert not WRITE_NOTHING & written
    helps = {" ".join(c) for c, p in COMMANDS if "--overwrite is refused" in (p.epilog or "")}
    assert helps == WRITE_NOTHING


@pytest.mark.parametrize("argv, why", [
    (["info", "x.json", "--overwrite"], "writes no file"),
    (["store", "list", "--overwrite"], "writes no file"),
    (["store", "show", "1", "--overwrite"], "writes no file"),
    (["calibration", "show", "CAL.json", "--overwrite"], "writes no file"),
    (["inflight", "budget", "--overwrite"], "writes no file"),
    (["store", "import", "--ground", "R.json", "--overwrite"], "never replaces one"),
    (["coil", "field", "selene-samc-a", "--at", "1,0,0", "--overwrite"], "an output to replace"),
    (["coil", "truncation", "map.toml", "--overwrite"], "an output to replace"),
])
def test_overwrite_where_nothing_is_written_is_refused(argv, why, tmp_path):
    res = run_cli(argv)
    lines = res.stderr.strip().splitlines()
    assert res.code == 2 and len(lines) == 1 and why in lines[0] and "--overwrite" in lines[0], res.stderr
    assert res.stdout == ""


def _typical_run_block() -> str:
    head = README.split("A typical run on real files", 1)[1]
    return re.search(r"```bash\n(.*?)```", head, re.S).group(1)


@pytest.mark.slow
def test_readme_typical_run_on_the_demos_inputs(tmp_path):
    """The README's "typical run" block, executed by bash exactly as written, in the ``inputs`` folder that
    ``fluxcal demo`` wrote (the README names the demo's own file names: shield/campaign.toml, telemetry/)."""
    bindir = Path(sys.executable).parent
    env = {**os.environ, "PATH": f"{bindir}{os.pathsep}{os.environ.get('PATH', '')}", "PYTHONPATH": str(ROOT / "src")}
    pytest.importorskip("matplotlib")
    demo = subprocess.run(["fluxcal", "demo", "--quick", "--out", "demo", "--no-progress"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert demo.returncode == 0, demo.stderr[-3000:]
    inputs = tmp_path / "demo" / "inputs"
    block = _typical_run_block()
    assert "--db" not in block  # one name of the store everywhere: --store
    res = subprocess.run(["bash", "-c", "set -euo pipefail\n" + block], cwd=inputs, env=env, capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    for p in ("cal/RESULT.json", "cal/OFFSETS.json", "cal/ALIGNMENT.json", "cal/calibrations.sqlite",
              "l1/selene_lmag_l0_day_l1.cdf", "report/report.html"):
        assert (inputs / p).is_file(), p
    assert "Table 6" in res.stdout and "MGF-S" in res.stdout  # ground fit --print, the profile's sensor
    import json

    summary = next(json.loads(ln) for ln in res.stdout.splitlines() if ln.startswith('{"files"'))  # apply's JSON
    assert summary["files"] == 1 and summary["records"] > 0


FITS = {
    "ground fit": ["ground", "fit", "{campaign}", "--out", "{root}/o.json"],
    "offset fit": ["offset", "fit", "{shield}", "--out", "{root}/o.json"],
    "offset temperature": ["offset", "temperature", "{sweep}", "--out", "{root}/o.json"],
    "offset inflight": ["offset", "inflight", "{solarwind}", "--out", "{root}/o.json"],
    "scalar fit": ["scalar", "fit", "{scalar}", "--out", "{root}/o.json"],
    "inflight fit": ["inflight", "fit", "{events}", "--out", "{root}/o.json"],
    "coil fit": ["coil", "fit", "{map}", "--degree", "2", "--out", "{root}/o.toml"],
}


def run_fit(fit: str, tmp_path: Path) -> tuple[list[str], object]:
    """Run one of :data:`FITS` on the catalogue's fixtures in ``tmp_path``: ``(argv, CliRun)``, exit 0 checked."""
    from tests.catalogue._fixtures import inputs

    f = inputs(tmp_path)
    argv = [a.format(**{k: str(v) for k, v in f.items()}) for a in FITS[fit]]
    res = run_cli(argv)
    assert res.code == 0, res.stderr
    return argv, res


@pytest.mark.parametrize("fit", list(FITS))
def test_every_fit_prints_a_summary_and_json_prints_the_document(fit, tmp_path):
    import json

    argv, res = run_fit(fit, tmp_path)
    head, *rest = res.stdout.splitlines()
    assert head.endswith(f": {fit}") and rest, res.stdout
    assert "±" in res.stdout, res.stdout  # key numbers with their sigma (offset temperature too)
    if fit in ("offset inflight", "inflight fit"):
        res = run_cli([*argv, "--overwrite", "--json"])
        assert res.code == 0, res.stderr
        assert json.loads(res.stdout) == json.loads(Path(argv[-1]).read_text())


#: Commands that print a document (the fits: their summary, or the document with --json; the others: a JSON
#: document always). Every one of them takes --json; the simulators and demo/report print file names only.
DOCUMENT_COMMANDS = {"coil field", "coil fit", "coil truncation", "ground fit", "offset fit", "offset temperature",
                     "offset inflight", "inflight budget", "inflight fit", "scalar fit", "store import", "store list",
                     "store show", "store export", "simulate telemetry", "calibration show", "observatory absolutes",
                     "observatory adjusted fit", "spin fit", "spin gradiometry", "apply", "info"}


def test_json_wherever_a_document_is_the_output():
    have = {" ".join(c) for c, p in COMMANDS if any("--json" in a.option_strings for a in p._actions)}
    assert have == DOCUMENT_COMMANDS


@pytest.mark.parametrize("argv", [
    ["inflight", "budget", "--current", "2.6", "--samples", "288"],
    ["coil", "field", "selene-samc-a", "--at", "1.5,0,6"],
])
def test_json_on_a_json_only_command_prints_the_same_document(argv):
    import json

    a, b = run_cli(argv), run_cli([*argv, "--json"])
    assert a.code == 0 and b.code == 0, (a.stderr, b.stderr)
    assert json.loads(a.stdout) == json.loads(b.stdout)


@pytest.mark.parametrize("old", ["--db", "--store"])
def test_store_is_the_one_name_and_db_still_works_with_a_warning(old, tmp_path):
    """``--store`` names the store in every command; ``--db`` (the old spelling of the store commands) still
    works, hidden from --help, and says once on stderr that it is deprecated."""
    import json

    from tests.catalogue._fixtures import inputs

    f = inputs(tmp_path)
    db = tmp_path / "new.sqlite"
    res = run_cli(["store", "import", old, db, "--ground", f["ground"], "--offsets", f["offsets"]])
    assert res.code == 0, res.stderr
    assert json.loads(res.stdout)["id"] == 1
    warned = [ln for ln in res.stderr.splitlines() if "deprecated" in ln]
    assert len(warned) == (1 if old == "--db" else 0) and (not warned or "use --store" in warned[0])
    res = run_cli(["store", "show", "1", old, db, "--json"])
    assert res.code == 0 and json.loads(res.stdout)["kinds"] == ["ground", "offsets"], res.stderr
    for sub in ("import", "list", "show", "export"):
        text = dict((" ".join(c), p) for c, p in COMMANDS)[f"store {sub}"].format_help()
        assert "--store" in text and "--db" not in text
