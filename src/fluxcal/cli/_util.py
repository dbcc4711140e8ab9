"""Helpers shared by the CLI modules."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["add_command", "parse_floats", "positive_int"]


def add_command(group: Any, name: str, help: str, example: str, description: str | None = None,
                ) -> argparse.ArgumentParser:
    """Add a sub-command whose ``--help`` ends with a worked example."""
    return group.add_parser(
        name, help=help, description=description or help,
        epilog=f"example:\n  {example}", formatter_class=argparse.RawDescriptionHelpFormatter)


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
