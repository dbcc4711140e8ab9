"""CLI of calibrations: ``fluxcal calibration show FILE``, and ``fluxcal apply L1A.cdf --calibration CAL``.

``calibration show`` prints any calibration fluxcal reads in one layout — per sensor and range
the count scaling, gain, 3×3 matrix, offset with its convention, temperature terms; per sensor
the time shift and the chain of frame rotations; validity and version:

* IMAP MAG's L1B calibration CDF (``MFOTOURFO``/``MFITOURFI``, ``OTS``/``ITS``);
* fluxcal's calibration file (``CAL.json``, :meth:`fluxcal.calibration.model.Calibration.to_json`);
* SELENE's documents: ``RESULT.json`` [``--offsets OFFSETS.json``] [``--alignment ALIGNMENT.json``]
  (without ``--offsets`` the profile's nominal offsets are shown, as ``apply`` would use them);
* a calibration store: per time segment, the calibration ``apply --store`` builds from its sets
  (``--set ID``: one stored set alone).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from fluxcal.cli._util import LazyModule, add_command, compression_level
from fluxcal.errors import InputError

np = LazyModule("numpy")  # imported on first use: --help stays free of numpy

__all__ = ["apply_with_calibration", "register"]



def _show(args: argparse.Namespace) -> int:
    from fluxcal.calibration.view import calibration_view, format_view
    from fluxcal.io.inspect import SQLITE_MAGIC

    p = Path(args.file)
    try:
        with open(p, "rb") as fh:
            is_store = fh.read(16) == SQLITE_MAGIC
    except OSError:
        is_store = False  # calibration_view names what is wrong with the file
    if is_store:
        return _show_store(args, p)
    if args.set is not None:
        raise InputError("--set", None, "a calibration store (SQLite) as FILE to choose a set from",
                         f"{p.name}, a single calibration file", "drop --set")
    v = calibration_view(args.file, args.offsets, args.alignment, args.instrument)
    print(json.dumps(v, indent=2) if args.json else format_view(v))
    return 0


def _show_store(args: argparse.Namespace, path: Path) -> int:
    """``calibration show STORE.sqlite``: what ``apply --store`` would apply, per time segment (the layering of
    the instrument's sets), or one set alone with ``--set ID``, in the one layout of every calibration."""
    from fluxcal.calibration.view import format_view, model_view
    from fluxcal.store import CalibrationStore

    for opt in ("offsets", "alignment"):
        if getattr(args, opt, None):
            raise InputError(f"--{opt}", None, "no extra documents with a store (its sets hold them)", "given")
    with CalibrationStore(path, create=False) as st:
        if args.set is not None:
            s = st.get(args.set)
            docs = st.layer(args.set).docs
            cals = list(docs["spin"]) if "spin" in docs else [st.calibration_set(args.set)]  # spin: one per interval
            labels = [f"store set {s.id} ({s.name} v{s.version}, {s.instrument})"
                      + (f", interval {i + 1} of {len(cals)}" if len(cals) > 1 else "") for i in range(len(cals))]
        else:
            have = sorted({s.instrument for s in st.list()})
            if args.instrument:
                inst = args.instrument
            elif len(have) == 1:
                inst = have[0]
            else:
                raise InputError("--instrument", None, f"the instrument to show ({', '.join(have) or 'none'} stored)",
                                 "none given", "give --instrument NAME or --set ID")
            lay = st.layers(inst)
            cals = list(lay.calibrations)
            labels = [f"store {path.name}, segment {i + 1} of {len(cals)}: {seg.describe()}"
                      for i, seg in enumerate(lay.segments)] if len(lay.segments) == len(cals) else \
                [f"store {path.name}, segment {i + 1} of {len(cals)}" for i in range(len(cals))]
    views = [model_view(c, label) for c, label in zip(cals, labels, strict=True)]
    if args.json:
        print(json.dumps({"store": str(path), "segments": views}, indent=2))
    else:
        print("\n\n".join(format_view(v) for v in views))
    return 0


def apply_with_calibration(args: argparse.Namespace) -> int:
    """``fluxcal apply L1A.cdf --calibration CAL --out L1B.(csv|cdf|nc)`` (contract section 7); a fluxcal L0
    (CSV/CDF, not an IMAP product) with a CAL.json goes to :func:`_apply_model_file` (any instrument).
    Observatory data go to :func:`_apply_observatory` before the telemetry pipeline is imported."""
    for opt in ("ground", "offsets", "alignment", "store"):
        if getattr(args, opt, None):
            raise InputError("--calibration", None, f"either --calibration or --{opt}", "both")
    if getattr(args, "alignment_source", None):  # never silently ignored: CAL's alignment was chosen when it was built
        raise InputError("--alignment-source", None, "no --alignment-source with --calibration (CAL holds the "
                         "alignment chosen when it was built)", repr(args.alignment_source),
                         "drop --alignment-source, or rebuild CAL with the alignment source wanted")
    l1a, cal = Path(args.l0), Path(args.calibration)
    if not cal.is_file():
        raise InputError(str(cal), None, "an existing calibration file (IMAP calibration CDF or CAL.json)",
                         "no such file")
    from fluxcal.io.inspect import geomag_format as sniff

    if l1a.is_file() and sniff(l1a):  # contract section 9: observatory data (IAGA-2002, ImagCDF) + ADJUSTED.json
        return _apply_observatory(args, l1a, cal)
    from fluxcal.pipeline import keep_freed_memory
    from fluxcal.pipeline.imap_l1a import apply_imap_file

    keep_freed_memory()  # chunks reuse the memory of the previous ones (no page faults per chunk)
    if l1a.is_dir():
        return _apply_folder(args, l1a, cal)
    if not l1a.is_file():
        raise InputError(str(l1a), None, "an existing IMAP MAG L1A CDF", "no such file")
    cal_is_cdf = _is_cdf(cal)
    if not cal_is_cdf:  # a CDF is no SPIN.json: its reader is not imported for an IMAP calibration CDF
        from fluxcal.pipeline.spin_reader import is_spin_json

        if is_spin_json(cal):  # contract section 8: a SPIN.json on spinner data (the driver refuses other data)
            return _apply_spin_file(args, l1a, cal)
    from fluxcal.pipeline.imap_l1a import is_imap_l1a

    if not cal_is_cdf and not is_imap_l1a(l1a):  # (HB1b) CAL.json + a fluxcal L0 (CSV/CDF) of any instrument
        return _apply_model_file(args, l1a, cal)
    from fluxcal.pipeline.readers import l0_format

    if l0_format(l1a) != "cdf":
        raise InputError(str(l1a), None, "an IMAP MAG L1A CDF (imap_mag_l1a_{norm,burst}-{mago,magi}) with "
                         "--calibration", "a file that is not a CDF")
    from fluxcal.cli._progress import wanted

    summary = apply_imap_file(l1a, args.out, cal, chunk_size=args.chunk_size, instrument=args.instrument or "imap-mag",
                              with_sigma=not args.no_uncertainty, progress=wanted(args),
                              compression=compression_level(args), engine=getattr(args, "engine", "auto"))
    print(json.dumps(summary.to_dict()))
    return 0


def _apply_observatory(args: argparse.Namespace, vario: Path, cal: Path) -> int:
    """``fluxcal apply VARIO.(min|sec|cdf) --calibration ADJUSTED.json --out ADJUSTED.(min|sec|cdf)``: adjusted
    data through :func:`fluxcal.observatory.apply.apply_adjusted_file` (the telemetry chain's options do not apply)."""
    from fluxcal import __version__
    from fluxcal.observatory.apply import apply_adjusted_file

    if getattr(args, "instrument", None):
        raise InputError("--instrument", None, "no --instrument with observatory data (the file names its station)",
                         repr(args.instrument))
    if Path(args.out).is_dir():
        raise InputError("--out", None, "an output file name (.min, .sec or .cdf) for one observatory file",
                         f"the folder {args.out!r}")
    summary = apply_adjusted_file(vario, cal, args.out, __version__, compression=getattr(args, "compress", None))
    print(json.dumps(summary))
    return 0


def _apply_spin_file(args: argparse.Namespace, data: Path, spin: Path) -> int:
    """``fluxcal apply DATA.(csv|cdf) --calibration SPIN.json --out L1.(csv|cdf|nc)``: spinner data corrected by
    each interval of the SPIN.json (``*_sensor`` spinning frame, ``*_sc`` despun; :mod:`fluxcal.pipeline.spin_reader`)
    through :func:`fluxcal.pipeline.run.apply_file`."""
    import sys

    from fluxcal.calibration.spin import calibrations_from_spin
    from fluxcal.pipeline.run import apply_file

    sets = calibrations_from_spin(spin, instrument=getattr(args, "instrument", None) or None)
    if Path(args.out).is_dir():
        raise InputError("--out", None, "an output file name (.csv, .cdf or .nc) for one data file",
                         f"the folder {args.out!r}")
    progress = bool(args.progress) if getattr(args, "progress", None) is not None else sys.stderr.isatty()
    summary = apply_file(data, args.out, sets, chunk_size=args.chunk_size, with_sigma=not args.no_uncertainty,
                         progress=progress, compression=compression_level(args),
                         engine=getattr(args, "engine", "auto"), instrument=getattr(args, "instrument", None))
    return _print_spin_summary(summary.to_dict())


def _print_spin_summary(summary: dict[str, Any]) -> int:
    """The JSON summary on stdout (the records outside every interval's validity are said by the driver,
    :func:`fluxcal.pipeline.run.apply_file`, with their spans)."""
    print(json.dumps(summary))
    return 0


def _is_cdf(path: Path) -> bool:
    """Whether ``path`` starts with a CDF's magic number (an IMAP calibration CDF, not a JSON document)."""
    try:
        with open(path, "rb") as fh:
            return fh.read(4) in (b"\xcd\xf3\x00\x01", b"\xcd\xf2\x60\x02")
    except OSError as exc:
        raise InputError(str(path), None, "a readable calibration file", str(exc.strerror or exc)) from None


def _named(cal: Any, cal_path: Path) -> Any:
    """``cal`` with its file in the provenance (named in the messages of :mod:`fluxcal.pipeline.match`)."""
    import dataclasses

    return dataclasses.replace(cal, provenance={**cal.provenance, "file": str(cal_path)})


def _calibration_json(args: argparse.Namespace, cal_path: Path) -> Any:
    """fluxcal's CAL.json as a model Calibration, named by its file, refused when ``--instrument`` names
    another instrument."""
    from fluxcal.calibration.model import Calibration

    cal = _named(Calibration.from_json(cal_path), cal_path)
    if args.instrument:
        from fluxcal.profile import load_profile

        name = load_profile(args.instrument).name
        if cal.instrument != name:
            raise InputError(str(cal_path), "key 'instrument'", f"a calibration of {name!r} (--instrument)",
                             repr(cal.instrument))
    return cal


def _folder_calibration(args: argparse.Namespace, cal_path: Path) -> Any:
    """The one model :class:`~fluxcal.calibration.model.Calibration` of a folder run, loaded once: IMAP MAG's L1B
    calibration CDF (every sensor; each L1A takes its own) or fluxcal's CAL.json."""
    if _is_cdf(cal_path):
        from fluxcal.pipeline.imap_l1a import load_imap_calibration
        from fluxcal.profile import load_profile

        return _named(load_imap_calibration(cal_path, load_profile(args.instrument or "imap-mag").name), cal_path)
    from fluxcal.pipeline.spin_reader import is_spin_json

    if is_spin_json(cal_path):
        raise InputError(str(cal_path), None, "an IMAP calibration CDF or a CAL.json for a folder",
                         "a SPIN.json", "apply a SPIN.json to one spinner file at a time")
    return _calibration_json(args, cal_path)


def _apply_folder(args: argparse.Namespace, folder: Path, cal_path: Path) -> int:
    """``fluxcal apply FOLDER --calibration CAL --out OUT_DIR [--format cdf|csv|nc]``: every ``*.cdf``/``*.csv`` of
    the folder (IMAP MAG L1As, or fluxcal L0 files of the calibration's instrument) calibrated with the one
    calibration, loaded once, into ``OUT_DIR/<stem>_l1.<format>`` by
    :func:`fluxcal.pipeline.run.apply_directory` (one process, or a dask cluster with ``--workers``/
    ``--scheduler``; start-up paid once per folder).  Each file is checked against the calibration's instrument
    as a single file is; a refused file is named, one line, and the sound files' outputs are kept."""
    from fluxcal.cli.pipeline import _folder_outputs, _progress, folder_summary
    from fluxcal.pipeline.run import apply_directory

    _folder_outputs(folder, args)
    level = compression_level(args, args.format)
    cal = _folder_calibration(args, cal_path)
    res = apply_directory(folder, args.out, [cal], out_format=args.format, scheduler=args.scheduler,
                          n_workers=args.workers, chunk_size=args.chunk_size, with_sigma=not args.no_uncertainty,
                          progress=_progress(args), compression=level, instrument=args.instrument)
    print(json.dumps(folder_summary(res)))
    return 0


def _apply_model_file(args: argparse.Namespace, l0: Path, cal_path: Path) -> int:
    """(HB1b) ``fluxcal apply L0.(csv|cdf) --calibration CAL.json --out L1.(csv|cdf|nc)``: a fluxcal L0 file of any
    instrument (SELENE or any profile) calibrated with fluxcal's calibration file, through
    :func:`fluxcal.pipeline.run.apply_file` — the same chain, flags and sigmas as ``--ground/--offsets/--alignment``.
    """
    import sys

    from fluxcal.pipeline.run import apply_file

    cal = _calibration_json(args, cal_path)
    if len(cal.sensors) != 1:
        raise InputError(str(cal_path), "key 'sensors'", "one sensor for a fluxcal L0 file (IMAP MAG: give the "
                         "sensor's L1A CDF)", f"{len(cal.sensors)} sensors ({', '.join(cal.sensors)})")
    if Path(args.out).is_dir():
        raise InputError("--out", None, "an output file name (.csv, .cdf or .nc) for one L0 file",
                         f"the folder {args.out!r}")
    progress = bool(args.progress) if getattr(args, "progress", None) is not None else sys.stderr.isatty()
    summary = apply_file(l0, args.out, [cal], chunk_size=args.chunk_size, with_sigma=not args.no_uncertainty,
                         progress=progress, compression=compression_level(args),
                         engine=getattr(args, "engine", "auto"), instrument=args.instrument or None)
    print(json.dumps(summary.to_dict()))
    return 0


def register(groups: dict[str, Any], top: Any) -> None:
    """Register ``calibration show``."""
    p = add_command(groups["calibration"], "show", "print any calibration fluxcal reads, in one layout",
                    "fluxcal calibration show imap_mag_l1b-calibration_20240229_v002.cdf",
                    description="Print a calibration per sensor and range: count scaling, gain, matrix, offset "
                                "with its convention, temperature terms, time shift, frame rotations, validity "
                                "and version. FILE: IMAP MAG's L1B calibration CDF, fluxcal's CAL.json, "
                                "RESULT.json (with --offsets OFFSETS.json and --alignment ALIGNMENT.json), or a "
                                "calibration store (what apply --store applies, per time segment; --set ID: one "
                                "set).",
                    writes=False)
    p.add_argument("file", metavar="FILE", help="calibration file")
    p.add_argument("--offsets", help="OFFSETS.json (with RESULT.json)")
    p.add_argument("--alignment", help="ALIGNMENT.json (with RESULT.json)")
    p.add_argument("--instrument", help="instrument profile (with RESULT.json; default its 'instrument'), or the "
                   "instrument whose sets of a store to show (default: the store's only one)")
    p.add_argument("--set", type=int, default=None, metavar="ID",
                   help="with a store: show this set alone (default: every time segment that apply --store uses)")
    p.add_argument("--json", action="store_true", help="JSON instead of text")
    p.set_defaults(func=_show)
