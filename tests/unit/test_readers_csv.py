"""The L0 CSV reader: the pyarrow path gives exactly the exact (pandas, text) path's chunks, and hands
over to it, from the chunk where it stops, for anything it does not take as is."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from fluxcal.errors import InputError
from fluxcal.pipeline import readers
from fluxcal.pipeline.readers import iter_l0, iter_l0_csv
from fluxcal.simulate.telemetry import simulate_telemetry, write_l0_csv

needs_arrow = pytest.mark.skipif(importlib.util.find_spec("pyarrow") is None, reason="pyarrow not installed")

FIELDS = ("time_ns", "range", "digits", "temperature_C")


@pytest.fixture(scope="module")
def l0(tmp_path_factory) -> Path:
    return write_l0_csv(tmp_path_factory.mktemp("csv") / "l0.csv", simulate_telemetry(3000, seed=21))


def _exact(path: Path, chunk: int, has_t: bool = True) -> list:
    return list(readers._iter_csv_exact(path, has_t, chunk))


def _same(a: list, b: list) -> None:
    assert [(c.start, len(c)) for c in a] == [(c.start, len(c)) for c in b]
    for x, y in zip(a, b):
        for k in FIELDS:
            u, v = getattr(x, k), getattr(y, k)
            if u is None or v is None:
                assert u is None and v is None, k
                continue
            assert u.dtype == v.dtype, k
            np.testing.assert_array_equal(u, v, err_msg=k)


@needs_arrow
@pytest.mark.parametrize("chunk", [1, 7, 500, 1 << 18])
def test_arrow_path_equals_exact_path(l0, chunk, monkeypatch, tmp_path) -> None:
    if chunk == 1:  # one record per chunk: a shorter file keeps the exact path's 1-row reads quick
        short = tmp_path / "short.csv"
        short.write_text("\n".join(l0.read_text().splitlines()[:301]) + "\n")
        l0 = short
    used = []
    real = readers._iter_csv_exact
    monkeypatch.setattr(readers, "_iter_csv_exact", lambda *a: used.append(1) or real(*a))
    fast = list(iter_l0_csv(l0, chunk))
    assert not used, "the fast path handed a clean file to the exact path"
    monkeypatch.setattr(readers, "_iter_csv_exact", real)
    _same(fast, _exact(l0, chunk))
    assert sum(len(c) for c in fast) == (300 if chunk == 1 else 3000)


def test_without_pyarrow_the_exact_path_reads_the_same(l0, monkeypatch) -> None:
    ref = list(iter_l0_csv(l0, 333))
    monkeypatch.setattr(readers, "_iter_csv_arrow", lambda *a: None)
    _same(list(iter_l0_csv(l0, 333)), ref)


def _edit(src: Path, dst: Path, line: int, column: int, value: str) -> Path:
    """Copy ``src`` with field ``column`` of file line ``line`` (1 = header) replaced by ``value``."""
    lines = src.read_text().splitlines()
    f = lines[line - 1].split(",")
    f[column] = value
    lines[line - 1] = ",".join(f)
    dst.write_text("\n".join(lines) + "\n")
    return dst


@pytest.mark.parametrize("value", ["abc", " 12", "", "0x10", "True"])
def test_odd_field_in_a_late_chunk_hands_over_with_same_values(l0, tmp_path, value) -> None:
    """A field pyarrow refuses (text in a digit column) sends the rest of the file to the exact path;
    the chunks are the exact path's (NaN where the text is not a number)."""
    f = _edit(l0, tmp_path / "odd.csv", 2500, 3, value)
    got = list(iter_l0_csv(f, 400))
    _same(got, _exact(f, 400))
    d = np.concatenate([c.digits for c in got])
    assert (np.isnan(d[2498, 1]) if value.strip() in ("abc", "", "0x10", "True") else d[2498, 1] == 12.0)


def test_bad_time_message_is_the_exact_paths(l0, tmp_path) -> None:
    f = _edit(l0, tmp_path / "badtime.csv", 1800, 0, "2008-13-45T00:00:00Z")
    with pytest.raises(InputError) as fast:
        list(iter_l0(f, 256))
    with pytest.raises(InputError) as exact:
        for _ in readers._check_order(readers._iter_csv_exact(f, True, 256), str(f), "csv"):
            pass
    assert str(fast.value) == str(exact.value)
    assert "line 1800, column 'time'" in str(fast.value)


def test_unsorted_time_names_the_line(l0, tmp_path) -> None:
    lines = l0.read_text().splitlines()
    lines[1200], lines[1201] = lines[1201], lines[1200]
    f = tmp_path / "unsorted.csv"
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"line 1202, column 'time'.*strictly increasing"):
        list(iter_l0(f, 100))


@pytest.mark.parametrize("stamp", ["2008-01-01T00:00:{s:02d}", "2008-01-01T00:00:{s:02d}Z",
                                   "2008-01-01T09:00:{s:02d}+09:00", "2008-01-01 00:00:{s:02d}.5"])
def test_time_forms_agree(tmp_path, stamp) -> None:
    """Zoned, naive (UTC) and space-separated ISO times: fast and exact paths give the same ns."""
    rows = [f"{stamp.format(s=s)},1,{s},{-s},{2 * s},20.5" for s in range(30)]
    f = tmp_path / "t.csv"
    f.write_text("time,range,mx,my,mz,temperature_C\n" + "\n".join(rows) + "\n")
    _same(list(iter_l0_csv(f, 8)), _exact(f, 8))
    t = np.concatenate([c.time_ns for c in iter_l0_csv(f, 8)])
    assert np.all(np.diff(t) == 1_000_000_000)


def test_free_column_order_blanks_in_header_extra_columns_no_temperature(tmp_path) -> None:
    rows = [f"x{s}, {s % 4} ,{s},2008-01-01T00:00:{s:02d}Z,{s + 1},{s + 2}" for s in range(20)]
    f = tmp_path / "cols.csv"
    f.write_text(" extra , range ,mx, time ,my,mz\n" + "\n".join(rows) + "\n")
    got = list(iter_l0_csv(f, 6))
    _same(got, _exact(f, 6, has_t=False))
    assert got[0].temperature_C is None
    np.testing.assert_array_equal(np.concatenate([c.range for c in got]), np.arange(20) % 4)


def test_header_only_is_refused(tmp_path) -> None:
    f = tmp_path / "empty.csv"
    f.write_text("time,range,mx,my,mz\n")
    with pytest.raises(InputError, match="at least 1 data row"):
        list(iter_l0(f))
