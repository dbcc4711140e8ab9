"""Bounded memory: calibrate a 2-GiB L0 CDF with ``fluxcal apply`` and report its peak resident memory.

Usage::

    .venv/bin/python benchmarks/pipeline_memory.py [--size-gib 2] [--out-format nc] [--chunk-size 262144]
                                                   [--folder /tmp/fluxcal-mem] [--keep]

The L0 CDF (``Epoch`` TT2000, ``digits`` INT4 (N, 3), ``range`` INT1, ``temperature_C``
DOUBLE: 29 bytes per record, so 2 GiB is about 74 million records, 27 days at 32 Hz) is
built by tiling a simulated day-piece of telemetry (all four ranges, switches,
saturation).  ``fluxcal apply`` runs in a child process; its peak RSS is read from
the kernel's high-water mark ``VmHWM`` of ``/proc/<pid>/status`` (polled until it
exits; it counts only the child's own address space after ``exec``), cross-checked with
``getrusage(RUSAGE_CHILDREN).ru_maxrss`` (valid because the L0 is built in a separate child,
so this parent stays small at the fork), and the output's record count is checked against
the input's.  Not part of the unit suite (it takes minutes).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))


def build_l0(path: Path, size_bytes: int) -> int:
    from fluxcal.simulate.telemetry import simulate_telemetry, write_l0_cdf

    n = size_bytes // 29
    piece = simulate_telemetry(1 << 20, seed=5)
    reps = -(-n // piece.time_ns.size)
    dt = np.int64(31_250_000)
    t = piece.time_ns[0] + np.arange(n, dtype=np.int64) * dt
    digits = np.tile(piece.digits.astype(np.int32), (reps, 1))[:n]
    rng = np.tile(piece.range.astype(np.int8), reps)[:n]
    temp = np.tile(piece.temperature_C, reps)[:n]
    write_l0_cdf(path, time_ns=t, range_index=rng, digits=digits, temperature_C=temp)
    return n


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size-gib", type=float, default=2.0)
    ap.add_argument("--out-format", default="nc", choices=("nc", "csv", "cdf"))
    ap.add_argument("--chunk-size", type=int, default=1 << 18)
    ap.add_argument("--folder", default="/tmp/fluxcal-mem")
    ap.add_argument("--keep", action="store_true", help="keep the L0 and L1 files")
    args = ap.parse_args(argv)
    from fluxcal.simulate.telemetry import true_calibration, write_calibration_files

    folder = Path(args.folder)
    folder.mkdir(parents=True, exist_ok=True)
    l0 = folder / "big_l0.cdf"
    size = int(args.size_gib * 2**30)
    t0 = time.perf_counter()
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    if not l0.exists() or abs(l0.stat().st_size - size) > 2**20:
        code = (f"import sys; sys.path.insert(0, {str(ROOT / 'benchmarks')!r}); import pipeline_memory as m; "
                f"m.build_l0(__import__('pathlib').Path({str(l0)!r}), {size})")
        subprocess.run([sys.executable, "-c", code], env=env, check=True)
    from fluxcal.pipeline.readers import count_records

    n = count_records(l0)
    t_build = time.perf_counter() - t0
    files = write_calibration_files(folder, true_calibration())
    out = folder / f"big_l1.{args.out_format}"
    cmd = [sys.executable, "-m", "fluxcal", "apply", str(l0), "--ground", str(files["ground"]), "--offsets",
           str(files["offsets"]), "--alignment", str(files["alignment"]), "--out", str(out),
           "--chunk-size", str(args.chunk_size), "--no-progress"]
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    hwm_kib = 0
    status = Path(f"/proc/{p.pid}/status")
    while p.poll() is None:
        try:
            for line in status.read_text().splitlines():
                if line.startswith("VmHWM:"):
                    hwm_kib = max(hwm_kib, int(line.split()[1]))
        except (OSError, ValueError):
            pass
        time.sleep(0.05)
    stdout, stderr = p.communicate()
    wall = time.perf_counter() - t0
    peak_kib = max(hwm_kib, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss if hwm_kib == 0 else 0)
    if p.returncode != 0:
        print(stderr, file=sys.stderr)
        return 1
    summary = json.loads(stdout)
    report = {"l0_bytes": l0.stat().st_size, "l0_GiB": l0.stat().st_size / 2**30, "records": n,
              "records_out": summary["records"], "output": str(out), "output_bytes": out.stat().st_size,
              "chunk_size": args.chunk_size, "peak_rss_MiB": peak_kib / 1024,
              "ru_maxrss_children_MiB": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024, "wall_s": wall,
              "samples_per_s": n / wall, "build_s": t_build, "flagged": summary["flagged"]}
    print(json.dumps(report, indent=2))
    if not args.keep:
        out.unlink(missing_ok=True)
    return 0 if summary["records"] == n and peak_kib < 2**20 else 1


if __name__ == "__main__":
    sys.exit(main())
