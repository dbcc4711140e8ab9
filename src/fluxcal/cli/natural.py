"""CLI of natural-field calibration: ``offset inflight``, ``scalar fit``, ``simulate solarwind``,
``simulate scalar`` (CONTRACT §6)."""

from __future__ import annotations

import argparse
import math
from typing import Any

from fluxcal import __version__
from fluxcal.cli._progress import add_progress_options
from fluxcal.cli._util import LazyModule, add_command, finite_float, parse_floats
from fluxcal.errors import InputError

np = LazyModule("numpy")  # imported on first use: --help stays free of numpy

__all__ = ["register"]

_XYZ = ("x", "y", "z")


def register(groups: dict[str, Any], top: Any) -> None:
    """Register ``offset inflight``, ``scalar fit``, ``simulate solarwind`` and ``simulate scalar``."""
    p = add_command(groups["offset"], "inflight",
                    "zero offsets in flight from the natural field (Davis-Smith family)",
                    "fluxcal offset inflight solarwind.csv --interval-s 600 --out offsets-inflight.json")
    p.add_argument("data", metavar="DATA", help="CSV (time, bx, by, bz in nT) or an L1 CDF")
    p.add_argument("--out", required=True, metavar="OFFSETS.json")
    p.add_argument("--interval-s", type=finite_float, default=600.0, metavar="T",
                   help="interval length in seconds (default 600)")
    p.add_argument("--range", type=int, default=None, help="range the offsets are for (default: the profile's)")
    p.add_argument("--instrument", default="selene-lmag", help="profile name or path (default selene-lmag)")
    p.add_argument("--method", default="belcher", choices=("belcher", "davis-smith"),
                   help="belcher: variance of |B-O| (default, unbiased by compression); davis-smith: of |B-O|^2")
    p.add_argument("--combine", default="mean", choices=("mean", "weighted"),
                   help="combination of the intervals: mean (default; sample covariance of the mean, honest "
                        "in Monte Carlo) or weighted (inverse-covariance, Birge-inflated; z spread about 1.2)")
    p.add_argument("--min-rotation", type=finite_float, default=0.1,
                   help="least sqrt(smallest eigenvalue of cov B)/<|B|> of an interval (default 0.1)")
    p.add_argument("--max-compressibility", type=finite_float, default=0.05,
                   help="largest std|B-O|/<|B-O|> of an interval after its fit (default 0.05)")
    p.add_argument("--min-samples", type=int, default=32, help="least samples per interval (default 32)")
    p.add_argument("--field", default=None, help="CDF: the field variable (or three, comma-separated)")
    p.add_argument("--frame", default="input", choices=("input", "sensor"),
                   help="input: offsets in the frame of DATA (default); sensor: DATA are orthogonal "
                        "sensor-mirror vectors (L1 *_sensor) and the offsets are converted to the sensor "
                        "frame that 'fluxcal apply' subtracts (O_sensor = C_eps O_mirror)")
    p.add_argument("--ground", default=None, metavar="RESULT.json",
                   help="with --frame sensor: C_eps from this ground result's average sensor angles "
                        "(default: the profile's)")
    p.add_argument("--previous", default=None, metavar="OFFSETS.json",
                   help="the offsets already subtracted from DATA (e.g. those 'apply' used): the result is "
                        "previous + residual, ready for 'apply'")
    add_progress_options(p)
    p.set_defaults(func=_offset_inflight)

    p = add_command(groups["scalar"], "fit",
                    "scales, offsets and non-orthogonality from a scalar reference",
                    "fluxcal scalar fit scalar.csv --out scalar.json")
    p.add_argument("data", metavar="DATA", help="CSV (time, bx, by, bz, f in nT) or a CDF with a field and a scalar")
    p.add_argument("--out", required=True, metavar="SCALAR.json")
    p.add_argument("--hold", default="", metavar="NAME[=VALUE],...",
                   help="hold parameters at prior values (nominal: scale 1, offset 0, angle 0), "
                        "e.g. scale_x,scale_y=1.001")
    p.add_argument("--prior", default=None, metavar="SCALAR.json",
                   help="prior (and starting) values from an earlier SCALAR.json's 'parameters' "
                        "(default nominal); held and undetermined parameters stay at them")
    p.add_argument("--tolerance-nT", type=finite_float, default=0.5,
                   help="a combination with 1-sigma above this (nT-equivalent) is undetermined (default 0.5)")
    p.add_argument("--covariance", default="batch", choices=("batch", "white"),
                   help="batch (default): the sigma method chosen by the residuals' autocorrelation (white, "
                        "hac-ar1 or batch-spread; named in SCALAR.json sigma_method); white: sigma^2 (J^T J)^-1")
    p.add_argument("--instrument", default="selene-lmag", help="profile name written into the output")
    p.add_argument("--field", default=None, help="CDF: the field variable (or three, comma-separated)")
    p.add_argument("--scalar", default=None, help="CDF: the scalar variable")
    add_progress_options(p)
    p.set_defaults(func=_scalar_fit)

    p = add_command(groups["simulate"], "solarwind",
                    "solar-wind field data with known zero offsets (input of 'offset inflight')",
                    "fluxcal simulate solarwind --duration-s 21600 --offset 0.8,-0.5,1.2 --out solarwind.csv")
    p.add_argument("--out", required=True, metavar="DATA.csv")
    p.add_argument("--truth", default=None, metavar="TRUTH.json", help="also write the true offsets here")
    p.add_argument("--duration-s", type=finite_float, default=21600.0)
    p.add_argument("--rate-Hz", type=finite_float, default=1.0)
    p.add_argument("--field-nT", type=finite_float, default=5.0)
    p.add_argument("--offset", default="0.8,-0.5,1.2", metavar="X,Y,Z", help="true offsets, nT")
    p.add_argument("--rotation", type=finite_float, default=0.6, help="angular amplitude of the fluctuations")
    p.add_argument("--compressibility", type=finite_float, default=0.02, help="relative rms of |B|")
    p.add_argument("--noise-nT", type=finite_float, default=0.05)
    p.add_argument("--correlation-time-s", type=finite_float, default=300.0)
    p.add_argument("--seed", type=int, default=0)
    add_progress_options(p)
    p.set_defaults(func=_simulate_solarwind)

    p = add_command(groups["simulate"], "scalar",
                    "vector readings and a scalar reference with large field rotations (input of 'scalar fit')",
                    "fluxcal simulate scalar --samples 2000 --out scalar.csv --truth scalar-truth.json")
    p.add_argument("--out", required=True, metavar="DATA.csv")
    p.add_argument("--truth", default=None, metavar="TRUTH.json")
    p.add_argument("--samples", type=int, default=2000)
    p.add_argument("--noise-nT", type=finite_float, default=0.1)
    p.add_argument("--scalar-noise-nT", type=finite_float, default=0.05)
    p.add_argument("--seed", type=int, default=0)
    add_progress_options(p)
    p.set_defaults(func=_simulate_scalar)


def _instrument(name: str) -> Any:
    from fluxcal.profile import load_profile
    return load_profile(name)


def _offset_inflight(args: argparse.Namespace) -> int:
    from fluxcal.calibration.documents import GroundDocument, OffsetsDocument
    from fluxcal.natural import estimate_offsets, read_natural

    prof = _instrument(args.instrument)
    range_index = args.range if args.range is not None else int(prof.raw.get("default_range", 0))
    if range_index not in prof.ranges:
        raise InputError("--range", None, f"a range of {prof.name} ({', '.join(map(str, prof.ranges))})", range_index)
    # each document read once, bounded by its class against the instrument's profile, before any work
    ground = GroundDocument.from_json(args.ground, prof) if args.ground else None
    prev_doc = OffsetsDocument.from_json(args.previous, prof) if args.previous else None
    for opt, val, lo in (("--interval-s", args.interval_s, 0.0), ("--min-rotation", args.min_rotation, 0.0),
                         ("--max-compressibility", args.max_compressibility, 0.0)):
        if not (math.isfinite(val) and val > lo):
            raise InputError(opt, None, "a positive finite number", val)
    if args.min_samples < 4:
        raise InputError("--min-samples", None, "an integer >= 4", args.min_samples)
    from fluxcal.cli._progress import steps

    with steps(args, ["read DATA", "fit the intervals"], "offset inflight") as bar:  # a terminal or --progress
        data = read_natural(args.data, need_scalar=False, min_rows=args.min_samples, field=args.field,
                            range_index=range_index)
        bar.next()
        c_eps = _c_epsilon(ground, prof) if args.frame == "sensor" else None
        previous = _previous_offsets(prev_doc, range_index, prof.name) if prev_doc is not None else None
        res = estimate_offsets(data.seconds, data.b, args.interval_s, args.method, args.min_rotation,
                               args.max_compressibility, args.min_samples, source=str(args.data),
                               combine=args.combine)
        bar.next()
    doc = OffsetsDocument.from_inflight(res, data, prof.name, range_index, __version__).to_dict()
    tab = doc["ranges"][str(range_index)]
    o, cov, residual = res.for_apply(c_eps, previous)
    if c_eps is not None:
        doc["frame"] = "sensor frame of 'fluxcal apply' (O_sensor = C_eps O_mirror); subtracted from A M"
    if previous is not None:
        doc["residual_offset_nT"] = dict(zip(_XYZ, residual.tolist(), strict=True))
        doc["previous_offsets"] = str(args.previous)
    tab["offset_nT"] = dict(zip(_XYZ, o.tolist(), strict=True))
    tab["offset_sigma_nT"] = dict(zip(_XYZ, np.sqrt(np.diag(cov)).tolist(), strict=True))
    tab["offset_covariance_nT2"] = cov.tolist()
    # drift/step tests, the time-resolved product and the aligned-compression corrections (extra keys)
    doc.update(res.evidence(data.time[0], c_eps, previous))
    OffsetsDocument.from_dict(doc, str(args.out)).to_json(args.out)
    return 0


def _c_epsilon(ground: Any, prof: Any) -> np.ndarray:
    """Cε of the ground result's average angles (the GroundDocument of --ground), else of the profile's."""
    from fluxcal.geometry import c_epsilon_from_angles
    from fluxcal.profile import SENSOR_ANGLE_KEYS

    if ground is not None:
        return np.array(ground.c_epsilon)
    return c_epsilon_from_angles(np.deg2rad([prof.sensor_angles_deg[k] for k in SENSOR_ANGLE_KEYS]))




def _previous_offsets(d: Any, range_index: int, instrument: str | None = None) -> np.ndarray:
    """The offsets of ``range_index`` of the OffsetsDocument of --previous (of ``instrument``)."""
    if instrument is not None and d.instrument is not None and d.instrument != instrument:
        raise InputError(str(d.source), "key 'instrument'", f"offsets of {instrument!r} (--instrument)",
                         repr(d.instrument), "use the OFFSETS.json of this instrument")
    return np.array(d.range(range_index, "the range in use").offset_nT)


def _parse_hold(text: str) -> dict[str, float | None]:
    from fluxcal.natural.scalar import PARAMETER_NAMES

    out: dict[str, float | None] = {}
    for item in [s.strip() for s in text.split(",") if s.strip()]:
        name, _, val = item.partition("=")
        name = name.strip()
        if name not in PARAMETER_NAMES:
            raise InputError("--hold", None, f"parameter names among {', '.join(PARAMETER_NAMES)}", repr(name))
        if val:
            try:
                v = float(val)
            except ValueError:
                raise InputError("--hold", f"parameter {name!r}", "a number after '='", repr(val)) from None
            if not math.isfinite(v):
                raise InputError("--hold", f"parameter {name!r}", "a finite number", repr(val))
            out[name] = v
        else:
            out[name] = None
    return out


def _scalar_prior(path: str) -> np.ndarray:
    from fluxcal.calibration.documents import ScalarDocument
    from fluxcal.natural.scalar import PARAMETER_NAMES

    d = ScalarDocument.from_json(path)
    return np.array([d.parameters[ScalarDocument.NAMES.index(k)] for k in PARAMETER_NAMES])


def _scalar_fit(args: argparse.Namespace) -> int:
    from fluxcal.calibration.documents import ScalarDocument
    from fluxcal.natural import fit_scalar, read_natural

    hold = _parse_hold(args.hold)
    if not (math.isfinite(args.tolerance_nT) and args.tolerance_nT > 0):
        raise InputError("--tolerance-nT", None, "a positive finite number", args.tolerance_nT)
    prior = _scalar_prior(args.prior) if args.prior else None
    from fluxcal.cli._progress import steps

    with steps(args, ["read DATA", "fit"], "scalar fit") as bar:  # a terminal or --progress
        data = read_natural(args.data, need_scalar=True, min_rows=1, field=args.field, scalar=args.scalar)
        bar.next()
        res = fit_scalar(data.b, data.f, hold=hold, prior=prior, tolerance_nT=args.tolerance_nT,
                         covariance=args.covariance, source=str(args.data))
        bar.next()
    try:
        doc = ScalarDocument.from_result(res, data, args.instrument, __version__, str(args.out))
    except InputError as exc:  # the fit's own result outside a calibration's bounds: said as such
        walked = " along a valley the data do not close (status valley)" if res.status == "valley" else ""
        raise InputError(args.data, exc.where, f"a fit whose result is a calibration ({exc.expected})",
                         f"{exc.found} after the fit{walked}",
                         "the data do not determine the parameters freed: keep the default --tolerance-nT, or "
                         "--hold some of them") from None
    doc.to_json(args.out)
    return 0


def _positive(opt: str, v: float, allow_zero: bool = False) -> None:
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise InputError(opt, None, "a non-negative finite number" if allow_zero else "a positive finite number", v)


def _simulate_solarwind(args: argparse.Namespace) -> int:
    from fluxcal.io.atomic import write_json
    from fluxcal.simulate.solarwind import simulate_solar_wind

    off = parse_floats(args.offset, 3, "--offset")
    for opt, v in (("--duration-s", args.duration_s), ("--rate-Hz", args.rate_Hz), ("--field-nT", args.field_nT),
                   ("--correlation-time-s", args.correlation_time_s)):
        _positive(opt, v)
    for opt, v in (("--rotation", args.rotation), ("--compressibility", args.compressibility),
                   ("--noise-nT", args.noise_nT)):
        _positive(opt, v, allow_zero=True)
    if args.duration_s * args.rate_Hz < 4 or args.duration_s * args.rate_Hz > 5e7:
        raise InputError("--duration-s", None, "between 4 and 5e7 samples (duration x rate)",
                         args.duration_s * args.rate_Hz)
    from fluxcal.cli._progress import steps

    with steps(args, ["simulate", "write DATA"], "simulate solarwind") as bar:  # a terminal or --progress
        sw = simulate_solar_wind(args.duration_s, args.rate_Hz, args.field_nT, off, args.rotation,
                                 args.compressibility, args.noise_nT, args.correlation_time_s, seed=args.seed)
        bar.next()
        if args.truth:
            write_json(args.truth, {"offset_nT": dict(zip(_XYZ, off, strict=True)), "params": sw.params,
                                    "fluxcal_version": __version__})
        sw.to_csv(args.out)
        bar.next()
    return 0


def _simulate_scalar(args: argparse.Namespace) -> int:
    from fluxcal.io.atomic import write_json
    from fluxcal.simulate.scalar import simulate_scalar

    if not 10 <= args.samples <= 10_000_000:
        raise InputError("--samples", None, "an integer between 10 and 1e7", args.samples)
    _positive("--noise-nT", args.noise_nT, allow_zero=True)
    _positive("--scalar-noise-nT", args.scalar_noise_nT, allow_zero=True)
    from fluxcal.cli._progress import steps

    with steps(args, ["simulate", "write DATA"], "simulate scalar") as bar:  # a terminal or --progress
        d = simulate_scalar(args.samples, noise_nT=args.noise_nT, scalar_noise_nT=args.scalar_noise_nT,
                            seed=args.seed)
        bar.next()
        if args.truth:
            write_json(args.truth, {"parameters": d.truth, "params": d.params, "fluxcal_version": __version__})
        d.to_csv(args.out)
        bar.next()
    return 0
