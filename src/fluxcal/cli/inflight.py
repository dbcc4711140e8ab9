"""CLI of the in-flight alignment area: ``inflight budget``, ``inflight fit`` and ``simulate samc``."""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path
from typing import Any

from fluxcal import __version__
from fluxcal.cli._progress import add_progress_options, steps
from fluxcal.cli._util import add_command, add_json_option, parse_floats
from fluxcal.errors import InputError

__all__ = ["register"]


def _num(text: str | None, option: str, kind: type = float, default: Any = None) -> Any:
    """Parse a positive finite number given on the command line, or raise the contract's InputError."""
    if text is None:
        return default
    try:
        v = kind(text)
    except (TypeError, ValueError):
        raise InputError(option, None, f"a positive {'integer' if kind is int else 'number'}", repr(text)) from None
    if not (v > 0) or v == float("inf"):
        raise InputError(option, None, f"a positive {'integer' if kind is int else 'number'}", repr(text))
    return v


def _warn_line(w: warnings.WarningMessage) -> None:
    print(f"fluxcal: warning: {' '.join(str(w.message).split())}", file=sys.stderr)


def _budget(args: argparse.Namespace) -> int:
    from fluxcal.inflight import budget_for_profile, parse_free
    from fluxcal.inflight.model import resolve_profile

    prof = resolve_profile(args.instrument)
    free = parse_free(args.free)
    att = parse_floats(args.attitude, 3, "--attitude") if args.attitude else None
    b = budget_for_profile(prof, current_A=_num(args.current, "--current"), noise_nT=_num(args.noise_nT, "--noise-nT"),
                           samples=_num(args.samples, "--samples"), free=free, attitude_deg=att)
    doc = {**b.to_dict(), "instrument": prof.name, "fluxcal_version": __version__}
    print(json.dumps(doc, indent=2))
    return 0




def _fit(args: argparse.Namespace) -> int:
    from fluxcal.calibration.documents import AlignmentDocument
    from fluxcal.inflight import fit_events, parse_free
    from fluxcal.inflight.model import resolve_profile

    out = Path(args.out)
    _check_out(out)
    prof = resolve_profile(args.instrument)
    free = parse_free(args.free)
    try:
        degree = int(args.degree)
    except ValueError:
        raise InputError("--degree", None, "an integer 0..10", repr(args.degree)) from None
    if not 0 <= degree <= 10:
        raise InputError("--degree", None, "an integer 0..10", repr(args.degree))
    noise = _num(args.noise_nT, "--noise-nT")
    bandwidth = _num(args.bandwidth_s, "--bandwidth-s")
    with steps(args, ["read and fit the events", "trend and document"], "inflight fit") as st:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            fit = fit_events(args.events, prof, free=free, degree=degree, noise_nT=noise)
        st.next()
        for w in caught:
            _warn_line(w)
        doc = AlignmentDocument.from_fit(fit, prof.name, __version__, bandwidth_s=bandwidth, source=str(out))
        st.next()
    doc.to_json(out)
    from fluxcal.io.jsontext import dumps_indented

    # the fit summary's keys as the file holds them (a JSON round trip of the small top level), not read back
    args.summary_document = json.loads(dumps_indented({k: v for k, v in doc.raw.items()
                                                       if k not in ("events", "series", "trend")}))
    return 0  # the summary (cli._summary, from summary_document) or --json's document is printed once published


def _check_out(out: Path) -> None:
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(str(out), None, "an output path in an existing folder", f"no folder {str(folder)!r}",
                         "create the folder first")


def _simulate(args: argparse.Namespace) -> int:
    from fluxcal.io import write_json
    from fluxcal.simulate.samc import simulate_samc

    out = Path(args.out)
    _check_out(out)
    try:
        seed = int(args.seed)
    except ValueError:
        raise InputError("--seed", None, "an integer", repr(args.seed)) from None
    drift = parse_floats(args.drift_deg, 3, "--drift-deg")
    off = parse_floats(args.offset_deg, 3, "--offset-deg")
    offm = parse_floats(args.offset_m, 3, "--offset-m")
    n_events = _num(args.events, "--events", int)
    sim = simulate_samc(n_events=n_events, seed=seed, profile=args.instrument,
                        current_A=_num(args.current, "--current"),
                        noise_nT=_num(args.noise_nT, "--noise-nT"), spacing_s=_num(args.spacing_s, "--spacing-s"),
                        offset_deg=tuple(off),
                        drift_pp_deg=tuple(drift), offset_m=tuple(offm), lazy=True)  # samples made as written
    truth_path = Path(args.truth) if args.truth else out.with_name(out.stem + "-truth.json")
    from fluxcal.cli._progress import bar

    with bar(args, sim.n_samples, f"simulate samc ({n_events} events)", "sample", scale=True) as b:
        sim.write_csv(out, utc=not args.no_utc, on_block=b.update)  # total samples: rate and ETA
    write_json(truth_path, {"instrument": sim.config["instrument"], "fluxcal_version": __version__,
                            "config": sim.config, "truth": sim.truth.to_dict()})
    print(f"{out}: {n_events} event(s), {sim.n_samples} samples; truth in {truth_path}")
    return 0


def register(groups: dict[str, Any], top: Any) -> None:
    """Register ``inflight budget``, ``inflight fit`` and ``simulate samc``."""
    g = groups["inflight"]
    p = add_command(g, "budget", "linearized error budget of the SAM-C alignment (eqs. 13-27): condition number, "
                    "singular values, standard errors",
                    "fluxcal inflight budget --current 2.6 --noise-nT 0.0707 --samples 288 --free a,b,g,x,z",
                    writes=False)
    p.add_argument("--instrument", default="selene-lmag", help="profile name or path (default selene-lmag)")
    p.add_argument("--current", default="2.0", help="coil current, A (default 2.0)")
    p.add_argument("--noise-nT", dest="noise_nT", default=None,
                   help="noise per component, nT, one sigma (default the profile's noise_level_nT, 0.1; "
                        "0.0707 reproduces the paper's eqs. 24-27)")
    p.add_argument("--samples", default="1",
                   help="number of repeated measurement pairs N (default 1; the paper's set: 288)")
    p.add_argument("--free", default=None, help="free parameters among a,b,g,x,y,z (default a,b,g,x,z)")
    p.add_argument("--attitude", default=None, help="nominal alpha,beta,gamma in degrees (default the profile's)")
    add_json_option(p)
    p.set_defaults(func=_budget)

    p = add_command(g, "fit", "fit the magnetometer alignment to SAM-C events (EVENTS.csv) -> ALIGNMENT.json",
                    "fluxcal inflight fit EVENTS.csv --out ALIGNMENT.json")
    p.add_argument("events", help="EVENTS.csv: event, coil, time_s, current_A, bx, by, bz [, utc]")
    p.add_argument("--instrument", default="selene-lmag", help="profile name or path (default selene-lmag)")
    p.add_argument("--free", default=None,
                   help="free parameters among a,b,g,x,y,z (default a,b,g,x,z; six warn: condition ~2400)")
    p.add_argument("--out", required=True, help="ALIGNMENT.json to write")
    p.add_argument("--degree", default="3", help="degree of the natural-field background per run (3)")
    p.add_argument("--noise-nT", dest="noise_nT", default=None,
                   help="known sensor noise per component, nT (default: estimated from the residuals)")
    p.add_argument("--bandwidth-s", dest="bandwidth_s", default=None,
                   help="trend smoother bandwidth, s (default twice the median event spacing)")
    add_progress_options(p)
    p.set_defaults(func=_fit)

    p = add_command(groups["simulate"], "samc", "simulate SAM-C calibration events in orbit -> EVENTS.csv "
                    "(and the truth as JSON)", "fluxcal simulate samc --events 60 --seed 1 --out EVENTS.csv")
    p.add_argument("--out", required=True, help="EVENTS.csv to write")
    p.add_argument("--truth", default=None, help="truth JSON (default <out stem>-truth.json)")
    p.add_argument("--events", default="60", help="number of events (60)")
    p.add_argument("--seed", default="0", help="random seed (0)")
    p.add_argument("--instrument", default="selene-lmag", help="profile name or path")
    p.add_argument("--current", default=None, help="amplitude, A (default 2.6)")
    p.add_argument("--noise-nT", dest="noise_nT", default=None,
                   help="sensor noise per component, nT (default 0.1)")
    p.add_argument("--spacing-s", dest="spacing_s", default="600",
                   help="time between events, s (600)")
    p.add_argument("--drift-deg", dest="drift_deg", default="0.1,0.3,0.1",
                   help="peak-to-peak thermal drift of alpha,beta,gamma over an orbit, deg (0.1,0.3,0.1)")
    p.add_argument("--offset-deg", dest="offset_deg", default="0.05,-0.1,0.08",
                   help="mean true angle deviation, deg")
    p.add_argument("--offset-m", dest="offset_m", default="0.01,0,-0.02", help="true position deviation, m")
    p.add_argument("--no-utc", dest="no_utc", action="store_true", help="omit the utc column")
    add_progress_options(p)
    p.set_defaults(func=_simulate)
