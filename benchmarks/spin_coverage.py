"""Seeded Monte Carlo coverage of ``fluxcal spin fit`` (issue 22, item 4).

Each seed draws a simulated spinner (``fluxcal.simulate.spinner``, outboard sensor, 1 Hz, with jitter,
gaps and a drifting period) with a compressive fraction in 0-20 %, a spin period in 3-20 s and a
length of 1-24 h (log-uniform), fits it with :func:`fluxcal.spin.fit_spin`, and counts for every
parameter how often ``|estimate − truth| ≤ 1σ`` and ``≤ 1.96σ`` (nominal 68.3 % and 95 %), over the
seeds where the parameter is determined (the rest are counted as undetermined).  The truth of the
offsets is the effective offset ``O + K⟨D⟩`` (a static spacecraft field is an offset to one sensor).

``--volume`` prints instead the data volume needed for a given sigma: the median one-sigma of
``O_x``, ``O_y`` and ``O_z`` over 4 seeds per spin period (3, 10, 20 s) and length (0.25-24 h), at a
compressive fraction of 2 %.

Run: ``.venv/bin/python benchmarks/spin_coverage.py [--seeds 200] [--out FILE.json] [--volume]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from fluxcal.simulate.spinner import simulate_spinner
from fluxcal.spin import NAMES, fit_spin


def draw(seed: int) -> dict:
    """The settings of one seed (its own generator, independent of the simulation's)."""
    r = np.random.default_rng(10_000 + seed)
    return {"compressive_fraction": float(r.uniform(0.0, 0.2)), "spin_period_s": float(r.uniform(3.0, 20.0)),
            "hours": float(np.exp(r.uniform(np.log(1.0), np.log(24.0))))}


def run_seed(seed: int, **over) -> dict:
    """Simulate and fit one seed; the standardised errors per parameter (NaN where undetermined)."""
    cfg = draw(seed) | over
    sim = simulate_spinner(seed=seed, heater_moment=0.0, **cfg)
    fit = fit_spin(sim.time, sim.phase_deg, sim.m["outboard"])
    iv = fit.intervals[0]
    tr = sim.truth["sensors"]["outboard"]
    truth = dict(tr["effective_offset_nT"]) | dict(tr["matrix"])
    z = {n: (iv.values[n] - truth[n]) / iv.sigmas[n] for n in NAMES}
    return {"seed": seed, **cfg, "z": z, "sigma": dict(iv.sigmas)}


def coverage(rows: list[dict]) -> dict:
    """68 %/95 % coverage per parameter over the rows where it is determined."""
    out = {}
    for n in NAMES:
        z = np.array([r["z"][n] for r in rows], dtype=float)
        ok = np.isfinite(z)
        zz = np.abs(z[ok])
        out[n] = {"determined": int(ok.sum()), "of": len(rows),
                  "cover_68": float(np.mean(zz <= 1.0)) if zz.size else float("nan"),
                  "cover_95": float(np.mean(zz <= 1.96)) if zz.size else float("nan"),
                  "z_rms": float(np.sqrt(np.mean(zz ** 2))) if zz.size else float("nan")}
    return out


#: Lengths (h) and spin periods (s) of the data-volume table.
VOLUME_HOURS = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 24.0)
VOLUME_PERIODS = (3.0, 10.0, 20.0)


def volume(target_nT: float = 0.05, seeds: int = 4) -> int:
    """Print the median sigma of the offsets per spin period and length, and the least length reaching it."""
    print(f"median 1-sigma of the offsets (nT) over {seeds} seeds, compressive fraction 2 %, 1 Hz")
    print(f"{'period s':>8} {'hours':>6} {'O_x':>8} {'O_y':>8} {'O_z':>8} {'O_z det.':>8}")
    for p in VOLUME_PERIODS:
        need: dict[str, float | None] = dict.fromkeys("xyz")
        for h in VOLUME_HOURS:
            rows = [run_seed(500 + s, hours=h, spin_period_s=p, compressive_fraction=0.02) for s in range(seeds)]
            med = {}
            for n in "xyz":
                v = np.array([r["sigma"][n] for r in rows], dtype=float)
                med[n] = float(np.median(v[np.isfinite(v)])) if np.isfinite(v).any() else float("nan")
                if need[n] is None and med[n] <= target_nT and np.isfinite(v).sum() > seeds // 2:
                    need[n] = h
            det = sum(np.isfinite(r["sigma"]["z"]) for r in rows)
            print(f"{p:8.0f} {h:6.2f} {med['x']:8.4f} {med['y']:8.4f} {med['z']:8.4f} {det:>5}/{seeds}")
        print(f"  spin period {p:g} s: {target_nT:g} nT reached after "
              + ", ".join(f"O_{n} {need[n]:g} h" if need[n] is not None else f"O_{n} > 24 h" for n in "xyz"))
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--out", default=None)
    ap.add_argument("--volume", action="store_true", help="print the data-volume table instead")
    a = ap.parse_args(argv)
    if a.volume:
        return volume()
    t0 = time.perf_counter()
    rows = [run_seed(s) for s in range(a.first, a.first + a.seeds)]
    cov = coverage(rows)
    wall = time.perf_counter() - t0
    print(f"spin fit coverage over {a.seeds} seeds (compressive 0-20 %, spin period 3-20 s, 1-24 h, 1 Hz; "
          f"{wall:.0f} s)")
    print(f"{'parameter':>10} {'determined':>11} {'68 %':>7} {'95 %':>7} {'rms z':>7}")
    for n, c in cov.items():
        print(f"{n:>10} {c['determined']:>5}/{c['of']:<5} {100 * c['cover_68']:6.1f}% {100 * c['cover_95']:6.1f}% "
              f"{c['z_rms']:7.3f}")
    if a.out:
        with open(a.out, "w", encoding="utf-8") as fh:
            json.dump({"coverage": cov, "rows": rows}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
