"""Entry point of the ``fluxcal`` command.

Exit status: 0 on success, 2 on bad input (one line on stderr naming the file, the row
or field, what was expected and what was found), 1 on an internal error.  Set
``FLUXCAL_DEBUG=1`` to see the traceback of an internal error.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import os
import re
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
    "calibration": "calibrations of any fluxgate (IMAP MAG CDF, CAL.json, SELENE documents): show",
    "observatory": "observatory fluxgates: DI-flux absolutes, baselines, adjusted matrices",
    "spin": "spinning spacecraft: calibration from the spin, gradiometry (CONTRACT section 8)",
}

#: Modules that register commands; each has ``register(groups, top)``.
MODULES = ("coil", "ground", "offset", "inflight", "natural", "pipeline", "demo", "info", "calibration",
           "observatory", "spin")

#: The module that registers each command (``"apply"``, ``"store import"``): a run builds the parser of
#: its own command's module only (:func:`build_parser` with ``argv``), not the ~400 options of every
#: command (``tests/unit/test_cli_lazy_parser.py`` checks this table against what the modules register).
COMMANDS = {
    "apply": "pipeline", "store import": "pipeline", "store list": "pipeline", "store show": "pipeline",
    "store export": "pipeline", "simulate telemetry": "pipeline",
    "calibration show": "calibration",
    "coil field": "coil", "coil fit": "coil", "coil truncation": "coil", "simulate coilmap": "coil",
    "demo": "demo", "report": "demo",
    "ground fit": "ground", "simulate ground": "ground",
    "inflight budget": "inflight", "inflight fit": "inflight", "simulate samc": "inflight",
    "info": "info",
    "offset inflight": "natural", "scalar fit": "natural", "simulate scalar": "natural",
    "simulate solarwind": "natural",
    "observatory absolutes": "observatory", "observatory adjusted": "observatory",
    "offset fit": "offset", "offset temperature": "offset", "simulate sensitivity": "offset",
    "simulate shield": "offset",
    "simulate spinner": "spin", "spin fit": "spin", "spin gradiometry": "spin",
}

#: A value that starts with '-' but is a number or a list of numbers (``-1.5,0,6``, ``-1e-3``, ``-inf``):
#: argparse must take it as the option's value, not as an unknown option.
_NEGATIVE_VALUES = re.compile(r"^-(?:\d|\.\d|inf|nan)[\w.,:;+\- ]*$", re.IGNORECASE)


class _OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one stderr line (exit 2), like every other bad input.

    Negative numbers and comma-separated lists of them are values everywhere (``--at -1.5,0,6``).
    """

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_VALUES

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see '{self.prog} --help')\n")

    def _get_formatter(self) -> argparse.HelpFormatter:
        # argparse makes a formatter for every add_argument (its metavar check), and each one asks the
        # terminal for its size (environment and ioctl): ~390 times while the parser is built, a quarter of
        # build_parser's time.  The width is the same as argparse's own (columns - 2), asked once per COLUMNS.
        return self.formatter_class(prog=self.prog, width=_help_width(os.environ.get("COLUMNS")))


@functools.lru_cache(maxsize=8)
def _help_width(columns: str | None) -> int:
    """argparse's help width: the terminal's columns (``COLUMNS`` first) less 2."""
    import shutil

    return shutil.get_terminal_size().columns - 2


def command_modules(argv: Sequence[str] | None) -> tuple[str, ...]:
    """The modules whose commands the parser for ``argv`` needs: the one module that registers the command
    ``argv`` names (:data:`COMMANDS`), or every module (:data:`MODULES`) when ``argv`` is None, names no
    command (``--help``, ``--version``, nothing), a group without its sub-command (the group's help lists
    them all) or a command that does not exist (argparse's error lists the valid choices)."""
    if not argv or argv[0].startswith("-"):
        return MODULES
    key = argv[0]
    if key in GROUPS:
        if len(argv) < 2 or argv[1].startswith("-"):
            return MODULES
        key = f"{key} {argv[1]}"
    mod = COMMANDS.get(key)
    return MODULES if mod is None else (mod,)


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """Build the argument parser: every command's, or (``argv`` given) the one that parses ``argv``.

    With ``argv``, only the module that registers its command (:func:`command_modules`) adds its
    commands: parsing ``argv`` gives the same namespace, help, usage errors and exit status as the full
    parser (a few ms instead of the ~400 options of every command, the fixed cost of every run).
    """
    parser = _OneLineParser(
        prog="fluxcal",
        description="Calibrate spacecraft vector fluxgate magnetometers end to end.",
        epilog="example:\n  fluxcal demo --out demo-output",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"fluxcal {__version__}")
    top = parser.add_subparsers(dest="command", metavar="COMMAND")
    modules = MODULES if argv is None else command_modules(argv)
    groups = _Groups(top)
    if modules == MODULES:
        for name in GROUPS:  # every group, in this order (the help lists them so)
            groups[name]
    for mod in modules:  # a single command's module: only the groups it registers into are made
        importlib.import_module(f"fluxcal.cli.{mod}").register(groups, top)
    from fluxcal.cli._safety import add_fit_options, show_defaults

    add_fit_options(groups)
    show_defaults(parser)
    return parser


class _Groups(dict):
    """The command groups' sub-command actions (``groups["store"]``), each group's parser made on first use."""

    def __init__(self, top: argparse._SubParsersAction) -> None:
        super().__init__()
        self._top = top

    def __missing__(self, name: str) -> argparse._SubParsersAction:
        text = GROUPS[name]
        gp = self._top.add_parser(name, help=text, description=text)
        sub = self[name] = gp.add_subparsers(dest="subcommand", metavar="SUBCOMMAND")
        gp.set_defaults(func=None, _group_parser=gp)
        return sub


def _one_line_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                      file: TextIO | None = None, line: str | None = None) -> None:
    """Show a warning as one stderr line (``fluxcal: warning: Category: text``), not two.

    During a command the lines are held and shown when it succeeds: a refused command prints its one
    error line only (the warnings of a computation that is then refused would only mislead).
    """
    text = " ".join(str(message).split())
    line = f"fluxcal: warning: {category.__name__}: {text}"
    if _HELD and file is None:
        _HELD[-1].append(line)
        return
    print(line, file=file if file is not None else sys.stderr)


#: Warning lines held per running command (a stack: the demo's steps nest).
_HELD: list[list[str]] = []


def main(argv: Sequence[str] | None = None, *, process: bool = False) -> int:
    """Run the ``fluxcal`` command; returns the exit status.

    Warnings (ill-conditioned designs, non-convergence) are shown as one stderr line each.
    ``process``: this is the whole process (:func:`entry`): once the outputs are published, SIGINT and
    SIGTERM stay ignored until the interpreter has exited, so a late Ctrl-C cannot end a finished run
    as "killed by SIGINT".
    """
    with warnings.catch_warnings():
        warnings.showwarning = _one_line_warning
        _HELD.append([])
        try:
            code = _main(argv, process)
        except KeyboardInterrupt:  # Ctrl-C while the parser was being built: nothing was started
            print("fluxcal: interrupted (SIGINT); no output was written", file=sys.stderr)
            code = 130
        finally:
            held = _HELD.pop()
        if code == 0:
            for line in held:
                print(line, file=sys.stderr)
        return code


def entry() -> int:
    """The process entry point (the ``fluxcal`` console script and ``python -m fluxcal``).

    A closed stdout pipe (``fluxcal info X | head -1``) ends the process quietly with status 141
    (128 + SIGPIPE, what a shell reports for a tool ended by the closed pipe), never as bad input.
    Standard-library modules that cdflib imports and a run never uses load only if used, and ``apply``
    runs with one OpenBLAS thread unless the environment says otherwise (:mod:`fluxcal.cli._startup`).
    """
    from fluxcal.cli._startup import defer_unused_modules, single_blas_thread

    defer_unused_modules()
    single_blas_thread(sys.argv[1:])  # before numpy is imported
    code = main(process=True)
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        _quiet_stdout()
        return code or 141
    return code


def _quiet_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush of a closed pipe says nothing."""
    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    except (OSError, ValueError, AttributeError):  # no real stdout file descriptor (captured in a test)
        pass


def _main(argv: Sequence[str] | None = None, process: bool = False) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv)  # the parser of this command only
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        gp = getattr(args, "_group_parser", parser)
        gp.print_help(sys.stdout)           # the help is information; the error is one stderr line
        print(f"{gp.prog}: error: a command is required (see '{gp.prog} --help')", file=sys.stderr)
        return 2
    from fluxcal.cli import _safety

    restore = _safety.install_signal_handlers()
    try:
        with _safety.session_for(args) as session:
            _safety.preflight(args, session)
            with _safety.fit_output(args) as report:
                code = int(func(args) or 0)
            if code != 0:
                raise _safety.Failed(code)
        _safety.hold_interrupts()  # the outputs are published: an interrupt can no longer undo them
        report()  # after the outputs are published: the fit's summary (or --json document)
        return code
    except _safety.Failed as exc:
        return exc.code
    except BrokenPipeError:  # the reader of stdout went away (`fluxcal info X | head -1`): end quietly
        _quiet_stdout()
        return 141
    except FluxcalError as exc:
        if getattr(exc, "keep_outputs", False) and _HELD:  # the outputs written are published: their warnings too
            for line in _HELD[-1]:
                print(line, file=sys.stderr)
            _HELD[-1].clear()
        for line in getattr(exc, "lines", ()):  # a partial failure (a folder run): one line per refused input
            print(f"fluxcal: error: {' '.join(str(line).split())}", file=sys.stderr)
        print(f"fluxcal: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        from fluxcal.io.guard import interrupt_note

        print(f"fluxcal: interrupted ({_safety.signal_name(exc)}); {interrupt_note()}", file=sys.stderr)
        return _safety.interrupt_status(exc)
    except Exception as exc:
        msg = _safety.bad_input_message(exc, args)
        if msg is not None and not os.environ.get("FLUXCAL_DEBUG"):
            print(f"fluxcal: error: {msg}", file=sys.stderr)
            return 2
        if os.environ.get("FLUXCAL_DEBUG"):
            raise
        # an internal error, not the user's
        print(f"fluxcal: internal error: {type(exc).__name__}: {' '.join(str(exc).split())} "
              "(set FLUXCAL_DEBUG=1 for the traceback and please report it)", file=sys.stderr)
        return 1
    finally:
        from fluxcal.io import guard

        if not (process and guard.publishing_state() == "published"):
            restore()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(entry())
