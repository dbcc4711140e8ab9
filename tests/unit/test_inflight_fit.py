"""Unit tests of the nonlinear SAM-C alignment fit, its honesty, and the time series."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import least_squares

from fluxcal import __version__
from fluxcal.errors import IdentifiabilityError, IllConditionedWarning
from fluxcal.inflight import (
    ALL_PARAMS,
    DEFAULT_FREE,
    alignment_document,
    budget_for_profile,
    coil_fields,
    design_matrix,
    events_from_columns,
    fit_alignment,
    fit_groups,
    forward,
    smooth_series,
    validity_intervals,
)
from fluxcal.profile import load_profile
from fluxcal.simulate.samc import simulate_samc, thermal_response

PROF = load_profile("selene-lmag")
FIELDS = coil_fields(PROF)
NO_DRIFT = {"drift_pp_deg": (0.0, 0.0, 0.0), "jump_probability": 0.0}


def _fit(sim, free=DEFAULT_FREE, **kw):
    ev = events_from_columns(sim if isinstance(sim, dict) else sim.columns, PROF, **kw)
    return fit_alignment(ev, FIELDS, PROF.position_m, PROF.attitude_deg, free)


def _truth(sim, free=DEFAULT_FREE) -> np.ndarray:
    full = np.c_[sim.truth.angles_deg, sim.truth.offset_m]
    return full[:, [ALL_PARAMS.index(p) for p in free]]


def _assert_same_minimum(a: np.ndarray, b: np.ndarray, cov: np.ndarray, chi2: float, tol: float = 1e-10) -> None:
    """``a`` and ``b`` (shape (k,), rad and m) are one least-squares minimum to ``_lm``'s own stopping rule.

    ``_lm`` stops after a step below ``s = sqrt(1e-14 (1 + χ²))`` standard errors in the norm of the
    covariance ``cov``, or below ``tol`` (rad, m) in every parameter: it may stop that far from the minimum,
    in a direction that rounding sets, so two runs (another optimiser, another order of the same sums,
    another CPU) must agree to ``10 s`` in that norm, which bounds each parameter by ``10 s`` of its own σ.
    """
    d = np.asarray(a, float) - np.asarray(b, float)
    sig = np.sqrt(np.diag(cov))
    stop = max(np.sqrt(1e-14 * (1.0 + chi2)), tol / sig.min())
    dist = np.sqrt(d @ np.linalg.solve(cov, d))
    assert dist < 10 * stop, (dist, stop, d / sig)


@pytest.fixture(scope="module")
def mc():
    """400 events at the Table 1 noise (0.1 nT), 2.6 A, no drift: the Monte Carlo of the tests below."""
    sim = simulate_samc(400, seed=9, **NO_DRIFT)
    return sim, _fit(sim)


@pytest.mark.parametrize(("free", "deg", "m"), [(DEFAULT_FREE, (3.0, -2.0, 2.5), (0.3, 0.0, -0.3)),
                                                (ALL_PARAMS, (0.2, -0.1, 0.15), (0.02, 0.01, -0.02))])
def test_noise_free_deviation_is_recovered_exactly(free: tuple, deg: tuple, m: tuple) -> None:
    """The full nonlinear solution recovers 3° and 0.3 m exactly where the linearized one (eq. 23) does not.

    With six parameters only small deviations: far from nominal the α–Δy valley has other exact solutions.
    """
    sim = simulate_samc(3, seed=1, noise_nT=1e-9, quantization_nT=0, offset_deg=deg, offset_m=m,
                        natural_walk_nT_per_sqrt_s=0, natural_variation_nT=0, **NO_DRIFT)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IllConditionedWarning)
        f = _fit(sim, free, noise_nT=1e-6)
    truth = _truth(sim, tuple(n for n in ALL_PARAMS if n in free))
    np.testing.assert_allclose(f.in_file_units(f.event_estimates), truth, atol=1e-6)
    np.testing.assert_allclose(f.in_file_units(f.estimate), truth[0], atol=1e-6)
    assert f.converged
    # linearized one-step solution of eq. (23) is off by far more than the noise
    if free == DEFAULT_FREE:
        bs, gs = zip(*(FIELDS[c](PROF.position_m[None]) for c in ("A", "B")))
        v = design_matrix([b[0] for b in bs], [g[0] for g in gs], np.zeros(3), DEFAULT_FREE)
        f0, _ = forward(np.zeros((1, 6)), FIELDS, ("A", "B"), PROF.position_m, np.zeros(3))
        lin = np.linalg.lstsq(v, (f.events.s[0] - f0[0]).ravel(), rcond=None)[0]
        lin_deg = np.r_[np.degrees(lin[:3]), lin[3:]]
        assert np.max(np.abs(lin_deg[:3] - truth[0, :3])) > 0.05


def test_event_fit_agrees_with_scipy_least_squares(mc) -> None:
    """Cross-check of the batched Levenberg-Marquardt against scipy for one event, to the fit's own stopping rule
    (:func:`_assert_same_minimum`; on an AMD EPYC they are 2.3e-7 σ apart for a stopping step of 1.8e-7 σ,
    where the former atol=1e-9 rad failed)."""
    _, f = mc
    ev = f.events
    w = np.linalg.cholesky(np.linalg.inv(ev.cov[0]))
    idx = [ALL_PARAMS.index(p) for p in DEFAULT_FREE]

    def resid(q):
        p = np.zeros((1, 6))
        p[0, idx] = q
        pred, _ = forward(p, FIELDS, ev.coils, PROF.position_m, np.zeros(3))
        return np.einsum("cji,cj->ci", w, ev.s[0] - pred[0]).ravel()

    sol = least_squares(resid, np.zeros(5), xtol=1e-15, ftol=1e-15, gtol=1e-15)
    _assert_same_minimum(f.event_estimates[0], sol.x, f.event_covariances[0], f.event_chi2[0])
    jac = sol.jac
    np.testing.assert_allclose(f.event_covariances[0], np.linalg.inv(jac.T @ jac), rtol=1e-4)
    assert f.event_chi2[0] == pytest.approx(2 * sol.cost, rel=1e-6)


def test_sigmas_are_honest_monte_carlo_coverage(mc) -> None:
    """Over 400 seeded events the normalized errors have unit spread and nominal coverage."""
    sim, f = mc
    z = (f.in_file_units(f.event_estimates) - _truth(sim)) / f.in_file_units(f.event_sigmas)
    assert np.all(np.abs(z.std(axis=0) - 1) < 0.15), z.std(axis=0)
    cover = (np.abs(z) < 1).mean(axis=0)
    assert np.all((cover > 0.60) & (cover < 0.76)), cover
    assert np.all(np.abs(z.mean(axis=0)) < 0.2)
    assert f.chi2_reduced == pytest.approx(1.0, abs=0.15)
    assert np.nanstd(f.normalized_residuals) == pytest.approx(1.0, abs=0.1)


def test_achieved_errors_match_the_budget_within_20_percent(mc) -> None:
    """Per-event scatter vs the linear budget at 2.6 A, 0.1 nT and the waveform's effective samples."""
    sim, f = mc
    n_eff = float(f.events.signals.information.mean() / 2.6**2)       # ≈ 135, not the paper's 288
    assert 120 < n_eff < 140
    pred = budget_for_profile(PROF, current_A=2.6, noise_nT=0.1, samples=n_eff).sigma
    achieved = (f.in_file_units(f.event_estimates) - _truth(sim)).std(axis=0)
    ratio = achieved / np.array(list(pred.values()))
    assert np.all(np.abs(ratio - 1) < 0.2), ratio


def test_error_falls_as_one_over_root_n(mc) -> None:
    """Joint fits of N events: formal σ ∝ 1/√N exactly, achieved errors follow; ≤ 0.1° in every angle."""
    sim, f = mc
    truth = _truth(sim)
    ns = (1, 4, 16)
    formal, achieved, zs = {}, {}, {}
    for n in ns:
        est, cov, _ = fit_groups(f.events, FIELDS, PROF.position_m, np.arange(400) // n)
        errs = f.in_file_units(est) - truth.reshape(-1, n, 5).mean(axis=1)
        sigs = f.in_file_units(np.sqrt(np.einsum("gkk->gk", cov)))
        formal[n] = np.mean(sigs, axis=0)
        achieved[n] = np.sqrt(np.mean(np.square(errs), axis=0))
        zs[n] = np.sqrt(np.mean(np.square(errs / sigs)))
    np.testing.assert_allclose(formal[4] / formal[1], 0.5, rtol=0.05)
    np.testing.assert_allclose(formal[16] / formal[4], 0.5, rtol=0.05)
    for n in ns:
        assert zs[n] == pytest.approx(1.0, abs=0.2), (n, zs[n])
    slope = np.polyfit(np.log(ns), np.log([achieved[n] for n in ns]), 1)[0]
    assert np.all(np.abs(slope + 0.5) < 0.15), slope
    # 16 events reach 0.1° in every angle; all 400: about 0.02°
    assert np.all(formal[16][:3] <= 0.1) and np.all(achieved[16][:3] <= 0.1)
    assert np.all(f.in_file_units(f.sigma)[:3] < 0.03)
    assert np.all(np.abs(f.in_file_units(f.estimate) - truth.mean(axis=0)) < 3 * f.in_file_units(f.sigma))


def test_six_parameters_warn_with_the_condition_number() -> None:
    sim = simulate_samc(4, seed=2, **NO_DRIFT)
    with pytest.warns(IllConditionedWarning, match=r"condition number 24\d\d"):
        f = _fit(sim, ALL_PARAMS)
    assert f.condition_number == pytest.approx(2417, rel=0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("error", IllConditionedWarning)
        assert _fit(sim).condition_number == pytest.approx(16.9, rel=0.01)


def test_one_coil_cannot_determine_five_parameters() -> None:
    sim = simulate_samc(2, seed=3, **NO_DRIFT)
    c = sim.columns
    keep = ~((c["event"] == 1) & (c["coil"] == "B"))
    cols = {k: v[keep] for k, v in c.items()}
    with pytest.raises(IdentifiabilityError, match=r"event 1.*coil A only"):
        _fit(cols)
    # three angles from one coil: the rotation about the field is undetermined too
    with pytest.raises(IdentifiabilityError):
        _fit(cols, ("alpha", "beta", "gamma"))
    # one coil is enough for the two offsets alone
    _fit(cols, ("dx", "dz"))


def test_thermal_drift_of_03_degrees_is_recovered_in_the_time_series() -> None:
    """A 0.3° peak-to-peak day/night drift of β over two orbits, events every 300 s, 0.03 nT sensor noise."""
    n = 47
    sim = simulate_samc(n, seed=5, noise_nT=0.03, spacing_s=300, drift_pp_deg=(0.0, 0.3, 0.0), jump_probability=0)
    f = _fit(sim)
    doc = alignment_document(f, PROF.name, "test", bandwidth_s=900.0)
    ee, es = f.in_file_units(f.event_estimates), f.in_file_units(f.event_sigmas)
    true = sim.truth.angles_deg[:, 1]
    # amplitude of the thermal signature in the per-event series
    x = np.c_[np.ones(n), sim.truth.thermal]
    w = 1 / es[:, 1] ** 2
    a = x.T @ (x * w[:, None])
    coef = np.linalg.solve(a, x.T @ (w * ee[:, 1]))
    pp, pp_sig = 2 * coef[1], 2 * np.sqrt(np.linalg.inv(a)[1, 1])
    assert abs(pp - 0.3) < 3 * pp_sig and pp_sig < 0.06
    trend = np.array([p["beta_deg"] for p in doc["trend"]["points"]])
    assert np.sqrt(np.mean((trend - true) ** 2)) < 0.06
    assert np.corrcoef(trend, true)[0, 1] > 0.85
    assert trend.max() - trend.min() == pytest.approx(0.3, abs=0.1)


def test_thermal_response_is_normalized_and_periodic() -> None:
    t = np.linspace(0, 3 * 7080, 5000)
    y = thermal_response(t, 7080, 0.35, 900)
    assert y.max() == pytest.approx(1, abs=1e-3) and y.min() == pytest.approx(-1, abs=1e-3)
    np.testing.assert_allclose(thermal_response(t + 7080, 7080, 0.35, 900), y, atol=1e-9)


def test_alignment_document_series_and_validity() -> None:
    sim = simulate_samc(6, seed=4)
    f = _fit(sim)
    doc = alignment_document(f, PROF.name, __version__)
    for k in ("alpha_deg", "beta_deg", "gamma_deg", "dx_m", "dz_m", "sigma", "chi2_reduced", "events",
              "instrument", "fluxcal_version", "covariance", "series", "trend"):
        assert k in doc
    assert "dy_m" not in doc and set(doc["sigma"]) == {"alpha_deg", "beta_deg", "gamma_deg", "dx_m", "dz_m"}
    assert doc["covariance"]["parameters"] == ["alpha_deg", "beta_deg", "gamma_deg", "dx_m", "dz_m"]
    cov = np.array(doc["covariance"]["matrix"])
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), list(doc["sigma"].values()), rtol=1e-12)
    ser = doc["series"]
    assert len(ser) == 6 and ser[0]["valid_from"] < ser[0]["time"] < ser[-1]["time"] < ser[-1]["valid_to"]
    for a, b in itertools.pairwise(ser):
        assert a["valid_to"] == b["valid_from"] and a["time"] < a["valid_to"] < b["time"]
    t = [s["time_s"] for s in ser]
    assert t[0] - ser[0]["valid_from_s"] == pytest.approx((t[1] - t[0]) / 2)
    assert ser[-1]["valid_to_s"] - t[-1] == pytest.approx((t[-1] - t[-2]) / 2)
    assert ser[0]["time"].startswith("2008-01-01T00:00") and ser[0]["time"].endswith("Z")
    assert len(doc["events"]) == 6 and set(doc["events"][0]["sigma"]) == set(doc["sigma"])


def test_validity_and_smoother_helpers() -> None:
    lo, hi = validity_intervals(np.array([0.0, 10.0, 30.0]), margin=False)
    np.testing.assert_array_equal(lo, [-np.inf, 5, 20])
    np.testing.assert_array_equal(hi, [5, 20, np.inf])
    lo, hi = validity_intervals(np.array([0.0, 10.0, 30.0]))
    np.testing.assert_array_equal(lo, [-5, 5, 20])
    np.testing.assert_array_equal(hi, [5, 20, 40])
    lo, hi = validity_intervals(np.array([7.0]))
    assert lo[0] == -np.inf and hi[0] == np.inf
    t = np.arange(50.0)
    y = 0.1 * t + 2.0
    tr, ts = smooth_series(t, y, np.full(50, 0.5), bandwidth_s=5.0)
    np.testing.assert_allclose(tr, y, atol=1e-9)        # local-linear: a line is reproduced
    assert np.all(ts < 0.5)


def _exact_events(p_true: np.ndarray, att_deg: np.ndarray):
    from fluxcal.inflight import EventSet

    f, _ = forward(p_true[None], FIELDS, ("A", "B"), PROF.position_m, np.radians(att_deg))
    return EventSet(labels=(0,), coils=("A", "B"), s=f, cov=np.broadcast_to(np.eye(3) * 1e-8, (1, 2, 3, 3)).copy(),
                    present=np.ones((1, 2), bool), time_s=np.zeros(1), utc=np.full(1, np.datetime64("NaT", "ns")),
                    signals=None, run_event=np.zeros(2, np.int64), run_coil=np.arange(2))


@given(st.tuples(*[st.floats(-2.0, 2.0)] * 3), st.tuples(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2)),
       st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(-180, 180)))
@settings(max_examples=25)
def test_property_any_nominal_attitude_and_deviation_is_recovered(dang, dpos, att) -> None:
    """Fit(forward(p)) = p for deviations up to 2° and 0.2 m about any nominal attitude (β within ±20°)."""
    p = np.r_[np.radians(dang), dpos[0], 0.0, dpos[1]]
    ev = _exact_events(p, np.asarray(att))
    f = fit_alignment(ev, FIELDS, PROF.position_m, att)
    np.testing.assert_allclose(f.estimate, p[[0, 1, 2, 3, 5]], atol=1e-8)
    assert f.chi2 < 1e-10


def test_simulator_is_seeded_and_jumps_only_after_eclipses() -> None:
    a = simulate_samc(30, seed=12, jump_probability=1.0, jump_sigma_deg=0.05)
    b = simulate_samc(30, seed=12, jump_probability=1.0, jump_sigma_deg=0.05)
    c = simulate_samc(30, seed=13, jump_probability=1.0, jump_sigma_deg=0.05)
    np.testing.assert_array_equal(a.b, b.b)
    assert not np.array_equal(a.b, c.b)
    orbit = np.floor(a.truth.time_s / 7080.0)
    j = a.truth.jumps_deg
    for o in np.unique(orbit):
        sel = orbit == o
        assert np.all(j[sel] == j[sel][0])                       # constant within an orbit
    assert np.all(j[orbit == 0] == 0) and np.any(j[orbit == 1] != 0)
    assert np.all(np.abs(a.columns["current_A"]) <= 2.6 + 1e-12)
    q = a.b / 0.002
    np.testing.assert_allclose(q, np.round(q), atol=1e-6)      # range-0 quantization


def test_row_order_of_runs_does_not_matter() -> None:
    """Runs listed in any order (events reversed, coils interleaved row by row) give the same fit.

    The same fit to its stopping rule (:func:`_assert_same_minimum`), not to rtol=1e-10: the separation sums
    the samples in another order, and a rounding-level change may end the iterations one step apart.
    """
    sim = simulate_samc(3, seed=14)
    c = sim.columns
    ref = _fit(c)
    n = c["time_s"].size
    idx = np.arange(n).reshape(3, 2, 576)[::-1].transpose(0, 2, 1).reshape(-1)   # events reversed, A/B alternating
    shuffled = {k: v[idx] for k, v in c.items()}
    f = _fit(shuffled)
    order = [f.events.labels.index(lab) for lab in ref.events.labels]
    for e, r in enumerate(order):
        _assert_same_minimum(f.event_estimates[r], ref.event_estimates[e], ref.event_covariances[e], ref.event_chi2[e])
    _assert_same_minimum(f.estimate, ref.estimate, ref.covariance, ref.chi2)
    assert f.events.labels == (2, 1, 0)
