"""Natural-field data across a leap second (``offset inflight``, CONTRACT §6 inputs): a CSV's ``23:59:60.…Z``
times (fluxcal's own L1 CSV writes them so) and a CDF's TT2000 epochs are valid, in order, and the
intervals count SI seconds across the leap second.

The independent computation: the same simulated record placed on a day without a leap second, whose
samples are the same SI seconds apart, gives the same offsets to the bit."""

from __future__ import annotations

import json

import cdflib
import numpy as np
import pytest

from fluxcal.io.tt2000 import datetime64_to_tt2000, tt2000_to_iso
from fluxcal.natural import read_natural
from fluxcal.simulate.solarwind import simulate_solar_wind
from tests.catalogue.harness import run_cli

#: 2016-12-31T22:00:00 UTC: a 4-hour record crosses the leap second 2016-12-31T23:59:60.
LEAP_START = datetime64_to_tt2000(np.array(["2016-12-31T22:00:00"], "datetime64[ns]"))[0]


def _csv(path, tt, b):
    lines = [f"{t}Z,{x:.6f},{y:.6f},{z:.6f}" for t, (x, y, z) in zip(tt2000_to_iso(tt, unit="ms"), b, strict=True)]
    path.write_text("time,bx,by,bz\n" + "\n".join(lines) + "\n")
    return path


def _cdf(path, tt, b):
    c = cdflib.cdfwrite.CDF(str(path), cdf_spec={"Majority": "Row_major", "Compressed": False, "rDim_sizes": []})
    C = cdflib.cdfwrite.CDF
    for name, dtype, dims, data, attrs in (("Epoch", C.CDF_TIME_TT2000, [], tt, {}),
                                           ("B", C.CDF_DOUBLE, [3], b, {"DEPEND_0": "Epoch"})):
        c.write_var({"Variable": name, "Var_Type": "zVariable", "Data_Type": dtype, "Num_Elements": 1,
                     "Rec_Vary": True, "Dim_Sizes": dims, "Compress": 0, "Sparse": "no_sparse"}, attrs, data)
    c.close()
    return path


@pytest.fixture(scope="module")
def records(tmp_path_factory):
    d = tmp_path_factory.mktemp("natleap")
    sw = simulate_solar_wind(duration_s=4 * 3600.0, seed=5, start="2016-06-01T00:00:00")
    plain = datetime64_to_tt2000(sw.time.astype("datetime64[ms]").astype("datetime64[ns]"))
    leap = plain - plain[0] + LEAP_START  # whole seconds apart at the start: the same sub-second parts
    files = {}
    for name, tt in (("plain", plain), ("leap", leap)):
        files[f"{name}.csv"] = _csv(d / f"{name}.csv", tt, sw.b_meas)
        files[f"{name}.cdf"] = _cdf(d / f"{name}.cdf", tt, sw.b_meas)
    return files, leap


@pytest.mark.parametrize("fmt", ["csv", "cdf"])
def test_a_record_across_a_leap_second_is_read_exactly(records, fmt):
    files, leap = records
    a, b = read_natural(files[f"plain.{fmt}"]), read_natural(files[f"leap.{fmt}"])
    assert (b.exact_ns() == leap).all() and (np.diff(b.exact_ns()) > 0).all()
    assert sum(":60." in t for t in tt2000_to_iso(b.exact_ns())) >= 1
    np.testing.assert_array_equal(b.seconds, a.seconds)


@pytest.mark.parametrize("fmt", ["csv", "cdf"])
def test_offset_inflight_across_a_leap_second_equals_a_plain_day(records, fmt, tmp_path):
    files, _ = records
    docs = {}
    for name in ("plain", "leap"):
        out = tmp_path / f"{name}.json"
        res = run_cli(["offset", "inflight", files[f"{name}.{fmt}"], "--out", out, "--interval-s", "900"])
        assert res.code == 0, res.stderr
        docs[name] = json.loads(out.read_text())
    assert docs["leap"]["ranges"] == docs["plain"]["ranges"]
    assert docs["leap"]["intervals_used"] == docs["plain"]["intervals_used"] >= 14
