"""Bad-input catalogue, issue 13: never destroy, refuse the unbounded, one grammar.

Every case runs in-process through the harness (exit 2, one line, no traceback, no output or
temporary left, every input's sha256 unchanged, within 60 s). Cases are generated per command
from one table so that every command with an output meets every output rule:

- the output is an input of the same command (by inode: also through a symlink, also with --overwrite);
- the output is a device node (/dev/null), a FIFO, or an existing folder;
- the output exists and --overwrite is not given;
- the output's folder cannot be created (a regular file is in the way);
- an input is not a regular file (a FIFO would block for ever, /dev/zero never ends).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.catalogue._fixtures import inputs
from tests.catalogue.harness import BadInput, run_case

Build = Callable[[Path], tuple[list[str], list[Path]]]

#: command -> (argv before --out with {name} placeholders of tests/catalogue/_fixtures.FILES,
#:             output name, the input an output may collide with (a FILES name) or None)
FILE_COMMANDS: dict[str, tuple[list[str], str, str | None]] = {
    "ground fit": (["ground", "fit", "{campaign}"], "RESULT2.json", "campaign"),
    "offset fit": (["offset", "fit", "{shield}", "--ground", "{ground}"], "OFF2.json", "ground"),
    "offset temperature": (["offset", "temperature", "{sweep}"], "sens.json", "sweep"),
    "offset inflight": (["offset", "inflight", "{solarwind}"], "OFF3.json", "solarwind"),
    "scalar fit": (["scalar", "fit", "{scalar}"], "SCALAR.json", "scalar"),
    "inflight fit": (["inflight", "fit", "{events}"], "AL2.json", "events"),
    "coil fit": (["coil", "fit", "{map}", "--degree", "2"], "model2.toml", "map"),
    "coil truncation": (["coil", "truncation", "{map}", "--max-degree", "2"], "trunc.json", "map"),
    "coil field": (["coil", "field", "{model}", "--at", "-1.5,0,6"], "field.json", "model"),
    "apply": (["apply", "{l0}", "--ground", "{ground}", "--offsets", "{offsets}", "--alignment", "{alignment}"],
              "l1.cdf", "l0"),
    "simulate samc": (["simulate", "samc", "--events", "2"], "ev2.csv", None),
    "simulate solarwind": (["simulate", "solarwind", "--duration-s", "600"], "sw2.csv", None),
    "simulate scalar": (["simulate", "scalar", "--samples", "100"], "sc2.csv", None),
    "simulate telemetry": (["simulate", "telemetry", "--samples", "100", "--calibration-dir", "{root}/calx"],
                           "l0b.csv", None),
}


def _fill(argv: list[str], f: dict[str, Path]) -> list[str]:
    return [a.format(**{k: str(v) for k, v in f.items()}) for a in argv]


def _case_argv(command: str, tmp: Path, out: str | Path, extra: tuple[str, ...] = ()) -> tuple[list[str], dict]:
    argv, _, _ = FILE_COMMANDS[command]
    f = inputs(tmp)
    if command == "simulate telemetry":
        (tmp / "calx").mkdir(exist_ok=True)
    return [*_fill(argv, f), "--out", str(out), *extra], f


def _out_is_input(command: str, overwrite: bool, link: bool = False) -> Build:
    def build(tmp: Path):
        _, _, inp = FILE_COMMANDS[command]
        f = inputs(tmp)
        target = f[inp]
        if link:
            target = tmp / ("link" + f[inp].suffix)
            target.symlink_to(f[inp])
        argv, _ = _case_argv(command, tmp, target, ("--overwrite",) if overwrite else ())
        return argv, []
    return build


def _out_special(command: str, kind: str) -> Build:
    def build(tmp: Path):
        _, name, _ = FILE_COMMANDS[command]
        if kind == "devnull":
            out = Path("/dev/null")
        elif kind == "fifo":
            out = tmp / name
            os.mkfifo(out)
        elif kind == "folder":
            out = tmp / name
            out.mkdir()
        elif kind == "existing":
            out = tmp / name
            out.write_text("a user's file that must survive\n")
        elif kind == "below-file":
            (tmp / "plain").write_text("a file, not a folder\n")
            out = tmp / "plain" / "sub" / name
        else:
            raise ValueError(kind)
        argv, _ = _case_argv(command, tmp, out, ("--overwrite",) if kind in ("devnull", "fifo", "folder") else ())
        return argv, [out] if kind == "below-file" else []
    return build


_SPECIAL = {
    "devnull": ("--out /dev/null (a device node) even with --overwrite", ("/dev/null", "device node")),
    "fifo": ("--out naming a FIFO even with --overwrite", ("FIFO",)),
    "folder": ("--out naming an existing folder even with --overwrite", ("folder",)),
    "existing": ("--out naming an existing file, no --overwrite", ("existing file", "--overwrite")),
    "below-file": ("--out below a regular file (its folder cannot be created)", ("plain", "is a file")),
}


def _output_cases() -> list[BadInput]:
    cases = []
    for command, (_, _, inp) in FILE_COMMANDS.items():
        slug = command.replace(" ", "-")
        if inp is not None:
            cases.append(BadInput(f"{slug}-out-is-input", command, "--out naming the command's own input",
                                  _out_is_input(command, False), ("is the input",)))
            cases.append(BadInput(f"{slug}-out-is-input-overwrite", command,
                                  "--out naming the command's own input, with --overwrite",
                                  _out_is_input(command, True), ("is the input",)))
            cases.append(BadInput(f"{slug}-out-links-to-input", command,
                                  "--out a symlink to the command's own input, with --overwrite",
                                  _out_is_input(command, True, link=True), ("is the input",)))
        for kind, (desc, expect) in _SPECIAL.items():
            cases.append(BadInput(f"{slug}-out-{kind}", command, desc, _out_special(command, kind), expect))
    return cases


# --------------------------------------------------------------------------- non-regular inputs
#: command -> (argv, the FILES name of the input to replace, output name)
INPUT_COMMANDS: dict[str, tuple[list[str], str, str]] = {
    "ground fit": (["ground", "fit", "{campaign}"], "campaign", "R.json"),
    "offset fit": (["offset", "fit", "{shield}"], "shield", "O.json"),
    "offset fit --ground": (["offset", "fit", "{shield}", "--ground", "{ground}"], "ground", "O.json"),
    "offset temperature": (["offset", "temperature", "{sweep}"], "sweep", "S.json"),
    "offset inflight": (["offset", "inflight", "{solarwind}"], "solarwind", "O.json"),
    "scalar fit": (["scalar", "fit", "{scalar}"], "scalar", "S.json"),
    "inflight fit": (["inflight", "fit", "{events}"], "events", "A.json"),
    "coil fit": (["coil", "fit", "{map}", "--degree", "2"], "map", "m.toml"),
    "coil truncation": (["coil", "truncation", "{map}"], "map", "t.json"),
    "coil field": (["coil", "field", "{model}", "--at", "1,2,3"], "model", "f.json"),
    "apply": (["apply", "{l0}", "--ground", "{ground}", "--offsets", "{offsets}"], "l0", "l1.cdf"),
    "apply --ground": (["apply", "{l0}", "--ground", "{ground}", "--offsets", "{offsets}"], "ground", "l1.cdf"),
    "apply --offsets": (["apply", "{l0}", "--ground", "{ground}", "--offsets", "{offsets}"], "offsets", "l1.cdf"),
    "apply --alignment": (["apply", "{l0}", "--ground", "{ground}", "--offsets", "{offsets}", "--alignment",
                           "{alignment}"], "alignment", "l1.cdf"),
    "apply --store": (["apply", "{l0}", "--store", "{db}"], "db", "l1.cdf"),
    "store import --ground": (["store", "import", "--db", "{root}/new.sqlite", "--ground", "{ground}", "--offsets",
                               "{offsets}"], "ground", ""),
    "store import --offsets": (["store", "import", "--db", "{root}/new.sqlite", "--ground", "{ground}", "--offsets",
                                "{offsets}"], "offsets", ""),
    "store list": (["store", "list", "--db", "{db}"], "db", ""),
    "info": (["info", "{ground}"], "ground", ""),
    "report --ground": (["report", "--ground", "{ground}"], "ground", "rep"),
    "scalar fit --prior": (["scalar", "fit", "{scalar}", "--prior", "{ground}"], "ground", "S.json"),
    "offset inflight --previous": (["offset", "inflight", "{solarwind}", "--previous", "{offsets}"], "offsets",
                                   "O.json"),
}


def _nonregular_input(command: str, kind: str) -> Build:
    def build(tmp: Path):
        argv, name, out = INPUT_COMMANDS[command]
        f = inputs(tmp)
        if kind == "fifo":
            special = tmp / ("pipe" + f[name].suffix)
            os.mkfifo(special)
        else:
            special = Path(f"/dev/{kind}")
        f = {**f, name: special}
        full = _fill(argv, f)
        outs: list[Path] = []
        if out:
            full += ["--out", str(tmp / out)]
            outs = [tmp / out]
        if command.startswith("store import"):
            outs = [tmp / "new.sqlite"]
        return full, outs
    return build


def _input_cases() -> list[BadInput]:
    cases = []
    kinds = {"fifo": ("a FIFO (named pipe) as input: refused at once, never blocks", ("FIFO",)),
             "zero": ("/dev/zero as input: refused at once, never read", ("/dev/zero", "device node")),
             "null": ("/dev/null as input (a device node, not an empty file)", ("/dev/null", "device node"))}
    for command in INPUT_COMMANDS:
        slug = command.replace(" ", "-").replace("--", "")
        for kind, (desc, expect) in kinds.items():
            if kind == "null" and command not in ("ground fit", "apply", "inflight fit", "store import --ground"):
                continue
            cases.append(BadInput(f"{slug}-input-{kind}", command, desc, _nonregular_input(command, kind), expect))
    return cases


def _out_is_nested_input(command: str) -> Build:
    """The output is a file the command reads through another input (the data CSV a campaign names)."""
    def build(tmp: Path):
        f = inputs(tmp)
        argv, target = {
            "ground fit": (["ground", "fit", str(f["campaign"])], f["ground_csv"]),
            "offset fit": (["offset", "fit", str(f["shield"])], f["shield_csv"]),
            "offset temperature": (["offset", "temperature", str(f["sweep"])], f["sweep_csv"]),
            "coil truncation": (["coil", "truncation", str(f["map"]), "--max-degree", "2"], f["map_csv"]),
        }[command]
        return [*argv, "--out", str(target), "--overwrite"], []
    return build


CASES = [*_output_cases(), *_input_cases(),
         *[BadInput(f"{c.replace(' ', '-')}-out-is-nested-input", c,
                    "--out naming the data CSV its campaign file reads, with --overwrite",
                    _out_is_nested_input(c), ("is the input",))
           for c in ("ground fit", "offset fit", "offset temperature", "coil truncation")]]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_safety_case(case, tmp_path):
    run_case(case, tmp_path)
