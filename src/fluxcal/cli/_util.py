"""Helpers shared by the CLI modules."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["DeprecatedAlias", "HelpFormatter", "LazyModule", "NO_OUTPUT_RULES", "NewSpelling", "OUTPUT_RULES",
           "add_command", "add_json_option",
           "finite_float", "parse_floats", "positive_int"]


#: The output rules, printed at the end of every command's ``--help``.
OUTPUT_RULES = ("outputs: missing parent folders are created; an existing output file is refused unless "
                "--overwrite is given,\n  and an input of the command is never overwritten; all outputs are "
                "written together at the end, or none.")

#: The end of ``--help`` of a command that writes no file (it reads and prints): no ``--overwrite`` there.
NO_OUTPUT_RULES = "outputs: this command writes no file (it prints to stdout); --overwrite is refused here."


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the description's line breaks and shows every option's default (unless its help already does)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if ("default" in text.lower() or not action.option_strings or default is None
                or default is argparse.SUPPRESS or isinstance(default, bool)):
            return text
        return f"{text} (default: %(default)s)" if text else "(default: %(default)s)"


def add_command(group: Any, name: str, help: str, example: str, description: str | None = None,
                writes: bool | str = True) -> argparse.ArgumentParser:
    """Add a sub-command whose ``--help`` shows every default and ends with a worked example and the output rules.

    ``writes``: True (the default) for a command that writes files (see :mod:`fluxcal.io.guard`): it gets
    ``--overwrite``. False for one that only reads and prints, or a sentence saying why ``--overwrite``
    cannot apply (``store import`` adds a version, it replaces nothing): ``--overwrite`` is then refused
    in one line (exit 2) instead of being silently ignored.
    """
    rules = OUTPUT_RULES if writes is True else (NO_OUTPUT_RULES if writes is False else f"outputs: {writes}.")
    p = group.add_parser(name, help=help, description=description or help,
                         epilog=f"example:\n  {example}\n\n{rules}", formatter_class=HelpFormatter)
    if writes is True:
        p.add_argument("--overwrite", action="store_true",
                       help="replace existing output files (never an input of this command)")
    else:
        reason = "writes no file, so there is nothing to overwrite" if writes is False else writes
        p.add_argument("--overwrite", action=_NothingToOverwrite, nargs=0, const=reason, help=argparse.SUPPRESS)
    return p


class _NothingToOverwrite(argparse.Action):
    """``--overwrite`` on a command that writes no file: a usage error naming why (not silently ignored)."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        parser.error(f"--overwrite: '{parser.prog}' {self.const}; drop --overwrite")


class DeprecatedAlias(argparse.Action):
    """A hidden old spelling of an option (``store import --db`` for ``--store``): it still works, stores
    into the new option's ``dest``, and warns once (one ``FluxcalWarning`` line on stderr, which the
    command line shows when the command succeeds) naming the spelling to use.

    Give ``new="--store"`` to :meth:`argparse.ArgumentParser.add_argument` with ``action=DeprecatedAlias``, and
    ``action=NewSpelling`` to the new option: the two spellings naming different values is a usage error.
    """

    def __init__(self, option_strings: list[str], dest: str, new: str, **kwargs: Any) -> None:
        kwargs.setdefault("help", argparse.SUPPRESS)
        super().__init__(option_strings, dest, **kwargs)
        self.new = new

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        import warnings

        from fluxcal.errors import FluxcalWarning

        _one_value(parser, namespace, self.dest, values, option_string or "", self.new)
        warnings.warn(f"{option_string} is deprecated and will be removed: use {self.new} (same meaning)",
                      FluxcalWarning, stacklevel=2)


class NewSpelling(argparse.Action):
    """The option that a :class:`DeprecatedAlias` spells the old way (``--store``): stores its value, and
    refuses a different value already given through the other spelling."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        _one_value(parser, namespace, self.dest, values, option_string or "", None)


def _one_value(parser: argparse.ArgumentParser, namespace: argparse.Namespace, dest: str, value: Any,
               spelling: str, new: str | None) -> None:
    given = getattr(namespace, f"_spelled_{dest}", None)
    if given is not None and given[0] != spelling and given[1] != value:
        parser.error(f"{given[0]} {given[1]} and {spelling} {value} name the same option with two values; "
                     f"give one of them{f' (use {new})' if new else ''}")
    setattr(namespace, f"_spelled_{dest}", (spelling, value))
    setattr(namespace, dest, value)


def finite_float(text: str) -> float:
    """argparse type of every float option: a finite number (NaN and ±inf refused in one line, exit 2).

    Parameters
    ----------
    text : str
        The option's value as typed (``"0.05"``, ``"-1e-3"``).

    Returns
    -------
    float
        The value. Each command checks its own domain (positive, within bounds) after this.
    """
    import math

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, found {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, found {text!r}")
    return v


def add_json_option(p: argparse.ArgumentParser) -> None:
    """``--json`` on a command whose only output is a JSON document: accepted there as everywhere a document is
    printed (one grammar), where it changes nothing (the document is the output either way)."""
    p.add_argument("--json", action="store_true",
                   help="print the output document as JSON (what this command prints in any case)")


def parse_floats(text: str, n: int, option: str) -> list[float]:
    """Parse ``"x,y,z"`` into ``n`` floats, or raise the contract's InputError for ``option``."""
    from fluxcal.errors import InputError

    parts = [p.strip() for p in text.split(",")]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise InputError(option, None, f"{n} comma-separated numbers", repr(text)) from None
    if len(vals) != n:
        raise InputError(option, None, f"{n} comma-separated numbers", repr(text))
    import math

    if not all(math.isfinite(v) for v in vals):
        raise InputError(option, None, "finite numbers", repr(text))
    return vals


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, found {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, found {text!r}")
    return v


class LazyModule:
    """A module imported on first attribute access: ``np = LazyModule("numpy")`` at the top of a CLI
    module keeps ``fluxcal --help`` (which imports every CLI module to build the parser) free of numpy."""

    def __init__(self, name: str) -> None:
        self._name = name

    def __getattr__(self, attr: str) -> Any:
        import importlib

        return getattr(importlib.import_module(self._name), attr)


def compression_level(args: argparse.Namespace, out_format: str | None = None) -> int:
    """``--compress LEVEL`` (gzip 0-9 of a CDF output's records; 0 uncompressed), refused for a non-CDF
    output (never silently ignored); without it a CDF output's default level
    (:data:`fluxcal.pipeline.writers.DEFAULT_COMPRESSION`) and 0 for other formats."""
    from pathlib import Path

    from fluxcal.errors import InputError

    level = getattr(args, "compress", None)
    fmt = out_format or Path(args.out).suffix.lower().lstrip(".")
    if level is None:
        if fmt != "cdf":
            return 0
        from fluxcal.pipeline.writers import DEFAULT_COMPRESSION

        return DEFAULT_COMPRESSION
    if not 0 <= level <= 9:
        raise InputError("--compress", None, "a gzip level 0-9", repr(level))
    if fmt != "cdf":
        raise InputError("--compress", None, "a CDF output (.cdf) to compress", f"a .{fmt} output",
                         "drop --compress, or write a .cdf")
    return int(level)
