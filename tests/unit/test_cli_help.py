"""Every command's --help ends with a worked example (issue 7)."""

from __future__ import annotations

import argparse

import pytest

from fluxcal.cli.main import build_parser
from tests.catalogue.harness import run_cli


def _commands() -> list[tuple[list[str], argparse.ArgumentParser]]:
    out = []

    def walk(prefix: list[str], parser: argparse.ArgumentParser) -> None:
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            out.append((prefix, parser))
        for a in subs:
            for name, p in a.choices.items():
                walk([*prefix, name], p)

    walk([], build_parser())
    return out


COMMANDS = _commands()


def test_the_contract_commands_exist():
    names = {" ".join(c) for c, _ in COMMANDS}
    for c in ("ground fit", "offset fit", "coil field", "coil fit", "inflight budget", "inflight fit", "apply",
              "offset inflight", "scalar fit", "demo", "report"):
        assert c in names, c


@pytest.mark.parametrize("cmd", [c for c, _ in COMMANDS], ids=[" ".join(c) for c, _ in COMMANDS])
def test_help_has_an_example(cmd):
    r = run_cli([*cmd, "--help"])
    assert r.code == 0
    assert "example:" in r.stdout and f"fluxcal {cmd[0]}" in r.stdout.split("example:")[1]
