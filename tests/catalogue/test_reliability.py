"""Bad inputs found by the reliability audit (issue 8), for every command.

Each case is one malformed input that an earlier version answered with a traceback, exit 0,
a multi-line message or a vague message; or one kind of input no area catalogue covered yet
(binary garbage, a folder where a file belongs, usage errors, calibration files of another
instrument, implausible magnitudes).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.catalogue import test_ground as tg
from tests.catalogue import test_inflight as ti
from tests.catalogue import test_natural as tn
from tests.catalogue import test_offsets as to
from tests.catalogue.harness import BadInput, run_case
from tests.strategies_pipeline import good_rows, write_fixtures, write_l0_csv_rows

GARBAGE = bytes(range(256)) * 3 + b"\x00\xff" * 50


def _garbage_file(tmp: Path, name: str) -> Path:
    p = tmp / name
    p.write_bytes(GARBAGE)
    return p


# --- ground fit ------------------------------------------------------------------------


def _ground_row(col: int, value: str):
    def build(tmp: Path):
        return tg._write(tmp, csv=tg._first_row(lambda ln: ",".join(
            v if i != col else value for i, v in enumerate(tg._cols(ln)))))
    return build


def _ground_header(old: str, new: str):
    def build(tmp: Path):
        lines = tg._csv_text().splitlines()
        return tg._write(tmp, csv="\n".join([lines[0].replace(old, new), *lines[1:]]) + "\n")
    return build


def _ground_toml(text: str | None = None, raw: bytes | None = None):
    def build(tmp: Path):
        argv, outs = tg._write(tmp)
        p = tmp / "CAMPAIGN.toml"
        if raw is not None:
            p.write_bytes(raw)
        else:
            p.write_text(text or "")
        return argv, outs
    return build


def _ground_csv(text: str):
    return lambda tmp: tg._write(tmp, csv=text)


def _ground_out(kind: str):
    def build(tmp: Path):
        argv, _ = tg._write(tmp)
        if kind == "folder":
            (tmp / "RESULT.json").mkdir()
            return argv, []
        (tmp / "plain").write_text("a file\n")
        out = tmp / "plain" / "RESULT.json"
        return [*argv[:-1], str(out)], [out]
    return build


def _campaign_is_folder(tmp: Path):
    (tmp / "camp").mkdir()
    out = tmp / "RESULT.json"
    return ["ground", "fit", str(tmp / "camp"), "--out", str(out)], [out]


def _k_nan(tmp: Path):
    return tg._write(tmp, setups={**tg.GOOD_SETUPS, "1": "[[0, 0, -1], [nan, 1, 0], [1, 0, 0]]"})


def _profile_garbage(tmp: Path):
    _garbage_file(tmp, "profile.toml")
    return tg._write(tmp, instrument="profile.toml")


# --- offset fit / temperature ----------------------------------------------------------


def _ground_doc_other_instrument() -> dict:
    from tests.strategies_pipeline import fixture_dicts

    d = fixture_dicts()["ground"]
    d["instrument"] = "other-magnetometer"
    return d


def _offset_other_ground(tmp: Path):
    return to._ground(tmp, _ground_doc_other_instrument())


def _sweep_other_ground(tmp: Path):
    argv, outs = to._sweep(tmp)
    g = tmp / "RESULT.json"
    g.write_text(json.dumps(_ground_doc_other_instrument()))
    return [*argv, "--ground", str(g)], outs


def _sweep_nan_reference(tmp: Path):
    argv, outs = to._sweep(tmp)
    toml = Path(argv[2])
    toml.write_text(toml.read_text().replace("reference_C = 14.7", "reference_C = nan"))
    return argv, outs


def _sweep_option(*extra: str):
    def build(tmp: Path):
        argv, outs = to._sweep(tmp)
        return [*argv, *extra], outs
    return build


def _orientation_inf(tmp: Path):
    return to._write(tmp, ors={**to.FLIPS, "s1_0": "[[1, 0, 0], [0, inf, 0], [0, 0, 1]]"})


def _offset_toml_syntax(tmp: Path):
    return to._write(tmp, toml='instrument = "selene-lmag"\ndata = "offset.csv"\ndata = "again.csv"\n')


def _offset_ragged(tmp: Path):
    lines = to._csv_text().splitlines()
    lines[3] = ",".join(lines[3].split(",")[:-1])
    return to._write(tmp, csv="\n".join(lines) + "\n")


def _offset_folder_ground(tmp: Path):
    (tmp / "RESULT.json").mkdir()
    return to._write(tmp, extra=["--ground", str(tmp / "RESULT.json")])


# --- offset inflight / scalar fit ------------------------------------------------------


def _truncated_cdf(tmp: Path, command: str):
    from fluxcal.simulate.telemetry import simulate_telemetry, write_l0_cdf

    f = write_l0_cdf(tmp / "data.cdf", simulate_telemetry(200, seed=1))
    f.write_bytes(f.read_bytes()[:3000])
    out = tmp / "out.json"
    return [*command.split(), str(f), "--out", str(out)], [out]


def _garbage_csv(command: str, name: str = "data.csv"):
    def build(tmp: Path):
        p = _garbage_file(tmp, name)
        out = tmp / "out.json"
        return [*command.split(), str(p), "--out", str(out)], [out]
    return build


def _previous_other(tmp: Path):
    argv, outs = tn._inflight(tn._sw_rows)(tmp)
    prev = tmp / "previous.json"
    prev.write_text(json.dumps({"instrument": "other-magnetometer",
                                "ranges": {"0": {"offset_nT": {"x": 0.1, "y": 0.2, "z": 0.3}}}}))
    return [*argv, "--previous", str(prev)], outs


# --- inflight fit / budget -------------------------------------------------------------


def _huge_bx(rows):
    rows[5]["bx"] = "1e20"
    return rows


def _events_folder(tmp: Path):
    (tmp / "EVENTS.csv").mkdir()
    out = tmp / "ALIGNMENT.json"
    return ["inflight", "fit", str(tmp / "EVENTS.csv"), "--out", str(out)], [out]


# --- apply / store / coil / usage ------------------------------------------------------


def _apply_garbage_l0(tmp: Path):
    files = write_fixtures(tmp)
    l0 = _garbage_file(tmp, "l0.csv")
    out = tmp / "l1.csv"
    return ["apply", str(l0), "--ground", str(files["ground"]), "--offsets", str(files["offsets"]),
            "--out", str(out)], [out]


def _apply_ground_folder(tmp: Path):
    files = write_fixtures(tmp)
    l0 = write_l0_csv_rows(tmp / "l0.csv", good_rows(10))
    (tmp / "G").mkdir()
    out = tmp / "l1.csv"
    return ["apply", str(l0), "--ground", str(tmp / "G"), "--offsets", str(files["offsets"]),
            "--out", str(out)], [out]


def _store_garbage(tmp: Path):
    db = _garbage_file(tmp, "cal.db")
    return ["store", "list", "--db", str(db)], []


def _coil_map_garbage(tmp: Path):
    m = _garbage_file(tmp, "map.toml")
    out = tmp / "MODEL.toml"
    return ["coil", "fit", str(m), "--degree", "2", "--out", str(out)], [out]


def _coil_map_absurd(tmp: Path):
    from tests.catalogue.test_coils import _fit_case, _map_rows

    rows = _map_rows()
    parts = rows[0].split(",")
    parts[3] = "1e20"
    return _fit_case(rows=[",".join(parts), *rows[1:]])(tmp)


def _argv(*args: str, outs: tuple[str, ...] = ()):
    def build(tmp: Path):
        return [a.replace("{tmp}", str(tmp)) for a in args], [tmp / o for o in outs]
    return build


CASES = [
    # ground fit
    BadInput("ground-digit-beyond-64-bits", "ground fit", "a reading with twenty digits (beyond any integer type)",
             _ground_row(4, "99999999999999999999"), ("alignment.csv", "line 2", "'mx'", "64 bits")),
    BadInput("ground-applied-implausible", "ground fit", "an applied field of 1e30 nT (beyond ±1e6 nT)",
             _ground_row(3, "1e30"), ("alignment.csv", "line 2", "'applied_nT'", "1e30")),
    BadInput("ground-applied-nan", "ground fit", "a NaN applied field",
             _ground_row(3, "nan"), ("alignment.csv", "line 2", "'applied_nT'", "finite")),
    BadInput("ground-k-nan", "ground fit", "a setup's K contains nan",
             _k_nan, ("CAMPAIGN.toml", "setups.1", "finite")),
    BadInput("ground-misspelt-column", "ground fit", "a misspelt header coil_axes instead of coil_axis",
             _ground_header("coil_axis", "coil_axes"), ("alignment.csv", "header", "'coil_axis'", "'coil_axes'")),
    BadInput("ground-empty-csv", "ground fit", "an empty alignment.csv (zero bytes)",
             _ground_csv(""), ("alignment.csv", "empty")),
    BadInput("ground-toml-garbage", "ground fit", "CAMPAIGN.toml of binary garbage",
             _ground_toml(raw=GARBAGE), ("CAMPAIGN.toml", "UTF-8")),
    BadInput("ground-toml-syntax", "ground fit", "CAMPAIGN.toml cut in the middle of a matrix (TOML syntax error)",
             _ground_toml('instrument = "selene-lmag"\ndata = "alignment.csv"\n[setups]\n1 = [[0, 0, -1], [0, 1'),
             ("CAMPAIGN.toml", "TOML")),
    BadInput("ground-no-setups", "ground fit", "CAMPAIGN.toml without a [setups] table",
             _ground_toml('instrument = "selene-lmag"\ndata = "alignment.csv"\n'), ("CAMPAIGN.toml", "'setups'")),
    BadInput("ground-campaign-folder", "ground fit", "a folder given where CAMPAIGN.toml is expected",
             _campaign_is_folder, ("camp", "folder")),
    BadInput("ground-out-folder-missing", "ground fit", "--out below a regular file (its folder cannot be created)",
             _ground_out("missing"), ("plain", "is a file")),
    BadInput("ground-out-is-folder", "ground fit", "--out naming an existing folder",
             _ground_out("folder"), ("RESULT.json", "folder")),
    BadInput("ground-profile-garbage", "ground fit", "an instrument profile path that holds binary garbage",
             _profile_garbage, ("profile.toml", "UTF-8")),
    BadInput("ground-missing-out", "ground fit", "neither --out nor --print given",
             _argv("ground", "fit", "{tmp}/CAMPAIGN.toml"), ("--out", "neither")),
    BadInput("usage-missing-campaign", "ground fit", "no CAMPAIGN.toml argument (usage error, one line)",
             _argv("ground", "fit"), ("fluxcal ground fit", "required: campaign", "--help")),
    BadInput("usage-no-subcommand", "ground", "a command group without its sub-command (fluxcal ground)",
             _argv("ground"), ("fluxcal ground", "command is required")),
    BadInput("usage-misspelt-subcommand", "ground", "a misspelt sub-command (ground fitt)",
             _argv("ground", "fitt", "x.toml"), ("fitt", "invalid choice")),
    # offset fit / temperature
    BadInput("offset-ground-other-instrument", "offset fit", "--ground RESULT.json of another instrument",
             _offset_other_ground, ("RESULT.json", "'instrument'", "other-magnetometer")),
    BadInput("offset-orientation-inf", "offset fit", "an orientation matrix containing inf",
             _orientation_inf, ("CAMPAIGN.toml", "s1_0", "finite")),
    BadInput("offset-toml-duplicate-key", "offset fit", "CAMPAIGN.toml with the key data twice (TOML syntax error)",
             _offset_toml_syntax, ("CAMPAIGN.toml", "TOML")),
    BadInput("offset-ragged-row", "offset fit", "an offset.csv row with fewer fields than the header",
             _offset_ragged, ("offset.csv", "line 4", "fields")),
    BadInput("offset-ground-folder", "offset fit", "offset fit --ground naming a folder",
             _offset_folder_ground, ("RESULT.json", "folder")),
    BadInput("sweep-ground-other-instrument", "offset temperature", "--ground RESULT.json of another instrument "
             "for a sensitivity sweep", _sweep_other_ground, ("RESULT.json", "'instrument'", "other-magnetometer")),
    BadInput("sweep-reference-nan", "offset temperature", "a sensitivity sweep with reference_C = nan",
             _sweep_nan_reference, ("sweep.toml", "'reference_C'", "finite", "nan")),
    BadInput("sweep-alpha-out-of-range", "offset temperature", "--alpha 2, outside (0, 1) (usage error, one line)",
             _sweep_option("--alpha", "2"), ("--alpha", "between 0 and 1", "'2'")),
    # offset inflight / scalar fit
    BadInput("natural-truncated-cdf", "offset inflight", "a natural-field CDF cut short (truncated transfer)",
             lambda t: _truncated_cdf(t, "offset inflight"), ("data.cdf", "truncated")),
    BadInput("natural-garbage", "offset inflight", "a natural-field CSV of binary garbage",
             _garbage_csv("offset inflight"), ("data.csv", "UTF-8")),
    BadInput("natural-previous-other-instrument", "offset inflight", "--previous OFFSETS.json of another instrument",
             _previous_other, ("previous.json", "'instrument'", "other-magnetometer")),
    BadInput("natural-year-3000", "offset inflight", "a time in the year 3000 (silently wrapped by numpy's ns clock)",
             tn._inflight(lambda: tn._set(tn._sw_rows(), 5, 0, "3000-01-01T00:00:00Z")), ("sw.csv", "line 7", "'time'",
                                                                                        "3000")),
    BadInput("natural-integer-time", "scalar fit", "a time given as a bare 20-digit integer",
             tn._scalar(lambda: tn._set(tn._sc_rows(), 2, 0, "99999999999999999999")), ("sc.csv", "line 4", "'time'")),
    BadInput("natural-implausible-field", "offset inflight", "a field component of 1e20 nT in the in-flight data",
             tn._inflight(lambda: tn._set(tn._sw_rows(), 7, 1, "1e20")), ("sw.csv", "line 9", "1e+06")),
    BadInput("scalar-implausible-field", "scalar fit", "a field component of 1e20 nT in scalar calibration data",
             tn._scalar(lambda: tn._set(tn._sc_rows(), 7, 3, "1e20")), ("sc.csv", "line 9", "1e+06")),
    BadInput("scalar-implausible-f", "scalar fit", "a scalar intensity of 1e20 nT",
             tn._scalar(lambda: tn._set(tn._sc_rows(), 4, 4, "1e20")), ("sc.csv", "line 6", "'f'")),
    BadInput("scalar-truncated-cdf", "scalar fit", "a scalar-calibration CDF cut short (truncated transfer)",
             lambda t: _truncated_cdf(t, "scalar fit"), ("data.cdf", "truncated")),
    # inflight fit / budget
    BadInput("inflight-implausible-field", "inflight fit", "a coil-run reading of 1e20 nT",
             ti._fit(_huge_bx), ("EVENTS.csv", "line 7", "'bx'", "1e20")),
    BadInput("inflight-empty-utc", "inflight fit", "an empty utc cell (would average as a garbage event time)",
             ti._fit(lambda rows: ti._set(rows, lambda r: r is rows[3], "utc", "")), ("EVENTS.csv", "line 5", "'utc'")),
    BadInput("inflight-events-folder", "inflight fit", "a folder given where EVENTS.csv is expected",
             _events_folder, ("EVENTS.csv", "folder")),
    BadInput("inflight-garbage", "inflight fit", "EVENTS.csv of binary garbage",
             _garbage_csv("inflight fit", "EVENTS.csv"), ("EVENTS.csv", "UTF-8")),
    BadInput("inflight-unknown-option", "inflight fit", "an option the command does not have (usage error)",
             _argv("inflight", "fit", "{tmp}/EVENTS.csv", "--out", "{tmp}/A.json", "--frree", "a"),
             ("unrecognized arguments", "--frree")),
    BadInput("budget-free-repeated", "inflight budget", "--free naming a parameter twice",
             _argv("inflight", "budget", "--free", "a,a"), ("--free", "'a'")),
    # apply / store / coil (areas in progress: these pass today)
    BadInput("apply-l0-garbage", "apply", "an L0 CSV of binary garbage",
             _apply_garbage_l0, ("l0.csv", "UTF-8")),
    BadInput("apply-ground-folder", "apply", "apply --ground naming a folder instead of RESULT.json",
             _apply_ground_folder, ("G", "folder")),
    BadInput("store-garbage", "store list", "a --db file that is not an SQLite store (binary garbage)",
             _store_garbage, ("cal.db", "SQLite")),
    BadInput("coil-map-garbage", "coil fit", "MAP.toml of binary garbage",
             _coil_map_garbage, ("map.toml", "UTF-8")),
    BadInput("coil-field-nan-point", "coil field", "coil field --at with a NaN coordinate",
             _argv("coil", "field", "selene-samc-a", "--at", "nan,0,0"), ("--at", "finite")),
    BadInput("coil-field-over-limit", "coil field", "coil field --current above the coil's 2.6 A limit",
             _argv("coil", "field", "selene-samc-a", "--at", "1,0,0", "--current", "100"), ("--current", "2.6 A")),
    BadInput("coilmap-over-limit", "simulate coilmap", "simulate coilmap --current above the coil's limit",
             _argv("simulate", "coilmap", "--current", "100", "--out", "{tmp}/cm", outs=("cm",)),
             ("--current", "2.6 A")),
    BadInput("coil-map-absurd-reading", "coil fit", "a map reading of 1e20 nT (beyond ±1e6 nT)",
             _coil_map_absurd, ("map.csv", "line 2", "'bx'", "1e20")),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_reliability_case(case: BadInput, tmp_path: Path) -> None:
    run_case(case, tmp_path)
