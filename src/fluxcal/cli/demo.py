"""``fluxcal demo`` (the main job) and ``fluxcal report`` (a report from a user's own results)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from fluxcal.cli._progress import add_progress_options
from fluxcal.cli._util import add_command
from fluxcal.errors import InputError

__all__ = ["register"]


def _cmd_demo(args: argparse.Namespace) -> int:
    from fluxcal._optional import require

    require("matplotlib", "fluxcal demo")  # the demo ends in its report: refuse before the long run, not after it
    from fluxcal.cli._progress import wanted
    from fluxcal.demo import run_demo

    res = run_demo(args.out, seed=args.seed, quick=args.quick, progress=wanted(args))  # a terminal or --progress
    print(f"report: {res.report}")
    for k, v in res.summary.items():
        print(f"{k}: {v}")
    return 0


def _existing(path: str | None, option: str) -> Path | None:
    if path is None:
        return None
    p = Path(path)
    if not p.is_file():
        raise InputError(option, None, "an existing file", repr(path))
    return p


def _cmd_report(args: argparse.Namespace) -> int:
    from fluxcal._optional import require

    require("matplotlib", "fluxcal report")
    from fluxcal.experiments.results import load_user_results
    from fluxcal.report.build import build_report

    files = {k: _existing(getattr(args, k), f"--{k.replace('_', '-')}") for k in
             ("ground", "ground_campaign", "offsets", "shield_campaign", "sweep", "sensitivity", "alignment",
              "inflight_offsets", "l1")}
    files["scalar"] = _existing(args.scalar_file, "--scalar")
    models: dict[str, Path] = {}
    for spec in args.coil_model or []:
        label, sep, path = spec.partition("=")
        if not sep or not label:
            raise InputError("--coil-model", None, "LABEL=MODEL.toml (e.g. A=SAMC-A.toml)", repr(spec))
        models[label] = _existing(path, "--coil-model") or Path(path)
    readings = _existing(getattr(args, "readings", None), "--readings")
    if not any(files[k] for k in ("ground", "offsets", "alignment", "inflight_offsets", "scalar", "l1")) \
            and not models and readings is None:
        raise InputError("fluxcal report", None, "at least one of --ground, --offsets, --coil-model, --alignment, "
                         "--inflight-offsets, --scalar, --l1, --readings", "none")
    if files["ground_campaign"] and not files["ground"]:
        raise InputError("--ground-campaign", None, "--ground RESULT.json beside it", "no --ground")
    if (files["shield_campaign"] or files["sweep"]) and not files["offsets"]:
        raise InputError("--shield-campaign/--sweep", None, "--offsets OFFSETS.json beside them", "no --offsets")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(str(out), None, "an output folder", "a file")
    from fluxcal.cli._progress import steps

    names = ["read the results", "build the report", "draw the figures"] + ["pdf"] * bool(args.pdf) \
        + ["browser check"] * bool(args.check)
    bar = steps(args, names, "fluxcal report")
    results = load_user_results(**files, coil_models=models, budget=args.budget, title=args.title or "")
    bar.next()
    report = build_report(results, "Calibration results with their uncertainties, checked against the "
                                   "requirements and set beside the seed paper's printed values where it has them.")
    if readings is not None:  # observatory DI-flux readings: reduced here, drawn by report.observatory
        from fluxcal.observatory.absolutes import reduce_readings
        from fluxcal.observatory.readings import read_readings
        from fluxcal.report.observatory import observatory_section

        observatory_section(report, reduce_readings(read_readings(readings), str(readings)), readings.name)
    bar.next()
    out.mkdir(parents=True, exist_ok=True)
    page = report.write(out)
    bar.next()
    if not (args.pdf or args.check):
        bar.close()
    print(f"report: {page}")
    if args.pdf:
        import tempfile

        from fluxcal.io import atomic_write
        from fluxcal.io.guard import no_session
        from fluxcal.report.browser import export_pdf

        with tempfile.TemporaryDirectory(prefix="fluxcal-report-pdf-") as tmp, no_session():
            data = export_pdf(report.write(tmp), Path(tmp) / "report.pdf").read_bytes()
        with atomic_write(out / "report.pdf", "wb") as fh:
            fh.write(data)
        print(f"pdf: {out / 'report.pdf'}")
        bar.next()
        if not args.check:
            bar.close()
    if args.check:
        import tempfile

        from fluxcal.io import atomic_write
        from fluxcal.io.guard import no_session
        from fluxcal.report.browser import check_in_browser

        # the command's outputs are published together at its end: check a copy written now
        with tempfile.TemporaryDirectory(prefix="fluxcal-report-check-") as tmp, no_session():
            res = check_in_browser(report.write(tmp), Path(tmp) / "screenshot.png")
            shot = res.screenshot.read_bytes() if res.screenshot is not None else None
        bar.next()
        bar.close()
        if shot is not None:
            with atomic_write(out / "report-screenshot.png", "wb") as fh:
                fh.write(shot)
        print(f"browser check: {res.check} ({res.figures} figures, {res.tables} tables, "
              f"{res.overview_rows} requirements, {res.provenance_rows} provenance rows, "
              f"{len(res.console_errors)} console errors)")
        if res.check != "ok" or res.console_errors or res.overview_rows < 1 or res.provenance_rows < 1:
            return 1
    return 0


def register(groups: dict[str, Any], top: Any) -> None:
    """Register ``demo`` and ``report``."""
    p = add_command(top, "demo", "run the whole SELENE calibration on the embedded default data and write the report",
                    "fluxcal demo --out demo-output")
    p.add_argument("--out", default="demo-output", help="output folder (default demo-output)")
    p.add_argument("--seed", type=int, default=2007, help="seed of every simulation (default 2007)")
    p.add_argument("--quick", action="store_true", help="smaller simulations, the same steps (for tests)")
    add_progress_options(p)
    p.set_defaults(func=_cmd_demo)

    p = add_command(top, "report", "build the HTML report (with PNG figures) from your own calibration results",
                    "fluxcal report --ground RESULT.json --ground-campaign CAMPAIGN.toml --offsets OFFSETS.json "
                    "--coil-model A=SAMC-A.toml --alignment ALIGNMENT.json --l1 day.cdf --out report/")
    p.add_argument("--out", required=True, help="output folder for report.html and figures/")
    p.add_argument("--ground", help="RESULT.json of `fluxcal ground fit` (Tables 3-6)")
    p.add_argument("--ground-campaign", help="its CAMPAIGN.toml, to redraw Fig. 3")
    p.add_argument("--offsets", help="OFFSETS.json of `fluxcal offset fit` (Table 7)")
    p.add_argument("--shield-campaign", help="the shield CAMPAIGN.toml, to redraw Fig. 5")
    p.add_argument("--sweep", help="the sensitivity SWEEP.toml of `offset temperature`, to redraw Fig. 6")
    p.add_argument("--sensitivity", help="the JSON of `offset temperature` (its diagnosis and alpha, with --sweep)")
    p.add_argument("--coil-model", action="append", metavar="LABEL=MODEL.toml",
                   help="a fitted coil model (Table 9 when LABEL is A or B; Fig. 9); repeatable")
    p.add_argument("--alignment", help="ALIGNMENT.json of `fluxcal inflight fit` (time series)")
    p.add_argument("--budget", action="store_true", help="include the in-flight error budget beside eqs. 24-27")
    p.add_argument("--inflight-offsets", help="OFFSETS.json of `fluxcal offset inflight` (natural-field offsets)")
    p.add_argument("--scalar", dest="scalar_file", metavar="SCALAR", help="SCALAR.json of `fluxcal scalar fit`")
    p.add_argument("--l1", help="an L1 file of `fluxcal apply` (.cdf, .csv or .nc): field, quality flags, sigmas")
    p.add_argument("--readings", metavar="READINGS.json",
                   help="observatory DI-flux readings (USGS's reading JSON): baseline table and plot")
    p.add_argument("--title", help="report title")
    p.add_argument("--check", action="store_true", help="render the page in headless Chromium and check it")
    p.add_argument("--pdf", action="store_true", help="also print the report to report.pdf (headless Chromium)")
    add_progress_options(p)
    p.set_defaults(func=_cmd_report)
