"""Checked readers and atomic writers of fluxcal.io: clean errors, never a partial file."""

from __future__ import annotations

import datetime
import errno
import os

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fluxcal.errors import InputError
from fluxcal.io import Column, atomic_write, load_toml, read_csv, write_json
from fluxcal.io.tables import parse_times

#: Times datetime64[ns] can hold (numpy wraps years outside 1678-2261; parse_times refuses them).
NS_DATETIMES = st.datetimes(min_value=datetime.datetime(1678, 1, 1), max_value=datetime.datetime(2261, 12, 31))

COLS = [Column("a", "int", lo=0, hi=3), Column("b"), Column("c", "str", choices=("x", "y")), Column("t", "time")]


def _write(tmp_path, text, name="f.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_read_csv_types_extra_columns_and_order(tmp_path):
    p = _write(tmp_path, "t,extra,c,b,a\n2008-01-01T00:00:00Z,9,x,1.5,2\n2008-01-01T00:00:01Z,9,y,-2,0\n")
    d = read_csv(p, COLS)
    assert d["a"].dtype == np.int64 and list(d["a"]) == [2, 0]
    np.testing.assert_allclose(d["b"], [1.5, -2.0])
    assert list(d["c"]) == ["x", "y"]
    assert d["t"][1] - d["t"][0] == np.timedelta64(1, "s")
    assert "extra" not in d


@pytest.mark.parametrize("text,needle", [
    ("", "empty file"),
    ("a,b,c\n", "column 't'"),
    ("a,b,c,t\n", "at least 1 data row"),
    ("a,b,c,t\n1,2,x\n", "line 2"),
    ("a,b,c,t\n1,nan,x,2008-01-01\n", "finite number"),
    ("a,b,c,t\n1,inf,x,2008-01-01\n", "finite number"),
    ("a,b,c,t\n1.5,2,x,2008-01-01\n", "an integer"),
    ("a,b,c,t\n7,2,x,2008-01-01\n", "[0, 3]"),
    ("a,b,c,t\n1,2,q,2008-01-01\n", "one of x, y"),
    ("a,b,c,t\n1,2,x,yesterday\n", "ISO 8601"),
    ("a,a,b,c,t\n1,1,2,x,2008-01-01\n", "unique column names"),
    ("a,b,c,t\n1,abc,x,2008-01-01\n", "a number"),
])
def test_read_csv_errors_name_line_and_column(tmp_path, text, needle):
    p = _write(tmp_path, text)
    with pytest.raises(InputError) as ei:
        read_csv(p, COLS)
    msg = str(ei.value)
    assert needle in msg and str(p) in msg and "\n" not in msg


def test_missing_file_is_input_error(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_csv(tmp_path / "nope.csv", COLS)
    with pytest.raises(InputError, match="no such file"):
        load_toml(tmp_path / "nope.toml")


@given(st.binary(max_size=400))
def test_read_csv_random_bytes_only_clean_errors(tmp_path_factory, data):
    p = tmp_path_factory.mktemp("fuzz") / "x.csv"
    p.write_bytes(data)
    try:
        read_csv(p, COLS)
    except InputError as exc:
        assert "\n" not in str(exc)


@given(st.text(max_size=300))
def test_load_toml_random_text_only_clean_errors(tmp_path_factory, text):
    p = tmp_path_factory.mktemp("fuzz") / "x.toml"
    p.write_bytes(text.encode("utf-8", "replace"))
    try:
        assert isinstance(load_toml(p), dict)
    except InputError as exc:
        assert str(p) in str(exc)


@given(st.lists(NS_DATETIMES, min_size=1, max_size=20))
def test_parse_times_round_trip(times):
    """Within datetime64[ns]'s span (1678-2261); outside it numpy wraps and parse_times refuses."""
    raw = [t.isoformat() + "Z" for t in times]
    got = parse_times(raw)
    want = np.array([np.datetime64(t.isoformat(), "ns") for t in times])
    np.testing.assert_array_equal(got, want)


def test_atomic_write_leaves_old_content_on_failure(tmp_path):
    p = tmp_path / "out.json"
    write_json(p, {"a": 1})
    with pytest.raises(RuntimeError), atomic_write(p) as fh:
        fh.write('{"partial": ')
        raise RuntimeError("killed")
    assert p.read_text().strip().startswith("{") and '"a": 1' in p.read_text()
    assert not [q for q in tmp_path.iterdir() if q.name.endswith(".part")]


def test_atomic_write_missing_folder_and_disk_full(tmp_path, monkeypatch):
    with pytest.raises(InputError, match="existing folder"):
        write_json(tmp_path / "no" / "out.json", {})

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(InputError, match="room to write"):
        write_json(tmp_path / "out.json", {"a": 1})
    assert not (tmp_path / "out.json").exists()
    assert not list(tmp_path.iterdir())


def test_atomic_write_read_only_folder(tmp_path, monkeypatch):
    import tempfile

    def ro(*a, **k):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(tempfile, "mkstemp", ro)
    with pytest.raises(InputError, match="writable output folder"):
        write_json(tmp_path / "out.json", {})


def test_write_json_converts_numpy_and_non_finite(tmp_path):
    import json

    p = tmp_path / "o.json"
    write_json(p, {"x": np.float64(1.5), "n": np.int32(3), "a": np.arange(2), "bad": float("nan"), "b": np.bool_(1)})
    assert json.loads(p.read_text()) == {"x": 1.5, "n": 3, "a": [0, 1], "bad": None, "b": True}


@given(st.lists(st.tuples(st.integers(0, 3), st.floats(-1e6, 1e6, allow_nan=False), st.sampled_from(["x", "y"]),
                          NS_DATETIMES), min_size=1, max_size=30))
def test_fast_and_exact_readers_agree(tmp_path_factory, rows):
    from pathlib import Path

    from fluxcal.io.tables import _read_exact, _read_fast

    p = Path(tmp_path_factory.mktemp("agree")) / "x.csv"
    lines = ["c,  b,a,t,extra"] + [f"{c}, {b!r},{a},{t.isoformat()}Z,1" for a, b, c, t in rows]
    p.write_text("\n".join(lines) + "\n")
    fast = _read_fast(p, COLS, 1)
    exact = _read_exact(p, COLS, 1)
    assert fast is not None
    for k in exact:
        np.testing.assert_array_equal(fast[k], exact[k])


def test_atomic_output_has_ordinary_permissions(tmp_path):
    """Outputs are readable like any new file (mkstemp's private 0600 is not kept)."""
    import stat

    p = tmp_path / "o.json"
    write_json(p, {"a": 1})
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask
