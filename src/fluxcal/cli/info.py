"""``fluxcal info FILE``: describe any file fluxcal reads or writes."""

from __future__ import annotations

import argparse
import json
from typing import Any

from fluxcal.cli._util import add_command

__all__ = ["register"]


def _info(args: argparse.Namespace) -> int:
    from fluxcal.cli._describe import describe, format_description

    d = describe(args.file)
    print(json.dumps(d, indent=2) if args.json else format_description(d))
    return 0


def register(groups: dict[str, Any], top: Any) -> None:
    """Register ``info``."""
    p = add_command(top, "info", "describe a file fluxcal reads or writes (L0/L1 CDF, NetCDF, CSV, JSON, TOML, store)",
                    "fluxcal info l1/day_l1.cdf", writes=False)
    p.add_argument("file", metavar="FILE", help="the file to describe")
    p.add_argument("--json", action="store_true", help="print the description as JSON")
    p.set_defaults(func=_info)
