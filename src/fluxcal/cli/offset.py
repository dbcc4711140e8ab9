"""CLI of the zero-offset area: ``offset fit``, ``offset temperature``, ``simulate shield``,
``simulate sensitivity`` (CONTRACT §2; section 2.2 of the seed paper).

``offset inflight`` (CONTRACT §6) is registered by another module.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from fluxcal import __version__
from fluxcal.cli._progress import add_progress_options, steps
from fluxcal.cli._util import add_command, finite_float, parse_floats, positive_int
from fluxcal.errors import InputError

__all__ = ["register"]


def _alpha(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number between 0 and 1, found {text!r}") from None
    if not (0.0 < v < 1.0):
        raise argparse.ArgumentTypeError(f"expected a number between 0 and 1, found {text!r}")
    return v


def _nonneg(text: str) -> float:
    v = finite_float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, found {text!r}")
    return v






def _ground(args: argparse.Namespace, profile: Any) -> Any:
    """``--ground RESULT.json`` as a GroundDocument, read once and bounded by the instrument's ``profile``
    (None without the option)."""
    from fluxcal.calibration.documents import GroundDocument

    return GroundDocument.from_json(args.ground, profile) if args.ground is not None else None


def _cmd_fit(args: argparse.Namespace) -> int:
    from fluxcal.calibration.documents import OffsetsDocument
    from fluxcal.offsets.campaign import (
        fit_shield_campaign,
        load_sensitivities,
        read_sensitivity_models,
        read_shield_campaign,
    )

    with steps(args, ["read CAMPAIGN", "fit the ranges", "write"], "offset fit") as bar:
        camp = read_shield_campaign(args.campaign)
        ranges = sorted(set(camp.range.tolist()))
        cal = load_sensitivities(camp.profile, _ground(args, camp.profile), ranges)
        models = read_sensitivity_models(args.sensitivity) if args.sensitivity else None
        bar.next()
        results = fit_shield_campaign(camp, cal, reference_C=args.reference_C, alpha=args.alpha,
                                      temperature_fit=not args.no_temperature_fit, tolerance_C=args.block_tolerance_C)
        bar.next()
        OffsetsDocument.from_results(results, camp.profile, cal, models, version=__version__,
                                     source=str(args.out)).to_json(args.out)
        bar.next()
    return 0


def _cmd_temperature(args: argparse.Namespace) -> int:
    from fluxcal.io import write_json
    from fluxcal.offsets.campaign import analyse_sweep, load_sensitivities, read_sweep_campaign, sweep_document

    with steps(args, ["read SWEEP", "analyse", "write"], "offset temperature") as bar:
        sweep = read_sweep_campaign(args.sweep)
        cal = load_sensitivities(sweep.profile, _ground(args, sweep.profile), [sweep.range])
        bar.next()
        res = analyse_sweep(sweep, cal, alpha=args.alpha, tolerance_C=args.block_tolerance_C)
        bar.next()
        write_json(args.out, sweep_document(res, sweep, cal, version=__version__))
        bar.next()
    return 0  # the summary (diagnosis, slopes with sigma) is printed from the document once it is published


def _ranges(text: str) -> list[int]:
    try:
        vals = [int(p) for p in text.split(",") if p.strip()]
    except ValueError:
        raise InputError("--ranges", None, "comma-separated range numbers such as 0,1,2", repr(text)) from None
    if not vals:
        raise InputError("--ranges", None, "at least one range", repr(text))
    return vals


def _out_folder(path: str) -> Path:
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(path, None, "an output folder", "an existing file", "choose another --out")
    if not p.parent.is_dir():
        raise InputError(path, None, "an output folder whose parent exists", f"no folder {str(p.parent)!r}")
    p.mkdir(exist_ok=True)
    return p


def _cmd_sim_shield(args: argparse.Namespace) -> int:
    from fluxcal.offsets.model import fig4_orientations, flip_orientations
    from fluxcal.profile import load_profile
    from fluxcal.simulate.shield import simulate_shield, write_shield_campaign

    prof = load_profile(args.instrument)
    ranges = _ranges(args.ranges)
    for r in ranges:
        if r not in prof.ranges:
            raise InputError("--ranges", None, f"ranges of {prof.name} ({sorted(prof.ranges)})", r)
    ors = flip_orientations() if args.orientations == "all" else fig4_orientations(args.orientations)
    temps = parse_floats(args.temperatures, len(args.temperatures.split(",")), "--temperatures")
    with steps(args, ["simulate", "write"], "simulate shield") as bar:
        data, truth = simulate_shield(
            prof, ranges=ranges, orientations=ors, temperatures_C=temps, samples_per_block=args.samples,
            slopes_nT_per_C=parse_floats(args.slope, 3, "--slope"),
            residual_field_nT=parse_floats(args.residual, 3, "--residual"),
            offsets_nT=parse_floats(args.offsets, 3, "--offsets") if args.offsets else None,
            noise_nT=args.noise_nT, block_noise_nT=args.block_noise_nT, reference_C=args.reference_C, seed=args.seed)
        bar.next()
        out = _out_folder(args.out)
        toml = write_shield_campaign(out, data, truth, instrument=args.instrument)
        bar.next()
    print(toml)
    return 0


def _cmd_sim_sensitivity(args: argparse.Namespace) -> int:
    import numpy as np

    from fluxcal.profile import load_profile
    from fluxcal.simulate.shield import simulate_sensitivity, write_sweep_campaign

    prof = load_profile(args.instrument)
    if args.range not in prof.ranges:
        raise InputError("--range", None, f"a range of {prof.name} ({sorted(prof.ranges)})", args.range)
    gain = np.zeros(3)
    if args.gain_axis == "all":
        gain[:] = args.gain_change
    else:
        gain["xyz".index(args.gain_axis)] = args.gain_change
    with steps(args, ["simulate", "write"], "simulate sensitivity") as bar:
        data, truth = simulate_sensitivity(
            prof, range_=args.range, samples_per_block=args.samples, noise_nT=args.noise_nT,
            rotation_deg=args.rotation_deg, change_below_C=args.change_below_C, gain_change=gain,
            gain_slope_per_C=args.gain_slope_per_C, seed=args.seed)
        bar.next()
        out = _out_folder(args.out)
        path = write_sweep_campaign(out, data, truth, instrument=args.instrument)
        bar.next()
    print(path)
    return 0


def register(groups: dict[str, Any], top: Any) -> None:
    """Register ``offset fit``, ``offset temperature``, ``simulate shield``, ``simulate sensitivity``."""
    p = add_command(groups["offset"], "fit", "zero offsets from sensor flips in a shield (CONTRACT §2)",
                    "fluxcal offset fit campaign.toml --ground result.json --out offsets.json",
                    description="Least-squares zero offsets (sensor frame), the shield's residual field (shield "
                                "frame) and per-axis temperature slopes with a significance test, per range.")
    p.add_argument("campaign", help="CAMPAIGN.toml (instrument, data, [orientations])")
    p.add_argument("--ground", help="ground RESULT.json (sensitivities and average sensor angles); "
                                    "default: the instrument profile")
    p.add_argument("--sensitivity", help="JSON of 'fluxcal offset temperature' whose temperature model is merged")
    p.add_argument("--out", required=True, help="OFFSETS.json to write")
    p.add_argument("--reference-C", type=finite_float, default=None,
                   help="temperature of the reported offsets (default: the profile's ground-calibration "
                        "temperature, 20 C for selene-lmag)")
    p.add_argument("--alpha", type=_alpha, default=0.05, help="false-alarm rate of the slope test (default 0.05)")
    p.add_argument("--block-tolerance-C", type=_nonneg, default=0.5,
                   help="a temperature jump larger than this starts a new block (default 0.5)")
    p.add_argument("--no-temperature-fit", action="store_true",
                   help="fit constant offsets (slopes written as 0 with sigma 0, not significant)")
    add_progress_options(p)
    p.set_defaults(func=_cmd_fit)

    p = add_command(groups["offset"], "temperature",
                    "relative sensitivity vs temperature (Fig. 6) and gain-vs-rotation diagnosis",
                    "fluxcal offset temperature sweep.toml --out sensitivity.json")
    p.add_argument("sweep", help="SWEEP.toml (instrument, data, range, reference_C, setup)")
    p.add_argument("--ground", help="ground RESULT.json (sensitivities and average sensor angles)")
    p.add_argument("--out", required=True, help="JSON to write")
    p.add_argument("--alpha", type=_alpha, default=0.05, help="false-alarm rate of each test (default 0.05)")
    p.add_argument("--block-tolerance-C", type=_nonneg, default=0.5,
                   help="readings within this many degrees form one temperature step (default 0.5)")
    add_progress_options(p)
    p.set_defaults(func=_cmd_temperature)

    p = add_command(groups["simulate"], "shield", "simulate the shield flip experiment (Fig. 4, Table 7)",
                    "fluxcal simulate shield --out flips --slope 0,0,0.01 --seed 3")
    p.add_argument("--out", required=True, help="folder for campaign.toml, offset.csv, truth.json")
    p.add_argument("--instrument", default="selene-lmag")
    p.add_argument("--ranges", default="0,1,2")
    p.add_argument("--orientations", choices=("all", "x", "y", "z"), default="all",
                   help="Fig. 4 flips for every axis (all) or for one axis (4 orientations)")
    p.add_argument("--temperatures", default="-35,-25,-15,-5,5,15,25,33", help="temperature steps, C")
    p.add_argument("--samples", type=positive_int, default=32, help="readings per orientation and temperature step")
    p.add_argument("--offsets", default=None, help="true offsets x,y,z nT (default: the profile, Table 7)")
    p.add_argument("--slope", default="0,0,0", help="true offset slopes x,y,z nT/C")
    p.add_argument("--residual", default="0.8,-0.4,1.2", help="shield residual field x,y,z nT (shield frame)")
    p.add_argument("--noise-nT", type=_nonneg, default=0.05, help="white noise per reading")
    p.add_argument("--block-noise-nT", type=_nonneg, default=0.05, help="noise shared by one block")
    p.add_argument("--reference-C", type=finite_float, default=20.0)
    p.add_argument("--seed", type=int, default=0)
    add_progress_options(p)
    p.set_defaults(func=_cmd_sim_shield)

    p = add_command(groups["simulate"], "sensitivity", "simulate the cooled-box sensitivity sweep (Fig. 6)",
                    "fluxcal simulate sensitivity --out sweep --rotation-deg 1")
    p.add_argument("--out", required=True, help="folder for sweep.toml, sweep.csv, truth.json")
    p.add_argument("--instrument", default="selene-lmag")
    p.add_argument("--range", type=int, default=0)
    p.add_argument("--samples", type=positive_int, default=64)
    p.add_argument("--noise-nT", type=_nonneg, default=0.1)
    p.add_argument("--rotation-deg", type=finite_float, default=0.0, help="sensor turn once below --change-below-C")
    p.add_argument("--gain-change", type=finite_float, default=0.0,
                   help="relative step of A once below --change-below-C")
    p.add_argument("--gain-axis", choices=("all", "x", "y", "z"), default="all")
    p.add_argument("--gain-slope-per-C", type=finite_float, default=0.0, help="A(T) = A (1 + s (T - 14.7))")
    p.add_argument("--change-below-C", type=finite_float, default=0.0)
    p.add_argument("--seed", type=int, default=0)
    add_progress_options(p)
    p.set_defaults(func=_cmd_sim_sensitivity)
