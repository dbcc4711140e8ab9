"""Bad-input catalogue, issue 13: bounded documents, representable dates, duplicated columns,
absurd calibration values, degenerate data, damaged stores, all outputs or none, the grammar.
"""

from __future__ import annotations

import json
import os
import sqlite3
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.catalogue._fixtures import inputs
from tests.catalogue.harness import BadInput, run_case

Build = Callable[[Path], tuple[list[str], list[Path]]]

DEEP = 100_000


def _apply(f: dict[str, Path], out: Path, *extra: str) -> list[str]:
    return ["apply", str(f["l0"]), "--ground", str(f["ground"]), "--offsets", str(f["offsets"]), "--alignment",
            str(f["alignment"]), "--out", str(out), *extra]


# --------------------------------------------------------------------------- documents: nesting, size, huge ints
def _json_doc_case(kind: str, command: str) -> Build:
    """Replace one JSON input by a hostile document and run ``command`` on it."""
    def build(tmp: Path):
        f = inputs(tmp)
        target = f["ground"] if command in ("offset fit --ground", "scalar fit --prior", "info",
                                             "store import") else f[{"apply --ground": "ground",
                                                                      "apply --offsets": "offsets",
                                                                      "apply --alignment": "alignment",
                                                                      "offset inflight --previous": "offsets"}
                                                                     .get(command, "ground")]
        if kind == "deep":
            target.write_text("[" * DEEP + "]" * DEEP)
        elif kind == "deep-object":
            target.write_text('{"a":' * DEEP + "1" + "}" * DEEP)
        elif kind == "huge":
            with open(target, "r+b") as fh:
                fh.truncate(65 * 1024 * 1024)  # sparse: costs no disk
        elif kind == "bigint":  # a 401-digit integer where a calibration number belongs (OverflowError before)
            d = json.loads(target.read_text())
            if target == f["offsets"]:
                d["ranges"]["0"]["offset_nT"]["x"] = 10 ** 400
            elif target == f["alignment"]:
                d["beta_deg"] = 10 ** 400
            else:
                d["ranges"]["0"]["sensitivity_nT_per_digit"]["x"] = 10 ** 400
            target.write_text(json.dumps(d))
        out = tmp / "out.json"
        argv = {
            "offset fit --ground": ["offset", "fit", str(f["shield"]), "--ground", str(target), "--out", str(out)],
            "scalar fit --prior": ["scalar", "fit", str(f["scalar"]), "--prior", str(target), "--out", str(out)],
            "info": ["info", str(target)],
            "store import": ["store", "import", "--db", str(tmp / "n.sqlite"), "--ground", str(target), "--offsets",
                             str(f["offsets"])],
            "offset inflight --previous": ["offset", "inflight", str(f["solarwind"]), "--previous", str(target),
                                           "--out", str(out)],
        }.get(command)
        if argv is None:
            out = tmp / "l1.cdf"
            argv = _apply(f, out)
        return argv, [out, tmp / "n.sqlite"]
    return build


_JSON_KINDS = {
    "deep": ("a JSON document nested 100000 arrays deep (RecursionError before)", ("nested",)),
    "deep-object": ("a JSON document nested 100000 objects deep", ("nested",)),
    "huge": ("a 65 MiB JSON document (sparse file): refused by size before reading", ("MiB",)),
    "bigint": ("a 401-digit integer as a calibration value (OverflowError before)", ("key",)),
}
_JSON_COMMANDS = ("apply --ground", "apply --offsets", "apply --alignment", "offset fit --ground",
                  "scalar fit --prior", "store import", "info", "offset inflight --previous")


def _toml_case(kind: str, which: str) -> Build:
    def build(tmp: Path):
        f = inputs(tmp)
        target = {"ground fit": f["campaign"], "offset fit": f["shield"], "offset temperature": f["sweep"],
                  "coil fit": f["map"], "coil field": f["model"], "profile": tmp / "profile.toml"}[which]
        if kind == "deep":
            target.write_text("a = " + "[" * DEEP + "]" * DEEP + "\n")
        elif kind == "deep-table":
            target.write_text("a = " + "{b = " * 2000 + "1" + "}" * 2000 + "\n")
        elif kind == "huge":
            target.write_text("")
            with open(target, "r+b") as fh:
                fh.truncate(65 * 1024 * 1024)
        out = tmp / "o.json"
        argv = {"ground fit": ["ground", "fit", str(target), "--out", str(out)],
                "offset fit": ["offset", "fit", str(target), "--out", str(out)],
                "offset temperature": ["offset", "temperature", str(target), "--out", str(out)],
                "coil fit": ["coil", "fit", str(target), "--degree", "2", "--out", str(tmp / "m.toml")],
                "coil field": ["coil", "field", str(target), "--at", "1,0,0"],
                "profile": ["ground", "fit", str(f["campaign"]), "--instrument", str(target), "--out", str(out)]}[which]
        if which == "profile":
            argv = ["inflight", "budget", "--instrument", str(target)]
        return argv, [out, tmp / "m.toml"]
    return build


_TOML_KINDS = {
    "deep": ("a TOML document nested 100000 arrays deep", ("nested",)),
    "deep-table": ("a TOML document of 2000 nested inline tables", ("nested",)),
    "huge": ("a 65 MiB TOML document (sparse file): refused by size", ("MiB",)),
}


def _document_cases() -> list[BadInput]:
    cases = []
    for command in _JSON_COMMANDS:
        slug = command.replace(" ", "-").replace("--", "")
        for kind, (desc, expect) in _JSON_KINDS.items():
            if kind == "bigint" and command in ("info", "scalar fit --prior"):
                continue  # info describes any document; a prior is not a calibration of the contract
            cases.append(BadInput(f"{slug}-json-{kind}", command.split(" --")[0], f"{desc} ({command})",
                                  _json_doc_case(kind, command), expect))
    for which in ("ground fit", "offset fit", "offset temperature", "coil fit", "coil field", "profile"):
        slug = which.replace(" ", "-")
        for kind, (desc, expect) in _TOML_KINDS.items():
            cmd = "inflight budget" if which == "profile" else which
            what = "--instrument PROFILE.toml" if which == "profile" else "its TOML input"
            cases.append(BadInput(f"{slug}-toml-{kind}", cmd, f"{desc} ({what})", _toml_case(kind, which), expect))
    return cases


# --------------------------------------------------------------------------- dates
def _dates(kind: str) -> Build:
    def build(tmp: Path):
        f = inputs(tmp)
        db = tmp / "n.sqlite"
        if kind == "valid-from-3000":
            return (["store", "import", "--db", str(db), "--ground", str(f["ground"]), "--offsets", str(f["offsets"]),
                     "--valid-from", "3000-01-01T00:00:00Z"], [db])
        if kind == "valid-to-2300":
            return (["store", "import", "--db", str(db), "--ground", str(f["ground"]), "--offsets", str(f["offsets"]),
                     "--valid-from", "2008-01-01T00:00:00Z", "--valid-to", "2300-01-01T00:00:00Z"], [db])
        if kind == "valid-from-1500":
            return (["store", "import", "--db", str(db), "--ground", str(f["ground"]), "--offsets", str(f["offsets"]),
                     "--valid-from", "1500-01-01T00:00:00Z"], [db])
        if kind == "offsets-valid-from-3000":
            d = json.loads(f["offsets"].read_text())
            d["valid_from"] = "3000-01-01T00:00:00Z"
            f["offsets"].write_text(json.dumps(d))
            return (["store", "import", "--db", str(db), "--ground", str(f["ground"]), "--offsets", str(f["offsets"])],
                    [db])
        if kind in ("start-2300", "start-1600", "start-2261-end"):
            start = {"start-2300": "2300-01-01T00:00:00Z", "start-1600": "1600-01-01T00:00:00Z",
                     "start-2261-end": "2262-04-11T23:00:00Z"}[kind]
            out = tmp / "l0x.csv"
            (tmp / "c").mkdir()
            return (["simulate", "telemetry", "--samples", "100", "--start", start, "--out", str(out),
                     "--calibration-dir", str(tmp / "c")], [out])
        if kind == "l0-time-2300":
            text = f["l0"].read_text().splitlines()
            head, rows = text[0], text[1:]
            rows[5] = "2300" + rows[5][4:]
            f["l0"].write_text("\n".join([head, *rows]) + "\n")
            return _apply(f, tmp / "l1.cdf"), [tmp / "l1.cdf"]
        if kind == "solarwind-time-2500":
            text = f["solarwind"].read_text().splitlines()
            text[3] = "2500" + text[3][4:]
            f["solarwind"].write_text("\n".join(text) + "\n")
            return ["offset", "inflight", str(f["solarwind"]), "--out", str(tmp / "o.json")], [tmp / "o.json"]
        raise ValueError(kind)
    return build


_DATES = {
    "valid-from-3000": ("store import", "--valid-from in year 3000 (beyond datetime64[ns]; wrapped to 1830 before)",
                        ("--valid-from", "1678")),
    "valid-to-2300": ("store import", "--valid-to in year 2300", ("--valid-to", "1678")),
    "valid-from-1500": ("store import", "--valid-from in year 1500 (before datetime64[ns])", ("--valid-from",)),
    "offsets-valid-from-3000": ("store import", "OFFSETS.json valid_from in year 3000", ("3000",)),
    "start-2300": ("simulate telemetry", "--start in year 2300 (wrote 1715 before)", ("--start",)),
    "start-1600": ("simulate telemetry", "--start in year 1600", ("--start",)),
    "start-2261-end": ("simulate telemetry", "--start at the very end of the span (2262-04-11)", ("--start",)),
    "l0-time-2300": ("apply", "an L0 CSV time in year 2300", ("l0.csv", "line 7", "time")),
    "solarwind-time-2500": ("offset inflight", "a solar-wind CSV time in year 2500", ("solarwind.csv",)),
}


# --------------------------------------------------------------------------- duplicated columns
def _duplicate(which: str) -> Build:
    def build(tmp: Path):
        f = inputs(tmp)
        target = f[which]
        lines = target.read_text().splitlines()
        cols = lines[0].split(",")
        dup = {"l0": "mx", "events": "bx", "solarwind": "bx", "scalar": "f", "map_csv": cols[-1],
               "ground_csv": cols[-1], "shield_csv": cols[-1], "sweep_csv": cols[-1]}[which]
        j = [c.strip() for c in cols].index(dup)
        new = [f"{ln},{ln.split(',')[j]}" if i else f"{ln},{dup}" for i, ln in enumerate(lines)]
        target.write_text("\n".join(new) + "\n")
        out = tmp / "o.json"
        argv = {"l0": _apply(f, tmp / "l1.cdf"),
                "events": ["inflight", "fit", str(f["events"]), "--out", str(out)],
                "solarwind": ["offset", "inflight", str(f["solarwind"]), "--out", str(out)],
                "scalar": ["scalar", "fit", str(f["scalar"]), "--out", str(out)],
                "map_csv": ["coil", "fit", str(f["map"]), "--degree", "2", "--out", str(tmp / "m.toml")],
                "ground_csv": ["ground", "fit", str(f["campaign"]), "--out", str(out)],
                "shield_csv": ["offset", "fit", str(f["shield"]), "--out", str(out)],
                "sweep_csv": ["offset", "temperature", str(f["sweep"]), "--out", str(out)]}[which]
        return argv, [out, tmp / "l1.cdf", tmp / "m.toml"]
    return build


_DUPS = {"l0": "apply", "events": "inflight fit", "solarwind": "offset inflight", "scalar": "scalar fit",
         "map_csv": "coil fit", "ground_csv": "ground fit", "shield_csv": "offset fit",
         "sweep_csv": "offset temperature"}


# --------------------------------------------------------------------------- absurd calibration values
def _absurd(kind: str) -> Build:
    def build(tmp: Path):
        f = inputs(tmp)
        if kind.startswith("offset"):
            d = json.loads(f["offsets"].read_text())
            d["ranges"]["0"]["offset_nT"]["x"] = {"offset-1e300": 1e300, "offset-1e7": 1e7}[kind]
            f["offsets"].write_text(json.dumps(d))
        elif kind.startswith("sens"):
            d = json.loads(f["ground"].read_text())
            v = {"sens-1e300": 1e300, "sens-1e-320": 1e-320, "sens-negative": -0.0023, "sens-zero": 0.0}[kind]
            for rng in d["ranges"].values():
                for key in ("sensitivity_nT_per_digit", "sensitivity_at_average_angles_nT_per_digit"):
                    if isinstance(rng.get(key), dict):
                        rng[key]["x"] = v
            f["ground"].write_text(json.dumps(d))
        elif kind.startswith("angle"):
            d = json.loads(f["ground"].read_text())
            d["average"]["sensor_angles_deg"]["phi_x"] = {"angle-1e308": 1e308, "angle-45": 45.0}[kind]
            f["ground"].write_text(json.dumps(d))
        elif kind.startswith("align"):
            d = json.loads(f["alignment"].read_text())
            d["beta_deg"] = 1e308
            f["alignment"].write_text(json.dumps(d))
        out = tmp / "l1.cdf"
        return _apply(f, out), [out]
    return build


_ABSURD = {
    "offset-1e300": "OFFSETS.json offset of 1e300 nT",
    "offset-1e7": "OFFSETS.json offset of 1e7 nT (beyond any range's dynamic range)",
    "sens-1e300": "RESULT.json sensitivity of 1e300 nT/digit",
    "sens-1e-320": "RESULT.json sensitivity of 1e-320 nT/digit (subnormal)",
    "sens-negative": "RESULT.json negative sensitivity",
    "sens-zero": "RESULT.json zero sensitivity",
    "angle-1e308": "RESULT.json sensor angle of 1e308 degrees",
    "angle-45": "RESULT.json sensor non-orthogonality of 45 degrees",
    "align-1e308": "ALIGNMENT.json deviation of 1e308 degrees",
}


def _absurd_other(kind: str) -> Build:
    def build(tmp: Path):
        f = inputs(tmp)
        out = tmp / "o.json"
        if kind == "inflight-ground-angle":
            d = json.loads(f["ground"].read_text())
            d["average"]["sensor_angles_deg"]["theta_y"] = 1e308
            f["ground"].write_text(json.dumps(d))
            return (["offset", "inflight", str(f["solarwind"]), "--frame", "sensor", "--ground", str(f["ground"]),
                     "--out", str(out)], [out])
        if kind == "inflight-previous-offset":
            d = json.loads(f["offsets"].read_text())
            d["ranges"]["0"]["offset_nT"]["z"] = -1e300
            f["offsets"].write_text(json.dumps(d))
            return (["offset", "inflight", str(f["solarwind"]), "--previous", str(f["offsets"]), "--out", str(out)],
                    [out])
        if kind == "store-import-sensitivity":
            d = json.loads(f["ground"].read_text())
            d["ranges"]["1"]["sensitivity_nT_per_digit"]["y"] = 1e-320
            f["ground"].write_text(json.dumps(d))
            db = tmp / "n.sqlite"
            return (["store", "import", "--db", str(db), "--ground", str(f["ground"]), "--offsets", str(f["offsets"])],
                    [db])
        if kind == "offset-fit-ground-angle":
            d = json.loads(f["ground"].read_text())
            d["average"]["sensor_angles_deg"]["phi_z"] = -90.0
            f["ground"].write_text(json.dumps(d))
            return ["offset", "fit", str(f["shield"]), "--ground", str(f["ground"]), "--out", str(out)], [out]
        raise ValueError(kind)
    return build


_ABSURD_OTHER = {
    "inflight-ground-angle": ("offset inflight", "--ground RESULT.json with a sensor angle of 1e308 degrees",
                              ("RESULT.json", "theta_y")),
    "inflight-previous-offset": ("offset inflight", "--previous OFFSETS.json with an offset of -1e300 nT",
                                 ("OFFSETS.json", "offset_nT")),
    "store-import-sensitivity": ("store import", "RESULT.json with a subnormal sensitivity (1e-320 nT/digit)",
                                 ("RESULT.json", "sensitivity")),
    "offset-fit-ground-angle": ("offset fit", "--ground RESULT.json with a 90-degree non-orthogonality",
                                ("RESULT.json", "sensor_angles_deg", "10 degrees")),
}


# --------------------------------------------------------------------------- degenerate data, stores, scheduler
def _degenerate(kind: str) -> Build:
    def build(tmp: Path):
        f = inputs(tmp)
        out = tmp / "o.json"
        if kind == "events-zero":
            lines = f["events"].read_text().splitlines()
            cols = lines[0].split(",")
            idx = [cols.index(c) for c in ("bx", "by", "bz", "current_A")]
            rows = []
            for ln in lines[1:]:
                v = ln.split(",")
                for j in idx:
                    v[j] = "0"
                rows.append(",".join(v))
            f["events"].write_text("\n".join([lines[0], *rows]) + "\n")
            return ["inflight", "fit", str(f["events"]), "--out", str(out)], [out]
        if kind == "ground-zero":
            target = f["ground_csv"]
            lines = target.read_text().splitlines()
            cols = lines[0].split(",")
            rows = []
            for ln in lines[1:]:
                v = ln.split(",")
                for c in ("mx", "my", "mz"):
                    v[cols.index(c)] = "0"
                rows.append(",".join(v))
            target.write_text("\n".join([lines[0], *rows]) + "\n")
            return ["ground", "fit", str(f["campaign"]), "--out", str(out)], [out]
        if kind == "solarwind-constant":
            lines = f["solarwind"].read_text().splitlines()
            cols = lines[0].split(",")
            rows = []
            for ln in lines[1:]:
                v = ln.split(",")
                for c, val in (("bx", "3"), ("by", "1"), ("bz", "2")):
                    v[cols.index(c)] = val
                rows.append(",".join(v))
            f["solarwind"].write_text("\n".join([lines[0], *rows]) + "\n")
            return ["offset", "inflight", str(f["solarwind"]), "--out", str(out)], [out]
        if kind == "scalar-constant":
            lines = f["scalar"].read_text().splitlines()
            cols = lines[0].split(",")
            rows = []
            for ln in lines[1:]:
                v = ln.split(",")
                for c, val in (("bx", "30000"), ("by", "1000"), ("bz", "2000"), ("f", "30050")):
                    v[cols.index(c)] = val
                rows.append(",".join(v))
            f["scalar"].write_text("\n".join([lines[0], *rows]) + "\n")
            return ["scalar", "fit", str(f["scalar"]), "--out", str(out)], [out]
        if kind == "store-garbage":
            f["db"].write_bytes(b"SQLite format 3\x00" + os.urandom(2000))
            return ["apply", str(f["l0"]), "--store", str(f["db"]), "--out", str(tmp / "l1.cdf")], [tmp / "l1.cdf"]
        if kind == "store-truncated":
            data = f["db"].read_bytes()
            f["db"].write_bytes(data[: len(data) // 3])
            return ["store", "show", "1", "--db", str(f["db"])], []
        if kind == "store-foreign":
            f["db"].unlink()
            con = sqlite3.connect(f["db"])
            con.execute("CREATE TABLE t (x)")
            con.commit()
            con.close()
            return ["store", "list", "--db", str(f["db"])], []
        if kind == "store-export-garbage":
            f["db"].write_bytes(os.urandom(4096))
            return ["store", "export", "1", "--db", str(f["db"]), "--out", str(tmp / "exp")], [tmp / "exp"]
        if kind == "bad-scheduler":
            d = tmp / "l0dir"
            d.mkdir()
            os.replace(f["l0"], d / "a.csv")
            return (["apply", str(d), "--ground", str(f["ground"]), "--offsets", str(f["offsets"]), "--out",
                     str(tmp / "l1"), "--scheduler", "not a scheduler address"], [tmp / "l1"])
        raise ValueError(kind)
    return build


_DEGENERATE = {
    "events-zero": ("inflight fit", "SAM-C events whose readings and currents are all zero (LinAlgError before)",
                    ("events.csv",)),
    "ground-zero": ("ground fit", "a ground campaign whose digits are all zero (LinAlgError before)",
                    ("alignment.csv",)),
    "solarwind-constant": ("offset inflight", "a constant field (no rotation: offsets undetermined)",
                           ("solarwind.csv",)),
    "store-garbage": ("apply", "--store a damaged SQLite file (valid header, garbage pages)", ("cal.sqlite",)),
    "store-truncated": ("store show", "--db a store cut to a third of its size", ("cal.sqlite",)),
    "store-foreign": ("store list", "--db an SQLite database that is not a fluxcal store", ("cal.sqlite",)),
    "store-export-garbage": ("store export", "--db random bytes", ("cal.sqlite",)),
    "bad-scheduler": ("apply", "--scheduler that is not an address", ("--scheduler",)),
}


def _locked(tmp: Path):
    f = inputs(tmp)
    con = sqlite3.connect(f["db"], timeout=0.1, isolation_level=None, check_same_thread=False)
    con.execute("BEGIN EXCLUSIVE")
    _LOCKS.append(con)
    return (["store", "import", "--db", str(f["db"]), "--ground", str(f["ground"]), "--offsets", str(f["offsets"]),
             "--name", "locked"], [])


_LOCKS: list[sqlite3.Connection] = []


# --------------------------------------------------------------------------- all outputs or none
def _together(kind: str) -> Build:
    def build(tmp: Path):
        f = inputs(tmp)
        if kind == "telemetry-beside":
            out = tmp / "l0new.csv"
            return ["simulate", "telemetry", "--samples", "100", "--out", str(out)], [out]
        if kind == "samc-truth-exists":
            out = tmp / "ev9.csv"
            (tmp / "ev9-truth.json").write_text("{}\n")
            return ["simulate", "samc", "--events", "2", "--out", str(out)], [out]
        if kind == "solarwind-truth-is-out":
            out = tmp / "sw9.csv"
            return ["simulate", "solarwind", "--duration-s", "600", "--out", str(out), "--truth", str(out)], [out]
        if kind == "scalar-truth-is-out":
            out = tmp / "sc9.csv"
            return ["simulate", "scalar", "--samples", "100", "--out", str(out), "--truth", str(out)], [out]
        if kind == "coil-summary-is-out":
            out = tmp / "m9.toml"
            return ["coil", "fit", str(f["map"]), "--degree", "2", "--out", str(out), "--summary", str(out)], [out]
        if kind == "folder-two-to-one":
            d = tmp / "l0dir"
            d.mkdir()
            os.replace(f["l0"], d / "day.csv")
            from fluxcal.simulate.telemetry import simulate_telemetry, write_l0_cdf

            write_l0_cdf(d / "day.cdf", simulate_telemetry(64, seed=1))
            return (["apply", str(d), "--ground", str(f["ground"]), "--offsets", str(f["offsets"]), "--out",
                     str(tmp / "l1")], [tmp / "l1"])
        if kind == "export-exists":
            exp = tmp / "exp"
            exp.mkdir()
            (exp / "OFFSETS.json").write_text("{}\n")
            return ["store", "export", "1", "--db", str(f["db"]), "--out", str(exp)], [exp / "RESULT.json"]
        if kind == "sim-ground-exists":
            return ["simulate", "ground", "--out", str(f["campaign"].parent), "--samples-per-level", "4"], []
        if kind == "sim-shield-exists":
            return ["simulate", "shield", "--out", str(f["shield"].parent), "--samples", "2"], []
        if kind == "sim-coilmap-exists":
            return ["simulate", "coilmap", "--out", str(f["map"].parent)], []
        if kind == "sim-sensitivity-exists":
            return ["simulate", "sensitivity", "--out", str(f["sweep"].parent), "--samples", "4"], []
        if kind == "demo-out-file":
            return ["demo", "--out", str(f["ground"]), "--quick"], []
        if kind == "demo-out-foreign":
            return ["demo", "--out", str(f["campaign"].parent), "--quick"], []
        if kind == "report-out-file":
            return ["report", "--out", str(f["offsets"]), "--ground", str(f["ground"])], []
        raise ValueError(kind)
    return build


_TOGETHER = {
    "telemetry-beside": ("simulate telemetry", "RESULT/OFFSETS/ALIGNMENT.json already beside --out: nothing written "
                                               "(not even the L0)", ("RESULT.json", "--overwrite")),
    "samc-truth-exists": ("simulate samc", "the default truth file beside --out exists: no EVENTS.csv either",
                          ("ev9-truth.json",)),
    "solarwind-truth-is-out": ("simulate solarwind", "--truth naming the same file as --out", ("sw9.csv",)),
    "scalar-truth-is-out": ("simulate scalar", "--truth naming the same file as --out", ("sc9.csv",)),
    "coil-summary-is-out": ("coil fit", "--summary naming the same file as --out", ("m9.toml",)),
    "folder-two-to-one": ("apply", "an L0 folder holding day.csv and day.cdf (two inputs, one output name)",
                          ("day",)),
    "export-exists": ("store export", "a folder that already holds OFFSETS.json: no file exported",
                      ("OFFSETS.json", "--overwrite")),
    "sim-ground-exists": ("simulate ground", "a folder holding a campaign: nothing replaced", ("--overwrite",)),
    "sim-shield-exists": ("simulate shield", "a folder holding a shield campaign: nothing replaced",
                          ("--overwrite",)),
    "sim-coilmap-exists": ("simulate coilmap", "a folder holding a map: nothing replaced", ("--overwrite",)),
    "sim-sensitivity-exists": ("simulate sensitivity", "a folder holding a sweep: nothing replaced",
                               ("--overwrite",)),
    "demo-out-file": ("demo", "--out naming an existing file (internal error before)", ("--out", "file")),
    "demo-out-foreign": ("demo", "--out a folder of other files that is not a demo output", ("--overwrite",)),
    "report-out-file": ("report", "--out naming an existing file", ("--out",)),
}


# --------------------------------------------------------------------------- grammar
def _grammar(kind: str) -> Build:
    def build(tmp: Path):
        f = inputs(tmp)
        if kind == "at-two-negative":
            return ["coil", "field", "selene-samc-a", "--at", "-1.5,0"], []
        if kind == "at-huge":
            return ["coil", "field", "selene-samc-a", "--at", "1e300,0,0"], []
        if kind == "at-neg-inf":
            return ["coil", "field", "selene-samc-a", "--at", "-inf,0,0"], []
        if kind == "attitude-neg-nan":
            return ["inflight", "budget", "--attitude", "-nan,0,0"], []
        if kind == "offset-neg-short":
            out = tmp / "s.csv"
            return ["simulate", "solarwind", "--offset", "-0.8,-0.5", "--out", str(out)], [out]
        if kind == "current-huge":
            return ["coil", "field", "selene-samc-a", "--at", "1,0,0", "--current", "-1e300"], []
        if kind == "unknown-abbrev":
            return ["ground", "fit", str(f["campaign"]), "--ou", str(tmp / "x.json")], [tmp / "x.json"]
        raise ValueError(kind)
    return build


_GRAMMAR = {
    "at-two-negative": ("coil field", "--at -1.5,0 (a negative value is a value, but two numbers are not a point)",
                        ("--at",)),
    "at-huge": ("coil field", "--at 1e300,0,0 (printed NaN before)", ("--at",)),
    "at-neg-inf": ("coil field", "--at -inf,0,0", ("--at", "finite")),
    "attitude-neg-nan": ("inflight budget", "--attitude -nan,0,0", ("--attitude",)),
    "offset-neg-short": ("simulate solarwind", "--offset -0.8,-0.5 (two numbers)", ("--offset",)),
    "current-huge": ("coil field", "--current -1e300", ("--current",)),
    "unknown-abbrev": ("ground fit", "an abbreviated option (--ou): abbreviations are not accepted", ("--ou",)),
}


CASES = [
    *_document_cases(),
    *[BadInput(f"date-{k}", c, d, _dates(k), e) for k, (c, d, e) in _DATES.items()],
    *[BadInput(f"duplicate-column-{k}", c, f"a duplicated column in the {k.replace('_csv', '')} CSV",
               _duplicate(k), ("twice",)) for k, c in _DUPS.items()],
    *[BadInput(f"absurd-{k}", "apply", d, _absurd(k), ()) for k, d in _ABSURD.items()],
    *[BadInput(f"absurd-{k}", c, d, _absurd_other(k), e) for k, (c, d, e) in _ABSURD_OTHER.items()],
    *[BadInput(f"degenerate-{k}", c, d, _degenerate(k), e) for k, (c, d, e) in _DEGENERATE.items()],
    BadInput("store-locked", "store import", "a store another process holds locked (BEGIN EXCLUSIVE)", _locked,
             ("cal.sqlite", "locked")),
    *[BadInput(f"together-{k}", c, d, _together(k), e) for k, (c, d, e) in _TOGETHER.items()],
    *[BadInput(f"grammar-{k}", c, d, _grammar(k), e) for k, (c, d, e) in _GRAMMAR.items()],
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_limits_case(case, tmp_path):
    try:
        run_case(case, tmp_path)
    finally:
        while _LOCKS:
            _LOCKS.pop().close()
