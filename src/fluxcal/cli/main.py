"""Entry point of the ``fluxcal`` command.

Exit status: 0 on success, 2 on bad input (one line on stderr naming the file, the row
or field, what was expected and what was found), 1 on an internal error.  Set
``FLUXCAL_DEBUG=1`` to see the traceback of an internal error.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from collections.abc import Sequence
from typing import NoReturn, TextIO

from fluxcal import __version__
from fluxcal.errors import FluxcalError

__all__ = ["build_parser", "main"]

#: Command groups: name -> help.
GROUPS = {
    "coil": "coil field models (SAM-C): field, fit, simulate a turntable map",
    "ground": "ground calibration: sensitivity, non-orthogonality, coil alignment",
    "offset": "zero offsets: sensor flips in a shield, or in flight from the natural field",
    "inflight": "in-flight alignment from the calibration coils (SAM-C)",
    "scalar": "vector calibration against a scalar reference",
    "store": "the calibration store (history, import, export)",
    "simulate": "simulators of every experiment, with known truth",
}

#: Modules that register commands; each has ``register(groups, top)``.
MODULES = ("coil", "ground", "offset", "inflight", "natural", "pipeline", "demo")


class _OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one stderr line (exit 2), like every other bad input."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """Build the full argument parser."""
    parser = _OneLineParser(
        prog="fluxcal",
        description="Calibrate spacecraft vector fluxgate magnetometers end to end.",
        epilog="example:\n  fluxcal demo --out demo-output",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"fluxcal {__version__}")
    top = parser.add_subparsers(dest="command", metavar="COMMAND")
    groups = {}
    for name, text in GROUPS.items():
        gp = top.add_parser(name, help=text, description=text)
        groups[name] = gp.add_subparsers(dest="subcommand", metavar="SUBCOMMAND")
        gp.set_defaults(func=None, _group_parser=gp)
    for mod in MODULES:
        importlib.import_module(f"fluxcal.cli.{mod}").register(groups, top)
    return parser


def _one_line_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                      file: TextIO | None = None, line: str | None = None) -> None:
    """Show a warning as one stderr line (``fluxcal: warning: Category: text``), not two."""
    text = " ".join(str(message).split())
    print(f"fluxcal: warning: {category.__name__}: {text}", file=file if file is not None else sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``fluxcal`` command; returns the exit status.

    Warnings (ill-conditioned designs, non-convergence) are shown as one stderr line each.
    """
    with warnings.catch_warnings():
        warnings.showwarning = _one_line_warning
        return _main(argv)


def _main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        gp = getattr(args, "_group_parser", parser)
        gp.print_help(sys.stdout)           # the help is information; the error is one stderr line
        print(f"{gp.prog}: error: a command is required (see '{gp.prog} --help')", file=sys.stderr)
        return 2
    try:
        return int(func(args) or 0)
    except FluxcalError as exc:
        print(f"fluxcal: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fluxcal: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # an internal error, not the user's
        if os.environ.get("FLUXCAL_DEBUG"):
            raise
        print(f"fluxcal: internal error: {type(exc).__name__}: {' '.join(str(exc).split())} "
              "(set FLUXCAL_DEBUG=1 for the traceback and please report it)", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
