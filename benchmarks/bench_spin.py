"""Benchmark of the spin calibration (fluxcal.spin), against the cost of reading its input.

``spin fit`` on 24 h of 1 Hz simulated spinner data (86,400 samples, 15 s spin; quick: 6 h): reading
the CSV with fluxcal's checked reader, unwrapping the phase, the harmonic bins, the moments, the
long-run covariances and the natural-field fit of ``O_z``.  Baseline, same run: ``pandas.read_csv``
of the same file (the floor any tool pays to see the data).  ``spin gradiometry`` (both sensors,
scalar κ) against reading the two files with pandas.

``ratio`` = baseline_seconds / seconds (below 1: the fit costs more than reading the file).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import best_of as _best


def run(quick: bool = False) -> list[dict]:
    import pandas as pd

    from fluxcal.simulate.spinner import simulate_spinner, write_spin_csv
    from fluxcal.spin import fit_gradiometry, fit_spin, read_spin_data, unwrap_phase

    hours = 6 if quick else 24
    sim = simulate_spinner(hours=hours, spin_period_s=15.0, seed=1)
    with tempfile.TemporaryDirectory() as d:
        paths = {}
        for name in ("outboard", "inboard"):
            paths[name] = Path(d) / f"{name}.csv"
            write_spin_csv(paths[name], sim.time, sim.m[name], sim.phase_deg)

        def fit() -> None:
            s = read_spin_data(paths["outboard"])
            fit_spin(s.time, s.phase_deg, s.b)

        def grad() -> None:
            o, i = read_spin_data(paths["outboard"]), read_spin_data(paths["inboard"])
            sec = (o.time - o.time[0]).astype("int64") * 1e-9
            fit_gradiometry(o.b, i.b, phase_rad=unwrap_phase(sec, o.phase_deg)[0], static=False)

        ours = _best(fit)
        floor = _best(lambda: pd.read_csv(paths["outboard"]))
        g_ours = _best(grad)
        g_floor = _best(lambda: [pd.read_csv(paths[n]) for n in paths])
    n = sim.time.size
    return [{"name": f"spin fit ({hours} h at 1 Hz, {n} samples, 15 s spin)", "seconds": ours,
             "baseline": "pandas.read_csv of the same file", "baseline_seconds": floor, "ratio": floor / ours,
             "note": "read + phase + bins + moments + long-run covariances + O_z natural-field fit"},
            {"name": f"spin gradiometry (2 x {n} samples, scalar kappa)", "seconds": g_ours,
             "baseline": "pandas.read_csv of both files", "baseline_seconds": g_floor, "ratio": g_floor / g_ours,
             "note": "read both + despun instrumental-variables fit + long-run covariance"}]


if __name__ == "__main__":  # pragma: no cover
    for row in run(quick=False):
        print(row)
