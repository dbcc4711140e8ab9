"""EVENTS.csv: the pyarrow reader gives exactly the arrays of the checked reader (fluxcal.io.read_csv), leaves
every refusal to it (same message), and the run separation does not depend on its batch size."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from fluxcal.errors import InputError
from fluxcal.inflight import events as ev
from fluxcal.inflight.separate import separate_runs
from fluxcal.io import Column, read_csv
from fluxcal.simulate.samc import simulate_samc

needs_arrow = pytest.mark.skipif(importlib.util.find_spec("pyarrow") is None, reason="pyarrow not installed")

COLS = [Column("event", "str"), Column("coil", "str", choices=("A", "B")), Column("time_s"),
        Column("current_A"), *(Column(c, lo=-1e6, hi=1e6) for c in ("bx", "by", "bz")),
        Column("utc", "time", required=False)]


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("events")
    sim = simulate_samc(n_events=4, seed=31)
    sim.write_csv(d / "utc.csv")
    sim.write_csv(d / "plain.csv", utc=False)
    return {"utc": d / "utc.csv", "plain": d / "plain.csv"}


def _same(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for k in a:
        assert a[k].dtype == b[k].dtype, k
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@needs_arrow
@pytest.mark.parametrize("kind", ["utc", "plain"])
def test_fast_reader_equals_checked_reader(files, kind) -> None:
    fast = ev._read_events_arrow(files[kind], ("A", "B"))
    assert fast is not None
    _same(fast, read_csv(files[kind], COLS))
    _same(ev.read_events(files[kind]), fast)


@needs_arrow
def test_blanks_quotes_and_column_order(tmp_path) -> None:
    rows = [f' {i // 10} ,"{"AB"[i // 5 % 2]}",{-i},{0.5 * i},{i / 10},1,2,2008-01-01T00:00:{i:02d}.250Z'
            for i in range(40)]
    f = tmp_path / "odd.csv"
    f.write_text("event, coil ,bx,time_s,current_A,by,bz,utc\n" + "\n".join(rows) + "\n")
    fast = ev._read_events_arrow(f, ("A", "B"))
    assert fast is not None
    _same(fast, read_csv(f, COLS))
    assert fast["event"][0] == "0" and fast["coil"][5] == "B"


def _edit(src: Path, dst: Path, line: int, column: int, value: str) -> Path:
    lines = src.read_text().splitlines()
    f = lines[line - 1].split(",")
    f[column] = value
    lines[line - 1] = ",".join(f)
    dst.write_text("\n".join(lines) + "\n")
    return dst


@needs_arrow
@pytest.mark.parametrize(("column", "value"), [(1, "C"), (2, "nan"), (4, "abc"), (6, "2e6"), (7, "yesterday"),
                                               (7, ""), (3, ""), (7, "2008-01-01T00:00:00")])
def test_refusals_are_the_checked_readers(files, tmp_path, column, value) -> None:
    """Unknown coil, NaN, text, out of range, a bad or missing utc: the fast reader steps aside and the
    message is exactly read_csv's (naive utc times, accepted by read_csv, read the same)."""
    f = _edit(files["utc"], tmp_path / "bad.csv", 1000, column, value)
    assert ev._read_events_arrow(f, ("A", "B")) is None
    try:
        ref = read_csv(f, COLS)
    except InputError as exc:
        with pytest.raises(InputError) as got:
            ev.read_events(f)
        assert str(got.value) == str(exc)
        assert "line 1000" in str(exc)
    else:
        _same(ev.read_events(f), ref)


def test_without_pyarrow_same_arrays(files, monkeypatch) -> None:
    ref = ev.read_events(files["utc"])
    monkeypatch.setattr(ev, "_read_events_arrow", lambda *a: None)
    _same(ev.read_events(files["utc"]), ref)


@pytest.mark.parametrize("chunk", [1, 600, 5000, 1 << 22])
def test_separation_does_not_depend_on_the_batch_size(files, chunk) -> None:
    c = ev.read_events(files["plain"])
    b = np.stack([c["bx"], c["by"], c["bz"]], axis=1)
    starts = np.flatnonzero(np.r_[True, (c["event"][1:] != c["event"][:-1]) | (c["coil"][1:] != c["coil"][:-1])])
    ref = separate_runs(starts, c["time_s"], c["current_A"], b, degree=3)
    got = separate_runs(starts, c["time_s"], c["current_A"], b, degree=3, chunk=chunk)
    for k in ("s", "cov", "noise_cov", "residual_rms", "information", "background", "max_current_A"):
        np.testing.assert_array_equal(getattr(got, k), getattr(ref, k), err_msg=k)


@pytest.mark.parametrize("utc", [True, False])
def test_events_csv_written_in_blocks_is_the_csv_writer_file(tmp_path, utc) -> None:
    """simulate samc writes EVENTS.csv block by block: byte-identical to csv.writer on the whole columns."""
    import csv

    sim = simulate_samc(n_events=3, seed=8)
    sim.write_csv(tmp_path / "blocks.csv", utc=utc, block=7)
    c = sim.columns
    cols = [c["event"].astype(str), c["coil"].astype(str), np.char.mod("%.5f", c["time_s"]),
            np.char.mod("%.6f", c["current_A"]), *(np.char.mod("%.4f", c[k]) for k in ("bx", "by", "bz"))]
    if utc:
        cols.append(np.datetime_as_string(c["utc"], unit="ms").astype(object) + "Z")
    with open(tmp_path / "ref.csv", "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["event", "coil", "time_s", "current_A", "bx", "by", "bz"] + (["utc"] if utc else []))
        w.writerows(zip(*cols))
    assert (tmp_path / "blocks.csv").read_bytes() == (tmp_path / "ref.csv").read_bytes()


@pytest.mark.parametrize("kw", [{}, {"natural_walk_nT_per_sqrt_s": 0.0}, {"quantization_nT": 0.0}])
def test_lazy_simulation_is_the_eager_one(tmp_path, kw) -> None:
    """simulate_samc(lazy=True) generates whole events block by block with the same draws: same columns
    (blocks of one and of several events), same EVENTS.csv bytes."""
    eager = simulate_samc(n_events=5, seed=12, **kw)
    lazy = simulate_samc(n_events=5, seed=12, lazy=True, **kw)
    assert lazy.columns == {} and lazy.n_samples == eager.n_samples
    for block in (100, 2500, 1 << 20):
        got = list(lazy.iter_blocks(block))
        for k, v in eager.columns.items():
            np.testing.assert_array_equal(np.concatenate([g[k] for g in got]), v, err_msg=f"{k} {block}")
    assert lazy.config == eager.config and str(lazy.truth) == str(eager.truth)
    eager.write_csv(tmp_path / "eager.csv")
    lazy.write_csv(tmp_path / "lazy.csv", block=1500)
    assert (tmp_path / "eager.csv").read_bytes() == (tmp_path / "lazy.csv").read_bytes()
