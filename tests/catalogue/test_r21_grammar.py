"""Catalogue of the command-line grammar (issue 21 item 6).

- every float option of every command refuses NaN and ±infinity (and a number too large for a float) in
  one line, from one argparse type (:func:`fluxcal.cli._util.finite_float`);
- ``--overwrite`` is refused where nothing can be overwritten: the commands that write no file, the one
  that only adds to the store, and a command run without naming its optional output;
- ``--store`` names the store everywhere; ``--db`` is a hidden deprecated alias that still works;
- ``calibration show`` reads a store (per time segment, or one set with ``--set``);
- valid inputs are accepted with the right numbers: ``info`` names what it reads, summaries print each
  value at the precision of its sigma, ``--json`` on a JSON-only command prints the same document.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.catalogue._fixtures import inputs
from tests.catalogue.harness import Accepted, BadInput, CliRun, run_case

Build = tuple[list[str], list[Path]]


# --------------------------------------------------------------------------- NaN / inf in float options
def _opt(argv: list[str], out: str | None = None) -> Callable[[Path], Build]:
    """A build: ``argv`` with ``{name}`` of the catalogue's fixtures filled in, the output ``out`` (under
    tmp) that must not be written."""

    def build(tmp: Path) -> Build:
        f = {k: str(v) for k, v in inputs(tmp).items()}
        outs = [tmp / out] if out else []
        full = [a.format(**f, out=str(tmp / out) if out else "") for a in argv]
        return full, outs

    return build


#: (id suffix, command, argv with {out}, output, option, bad value, what the description says)
_FLOAT_CASES = [
    ("telemetry-noise-nan", "simulate telemetry",
     ["simulate", "telemetry", "--out", "{out}", "--samples", "100", "--calibration-dir", "{root}",
      "--noise-nT", "nan"], "l0x.csv", "--noise-nT", "nan"),
    ("solarwind-field-inf", "simulate solarwind",
     ["simulate", "solarwind", "--out", "{out}", "--field-nT", "inf"], "swx.csv", "--field-nT", "inf"),
    ("inflight-interval-nan", "offset inflight",
     ["offset", "inflight", "{solarwind}", "--out", "{out}", "--interval-s", "NaN"], "ox.json", "--interval-s",
     "NaN"),
    ("scalar-tolerance-neg-inf", "scalar fit",
     ["scalar", "fit", "{scalar}", "--out", "{out}", "--tolerance-nT", "-inf"], "sx.json", "--tolerance-nT",
     "-inf"),
    ("spin-oz-interval-nan", "spin fit",
     ["spin", "fit", "{solarwind}", "--out", "{out}", "--oz-interval-s", "nan"], "spx.json", "--oz-interval-s",
     "nan"),
    ("spinner-hours-infinity", "simulate spinner",
     ["simulate", "spinner", "--out", "{out}", "--hours", "Infinity"], "spx", "--hours", "Infinity"),
    ("coil-current-nan", "coil field",
     ["coil", "field", "{model}", "--at", "1,0,0", "--current", "nan"], None, "--current", "nan"),
    ("coil-fit-noise-inf", "coil fit",
     ["coil", "fit", "{map}", "--degree", "2", "--out", "{out}", "--noise-nT", "inf"], "mx.toml", "--noise-nT",
     "inf"),
    ("ground-angle-sigma-nan", "ground fit",
     ["ground", "fit", "{campaign}", "--out", "{out}", "--max-angle-sigma-deg", "nan"], "rx.json",
     "--max-angle-sigma-deg", "nan"),
    ("ground-sim-noise-neg-nan", "simulate ground",
     ["simulate", "ground", "--out", "{out}", "--noise-nT", "-nan"], "gx", "--noise-nT", "-nan"),
    ("adjusted-tolerance-nan", "observatory adjusted fit",
     ["observatory", "adjusted", "fit", "{ground}", "--out", "{out}", "--tolerance-nT", "nan"], "ax.json",
     "--tolerance-nT", "nan"),
    ("sensitivity-rotation-overflow", "simulate sensitivity",
     ["simulate", "sensitivity", "--out", "{out}", "--rotation-deg", "1e400"], "swy", "--rotation-deg", "1e400"),
    ("shield-reference-inf", "offset fit",
     ["offset", "fit", "{shield}", "--out", "{out}", "--reference-C", "+inf"], "ofx.json", "--reference-C", "+inf"),
]

CASES: list[BadInput | Accepted] = [
    BadInput(f"grammar21-float-{slug}", cmd, f"{cmd} {opt} {val}: a float option given {val} (not finite)",
             _opt(argv, out), (opt, "finite", val))
    for slug, cmd, argv, out, opt, val in _FLOAT_CASES
]


def _negative_noise(tmp: Path) -> Build:
    out = tmp / "l0n.csv"
    return ["simulate", "telemetry", "--out", str(out), "--samples", "100", "--calibration-dir", str(tmp),
            "--noise-nT", "-0.5"], [out]


CASES.append(BadInput("grammar21-telemetry-noise-negative", "simulate telemetry",
                      "simulate telemetry --noise-nT -0.5: a negative noise level", _negative_noise,
                      ("--noise-nT", ">= 0", "-0.5")))


# --------------------------------------------------------------------------- --overwrite where nothing is written
_NOTHING = [
    ("info", ["info", "{ground}", "--overwrite"], "writes no file"),
    ("store-list", ["store", "list", "--store", "{db}", "--overwrite"], "writes no file"),
    ("store-show", ["store", "show", "1", "--store", "{db}", "--overwrite"], "writes no file"),
    ("calibration-show", ["calibration", "show", "{ground}", "--overwrite"], "writes no file"),
    ("inflight-budget", ["inflight", "budget", "--overwrite"], "writes no file"),
    ("store-import", ["store", "import", "--store", "{db}", "--ground", "{ground}", "--overwrite"],
     "never replaces one"),
    ("coil-field-no-out", ["coil", "field", "{model}", "--at", "1,0,0", "--overwrite"], "an output to replace"),
    ("coil-truncation-no-out", ["coil", "truncation", "{map}", "--max-degree", "2", "--overwrite"],
     "an output to replace"),
    ("ground-print-no-out", ["ground", "fit", "{campaign}", "--print", "--overwrite"], "an output to replace"),
]
_NOTHING_TEXT = {
    "info": "info FILE --overwrite: info only prints, it writes no file",
    "store-list": "store list --overwrite: a read-only listing of the store",
    "store-show": "store show ID --overwrite: a read-only view of one set",
    "calibration-show": "calibration show FILE --overwrite: a read-only view of a calibration",
    "inflight-budget": "inflight budget --overwrite: the error budget is printed, never written",
    "store-import": "store import --overwrite: an import adds a version, it never replaces a set",
    "coil-field-no-out": "coil field --overwrite without --out: no output file is named",
    "coil-truncation-no-out": "coil truncation --overwrite without --out: no output file is named",
    "ground-print-no-out": "ground fit --print --overwrite without --out: only tables are printed",
}
CASES += [BadInput(f"grammar21-overwrite-{slug}", " ".join(a for a in argv[:2] if not a.startswith(("{", "-"))),
                   _NOTHING_TEXT[slug], _opt(argv), ("--overwrite", why)) for slug, argv, why in _NOTHING]


# --------------------------------------------------------------------------- the store's one name; calibration show
def _db_missing(tmp: Path) -> Build:
    inputs(tmp)
    return ["store", "show", "1", "--db", str(tmp / "missing.sqlite")], [tmp / "missing.sqlite"]


def _both_spellings(first: str) -> Callable[[Path], Build]:
    def build(tmp: Path) -> Build:
        f = inputs(tmp)
        other = tmp / "other.sqlite"
        pair = [["--store", str(f["db"])], ["--db", str(other)]]
        if first == "--db":
            pair.reverse()
        return ["store", "list", *pair[0], *pair[1]], [other]

    return build


def _store_bad_set(tmp: Path) -> Build:
    f = inputs(tmp)
    return ["calibration", "show", str(f["db"]), "--set", "99"], []


def _set_on_a_file(tmp: Path) -> Build:
    f = inputs(tmp)
    return ["calibration", "show", str(f["ground"]), "--set", "1"], []


def _store_with_documents(tmp: Path) -> Build:
    f = inputs(tmp)
    return ["calibration", "show", str(f["db"]), "--offsets", str(f["offsets"])], []


def _unknown_kind(tmp: Path) -> Build:
    inputs(tmp)
    p = tmp / "blob.bin"
    p.write_bytes(b"\x00\x01binary data of no kind\xff" * 4)
    return ["info", str(p)], []


CASES += [
    BadInput("grammar21-db-alias-missing-store", "store show",
             "store show --db naming a store that does not exist (the deprecated alias errs like --store)",
             _db_missing, ("missing.sqlite",)),
    BadInput("grammar21-store-and-db-differ", "store list",
             "store list --store A --db B: the new and the deprecated spelling name two different stores",
             _both_spellings("--store"), ("--store", "--db", "two values")),
    BadInput("grammar21-db-and-store-differ", "store list",
             "store list --db B --store A: the deprecated spelling first, then --store with another store",
             _both_spellings("--db"), ("--store", "--db", "two values")),
    BadInput("grammar21-calibration-show-store-no-such-set", "calibration show",
             "calibration show STORE --set 99: the store holds no set 99", _store_bad_set, ("99",)),
    BadInput("grammar21-calibration-show-set-on-a-file", "calibration show",
             "calibration show RESULT.json --set 1: --set chooses a set of a store, not of a file", _set_on_a_file,
             ("--set", "store")),
    BadInput("grammar21-calibration-show-store-with-offsets", "calibration show",
             "calibration show STORE --offsets OFFSETS.json: a store's sets hold their own documents",
             _store_with_documents, ("--offsets", "store")),
    BadInput("grammar21-info-unknown-kind", "info", "info of a binary file of no kind fluxcal reads",
             _unknown_kind, ("blob.bin", "unknown kind")),
]


# --------------------------------------------------------------------------- accepted, with their numbers checked
def _db_import(tmp: Path) -> Build:
    f = inputs(tmp)
    return ["store", "import", "--db", str(tmp / "old.sqlite"), "--ground", str(f["ground"]), "--offsets",
            str(f["offsets"])], [tmp / "old.sqlite"]


def _db_import_check(tmp: Path, run: CliRun) -> str:
    from fluxcal.store import CalibrationStore

    assert json.loads(run.stdout)["id"] == 1
    lines = [ln for ln in run.stderr.splitlines() if "deprecated" in ln]
    assert len(lines) == 1 and "--db" in lines[0] and "--store" in lines[0], run.stderr
    with CalibrationStore(tmp / "old.sqlite", create=False) as st:
        sets = st.list()
        stored = json.loads(st.documents(1)["offsets"])
    given = json.loads((tmp / "OFFSETS.json").read_text())
    assert len(sets) == 1 and stored["ranges"]["0"]["offset_nT"] == given["ranges"]["0"]["offset_nT"]
    return "set 1 stored through --db with the file's range-0 offsets; one deprecation line naming --store"


def _show_store(tmp: Path) -> Build:
    f = inputs(tmp)
    return ["calibration", "show", str(f["db"]), "--json"], []


def _show_store_check(tmp: Path, run: CliRun) -> str:
    import numpy as np

    doc = json.loads(run.stdout)
    seg = doc["segments"]
    assert len(seg) == 1 and seg[0]["instrument"] == "selene-lmag"
    ground = json.loads((tmp / "RESULT.json").read_text())
    from fluxcal.calibration.documents import sensitivity_keys

    tab = ground["ranges"]["0"]
    sens = [tab[sensitivity_keys(tab)[0]][k] for k in "xyz"]
    (sensor,) = seg[0]["sensors"].values()
    np.testing.assert_allclose(sensor["ranges"]["0"]["gain"], sens, rtol=1e-12)
    return f"one segment; range-0 gains {', '.join(f'{g:.6g}' for g in sens)} nT/count = the stored RESULT.json's"


def _info_truth(tmp: Path) -> Build:
    f = inputs(tmp)
    return ["info", str(f["root"] / "g" / "truth.json"), "--json"], []


def _info_truth_check(tmp: Path, run: CliRun) -> str:
    d = json.loads(run.stdout)
    assert d["kind"] == "simulated ground campaign truth (truth.json of simulate ground)", d["kind"]
    truth = json.loads((tmp / "g" / "truth.json").read_text())
    assert d["summary"]["ranges"] == sorted(truth["ranges"]) and d["instrument"] == "selene-lmag"
    return f"ground truth.json named as the simulator's truth (ranges {d['summary']['ranges']}), not OFFSETS.json"


def _info_shield_csv(tmp: Path) -> Build:
    f = inputs(tmp)
    return ["info", str(f["shield_csv"]), "--json"], []


def _info_shield_csv_check(tmp: Path, run: CliRun) -> str:
    d = json.loads(run.stdout)
    rows = sum(1 for ln in (tmp / "sh" / "offset.csv").read_text().splitlines()[1:] if ln.strip())
    assert d["kind"] == "shield flip readings CSV (data of offset fit)" and d["records"] == rows, d
    return f"offset.csv named as the shield readings of offset fit, {rows} records (not 'L0 CSV')"


def _info_imap(tmp: Path) -> Build:
    import numpy as np

    from tests.imap_fixtures import write_imap_l1a

    inputs(tmp)
    p = write_imap_l1a(tmp / "l1a.cdf", np.array([[1, 2, 3, 0], [4, 5, 6, 1], [7, 8, 9, 2]]))
    return ["info", str(p), "--json"], []


def _info_imap_check(tmp: Path, run: CliRun) -> str:
    d = json.loads(run.stdout)
    assert d["kind"] == "IMAP MAG L1A CDF (raw vectors)" and d["records"] == 3, d["kind"]
    assert d["global_attributes"]["Logical_source"].startswith("imap_mag_l1a")
    return "an IMAP MAG L1A CDF named by its Logical_source, 3 records (not 'CDF CDF')"


def _field_json(tmp: Path) -> Build:
    inputs(tmp)
    return ["coil", "field", "selene-samc-a", "--at", "-1e-3,-2,6", "--json"], []


def _field_json_check(tmp: Path, run: CliRun) -> str:
    import numpy as np

    from fluxcal.coils import load_coil_model

    d = json.loads(run.stdout)
    b = load_coil_model("selene-samc-a").field_and_gradient(np.array([-1e-3, -2.0, 6.0]))[0]
    np.testing.assert_allclose(d["B_nT"], b, rtol=1e-12)
    assert d["position_m"] == [-1e-3, -2.0, 6.0]
    return f"--json with negative coordinates: B = {', '.join(f'{x:.4g}' for x in b)} nT, the model's own field"


def _temperature_summary(tmp: Path) -> Build:
    f = inputs(tmp)
    return ["offset", "temperature", str(f["sweep"]), "--out", str(tmp / "sens.json")], [tmp / "sens.json"]


def _pm_pairs(text: str) -> list[tuple[float, float, str, str]]:
    """``(mantissa value, mantissa sigma, value text, sigma text)`` of every ``v ± s`` (fixed or ``(v ± s)eN``)."""
    out = []
    for m in re.finditer(r"\(?(-?\d+(?:\.\d+)?) ± (\d+(?:\.\d+)?)\)?(e[+-]\d+)?", text):
        scale = 10.0 ** int(m.group(3)[1:]) if m.group(3) else 1.0
        out.append((float(m.group(1)) * scale, float(m.group(2)) * scale, m.group(1), m.group(2)))
    return out


def _temperature_summary_check(tmp: Path, run: CliRun) -> str:
    doc = json.loads((tmp / "sens.json").read_text())
    line = next(ln for ln in run.stdout.splitlines() if "relative sensitivity slope" in ln)
    assert "{" not in line, line  # not a Python dict
    pairs = _pm_pairs(line)
    assert len(pairs) == 3
    for (v, s, _vt, st), k in zip(pairs, "xyz", strict=True):
        sig = doc["sensitivity_rel_slope_sigma"][k]
        assert abs(s - sig) <= 0.051 * sig, (s, sig)  # two significant digits of the sigma
        last = 10.0 ** -len(st.split(".")[1]) * (s / float(st))  # the value's last kept digit
        assert abs(v - doc["sensitivity_rel_slope_per_C"][k]) <= 0.51 * last
    return "slopes x, y, z printed as value ± sigma (2 digits of sigma, value to its decimal) = the document's"


def _scalar_summary(tmp: Path) -> Build:
    f = inputs(tmp)
    return ["scalar", "fit", str(f["scalar"]), "--out", str(tmp / "S.json")], [tmp / "S.json"]


def _scalar_summary_check(tmp: Path, run: CliRun) -> str:
    doc = json.loads((tmp / "S.json").read_text())
    n = 0
    for name, value in doc["parameters"].items():
        sig = doc["sigma"].get(name)
        line = next((ln for ln in run.stdout.splitlines() if ln.strip().startswith(f"{name} ")), None)
        if line is None or not sig:
            continue
        ((v, s, vt, st),) = _pm_pairs(line)
        assert abs(s - sig) <= 0.051 * sig and len(st.replace(".", "").lstrip("0")) == 2, (line, sig)
        dec = len(vt.split(".")[1]) if "." in vt else 0
        assert dec == (len(st.split(".")[1]) if "." in st else 0), line
        assert abs(v - value) <= 0.51 * (s / float(st)) * 10.0 ** -dec, (line, value)
        n += 1
    assert n >= 6, run.stdout
    return f"{n} parameters printed at their sigma's precision, each within half a last digit of SCALAR.json"


CASES += [
    Accepted("grammar21-accept-db-alias-import", "store import",
             "store import --db (the deprecated spelling of --store) still imports, with one warning line",
             _db_import, _db_import_check),
    Accepted("grammar21-accept-calibration-show-store", "calibration show",
             "calibration show of a calibration store (the guide: it reads any calibration)", _show_store,
             _show_store_check),
    Accepted("grammar21-accept-info-ground-truth", "info",
             "info of simulate ground's truth.json (it holds offsets but is no OFFSETS.json)", _info_truth,
             _info_truth_check),
    Accepted("grammar21-accept-info-shield-csv", "info",
             "info of the shield readings offset.csv (raw digits, but no L0 telemetry)", _info_shield_csv,
             _info_shield_csv_check),
    Accepted("grammar21-accept-info-imap-l1a", "info", "info of an IMAP MAG L1A CDF", _info_imap, _info_imap_check),
    Accepted("grammar21-accept-coil-field-json-negative", "coil field",
             "coil field --json at negative coordinates (--at -1e-3,-2,6)", _field_json, _field_json_check),
    Accepted("grammar21-accept-temperature-summary-sigma", "offset temperature",
             "offset temperature's summary: slopes with their sigma, at its precision", _temperature_summary,
             _temperature_summary_check),
    Accepted("grammar21-accept-scalar-summary-precision", "scalar fit",
             "scalar fit's summary: every parameter at the precision of its sigma", _scalar_summary,
             _scalar_summary_check),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_grammar_catalogue(case, tmp_path):
    run_case(case, tmp_path)
