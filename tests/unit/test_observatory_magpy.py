"""MagPy (geomagpy 2.0.2) as a second peer of the DI-flux reduction (issue 23).

MagPy's own example DI files (``magpy/examples/example6a.txt``, ``example6b.txt``, reduced with
``example5.sec`` as variometer and scalar) are read by our reader of MagPy's DI text and reduced by
fluxcal; MagPy reduces the same files in its own environment (``.venv-magpy``, made by
``scripts/setup-magpy-oracle.sh``: geomagpy would move fluxcal's pinned cdflib).  MagPy reports D, I
and F at the time of the first position: ours are carried there with our baselines and the variometer
(:func:`fluxcal.observatory.absolutes.field_at`).  The peers must agree within our reported 1-sigma.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from fluxcal.errors import InputError
from fluxcal.observatory.absolutes import field_at, reduce_readings
from fluxcal.observatory.readings import read_magpy_di

ROOT = Path(__file__).resolve().parents[2]
PEER = ROOT / ".venv-magpy" / "bin" / "python"
NAMES = ("example6a.txt", "example6b.txt")


@pytest.fixture(scope="module")
def magpy(tmp_path_factory):
    if not PEER.exists():
        pytest.skip("no .venv-magpy (run scripts/setup-magpy-oracle.sh to install geomagpy 2.0.2 beside fluxcal)")
    out = tmp_path_factory.mktemp("magpy") / "magpy.json"
    run = subprocess.run([str(PEER), str(ROOT / "tests" / "oracle" / "magpy_absolutes_oracle.py"), str(out)],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    return json.loads(out.read_text())


def _ours(examples: Path):
    geomag = pytest.importorskip("fluxcal.io.geomag", reason="the IAGA-2002 reader (OBS-FORMATS) is not here")
    var = geomag.read_geomag(examples / "example5.sec")
    readings = [read_magpy_di(examples / n, var) for n in NAMES]
    return reduce_readings(readings, "magpy examples")


@pytest.mark.slow  # the MagPy oracle (a second environment), the slow tier's (scripts/test.sh)
def test_fluxcal_agrees_with_magpy_within_its_sigma(magpy):
    red = _ours(Path(magpy["examples"]))
    assert all(r.sigma_basis == "session: 2 sets, 3 dof" for r in red)
    for name, rr in zip(NAMES, red, strict=True):
        peer = magpy["readings"][name]
        first = min((m for m in rr.reading.measurements if m.time is not None), key=lambda m: m.time)
        assert first.time.strftime("%Y-%m-%d %H:%M:%S") == peer["time"]
        at = field_at(rr, first.h, first.e, first.z)
        d, h, z = rr.element("D"), rr.element("H"), rr.element("Z")
        si = rr.sigma_inclination
        assert abs(at["D"] - peer["D"]) < d.sigma, name
        assert abs(d.baseline - peer["D_base"]) < d.sigma, name
        assert abs(at["I"] - peer["I"]) < si, name
        assert abs(at["F"] - peer["F"]) < h.sigma, name
        # MagPy's H baseline is sqrt(H^2 - e^2) - h, ours (USGS's stored, the contract's) H - h: e^2/2H apart
        assert abs(h.baseline - peer["H_base"]) < h.sigma, name
        assert abs(z.baseline - peer["Z_base"]) < z.sigma, name
        # the scale value from the tilted SouthUp reading: MagPy adds the variometer's change along the
        # sensor axis with the opposite sign, a few 1e-3 apart on 141 nT of residual change
        assert abs(rr.scale_value - peer["scale_value"]) < 0.01, name


def test_magpy_reader_refuses_a_short_file(tmp_path):
    geomag = pytest.importorskip("fluxcal.io.geomag", reason="the IAGA-2002 reader (OBS-FORMATS) is not here")
    p = tmp_path / "di.txt"
    p.write_text("# MagPy Absolutes\n# Abs-AzimuthMark: 180.1\nMiren:\n1 2 3 4 5 6 7 8\nPositions:\n"
                 "2018-08-29_07:42:00  250.1  90  0.2\n")
    series = geomag.GeomagSeries(time=np.array(["2018-08-29T07:42:00"], "datetime64[ns]"),
                                 elements={k: np.array([1.0]) for k in "HEZF"})
    with pytest.raises(InputError, match="Positions: expected 16 position lines"):
        read_magpy_di(p, series)
