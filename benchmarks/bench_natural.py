"""Benchmark of natural-field calibration (fluxcal.natural).

1. ``offset inflight``: ``estimate_offsets`` (Belcher, 600 s intervals, sandwich covariances,
   selection, combination) on 24 h of 1 Hz simulated solar wind (86,400 samples; quick: 6 h).
   Baseline, same run: ``scipy.optimize.minimize`` (Nelder–Mead) of ``var|B − O|`` on every
   interval, the textbook way of writing the same estimator without the Gauss–Newton step.
2. ``scalar fit``: ``fit_scalar`` (analytic Jacobian, column-scaled Levenberg–Marquardt, long-run covariance)
   on 20,000 simulated samples (quick: 5,000).  Baseline: ``scipy.optimize.least_squares`` with a
   finite-difference Jacobian from the same start, covariance from its final Jacobian.

3. ``scalar fit`` with all nine free (``tolerance_nT=1e9``) on the real Conrad WIC 10 s means in
   ``tests/data`` (34,558 samples; quick: every 4th).  Baseline: ``scipy.optimize.least_squares``
   (``trf``, ``x_scale="jac"``, the same analytic Jacobian); the note compares the two minima.

``ratio`` = baseline_seconds / seconds (the speed-up).
"""

from __future__ import annotations

import time

import numpy as np


def run(quick: bool = False) -> list[dict]:
    from scipy.optimize import least_squares, minimize

    from fluxcal.natural.davis_smith import estimate_offsets, split_intervals
    from fluxcal.natural.scalar import NOMINAL, fit_scalar, scalar_jacobian, scalar_residuals
    from fluxcal.simulate.scalar import simulate_scalar
    from fluxcal.simulate.solarwind import simulate_solar_wind

    rows = []
    hours = 6 if quick else 24
    sw = simulate_solar_wind(duration_s=hours * 3600, compressibility=0.02, seed=1)
    t0 = time.perf_counter()
    res = estimate_offsets(sw.seconds, sw.b_meas, 600.0)
    ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    base = []
    for idx in split_intervals(sw.seconds, 600.0):
        b = sw.b_meas[idx]
        sol = minimize(lambda o, b=b: np.var(np.linalg.norm(b - o, axis=1)), np.zeros(3), method="Nelder-Mead",
                       options={"xatol": 1e-6, "fatol": 1e-12, "maxiter": 4000})
        base.append(sol.x)
    base_mean = np.mean(base, axis=0)
    bsec = time.perf_counter() - t0
    rows.append({"name": f"offset inflight ({hours} h at 1 Hz, {len(res.intervals)} intervals)", "seconds": ours,
                 "baseline": "scipy Nelder-Mead of var|B-O| per interval", "baseline_seconds": bsec,
                 "ratio": bsec / ours,
                 "note": f"max |ours - baseline| = {np.max(np.abs(res.offset_nT - base_mean)):.2g} nT "
                         f"(ours also gives covariances and selection)"})
    n = 5000 if quick else 20000
    d = simulate_scalar(n, seed=2)
    t0 = time.perf_counter()
    fit = fit_scalar(d.r, d.f)
    ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = least_squares(lambda p: scalar_residuals(p, d.r, d.f), np.array(NOMINAL),
                        x_scale=np.array([1e-3] * 3 + [1.0] * 3 + [1e-2] * 3))
    j = sol.jac
    np.linalg.inv(j.T @ j)
    bsec = time.perf_counter() - t0
    rows.append({"name": f"scalar fit ({n} samples, 9 parameters)", "seconds": ours,
                 "baseline": "scipy least_squares, finite-difference Jacobian", "baseline_seconds": bsec,
                 "ratio": bsec / ours,
                 "note": f"max |ours - baseline| / sigma = {np.max(np.abs(fit.parameters - sol.x) / fit.sigma):.2g}"})
    rows.append(_all_free_real(quick, fit_scalar, scalar_residuals, scalar_jacobian, np.array(NOMINAL), least_squares))
    return rows


def _all_free_real(quick: bool, fit_scalar, scalar_residuals, scalar_jacobian, p0, least_squares) -> dict:
    """Row 3: every parameter free on a real observatory record, against scipy's trust-region solver."""
    import warnings
    from pathlib import Path

    z = np.load(Path(__file__).resolve().parent.parent / "tests" / "data" / "conrad_wic_2024-05-09_12_10s_means.npz")
    a = (z["base_nT"][None, :] + z["deviation_nT"].astype(float))[:: 4 if quick else 1]
    r, f = a[:, :3], a[:, 3]
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_scalar(r, f, tolerance_nT=1e9)
    ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = least_squares(lambda p: scalar_residuals(p, r, f), p0, jac=lambda p: scalar_jacobian(p, r), method="trf",
                        x_scale="jac")
    bsec = time.perf_counter() - t0
    c_ours, c_base = float(fit.residuals @ fit.residuals), float(sol.fun @ sol.fun)
    return {"name": f"scalar fit, all nine free, real Conrad 10 s means ({f.size} samples)", "seconds": ours,
            "baseline": "scipy least_squares trf, x_scale=jac, analytic Jacobian", "baseline_seconds": bsec,
            "ratio": bsec / ours,
            "note": f"cost {c_ours:.6g} vs {c_base:.6g} nT^2 (relative {(c_ours - c_base) / c_base:.1e}); "
                    f"max |ours - baseline| / sigma = {np.max(np.abs(fit.parameters - sol.x) / fit.sigma):.2g}; "
                    f"ours includes the covariance and the drift test"}


if __name__ == "__main__":  # pragma: no cover
    for row in run(quick=False):
        print(row)
