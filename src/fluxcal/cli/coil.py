"""CLI of the coil field models: ``fluxcal coil field``, ``coil fit``, ``coil truncation``
(CONTRACT §3) and ``fluxcal simulate coilmap``."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from fluxcal.cli._progress import add_progress_options, steps, track
from fluxcal.cli._util import add_command, add_json_option, finite_float, parse_floats
from fluxcal.errors import InputError

__all__ = ["register"]


def _meta(instrument: str) -> dict[str, Any]:
    from fluxcal import __version__

    return {"instrument": instrument, "fluxcal_version": __version__}


def _check_limit(current: float | None, limit: float | None, name: str) -> None:
    """Refuse a current beyond the coil's limit (the model file's ``max_current_A``)."""
    if current is not None and limit is not None and abs(current) > limit:
        raise InputError("--current", None, f"at most {limit:g} A in magnitude (the limit of coil {name})",
                         f"{current:g} A")


def _field(args: argparse.Namespace) -> int:
    import numpy as np

    from fluxcal.coils import load_coil_model

    model = load_coil_model(args.model)
    at = parse_floats(args.at, 3, "--at")
    if not any(v != 0 for v in at):
        raise InputError("--at", None, "a point away from the coil centre (the internal expansion of eq. (7) is "
                         "singular at the origin)", repr(args.at))
    if args.current is not None and not math.isfinite(args.current):
        raise InputError("--current", None, "a finite current in amperes", repr(args.current))
    _check_limit(args.current, getattr(model, "max_current_A", None), model.name)
    B, G = model.field_and_gradient(np.array(at), current=args.current)
    if not (np.all(np.isfinite(B)) and np.all(np.isfinite(G))):
        raise InputError("--at", None, "a point where the model's field is finite (metres, not far beyond the "
                         "map)", f"{args.at!r} gives a non-finite field", "check the units of --at (metres)")
    cur = model.current_A if args.current is None else float(args.current)
    out = {"B_nT": B.tolist(), "gradient_nT_per_m": G.tolist(), "F_nT": float(np.linalg.norm(B)),
           "position_m": at, "current_A": cur, "model": model.name,
           "reference_radius_m": model.reference_radius_m, "degree": model.degree, **_meta(args.instrument)}
    if args.out:
        from fluxcal.io import write_json

        write_json(args.out, out)
    sys.stdout.write(json.dumps(out) + "\n")
    return 0


def _load_map(path: str):
    from fluxcal.coils.turntable import CoilMap

    return CoilMap.from_toml(path)


def _fit(args: argparse.Namespace) -> int:
    from fluxcal.coils.fit import fit_coil_model
    from fluxcal.io import write_json

    if args.degree < 1:
        raise InputError("--degree", None, "an integer truncation degree >= 1", str(args.degree))
    if args.noise_nT is not None and not (math.isfinite(args.noise_nT) and args.noise_nT > 0):
        raise InputError("--noise-nT", None, "a positive noise level in nT", str(args.noise_nT))
    out = Path(args.out)
    if out.suffix.lower() != ".toml":
        raise InputError("--out", None, "a model file name ending in .toml", repr(args.out))
    with steps(args, ["read MAP", "fit"], "coil fit") as bar:
        cmap = _load_map(args.map)
        bar.next()
        fit = fit_coil_model(cmap, args.degree, noise_nT=args.noise_nT, name=args.name or out.stem)
        bar.next()
    if args.summary:
        write_json(args.summary, {**fit.summary(), **_meta(args.instrument), "map": str(args.map),
                                  "parameter_names": fit.parameter_names, "estimates_nT": fit.estimates,
                                  "sigma_nT": fit.sigma, "covariance_nT2": fit.covariance})
    fit.model.to_toml(out)
    sys.stdout.write(json.dumps({**fit.summary(), **_meta(args.instrument), "model": str(out)}) + "\n")
    return 0


def _truncation(args: argparse.Namespace) -> int:
    from fluxcal.coils.fit import truncation_study
    from fluxcal.io import write_json

    if args.max_degree < 1:
        raise InputError("--max-degree", None, "an integer >= 1", str(args.max_degree))
    mags = tuple(s.strip() for s in args.magnetometers.split(",") if s.strip())
    cmap = _load_map(args.map)
    bad = [m for m in mags if m not in cmap.positions]
    if bad or not mags:
        raise InputError("--magnetometers", None, f"magnetometers of {args.map} ({', '.join(cmap.positions)})",
                         repr(args.magnetometers))
    rows = [row for n in track(args, range(1, args.max_degree + 1), args.max_degree, "coil truncation", "degree")
            for row in truncation_study(cmap, [n], mags)]  # one fit per degree: the bar counts degrees
    doc = {**_meta(args.instrument), "map": str(args.map), "rows": rows}
    if args.out:
        write_json(args.out, doc)
    sys.stdout.write(json.dumps(doc) + "\n")
    return 0


def _simulate(args: argparse.Namespace) -> int:
    from fluxcal.simulate.coilmap import simulate_coil_map

    for opt, v in (("--noise-nT", args.noise_nT), ("--offset-sigma-nT", args.offset_sigma_nT),
                   ("--ambient-drift-nT", args.ambient_drift_nT)):
        if not (math.isfinite(v) and v >= 0):
            raise InputError(opt, None, "a non-negative value in nT", str(v))
    if not (math.isfinite(args.current) and args.current > 0):
        raise InputError("--current", None, "a positive current in amperes (the map uses +I and -I)",
                         str(args.current))
    if args.samples < 1:
        raise InputError("--samples", None, "at least 1 sample", str(args.samples))
    from fluxcal.simulate.coilmap import resolve_truth

    truth = resolve_truth(args.truth)
    _check_limit(args.current, getattr(truth, "max_current_A", None), getattr(truth, "name", str(args.truth)))
    with steps(args, ["simulate", "write"], "simulate coilmap") as bar:
        sim = simulate_coil_map(args.truth, profile=args.instrument, currents=(args.current, -args.current),
                                noise_nT=args.noise_nT, offset_sigma_nT=args.offset_sigma_nT,
                                ambient_drift_nT=args.ambient_drift_nT, samples=args.samples, seed=args.seed)
        bar.next()
        files = sim.write(args.out)
        bar.next()
    print("wrote " + ", ".join(str(p) for p in files.values()))
    return 0


def register(groups: dict[str, Any], top: Any) -> None:
    """Register ``coil field``, ``coil fit``, ``coil truncation`` and ``simulate coilmap``."""
    p = add_command(groups["coil"], "field", "field and gradient tensor of a coil model at a point (CONTRACT §3)",
                    "fluxcal coil field selene-samc-a --at 11.724,0,0 --current 2.6")
    p.add_argument("model", help="built-in model (selene-samc-a, selene-samc-b) or a model TOML file")
    p.add_argument("--at", required=True, metavar="X,Y,Z", help="point in coil coordinates, metres")
    p.add_argument("--current", type=finite_float, default=None,
                   help="coil current in A (default: the model's current_A)")
    p.add_argument("--out", help="also write the JSON to this file (atomically)")
    p.add_argument("--instrument", default="selene-lmag", help="instrument label written to the output")
    add_json_option(p)
    p.set_defaults(func=_field)

    p = add_command(groups["coil"], "fit", "fit Gauss coefficients to a turntable map (CONTRACT §3)",
                    "fluxcal coil fit map.toml --degree 4 --out samc-a.toml")
    p.add_argument("map", help="MAP.toml (data, reference_radius_m, [magnetometers])")
    p.add_argument("--degree", type=int, required=True, help="truncation degree N of eq. (7)")
    p.add_argument("--out", required=True, help="model TOML to write, with coefficients_sigma")
    p.add_argument("--noise-nT", type=finite_float, default=None,
                   help="known noise per component (1 sigma); default: estimated from the residuals")
    p.add_argument("--name", help="model name written to the file (default: the file stem)")
    p.add_argument("--summary", help="also write a JSON summary with the full covariance")
    p.add_argument("--instrument", default="selene-lmag", help="instrument label written to the outputs")
    add_progress_options(p)
    p.set_defaults(func=_fit)

    p = add_command(groups["coil"], "truncation", "misfit of intensity against truncation degree (Fig. 8)",
                    "fluxcal coil truncation map.toml --max-degree 8 --out truncation.json")
    p.add_argument("map", help="MAP.toml")
    p.add_argument("--max-degree", type=int, default=8, help="largest truncation degree (default 8)")
    p.add_argument("--magnetometers", default="1,2,3,4", help="magnetometers to report (default 1,2,3,4)")
    p.add_argument("--out", help="JSON file to write")
    p.add_argument("--instrument", default="selene-lmag", help="instrument label written to the output")
    add_json_option(p)
    add_progress_options(p)
    p.set_defaults(func=_truncation)

    p = add_command(groups["simulate"], "coilmap", "simulate the SAM-C turntable map of Fig. 7 (with known truth)",
                    "fluxcal simulate coilmap --model loops-a --seed 1 --out coilmap")
    p.add_argument("--out", required=True, help="folder for map.toml, map.csv, truth.json (and truth.toml)")
    p.add_argument("--model", dest="truth", default="selene-samc-a",
                   help="the true coil: selene-samc-a|selene-samc-b (Table 9), loops-a|loops-b (Biot-Savart loops), "
                        "or a model TOML (default selene-samc-a)")
    # --truth names an output (the known truth) in every other simulator; here it was the input model: kept
    # as a hidden alias of --model so that existing scripts run
    p.add_argument("--truth", dest="truth", help=argparse.SUPPRESS)
    p.add_argument("--instrument", default="selene-lmag", help="profile with the [map_experiment] section")
    p.add_argument("--current", type=finite_float, default=2.0, help="current magnitude, A (the map uses +I and -I)")
    p.add_argument("--noise-nT", type=finite_float, default=0.05, help="sensor noise per component, nT (1 sigma)")
    p.add_argument("--offset-sigma-nT", type=finite_float, default=3.0, help="spread of magnetometer offsets, nT")
    p.add_argument("--ambient-drift-nT", type=finite_float, default=1.0, help="ambient drift between angles, nT")
    p.add_argument("--samples", type=int, default=1, help="samples per angle, current and magnetometer")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    add_progress_options(p)
    p.set_defaults(func=_simulate)
