"""Adjusted data (issue 23): ``fluxcal apply VARIO.sec --calibration ADJUSTED.json --out ADJ.sec`` on a month of
one-second variometer data (2,592,000 samples, HEZF, 184 MB of IAGA-2002) against reading and writing the same
file with plain pandas: ``pandas.read_csv`` (C parser, whitespace-separated, header lines skipped, times by
``pandas.to_datetime`` with the format given) and ``DataFrame.to_csv`` of the same rows (dates, times and the four
values with two decimals). ratio = apply / that floor (1: fluxcal's apply costs what the bare I/O costs).

Each command is a fresh process (``python -m fluxcal ...``, ``python -c ...``), run alternately with its
floor, the minimum of the repetitions kept. The input is written once by fluxcal's IAGA-2002 writer from a
seeded random walk (``--quick``: one day, 86,400 samples); the state is USGS's ``adjbou_state_.json``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
STATE = ROOT / "tests" / "data" / "observatory" / "usgs-bou" / "adjbou_state_.json"

_FLOOR = r"""
import sys, pandas as pd
src, out, skip = sys.argv[1], sys.argv[2], int(sys.argv[3])
df = pd.read_csv(src, sep=r"\s+", skiprows=skip, header=None, engine="c",
                 names=["date", "time", "doy", "h", "e", "z", "f"])
t = pd.to_datetime(df["date"] + " " + df["time"], format="%Y-%m-%d %H:%M:%S.%f")
df.to_csv(out, sep=" ", header=False, index=False, float_format="%.2f")
"""


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _time(cmd: list[str], out: Path) -> float:
    out.unlink(missing_ok=True)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=_env())
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:4])} ... failed ({p.returncode}): {p.stderr[-300:]}")
    return wall


def _vario(folder: Path, n: int) -> tuple[Path, int]:
    from fluxcal.io.geomag import GeomagSeries
    from fluxcal.io.iaga2002 import write_iaga2002

    rng = np.random.default_rng(23)
    t = np.datetime64("2020-05-01T00:00:00", "ns") + np.arange(n) * np.timedelta64(1, "s")
    base = {"H": 20800.0, "E": -80.0, "Z": 47300.0, "F": 52250.0}
    el = {k: np.round(v + np.cumsum(rng.normal(0.0, 0.05, n)), 2) for k, v in base.items()}
    el["H"][rng.integers(0, n, n // 1000)] = np.nan  # one sample in a thousand missing
    header = {"Format": "IAGA-2002", "Source of Data": "fluxcal benchmark", "Station Name": "Boulder",
              "IAGA Code": "BOU", "Geodetic Latitude": "40.137", "Geodetic Longitude": "254.763", "Elevation": "1682",
              "Reported": "HEZF", "Sensor Orientation": "HDZF", "Digital Sampling": "0.01 second",
              "Data Interval Type": "1-second", "Data Type": "variation"}
    path = folder / "BOU202005vsec.sec"
    write_iaga2002(path, GeomagSeries(t, el, header, ("seeded random walk, 1 s",), ("H", "E", "Z", "F")))
    return path, len(header) + 2  # header lines, one comment, the column line


def run(quick: bool = False) -> list[dict]:
    n = 86_400 if quick else 30 * 86_400
    reps = 1 if quick else 2
    d = Path(tempfile.mkdtemp(prefix="fluxcal-bench-obs-"))
    try:
        vario, skip = _vario(d, n)
        state = d / "adjbou_state_.json"
        shutil.copy(STATE, state)
        apply_cmd = [sys.executable, "-m", "fluxcal", "apply", str(vario), "--calibration", str(state),
                     "--out", str(d / "adj.sec")]
        floor_cmd = [sys.executable, "-c", _FLOOR, str(vario), str(d / "floor.txt"), str(skip)]
        _time(apply_cmd, d / "adj.sec")  # warm: bytecode, page cache
        best_apply, best_floor = float("inf"), float("inf")
        for _ in range(reps):
            best_apply = min(best_apply, _time(apply_cmd, d / "adj.sec"))
            best_floor = min(best_floor, _time(floor_cmd, d / "floor.txt"))
        mb = vario.stat().st_size / 1e6
    finally:
        shutil.rmtree(d, ignore_errors=True)
    return [{"name": f"apply IAGA-2002 -> IAGA-2002 adjusted, {n:,} samples ({mb:.0f} MB)", "seconds": best_apply,
             "baseline": "pandas read_csv + to_csv of the same file", "baseline_seconds": best_floor,
             "ratio": best_apply / best_floor, "note": f"min of {reps}, fresh processes; ratio = apply / floor"}]


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        print(row)
