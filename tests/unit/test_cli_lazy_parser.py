"""A run builds the parser of its own command only (``fluxcal.cli.main.build_parser(argv)``).

The table :data:`fluxcal.cli.main.COMMANDS` (command -> the module that registers it) is checked against
what every module registers; for every command the one-module parser gives the same help, the same
actions and the same namespace as the full parser; a command line that names no command, a group alone
or an unknown command falls back to the full parser (its help and its "invalid choice" error list every
command).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import subprocess
import sys

import pytest

from fluxcal.cli import main as _main_function  # noqa: F401  (the package's main; the module is below)

cli = sys.modules["fluxcal.cli.main"]


def _registered_by(module: str) -> set[str]:
    """The commands (``"apply"``, ``"store import"``) that ``fluxcal.cli.<module>.register`` adds."""
    parser = argparse.ArgumentParser(prog="fluxcal")
    top = parser.add_subparsers(dest="command")
    groups = {name: top.add_parser(name).add_subparsers(dest="subcommand") for name in cli.GROUPS}
    importlib.import_module(f"fluxcal.cli.{module}").register(groups, top)
    out = {name for name in top.choices if name not in cli.GROUPS}
    for name, action in groups.items():
        out |= {f"{name} {sub}" for sub in action.choices}
    return out


def _subparser(parser: argparse.ArgumentParser, command: str) -> argparse.ArgumentParser:
    p = parser
    for word in command.split():
        action = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
        p = action.choices[word]
    return p


def _actions(p: argparse.ArgumentParser) -> list[tuple]:
    return [(type(a).__name__, tuple(a.option_strings), a.dest, repr(a.default), a.nargs, a.required,
             repr(a.choices) if not isinstance(a, argparse._SubParsersAction) else sorted(a.choices), a.help,
             a.metavar, getattr(a.type, "__name__", repr(a.type))) for a in p._actions]


def test_the_table_names_the_module_of_every_command():
    found = {c: m for m in cli.MODULES for c in _registered_by(m)}
    assert found == cli.COMMANDS


def test_a_command_needs_its_own_module_only():
    assert cli.command_modules(["apply", "l0.cdf"]) == ("pipeline",)
    assert cli.command_modules(["store", "import", "--store", "x"]) == ("pipeline",)
    assert cli.command_modules(["simulate", "ground", "--out", "d"]) == ("ground",)
    assert cli.command_modules(["observatory", "adjusted", "fit"]) == ("observatory",)


@pytest.mark.parametrize("argv", [None, [], ["--help"], ["--version"], ["simulate"], ["simulate", "--help"],
                                  ["nope"], ["simulate", "nope"], ["-x", "apply"]])
def test_no_command_a_group_alone_or_an_unknown_command_builds_every_command(argv):
    assert cli.command_modules(argv) == cli.MODULES


@pytest.mark.parametrize("command", sorted(cli.COMMANDS))
def test_the_one_module_parser_is_the_full_parsers_part(command):
    """The command's help (usage, options, defaults, epilog) and its actions are those of the full parser."""
    full = _subparser(cli.build_parser(), command)
    lazy_parser = cli.build_parser([*command.split(), "--help"])
    lazy = _subparser(lazy_parser, command)
    assert lazy.format_help() == full.format_help()
    assert _actions(lazy) == _actions(full)
    if " " in command:  # the group's parser too (its help lists only what the module registers: not shown)
        group = command.split()[0]
        assert _subparser(lazy_parser, group).prog == _subparser(cli.build_parser(), group).prog


@pytest.mark.parametrize("argv", [
    ["apply", "l0.cdf", "--ground", "R.json", "--offsets", "O.json", "--out", "l1.cdf", "--no-progress"],
    ["apply", "dir", "--calibration", "CAL.json", "--out", "out", "--workers", "2", "--format", "nc"],
    ["store", "import", "--store", "s.sqlite", "--ground", "R.json", "--valid-from", "2008-01-01"],
    ["simulate", "telemetry", "--out", "l0.cdf", "--samples", "10", "--noise-nT", "-0"],
    ["coil", "field", "selene-samc-a", "--at", "-1.5,0,6"],
    ["ground", "fit", "campaign.toml", "--out", "R.json", "--json"],
    ["observatory", "adjusted", "fit", "--help"],
])
def test_the_namespace_is_the_full_parsers(argv):
    def parse(parser: argparse.ArgumentParser) -> tuple:
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                ns = vars(parser.parse_args(argv))
            except SystemExit as exc:
                return ("exit", exc.code, out.getvalue(), err.getvalue())
        ns.pop("_group_parser", None)  # a parser object: compared by its prog below
        return ("ok", {k: (v.__qualname__ if callable(v) else v) for k, v in ns.items()})

    assert parse(cli.build_parser(argv)) == parse(cli.build_parser())


@pytest.mark.parametrize("argv", [["apply", "l0.cdf"], ["apply", "l0.cdf", "--out", "x.cdf", "--bogus"],
                                  ["store", "list", "--overwrite"], ["nope"], ["simulate", "nope"]])
def test_usage_errors_are_the_full_parsers(argv):
    def run(parser: argparse.ArgumentParser) -> tuple:
        err = io.StringIO()
        with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as exc:
            parser.parse_args(argv)
        return exc.value.code, err.getvalue()

    assert run(cli.build_parser(argv)) == run(cli.build_parser())


def test_a_run_imports_its_own_commands_module_only():
    """``fluxcal apply ...`` (a usage error here: the parse is all that runs) imports no other command's module."""
    code = ("import sys\nfrom fluxcal.cli.main import main\ntry:\n    main(['apply', 'x.cdf'])\n"
            "except SystemExit as e:\n    assert e.code == 2, e.code\n"
            "print(sorted(m for m in sys.modules if m.startswith('fluxcal.cli.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    loaded = eval(out.stdout.strip().splitlines()[-1])  # a list of module names
    assert "fluxcal.cli.pipeline" in loaded
    others = {f"fluxcal.cli.{m}" for m in cli.MODULES} - {"fluxcal.cli.pipeline"}
    assert others.isdisjoint(loaded)
