"""Benchmark of the ground calibration (fluxcal.ground).

Timed on the default simulated SELENE campaign (four ranges, three setups, Table 2 levels,
64 samples per level: 16,128 samples):

1. ``four-range fit``: the whole fit with covariance, linearity and the average
   (``GroundFitter().fit``).  Baseline, measured in the same run: ``scipy.optimize.least_squares``
   on the raw samples of each range with the 15 parameters plus one intercept per run and axis
   (27) as unknowns and a finite-difference Jacobian (covariance from its final Jacobian).
2. ``1000 bootstrap resamples``: the residual bootstrap of every range (4 × 1000 refits, batched
   Gauss-Newton).  Baseline: the same resamples refitted one at a time with
   ``scipy.optimize.least_squares`` on the slopes (finite-difference Jacobian), timed on a subset
   and extrapolated linearly (the note says how many).

``ratio`` = baseline_seconds / seconds (the speed-up).
"""

from __future__ import annotations

import time

import numpy as np


def _naive_range(camp, r: int) -> np.ndarray:
    from scipy.optimize import least_squares

    from fluxcal.ground.model import slope_matrices

    rd = camp.ranges[r]
    run = rd.setup * 3 + rd.coil_axis
    y = rd.digits.astype(float)
    b = rd.applied_nT
    ks = camp.ks
    a0 = camp.profile.ranges[r].sensitivity

    def resid(q: np.ndarray) -> np.ndarray:
        g = slope_matrices(q[:15], ks)
        c = q[15:].reshape(9, 3)
        return (y - c[run] - g[rd.setup, :, rd.coil_axis] * b[:, None]).ravel()

    c0 = np.stack([y[run == k].mean(axis=0) for k in range(9)])
    x0 = np.concatenate([a0, np.zeros(12), c0.ravel()])
    sol = least_squares(resid, x0, x_scale=np.concatenate([a0, np.full(12, 1e-3), np.full(27, 10.0)]))
    j = sol.jac
    s2 = (sol.fun @ sol.fun) / (sol.fun.size - sol.x.size)
    return np.linalg.pinv(j.T @ j) * s2


def run(quick: bool = False) -> list[dict]:
    from scipy.optimize import least_squares

    from fluxcal.ground import GroundFitter, fit_range
    from fluxcal.ground.model import slope_matrices
    from fluxcal.ground.solver import level_means, line_fits
    from fluxcal.simulate.ground import simulate_ground

    rows = []
    sim = simulate_ground(seed=1, samples_per_level=16 if quick else 64)
    camp = sim.campaign()
    n = sum(rd.digits.shape[0] for rd in camp.ranges.values())
    GroundFitter().fit(camp)                      # warm-up (imports, caches)
    reps = 3 if quick else 10
    t0 = time.perf_counter()
    for _ in range(reps):
        GroundFitter().fit(camp)
    ours = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for r in camp.ranges:
        _naive_range(camp, r)
    base = time.perf_counter() - t0
    rows.append({"name": "four-range fit with covariance", "seconds": ours,
                 "baseline": "scipy least_squares, raw samples, 42 unknowns, finite-difference Jacobian",
                 "baseline_seconds": base, "ratio": base / ours,
                 "note": f"{n} samples, 4 ranges x 3 setups; ratio = baseline / ours"})

    nb = 100 if quick else 1000
    t0 = time.perf_counter()
    for r in camp.ranges:
        fit_range(camp, r, bootstrap=nb, random_state=0)
    ours_b = time.perf_counter() - t0
    # baseline: one resample at a time with least_squares on the slopes of range 1
    rd = camp.ranges[1]
    lm = level_means(rd.setup, rd.coil_axis, rd.applied_nT, rd.digits)
    fit = fit_range(camp, 1)
    sub = 10 if quick else 50
    rng = np.random.default_rng(0)
    g = slope_matrices(fit.params, camp.ks)
    sl = line_fits(lm.run, lm.b, lm.y, 3)
    c = sl.ybar - g * sl.bbar
    rs, rj = lm.run // 3, lm.run % 3
    pred = c[rs, :, rj] + g[rs, :, rj] * lm.b[:, None]
    res = lm.y - pred
    t0 = time.perf_counter()
    for _ in range(sub):
        ystar = pred + res[rng.integers(0, res.shape[0], res.shape), np.arange(3)]
        s2 = line_fits(lm.run, lm.b, ystar, 3)
        w = np.sqrt(s2.sbb) / fit.noise_digits[None, :, None]

        def f(q: np.ndarray, s2=s2, w=w) -> np.ndarray:
            return ((s2.g - slope_matrices(q, camp.ks)) * w).ravel()

        least_squares(f, fit.params, x_scale=np.concatenate([fit.params[:3], np.full(12, 1e-3)]))
    base_b = (time.perf_counter() - t0) / sub * nb * len(camp.ranges)
    rows.append({"name": f"{nb} bootstrap resamples x 4 ranges", "seconds": ours_b,
                 "baseline": "scipy least_squares per resample (finite-difference Jacobian)",
                 "baseline_seconds": base_b, "ratio": base_b / ours_b,
                 "note": f"baseline timed on {sub} resamples of range 1 and extrapolated to {nb} x 4; "
                         "ratio = baseline / ours"})
    return rows


if __name__ == "__main__":  # pragma: no cover
    for row in run():
        print(row)
