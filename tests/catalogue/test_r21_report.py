"""Catalogue (issue 21 items 5-6): malformed instrument profiles, simulators without an instrument's test
fields, a malformed ``SOURCE_DATE_EPOCH``, and the valid inputs around them.

Refusals (:class:`BadInput`): a profile with a missing key, a key of the wrong type, NaN or infinite
numbers, non-positive gains or rates, negative sigmas, impossible angles — read by ``simulate ground``,
``simulate shield``, ``simulate telemetry``, ``ground fit`` (a campaign naming the profile file) and
``apply --instrument``; ``simulate ground``/``shield``/``samc``/``coilmap`` with a profile that does not
define the test fields, angles, waveform or turntable they need (never another instrument's);
``SOURCE_DATE_EPOCH`` that is not whole seconds from 0 to 2261-12-31T23:59:59Z, for ``apply`` (SELENE
CSV to CDF/NetCDF/CSV, IMAP L1A) and ``report``.  Accepted cases (:class:`Accepted`): the limits of
``SOURCE_DATE_EPOCH`` give exactly their dates and the same field values, a profile with only the
required test fields simulates with its own levels and says every default, and the report's date and
paths come from its inputs.
"""

from __future__ import annotations

import json
import re
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from tests.catalogue.harness import Accepted, BadInput, CliRun, run_case, run_cli

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "tests" / "data" / "acme-fg3.toml"
_CACHE: dict[str, Path] = {}


def _base() -> Path:
    """A SELENE L0 CSV (120 samples, seed 2) with its true RESULT/OFFSETS/ALIGNMENT.json, its L1 CDF
    without SOURCE_DATE_EPOCH, and an IMAP MAG L1A; built once per process."""
    if "base" in _CACHE:
        return _CACHE["base"]
    from tests.imap_fixtures import write_imap_l1a

    d = Path(tempfile.mkdtemp(prefix="fluxcal-r21-report-"))
    assert run_cli(["simulate", "telemetry", "--out", str(d / "l0.csv"), "--samples", "120", "--seed", "2",
                    "--no-progress"]).code == 0
    rng = np.random.default_rng(4)
    vec = np.column_stack([rng.integers(-3000, 3000, size=(24, 3)), np.zeros(24, np.int64)])
    write_imap_l1a(d / "imap_mag_l1a_norm-mago_20260101_v001.cdf", vec)
    _CACHE["base"] = d
    return d


def _copy(t: Path, *names: str) -> list[Path]:
    out = []
    for n in names:
        shutil.copy(_base() / n, t / n)
        out.append(t / n)
    return out


# ----------------------------------------------------------------------------- profiles
def _profile(t: Path, edit: Callable[[str], str], name: str = "p.toml") -> Path:
    text = edit(EXAMPLE.read_text(encoding="utf-8"))
    p = t / name
    p.write_text(text, encoding="utf-8")
    return p


def _sub(old: str, new: str) -> Callable[[str], str]:
    def edit(text: str) -> str:
        assert old in text, old
        return text.replace(old, new, 1)
    return edit


def _sim_ground(edit: Callable[[str], str]) -> Callable[[Path], tuple[list[str], list[Path]]]:
    def build(t: Path) -> tuple[list[str], list[Path]]:
        p = _profile(t, edit)
        return ["simulate", "ground", "--instrument", str(p), "--out", str(t / "camp")], [t / "camp"]
    return build


def _sim_shield(edit: Callable[[str], str]) -> Callable[[Path], tuple[list[str], list[Path]]]:
    def build(t: Path) -> tuple[list[str], list[Path]]:
        p = _profile(t, edit)
        return (["simulate", "shield", "--instrument", str(p), "--out", str(t / "shield"), "--ranges", "0,1"],
                [t / "shield"])
    return build


def _sim_telemetry(edit: Callable[[str], str]) -> Callable[[Path], tuple[list[str], list[Path]]]:
    def build(t: Path) -> tuple[list[str], list[Path]]:
        p = _profile(t, edit)
        return ["simulate", "telemetry", "--instrument", str(p), "--out", str(t / "l0.csv")], [t / "l0.csv"]
    return build


def _ground_fit(edit: Callable[[str], str]) -> Callable[[Path], tuple[list[str], list[Path]]]:
    """A campaign whose ``instrument`` names the malformed profile file (relative to the campaign)."""
    def build(t: Path) -> tuple[list[str], list[Path]]:
        _profile(t, edit)
        (t / "CAMPAIGN.toml").write_text('instrument = "p.toml"\ndata = "alignment.csv"\n\n[setups]\n'
                                         '"1" = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n', encoding="utf-8")
        (t / "alignment.csv").write_text("setup,range,coil_axis,applied_nT,mx,my,mz\n1,0,x,0,1,2,3\n",
                                         encoding="utf-8")
        return ["ground", "fit", str(t / "CAMPAIGN.toml"), "--out", str(t / "RESULT.json")], [t / "RESULT.json"]
    return build


def _apply_instrument(edit: Callable[[str], str]) -> Callable[[Path], tuple[list[str], list[Path]]]:
    def build(t: Path) -> tuple[list[str], list[Path]]:
        p = _profile(t, edit)
        (l0,) = _copy(t, "l0.csv")
        return (["apply", str(l0), "--ground", str(_base() / "RESULT.json"), "--offsets",
                 str(_base() / "OFFSETS.json"), "--instrument", str(p), "--out", str(t / "l1.cdf")], [t / "l1.cdf"])
    return build


RATE = "sampling_rate_Hz = 16.0"
GAIN0 = "sensitivity_nT_per_digit = [0.01531, 0.01527, 0.01534]"
SIG0 = "sensitivity_sigma = [0.00002, 0.00002, 0.00002]"
OFF0 = "offset_nT = [0.8, -0.4, 1.1]"
LEVELS = "applied_field_nT = { 0 = [0, 500, 1000, 1500], 1 = [0, 10000, 20000, 40000] }"

PROFILE_CASES = [
    BadInput("report21-profile-name-missing", "simulate ground", "instrument profile without its name key",
             _sim_ground(_sub('name = "acme-fg3"\n', "")), ("p.toml", "'name'", "missing")),
    BadInput("report21-profile-name-blank", "simulate shield", "instrument profile whose name is blank spaces",
             _sim_shield(_sub('name = "acme-fg3"', 'name = "   "')), ("p.toml", "'name'", "instrument name")),
    BadInput("report21-profile-adc-bits-string", "simulate ground",
             "instrument profile with the ADC width written as a string (\"18\")",
             _sim_ground(_sub("adc_bits = 18", 'adc_bits = "18"')), ("p.toml", "'adc_bits'")),
    BadInput("report21-profile-adc-bits-65", "ground fit", "campaign naming a profile whose ADC has 65 bits",
             _ground_fit(_sub("adc_bits = 18", "adc_bits = 65")), ("p.toml", "'adc_bits'", "65")),
    BadInput("report21-profile-rate-nan", "simulate ground", "instrument profile with a NaN sampling rate",
             _sim_ground(_sub(RATE, "sampling_rate_Hz = nan")), ("p.toml", "'sampling_rate_Hz'", "nan")),
    BadInput("report21-profile-rate-negative", "simulate telemetry",
             "instrument profile with a negative sampling rate (-16 Hz)",
             _sim_telemetry(_sub(RATE, "sampling_rate_Hz = -16.0")), ("p.toml", "'sampling_rate_Hz'", "-16.0")),
    BadInput("report21-profile-gain-negative", "simulate ground",
             "instrument profile with a negative nominal sensitivity (an axis gain of -0.01527 nT/digit)",
             _sim_ground(_sub(GAIN0, "sensitivity_nT_per_digit = [0.01531, -0.01527, 0.01534]")),
             ("p.toml", "'ranges.0.sensitivity_nT_per_digit'", "positive")),
    BadInput("report21-profile-gain-zero", "apply", "apply --instrument with a profile whose gain is exactly 0",
             _apply_instrument(_sub(GAIN0, "sensitivity_nT_per_digit = [0.0, 0.01527, 0.01534]")),
             ("p.toml", "'ranges.0.sensitivity_nT_per_digit'", "positive")),
    BadInput("report21-profile-gain-inf", "ground fit", "campaign naming a profile with an infinite gain",
             _ground_fit(_sub(GAIN0, "sensitivity_nT_per_digit = [inf, 0.01527, 0.01534]")),
             ("p.toml", "'ranges.0.sensitivity_nT_per_digit'", "inf")),
    BadInput("report21-profile-gain-two-numbers", "simulate shield",
             "instrument profile with a sensitivity list of 2 numbers instead of 3",
             _sim_shield(_sub(GAIN0, "sensitivity_nT_per_digit = [0.01531, 0.01527]")),
             ("p.toml", "'ranges.0.sensitivity_nT_per_digit'", "3 numbers")),
    BadInput("report21-profile-sigma-negative", "simulate ground",
             "instrument profile with a negative sensitivity sigma",
             _sim_ground(_sub(SIG0, "sensitivity_sigma = [0.00002, -0.00002, 0.00002]")),
             ("p.toml", "'ranges.0.sensitivity_sigma'", "nonnegative")),
    BadInput("report21-profile-offset-nan", "apply", "apply --instrument with a profile whose nominal offset is NaN",
             _apply_instrument(_sub(OFF0, "offset_nT = [0.8, nan, 1.1]")),
             ("p.toml", "'ranges.0.offset_nT'", "finite")),
    BadInput("report21-profile-range-key-missing", "simulate ground",
             "instrument profile with a range lacking its dynamic_range_nT",
             _sim_ground(_sub("dynamic_range_nT = 60000.0\n", "")), ("p.toml", "'ranges.1.dynamic_range_nT'")),
    BadInput("report21-profile-range-zero-span", "simulate shield",
             "instrument profile with a dynamic range of 0 nT",
             _sim_shield(_sub("dynamic_range_nT = 2000.0", "dynamic_range_nT = 0.0")),
             ("p.toml", "'ranges.0.dynamic_range_nT'", "positive")),
    BadInput("report21-profile-range-not-a-table", "simulate ground",
             "instrument profile whose range 2 is a number instead of a table",
             _sim_ground(lambda s: s.replace("[alignment]", "[ranges]\n2 = 5\n\n[alignment]", 1)
                         .replace("[ranges.0]", "[ranges.0]", 1)),
             ("p.toml",)),
    BadInput("report21-profile-angle-nan", "simulate ground", "instrument profile with a NaN nominal sensor angle",
             _sim_ground(_sub("phi_x = 0.21", "phi_x = nan")),
             ("p.toml", "'alignment.sensor_angles_deg.phi_x'", "nan")),
    BadInput("report21-profile-angle-beyond-90", "simulate shield",
             "instrument profile with a nominal coil angle of 135 degrees",
             _sim_shield(_sub("lambda_y = 0.09", "lambda_y = 135.0")),
             ("p.toml", "'alignment.coil_angles_deg.lambda_y'", "between -90 and 90")),
    BadInput("report21-profile-default-range-absent", "simulate ground",
             "instrument profile whose default_range (5) is not one of its ranges",
             _sim_ground(_sub("sensors = [", "default_range = 5\nsensors = [")),
             ("p.toml", "'default_range'", "5")),
    BadInput("report21-profile-noise-negative", "simulate telemetry",
             "instrument profile with a negative noise level",
             _sim_telemetry(_sub("noise_level_nT = 0.05", "noise_level_nT = -0.05")),
             ("p.toml", "'noise_level_nT'", "positive")),
]


# ----------------------------------------------------------------------------- simulators
SELENE = ROOT / "src" / "fluxcal" / "profiles" / "selene-lmag.toml"


def _selene_like(t: Path, edit: Callable[[str], str]) -> Path:
    """SELENE's profile under another name, edited (a new instrument built from a copy)."""
    text = edit(SELENE.read_text(encoding="utf-8").replace('name = "selene-lmag"', 'name = "copy-lmag"', 1))
    p = t / "copy.toml"
    p.write_text(text, encoding="utf-8")
    return p


def _sim_samc(edit: Callable[[str], str]) -> Callable[[Path], tuple[list[str], list[Path]]]:
    def build(t: Path) -> tuple[list[str], list[Path]]:
        p = _selene_like(t, edit)
        return (["simulate", "samc", "--instrument", str(p), "--out", str(t / "EVENTS.csv"), "--events", "2"],
                [t / "EVENTS.csv"])
    return build


def _sim_coilmap(edit: Callable[[str], str]) -> Callable[[Path], tuple[list[str], list[Path]]]:
    def build(t: Path) -> tuple[list[str], list[Path]]:
        p = _selene_like(t, edit)
        return ["simulate", "coilmap", "--instrument", str(p), "--out", str(t / "map")], [t / "map"]
    return build


SIM_CASES = [
    BadInput("report21-simulate-samc-no-waveform-frequency", "simulate samc",
             "simulate samc with a profile whose coil waveform has no frequency (SELENE's 1 Hz never assumed)",
             _sim_samc(_sub("frequency_Hz = 1.0\n", "")), ("copy.toml", "'samc_waveform.frequency_Hz'", "missing")),
    BadInput("report21-simulate-samc-waveform-decay-zero", "simulate samc",
             "simulate samc with a coil waveform decaying in 0 s",
             _sim_samc(_sub("decay_s = 8.0", "decay_s = 0.0")), ("copy.toml", "'samc_waveform.decay_s'", "0.0")),
    BadInput("report21-simulate-coilmap-no-turntable", "simulate coilmap",
             "simulate coilmap with a profile whose map experiment has no turntable angles",
             _sim_coilmap(_sub("turntable_deg = { start = 0.0, stop = 330.0, step = 30.0 }\n", "")),
             ("copy.toml", "'map_experiment.turntable_deg'", "missing")),
    BadInput("report21-simulate-coilmap-turntable-step-negative", "simulate coilmap",
             "simulate coilmap with a turntable step of -30 degrees",
             _sim_coilmap(_sub("step = 30.0", "step = -30.0")), ("copy.toml", "'map_experiment.turntable_deg'")),
    BadInput("report21-simulate-ground-no-applied-fields", "simulate ground",
             "simulate ground with a profile that defines no applied fields (no SELENE levels are borrowed)",
             _sim_ground(_sub(LEVELS + "\n", "")), ("p.toml", "'ground.applied_field_nT'", "missing")),
    BadInput("report21-simulate-ground-no-ground-table", "simulate ground",
             "simulate ground with a profile without any [ground] table",
             _sim_ground(lambda s: s[:s.index("# The ground campaign")]), ("p.toml", "'ground.applied_field_nT'")),
    BadInput("report21-simulate-ground-range-without-levels", "simulate ground",
             "simulate ground of a range whose applied fields the profile does not list",
             _sim_ground(_sub(", 1 = [0, 10000, 20000, 40000]", "")), ("p.toml", "'ground.applied_field_nT.1'")),
    BadInput("report21-simulate-ground-no-alignment", "simulate ground",
             "simulate ground with a profile without nominal angles (no SELENE angles are borrowed)",
             _sim_ground(lambda s: s[:s.index("# Nominal sensor")] + s[s.index("# The ground campaign"):]),
             ("p.toml", "[alignment]")),
    BadInput("report21-simulate-ground-levels-nan", "simulate ground", "applied field levels with a NaN",
             _sim_ground(_sub("0 = [0, 500, 1000, 1500]", "0 = [0, 500, nan]")),
             ("p.toml", "'ground.applied_field_nT.0'", "nan")),
    BadInput("report21-simulate-ground-levels-negative", "simulate ground", "applied field levels with -500 nT",
             _sim_ground(_sub("0 = [0, 500, 1000, 1500]", "0 = [0, -500, 1000]")),
             ("p.toml", "'ground.applied_field_nT.0'", "non-negative")),
    BadInput("report21-simulate-ground-levels-beyond-range", "simulate ground",
             "applied field of 5000 nT in a range of +/-2000 nT",
             _sim_ground(_sub("0 = [0, 500, 1000, 1500]", "0 = [0, 500, 5000]")),
             ("p.toml", "'ground.applied_field_nT.0'", "2000")),
    BadInput("report21-simulate-ground-levels-all-zero", "simulate ground", "applied field levels all zero",
             _sim_ground(_sub("0 = [0, 500, 1000, 1500]", "0 = [0, 0]")),
             ("p.toml", "'ground.applied_field_nT.0'", "non-zero")),
    BadInput("report21-simulate-ground-levels-string", "simulate ground", "applied field levels as a string",
             _sim_ground(_sub("0 = [0, 500, 1000, 1500]", '0 = "0, 500"')), ("p.toml", "'ground.applied_field_nT.0'")),
    BadInput("report21-simulate-ground-setup-2x3", "simulate ground", "a [ground] setup that is a 2x3 matrix",
             _sim_ground(_sub(LEVELS, LEVELS + '\nsetups = { "A" = [[1, 0, 0], [0, 1, 0]] }')),
             ("p.toml", "'ground.setups.A'", "3x3")),
    BadInput("report21-simulate-ground-residual-nan", "simulate ground", "a NaN facility residual field",
             _sim_ground(_sub(LEVELS, LEVELS + "\nfacility_residual_nT = nan")),
             ("p.toml", "'ground.facility_residual_nT'")),
    BadInput("report21-simulate-ground-coil-accuracy-negative", "simulate ground", "a negative coil accuracy",
             _sim_ground(_sub(LEVELS, LEVELS + "\ncoil_accuracy_nT = -0.05")), ("p.toml", "'ground.coil_accuracy_nT'")),
    BadInput("report21-simulate-shield-no-alignment", "simulate shield",
             "simulate shield with a profile without nominal angles (Cε of another instrument never used)",
             _sim_shield(lambda s: s[:s.index("# Nominal sensor")] + s[s.index("# The ground campaign"):]),
             ("p.toml", "[alignment]")),
]


# ----------------------------------------------------------------------------- SOURCE_DATE_EPOCH
def _apply_selene(out: str) -> Callable[[Path], tuple[list[str], list[Path]]]:
    def build(t: Path) -> tuple[list[str], list[Path]]:
        (l0,) = _copy(t, "l0.csv")
        b = _base()
        return (["apply", str(l0), "--ground", str(b / "RESULT.json"), "--offsets", str(b / "OFFSETS.json"),
                 "--alignment", str(b / "ALIGNMENT.json"), "--out", str(t / out)], [t / out])
    return build


def _apply_imap(t: Path) -> tuple[list[str], list[Path]]:
    from fluxcal.calibration.imap import builtin_calibration_path

    (l1a,) = _copy(t, "imap_mag_l1a_norm-mago_20260101_v001.cdf")
    return ["apply", str(l1a), "--calibration", str(builtin_calibration_path()), "--out", str(t / "l1b.cdf")], \
        [t / "l1b.cdf"]


def _report(t: Path) -> tuple[list[str], list[Path]]:
    b = _base()
    return (["report", "--ground", str(b / "RESULT.json"), "--offsets", str(b / "OFFSETS.json"), "--out",
             str(t / "rep"), "--no-progress"], [t / "rep"])


SDE = ("SOURCE_DATE_EPOCH", "whole seconds")
DATE_CASES = [
    BadInput("report21-sde-fraction", "apply", "SOURCE_DATE_EPOCH with a fraction (1700000000.5), CSV to CDF",
             _apply_selene("l1.cdf"), (*SDE, "1700000000.5"), env={"SOURCE_DATE_EPOCH": "1700000000.5"}),
    BadInput("report21-sde-negative", "report", "SOURCE_DATE_EPOCH negative (-86400) for the report",
             _report, (*SDE, "-86400"), env={"SOURCE_DATE_EPOCH": "-86400"}),
    BadInput("report21-sde-beyond-2261", "apply", "SOURCE_DATE_EPOCH of 2262-04-12 (9224000000) for an IMAP L1B",
             _apply_imap, (*SDE, "9224000000"), env={"SOURCE_DATE_EPOCH": "9224000000"}),
    BadInput("report21-sde-one-past-the-limit", "apply",
             "SOURCE_DATE_EPOCH one second after 2261-12-31T23:59:59Z, to NetCDF",
             _apply_selene("l1.nc"), (*SDE, "9214646400"), env={"SOURCE_DATE_EPOCH": "9214646400"}),
    BadInput("report21-sde-words", "apply", "SOURCE_DATE_EPOCH written as a word (\"yesterday\"), to CSV",
             _apply_selene("l1.csv"), (*SDE, "yesterday"), env={"SOURCE_DATE_EPOCH": "yesterday"}),
    BadInput("report21-sde-exponent", "report", "SOURCE_DATE_EPOCH in exponent notation (1e9)",
             _report, (*SDE, "1e9"), env={"SOURCE_DATE_EPOCH": "1e9"}),
    BadInput("report21-sde-iso-date", "apply", "SOURCE_DATE_EPOCH given as an ISO date (2024-01-01) for IMAP",
             _apply_imap, (*SDE, "2024-01-01"), env={"SOURCE_DATE_EPOCH": "2024-01-01"}),
    BadInput("report21-sde-plus-sign", "apply", "SOURCE_DATE_EPOCH with a plus sign (+1700000000)",
             _apply_selene("l1.cdf"), (*SDE, "+1700000000"), env={"SOURCE_DATE_EPOCH": "+1700000000"}),
]


# ----------------------------------------------------------------------------- accepted
def _cdf(path: Path) -> tuple[str, np.ndarray]:
    import cdflib

    f = cdflib.CDF(str(path))
    g = f.globalattsget()["Generation_date"]
    return str(g[0] if isinstance(g, list) else g), np.asarray(f.varget("B_sc"))


def _reference_l1() -> np.ndarray:
    """B_sc of the base L0 applied without SOURCE_DATE_EPOCH (the values must not depend on the date)."""
    if "l1" not in _CACHE:
        import os

        b = _base()
        saved = os.environ.pop("SOURCE_DATE_EPOCH", None)
        try:
            assert run_cli(["apply", str(b / "l0.csv"), "--ground", str(b / "RESULT.json"), "--offsets",
                            str(b / "OFFSETS.json"), "--alignment", str(b / "ALIGNMENT.json"), "--out",
                            str(b / "ref.cdf")]).code == 0
        finally:
            if saved is not None:
                os.environ["SOURCE_DATE_EPOCH"] = saved
        _CACHE["l1"] = b / "ref.cdf"
    return _cdf(_CACHE["l1"])[1]


def _check_date(date: str) -> Callable[[Path, CliRun], str]:
    def check(t: Path, run: CliRun) -> str:
        got, b = _cdf(t / "l1.cdf")
        assert got == date, got
        ref = _reference_l1()
        np.testing.assert_array_equal(b, ref)
        return f"Generation_date {got}; B_sc of {len(b)} samples identical to the run without the variable"
    return check


def _check_defaults(t: Path, run: CliRun) -> str:
    truth = json.loads((t / "camp" / "truth.json").read_text(encoding="utf-8"))
    used = truth["settings"]["defaults_used"]
    assert len(used) == 3 and "eq. 6" in run.stderr and "2.5 nT" in run.stderr and "0.05 nT" in run.stderr
    assert truth["settings"]["levels_nT"] == {"0": [0.0, 500.0, 1000.0, 1500.0], "1": [0.0, 10000.0, 20000.0,
                                                                                         40000.0]}
    camp = (t / "camp" / "CAMPAIGN.toml").read_text(encoding="utf-8")
    assert camp.count("# simulated; default used:") == 3
    import csv

    rows = list(csv.DictReader((t / "camp" / "alignment.csv").open(encoding="utf-8")))
    applied = sorted({abs(float(r["applied_nT"])) for r in rows if r["range"] == "1"})
    assert applied == [0.0, 10000.0, 20000.0, 40000.0]
    return (f"the profile's own levels (range 1: {applied[1:]} nT); 3 defaults named on stderr, CAMPAIGN.toml, "
            "truth.json")


def _check_report(t: Path, run: CliRun) -> str:
    html = (t / "rep" / "report.html").read_text(encoding="utf-8")
    m = re.search(r"created \(UTC\)</td><td[^>]*>([^<]+)</td>", html)
    assert m is not None and m.group(1) == "2023-11-14T22:13:20Z", m
    paths = re.findall(r"<td>([^<]*(?:RESULT|OFFSETS)\.json)</td>", html)
    assert len(paths) == 2 and all(not p.startswith("/") for p in paths), paths
    assert all((t / "rep" / p).resolve() == (_base() / Path(p).name).resolve() for p in paths)
    assert "`" not in html
    return "created 2023-11-14T22:13:20Z (the epoch); input paths relative to the report (../../<tmp>/RESULT.json)"


def _sim_ground_ok(t: Path) -> tuple[list[str], list[Path]]:
    p = _profile(t, lambda s: s)
    return (["simulate", "ground", "--instrument", str(p), "--out", str(t / "camp"), "--samples-per-level", "4"],
            [t / "camp" / "CAMPAIGN.toml", t / "camp" / "truth.json"])


ACCEPTED = [
    Accepted("report21-accept-sde-zero", "apply", "SOURCE_DATE_EPOCH = 0 (1970-01-01T00:00:00Z), CSV to CDF",
             _apply_selene("l1.cdf"), _check_date("1970-01-01T00:00:00Z"), env={"SOURCE_DATE_EPOCH": "0"}),
    Accepted("report21-accept-sde-last-second", "apply",
             "SOURCE_DATE_EPOCH = 9214646399, the last second of 2261, CSV to CDF",
             _apply_selene("l1.cdf"), _check_date("2261-12-31T23:59:59Z"), env={"SOURCE_DATE_EPOCH": "9214646399"}),
    Accepted("report21-accept-sde-padded", "apply", "SOURCE_DATE_EPOCH with blanks around it (' 1700000000 ')",
             _apply_selene("l1.cdf"), _check_date("2023-11-14T22:13:20Z"), env={"SOURCE_DATE_EPOCH": " 1700000000 "}),
    Accepted("report21-accept-sde-empty", "apply", "SOURCE_DATE_EPOCH set but empty: the L0 file's time is used",
             _apply_selene("l1.cdf"), lambda t, run: _check_mtime(t), env={"SOURCE_DATE_EPOCH": ""}),
    Accepted("report21-accept-profile-defaults-said", "simulate ground",
             "a new instrument's profile with its applied fields and angles but no setups, residual or accuracy",
             _sim_ground_ok, _check_defaults),
    Accepted("report21-accept-report-date-and-paths", "report",
             "report with SOURCE_DATE_EPOCH = 1700000000 and inputs outside the report's folder",
             _report, _check_report, env={"SOURCE_DATE_EPOCH": "1700000000"}),
]


def _check_mtime(t: Path) -> str:
    import datetime as dt

    got, b = _cdf(t / "l1.cdf")
    want = dt.datetime.fromtimestamp(int((t / "l0.csv").stat().st_mtime), dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    assert got == want, (got, want)
    np.testing.assert_array_equal(b, _reference_l1())
    return "Generation_date = the L0 file's modification time; B_sc identical"


CASES = [*PROFILE_CASES, *SIM_CASES, *DATE_CASES, *ACCEPTED]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_report21_case(case, tmp_path):
    run_case(case, tmp_path)


def test_report21_ids_and_descriptions_are_unique():
    assert len({c.id for c in CASES}) == len(CASES) and all(c.id.startswith("report21-") for c in CASES)
    assert len({c.description for c in CASES}) == len(CASES)
