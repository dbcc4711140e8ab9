"""Dates in outputs come from the inputs or ``$SOURCE_DATE_EPOCH``, never from the clock (issue 21 item 5).

Each output is made twice with the clock moved between the runs (more than the dates' one-second
resolution of real time, and ``time.time``/``time.time_ns`` shifted by ten years), and must come
out byte-identical; with two different ``SOURCE_DATE_EPOCH`` values the files differ, and the date
each carries is the one of its epoch; with the same epoch, byte-identical.  Outputs: a SELENE L1
CDF (``apply``), an IMAP MAG L1B CDF (``apply`` of an L1A), IMAP's L1D calibration and L2 offsets
CDFs (:mod:`fluxcal.calibration.imap_l2`) and the HTML report (``fluxcal report``).
"""

from __future__ import annotations

import datetime as dt
import hashlib
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from fluxcal.errors import InputError
from fluxcal.io.dates import SOURCE_DATE_EPOCH_MAX, reproducible_date, source_date_epoch
from tests.catalogue.harness import run_cli

TEN_YEARS_S = 10 * 365.25 * 86400.0


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _utc(seconds: int) -> str:
    return dt.datetime.fromtimestamp(seconds, dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def _moved_clock(monkeypatch: pytest.MonkeyPatch) -> None:
    """Let real time pass beyond one second and shift the process clock by ten years."""
    time.sleep(1.1)
    real, real_ns = time.time, time.time_ns
    monkeypatch.setattr(time, "time", lambda: real() + TEN_YEARS_S)
    monkeypatch.setattr(time, "time_ns", lambda: real_ns() + int(TEN_YEARS_S * 1e9))


def _cdf_date(path: Path) -> str | None:
    import cdflib

    g = cdflib.CDF(str(path)).globalattsget()
    v = g.get("Generation_date")
    return None if v is None else str(v[0] if isinstance(v, list) else v)


# ----------------------------------------------------------------------------- the producers
def _selene_l1(tmp: Path) -> Callable[[Path], Path]:
    l0 = tmp / "l0.csv"
    res = run_cli(["simulate", "telemetry", "--out", l0, "--samples", "600", "--seed", "3"])
    assert res.code == 0, res.stderr

    def make(out_dir: Path) -> Path:
        out = out_dir / "l1.cdf"
        r = run_cli(["apply", l0, "--ground", tmp / "RESULT.json", "--offsets", tmp / "OFFSETS.json",
                     "--alignment", tmp / "ALIGNMENT.json", "--out", out])
        assert r.code == 0, r.stderr
        return out
    return make


def _imap_l1b(tmp: Path) -> Callable[[Path], Path]:
    from fluxcal.calibration.imap import builtin_calibration_path
    from tests.imap_fixtures import write_imap_l1a

    rng = np.random.default_rng(5)
    vec = np.column_stack([rng.integers(-2000, 2000, size=(40, 3)), np.zeros(40, np.int64)])
    l1a = write_imap_l1a(tmp / "imap_mag_l1a_norm-mago_20260101_v001.cdf", vec)

    def make(out_dir: Path) -> Path:
        out = out_dir / "l1b.cdf"
        r = run_cli(["apply", l1a, "--calibration", builtin_calibration_path(), "--out", out])
        assert r.code == 0, r.stderr
        return out
    return make


def _imap_l2_offsets(tmp: Path) -> Callable[[Path], Path]:
    from fluxcal.calibration.imap_l2 import write_l2_offsets_cdf

    t = 820_000_000_000_000_000 + np.arange(6, dtype=np.int64) * 1_000_000_000
    off = np.linspace(-1.0, 1.0, 18).reshape(6, 3)

    def make(out_dir: Path) -> Path:
        return write_l2_offsets_cdf(out_dir / "imap_mag_l2-offsets_20260101_v001.cdf", t, off, np.zeros(6))
    return make


def _imap_l1d_calibration(tmp: Path) -> Callable[[Path], Path]:
    from fluxcal.calibration.imap_l2 import write_l1d_calibration_cdf

    vals = {"URFTOORFO": np.repeat(np.eye(3)[:, :, None], 4, axis=2), "URFTOORFI": np.repeat(np.eye(3)[:, :, None],
                                                                                              4, axis=2),
            "offsets": np.zeros((2, 4, 3)), "gradiometer_factor": np.zeros((3, 3)),
            "number_of_spins": np.array(240), "quality_flag_threshold": np.array(np.inf),
            "spin_average_application_factor": np.array(0.0)}

    def make(out_dir: Path) -> Path:
        return write_l1d_calibration_cdf(out_dir / "imap_mag_l1d-calibration_20260101_v001.cdf", vals)
    return make


def _report(tmp: Path) -> Callable[[Path], Path]:
    res = run_cli(["simulate", "telemetry", "--out", tmp / "l0.csv", "--samples", "64", "--seed", "1"])
    assert res.code == 0, res.stderr

    def make(out_dir: Path) -> Path:
        r = run_cli(["report", "--ground", tmp / "RESULT.json", "--offsets", tmp / "OFFSETS.json",
                     "--out", out_dir / "report", "--no-progress"])
        assert r.code == 0, r.stderr
        return out_dir / "report" / "report.html"
    return make


PRODUCERS = {"selene-l1-cdf": _selene_l1, "imap-l1b-cdf": _imap_l1b, "imap-l2-offsets-cdf": _imap_l2_offsets,
             "imap-l1d-calibration-cdf": _imap_l1d_calibration, "report-html": _report}


def _date_of(kind: str, path: Path) -> str | None:
    if kind == "report-html":
        import re

        m = re.search(r"<td>created \(UTC\)</td><td[^>]*>([^<]+)</td>", path.read_text(encoding="utf-8"))
        return None if m is None else m.group(1)
    return _cdf_date(path)


@pytest.mark.parametrize("kind", list(PRODUCERS))
def test_a_moved_clock_changes_no_byte(kind, tmp_path, monkeypatch):
    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    make = PRODUCERS[kind](tmp_path)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    first = make(tmp_path / "a")
    _moved_clock(monkeypatch)
    second = make(tmp_path / "b")
    assert _digest(first) == _digest(second)
    date = _date_of(kind, first)
    now = _utc(int(time.time()))  # the moved clock: ten years ahead, never in an output
    assert date is None or (date != now and date <= _utc(int(time.time() - TEN_YEARS_S)))


@pytest.mark.parametrize("kind", list(PRODUCERS))
def test_source_date_epoch_sets_the_date_and_the_same_epoch_the_same_bytes(kind, tmp_path, monkeypatch):
    make = PRODUCERS[kind](tmp_path)
    out = {}
    for name, epoch in (("a", 1_000_000_000), ("b", 1_000_000_000), ("c", 1_700_000_123)):
        (tmp_path / name).mkdir()
        monkeypatch.setenv("SOURCE_DATE_EPOCH", str(epoch))
        if name == "b":
            _moved_clock(monkeypatch)
        out[name] = make(tmp_path / name)
        assert _date_of(kind, out[name]) == _utc(epoch)
    assert _digest(out["a"]) == _digest(out["b"])
    assert _digest(out["a"]) != _digest(out["c"])
    # the two epochs' files differ by their dates only: the same length, the date replaced gives the same bytes
    a, c = out["a"].read_bytes(), out["c"].read_bytes()
    assert len(a) == len(c)
    assert a.replace(_utc(1_000_000_000).encode(), _utc(1_700_000_123).encode()) == c


def test_without_an_epoch_the_date_is_the_newest_inputs_time(tmp_path, monkeypatch):
    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    a.write_text("a")
    b.write_text("b")
    import os

    os.utime(a, (1_200_000_000, 1_200_000_000))
    os.utime(b, (1_300_000_000.7, 1_300_000_000.7))
    assert reproducible_date(a, b, tmp_path / "missing", None) == _utc(1_300_000_000)
    assert reproducible_date() == "1970-01-01T00:00:00Z"


@pytest.mark.parametrize("value", ["1.5e9", "-1", "+5", "12 34", "0x10", "one", "1e3", str(SOURCE_DATE_EPOCH_MAX + 1),
                                   "99999999999999999999", "١٢٣"])
def test_a_malformed_epoch_is_refused_in_one_line(value, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", value)
    with pytest.raises(InputError) as exc:
        source_date_epoch()
    msg = str(exc.value)
    assert msg.startswith("SOURCE_DATE_EPOCH:") and repr(value) in msg and "\n" not in msg


@pytest.mark.parametrize("value,seconds", [("0", 0), (" 86400 ", 86400), (str(SOURCE_DATE_EPOCH_MAX),
                                                                          SOURCE_DATE_EPOCH_MAX), ("", None)])
def test_a_valid_epoch_is_taken(value, seconds, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", value)
    assert source_date_epoch() == seconds
    if seconds is not None:
        assert reproducible_date() == _utc(seconds)
    assert _utc(SOURCE_DATE_EPOCH_MAX) == "2261-12-31T23:59:59Z"
