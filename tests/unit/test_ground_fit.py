"""The ground estimator on simulated campaigns with known truth (seeded): recovery, honest sigmas,
range selection, robust loss, bootstrap, and the CLI's RESULT.json."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fluxcal import geometry as geo
from fluxcal.ground import GroundFitter, fit_campaign, fit_range, load_campaign
from fluxcal.simulate.ground import simulate_ground
from tests.catalogue.harness import run_cli


@pytest.fixture(scope="module")
def paper_campaign():
    sim = simulate_ground(seed=2026)
    return sim, fit_campaign(sim.campaign())


def test_paper_truth_recovered_within_three_sigma(paper_campaign):
    sim, res = paper_campaign
    for r in (1, 2, 3):
        fit = res.ranges[r]
        z = (fit.params - sim.truth[r]) / fit.sigma
        assert fit.status == "converged"
        assert np.all(np.abs(z) < 3), (r, z)


def test_range0_degraded_and_left_out_by_its_uncertainties(paper_campaign):
    sim, res = paper_campaign
    assert res.ranges_used == (1, 2, 3)
    f0, f1 = res.ranges[0], res.ranges[1]
    assert f0.angle_sigma_max_deg > res.max_angle_sigma_deg >= f1.angle_sigma_max_deg
    # degraded like Table 3's range-0 row: angle errors of ~0.1-0.3 degrees, still within 3 sigma
    err = np.degrees(np.abs(f0.params[3:] - sim.truth[0][3:]))
    assert 0.05 < np.sqrt(np.mean(err ** 2)) < 0.5
    assert np.all(np.abs(f0.params - sim.truth[0]) / f0.sigma < 3.5)


def test_average_and_interaxis_follow_from_the_used_ranges(paper_campaign):
    _sim, res = paper_campaign
    avg = np.mean([res.ranges[r].params[3:] for r in (1, 2, 3)], axis=0)
    np.testing.assert_allclose(res.average, avg)
    from fluxcal.ground.model import matrices

    _a, ce, cd = matrices(np.concatenate([np.ones(3), avg]))
    assert res.interaxis_deg["sensor"]["xy"] == pytest.approx(np.degrees(geo.sensor_interaxis_angles(ce)["xy"]))
    assert res.interaxis_deg["coil"]["zx"] == pytest.approx(np.degrees(geo.coil_interaxis_angles(cd)["zx"]))


def test_linearity_per_run(paper_campaign):
    _sim, res = paper_campaign
    for fit in res.ranges.values():
        assert len(fit.linearity) == 9
        assert fit.min_correlation > 0.999          # the paper: above 0.999 for all setups
    assert res.ranges[3].max_nonlinearity < 1e-3    # within the Table 1 spec where noise allows the test


@pytest.mark.slow
def test_monte_carlo_coverage_of_one_sigma():
    """Over 200 seeded campaigns (range-1, paper truth) 68 % of estimates lie within 1 sigma."""
    within_a, within_ang = [], []
    for seed in range(200):
        sim = simulate_ground(seed=10_000 + seed, ranges=[1])
        fit = fit_range(sim.campaign(), 1)
        z = np.abs(fit.params - sim.truth[1]) / fit.sigma
        within_a.append(np.mean(z[:3] < 1))
        within_ang.append(np.mean(z[3:] < 1))
    for share in (within_a, within_ang):
        s = np.asarray(share)
        mc_err = s.std(ddof=1) / np.sqrt(s.size)
        assert abs(s.mean() - 0.6827) < 3 * mc_err + 0.005, (s.mean(), mc_err)


def test_bootstrap_agrees_with_the_analytic_covariance():
    sim = simulate_ground(seed=4, ranges=[2])
    fit = fit_range(sim.campaign(), 2, bootstrap=400, random_state=1)
    ratio = np.sqrt(np.diag(fit.bootstrap_covariance)) / fit.sigma
    assert np.all((ratio > 0.75) & (ratio < 1.3)), ratio


def test_huber_loss_resists_an_outlying_level():
    sim = simulate_ground(seed=8, ranges=[1])
    t = dict(sim.table)
    bad = (t["setup"] == "2") & (t["coil_axis"] == "y") & (t["applied_nT"] == 240.0)
    t["mx"] = t["mx"].copy()
    t["mx"][bad] += 3000                         # a 27 nT glitch on one level
    from fluxcal.ground.campaign import make_campaign

    camp = make_campaign(sim.profile, sim.setups, t)
    plain = fit_range(camp, 1)
    robust = fit_range(camp, 1, loss="huber")
    err_plain = np.max(np.abs(plain.params[3:] - sim.truth[1][3:]) / plain.sigma[3:])
    err_rob = np.max(np.abs(robust.params[3:] - sim.truth[1][3:]) / robust.sigma[3:])
    assert err_rob < 3 and robust.loss == "huber"
    assert np.max(np.abs(robust.params[3:] - sim.truth[1][3:])) < np.max(np.abs(plain.params[3:] - sim.truth[1][3:]))
    assert err_plain > err_rob   # the glitch pulls the plain fit further, in units of its own sigma


def test_oblique_rotation_setups_work():
    """Setups need not be signed permutations: three generic rotations determine everything."""
    ks = {"a": geo.rotation(0.3, 0.2, 0.1), "b": geo.rotation(1.9, -0.4, 0.8), "c": geo.rotation(-1.0, 1.1, 2.5)}
    chi2 = []
    for seed in range(40):
        sim = simulate_ground(seed=seed, ranges=[2], setups=ks, samples_per_level=16)
        fit = fit_range(sim.campaign(), 2)
        e = fit.params - sim.truth[2]
        chi2.append(e @ np.linalg.solve(fit.covariance, e))
    # chi-square of 15 parameters: mean 15 (a little more with estimated noise), sd of the mean ~0.9
    assert 12 < np.mean(chi2) < 19


def test_fit_does_not_mutate_the_campaign():
    sim = simulate_ground(seed=1, ranges=[1])
    camp = sim.campaign()
    before = camp.ranges[1].digits.copy()
    GroundFitter(bootstrap=5, random_state=0).fit(camp)
    np.testing.assert_array_equal(camp.ranges[1].digits, before)


def test_simulator_is_seeded_and_quantized():
    a = simulate_ground(seed=9, ranges=[0, 3], samples_per_level=4)
    b = simulate_ground(seed=9, ranges=[0, 3], samples_per_level=4)
    for c in ("mx", "my", "mz"):
        np.testing.assert_array_equal(a.table[c], b.table[c])
        assert a.table[c].dtype.kind == "i"
        assert a.table[c].min() >= -32768 and a.table[c].max() <= 32767
    big = simulate_ground(seed=9, ranges=[0], levels={0: [0, 100]}, samples_per_level=4)
    assert big.table["mx"].max() == 32767 or big.table["mx"].min() == -32768 or \
        big.table["mz"].max() == 32767 or big.table["mz"].min() == -32768


CONTRACT_RANGE_KEYS = {"sensitivity_nT_per_digit", "sensitivity_sigma", "sensor_angles_deg", "sensor_angles_sigma_deg",
                       "coil_angles_deg", "coil_angles_sigma_deg", "min_correlation", "used_in_average"}


def test_cli_writes_the_contract_result(tmp_path):
    sim = simulate_ground(seed=12, ranges=[0, 1], samples_per_level=16)
    camp = sim.write(tmp_path / "c")
    out = tmp_path / "RESULT.json"
    res = run_cli(["ground", "fit", str(camp), "--out", str(out), "--print", "--bootstrap", "20"])
    assert res.code == 0, res.stderr
    assert "Table 3" in res.stdout and "Table 5" in res.stdout and "Table 6" in res.stdout
    d = json.loads(out.read_text())
    assert d["instrument"] == "selene-lmag" and "fluxcal_version" in d
    for _r, v in d["ranges"].items():
        assert CONTRACT_RANGE_KEYS <= set(v)
        assert set(v["sensor_angles_deg"]) == {"phi_x", "phi_y", "phi_z", "theta_x", "theta_y", "theta_z"}
        assert set(v["coil_angles_deg"]) == {"varphi_x", "varphi_y", "varphi_z", "lambda_x", "lambda_y", "lambda_z"}
        cov = np.array(v["covariance"]["matrix"])
        assert cov.shape == (15, 15) and v["covariance"]["parameters"][3] == "phi_x"
        assert np.sqrt(cov[3, 3]) == pytest.approx(v["sensor_angles_sigma_deg"]["phi_x"])
        assert v["status"] == "converged" and v["n_samples"] > 0 and v["residual_rms_digits"] > 0
    assert set(d["average"]) >= {"ranges_used", "sensor_angles_deg", "coil_angles_deg", "sensor_angles_sigma_deg",
                                 "coil_angles_sigma_deg"}
    assert set(d["interaxis_deg"]["sensor"]) == {"xy", "yz", "zx"}
    # the written campaign reads back to the same samples
    back = load_campaign(camp)
    np.testing.assert_array_equal(back.ranges[1].digits[:, 0], sim.table["mx"][sim.table["range"] == 1])


def test_cli_simulate_ground(tmp_path):
    res = run_cli(["simulate", "ground", "--out", str(tmp_path / "s"), "--ranges", "1", "--setups", "1,2,3",
                   "--samples-per-level", "4"])
    assert res.code == 0, res.stderr
    assert (tmp_path / "s" / "CAMPAIGN.toml").is_file() and (tmp_path / "s" / "truth.json").is_file()


def test_report_figures_and_rows(paper_campaign, artifacts_dir):
    from fluxcal.report.ground import linearity_figure, paper_rows, residual_figure, table5_conventions

    sim, res = paper_campaign
    d = res.to_dict()
    fig = linearity_figure(sim.campaign(), 1)
    fig.savefig(artifacts_dir / "ground_fig3_range1.png", dpi=80)
    residual_figure(d).savefig(artifacts_dir / "ground_nonlinearity.png", dpi=80)
    rows = paper_rows(d)
    assert {r["table"] for r in rows} == {"3", "4", "5", "6"}
    t6 = [r for r in rows if r["table"] == "6" and r["row"] == "range-3"]
    assert all(abs(r["difference"]) < 0.001 for r in t6)
    conv = table5_conventions()
    assert conv[0]["sensor"] == [89.61, 89.73, 89.89]
    assert abs(conv[1]["sensor"][0] - 89.704) < 1e-3


def test_polynomial_linearity_detects_a_cubic_nonlinearity():
    """A 3e-3 cubic non-linearity (three times the Table 1 spec) in range-3 is detected; none is not.

    (In ranges 0-2 the 0.5 nT ambient disturbance leaves the 1e-3 test unresolved: verdict "not resolved".)"""
    clean = fit_range(simulate_ground(seed=21, ranges=[3]).campaign(), 3)
    bent = fit_range(simulate_ground(seed=21, ranges=[3], nonlinearity=3e-3).campaign(), 3)
    assert clean.linearity_verdict == "within spec"
    assert bent.linearity_verdict == "out of spec"
    for lin in bent.linearity:
        assert abs(lin.poly_nonlinearity - 3e-3) < 4 * lin.poly_nonlinearity_sigma + 2e-4


def test_lack_of_fit_flags_correlated_level_errors():
    """Without settling time the disturbance is correlated between levels: the slopes scatter less than the
    level noise implies, and the lack-of-fit chi-square drops well below 1."""
    def mean_lof(settle: float) -> float:
        return float(np.mean([fit_range(simulate_ground(seed=s, ranges=[1], settle_s=settle,
                                                        samples_per_level=32).campaign(), 1).lack_of_fit_chi2
                              for s in range(12)]))

    assert mean_lof(5.0) > 0.85
    assert mean_lof(0.0) < 0.75


def test_linearity_false_alarm_rate_is_nominal_over_2000_linear_campaigns():
    """A perfectly linear sensor: "non-linearity detected" in 5 % ± 1 % of 2000 campaigns (9 runs, 7
    levels each, noise estimated with 60 dof), and "out of spec" (1e-3 with significance) in < 5 %."""
    from fluxcal.ground.linearity import linearity_test, poly_coefficients

    rng = np.random.default_rng(2026)
    n, runs, dof, sigma = 2000, 9, 60, 3.0
    b = np.broadcast_to(np.linspace(-60000.0, 60000.0, 7), (n, runs, 7))
    g = rng.uniform(8000, 12000, (n, runs, 1))        # digits per unit field: readings of ~1e4 digits
    y = 50.0 + g * b / 60000.0 + sigma * rng.standard_normal((n, runs, 7))
    s_hat = sigma * np.sqrt(rng.chisquare(dof, (n, 1)) / dof)
    nu, cov = poly_coefficients(b, y, np.broadcast_to(s_hat, (n, runs)))
    t = linearity_test(nu, cov, dof, spec=1e-3, alpha=0.05)
    assert abs(np.mean(t.detected) - 0.05) < 0.01, np.mean(t.detected)
    assert np.mean(t.out_of_spec) < 0.05


def test_linear_simulated_campaigns_are_not_called_out_of_spec():
    """Simulated truth non-linearity 0 (issue 14: range 0 was out of spec in every campaign).  The ground
    fit tests each range over the repeated runs of its sensor axes (3 axes x 2 coefficients); "out of spec"
    in a linear campaign is a false alarm of rate below 5 % (0-2 % measured over 200 campaigns per case,
    docs/paper-reproduction.md): 16 ranges of 4 seeded campaigns with at most one (P(two or more) < 2 %
    at 2 %; measured none: seed 3's range 0 is detected, p 0.022, two axes' quadratic 4 sigma from zero,
    but its simultaneous two-sided bounds do not clear the spec)."""
    called = []
    for seed in (0, 1, 2, 3):
        res = fit_campaign(simulate_ground(seed=seed).campaign())
        for r, fit in res.ranges.items():
            t = fit.linearity_test
            assert t is not None and t.method == "repeated-runs" and t.m == 6 and t.patterns == 64, (r, t)
            assert fit.linearity_result is t and len(t.axes) == 3 and t.axis_runs == (3, 3, 3)
            called.append(fit.linearity_verdict == "out of spec")
    assert sum(called) <= 1, called
