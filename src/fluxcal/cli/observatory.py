"""CLI of observatory fluxgates: ``fluxcal observatory absolutes`` (contract section 9)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from fluxcal.cli._progress import add_progress_options
from fluxcal.cli._util import LazyModule, add_command
from fluxcal.errors import InputError

np = LazyModule("numpy")  # imported on first use: --help stays free of numpy

__all__ = ["register"]


def absolutes_document(reduced: Any) -> list[dict[str, Any]]:
    """The output of ``observatory absolutes``: the readings in USGS's layout, with fluxcal's absolutes
    (D, H, Z with baselines and sigmas) and a ``reduction`` block each."""
    from fluxcal import __version__
    from fluxcal.observatory.readings import reading_to_dict

    out = []
    for rr in reduced:
        block = {"fluxcal_version": __version__, **rr.to_dict()}
        out.append(reading_to_dict(rr.reading, rr.absolutes, {"reduction": block}))
    return out


def _summary(reduced: Any, args: argparse.Namespace) -> str:
    done = [r for r in reduced if r.status == "reduced"]
    blank = [r.reading.index for r in reduced if r.status == "blank"]
    note = f" ({len(blank)} blank, no times or ordinates: readings {', '.join(map(str, blank))})" if blank else ""
    lines = [f"observatory absolutes: {len(done)} of {len(reduced)} readings reduced{note}"]
    for e, unit, fmt in (("D", "deg", "{:.5f}"), ("H", "nT", "{:.2f}"), ("Z", "nT", "{:.2f}")):
        b = np.array([r.element(e).baseline for r in done], float)
        s = np.array([r.element(e).sigma for r in done if r.element(e).sigma is not None], float)
        sig = ("median sigma " + fmt.format(float(np.median(s))) + f" {unit}") if s.size else "sigma not determined"
        lines.append(f"  {e} baseline: mean {fmt.format(float(b.mean()))} {unit}, range "
                     f"{fmt.format(float(b.min()))} .. {fmt.format(float(b.max()))} {unit}; {sig}")
    bases = sorted({r.sigma_basis.split(":")[0] for r in done})
    lines.append(f"  sigma basis: {', '.join(bases)} (see docs/observatory.md)")
    lines.append(f"  wrote {args.out}" + (f" and {args.ibfv}" if args.ibfv else ""))
    return "\n".join(lines)


def _absolutes(args: argparse.Namespace) -> int:
    from fluxcal.io.atomic import write_json
    from fluxcal.observatory.absolutes import reduce_readings
    from fluxcal.observatory.baselines import baseline_series, format_ibfv
    from fluxcal.observatory.readings import read_readings

    if Path(args.out).suffix.lower() != ".json":
        raise InputError("--out", None, "an ABSOLUTES file name ending in .json", repr(args.out))
    if args.ibfv_year is not None and not args.ibfv:
        raise InputError("--ibfv-year", None, "--ibfv FILE.blv to write the year into", "no --ibfv")
    from fluxcal.cli._progress import steps

    with steps(args, ["read READINGS", "reduce", "write"], "observatory absolutes") as bar:
        readings = read_readings(args.readings)
        bar.next()
        reduced = reduce_readings(readings, str(args.readings))
        ibfv_text = None
        if args.ibfv:
            series = baseline_series(reduced)
            year = args.ibfv_year if args.ibfv_year is not None else series.time[0].year
            ibfv_text = format_ibfv(series, year)
        doc = absolutes_document(reduced)
        bar.next()
        write_json(args.out, doc)
        if ibfv_text is not None:
            from fluxcal.io.atomic import write_text

            write_text(args.ibfv, ibfv_text)
        bar.next()
    if args.json:
        sys.stdout.write(json.dumps(doc, indent=2) + "\n")
    else:
        print(_summary(reduced, args))
    return 0


def register(groups: dict[str, Any], top: Any) -> None:
    """Register ``observatory absolutes`` and ``observatory adjusted fit``."""
    p = add_command(groups["observatory"], "absolutes",
                    "DI-flux readings to absolute D, H, Z and baselines with sigmas (contract section 9)",
                    "fluxcal observatory absolutes BOU20191001.json --out BOU-absolutes.json --ibfv BOU2019.blv",
                    description="Reduce DI-flux readings (USGS geomag-algorithms' reading JSON: mark, declination "
                                "and inclination positions with residuals and variometer ordinates) to absolute D "
                                "(degrees east of north), H, Z (nT, Z down) and baselines (absolute - variometer "
                                "ordinate), with sigmas from the repeatability of the sets of a session. Readings "
                                "saved without times or ordinates are passed through unreduced.")
    p.add_argument("readings", metavar="READINGS.json", help="one reading or a list (USGS's layout)")
    p.add_argument("--out", required=True, metavar="ABSOLUTES.json",
                   help="the readings with fluxcal's absolutes and a 'reduction' block each")
    p.add_argument("--ibfv", default=None, metavar="IAGYEAR.blv",
                   help="also write INTERMAGNET's baseline file (IBFV 2.00, HDZF) of one year")
    p.add_argument("--ibfv-year", type=int, default=None, metavar="YEAR",
                   help="the year of --ibfv (default: the year of the first reading)")
    p.add_argument("--json", action="store_true", help="print the output document (JSON) instead of the summary")
    add_progress_options(p)
    p.set_defaults(func=_absolutes)

    from fluxcal.cli._observatory_adjusted import register_adjusted

    register_adjusted(groups["observatory"])  # observatory adjusted fit
