"""In-flight offsets: drifts and steps said (issue 24 item 4), aligned compression corrected (item 5).

Layers: the simulator's new cases checked against their formulas; the trend/step test exact on
noise-free sequences and its level and power by seeded Monte Carlo; the aligned-compression bias
against long simulated intervals (its predicted size and the residual after subtraction); the
CLI's OFFSETS.json carrying the evidence and the time-resolved product.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from fluxcal.cli.main import main
from fluxcal.natural.davis_smith import (
    aligned_compression_bias,
    belcher_offset,
    estimate_offsets,
    stationarity_test,
)
from fluxcal.simulate.solarwind import correlated_noise, simulate_solar_wind

DAY = 86400.0


def test_simulator_drift_and_step_follow_their_formula():
    sw = simulate_solar_wind(duration_s=3600, seed=1, drift_nT_per_s=(1e-4, 0, 0), step_nT=(0, 0.5, 0),
                             step_at_s=1000.0, noise_nT=0.0)
    t = sw.seconds
    np.testing.assert_allclose(sw.offset_series[:, 0] - sw.offset_nT[0], 1e-4 * (t - t.mean()), atol=1e-12)
    np.testing.assert_allclose(sw.offset_series[:, 1] - sw.offset_nT[1], np.where(t >= 1000, 0.5, 0.0))
    np.testing.assert_allclose(sw.b_meas - sw.b_true, sw.offset_series, atol=1e-12)
    assert sw.params["step_at_s"] == 1000.0


def test_simulator_aligned_compression_is_along_the_mean_field():
    """``B_true = F₀ (b̂ + c ξ b₀)``: the part of B_true beyond unit-magnitude rotation is along b₀."""
    sw = simulate_solar_wind(duration_s=2000, seed=2, compression="aligned", compressibility=0.05)
    b0 = np.array(sw.params["mean_direction"])
    x = sw.b_true / 5.0
    # x − c ξ b₀ has unit norm: solve |x − s b₀| = 1 for s per sample (the root nearer 0)
    p = x @ b0
    r = np.sqrt(p ** 2 - (np.sum(x * x, axis=1) - 1.0))
    s = np.where(np.abs(p - r) < np.abs(p + r), p - r, p + r)
    np.testing.assert_allclose(np.linalg.norm(x - s[:, None] * b0, axis=1), 1.0, atol=1e-12)
    assert abs(s.std() - 0.05) < 0.005


def test_simulator_refuses_an_unknown_compression():
    with pytest.raises(ValueError, match="compression"):
        simulate_solar_wind(duration_s=100, compression="sideways")


def _variance_of_the_mean(n, tau_s, period=1 << 21):
    """Variance of the mean of ``n`` consecutive 1-s samples of the unit-variance process of spectrum
    ``1/(1 + (f τ)^{5/3})``, summed over the bins of a period far longer than the record (``|D_k|²``:
    the window's transfer at bin k), independently of :func:`correlated_noise`'s synthesis."""
    f = np.fft.fftfreq(period, 1.0)
    s = 1.0 / (1.0 + (np.abs(f) * tau_s) ** (5.0 / 3.0))
    s /= s.sum()
    z = np.exp(2j * np.pi * np.arange(1, period) / period)
    d2 = np.abs((1.0 - z ** n) / (n * (1.0 - z))) ** 2
    return float(s[0] + np.sum(s[1:] * d2))


def test_correlated_noise_normalisations():
    """``record``: every process exactly zero mean and unit variance over its record; ``expected``: unit
    variance on average over processes, and the record's mean scatters as a stationary process's does
    (without the zero-frequency term it would carry about half that variance here, a period of 2n)."""
    n, tau = 2000, 100.0
    x = correlated_noise(np.random.default_rng(5), n, 1.0, tau, k=400)
    np.testing.assert_allclose(x.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(x.std(axis=0), 1.0, atol=1e-12)
    y = correlated_noise(np.random.default_rng(5), n, 1.0, tau, k=400, normalise="expected")
    assert abs(np.mean(y ** 2) - 1.0) < 0.05
    assert y.std(axis=0).std() > 0.05                    # the records' own variances differ
    # 400 record means: their variance within 25 % (3.5 sigma of a variance from 400 samples)
    ratio = np.mean(y.mean(axis=0) ** 2) / _variance_of_the_mean(n, tau)
    assert 0.75 < ratio < 1.25, ratio
    with pytest.raises(ValueError, match="normalise"):
        correlated_noise(np.random.default_rng(5), 10, 1.0, tau, normalise="exact")


def test_simulator_normalise_option_is_passed_and_recorded():
    a = simulate_solar_wind(duration_s=2000, seed=7)
    b = simulate_solar_wind(duration_s=2000, seed=7, normalise="expected")
    assert "normalise" not in a.params and b.params["normalise"] == "expected"
    assert not np.allclose(a.b_true, b.b_true)
    np.testing.assert_allclose(np.linalg.norm(b.b_true, axis=1).mean(), 5.0, rtol=0.05)


def test_stationarity_exact_on_noise_free_sequences():
    t = np.arange(20) * 600.0 + 300.0
    rng = np.random.default_rng(0)
    o = np.array([0.8, -0.5, 1.2]) + 1e-3 * rng.standard_normal((20, 3))
    drift = o + np.outer(t - t.mean(), [2e-5, 0.0, -1e-5])
    st = stationarity_test(t, drift, np.ones_like(o))
    assert st.decision == "drift" and st.drift_p_value < 1e-10
    np.testing.assert_allclose(st.slope_nT_per_s, [2e-5, 0.0, -1e-5], atol=4 * st.slope_sigma_nT_per_s.max())
    step = o.copy()
    step[13:] += [0.0, 0.3, 0.0]
    st = stationarity_test(t, step, np.ones_like(o))
    assert st.decision == "step" and st.step_after == 13
    assert abs(st.step_nT[1] - 0.3) < 4 * st.step_sigma_nT[1]
    assert stationarity_test(t, o, np.ones_like(o)).decision == "none"
    assert stationarity_test(t[:7], o[:7], np.ones((7, 3))) is None


def test_stationarity_level_does_not_depend_on_the_sigmas_scale():
    t = np.arange(30) * 600.0
    o = np.random.default_rng(3).standard_normal((30, 3))
    a = stationarity_test(t, o, np.ones_like(o))
    b = stationarity_test(t, o, 7.0 * np.ones_like(o))
    assert a.drift_p_value == pytest.approx(b.drift_p_value, rel=1e-9)
    assert a.step_p_value == pytest.approx(b.step_p_value, rel=1e-9)


def _run(seed, **kw):
    sw = simulate_solar_wind(duration_s=3 * 3600.0, seed=seed, **kw)
    return sw, estimate_offsets(sw.seconds, sw.b_meas)


def test_drift_and_step_are_said_with_their_evidence():
    sw, r = _run(11, drift_nT_per_s=(0.4 / 10800, 0.0, 0.0))
    st = r.stationarity
    assert r.status == "drift" and st.decision == "drift" and "drift" in r.message
    true = 0.4 / 10800
    assert abs(st.slope_nT_per_s[0] - true) < 4 * st.slope_sigma_nT_per_s[0]
    prod = r.time_resolved()
    assert len(prod) == r.intervals_used
    # each interval's offset against the true offset at its middle: within a few of its sigma
    mids = np.array([0.5 * (a + b) for a, b, _, _ in prod])
    truth = np.array([sw.offset_series[int(m)] for m in mids])
    z = (np.array([o for _, _, o, _ in prod]) - truth) / np.sqrt([np.diag(c) for _, _, _, c in prod])
    assert np.mean(np.abs(z) < 3) >= 0.9
    sw, r = _run(12, step_nT=(0.0, 0.0, 0.3), step_at_s=4200.0)
    assert r.status == "step" and abs(r.stationarity.step_at_s - 4200.0) <= 600.0
    before, after = r.time_resolved()
    assert before[1] == after[0]           # the two segments meet
    assert abs(after[2][2] - before[2][2] - 0.3) < 4 * np.sqrt(after[3][2, 2] + before[3][2, 2])


def test_stationary_data_stay_ok_and_carry_no_time_resolved_product():
    _, r = _run(13)
    assert r.status == "ok" and r.stationarity.decision == "none" and r.time_resolved() == []


@pytest.mark.slow
def test_false_alarm_and_detection_rates_small_monte_carlo():
    """30 stationary seeds: two tests at 1 % each, at most 4 false alarms (P < 0.004 for a true 2 %);
    a drift of 0.4 nT over 3 h (about 6 sigma of the trend with 18 intervals of 0.08 nT scatter) and a
    0.3 nT step (about 8 sigma) said in all but at most one of 15 seeds."""
    fa = sum(_run(100 + s)[1].status != "ok" for s in range(30))
    drift = sum(_run(200 + s, drift_nT_per_s=(0.4 / 10800, 0, 0))[1].status != "ok" for s in range(15))
    step = sum(_run(300 + s, step_nT=(0.3, 0, 0))[1].status != "ok" for s in range(15))
    assert fa <= 4 and drift >= 14 and step >= 14


def _errors_along_mean_field(compression, seeds, correct):
    out = []
    for s in seeds:
        sw = simulate_solar_wind(duration_s=20000, seed=s, compression=compression, compressibility=0.08,
                                 correlation_time_s=30.0, noise_nT=0.02)
        b0 = np.array(sw.params["mean_direction"])
        o = belcher_offset(sw.b_meas)
        if correct:
            o = o - aligned_compression_bias(sw.b_meas, o)
        out.append((o - sw.offset_nT) @ b0)
    return np.array(out)


def test_aligned_compression_bias_is_removed():
    """Long intervals (20,000 samples, 30 s correlation: the statistical error about 0.01 nT): Belcher is
    pulled along the mean field by about F₀c²/rotation² (0.04 nT here) with aligned compression, and
    the correction takes it to the statistical floor; with compression along b̂ the correction is ~0."""
    raw = _errors_along_mean_field("aligned", range(6), correct=False)
    fixed = _errors_along_mean_field("aligned", range(6), correct=True)
    assert raw.mean() > 0.03 and np.all(raw > 0.015)
    assert abs(fixed.mean()) < 0.25 * raw.mean()
    for s in range(3):
        sw = simulate_solar_wind(duration_s=20000, seed=s, compressibility=0.08, correlation_time_s=30.0)
        o = belcher_offset(sw.b_meas)
        assert np.linalg.norm(aligned_compression_bias(sw.b_meas, o)) < 0.01


def test_noise_free_constant_magnitude_has_no_correction():
    sw = simulate_solar_wind(duration_s=3000, seed=4, compressibility=0.0, noise_nT=0.0)
    o = belcher_offset(sw.b_meas)
    np.testing.assert_allclose(aligned_compression_bias(sw.b_meas, o), 0.0, atol=1e-8)
    np.testing.assert_allclose(o, sw.offset_nT, atol=1e-8)


def test_offsets_json_carries_the_evidence(tmp_path):
    csv, out = tmp_path / "sw.csv", tmp_path / "off.json"
    simulate_solar_wind(duration_s=3 * 3600.0, seed=11, drift_nT_per_s=(0.4 / 10800, 0, 0)).to_csv(csv)
    assert main(["offset", "inflight", str(csv), "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["status"] == "drift" and d["stationarity"]["decision"] == "drift"
    assert d["stationarity"]["drift_p_value"] < 0.01
    slope = d["stationarity"]["drift_nT_per_day"]["x"]
    assert abs(slope - 0.4 / 10800 * DAY) < 4 * d["stationarity"]["drift_sigma_nT_per_day"]["x"]
    tr = d["time_resolved"]
    assert len(tr) == d["intervals_used"] and all(e["valid_from"] < e["valid_to"] for e in tr)
    assert set(tr[0]["offset_nT"]) == {"x", "y", "z"}
    assert d["aligned_compression"]["corrected"] is True
    for k in ("offset_nT", "offset_sigma_nT"):       # the contract's keys stay
        assert set(d["ranges"]["0"][k]) == {"x", "y", "z"}


@pytest.mark.slow
def test_aligned_compression_coverage_monte_carlo():
    """200 seeds of aligned compression (c = 0.05; uncorrected: 51-54 % coverage, pull std 1.33-1.36) over
    whole 6 h records of independently drawn fluctuations (``normalise="expected"``): ±1σ coverage of the
    600 component-trials within 0.68 ± 0.067 (3.5 binomial sigma), pull std within 0.85-1.15 (measured
    68/68/74 %, 0.97/1.00/0.97).  With the default ``normalise="record"`` the compressive process has
    exactly zero mean over each record, so the part of the interval errors that comes from its interval
    means (an interval's mean compressive vector looks like an offset: half the error variance along
    b₀) cancels in the record's mean and the sigma over-covers (76/72/80 %): a property of that
    simulation, not of the data."""
    z = []
    for s in range(200):
        sw = simulate_solar_wind(seed=1000 + s, compression="aligned", compressibility=0.05, normalise="expected")
        r = estimate_offsets(sw.seconds, sw.b_meas)
        z.append((r.offset_nT - sw.offset_nT) / r.sigma_nT)
    z = np.array(z)
    cover = np.mean(np.abs(z) < 1)
    assert abs(cover - 0.68) < 3.5 * np.sqrt(0.68 * 0.32 / z.size), cover
    assert np.all((z.std(axis=0) > 0.85) & (z.std(axis=0) < 1.15)), z.std(axis=0)
