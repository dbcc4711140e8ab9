"""In-flight zero offsets from the natural field (fluxcal.natural.davis_smith).

Layers: exact cross-checks (Davis–Smith against an independent least-squares regression,
Belcher's stationarity condition), one behaviour suite for both methods, Hypothesis properties
(translation and rotation equivariance), and a seeded Monte Carlo of the reported sigmas.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fluxcal.errors import InputError
from fluxcal.natural.davis_smith import (
    METHODS,
    belcher_offset,
    davis_smith_offset,
    estimate_offsets,
    interval_offset,
    split_intervals,
)
from fluxcal.simulate.solarwind import correlated_noise, simulate_solar_wind


def _sphere(n: int = 500, f: float = 5.0, seed: int = 0) -> np.ndarray:
    """Noise-free field of constant magnitude whose direction wanders widely."""
    rng = np.random.default_rng(seed)
    w = correlated_noise(rng, n, 1.0, 20.0, k=3)
    d = np.array([1.0, 0.3, -0.2]) + 0.8 * w
    return f * d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize("method", METHODS)
def test_exact_offset_from_noise_free_constant_magnitude(method):
    o = np.array([0.8, -1.3, 2.1])
    b = _sphere() + o
    est = davis_smith_offset(b) if method == "davis-smith" else belcher_offset(b)
    np.testing.assert_allclose(est, o, atol=1e-8)


def test_davis_smith_equals_independent_regression():
    """O = ½ C⁻¹ cov(B, |B|²) is the least-squares fit of |B|² = 2 B·O + const."""
    sw = simulate_solar_wind(duration_s=900, compressibility=0.05, seed=3)
    b = sw.b_meas
    x = np.column_stack([2 * b, np.ones(len(b))])
    coef = np.linalg.lstsq(x, np.sum(b ** 2, axis=1), rcond=None)[0]
    np.testing.assert_allclose(davis_smith_offset(b), coef[:3], rtol=1e-9, atol=1e-10)


def test_davis_smith_broadcasts_over_stacked_intervals():
    sw = simulate_solar_wind(duration_s=1200, seed=4)
    stack = sw.b_meas.reshape(2, 600, 3)
    got = davis_smith_offset(stack)
    np.testing.assert_allclose(got[1], davis_smith_offset(stack[1]), rtol=1e-12)


def test_belcher_minimises_variance_of_magnitude():
    sw = simulate_solar_wind(duration_s=1800, compressibility=0.03, seed=8)
    b = sw.b_meas
    o = belcher_offset(b)
    u = (b - o) / np.linalg.norm(b - o, axis=1, keepdims=True)
    m = np.linalg.norm(b - o, axis=1)
    # stationarity: cov(b̂, |B − O|) = 0
    assert np.max(np.abs(((u - u.mean(0)) * (m - m.mean())[:, None]).mean(0))) < 1e-9
    v0 = np.var(m)
    rng = np.random.default_rng(0)
    for d in rng.standard_normal((10, 3)) * 0.05:
        assert np.var(np.linalg.norm(b - o - d, axis=1)) > v0


@given(st.tuples(*[st.floats(-50, 50)] * 3), st.sampled_from(METHODS))
def test_translation_equivariance(shift, method):
    b = _sphere(300, seed=2) + np.array([0.5, 0.1, -0.4])
    s = np.array(shift)
    est = davis_smith_offset if method == "davis-smith" else belcher_offset
    np.testing.assert_allclose(est(b + s), est(b) + s, atol=1e-6)


@given(st.floats(-np.pi, np.pi), st.floats(-1.5, 1.5), st.floats(-np.pi, np.pi))
def test_rotation_equivariance(a, bb, g):
    from fluxcal.geometry import rotation

    r = rotation(a, bb, g)
    sw = simulate_solar_wind(duration_s=600, compressibility=0.02, seed=11)
    b = sw.b_meas
    for est in (davis_smith_offset, belcher_offset):
        np.testing.assert_allclose(est(b @ r.T), r @ est(b), atol=1e-7)


def test_split_intervals_covers_every_sample_once():
    sec = np.cumsum(np.r_[0, np.full(99, 7.0)])
    parts = split_intervals(sec, 60.0)
    assert np.array_equal(np.concatenate(parts), np.arange(100))
    assert all(sec[p[-1]] - sec[p[0]] < 60.0 for p in parts)


@pytest.mark.parametrize("method", METHODS)
def test_estimate_within_three_sigma(method):
    sw = simulate_solar_wind(duration_s=6 * 3600, compressibility=0.02, seed=21)
    res = estimate_offsets(sw.seconds, sw.b_meas, 600.0, method=method)
    assert res.intervals_used >= 34 and res.status == "ok"   # 5-MAD rejection may drop one or two
    assert np.all(np.abs(res.offset_nT - sw.offset_nT) < 3 * res.sigma_nT)
    assert res.cov("offset_x_nT", "offset_x_nT") == pytest.approx(res.sigma_nT[0] ** 2)


def test_interval_selection_rejects_compressive_and_non_rotating_windows():
    sw = simulate_solar_wind(duration_s=3600, compressibility=0.02, seed=2)
    b = sw.b_meas.copy()
    b[:600] = b[0] + 0.001 * np.arange(600)[:, None] * np.array([1.0, 0.0, 0.0])  # no rotation
    b[600:1200] *= (1 + 0.3 * np.sin(np.arange(600) / 30.0))[:, None]           # strongly compressive
    res = estimate_offsets(sw.seconds, b, 600.0)
    assert not res.intervals[0].accepted and not res.intervals[1].accepted
    assert "compressibility" in res.intervals[1].reason or "rotation" in res.intervals[1].reason
    assert res.intervals_used == 4


def test_outlier_interval_is_rejected():
    sw = simulate_solar_wind(duration_s=6 * 3600, compressibility=0.01, seed=6)
    b = sw.b_meas.copy()
    b[600:1200] += np.array([3.0, 0.0, 0.0])   # one interval with a different offset
    res = estimate_offsets(sw.seconds, b, 600.0)
    assert 1 not in res.used and res.intervals_used >= 33
    assert np.all(np.abs(res.offset_nT - sw.offset_nT) < 3 * res.sigma_nT)


def test_no_suitable_interval_is_an_input_error():
    t = np.arange(2000.0)
    b = np.tile([2.0, 3.0, 4.0], (2000, 1)) + 1e-4 * np.random.default_rng(0).standard_normal((2000, 3))
    with pytest.raises(InputError, match="rotation"):
        estimate_offsets(t, b, 600.0, source="x.csv")


def test_few_intervals_status():
    sw = simulate_solar_wind(duration_s=1800, seed=9)
    res = estimate_offsets(sw.seconds, sw.b_meas, 600.0)
    assert res.status == "few-intervals" and res.intervals_used == 3
    assert "weighted" in res.message


def test_interval_offset_returns_finite_covariance():
    sw = simulate_solar_wind(duration_s=600, seed=1)
    for m in METHODS:
        _o, cov, rot, comp = interval_offset(sw.b_meas, m)
        assert np.all(np.isfinite(cov)) and np.all(np.linalg.eigvalsh(cov) > 0)
        assert 0 < rot < 1 and 0 < comp < 0.05


def _coverage(method: str, compressibility: float, seeds: range, hours: float = 3.0, interval_s: float = 600.0):
    z = []
    for seed in seeds:
        sw = simulate_solar_wind(duration_s=hours * 3600, compressibility=compressibility, seed=1000 + seed)
        r = estimate_offsets(sw.seconds, sw.b_meas, interval_s, method=method)
        z.append((r.offset_nT - sw.offset_nT) / r.sigma_nT)
    return np.array(z)


@pytest.mark.parametrize("compressibility", [0.0, 0.03])
def test_monte_carlo_sigmas_are_honest(compressibility):
    """The default (belcher, unweighted mean with the sample covariance): |z| has unit spread."""
    z = _coverage("belcher", compressibility, range(40))
    assert 0.8 < z.std() < 1.25
    assert np.mean(np.abs(z) < 3) >= 0.98
    assert 0.55 < np.mean(np.abs(z) < 1) < 0.8


def test_davis_smith_is_biased_by_compression():
    """Documented limitation: Davis–Smith sigmas are too small once |B| fluctuates."""
    z = _coverage("davis-smith", 0.03, range(20))
    assert z.std() > 1.5


@pytest.mark.parametrize("cadence_s", [60.0, 3600.0])
def test_too_coarse_solar_wind_data_are_refused(cadence_s):
    """1-minute (PSP FIELDS L2-like) and 1-hour (ACE-like) averages hold fewer than --min-samples
    samples per interval of turning field: refused with the criterion named, never an offset."""
    from fluxcal.natural.davis_smith import estimate_offsets

    sw = simulate_solar_wind(4 * 86400.0, 1.0 / cadence_s, 5.0, (0.8, -0.5, 1.2), 0.6, 0.02, 0.05, 300.0, seed=1)
    with pytest.raises(InputError, match="interval"):
        estimate_offsets(sw.seconds, sw.b_meas, 600.0)
