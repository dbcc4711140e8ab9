"""Flat memory: ``fluxcal apply``'s peak resident memory does not grow with the file's length (issue 25).

Each input kind (L0 CSV, L0 CDF) is calibrated at two lengths, ten times apart, in a fresh process that
reports its own kernel high-water mark (``VmHWM`` of ``/proc/self/status``: the child's own address
space after ``exec``, not the test process's).  Both files hold many chunks (``--chunk-size 4096``:
about 24 and 244 chunks), so the working set of the reader, the kernel and the write-behind queue is
reached at both lengths and only a length-dependent holding can differ:

* the ratio of the peaks is below 1.5;
* the growth of the peak is below a quarter of the growth of the input's bytes: a reader whose
  read-ahead scales with the file (pyarrow's 32 blocks of 1 MiB held ~all of a 57-MB CSV) holds about
  as many extra bytes as the file gained, a bounded one none.

No timing is asserted.  Linux only (``/proc``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc (Linux)")]

ROOT = Path(__file__).resolve().parents[2]
N_SMALL, N_LARGE, CHUNK = 100_000, 1_000_000, 4096

_CHILD = """
import json, sys
from fluxcal.cli.main import main
rc = main(sys.argv[1:])
hwm = [int(l.split()[1]) for l in open('/proc/self/status') if l.startswith('VmHWM:')][0]
print(json.dumps({"rc": rc, "hwm_kib": hwm}))
"""


def _write_l0(path: Path, n: int) -> None:
    """``n`` records of simulated telemetry (all ranges, switches, saturation), written block by block."""
    from fluxcal.simulate.telemetry import TelemetrySim, simulate_telemetry, write_l0_stream

    piece = simulate_telemetry(50_000, seed=5)
    step = np.int64(31_250_000)  # 32 Hz

    def blocks():
        for k in range(n // piece.time_ns.size):
            t = piece.time_ns[0] + (np.arange(piece.time_ns.size, dtype=np.int64) + k * piece.time_ns.size) * step
            z = np.zeros((t.size, 3))
            yield TelemetrySim(t, piece.range, piece.digits, piece.temperature_C, z, z, np.zeros(t.size, bool),
                               piece.calibration)

    write_l0_stream(path, blocks())


def _peak_mib(l0: Path, cal: dict[str, Path], out: Path) -> float:
    args = ["apply", str(l0), "--ground", str(cal["ground"]), "--offsets", str(cal["offsets"]),
            "--alignment", str(cal["alignment"]), "--out", str(out), "--chunk-size", str(CHUNK), "--no-progress"]
    res = subprocess.run([sys.executable, "-c", _CHILD, *args], capture_output=True, text=True, check=True,
                         cwd=out.parent, env={**os.environ, "PYTHONPATH": str(ROOT / "src")})
    info = json.loads(res.stdout.strip().splitlines()[-1])
    assert info["rc"] == 0, res.stderr
    return info["hwm_kib"] / 1024


@pytest.mark.parametrize("fmt", ["csv", "cdf"])
def test_peak_rss_does_not_grow_with_the_file(tmp_path, fmt):
    from fluxcal.simulate.telemetry import true_calibration, write_calibration_files

    cal = write_calibration_files(tmp_path, true_calibration())
    peaks, sizes = [], []
    for n in (N_SMALL, N_LARGE):
        l0 = tmp_path / f"l0_{n}.{fmt}"
        _write_l0(l0, n)
        sizes.append(l0.stat().st_size / 2**20)
        out = tmp_path / f"l1_{n}.cdf"
        peaks.append(_peak_mib(l0, cal, out))
        import cdflib

        assert cdflib.CDF(str(out)).varinq("B_sensor").Last_Rec == n - 1
        out.unlink()
        l0.unlink()
    summary = f"{fmt}: {peaks[0]:.0f} MiB at {N_SMALL:.0e} -> {peaks[1]:.0f} MiB at {N_LARGE:.0e} records " \
              f"(input {sizes[0]:.0f} -> {sizes[1]:.0f} MiB)"
    print(summary)
    assert peaks[1] / peaks[0] < 1.5, summary
    assert peaks[1] - peaks[0] < 0.25 * (sizes[1] - sizes[0]), summary
