"""examples/calibrate_in_memory.py: ground -> offsets -> alignment -> L1 in memory, no file written.

Known answer: the simulated day has 0.03 nT of white sensor noise per component (quantization of
range 0 adds 0.0023/sqrt(12) nT), and the fitted calibration's own errors are a few thousandths of
a nT, so the end-to-end rms error per component lies between 0.025 and 0.045 nT and the total
(root of the summed squares) below 0.1 nT.  A calibration that misses the offsets (0.5-1.8 nT), the
alignment (0.1 deg of 7 nT ~ 0.012 nT, drifting) or the sensitivities would break these bounds.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "examples" / "calibrate_in_memory.py"


@pytest.mark.slow
def test_example_in_memory_writes_nothing_and_meets_its_accuracy(tmp_path):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "FLUXCAL_EXAMPLE_FIGURE"}
    proc = subprocess.run([sys.executable, str(SCRIPT)], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert sorted(p.name for p in cwd.rglob("*")) == [], "the example wrote files"
    out = proc.stdout
    m = re.search(r"end-to-end rms error: x ([\d.]+) y ([\d.]+) z ([\d.]+) total ([\d.]+) nT", out)
    assert m, out[-2000:]
    x, y, z, total = map(float, m.groups())
    for v in (x, y, z):
        assert 0.025 < v < 0.045, out
    assert total < 0.1
    assert "sensor MGF-S" in out
    assert "identical to the numpy path: True" in out
    assert re.search(r"figure: \d+ bytes of PNG in memory", out)
    assert "figure written" not in out
