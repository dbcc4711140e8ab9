"""geomagpy (the peer MagPy, 2.0.2) reads its own example observatory files the same as fluxcal does.

geomagpy ships ``magpy/examples/example5.sec`` (IAGA-2002, one day of Conrad Observatory WIC 1-second
variometer data, Reported EHZF) and ``example4.cdf`` (ImagCDF 1.3, four days of WIC 1-second HEZS with
NaN fill). ``tests/oracle/magpy_formats_oracle.py`` reads both with ``magpy.stream.read`` in MagPy's own
environment (``.venv-magpy``, made by ``scripts/setup-magpy-oracle.sh``: geomagpy would move fluxcal's
pinned cdflib); fluxcal reads the same files. Required: the same times to the nanosecond, and the same
values of every element bit for bit (both parse the decimal text to the nearest double; both read the
CDF's doubles), missing samples (NaN) in the same places.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from fluxcal.io.geomag import read_geomag

ROOT = Path(__file__).resolve().parents[2]
PEER = ROOT / ".venv-magpy" / "bin" / "python"


@pytest.fixture(scope="module")
def magpy(tmp_path_factory):
    if not PEER.exists():
        pytest.skip("no .venv-magpy (run scripts/setup-magpy-oracle.sh to install geomagpy 2.0.2 beside fluxcal)")
    out = tmp_path_factory.mktemp("magpy") / "magpy.npz"
    run = subprocess.run([str(PEER), str(ROOT / "tests" / "oracle" / "magpy_formats_oracle.py"), str(out)],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    return dict(np.load(out))


@pytest.mark.slow  # the MagPy oracle (a second environment), the slow tier's (scripts/test.sh)
@pytest.mark.parametrize(("tag", "fmt", "codes"), [("iaga", "IAGA-2002", "HEZF"), ("imagcdf", "ImagCDF", "HEZS")])
def test_example_files_read_the_same_as_geomagpy_reads_them(magpy, tag, fmt, codes):
    path = Path(str(magpy["examples"])) / str(magpy[f"{tag}_file"])
    ours = read_geomag(path)
    assert ours.format == fmt and ours.station == "WIC"
    assert set(ours.elements) == set(codes)
    assert np.array_equal(ours.time.astype(np.int64), magpy[f"{tag}_time"])
    for c in codes:
        theirs = magpy[f"{tag}_{c}"]
        assert np.array_equal(np.isnan(ours.elements[c]), np.isnan(theirs)), c
        np.testing.assert_array_equal(ours.elements[c], theirs, err_msg=c)
    if tag == "imagcdf":
        assert np.isnan(ours.elements["S"]).sum() > 0  # the file's fill samples: missing in both
