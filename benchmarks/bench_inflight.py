"""Benchmark of the in-flight alignment: a mission of 10,000 SAM-C events fitted.

Timed: the separation of every coil run (regression on the current with a cubic background)
plus the nonlinear fit of every event alone and of all events jointly, from in-memory
samples (2 × 576 samples per event, 11.5 million samples).  Baseline, measured in the same run:
a naive fit of each event's raw samples with ``scipy.optimize.least_squares`` (29 parameters:
the 5 alignment parameters and the 24 background coefficients, finite-difference Jacobian),
on a subset of events, extrapolated linearly to the same number of events.
A second row times the batched Levenberg-Marquardt alone (per-event and joint fits of the
separated signals) against ``scipy.optimize.least_squares`` called once per event on the same
separated signals (a subset, extrapolated).
``ratio`` = baseline_seconds / seconds (the speed-up).
"""

from __future__ import annotations

import time

import numpy as np


def _naive_event(cols: dict, sel: np.ndarray, fields: dict, pos: np.ndarray, degree: int) -> np.ndarray:
    from scipy.optimize import least_squares

    from fluxcal.geometry import rotation_and_derivatives
    from fluxcal.inflight.separate import legendre_basis

    t = cols["time_s"][sel]
    cur = cols["current_A"][sel]
    b = np.stack([cols["bx"][sel], cols["by"][sel], cols["bz"][sel]], axis=1)
    coil = cols["coil"][sel]
    masks = [coil == c for c in ("A", "B")]
    bases = []
    for m in masks:
        tt = t[m]
        tau = 2 * (tt - tt[0]) / (tt[-1] - tt[0]) - 1
        bases.append(legendre_basis(tau, degree))
    nb = degree + 1

    def resid(p: np.ndarray) -> np.ndarray:
        r, _ = rotation_and_derivatives(p[None, :3])
        pt = pos + np.array([p[3], 0.0, p[4]])
        out = []
        for ci, (c, m) in enumerate(zip(("A", "B"), masks)):
            bc, _ = fields[c](pt[None, :])
            pred = cur[m, None] * (r[0] @ bc[0])[None, :]
            coef = p[5 + ci * 3 * nb: 5 + (ci + 1) * 3 * nb].reshape(nb, 3)
            out.append((b[m] - pred - bases[ci] @ coef).ravel())
        return np.concatenate(out)

    return least_squares(resid, np.zeros(5 + 6 * nb), method="trf").x


def _scipy_signals(ev, e: int, fields: dict, pos: np.ndarray) -> np.ndarray:
    from scipy.optimize import least_squares

    from fluxcal.inflight import forward

    w = np.linalg.cholesky(np.linalg.inv(ev.cov[e]))
    idx = [0, 1, 2, 3, 5]

    def resid(q: np.ndarray) -> np.ndarray:
        p = np.zeros((1, 6))
        p[0, idx] = q
        f, _ = forward(p, fields, ev.coils, pos, np.zeros(3))
        return np.einsum("cji,cj->ci", w, ev.s[e] - f[0]).ravel()

    return least_squares(resid, np.zeros(5)).x


def run(quick: bool = False) -> list[dict]:
    from fluxcal.inflight import build_event_set, coil_fields, fit_alignment
    from fluxcal.profile import load_profile
    from fluxcal.simulate.samc import simulate_samc

    n_events = 1000 if quick else 10_000
    n_base = 5 if quick else 20
    prof = load_profile("selene-lmag")
    t0 = time.perf_counter()
    sim = simulate_samc(n_events, seed=2026)
    t_sim = time.perf_counter() - t0
    c = sim.columns
    fields = coil_fields(prof)
    t0 = time.perf_counter()
    ev = build_event_set(c["event"], c["coil"], c["time_s"], c["current_A"], sim.b,
                         {k: v.max_current_A for k, v in prof.coils.items()}, utc=c["utc"])
    t_sep = time.perf_counter() - t0
    fit = fit_alignment(ev, fields, prof.position_m, prof.attitude_deg)
    t_fit = time.perf_counter() - t0
    # baseline on a subset, extrapolated
    t0 = time.perf_counter()
    nper = 2 * 576
    for e in range(n_base):
        _naive_event(c, slice(e * nper, (e + 1) * nper), fields, prof.position_m, 3)
    t_base = (time.perf_counter() - t0) * n_events / n_base
    t0 = time.perf_counter()
    fit_alignment(ev, fields, prof.position_m, prof.attitude_deg)
    t_lm = time.perf_counter() - t0
    n_sub = 50 if quick else 500
    t0 = time.perf_counter()
    for e in range(n_sub):
        _scipy_signals(ev, e, fields, prof.position_m)
    t_sub = (time.perf_counter() - t0) * n_events / n_sub
    sig = fit.sigma_dict()
    return [{"name": f"inflight fit {n_events} events (separation + per-event + joint nonlinear fit)",
             "seconds": t_fit, "baseline": f"scipy least_squares per event on raw samples ({n_base} events, "
             f"extrapolated)", "baseline_seconds": t_base, "ratio": t_base / t_fit,
             "note": f"separation {t_sep:.2f} s, simulation {t_sim:.2f} s (not timed); converged={fit.converged}; "
                     f"joint sigma beta {sig['beta_deg']:.4f} deg; target < 60 s"},
            {"name": f"inflight batched LM alone, {n_events} events + joint", "seconds": t_lm,
             "baseline": f"scipy least_squares per event on the separated signals ({n_sub} events, extrapolated)",
             "baseline_seconds": t_sub, "ratio": t_sub / t_lm, "note": "same data, same 5 parameters"}]


if __name__ == "__main__":
    for row in run():
        print(row)
