"""The alignment trend's sigma with the variation the kernel cannot follow (issue 24 item 7).

The quick demo's calibration-only sigma was low in range-1 z because the SAM-C trend's sigma was
noise propagation only: with events a quarter orbit apart the smoother cannot follow the mast's
orbital thermal cycle (:mod:`fluxcal.demo_sigma`'s per-term split: alignment pulls 1.17 / 1.24 / 1.11
over 200 simulated days).  :func:`fluxcal.inflight.series.unresolved_variance` adds the events'
scatter about the trend beyond their sigmas.  Exact cross-check against the explicit smoother matrix,
then seeded Monte Carlo coverage with and without such a drift.
"""

from __future__ import annotations

import numpy as np

from fluxcal.inflight.series import _smooth, default_bandwidth, smooth_series, unresolved_variance
from fluxcal.simulate.samc import thermal_response


def _matrix(t: np.ndarray, sigma: np.ndarray, bw: float) -> np.ndarray:
    """The smoother matrix ``L`` (E, E) of one column, by smoothing unit vectors (linear in ``y``)."""
    e = t.size
    return np.stack([smooth_series(t, np.eye(e)[:, i], sigma, bw)[0] for i in range(e)], axis=1)


def test_unresolved_variance_is_the_moment_equation_of_the_smoother_matrix():
    rng = np.random.default_rng(11)
    t = np.sort(rng.uniform(0, 20000, 37))
    sigma = rng.uniform(0.2, 0.5, 37)
    y = 0.3 * np.sign(np.sin(2 * np.pi * t / 3000.0)) + rng.normal(0, sigma)
    bw = default_bandwidth(t)
    L = _matrix(t, sigma, bw)
    tr, ts = smooth_series(t, y, sigma, bw)
    np.testing.assert_allclose(tr, L @ y, atol=1e-12)
    np.testing.assert_allclose(ts, np.sqrt((L ** 2) @ sigma ** 2), rtol=1e-10)
    lii, qi = np.diag(L), (L ** 2).sum(axis=1)
    w = 1 / sigma ** 2
    s2 = (np.sum(w * (y - L @ y) ** 2) - np.sum(w * (sigma ** 2 * (1 - 2 * lii) + ts ** 2))) \
        / np.sum(w * (1 - 2 * lii + qi))
    assert s2 > 0                                        # the square wave is there to be found
    got = unresolved_variance((y - tr)[:, None], sigma[:, None], ts[:, None], lii[:, None], qi[:, None])
    np.testing.assert_allclose(got, [s2], rtol=1e-10)
    tr2, ts2, s2b = _smooth(t, y[:, None], sigma[:, None], bw, True)
    np.testing.assert_allclose(s2b, [s2], rtol=1e-10)
    np.testing.assert_allclose(tr2[:, 0], tr, atol=1e-12)          # the trend itself does not change
    np.testing.assert_allclose(ts2[:, 0], np.sqrt(ts ** 2 + s2 * (1 - 2 * lii + qi)), rtol=1e-10)
    # no excess scatter: nothing is added (truncated at zero)
    flat = 0.01 * t / 1000 + rng.normal(0, sigma) * 0.5
    assert _smooth(t, flat[:, None], sigma[:, None], bw, True)[2][0] == 0.0


def _pulls(drift: bool, unresolved: bool, runs: int = 300) -> np.ndarray:
    """Per-run mean squared trend pulls: the quick demo's SAM-C design (49 events 1800 s apart, event
    sigma 0.36°), the truth a thermal square wave of ±0.15° (or none) plus a constant."""
    rng = np.random.default_rng(7)
    t = np.arange(49) * 1800.0 + 19.0
    truth = 0.05 + (0.15 * thermal_response(t, 7080.0, 0.35, 900.0) if drift else 0.0)
    sigma = rng.uniform(0.33, 0.39, t.size)
    out = []
    for _ in range(runs):
        y = truth + rng.normal(0.0, sigma)
        tr, ts = smooth_series(t, y, sigma, unresolved=unresolved)
        out.append(np.mean(((tr - truth) / ts) ** 2))
    return np.array(out)


def test_trend_sigma_covers_a_drift_the_kernel_cannot_follow():
    """Pooled over 300 seeded days (rms of the trend pulls; measured 1.26 / 1.07 / 0.92 / 1.01 in the order
    below): the noise-only sigma is overconfident with the drift; with the unresolved variance the rms is
    within 0.95-1.15; without a drift the truncated estimate errs on the safe side (0.85-1.02) and the
    noise-only sigma is honest (1 within 4 standard errors of the runs' own spread)."""
    def rms(drift: bool, unresolved: bool) -> tuple[float, float]:
        ms = _pulls(drift, unresolved)
        return float(np.sqrt(ms.mean())), float(ms.std(ddof=1) / np.sqrt(ms.size))

    assert rms(True, False)[0] > 1.15
    assert 0.95 < rms(True, True)[0] < 1.15
    assert 0.85 < rms(False, True)[0] < 1.02
    r, se = rms(False, False)
    assert abs(r ** 2 - 1) < 4 * se
