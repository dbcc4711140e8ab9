"""Helpers shared by the CLI modules."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["HelpFormatter", "LazyModule", "OUTPUT_RULES", "add_command", "parse_floats", "positive_int"]


#: The output rules, printed at the end of every command's ``--help``.
OUTPUT_RULES = ("outputs: missing parent folders are created; an existing output file is refused unless "
                "--overwrite is given,\n  and an input of the command is never overwritten; all outputs are "
                "written together at the end, or none.")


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
                ) -> argparse.ArgumentParser:
    """Add a sub-command whose ``--help`` shows every default and ends with a worked example and the output rules.

    Every command gets ``--overwrite`` (see :mod:`fluxcal.io.guard`).
    """
    p = group.add_parser(
        name, help=help, description=description or help,
        epilog=f"example:\n  {example}\n\n{OUTPUT_RULES}", formatter_class=HelpFormatter)
    p.add_argument("--overwrite", action="store_true",
                   help="replace existing output files (never an input of this command)")
    return p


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
    """``--compress LEVEL`` (gzip 0-9 of a CDF output's records), refused for a non-CDF output (never
    silently ignored)."""
    from pathlib import Path

    from fluxcal.errors import InputError

    level = getattr(args, "compress", None)
    if level is None:
        return 0
    if not 0 <= level <= 9:
        raise InputError("--compress", None, "a gzip level 0-9", repr(level))
    fmt = out_format or Path(args.out).suffix.lower().lstrip(".")
    if fmt != "cdf":
        raise InputError("--compress", None, "a CDF output (.cdf) to compress", f"a .{fmt} output",
                         "drop --compress, or write a .cdf")
    return int(level)
