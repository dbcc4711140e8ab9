"""CLI of the spin calibration (CONTRACT §8): ``spin fit``, ``spin gradiometry``, ``simulate spinner``."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from fluxcal import __version__
from fluxcal.cli._progress import add_progress_options
from fluxcal.cli._util import LazyModule, add_command, finite_float
from fluxcal.errors import InputError

np = LazyModule("numpy")  # imported on first use: --help stays free of numpy

__all__ = ["register"]


def register(groups: dict[str, Any], top: Any) -> None:
    """Register ``spin fit``, ``spin gradiometry`` and ``simulate spinner``."""
    p = add_command(groups["spin"], "fit",
                    "spin-plane offsets, relative gain, non-orthogonality and spin-axis pick-up from the spin tone; "
                    "O_z from the natural field (CONTRACT section 8)",
                    "fluxcal spin fit spinner/outboard.csv --interval-hours 6 --out SPIN.json")
    p.add_argument("data", metavar="DATA", help="CSV (time, bx, by, bz in nT, spin_phase_deg) or a CDF "
                   "(epoch, b, spin_phase_deg)")
    p.add_argument("--out", required=True, metavar="SPIN.json")
    p.add_argument("--interval-hours", type=finite_float, default=None, metavar="H",
                   help="fit per interval of H hours (default: the whole file)")
    p.add_argument("--oz-interval-s", type=finite_float, default=600.0, metavar="T",
                   help="interval of the natural-field fit of O_z, s")
    p.add_argument("--instrument", default="spinner", help="instrument name written into SPIN.json")
    p.add_argument("--json", action="store_true", help="print SPIN.json instead of the short summary")
    add_progress_options(p)
    p.set_defaults(func=_spin_fit)

    p = add_command(groups["spin"], "gradiometry",
                    "the spacecraft-field factor kappa from an outboard and an inboard sensor "
                    "(B = B_o - kappa (B_i - B_o), IMAP L1D's convention)",
                    "fluxcal spin gradiometry spinner/outboard.csv spinner/inboard.csv --out GRAD.json "
                    "--apply corrected.csv")
    p.add_argument("outboard", metavar="OUTBOARD", help="the outboard sensor's DATA (as for 'spin fit')")
    p.add_argument("inboard", metavar="INBOARD", help="the inboard sensor's DATA, the same times")
    p.add_argument("--out", required=True, metavar="GRAD.json")
    p.add_argument("--kind", default="scalar", choices=("scalar", "matrix"), help="kappa a scalar or a 3x3 matrix")
    p.add_argument("--spin-outboard", default=None, metavar="SPIN.json",
                   help="correct OUTBOARD with its spin calibration first (first interval's K and O)")
    p.add_argument("--spin-inboard", default=None, metavar="SPIN.json",
                   help="correct INBOARD with its spin calibration first")
    p.add_argument("--apply", dest="apply_out", default=None, metavar="CORRECTED.csv",
                   help="also write the corrected field B_o - kappa (B_i - B_o) (time, bx, by, bz, spin_phase_deg)")
    p.add_argument("--json", action="store_true", help="print GRAD.json instead of the short summary")
    add_progress_options(p)
    p.set_defaults(func=_gradiometry)

    p = add_command(groups["simulate"], "spinner",
                    "a spinning spacecraft with two sensors on a boom, solar wind, spacecraft dipole, the section-8 "
                    "errors (input of 'spin fit' and 'spin gradiometry')",
                    "fluxcal simulate spinner --out spinner --seed 1 --hours 6 --spin-period-s 15")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="folder: outboard.csv, inboard.csv (or .cdf) and truth.json")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--hours", type=finite_float, default=2.0)
    p.add_argument("--rate-Hz", type=finite_float, default=1.0)
    p.add_argument("--spin-period-s", type=finite_float, default=15.0)
    p.add_argument("--spin-drift", type=finite_float, default=0.01,
                   help="relative change of the spin period over the run")
    p.add_argument("--compressive-fraction", type=finite_float, default=0.02, help="relative rms of |B|")
    p.add_argument("--field-nT", type=finite_float, default=5.0)
    p.add_argument("--noise-nT", type=finite_float, default=0.02)
    p.add_argument("--gaps", type=int, default=2, help="number of random data gaps")
    p.add_argument("--jitter", type=finite_float, default=0.2, help="sampling-time jitter, in samples")
    p.add_argument("--heater-moment", type=finite_float, default=0.03,
                   help="switched spacecraft dipole moment, A m^2 (0: a static spacecraft field only)")
    p.add_argument("--static-moment", type=finite_float, default=0.05, help="static spacecraft dipole moment, A m^2")
    p.add_argument("--format", default="csv", choices=("csv", "cdf"))
    add_progress_options(p)
    p.set_defaults(func=_simulate_spinner)


def _finite_positive(opt: str, v: float | None, allow_zero: bool = False) -> None:
    if v is None:
        return
    if not (math.isfinite(v) and (v > 0 or (allow_zero and v == 0))):
        raise InputError(opt, None, "a non-negative finite number" if allow_zero else "a positive finite number", v)


def _spin_fit(args: argparse.Namespace) -> int:
    from fluxcal.io.atomic import write_json
    from fluxcal.spin import fit_spin, read_spin_data

    _finite_positive("--interval-hours", args.interval_hours)
    _finite_positive("--oz-interval-s", args.oz_interval_s)
    from fluxcal.cli._progress import steps

    with steps(args, ["read DATA", "fit"], "spin fit") as bar:
        d = read_spin_data(args.data)
        bar.next()
        res = fit_spin(d.time, d.phase_deg, d.b, args.interval_hours, args.oz_interval_s, source=str(args.data),
                       row_offset=d.row_offset, row_label=d.row_label, elapsed_s=d.elapsed_s())
        bar.next()
    doc = res.to_dict(args.instrument, __version__)
    write_json(args.out, doc)
    if args.json:
        import json

        print(json.dumps(doc, indent=1))
    else:
        from fluxcal.cli._summary import format_pm

        print(f"spin fit: {len(doc['intervals'])} interval(s) -> {args.out}")
        for iv in res.intervals:
            vals = ", ".join(f"{n} = {format_pm(iv.values[n], iv.sigmas[n])}" for n in iv.determined)
            print(f"  {iv.n_spins} spins, period {iv.spin_period_s:.4g} s: {vals}"
                  + (f"; undetermined: {', '.join(iv.undetermined)}" if iv.undetermined else ""))
    return 0


def _spin_correction(path: str | None) -> tuple[Any, Any] | None:
    """``(K, O)`` of the first interval of a SPIN.json, or None."""
    if path is None:
        return None
    import json

    from fluxcal.spin.model import k_matrix

    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
        iv = doc["intervals"][0]
        k = {n: iv["matrix"][n] for n in ("k_yx", "k_yy", "k_zx", "k_zy")}
        o = [iv["offset_nT"][c] for c in "xyz"]
    except (OSError, ValueError, KeyError, IndexError, TypeError) as exc:
        raise InputError(path, None, "a SPIN.json with intervals[0].matrix and .offset_nT",
                         f"{type(exc).__name__}: {exc}") from None
    kv = [float(v) if v is not None else (1.0 if n == "k_yy" else 0.0) for n, v in k.items()]
    ov = [float(v) if v is not None else 0.0 for v in o]
    return k_matrix(*kv), np.array(ov)


def _gradiometry(args: argparse.Namespace) -> int:
    from fluxcal.io.atomic import write_json
    from fluxcal.spin import apply_gradiometry, correct_spin, fit_gradiometry, read_spin_data

    if Path(args.outboard).resolve() == Path(args.inboard).resolve():
        raise InputError(str(args.inboard), None, "the inboard sensor's file, not OUTBOARD again",
                         f"the same file as {args.outboard}")
    o = read_spin_data(args.outboard)
    i = read_spin_data(args.inboard)
    # the exact times (TT2000) where both files have them, else UTC ns on both sides
    exact = o.tt2000 is not None and i.tt2000 is not None
    ot, it = ((o.exact_ns(), i.exact_ns()) if exact else
              (o.time.astype("datetime64[ns]").astype(np.int64), i.time.astype("datetime64[ns]").astype(np.int64)))
    if ot.shape != it.shape or not np.array_equal(ot, it):
        found = (f"{i.time.size} samples against {o.time.size}" if ot.shape != it.shape else
                 f"sample {int(np.flatnonzero(ot != it)[0])} at {i.time[np.flatnonzero(ot != it)[0]]}")
        raise InputError(str(args.inboard), None, f"the same sample times as {args.outboard} (simultaneous sensors)",
                         found, "resample both sensors onto one time base")
    if np.array_equal(o.b, i.b) or (o.sensor and o.sensor == i.sensor):
        raise InputError(str(args.inboard), None, "a second sensor (inboard)",
                         f"the same sensor as {args.outboard}"
                         + (f" ({o.sensor})" if o.sensor else " (identical data)"),
                         "give the outboard and the inboard sensor's files")
    bo, bi = o.b, i.b
    for data, path, name in ((o, args.spin_outboard, "o"), (i, args.spin_inboard, "i")):
        corr = _spin_correction(path)
        if corr is not None:
            fixed = correct_spin(data.b, *corr)
            bo, bi = (fixed, bi) if name == "o" else (bo, fixed)
    from fluxcal.spin import unwrap_phase

    sec = o.elapsed_s()
    ph, _ = unwrap_phase(sec, o.phase_deg, str(args.outboard), o.row_offset, o.row_label)
    gap = np.abs(np.mod(i.phase_deg - o.phase_deg + 180.0, 360.0) - 180.0)
    if gap.max() > 1.0:
        j = int(np.argmax(gap))
        raise InputError(str(args.inboard), f"sample {j}, column 'spin_phase_deg'",
                         f"the spin phase of {args.outboard} (one spacecraft, within 1 deg)",
                         f"{i.phase_deg[j]:.6g} deg against {o.phase_deg[j]:.6g} deg")
    static = args.spin_outboard is not None and args.spin_inboard is not None
    g = fit_gradiometry(bo, bi, args.kind, phase_rad=ph, static=static)
    doc = {"fluxcal_version": __version__, "outboard": str(args.outboard), "inboard": str(args.inboard),
           "spin_outboard": args.spin_outboard, "spin_inboard": args.spin_inboard,
           "frame": "the sensors' common (spinning) frame; fitted despun",
           "static_field_used": static,
           "static_field_note": ("both sensors' offsets removed by their SPIN.json: the static spacecraft field is used"
                                 if static else "no SPIN.json for both sensors: their offsets are unknown, so only the "
                                 "time-varying spacecraft field fixes kappa (give --spin-outboard and --spin-inboard "
                                 "to use the static field too)"),
           **g.to_dict()}
    if args.apply_out:
        if not g.determined:
            raise InputError(str(args.outboard), None, "a time-varying spacecraft field that fixes kappa (to --apply)",
                             g.note, "drop --apply")
        from fluxcal.simulate.spinner import write_spin_csv

        write_spin_csv(args.apply_out, o.time, apply_gradiometry(bo, bi, g.kappa), o.phase_deg, o.tt2000)
    write_json(args.out, doc)
    if args.json:
        import json

        print(json.dumps(doc, indent=1))
    elif g.determined:
        from fluxcal.cli._summary import format_pm

        k = np.atleast_1d(g.kappa if g.kind == "scalar" else np.diag(g.kappa))
        s = np.atleast_1d(g.sigma if g.kind == "scalar" else np.diag(g.sigma))
        vals = ", ".join(format_pm(float(a), float(b)) for a, b in zip(k.ravel(), s.ravel(), strict=True))
        print(f"spin gradiometry: kappa ({g.kind}{', diagonal' if g.kind == 'matrix' else ''}) = {vals} "
              f"-> {args.out}")
    else:
        print(f"spin gradiometry: kappa undetermined ({g.note}) -> {args.out}")
    return 0


def _simulate_spinner(args: argparse.Namespace) -> int:
    from fluxcal.simulate.spinner import simulate_spinner, write_spinner

    for opt, v in (("--hours", args.hours), ("--rate-Hz", args.rate_Hz), ("--spin-period-s", args.spin_period_s),
                   ("--field-nT", args.field_nT)):
        _finite_positive(opt, v)
    for opt, v in (("--compressive-fraction", args.compressive_fraction), ("--noise-nT", args.noise_nT),
                   ("--jitter", args.jitter), ("--heater-moment", args.heater_moment),
                   ("--static-moment", args.static_moment)):
        _finite_positive(opt, v, allow_zero=True)
    if not -0.5 < args.spin_drift < 0.5:
        raise InputError("--spin-drift", None, "a relative change between -0.5 and 0.5", args.spin_drift)
    if args.jitter >= 0.5:
        raise InputError("--jitter", None, "less than half a sample (times stay increasing)", args.jitter)
    n = args.hours * 3600 * args.rate_Hz
    if not 100 <= n <= 2e7:
        raise InputError("--hours", None, "between 100 and 2e7 samples (hours x 3600 x rate)", n)
    if args.gaps < 0:
        raise InputError("--gaps", None, "a non-negative integer", args.gaps)
    from fluxcal.cli._progress import steps

    with steps(args, ["simulate", "write"], "simulate spinner") as bar:
        sim = simulate_spinner(hours=args.hours, rate_Hz=args.rate_Hz, spin_period_s=args.spin_period_s,
                               drift=args.spin_drift, compressive_fraction=args.compressive_fraction,
                               field_nT=args.field_nT, noise_nT=args.noise_nT, jitter=args.jitter, gaps=args.gaps,
                               static_moment=args.static_moment, heater_moment=args.heater_moment, seed=args.seed)
        bar.next()
        write_spinner(sim, args.out, args.format)
        bar.next()
    print(f"simulate spinner: outboard.{args.format}, inboard.{args.format}, truth.json -> {args.out}")
    return 0
