"""Cost against data length of the newer fits (issue 25): ``spin fit`` and the all-free ``scalar fit``.

Usage::

    .venv/bin/python benchmarks/bench_scaling.py [--hours 1,6,24,168] [--json OUT.json]

(through ``benchmarks/run.py`` the lengths are 1 h and 6 h, quick: 1 h; 720 h = 30 days of 1 Hz data
is ``--hours 720``, a few minutes and ~1 GiB.)  Each row is best of 3 in one process, with the
1-minute load average beside it:

* ``spin fit`` (``read_spin_data`` + ``fit_spin``: phase, harmonic bins, moments, long-run covariances,
  ``O_z``) on simulated 1 Hz spinner data (15 s spin) written as CSV.  Baseline, same run and file:
  ``pandas.read_csv`` (the floor any tool pays to see the data).
* the all-free ``scalar fit`` (``fit_scalar``: nine parameters, analytic Jacobian, Levenberg–Marquardt,
  long-run covariance, drift/step test) on ``simulate_scalar`` of the same number of samples.
  Baseline, same run: one evaluation of the residuals and the Jacobian at the nominal parameters
  (``scalar_residuals`` + ``scalar_jacobian``): the cost of one Gauss–Newton step's inputs.

``ratio`` = seconds / baseline_seconds; ``per_sample_us`` shows whether the cost grows linearly
(constant per-sample cost) with the length.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import best_of as _best


def _load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def spin_row(hours: float, folder: Path, repeat: int = 3) -> dict:
    import pandas as pd

    from fluxcal.simulate.spinner import simulate_spinner, write_spin_csv
    from fluxcal.spin import fit_spin, read_spin_data

    sim = simulate_spinner(hours=hours, spin_period_s=15.0, seed=1)
    path = folder / f"spin_{hours:g}h.csv"
    write_spin_csv(path, sim.time, sim.m["outboard"], sim.phase_deg)
    n = sim.time.size
    del sim
    load0 = _load()

    def fit() -> None:
        s = read_spin_data(path)
        fit_spin(s.time, s.phase_deg, s.b)

    ours = _best(fit, repeat)
    floor = _best(lambda: pd.read_csv(path), repeat)
    path.unlink()
    return {"name": f"spin fit, {hours:g} h at 1 Hz ({n} samples)", "seconds": ours,
            "baseline": "pandas.read_csv of the same CSV", "baseline_seconds": floor, "ratio": ours / floor,
            "per_sample_us": 1e6 * ours / n, "note": f"load {load0:.1f}-{_load():.1f}"}


def scalar_row(hours: float, repeat: int = 3) -> dict:
    from fluxcal.natural.scalar import NOMINAL, fit_scalar, scalar_jacobian, scalar_residuals
    from fluxcal.simulate.scalar import simulate_scalar

    n = int(hours * 3600)
    d = simulate_scalar(n, seed=2)
    p0 = np.array(NOMINAL, float)
    load0 = _load()

    iterations = []

    def fit() -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            iterations.append(fit_scalar(d.r, d.f).iterations)

    ours = _best(fit, repeat)
    floor = _best(lambda: (scalar_residuals(p0, d.r, d.f), scalar_jacobian(p0, d.r)), repeat)
    return {"name": f"scalar fit, all free, {hours:g} h at 1 Hz ({n} samples)", "seconds": ours,
            "baseline": "one residual + Jacobian evaluation", "baseline_seconds": floor, "ratio": ours / floor,
            "per_sample_us": 1e6 * ours / n,
            "note": f"{iterations[-1]} iterations (covariance, drift test and block check included); "
                    f"load {load0:.1f}-{_load():.1f}"}


def run(quick: bool = False, hours: tuple[float, ...] | None = None) -> list[dict]:
    hours = hours or ((1.0,) if quick else (1.0, 6.0))
    rows = []
    with tempfile.TemporaryDirectory(prefix="fluxcal-scaling-") as tmp:
        for h in hours:
            rows.append(spin_row(h, Path(tmp)))
            rows.append(scalar_row(h))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hours", default="1,6,24,168", help="data lengths in hours, comma-separated")
    ap.add_argument("--json", default=None, help="also write the rows as JSON")
    a = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="fluxcal-scaling-") as tmp:
        for h in (float(x) for x in a.hours.split(",")):
            for r in (spin_row(h, Path(tmp)), scalar_row(h)):
                rows.append(r)
                print(f"| {r['name']} | {r['seconds']:.3f} s | {r['baseline']} {r['baseline_seconds']:.3f} s "
                      f"| {r['ratio']:.1f} | {r['per_sample_us']:.2f} µs | {r['note']} |", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
