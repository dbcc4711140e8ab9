"""Shield offsets when the residual field drifts between temperature steps (issue 14).

The residual field of a shield inside a coil system changes between temperature steps hours
apart.  With one nuisance field per step (offsets and slopes shared) the offsets keep the
precision of the paper's four-reading average per step, their sigmas stay honest and the slope
test keeps its false-alarm rate; an F test decides which model is used.
"""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.offsets.fit import fit_offsets
from fluxcal.offsets.model import fig4_orientations, flip_orientations, orientation_array
from fluxcal.simulate.shield import simulate_shield

PROFILE = "selene-lmag"


def _run(seed: np.random.Generator, drift: float, slope: float, residual_field: str = "auto", full: bool = False):
    ors = flip_orientations() if full else fig4_orientations("z")
    data, truth = simulate_shield(PROFILE, ranges=(0,), orientations=ors, samples_per_block=4,
                                  slopes_nT_per_C=slope, residual_field_drift_nT=drift, seed=seed)
    fit = fit_offsets(data.digits * truth.sensitivity[0], orientation_array(data.orientation, data.orientations),
                      data.temperature_C, data.block, c_eps=truth.c_eps, reference_C=truth.reference_C,
                      residual_field=residual_field)
    return fit, truth


@pytest.mark.slow
def test_drifting_residual_field_monte_carlo():
    """σ 1.5 nT new field at every step, 0.02 nT/°C slopes, 200 runs: offsets within 0.02 nT (rms and
    95 % of runs; block noise 0.05 nT, the twelve Fig. 4 orientations per step), pulls
    std 0.9-1.1, slopes significant in >= 95 % of runs, the per-step model chosen every time."""
    rng = np.random.default_rng(14)
    err, pull, signif, models = [], [], [], set()
    for _ in range(200):
        fit, truth = _run(rng, 1.5, 0.02, full=True)
        models.add(fit.residual_field_model)
        err.append(fit.offset_nT - truth.offset_nT[0])
        pull.append(err[-1] / fit.offset_sigma_nT)
        signif.append(fit.slope_significant)
    err, pull = np.array(err), np.array(pull)
    assert models == {"per_step"}
    print("rms error", np.sqrt(np.mean(err ** 2, axis=0)), "95 %", np.quantile(np.abs(err), 0.95, axis=0),
          "pull std", pull.std(axis=0), "slopes significant", np.mean(signif))
    assert np.all(np.sqrt(np.mean(err ** 2, axis=0)) < 0.02)
    assert np.all(np.quantile(np.abs(err), 0.95, axis=0) < 0.02)
    assert np.all((pull.std(axis=0) > 0.9) & (pull.std(axis=0) < 1.1)), pull.std(axis=0)
    assert np.mean(signif) >= 0.95


@pytest.mark.slow
@pytest.mark.parametrize("drift", [0.0, 1.5])
def test_slope_false_alarm_rate_under_both_models(drift):
    """No slope: the 5 % test flags 5 % of axes (200 runs x 3 axes; binomial sd 0.9 %)."""
    rng = np.random.default_rng(140 + int(drift * 10))
    flags, models = [], []
    for _ in range(200):
        fit, _ = _run(rng, drift, 0.0)
        flags.append(fit.slope_significant)
        models.append(fit.residual_field_model)
    rate = np.mean(flags)
    assert 0.03 <= rate <= 0.07, rate
    expected = "per_step" if drift else "constant"
    assert np.mean(np.array(models) == expected) >= (1.0 if drift else 0.99)


def test_constant_field_results_are_todays():
    """With a constant field the test keeps one residual field: the result equals the forced constant fit."""
    fit, _ = _run(np.random.default_rng(3), 0.0, 0.01)
    forced, _ = _run(np.random.default_rng(3), 0.0, 0.01, residual_field="constant")
    assert fit.residual_field_model == "constant" and fit.residual_field_test_p > 0.001
    np.testing.assert_array_equal(fit.estimate, forced.estimate)
    np.testing.assert_array_equal(fit.covariance, forced.covariance)


def test_per_step_model_is_the_four_reading_average_per_step():
    """Balanced Fig. 4 design, no slopes: the per-step offset of z equals the mean of the four z readings."""
    data, truth = simulate_shield(PROFILE, ranges=(0,), orientations=fig4_orientations("z"), samples_per_block=4,
                                  residual_field_drift_nT=1.5, seed=5)
    y = data.digits * truth.sensitivity[0]
    fit = fit_offsets(y, orientation_array(data.orientation, data.orientations), data.temperature_C, data.block,
                      c_eps=None, slope_axes=None, residual_field="per_step")
    # the offset is the mean over steps of each step's four-reading average of z (Cε = I: exact cancellation)
    step = data.block // len(fig4_orientations("z"))       # blocks: temperature step, then orientation
    per_step = [np.mean([y[(step == s) & (data.orientation == o), 2].mean() for o in fig4_orientations("z")])
                for s in np.unique(step)]
    assert fit.offset_nT[2] == pytest.approx(np.mean(per_step), abs=1e-9)


def test_fig5_step_offsets_have_honest_error_bars():
    """The Fig. 5 points (each step's offset) scatter about the truth by their own reported sigma."""
    rng = np.random.default_rng(55)
    z = []
    for _ in range(60):
        fit, truth = _run(rng, 1.5, 0.0)
        z.append((fit.step_offset_nT - truth.offset_nT[0]) / fit.step_offset_sigma_nT)
    z = np.array(z)
    assert 0.85 < z.std() < 1.15, z.std()
