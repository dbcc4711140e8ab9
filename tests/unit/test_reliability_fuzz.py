"""Fuzz of every reader (issue 8): random bytes and mutated valid files raise only FluxcalError.

For each reader a valid input is written once; every Hypothesis example then replaces one of
its files by random bytes or by a mutation of the valid text (a column deleted, a value turned
into text/NaN/inf/huge, a truncation at a random byte, a flipped byte) and calls the reader.
Success or :class:`fluxcal.errors.FluxcalError` are the only allowed outcomes.  The suite's
Hypothesis profile is derandomized, so the run is deterministic; ``max_examples`` is modest.
"""

from __future__ import annotations

import os
import shutil
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fluxcal.errors import FluxcalError

#: Examples per reader; raise it for a deeper (still deterministic) run: FLUXCAL_FUZZ_EXAMPLES=2000.
EXAMPLES = int(os.environ.get("FLUXCAL_FUZZ_EXAMPLES", "30"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                            HealthCheck.too_slow])

BAD_VALUES = ["nan", "NaN", "inf", "-inf", "abc", "", "1e400", "-1e400", "99999999999999999999", "1e20", "-0",
              "0x10", "1_000", " ", '"', "\x00", "é", "2008-13-45T99:00:00Z", "true", "null", "[]", "{}"]


# --------------------------------------------------------------------------- mutations


def _delete_column(text: str, k: int) -> str:
    lines = text.splitlines()
    if not lines:
        return text
    n = len(lines[0].split(","))
    j = k % n
    return "\n".join(",".join(c for i, c in enumerate(ln.split(",")) if i != j) for ln in lines) + "\n"


def _replace_field(text: str, k: int, value: str) -> str:
    lines = text.splitlines()
    if len(lines) < 2:
        return text
    r = 1 + k % (len(lines) - 1)
    cells = lines[r].split(",")
    cells[(k // 7) % len(cells)] = value
    lines[r] = ",".join(cells)
    return "\n".join(lines) + "\n"


def _replace_token(text: str, k: int, value: str) -> str:
    """Replace the k-th number (TOML/JSON) by ``value``."""
    import re

    nums = list(re.finditer(r"-?\d+(\.\d+)?([eE][-+]?\d+)?", text))
    if not nums:
        return text
    m = nums[k % len(nums)]
    return text[: m.start()] + value + text[m.end():]


def _delete_line(text: str, k: int) -> str:
    lines = text.splitlines()
    if not lines:
        return text
    del lines[k % len(lines)]
    return "\n".join(lines) + "\n"


def _on_text(fn: Callable[..., str]) -> Callable[..., Callable[[bytes], bytes]]:
    """Lift a text mutation to bytes (undecodable bytes survive via surrogateescape)."""
    def lift(*args: object) -> Callable[[bytes], bytes]:
        return lambda b: fn(b.decode(errors="surrogateescape"), *args).encode(errors="surrogateescape")
    return lift


def _truncate(i: int) -> Callable[[bytes], bytes]:
    return lambda b: b[: i % (len(b) + 1)]


def _flip(i: int, x: int) -> Callable[[bytes], bytes]:
    return lambda b: b if not b else b[: i % len(b)] + bytes([x]) + b[i % len(b) + 1:]


def mutations(table: bool) -> st.SearchStrategy[Callable[[bytes], bytes]]:
    """Strategies of functions valid-bytes -> mutated bytes."""
    k = st.integers(0, 10_000)
    val = st.sampled_from(BAD_VALUES)
    ops = [st.builds(_on_text(_replace_token), k, val), st.builds(_on_text(_delete_line), k),
           st.builds(lambda data: lambda b: data, st.binary(max_size=300)),
           st.builds(_truncate, k), st.builds(_flip, k, st.integers(0, 255))]
    if table:
        ops += [st.builds(_on_text(_delete_column), k), st.builds(_on_text(_replace_field), k, val)]
    return st.one_of(*ops)


def _call(reader: Callable[[], object]) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            reader()
        except FluxcalError:
            pass


# --------------------------------------------------------------------------- valid inputs


def _ground(d: Path) -> Path:
    from tests.catalogue import test_ground as tg

    argv, _ = tg._write(d)
    return Path(argv[2])


def _shield(d: Path) -> Path:
    from tests.catalogue import test_offsets as to

    argv, _ = to._write(d)
    return Path(argv[2])


def _sweep(d: Path) -> Path:
    from tests.catalogue import test_offsets as to

    argv, _ = to._sweep(d)
    return Path(argv[2])


def _events(d: Path) -> Path:
    from tests.catalogue import test_inflight as ti

    return ti._events(d)


def _natural_csv(d: Path) -> Path:
    from tests.catalogue import test_natural as tn

    return tn._write(d, "sc.csv", "time,bx,by,bz,f", tn._sc_rows(60))


def _natural_cdf(d: Path) -> Path:
    import cdflib

    p = d / "l1.cdf"
    n = 80
    rng = np.random.default_rng(4)
    w = cdflib.cdfwrite.CDF(str(p), cdf_spec={"Majority": "Row_major", "Compressed": False})
    try:
        ep = cdflib.cdfepoch.compute_tt2000([2008, 1, 1, 0, 0, 0, 0, 0, 0]) + np.arange(n, dtype=np.int64) * 10 ** 9
        w.write_var({"Variable": "Epoch", "Data_Type": w.CDF_TIME_TT2000, "Num_Elements": 1, "Rec_Vary": True,
                     "Dim_Sizes": []}, {"FIELDNAM": "Epoch"}, ep)
        w.write_var({"Variable": "B_sensor", "Data_Type": w.CDF_DOUBLE, "Num_Elements": 1, "Rec_Vary": True,
                     "Dim_Sizes": [3]}, {"DEPEND_0": "Epoch"}, 5.0 + rng.normal(size=(n, 3)))
    finally:
        w.close()
    return p


def _l0_cdf(d: Path) -> Path:
    from fluxcal.simulate.telemetry import simulate_telemetry, write_l0_cdf

    return write_l0_cdf(d / "l0.cdf", simulate_telemetry(64, seed=2))


def _l0_csv(d: Path) -> Path:
    from tests.strategies_pipeline import good_rows, write_l0_csv_rows

    return write_l0_csv_rows(d / "l0.csv", good_rows(20))


def _calibration(d: Path) -> Path:
    from tests.strategies_pipeline import write_fixtures

    write_fixtures(d)
    return d / "RESULT.json"


def _coil_model(d: Path) -> Path:
    from tests.catalogue.test_coils import GOOD_MODEL

    p = d / "model.toml"
    p.write_text(GOOD_MODEL)
    return p


def _coil_map(d: Path) -> Path:
    from tests.catalogue.test_coils import MAP_TOML, _map_rows

    (d / "map.csv").write_text("magnetometer,turntable_deg,current_A,bx,by,bz\n" + "\n".join(_map_rows()) + "\n")
    p = d / "map.toml"
    p.write_text(MAP_TOML)
    return p


def _read_ground(p: Path) -> object:
    from fluxcal.ground.campaign import load_campaign

    return load_campaign(p)


def _read_shield(p: Path) -> object:
    from fluxcal.offsets.campaign import read_shield_campaign

    return read_shield_campaign(p)


def _read_sweep(p: Path) -> object:
    from fluxcal.offsets.campaign import read_sweep_campaign

    return read_sweep_campaign(p)


def _read_events(p: Path) -> object:
    from fluxcal.inflight.api import events_from_columns
    from fluxcal.inflight.events import read_events

    return events_from_columns(read_events(p), source=str(p))


def _read_natural(p: Path) -> object:
    from fluxcal.natural._data import read_natural

    return read_natural(p, need_scalar=p.suffix == ".csv")


def _read_natural_cdf(p: Path) -> object:
    from fluxcal.natural._data import read_natural

    return read_natural(p)


def _read_l0(p: Path) -> object:
    from fluxcal.pipeline.readers import iter_l0

    return [c.time_ns.size for c in iter_l0(p, chunk_size=16)]


def _read_pipeline_calibration(p: Path) -> object:
    from fluxcal.pipeline import load_calibration

    return load_calibration(p.parent / "RESULT.json", p.parent / "OFFSETS.json", p.parent / "ALIGNMENT.json")


def _read_offsets_calibration(p: Path) -> object:
    from fluxcal.calibration.documents import GroundDocument
    from fluxcal.offsets.campaign import load_sensitivities
    from fluxcal.profile import load_profile

    return load_sensitivities(load_profile("selene-lmag"), GroundDocument.from_json(p.parent / "RESULT.json"),
                              [0, 1, 2, 3])


def _read_coil_model(p: Path) -> object:
    from fluxcal.coils.model import CoilModel

    m = CoilModel.from_toml(p)
    return m.field(np.array([[1.0, 0.5, 0.2]]), current=1.0)


def _read_coil_map(p: Path) -> object:
    from fluxcal.coils.turntable import CoilMap

    return CoilMap.from_toml(p.parent / "map.toml")


#: (id, make valid input -> main path, file to mutate relative to the folder, reader, is a table)
TARGETS = [
    ("ground-csv", _ground, "alignment.csv", _read_ground, True),
    ("ground-toml", _ground, "CAMPAIGN.toml", _read_ground, False),
    ("shield-csv", _shield, "offset.csv", _read_shield, True),
    ("shield-toml", _shield, "CAMPAIGN.toml", _read_shield, False),
    ("sweep-csv", _sweep, "sw/sweep.csv", _read_sweep, True),
    ("sweep-toml", _sweep, "sw/sweep.toml", _read_sweep, False),
    ("events-csv", _events, "EVENTS.csv", _read_events, True),
    ("natural-csv", _natural_csv, "sc.csv", _read_natural, True),
    ("natural-cdf", _natural_cdf, "l1.cdf", _read_natural_cdf, False),
    ("l0-csv", _l0_csv, "l0.csv", _read_l0, True),
    ("l0-cdf", _l0_cdf, "l0.cdf", _read_l0, False),
    ("calibration-result-json", _calibration, "RESULT.json", _read_pipeline_calibration, False),
    ("calibration-offsets-json", _calibration, "OFFSETS.json", _read_pipeline_calibration, False),
    ("calibration-alignment-json", _calibration, "ALIGNMENT.json", _read_pipeline_calibration, False),
    ("ground-result-for-offsets", _calibration, "RESULT.json", _read_offsets_calibration, False),
    ("coil-model-toml", _coil_model, "model.toml", _read_coil_model, False),
    ("coil-map-csv", _coil_map, "map.csv", _read_coil_map, True),
    ("coil-map-toml", _coil_map, "map.toml", _read_coil_map, False),
]


@pytest.fixture(scope="module")
def valid_inputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One folder of valid inputs per target, written once."""
    out = {}
    for tid, make, _, _, _ in TARGETS:
        d = tmp_path_factory.mktemp(tid)
        make(d)
        out[tid] = d
    return out


@pytest.mark.parametrize("tid", [t[0] for t in TARGETS])
def test_valid_input_reads(tid: str, valid_inputs: dict[str, Path]) -> None:
    """The unmutated input is accepted (so the fuzz below starts from a sound file)."""
    _, make, rel, reader, _ = next(t for t in TARGETS if t[0] == tid)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader(_main_path(valid_inputs[tid], make, rel))


def _main_path(d: Path, make: Callable[[Path], Path], rel: str) -> Path:
    names = {_ground: "CAMPAIGN.toml", _shield: "CAMPAIGN.toml", _sweep: "sw/sweep.toml", _events: "EVENTS.csv",
             _natural_csv: "sc.csv", _natural_cdf: "l1.cdf", _l0_cdf: "l0.cdf", _l0_csv: "l0.csv",
             _calibration: "RESULT.json", _coil_model: "model.toml", _coil_map: "map.toml"}
    return d / names[make]


def _fuzz(tid: str, valid_inputs: dict[str, Path], tmp_path: Path, mutate: Callable[[bytes], bytes]) -> None:
    _, make, rel, reader, _ = next(t for t in TARGETS if t[0] == tid)
    work = tmp_path / "w"
    if work.exists():
        shutil.rmtree(work)
    shutil.copytree(valid_inputs[tid], work)
    f = work / rel
    f.write_bytes(mutate(f.read_bytes()))
    _call(lambda: reader(_main_path(work, make, rel)))


@pytest.mark.parametrize("tid", [t[0] for t in TARGETS if t[4]])
@FUZZ
@given(mutate=mutations(table=True))
def test_fuzz_table_reader(tid: str, valid_inputs: dict[str, Path], tmp_path: Path, mutate) -> None:
    """CSV readers: random bytes, deleted columns, bad values, truncation: FluxcalError or success only."""
    _fuzz(tid, valid_inputs, tmp_path, mutate)


@pytest.mark.parametrize("tid", [t[0] for t in TARGETS if not t[4]])
@FUZZ
@given(mutate=mutations(table=False))
def test_fuzz_document_reader(tid: str, valid_inputs: dict[str, Path], tmp_path: Path, mutate) -> None:
    """TOML/JSON/CDF readers: random bytes, bad tokens, deleted lines, truncation: FluxcalError or success only."""
    _fuzz(tid, valid_inputs, tmp_path, mutate)


@pytest.mark.parametrize("tid", [t[0] for t in TARGETS])
def test_folder_instead_of_file(tid: str, valid_inputs: dict[str, Path], tmp_path: Path) -> None:
    """A folder where the reader expects a file is a FluxcalError, not an OSError."""
    _, make, rel, reader, _ = next(t for t in TARGETS if t[0] == tid)
    work = tmp_path / "w"
    shutil.copytree(valid_inputs[tid], work)
    (work / rel).unlink()
    (work / rel).mkdir()
    with pytest.raises(FluxcalError):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            reader(_main_path(work, make, rel))


# --------------------------------------------------------------------------- whole commands


def _cli_ground(d: Path) -> tuple[Path, list[str]]:
    p = _ground(d)
    return d / "alignment.csv", ["ground", "fit", str(p), "--out", str(d / "OUT.json")]


def _cli_offset(d: Path) -> tuple[Path, list[str]]:
    p = _shield(d)
    return d / "offset.csv", ["offset", "fit", str(p), "--out", str(d / "OUT.json")]


def _cli_inflight(d: Path) -> tuple[Path, list[str]]:
    p = _events(d)
    return p, ["inflight", "fit", str(p), "--out", str(d / "OUT.json")]


def _cli_scalar(d: Path) -> tuple[Path, list[str]]:
    p = _natural_csv(d)
    return p, ["scalar", "fit", str(p), "--out", str(d / "OUT.json")]


def _cli_natural(d: Path) -> tuple[Path, list[str]]:
    from tests.catalogue import test_natural as tn

    p = tn._write(d, "sw.csv", "time,bx,by,bz", tn._sw_rows(1200))
    return p, ["offset", "inflight", str(p), "--out", str(d / "OUT.json")]


def _cli_coil(d: Path) -> tuple[Path, list[str]]:
    p = _coil_map(d)
    return d / "map.csv", ["coil", "fit", str(p), "--degree", "1", "--out", str(d / "OUT.toml")]


def _cli_apply(d: Path) -> tuple[Path, list[str]]:
    from tests.strategies_pipeline import write_fixtures

    p = _l0_csv(d)
    f = write_fixtures(d)
    return p, ["apply", str(p), "--ground", str(f["ground"]), "--offsets", str(f["offsets"]), "--out",
               str(d / "OUT.csv")]


CLI_TARGETS = {"ground fit": _cli_ground, "offset fit": _cli_offset, "inflight fit": _cli_inflight,
               "scalar fit": _cli_scalar, "offset inflight": _cli_natural, "coil fit": _cli_coil,
               "apply": _cli_apply}


@pytest.mark.parametrize("command", list(CLI_TARGETS))
@settings(max_examples=max(EXAMPLES // 4, 8), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                 HealthCheck.too_slow])
@given(mutate=mutations(table=True))
def test_fuzz_whole_command(command: str, tmp_path: Path, mutate) -> None:
    """The whole command on a mutated data file: exit 0, or exit 2 with one line; never exit 1."""
    from tests.catalogue.harness import run_cli

    work = tmp_path / "cli"
    if work.exists():
        shutil.rmtree(work)
    work.mkdir()
    data, argv = CLI_TARGETS[command](work)
    data.write_bytes(mutate(data.read_bytes()))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run_cli(argv)
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("fluxcal") and "warning" not in ln]
    assert res.code in (0, 2), res.stderr
    assert "Traceback" not in res.stderr
    if res.code == 2:
        assert len(errors) == 1 and not any(p.name.startswith("OUT") for p in work.iterdir()), res.stderr
