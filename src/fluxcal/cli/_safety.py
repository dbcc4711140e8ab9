"""What every command does before and around its work: the output rules, bounded inputs, signals.

- :func:`preflight` sorts the parsed arguments into inputs and outputs (the table :data:`OUTPUTS`),
  refuses non-regular inputs (FIFOs, ``/dev/zero``) and oversized documents before anything is read,
  and checks every named output by the rules of :mod:`fluxcal.io.guard` before any work is done
  (an output that is an input, a device node, an existing file without ``--overwrite``).
- :func:`session_for` opens the :class:`~fluxcal.io.guard.OutputSession` in which the command's
  outputs are published together at its end, or not at all.
- :func:`install_signal_handlers`: SIGTERM ends a run like Ctrl-C (SIGINT) does — the temporary files
  are removed, no output is published, exit status 130 (SIGINT) or 143 (SIGTERM). Should the run not
  unwind within :data:`GRACE_S` seconds (a C extension holding the interpreter), the temporary files
  are removed and the process exits at once.
- :func:`bad_input_message`: the exceptions that bad or degenerate input raises from the numerical
  and storage libraries (RecursionError, OverflowError, MemoryError, LinAlgError, sqlite3 errors,
  OSError, ValueError) become one ``fluxcal: error:`` line and exit 2, naming the command's input.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

from fluxcal.errors import InputError
from fluxcal.io import guard
from fluxcal.io.limits import MAX_DOCUMENT_BYTES, check_input_path

__all__ = ["GRACE_S", "OUTPUTS", "Failed", "bad_input_message", "hold_interrupts", "install_signal_handlers",
           "interrupt_status",
           "preflight", "session_for", "signal_name"]

#: Seconds a run has to unwind after SIGINT/SIGTERM before it is ended at once.
GRACE_S = 10.0

#: Output options per command: (file options, folder options). Every other path-valued option is an input.
#: ``--out`` is the primary output *file* of every fit and of the file simulators, and a *folder* for the
#: commands that write a set of files (``simulate ground|shield|sensitivity|coilmap``, ``report``, ``demo``,
#: ``store export``, and ``apply`` when L0 is a folder).
OUTPUTS: dict[tuple[str, str | None], tuple[tuple[str, ...], tuple[str, ...]]] = {
    ("ground", "fit"): (("out",), ()),
    ("offset", "fit"): (("out",), ()),
    ("offset", "temperature"): (("out",), ()),
    ("offset", "inflight"): (("out",), ()),
    ("scalar", "fit"): (("out",), ()),
    ("inflight", "fit"): (("out",), ()),
    ("coil", "field"): (("out",), ()),
    ("coil", "fit"): (("out", "summary"), ()),
    ("coil", "truncation"): (("out",), ()),
    ("apply", None): (("out",), ()),
    ("store", "export"): ((), ("out",)),
    ("simulate", "ground"): ((), ("out",)),
    ("simulate", "shield"): ((), ("out",)),
    ("simulate", "sensitivity"): ((), ("out",)),
    ("simulate", "coilmap"): ((), ("out",)),
    ("simulate", "samc"): (("out", "truth"), ()),
    ("simulate", "solarwind"): (("out", "truth"), ()),
    ("simulate", "scalar"): (("out", "truth"), ()),
    ("simulate", "spinner"): ((), ("out",)),
    ("spin", "gradiometry"): (("out", "apply_out"), ()),
    ("simulate", "telemetry"): (("out", "truth"), ("calibration_dir",)),
    ("demo", None): ((), ("out",)),
    ("report", None): ((), ("out",)),
    ("observatory", "absolutes"): (("out", "ibfv"), ()),
}

#: Options that are never paths (their values are not checked as inputs).
_NOT_PATHS = {"command", "subcommand", "func", "_group_parser", "instrument", "scheduler", "format", "loss",
              "method", "combine", "frame", "covariance", "name", "note", "title", "start", "valid_from",
              "valid_to", "free", "hold", "ranges", "setups", "orientations", "gain_axis", "alignment_source",
              "field", "scalar", "magnetometers", "at", "attitude", "offset", "offsets_nT", "slope", "residual",
              "temperatures", "drift_deg", "offset_deg", "offset_m"}
_DOCUMENT_SUFFIXES = (".json", ".toml")


class Failed(Exception):
    """A command returned a non-zero status: its outputs are not published."""

    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


class Terminated(KeyboardInterrupt):
    """SIGTERM, unwound like Ctrl-C."""


def command_key(args: argparse.Namespace) -> tuple[str, str | None]:
    """``("ground", "fit")``, ``("apply", None)``, ..."""
    return (str(getattr(args, "command", "")), getattr(args, "subcommand", None))


def _outputs(args: argparse.Namespace) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
    key = command_key(args)
    files, folders = OUTPUTS.get(key, (("out",), ()))
    if key == ("apply", None) and getattr(args, "l0", None) and Path(args.l0).is_dir():
        files, folders = (), ("out",)
    f = [(d, str(getattr(args, d))) for d in files if getattr(args, d, None)]
    g = [(d, str(getattr(args, d))) for d in folders if getattr(args, d, None)]
    return f, g


def _option(dest: str) -> str:
    return "--" + dest.replace("_", "-")


def _input_values(args: argparse.Namespace, outputs: set[str]) -> Iterator[tuple[str, str]]:
    for dest, value in vars(args).items():
        if dest in outputs or dest in _NOT_PATHS or dest.startswith("_"):
            continue
        values = value if isinstance(value, list) else [value]
        for v in values:
            if not isinstance(v, (str, os.PathLike)):
                continue
            text = str(v)
            if dest == "coil_model" and "=" in text:
                text = text.split("=", 1)[1]
            if text:
                yield dest, text


@contextlib.contextmanager
def session_for(args: argparse.Namespace) -> Iterator[guard.OutputSession]:
    """The output session of one command (nested runs, e.g. the demo's steps, inherit ``--overwrite``)."""
    parent = guard.current_session()
    overwrite = bool(getattr(args, "overwrite", False)) or (parent is not None and parent.overwrite)
    key = command_key(args)
    defer = key != ("demo", None)  # the demo reads back what its steps wrote
    with guard.OutputSession(overwrite=overwrite, defer=defer) as s:
        yield s


def preflight(args: argparse.Namespace, session: guard.OutputSession) -> None:
    """Check inputs and named outputs before any work (see the module docstring).

    Raises
    ------
    InputError
        A non-regular or oversized input, or an output the rules refuse.
    """
    files, folders = _outputs(args)
    if getattr(args, "overwrite", False) is True and not files and not folders:  # never silently ignored
        named = [_option(d) for d in OUTPUTS.get(command_key(args), (("out",), ()))[0]]
        raise InputError("--overwrite", None, f"an output to replace ({' or '.join(named) or '--out'} names none "
                         "here)", "no output named", "drop --overwrite, or name the output")
    out_dests = {d for d, _ in files} | {d for d, _ in folders}
    for dest, text in _input_values(args, out_dests):
        p = Path(text)
        if not os.path.lexists(p):
            continue
        check_input_path(p, _option(dest) if dest not in ("campaign", "l0", "events", "data", "map", "sweep",
                                                          "model", "file") else None)
        if p.suffix.lower() in _DOCUMENT_SUFFIXES and p.is_file() and p.stat().st_size > MAX_DOCUMENT_BYTES:
            raise InputError(str(p), None, f"a document of at most {MAX_DOCUMENT_BYTES // 2 ** 20} MiB",
                             f"{p.stat().st_size} bytes")
        session.add_input(p)
    for dest, text in files:
        if text.endswith(os.sep) or (os.path.isdir(text) and not os.path.islink(text)):
            raise InputError(_option(dest), None, "an output file name", f"the folder {text!r}",
                             "name the file, e.g. --out results/RESULT.json")
        target = guard.check_output(text, _option(dest) if dest != "out" else None, opening=False)
        session.planned.append(target)
    if command_key(args) == ("apply", None) and folders:  # an L0 folder: its outputs beside it, never inside
        guard.check_out_folder(args.l0, folders[0][1])
    for dest, text in folders:
        guard.prepare_folder(text, _option(dest))
    if command_key(args) == ("demo", None) and folders:
        _demo_folder(Path(folders[0][1]), session)


def _demo_folder(out: Path, session: guard.OutputSession) -> None:
    """The demo owns its folder: a new or empty one, a previous demo output, or any with --overwrite."""
    entries = [p.name for p in out.iterdir()] if out.is_dir() else []
    previous = (out / "summary.json").is_file() and (out / "inputs").is_dir()
    if entries and not previous and not session.overwrite:
        raise InputError("--out", None, "a new or empty folder, or an earlier demo output",
                         f"the folder {str(out)!r} with {len(entries)} other entries",
                         "give --overwrite to write into it, or choose another --out")
    session.overwrite = True  # the demo replaces its own earlier outputs


# --------------------------------------------------------------------------- signals
_INTERRUPTS = {signal.SIGINT: 130, signal.SIGTERM: 143}


def signal_name(exc: BaseException) -> str:
    return "SIGTERM" if isinstance(exc, Terminated) else "SIGINT"


def interrupt_status(exc: BaseException) -> int:
    return 143 if isinstance(exc, Terminated) else 130


def _hard_exit(code: int) -> None:
    guard.remove_live_temporaries()
    s = guard.current_session()
    if s is not None:
        with contextlib.suppress(Exception):
            s.rollback()
    with contextlib.suppress(Exception):
        sys.stderr.write(f"fluxcal: interrupted; {guard.interrupt_note()}\n")
        sys.stderr.flush()
    os._exit(code)


def install_signal_handlers() -> Callable[[], None]:
    """SIGINT and SIGTERM raise in the main thread (unwinding removes temporaries); returns the undo."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = {}
    fired = {"n": 0}

    def handler(signum, frame):
        if guard.publishing_state() is not None:  # the outputs are being or have been put in place: finish
            return
        code = _INTERRUPTS.get(signum, 130)
        held = guard.defer_interrupt(signum)  # a start-up that must not be cut in half (a dask cluster)
        if held == "deferred":
            return  # raised again when it is complete, so that the run closes what it started
        if held == "again":
            _hard_exit(code)
        fired["n"] += 1
        if fired["n"] > 1:
            _hard_exit(code)
        timer = threading.Timer(GRACE_S, _hard_exit, args=(code,))
        timer.daemon = True
        timer.start()
        raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()

    for sig in _INTERRUPTS:
        try:
            previous[sig] = signal.signal(sig, handler)
        except (ValueError, OSError):
            pass

    def restore() -> None:
        for sig, h in previous.items():
            with contextlib.suppress(ValueError, OSError, TypeError):
                signal.signal(sig, h)

    return restore


def hold_interrupts() -> None:
    """Ignore SIGINT/SIGTERM from here on (main thread only): called once every output is in place, so that an
    interrupt arriving during the closing summary cannot report a published run as "no output was written".
    The handlers of :func:`install_signal_handlers` are put back by its undo function."""
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in _INTERRUPTS:
        with contextlib.suppress(ValueError, OSError, TypeError):
            signal.signal(sig, signal.SIG_IGN)


# --------------------------------------------------------------------------- exceptions
def _source(args: argparse.Namespace) -> str:
    for dest in ("campaign", "l0", "events", "data", "map", "sweep", "model", "file", "store"):
        v = getattr(args, dest, None)
        if v:
            return str(v)
    key = command_key(args)
    return "fluxcal " + " ".join(k for k in key if k)


def bad_input_message(exc: BaseException, args: argparse.Namespace) -> str | None:
    """The one-line message for an exception that bad input causes, or None for an internal error."""
    import sqlite3

    import numpy as np

    src = _source(args)
    text = " ".join(str(exc).split())[:300]
    name = type(exc).__name__
    if isinstance(exc, sqlite3.Error):
        db = getattr(args, "store", None) or src
        return str(InputError(str(db), None, "an intact calibration store that no other process holds locked",
                              f"{name}: {text}", "wait for the other process, or restore the store from a backup"))
    if isinstance(exc, np.linalg.LinAlgError):
        return str(InputError(src, None, "data that determine the fit (a non-degenerate design)",
                              f"{name}: {text}", "check for all-zero, constant or repeated readings"))
    if isinstance(exc, RecursionError):
        return str(InputError(src, None, "an input nested within the limits fluxcal reads", name))
    if isinstance(exc, (OverflowError, FloatingPointError, ZeroDivisionError)):
        return str(InputError(src, None, "values within the range of 64-bit numbers", f"{name}: {text}",
                              "check the input for absurdly large or small values"))
    if isinstance(exc, MemoryError):
        return str(InputError(src, None, "an input that fits in memory", name,
                              "split the input or use a smaller --chunk-size"))
    if isinstance(exc, (OSError, EOFError)):
        where = getattr(exc, "filename", None) or src
        return str(InputError(str(where), None, "readable inputs and writable outputs",
                              f"{name}: {getattr(exc, 'strerror', None) or text}"))
    if isinstance(exc, (ValueError, UnicodeError)):
        return str(InputError(src, None, "input values fluxcal can use", f"{name}: {text}"))
    if name == "CommClosedError":  # dask
        return str(InputError("--scheduler", None, "a reachable dask scheduler", f"{name}: {text}"))
    return None


# --------------------------------------------------------------------------- one way to report a fit
#: Fit commands: a short human summary on success, the document with --json (coil fit: its JSON summary).
FITS = {("ground", "fit"), ("offset", "fit"), ("offset", "temperature"), ("offset", "inflight"), ("scalar", "fit"),
        ("inflight", "fit"), ("coil", "fit")}


def add_fit_options(groups: dict) -> None:
    """Give every fit command ``--json`` (print the output document instead of the summary)."""
    for group, sub in FITS:
        action = groups.get(group)
        parser = action.choices.get(sub) if action is not None else None
        if parser is None or any("--json" in a.option_strings for a in parser._actions):
            continue
        parser.add_argument("--json", action="store_true",
                            help="print the output document (JSON) instead of the short summary")


@contextlib.contextmanager
def fit_output(args: argparse.Namespace) -> Iterator[Callable[[], None]]:
    """Around a fit: hold its own stdout; yields the function that prints the summary or the document."""
    import io

    key = command_key(args)
    if key not in FITS:
        yield lambda: None
        return
    buf = io.StringIO()
    keep = bool(getattr(args, "print", False))  # ground fit --print: the paper's tables were asked for
    with contextlib.redirect_stdout(buf if not keep else sys.stdout):
        yield lambda: _report(args, key, buf.getvalue())
    return


def _report(args: argparse.Namespace, key: tuple[str, str | None], own: str) -> None:
    out = getattr(args, "out", None)
    kind = " ".join(k for k in key if k)
    if getattr(args, "json", False):
        if key == ("coil", "fit"):
            sys.stdout.write(own)
        elif out:
            sys.stdout.write(Path(out).read_text(encoding="utf-8"))
        return
    if out and Path(out).is_file():
        from fluxcal.cli._summary import summarize_document, summarize_file

        # a command may hand over what it wrote (``args.summary_document``: the parsed file's keys the summary
        # reads) instead of having the file read back
        doc = getattr(args, "summary_document", None)
        print(summarize_file(out, kind) if doc is None else summarize_document(doc, kind, str(Path(out))))


def show_defaults(parser: argparse.ArgumentParser) -> None:
    """Every option with a default value gets a help line that shows it (argparse prints no default for an
    option without help text)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                show_defaults(sub)
            continue
        if (action.option_strings and not action.help and action.default not in (None, argparse.SUPPRESS)
                and not isinstance(action.default, bool)):
            action.help = "(default: %(default)s)"
