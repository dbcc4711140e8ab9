"""Temperature dependence (section 2.2 of the seed paper, Figs. 5-6): the slope test's false-alarm
rate and power, and the gain-vs-rotation diagnosis of the cooled-box sweep."""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.errors import InputError
from fluxcal.offsets import fig4_orientations, fit_offsets, sensitivity_vs_temperature
from fluxcal.offsets.campaign import load_sensitivities
from fluxcal.offsets.model import orientation_array
from fluxcal.profile import load_profile
from fluxcal.simulate.shield import simulate_sensitivity, simulate_shield

PROFILE = load_profile("selene-lmag")
A0 = PROFILE.ranges[0].sensitivity
CEPS = load_sensitivities(PROFILE).c_eps


def _slope_tests(n_rep, seed, slope=0.0, per_sample_blocks=False, **kw):
    """Significance flags (n_rep, 3) of the offset-slope test over seeded simulated flips."""
    rng = np.random.default_rng(seed)
    flags = []
    for _ in range(n_rep):
        data, truth = simulate_shield(PROFILE, ranges=(0,), orientations=fig4_orientations("z"),
                                      slopes_nT_per_C=slope, seed=rng, **kw)
        blocks = np.arange(data.block.size) if per_sample_blocks else data.block
        fit = fit_offsets(data.digits * truth.sensitivity[0], orientation_array(data.orientation, data.orientations),
                          data.temperature_C, blocks, c_eps=truth.c_eps, alpha=0.05)
        flags.append(fit.slope_significant)
    return np.array(flags)


@pytest.mark.slow
def test_false_alarm_rate_is_nominal_with_correlated_readings():
    """No true slope: the 5% test fires at 5% ± MC error (2000 runs x 3 axes, correlated blocks)."""
    flags = _slope_tests(2000, seed=101, samples_per_block=4)
    n = flags.size
    mc = np.sqrt(0.05 * 0.95 / n)
    assert abs(flags.mean() - 0.05) < 3 * mc, flags.mean()
    per_axis_mc = np.sqrt(0.05 * 0.95 / flags.shape[0])
    assert np.all(np.abs(flags.mean(axis=0) - 0.05) < 3.5 * per_axis_mc), flags.mean(axis=0)


@pytest.mark.slow
def test_false_alarm_rate_is_nominal_with_independent_readings():
    flags = _slope_tests(1000, seed=202, samples_per_block=4, block_noise_nT=0.0)
    mc = np.sqrt(0.05 * 0.95 / flags.size)
    assert abs(flags.mean() - 0.05) < 3 * mc, flags.mean()


@pytest.mark.slow
def test_treating_correlated_readings_as_independent_would_inflate_false_alarms():
    """The reason for block means: one block per reading (the naive i.i.d. analysis) fires far too often."""
    flags = _slope_tests(40, seed=303, samples_per_block=8, per_sample_blocks=True)
    assert flags.mean() > 0.3


@pytest.mark.slow
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_true_slope_of_0_01_nT_per_C_is_detected(axis):
    slope = np.zeros(3)
    slope[axis] = 0.01
    flags = _slope_tests(100, seed=404 + axis, slope=slope, samples_per_block=4)
    assert flags[:, axis].mean() >= 0.99
    others = np.delete(flags, axis, axis=1)
    assert others.mean() < 0.15


def _diagnose(seed, **kw):
    data, _ = simulate_sensitivity(PROFILE, seed=seed, samples_per_block=16, **kw)
    return sensitivity_vs_temperature(data.temperature_C, data.applied_nT, data.digits, A0, CEPS, reference_C=14.7)


@pytest.mark.parametrize(("kw", "diagnosis", "pattern"), [
    ({"rotation_deg": 1.0}, "rotation", ""),
    ({"rotation_deg": 1.0, "rotation_axis": (1.0, -1.0, 0.0)}, "rotation", ""),
    ({"gain_change": 0.005}, "gain", "common"),
    ({"gain_change": -0.005}, "gain", "common"),
    ({"gain_slope_per_C": 0.005 / 77.0}, "gain", "common"),
    ({"gain_change": (0.005, 0.0, 0.0)}, "gain", "per_axis"),
])
def test_diagnosis_separates_gain_from_rotation(kw, diagnosis, pattern):
    """Must show: a 1-degree turn in the box is a rotation, a 0.5% gain change is a gain change."""
    for seed in range(5):
        res = _diagnose(seed, **kw)
        assert res.diagnosis == diagnosis, res.message
        assert res.gain_pattern == pattern
    if diagnosis == "rotation":
        assert res.rotation_deg_max == pytest.approx(1.0, abs=0.05)
        assert np.max(np.abs(res.component_change)) > 0.01          # components move by percent...
        assert np.max(np.abs(res.intensity_change)) < 0.0034        # ...the total does not (the paper's bound)
        assert np.all(res.model_slope_per_C == 0.0)
    else:
        assert np.max(np.abs(res.intensity_change)) > 0.0015


@pytest.mark.slow
def test_no_change_false_alarm_rates_of_both_tests():
    """Without any change each test fires at about its nominal 5% (300 seeded sweeps)."""
    fi, fd = [], []
    for seed in range(300):
        res = _diagnose(1000 + seed)
        fi.append(res.intensity_test["significant"])
        fd.append(res.direction_test["significant"])
    mc = np.sqrt(0.05 * 0.95 / 300)
    assert abs(np.mean(fi) - 0.05) < 3.5 * mc
    assert abs(np.mean(fd) - 0.05) < 3.5 * mc


def test_relative_sensitivity_slope_is_recovered_and_written_only_when_significant():
    s_true = 2e-4
    res = _diagnose(7, gain_slope_per_C=s_true)
    assert res.diagnosis == "gain"
    assert np.all(np.abs(res.slope_per_C - s_true) < 3 * res.slope_sigma)
    np.testing.assert_allclose(res.model_slope_per_C, res.slope_per_C)
    iref = int(np.argmin(np.abs(res.temperatures_C - 14.7)))
    np.testing.assert_allclose(res.relative_sensitivity[iref], 1.0)
    quiet = _diagnose(8)
    assert quiet.diagnosis == "no_change" and np.all(quiet.model_slope_per_C == 0.0)


def test_sweep_needs_a_reference_step_and_an_oblique_setup():
    data, _ = simulate_sensitivity(PROFILE, seed=1, samples_per_block=8)
    with pytest.raises(InputError, match="reference"):
        sensitivity_vs_temperature(data.temperature_C, data.applied_nT, data.digits, A0, CEPS, reference_C=17.0)
    along_x, _ = simulate_sensitivity(PROFILE, seed=1, samples_per_block=8, setup=np.eye(3))
    with pytest.raises(InputError, match="oblique"):
        sensitivity_vs_temperature(along_x.temperature_C, along_x.applied_nT, along_x.digits, A0, CEPS)
    two = np.isin(data.applied_nT, (-60.0, 60.0))
    with pytest.raises(InputError, match="three or more applied field levels"):
        sensitivity_vs_temperature(data.temperature_C[two], data.applied_nT[two], data.digits[two], A0, CEPS)
