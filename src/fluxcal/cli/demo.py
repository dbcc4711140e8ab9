"""``fluxcal demo`` and ``fluxcal report``."""

from __future__ import annotations

import argparse
from typing import Any

from fluxcal.cli._util import add_command

__all__ = ["register"]


def _cmd_demo(args: argparse.Namespace) -> int:
    from fluxcal.demo import run_demo

    res = run_demo(args.out, seed=args.seed, quick=args.quick, progress=not args.no_progress)
    print(f"report: {res.report}")
    for k, v in res.summary.items():
        print(f"{k}: {v}")
    return 0


def register(groups: dict[str, Any], top: Any) -> None:
    """Register ``demo`` and ``report``."""
    p = add_command(top, "demo", "run the whole SELENE calibration on the embedded default data and write the report",
                    "fluxcal demo --out demo-output")
    p.add_argument("--out", default="demo-output", help="output folder (default demo-output)")
    p.add_argument("--seed", type=int, default=2007, help="seed of every simulation (default 2007)")
    p.add_argument("--quick", action="store_true", help="smaller simulations, the same steps (for tests)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_demo)
