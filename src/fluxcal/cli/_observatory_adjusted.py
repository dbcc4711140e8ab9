"""CLI of ``fluxcal observatory adjusted fit`` (contract section 9), registered by :mod:`fluxcal.cli.observatory`."""

from __future__ import annotations

import argparse
import json
import math
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from fluxcal.cli._progress import add_progress_options
from fluxcal.cli._util import LazyModule, add_command, finite_float
from fluxcal.errors import InputError

np = LazyModule("numpy")  # imported on first use: --help stays free of numpy

__all__ = ["register_adjusted"]

#: USGS's default chain, as ``--transform`` spells it, and its memories (days).
DEFAULT_TRANSFORM = "rotation-translation-xy+translate-origins"
DEFAULT_MEMORY = "100,10"


def register_adjusted(observatory: Any) -> None:
    """Add ``adjusted fit`` under the ``observatory`` command group (its subparsers action)."""
    from fluxcal.cli._util import HelpFormatter

    grp = observatory.add_parser("adjusted", help="adjusted-data matrices (HEZ -> XYZ) from DI-flux readings",
                                 description="adjusted-data matrices (HEZ -> XYZ) from DI-flux readings",
                                 formatter_class=HelpFormatter)
    subs = grp.add_subparsers(dest="adjusted_command", metavar="SUBCOMMAND")
    grp.set_defaults(func=None, _group_parser=grp)
    p = add_command(
        subs, "fit", "the affine map from variometer HEZ to geographic XYZ over the readings of an interval",
        "fluxcal observatory adjusted fit BOU20191001.json --start 2019-11-01 --end 2020-01-31T23:59:00 "
        "--acausal --out ADJUSTED.json",
        description="Fit the adjusted matrix M ([X, Y, Z, 1] = M @ [H, E, Z, 1], nT) from readings with absolutes "
                    "(USGS's reading JSON or the output of 'observatory absolutes'), with the transforms and time "
                    "weighting of USGS geomag-algorithms' adjusted algorithm: a chain of transforms (each fits the "
                    "output of the one before), weights exp(-|t - t0|/memory) about each matrix's time t0 (causal: "
                    "later readings weight 0), readings with outlying baselines screened out, one matrix per update "
                    "interval. ADJUSTED.json holds USGS's state keys 'matrix' and 'pier_correction' (of the newest "
                    "matrix), the covariance of the 12 affine parameters, the combinations the readings do not "
                    "determine, and the whole schedule. Transforms: least-squares, zrotation-shear, "
                    "zrotation-hscale, zrotation-hscale-zbaseline, svd, rescale-3d, translate-origins, shear-yz, "
                    "rotation-translation-xy, qr-factorization (or USGS's class names); chain them with '+'.")
    p.add_argument("readings", metavar="READINGS.json", help="readings with D, H, Z absolutes and baselines")
    p.add_argument("--out", required=True, metavar="ADJUSTED.json")
    p.add_argument("--transform", default=DEFAULT_TRANSFORM, metavar="NAME[+NAME...]",
                   help=f"the transform or chain (default {DEFAULT_TRANSFORM}, USGS's)")
    p.add_argument("--memory", default=None, metavar="DAYS|inf[,...]",
                   help=f"e-folding time of the weights, one value or one per stage (default {DEFAULT_MEMORY} for "
                        "USGS's chain, inf otherwise)")
    p.add_argument("--acausal", action="store_true",
                   help="weight readings after each matrix's time too (default: causal, as in real time)")
    p.add_argument("--update-interval", default="7", metavar="DAYS|none",
                   help="days between matrices; 'none': one matrix for the whole interval (default 7)")
    p.add_argument("--start", default=None, metavar="TIME",
                   help="first matrix time, ISO 8601 UTC (default: 00:00 of the first valid reading's day)")
    p.add_argument("--end", default=None, metavar="TIME",
                   help="end of the schedule, ISO 8601 UTC (default: the last valid reading)")
    p.add_argument("--tolerance-nT", type=finite_float, default=1.0,
                   help="a combination whose 1-sigma (nT of field at the mean field magnitude) exceeds this is "
                        "reported undetermined (default 1.0)")
    p.add_argument("--blocks", type=int, default=4,
                   help="block-spread check of the sigma over this many blocks of the readings; 0: none "
                        "(default 4)")
    p.add_argument("--instrument", default=None,
                   help="the variometer/observatory written into ADJUSTED.json (default: the readings' station)")
    p.add_argument("--json", action="store_true", help="print the output document (JSON) instead of the summary")
    add_progress_options(p)
    p.set_defaults(func=_adjusted_fit)


def _days(text: str, option: str, allow_inf: bool) -> float:
    t = text.strip().lower()
    if allow_inf and t in ("inf", "infinity"):
        return math.inf
    try:
        v = float(t)
    except ValueError:
        raise InputError(option, None, "a positive number of days" + (" or 'inf'" if allow_inf else ""),
                         repr(text)) from None
    if not (math.isfinite(v) and v > 0):
        raise InputError(option, None, "a positive number of days" + (" or 'inf'" if allow_inf else ""), repr(text))
    return v


def _time(text: str, option: str) -> float:
    from fluxcal.observatory.readings import parse_time

    t = parse_time(text, option, None)
    if t is None:
        raise InputError(option, None, "an ISO 8601 time", repr(text))
    return t.timestamp()


def _stages(args: argparse.Namespace) -> list[Any]:
    from fluxcal.observatory.adjusted import DAY_S, Stage, transform_by_name

    names = [n.strip() for n in args.transform.split("+")]
    for n in names:
        transform_by_name(n)
    memory = args.memory
    if memory is None:
        memory = DEFAULT_MEMORY if args.transform == DEFAULT_TRANSFORM else "inf"
    parts = [m for m in memory.split(",")]
    if len(parts) == 1:
        parts = parts * len(names)
    if len(parts) != len(names):
        raise InputError("--memory", None, f"one value or {len(names)} (one per stage of --transform)", repr(memory))
    days = [_days(m, "--memory", True) for m in parts]
    return [Stage(n, d * DAY_S) for n, d in zip(names, days, strict=True)]


def _adjusted_fit(args: argparse.Namespace) -> int:
    from fluxcal import __version__
    from fluxcal.io.atomic import write_json
    from fluxcal.observatory.adjusted import (
        DAY_S,
        block_spread,
        fit_adjusted,
        fit_to_dict,
        inputs_from_readings,
    )
    from fluxcal.observatory.readings import read_readings

    if Path(args.out).suffix.lower() != ".json":
        raise InputError("--out", None, "an ADJUSTED file name ending in .json", repr(args.out))
    if not (math.isfinite(args.tolerance_nT) and args.tolerance_nT > 0):
        raise InputError("--tolerance-nT", None, "a positive number of nT", args.tolerance_nT)
    if args.blocks < 0 or args.blocks == 1:
        raise InputError("--blocks", None, "0 (no check) or an integer >= 2", args.blocks)
    stages = _stages(args)
    interval = None if args.update_interval.strip().lower() == "none" else \
        _days(args.update_interval, "--update-interval", False) * DAY_S
    start = _time(args.start, "--start") if args.start else None
    end = _time(args.end, "--end") if args.end else None
    from fluxcal.cli._progress import steps

    bar = steps(args, ["read READINGS", "fit the schedule", "block spread", "write"], "observatory adjusted fit")
    readings = read_readings(args.readings)
    inputs = inputs_from_readings(readings, str(args.readings))
    bar.next()
    if start is None:
        first = datetime.fromtimestamp(float(inputs.times_s.min()), UTC)
        start = datetime(first.year, first.month, first.day, tzinfo=UTC).timestamp()
    if end is None:
        end = float(inputs.times_s.max())
        if end <= start:
            end = start + (interval or DAY_S)
    fit = fit_adjusted(inputs, stages, start_s=start, end_s=end, update_interval_s=interval, acausal=args.acausal,
                       tolerance_nT=args.tolerance_nT)
    bar.next()
    spread = block_spread(inputs, stages, args.blocks) if args.blocks else None
    bar.next()
    doc = fit_to_dict(fit, __version__, args.instrument, spread)
    write_json(args.out, doc)
    bar.next()
    bar.close()
    if args.json:
        sys.stdout.write(json.dumps(doc, indent=2) + "\n")
    else:
        print(summary(doc, str(args.out)))
    return 0


def summary(doc: dict[str, Any], out: str) -> str:
    """The short summary of an ADJUSTED.json document (values at their sigma's precision, cli._summary.format_pm)."""
    from fluxcal.cli._summary import format_pm

    m = doc["matrix"]
    sig = doc.get("sigma") or {}
    rot = math.degrees(math.atan2(m[1][0], m[0][0]))
    n_sched = len(doc.get("schedule") or [None])
    stages = " + ".join(s["name"] + " (" + ("inf" if s["memory_days"] is None else f"{s['memory_days']:g} d") + ")"
                        for s in doc["transform"]["stages"])
    lines = [f"{out}: observatory adjusted fit, {n_sched} matrix(es), {stages}, "
             f"{'acausal' if doc['transform']['acausal'] else 'causal'}",
             f"  newest matrix {doc['starttime']} .. {doc['endtime']}: rotation about Z {rot:.4f} deg, "
             f"translation X {format_pm(m[0][3], sig.get('M14'))}, Y {format_pm(m[1][3], sig.get('M24'))}, "
             f"Z {format_pm(m[2][3], sig.get('M34'))} nT; pier correction {doc['pier_correction']:.2f} nT"]
    res, adj = doc.get("residual_sigma_nT"), doc.get("adjusted_sigma_nT")
    if res and adj:
        lines.append("  residual sigma " + ", ".join(f"{k} {v:.2f}" for k, v in res.items()) + " nT; adjusted "
                     "field at the readings' mean ± " + ", ".join(f"{k} {v:.2f}" for k, v in adj.items()) + " nT")
    for c in doc.get("undetermined") or []:
        lines.append(f"  undetermined: {c['combination']} (1-sigma {c['sigma_nT']:.3g} nT at the field magnitude)")
    bs = doc.get("block_spread")
    if bs:
        lines.append(f"  block spread over {bs['blocks']} blocks: scatter / white-noise sigma {bs['pooled_ratio']:.2f} "
                     f"(pooled; chance exceeds {bs['threshold_ratio']:.2f} in 5 %)")
        if doc.get("sigma_inflation"):
            lines.append(f"  sigmas above multiplied by {doc['sigma_inflation']:.2f} (sigma_method block-spread): the "
                         "readings scatter between blocks by more than white noise explains")
    if doc.get("status") != "ok":
        lines.append(f"  status: {doc['status']}")
    return "\n".join(lines)
