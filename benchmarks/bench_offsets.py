"""Benchmark of the zero-offset area (fluxcal.offsets).

1. ``three-range offset fit``: :func:`fluxcal.offsets.fit_offsets` (block means, iterated
   per-axis weights, leverage dof, identifiability check) on the default simulated flips
   (ranges 0-2, 12 orientations, 8 temperature steps, 32 readings: 9,216 samples).  Baseline,
   measured in the same run: ``scipy.linalg.lstsq`` on the raw samples with the same 9 unknowns
   (sample-level design, i.i.d. covariance: the naive analysis whose false-alarm rate is wrong).
2. ``sensitivity sweep``: :func:`fluxcal.offsets.sensitivity_vs_temperature` on the default
   sweep (11 steps x 3 levels x 64 readings).  Baseline: ``scipy.stats.linregress`` per step and
   axis on the raw readings (responses only, no diagnosis).

``ratio`` = baseline_seconds / seconds (the speed-up).
"""

from __future__ import annotations

import time

import numpy as np


def _timeit(fn, reps: int) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps


def run(quick: bool = False) -> list[dict]:
    from scipy import linalg, stats

    from fluxcal.offsets import design_matrix, fit_offsets, sensitivity_vs_temperature
    from fluxcal.offsets.model import orientation_array
    from fluxcal.profile import load_profile
    from fluxcal.simulate.shield import simulate_sensitivity, simulate_shield

    prof = load_profile("selene-lmag")
    reps = 3 if quick else 20
    data, truth = simulate_shield(prof, seed=1, samples_per_block=8 if quick else 32)
    parts = []
    for r in (0, 1, 2):
        s = data.range == r
        parts.append((data.digits[s] * truth.sensitivity[r], orientation_array(data.orientation[s], data.orientations),
                      data.temperature_C[s], data.block[s]))

    def ours() -> None:
        for y, o, t, b in parts:
            fit_offsets(y, o, t, b, c_eps=truth.c_eps)

    def base() -> None:
        for y, o, t, _ in parts:
            x = design_matrix(o, t, truth.c_eps).reshape(-1, 9)
            coef = linalg.lstsq(x, y.ravel())[0]
            s2 = float(np.sum((y.ravel() - x @ coef) ** 2)) / (x.shape[0] - 9)
            np.linalg.inv(x.T @ x) * s2

    t_ours, t_base = _timeit(ours, reps), _timeit(base, reps)
    rows = [{"name": "three-range offset fit", "seconds": t_ours,
             "baseline": "scipy.linalg.lstsq on raw samples, i.i.d. covariance", "baseline_seconds": t_base,
             "ratio": t_base / t_ours, "note": f"{data.range.size} samples; ratio = baseline / ours"}]

    sweep, _ = simulate_sensitivity(prof, seed=1, samples_per_block=16 if quick else 64)
    a0 = prof.ranges[0].sensitivity

    def ours_s() -> None:
        sensitivity_vs_temperature(sweep.temperature_C, sweep.applied_nT, sweep.digits, a0, truth.c_eps)

    def base_s() -> None:
        for t in np.unique(sweep.temperature_C):
            sel = sweep.temperature_C == t
            for k in range(3):
                stats.linregress(sweep.applied_nT[sel], sweep.digits[sel, k])

    t_ours, t_base = _timeit(ours_s, reps), _timeit(base_s, reps)
    rows.append({"name": "sensitivity sweep with diagnosis", "seconds": t_ours,
                 "baseline": "scipy.stats.linregress per step and axis (no diagnosis)", "baseline_seconds": t_base,
                 "ratio": t_base / t_ours, "note": f"{sweep.temperature_C.size} readings"})
    return rows


if __name__ == "__main__":
    for row in run(quick=False):
        print(row)
