"""CLI of the ground calibration: ``fluxcal ground fit`` (CONTRACT §1) and ``fluxcal simulate ground``."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from fluxcal.cli._progress import add_progress_options
from fluxcal.cli._util import add_command, finite_float
from fluxcal.errors import InputError

__all__ = ["register"]


def _ranges(text: str | None, option: str) -> list[int] | None:
    if text is None:
        return None
    try:
        vals = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(option, None, "comma-separated range numbers such as 1,2,3", repr(text)) from None
    if not vals:
        raise InputError(option, None, "at least one range number", repr(text))
    return vals


def _fit(args: argparse.Namespace) -> int:
    from fluxcal.calibration.documents import GroundDocument
    from fluxcal.ground import GroundFitter, load_campaign

    if args.bootstrap < 0:
        raise InputError("--bootstrap", None, "a number of resamples >= 0", str(args.bootstrap))
    if args.max_angle_sigma_deg is not None and not args.max_angle_sigma_deg > 0:
        raise InputError("--max-angle-sigma-deg", None, "a positive angle in degrees", str(args.max_angle_sigma_deg))
    if args.out is None and not args.print:
        raise InputError("--out", None, "an output path (or --print to print the tables only)", "neither given")
    from fluxcal.cli._progress import steps

    with steps(args, ["read CAMPAIGN", "fit" + (f" (and {args.bootstrap} bootstrap resamples)" if args.bootstrap
                                                else ""), "write"], "ground fit") as bar:
        campaign = load_campaign(args.campaign)
        bar.next()
        fitter = GroundFitter(max_angle_sigma_deg=args.max_angle_sigma_deg, loss=args.loss, bootstrap=args.bootstrap,
                              random_state=args.seed, ranges=_ranges(args.ranges, "--ranges"))
        result = fitter.fit(campaign)
        bar.next()
        if args.out is not None:
            GroundDocument.from_result(result, str(args.out)).to_json(args.out)
        bar.next()
    if args.print:
        from fluxcal.cli._summary import format_pm

        sys.stdout.write(result.format_tables(_sensor_name(campaign), format_pm))
    return 0


def _sensor_name(campaign: Any) -> str:
    """The sensor's name for Table 5: the profile's one sensor (``sensors``), else the instrument's name."""
    prof = campaign.profile
    sensors = list(getattr(prof, "sensors", None) or [])
    return str(sensors[0]) if len(sensors) == 1 else str(prof.name)


def _simulate(args: argparse.Namespace) -> int:
    from fluxcal.simulate.ground import simulate_ground

    setups = None
    if args.setups is not None:
        from fluxcal.ground.paper import EQ6_SETUPS

        names = [s.strip() for s in args.setups.split(",") if s.strip()]
        bad = [s for s in names if s not in EQ6_SETUPS]
        if bad or not names:
            raise InputError("--setups", None, f"names of the eq. 6 setups ({', '.join(EQ6_SETUPS)})",
                             repr(args.setups))
        setups = {s: EQ6_SETUPS[s] for s in names}
    for opt, v in (("--samples-per-level", args.samples_per_level),):
        if v < 2:
            raise InputError(opt, None, "at least 2 samples", str(v))
    for opt, v in (("--noise-nT", args.noise_nT), ("--disturbance-nT", args.disturbance_nT)):
        if not v >= 0:
            raise InputError(opt, None, "a non-negative value in nT", str(v))
    from fluxcal.cli._progress import steps

    with steps(args, ["simulate", "write"], "simulate ground") as bar:
        sim = simulate_ground(args.instrument, seed=args.seed, ranges=_ranges(args.ranges, "--ranges"),
                              setups=setups, samples_per_level=args.samples_per_level, noise_nT=args.noise_nT,
                              disturbance_nT=args.disturbance_nT)
        bar.next()
        path = sim.write(args.out)
        bar.next()
    print(f"wrote {path}, {path.parent / 'alignment.csv'} and {path.parent / 'truth.json'}")
    return 0


def register(groups: dict[str, Any], top: Any) -> None:
    """Register ``ground fit`` and ``simulate ground``."""
    p = add_command(groups["ground"], "fit", "fit sensitivities, sensor and coil angles per range (CONTRACT §1)",
                    "fluxcal ground fit CAMPAIGN.toml --out RESULT.json --print")
    p.add_argument("campaign", help="CAMPAIGN.toml (instrument, data, [setups])")
    p.add_argument("--out", help="RESULT.json to write (atomically)")
    p.add_argument("--print", action="store_true", help="print the results laid out like the paper's Tables 3-6")
    p.add_argument("--ranges", help="comma-separated ranges to fit (default: all in the data)")
    p.add_argument("--loss", choices=("linear", "huber"), default="linear",
                   help="huber: down-weight outlying field levels (default linear)")
    p.add_argument("--bootstrap", type=int, default=0, help="residual-bootstrap resamples (default 0)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    p.add_argument("--max-angle-sigma-deg", type=finite_float, default=None,
                   help="a range enters the average when all its angle sigmas are at most this "
                        "(default the profile's, 0.1 deg)")
    add_progress_options(p)
    p.set_defaults(func=_fit)

    s = add_command(groups["simulate"], "ground", "simulate a coil-facility ground campaign with known truth",
                    "fluxcal simulate ground --out campaign/ --seed 1")
    s.add_argument("--out", required=True, help="folder for CAMPAIGN.toml, alignment.csv and truth.json")
    s.add_argument("--instrument", default="selene-lmag", help="profile name or path (default selene-lmag)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--ranges", help="comma-separated ranges (default all)")
    s.add_argument("--setups", help="comma-separated eq. 6 setups to use (default 1,2,3)")
    s.add_argument("--samples-per-level", type=int, default=64, help="samples at each field level (default 64)")
    s.add_argument("--noise-nT", type=finite_float, default=0.02, help="white sensor noise, nT (default 0.02)")
    s.add_argument("--disturbance-nT", type=finite_float, default=0.5,
                   help="rms of the slowly varying ambient field, nT (default 0.5; peaks about 2 nT)")
    add_progress_options(s)
    s.set_defaults(func=_simulate)
