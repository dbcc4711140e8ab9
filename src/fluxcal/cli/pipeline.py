"""CLI of the telemetry pipeline: ``apply``, ``store import|list|show|export``, ``simulate telemetry``."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from fluxcal.cli._progress import add_progress_options
from fluxcal.cli._util import add_command, add_json_option, finite_float, positive_int
from fluxcal.errors import InputError

__all__ = ["register"]

DEFAULT_STORE_ENV = "FLUXCAL_STORE"




def _progress(args: argparse.Namespace) -> bool:
    if args.progress is not None:
        return bool(args.progress)
    return sys.stderr.isatty()


def _sets(args: argparse.Namespace) -> tuple[list[Any], list[str]]:
    """The calibrations of ``apply`` (store or files) and the stderr lines that say what they fall back on
    (printed once the run has succeeded; :func:`fluxcal.pipeline.run.apply_file` checks them against the data
    and records the same in the output)."""
    from fluxcal.calibration.selene import load_calibration
    from fluxcal.profile import load_profile

    if args.store:
        from fluxcal.store import CalibrationStore

        if args.ground or args.offsets or args.alignment:
            raise InputError("--store", None, "either --store or --ground/--offsets files", "both")
        spin = _spinner_input(args.l0)
        with CalibrationStore(args.store, create=False) as st:
            if args.instrument:  # a SPIN.json names its instrument freely (not a telemetry profile)
                inst = args.instrument if spin else load_profile(args.instrument).name
            else:  # the store's only instrument, or the one the data name; never a silent default
                have = sorted({s.instrument for s in st.list()})
                named = _data_instrument(args.l0)
                mine = [h for h in have if named is not None and _same_instrument(h, named)]
                if len(have) != 1 and len(mine) != 1:
                    raise InputError("--instrument", None, f"the instrument to select ({', '.join(have) or 'none'} "
                                     "stored)", "none given")
                inst = mine[0] if mine else have[0]
            lay = st.layers(inst, alignment_source=args.alignment_source or "events", spin=spin)
        said = [f"fluxcal: apply: {line}" for line in lay.report_lines()]  # which set supplied each kind
        said += [f"fluxcal: warning: {w}" for w in lay.warnings]
        said += [f"fluxcal: note: {w}" for w in lay.notes]
        return lay.calibrations, said
    if not args.ground or not args.offsets:
        missing = "--ground" if not args.ground else "--offsets"
        raise InputError(missing, None, "a calibration file (or --store DB)", "none given")
    # each file read once, bounded by its own document class against the instrument's profile
    cs = load_calibration(args.ground, args.offsets, args.alignment, args.instrument,
                          alignment_source=args.alignment_source or "events")
    from fluxcal.pipeline.match import said_before

    warned, noted = said_before([cs])  # never silent: also recorded in the L1 (Calibration_warnings, _notes)
    return [cs], [f"fluxcal: warning: {w}" for w in warned] + [f"fluxcal: note: {w}" for w in noted]


def _data_instrument(l0: str) -> str | None:
    """The instrument an input file (or a folder's first file) names itself (:mod:`fluxcal.pipeline.match`)."""
    from fluxcal.pipeline.match import data_identity
    from fluxcal.pipeline.readers import reader_for

    p = Path(l0)
    if p.is_dir():
        from fluxcal.pipeline.run import l0_files

        files = l0_files(p)
        p = files[0] if files else p
    if not p.is_file():
        return None
    try:
        return data_identity(reader_for(p), p).instrument
    except InputError:  # an unreadable file: its reader names the problem
        return None


def _same_instrument(a: str, b: str) -> bool:
    from fluxcal.pipeline.match import same_instrument

    return same_instrument(a, b)


def _spinner_input(l0: str) -> bool | None:
    """True for spinner data (a file, or a folder's first input file), False for other data, None: unknown."""
    from fluxcal.pipeline.spin_reader import is_spin_data

    p = Path(l0)
    if p.is_dir():
        from fluxcal.pipeline.run import l0_files

        files = l0_files(p)
        p = files[0] if files else p
    return is_spin_data(p) if p.is_file() else None


def _apply(args: argparse.Namespace) -> int:
    from fluxcal.io.inspect import geomag_format as sniff

    kind = sniff(args.l0) if Path(args.l0).is_file() else None
    if kind and not getattr(args, "calibration", None):  # contract section 9: observatory data take ADJUSTED.json
        given = [f"--{o}" for o in ("ground", "offsets", "alignment", "store") if getattr(args, o, None)]
        raise InputError(str(args.l0), None, "--calibration ADJUSTED.json (or USGS's adjusted state) for "
                         f"{kind} observatory data", " ".join(given) + " (telemetry calibrations)" if given
                         else "no --calibration", "fluxcal apply VARIO.min --calibration ADJUSTED.json --out ADJ.min")
    if getattr(args, "calibration", None):  # contract section 7: one calibration file (IMAP CDF or CAL.json)
        from fluxcal.cli.calibration import apply_with_calibration

        return apply_with_calibration(args)   # (observatory data never load the telemetry pipeline)
    from fluxcal.pipeline import keep_freed_memory
    from fluxcal.pipeline.run import apply_directory, apply_file

    keep_freed_memory()  # chunks reuse the memory of the previous ones (no page faults per chunk)
    l0 = Path(args.l0)
    if not l0.exists():
        raise InputError(str(l0), None, "an existing L0 file or folder", "no such file")
    if l0.is_dir():
        _folder_outputs(l0, args)
    from fluxcal.cli._util import compression_level

    level = compression_level(args, args.format if l0.is_dir() else None)
    sets, said = _sets(args)
    if l0.is_dir():
        res = apply_directory(l0, args.out, sets, out_format=args.format, scheduler=args.scheduler,
                              n_workers=args.workers, chunk_size=args.chunk_size,
                              with_sigma=not args.no_uncertainty, progress=_progress(args), compression=level,
                              instrument=args.instrument)
        summary = folder_summary(res)
    else:
        if Path(args.out).is_dir():
            raise InputError("--out", None, "an output file name (.csv, .cdf or .nc) for one L0 file",
                             f"the folder {args.out!r}")
        summary = apply_file(l0, args.out, sets, chunk_size=args.chunk_size, with_sigma=not args.no_uncertainty,
                             progress=_progress(args), compression=level, engine=args.engine,
                             instrument=args.instrument).to_dict()
    for line in said:  # what the calibrations fall back on, once the run succeeded (also in the output)
        print(line, file=sys.stderr)
    print(json.dumps(summary))
    return 0


def folder_summary(res: list[dict[str, Any]]) -> dict[str, Any]:
    """The stdout JSON of a folder run: files, records, flagged samples and the outputs, from
    :func:`fluxcal.pipeline.run.apply_directory`'s per-file summaries."""
    return {"files": len(res), "records": sum(int(r["records"]) for r in res),
            "flagged": sum(int(r["flagged"]) for r in res), "outputs": [r["output"] for r in res]}


def _folder_outputs(l0: Path, args: argparse.Namespace) -> None:
    """Folder mode, before any work: one output per input, none of them existing (without --overwrite)
    or an input; a --scheduler that is an address."""
    import re

    from fluxcal.io import guard
    from fluxcal.pipeline.run import l0_files

    if args.scheduler is not None and not re.fullmatch(r"([a-z]+://)?[\w.\-]+:\d{1,5}|[a-z]+://\S+",
                                                       args.scheduler.strip()):
        raise InputError("--scheduler", None, "a dask scheduler address such as tcp://host:8786",
                         repr(args.scheduler))
    seen: dict[str, Path] = {}
    session = guard.current_session()
    for f in l0_files(l0):
        out = Path(args.out) / f"{f.stem}_l1.{args.format}"
        if out.name in seen:
            raise InputError(str(l0), None, "L0 files with distinct names (each gives <name>_l1." + args.format + ")",
                             f"{seen[out.name].name} and {f.name} would both write {out.name}",
                             "rename one of them or process them separately")
        seen[out.name] = f
        guard.check_output(out, opening=False)
        if session is not None:
            session.planned.append(out)


def _store_path(args: argparse.Namespace) -> str:
    return args.store or os.environ.get(DEFAULT_STORE_ENV) or "calibrations.sqlite"


def _store_option(p: argparse.ArgumentParser, text: str) -> None:
    """``--store DB`` (the one name of the store in every command); ``--db`` stays a hidden deprecated alias."""
    from fluxcal.cli._util import DeprecatedAlias, NewSpelling

    p.add_argument("--store", metavar="DB", action=NewSpelling, help=text)
    p.add_argument("--db", dest="store", action=DeprecatedAlias, new="--store")


def _store_import(args: argparse.Namespace) -> int:
    from fluxcal.store import CalibrationStore

    kinds = {k: getattr(args, k, None) for k in ("ground", "offsets", "alignment", "scalar", "calibration", "spin")}
    if not any(kinds.values()):
        raise InputError("store import", None, "at least one of --ground, --offsets, --alignment, --scalar, "
                         "--calibration, --spin", "none given")
    path = Path(_store_path(args))
    existed = path.exists()
    try:
        with CalibrationStore(path) as st:  # every document is read once and checked (bounds included) first
            s = st.import_files(kinds["ground"], kinds["offsets"], kinds["alignment"], scalar=kinds["scalar"],
                                calibration=kinds["calibration"], spin=kinds["spin"], name=args.name,
                                valid_from=args.valid_from, valid_to=args.valid_to, method=args.method,
                                note=args.note, instrument=args.instrument)
            said = _import_said(st, s)
    except BaseException:
        if not existed:  # a refused first import leaves no empty store behind
            for suffix in ("", "-wal", "-shm"):
                Path(str(path) + suffix).unlink(missing_ok=True)
        raise
    for line in said:
        print(line, file=sys.stderr)
    print(json.dumps(s.to_dict()))
    return 0


def _import_said(st: Any, s: Any) -> list[str]:
    """What the new set ``s`` does to the sets already stored, as ``apply --store`` will layer them: an update
    of parts (offsets-only, ...) a ``note:``, a full set hiding another's documents a ``warning:``."""
    try:
        lay = st.layers(s.instrument)
    except InputError:  # no layering yet (e.g. offsets before any ground set): nothing is hidden
        return []
    mine = f"store set {s.id} "
    return ([f"fluxcal: warning: {w}" for w in lay.warnings if w.startswith(mine)]
            + [f"fluxcal: note: {w}" for w in lay.notes if w.startswith(mine)])


def _store_list(args: argparse.Namespace) -> int:
    from fluxcal.store import CalibrationStore

    with CalibrationStore(_store_path(args), create=False) as st:
        sets = st.list(args.instrument)
    if args.json:
        print(json.dumps([s.to_dict() for s in sets], indent=2))
        return 0
    print(f"{'id':>4}  {'name':<28} {'ver':>3}  {'instrument':<12} {'valid_from':<27} {'valid_to':<27} "
          f"{'created':<27} method")
    for s in sets:
        print(f"{s.id:>4}  {s.name:<28} {s.version:>3}  {s.instrument:<12} {s.valid_from or '-':<27} "
              f"{s.valid_to or '-':<27} {s.created:<27} {s.method}")
    return 0


def _store_show(args: argparse.Namespace) -> int:
    from fluxcal.cli._store_show import set_numbers, set_values
    from fluxcal.store import CalibrationStore

    with CalibrationStore(_store_path(args), create=False) as st:
        doc = st.get(args.id).to_dict()
        texts = st.documents(args.id)
        parsed = st.layer(args.id).docs  # validated: a general calibration as the model
    doc["kinds"] = list(texts)
    doc["values"] = set_values(parsed)  # the key numbers with sigmas, as lines
    doc["numbers"] = set_numbers(parsed)  # the same numbers, machine-readable
    if getattr(args, "documents", False):
        from fluxcal.calibration.documents import parse_json_text

        doc["documents"] = {k: parse_json_text(v, f"{_store_path(args)}#{args.id}/{k}") for k, v in texts.items()}
    print(json.dumps(doc, indent=2))
    return 0


def _store_export(args: argparse.Namespace) -> int:
    from fluxcal.store import CalibrationStore

    with CalibrationStore(_store_path(args), create=False) as st:
        out = st.export(args.id, args.out)
    print(json.dumps({k: str(v) for k, v in out.items()}))
    return 0


def _simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from fluxcal.simulate.telemetry import iter_telemetry, true_calibration, write_calibration_files, write_l0_stream

    out = Path(args.out)
    if out.suffix.lower() not in (".csv", ".cdf"):
        raise InputError("--out", None, "an L0 name ending in .csv or .cdf", repr(str(out)))
    if not out.parent.is_dir() and str(out.parent):
        raise InputError("--out", None, "an output path in an existing folder", repr(str(out)))
    if args.noise_nT < 0:
        raise InputError("--noise-nT", None, "a noise level >= 0 nT", repr(args.noise_nT))
    cal_dir = Path(args.calibration_dir) if args.calibration_dir else (out.parent if str(out.parent) else Path("."))
    if not cal_dir.is_dir():
        raise InputError("--calibration-dir", None, "an existing folder", repr(str(cal_dir)))
    try:
        start = np.datetime64(args.start.rstrip("Z"), "ns")
    except ValueError:
        raise InputError("--start", None, "an ISO 8601 UTC time", repr(args.start)) from None
    from fluxcal.io.tables import check_time_span

    check_time_span(args.start.rstrip("Z"), start, "--start", None, args.start)
    if start + np.timedelta64(10 * args.samples, "s") < start or str(start)[:4] > "2261":
        raise InputError("--start", None, "a start that leaves the whole simulation before 2262", repr(args.start))
    cal = true_calibration(args.instrument)
    blocks = iter_telemetry(args.samples, seed=args.seed, noise_nT=args.noise_nT, instrument=args.instrument,
                            start=str(start), cal=cal)
    from fluxcal.cli._progress import track

    blocks = track(args, blocks, args.samples, "simulate telemetry", "sample", size=lambda b: len(b.time_ns),
                   scale=True)  # total samples: rate and ETA on stderr (a terminal or --progress)
    summary = write_l0_stream(out, blocks, truth=args.truth)  # block by block: memory bounded by one block
    files = write_calibration_files(cal_dir, cal)
    print(json.dumps({"l0": str(out), **summary, **{k: str(v) for k, v in files.items()}}))
    return 0


def register(groups: dict[str, Any], top: Any) -> None:
    """Register ``apply``, the ``store`` commands and ``simulate telemetry``."""
    p = add_command(top, "apply", "raw telemetry (L0 CSV/CDF) to calibrated field (L1 CSV/CDF/NetCDF)",
                    "fluxcal apply l0.cdf --ground RESULT.json --offsets OFFSETS.json "
                    "--alignment ALIGNMENT.json --out l1.cdf",
                    description="Calibrate L0 telemetry: B_mirror = Ceps^-1 (A M - B_offset), B_sc = R^T B_mirror, "
                                "with quality flags and per-vector uncertainty. L0 may be a folder: every "
                                "*.csv/*.cdf in it is processed in parallel on dask.distributed into the folder "
                                "--out.")
    p.add_argument("l0", metavar="L0", help="L0 file (CSV or ISTP CDF) or a folder of them")
    p.add_argument("--ground", help="RESULT.json of `fluxcal ground fit` (required, with --offsets, unless --store "
                                    "or --calibration is given)")
    p.add_argument("--offsets", help="OFFSETS.json of `fluxcal offset fit` / `offset inflight` (required, with "
                                     "--ground, unless --store or --calibration is given)")
    p.add_argument("--alignment", help="ALIGNMENT.json of `fluxcal inflight fit` (default: nominal attitude)")
    p.add_argument("--alignment-source", choices=("events", "trend", "joint"), default=None,
                   help="interpolate the per-event alignments (default: events), their smoothed trend, or hold the "
                        "joint estimate of all events (not with --calibration: CAL holds the alignment it was "
                        "built with)")
    p.add_argument("--store", metavar="DB", help="take the calibrations valid at each sample from this store")
    p.add_argument("--calibration", metavar="CAL", help="one calibration file: IMAP MAG's L1B calibration CDF "
                   "(for an IMAP MAG L1A CDF) or fluxcal's CAL.json (instead of --ground/--offsets/--alignment)")
    p.add_argument("--instrument", help="the data's instrument (a profile name or file; a SPIN.json's name): "
                   "every calibration must be of it, as it must be of the instrument the input names itself "
                   "(an L0 CDF's or IMAP L1A's Logical_source); needed for a calibration that names no instrument, "
                   "and to select one of several in --store (default: the instrument the input names, else the "
                   "calibrations' own, said as a note)")
    p.add_argument("--out", required=True, help="L1 output: .csv, .cdf or .nc (a folder for a folder L0)")
    p.add_argument("--chunk-size", type=positive_int, default=None,
                   help="records per chunk (default: 262144, or about a quarter of a smaller file, at least 16384)")
    p.add_argument("--no-uncertainty", action="store_true", help="skip the per-vector uncertainty (NaN sigmas)")
    p.add_argument("--engine", choices=("auto", "compiled", "numba", "numpy"), default="auto",
                   help="the chain's implementation: the C kernel built with the package when installed, else numba's "
                        "JIT kernel (auto, the default); one of them; or the model's numpy reference (slow)")
    p.add_argument("--compress", type=int, metavar="LEVEL", default=None,
                   help="gzip level of the L1 CDF's record data, each chunk deflated while the next is "
                        "calibrated: 1 (the default, chosen by measurement) to 9, 0 uncompressed (CDF output only)")
    p.add_argument("--format", choices=("cdf", "csv", "nc"), default="cdf", help="output format in folder mode")
    p.add_argument("--scheduler", metavar="ADDRESS", help="dask scheduler address (default: a local cluster)")
    p.add_argument("--workers", type=positive_int, help="local-cluster workers (default: CPU count)")
    p.add_argument("--progress", dest="progress", action="store_true", default=None, help="show a progress bar")
    p.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    add_json_option(p)
    p.set_defaults(func=_apply)

    g = groups["store"]
    db_help = f"the store (default ${DEFAULT_STORE_ENV} or ./calibrations.sqlite)"
    p = add_command(g, "import", "store a calibration set (any subset of RESULT/OFFSETS/ALIGNMENT/SCALAR.json, or "
                    "one general calibration) as a new version",
                    "fluxcal store import --store cal.sqlite --ground RESULT.json --offsets OFFSETS.json "
                    "--valid-from 2008-01-01T00:00:00Z",
                    description="Store a calibration set: any non-empty subset of the kinds ground, offsets (any "
                                "ranges), alignment, scalar, or one general calibration. `apply --store` layers "
                                "the sets by kind: for each sample and kind (offsets: per range) the newest valid "
                                "set holding it applies, e.g. `store import --offsets OFFSETS_SW.json --valid-from "
                                "T0 --valid-to T1` replaces only those ranges' offsets in [T0, T1).",
                    writes="adds a new version to the store and never replaces one")
    _store_option(p, db_help)
    p.add_argument("--ground", help="RESULT.json of `fluxcal ground fit` (sensitivities, sensor angles)")
    p.add_argument("--offsets", help="OFFSETS.json of `offset fit` / `offset inflight` (the ranges it holds)")
    p.add_argument("--alignment", help="ALIGNMENT.json of `fluxcal inflight fit`")
    p.add_argument("--scalar", help="SCALAR.json of `fluxcal scalar fit`: applied to the sensor-frame field, "
                                    "B' = C(eps) S (B - O), before the rotation to the spacecraft frame")
    p.add_argument("--calibration", metavar="CAL", help="a general calibration (contract section 7): fluxcal's "
                   "CAL.json or IMAP MAG's L1B calibration CDF (alone in its set)")
    p.add_argument("--spin", metavar="SPIN.json", help="a spin calibration of `fluxcal spin fit` (contract section "
                   "8; alone in its set): each interval valid over its own span, applied by `apply --store` to "
                   "spinner data")
    p.add_argument("--name", help="set name (versions count per name)")
    p.add_argument("--valid-from", help="ISO 8601 UTC (default: OFFSETS.json valid_from, else the general "
                                        "calibration's, else a SPIN.json's first interval start, else open)")
    p.add_argument("--valid-to", help="ISO 8601 UTC, exclusive (default: OFFSETS.json valid_to, else the general "
                                      "calibration's, else open)")
    p.add_argument("--method", help="provenance: how the calibration was made")
    p.add_argument("--note")
    p.add_argument("--instrument")
    add_json_option(p)
    p.set_defaults(func=_store_import)
    p = add_command(g, "list", "the history of calibration sets", "fluxcal store list --store cal.sqlite", writes=False)
    _store_option(p, db_help)
    p.add_argument("--instrument")
    p.add_argument("--json", action="store_true", help="JSON instead of a table")
    p.set_defaults(func=_store_list)
    p = add_command(g, "show", "one set with its provenance and its values ('values': the key numbers with sigmas)",
                    "fluxcal store show 3 --store cal.sqlite", writes=False)
    p.add_argument("id", type=int)
    _store_option(p, db_help)
    p.add_argument("--documents", action="store_true", help="also print the stored documents in full")
    add_json_option(p)
    p.set_defaults(func=_store_show)
    p = add_command(g, "export", "write a set back as the contract's JSON files",
                    "fluxcal store export 3 --store cal.sqlite --out exported/")
    p.add_argument("id", type=int)
    _store_option(p, db_help)
    p.add_argument("--out", required=True, help="existing folder")
    add_json_option(p)
    p.set_defaults(func=_store_export)

    p = add_command(groups["simulate"], "telemetry",
                    "simulated L0 from a known true field (all four ranges, switches, saturation) + its calibration",
                    "fluxcal simulate telemetry --out l0.cdf --samples 20000 --seed 1 --truth truth.csv")
    p.add_argument("--out", required=True, help="L0 file: .csv or .cdf")
    p.add_argument("--samples", type=positive_int, default=8192)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--noise-nT", type=finite_float, default=0.0, help="white noise per component, nT (>= 0)")
    p.add_argument("--start", default="2008-01-01T00:00:00Z")
    p.add_argument("--instrument", default="selene-lmag")
    p.add_argument("--calibration-dir", help="where to write the true RESULT/OFFSETS/ALIGNMENT.json "
                                             "(default: beside --out)")
    p.add_argument("--truth", help="also write the true field as CSV")
    add_json_option(p)
    add_progress_options(p)
    p.set_defaults(func=_simulate)
