"""Spin data across a leap second (CONTRACT §8 inputs): the samples inside 23:59:60 are valid, stay distinct
and in order, and the fits count SI seconds across them.

The independent computation: the same simulated run placed on a day without a leap second.  Its samples are
the same SI seconds apart, so every fitted number must be the same as for the run placed across the leap
second at the end of 2016 (the UTC time axis, 86,400 s a day, would give the leap second's samples one
time and shift the later ones by a second against the spin phase)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fluxcal.io.tt2000 import datetime64_to_tt2000, tt2000_to_iso
from fluxcal.simulate.spinner import simulate_spinner, write_spin_cdf, write_spin_csv
from fluxcal.spin import fit_spin, read_spin_data
from tests.catalogue.harness import run_cli

#: 2016-12-31T23:45:00 UTC: the run (30 min) crosses the leap second 2016-12-31T23:59:60.
LEAP_START = datetime64_to_tt2000(np.array(["2016-12-31T23:45:00"], "datetime64[ns]"))[0]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Both sensors of one simulated run, written on a plain day and across the leap second, CSV and CDF."""
    d = tmp_path_factory.mktemp("spinleap")
    sim = simulate_spinner(hours=0.5, spin_period_s=12.0, gaps=0, seed=11, start="2026-03-01T00:00:00")
    plain = datetime64_to_tt2000(sim.time)
    leap = plain - plain[0] + LEAP_START  # whole seconds apart at the start: the same sub-second parts
    for name, tt in (("plain", plain), ("leap", leap)):
        for sensor, m in sim.m.items():
            write_spin_cdf(d / f"{name}_{sensor}.cdf", sim.time, m, sim.phase_deg, sensor, tt2000=tt)
            write_spin_csv(d / f"{name}_{sensor}.csv", sim.time, m, sim.phase_deg, tt2000=tt)
    return d, leap


@pytest.mark.parametrize("fmt", ["cdf", "csv"])
def test_samples_inside_a_leap_second_are_read_exactly_and_fit_as_on_a_plain_day(runs, fmt):
    d, leap = runs
    a, b = read_spin_data(d / f"plain_outboard.{fmt}"), read_spin_data(d / f"leap_outboard.{fmt}")
    iso = tt2000_to_iso(b.exact_ns())
    assert sum(":60." in t for t in iso) >= 1  # the leap second holds samples (1 Hz, jittered)
    assert (np.diff(b.exact_ns()) > 0).all()
    if fmt == "cdf":
        assert (b.exact_ns() == leap).all()
    else:  # the CSV's microseconds, truncated: the TT2000 epochs to 1 us
        assert (np.abs(b.exact_ns() - leap) < 1000).all()
    np.testing.assert_array_equal(b.elapsed_s(), a.elapsed_s())
    fa = fit_spin(a.time, a.phase_deg, a.b, elapsed_s=a.elapsed_s())
    fb = fit_spin(b.time, b.phase_deg, b.b, elapsed_s=b.elapsed_s())
    for ia, ib in zip(fa.intervals, fb.intervals, strict=True):
        assert ia.values.keys() == ib.values.keys() and ia.spin_period_s == ib.spin_period_s
        for x, y in ((ia.values, ib.values), (ia.sigmas, ib.sigmas)):  # NaN: a parameter not determined
            np.testing.assert_array_equal(list(x.values()), list(y.values()))


def test_spin_fit_and_gradiometry_across_a_leap_second_end_to_end(runs, tmp_path):
    d, _ = runs
    docs = {}
    for name in ("plain", "leap"):
        out = tmp_path / f"SPIN-{name}.json"
        res = run_cli(["spin", "fit", str(d / f"{name}_outboard.cdf"), "--out", str(out)])
        assert res.code == 0, res.stderr
        docs[name] = json.loads(out.read_text())["intervals"][0]
    for key in ("offset_nT", "matrix", "spin_period_s"):
        assert docs["leap"][key] == docs["plain"][key], key
    corr = tmp_path / "corrected.csv"
    res = run_cli(["spin", "gradiometry", str(d / "leap_outboard.cdf"), str(d / "leap_inboard.cdf"),
                   "--out", str(tmp_path / "GRAD.json"), "--apply", str(corr)])
    assert res.code == 0, res.stderr
    times = [ln.split(",", 1)[0] for ln in corr.read_text().splitlines()[1:]]
    assert any(t.startswith("2016-12-31T23:59:60.") for t in times)  # written as the leap second it is
    assert (np.diff(read_spin_data(corr).exact_ns()) > 0).all()
