"""The pipeline kernel's engines side by side (issue 20): ``apply`` CDF→CDF against its I/O floor, and start-up.

Usage::

    .venv/bin/python benchmarks/bench_engines.py [--engines compiled,numba] [--sizes 1e4,2e5,2e6] [--reps 3]

For each size, one L0 CDF (``bench_io._l0``: a simulated piece tiled in time) is calibrated by
``fluxcal apply --engine E`` for every engine, alternated with ``benchmarks/io_floor.py`` on the same file
(each a fresh process, one untimed round first, then the min of ``--reps`` rounds); the ratio is
fluxcal / floor.  Start-up: ``fluxcal apply`` on a 100-record file (min of ``--reps`` + 2), and
``python -X importtime`` of the same command: the summed self time of all imports and of numba's.
The load (``/proc/loadavg``) before and after each group is printed with its rows: the machine may be
shared.  One JSON row per line on stdout.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import bench_io  # noqa: E402  (the helpers of the I/O benchmark: L0 files, timed children)


def _load() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "?"


def _imports(cmd: list[str]) -> dict[str, float]:
    """``-X importtime`` of ``cmd`` (a ``python -m fluxcal`` command): seconds of all imports' self time,
    of numba's package and below, and whether numba was imported at all."""
    p = subprocess.run([cmd[0], "-X", "importtime", *cmd[1:]], env=bench_io._env(), capture_output=True, text=True)
    total = nb = 0.0
    seen = False
    for line in p.stderr.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+\d+ \|(\s*)(\S+)", line)
        if m:
            us, name = int(m.group(1)), m.group(3)
            total += us
            if name == "numba" or name.startswith("numba."):
                nb += us
                seen = True
    return {"imports_s": round(total / 1e6, 3), "numba_imports_s": round(nb / 1e6, 3), "numba_imported": seen}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--engines", default="compiled,numba")
    ap.add_argument("--sizes", default="1e4,2e5,2e6")
    ap.add_argument("--reps", type=int, default=3)
    a = ap.parse_args(argv)
    engines = a.engines.split(",")
    from fluxcal.simulate.telemetry import true_calibration, write_calibration_files

    with tempfile.TemporaryDirectory(prefix="fluxcal-bench-engines-") as tmp:
        d = Path(tmp)
        files = write_calibration_files(d, true_calibration())
        cal = ["--ground", str(files["ground"]), "--offsets", str(files["offsets"]), "--alignment",
               str(files["alignment"]), "--no-progress", "--overwrite"]
        floor = [sys.executable, str(HERE / "io_floor.py")]
        for n in (int(float(s)) for s in a.sizes.split(",")):
            l0 = bench_io._l0(d, n, "cdf")
            cmds = [[*floor, str(l0), str(d / "floor.cdf")]]
            cmds += [bench_io._fluxcal("apply", str(l0), *cal, "--engine", e, "--out", str(d / f"{e}.cdf"))
                     for e in engines]
            before = _load()
            best = bench_io._alternate(cmds, reps=a.reps)
            load = f"{before} -> {_load()}"
            for e, s in zip(engines, best[1:]):
                print(json.dumps({"name": f"apply CDF->CDF, {n:.0e} records", "engine": e, "seconds": round(s, 3),
                                  "floor_seconds": round(best[0], 3), "ratio": round(s / best[0], 3),
                                  "load": load}), flush=True)
            l0.unlink()
        tiny = bench_io._l0(d, 100, "cdf")
        cmds = [bench_io._fluxcal("apply", str(tiny), *cal, "--engine", e, "--out", str(d / f"t{e}.cdf"))
                for e in engines]
        before = _load()
        best = bench_io._alternate(cmds, reps=a.reps + 2)
        load = f"{before} -> {_load()}"
        for e, s, c in zip(engines, best, cmds):
            print(json.dumps({"name": "start-up: apply on 100 records", "engine": e, "seconds": round(s, 3),
                              **_imports(c), "load": load}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
