"""The demo's calibration-only sigma against its own error over demo seeds (issue 24, item 7).

:mod:`fluxcal.demo_sigma`: the block statistic on synthetic errors of known size
(fast), and a few quick demo runs whose standardized errors must lie where an honest sigma puts
them (slow).
"""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.demo_sigma import (
    block_pulls,
    demo_sigma_run,
    demo_sigma_table,
    rms_interval,
)


def _synthetic(scale: float, runs: int = 200, seed: int = 3) -> np.ndarray:
    """Block pulls of ``runs`` synthetic days whose systematic error is ``scale`` times the reported
    systematic sigma, with white quantization-like noise that the reported sigma also holds."""
    rng = np.random.default_rng(seed)
    rate, n = 2.0, 2 * 7200
    t = np.arange(n) / rate
    sys_sig = np.stack([0.01 + 0.005 * np.sin(2 * np.pi * t / 5000.0 + k) for k in range(3)], axis=1)
    white = 0.01                                           # as large as the systematic part
    sigma = np.sqrt(sys_sig ** 2 + white ** 2)
    range_index = np.where((t > 3600) & (t < 4800), 1, 0)
    good = np.ones(n, bool)
    good[100:300] = False                                  # a flagged stretch: no block may use it
    zs = []
    for _ in range(runs):
        # one draw per run, shared by the day (as a calibration error), with the sigma's time pattern
        err = scale * sys_sig * rng.normal(size=3) + rng.normal(0.0, white, (n, 3))
        r, start, z, _z_sample, _sig, wh = block_pulls(err, sigma, good, range_index, rate)
        assert np.all(wh > 0.5 * white) and np.all(wh < 1.5 * white)
        zs.append(z)
    assert set(r.tolist()) == {0, 1} and np.count_nonzero(r == 0) == 8 and np.count_nonzero(r == 1) == 2
    assert not np.any((start < 300 / rate) & (start + 60.0 > 100 / rate))
    assert np.all(range_index[(start * rate).astype(int)] == r)
    return np.array(zs)


@pytest.mark.parametrize("scale", [1.0, 2.0, 0.5])
def test_block_pulls_measure_the_systematic_error_against_the_systematic_sigma(scale):
    z = _synthetic(scale)
    rms = np.sqrt(np.mean(z[:, 0, :] ** 2, axis=0))       # one block, 200 independent runs, per axis
    lo, hi = rms_interval(200, level=1.0 - 1e-4)
    assert np.all(rms > scale * lo) and np.all(rms < scale * hi)


def test_rms_interval_is_the_chi_quantile():
    lo, hi = rms_interval(30)
    from scipy.stats import chi2

    assert lo == pytest.approx(np.sqrt(chi2.ppf(0.025, 30) / 30))
    assert hi == pytest.approx(np.sqrt(chi2.ppf(0.975, 30) / 30))
    assert lo < 1.0 < hi


@pytest.mark.slow
def test_quick_demo_calibration_sigma_covers_its_error_over_seeds():
    """Three quick demos (three calibration draws): each axis's first range-0 block pull, over the
    runs, must have the rms of three standard normals (chi with 3 dof, two-sided 1e-3 in all,
    Bonferroni over the three axes): a sigma off by a factor of about three fails."""
    seeds = (2007, 2008, 2009)
    runs = [demo_sigma_run(s, quick=True) for s in seeds]
    tab = demo_sigma_table(runs)
    lo, hi = rms_interval(len(seeds), level=1.0 - 1e-3 / 3)
    first = np.array([run.z[run.block_range == 0][0] for run in runs])
    rms = np.sqrt(np.mean(first ** 2, axis=0))
    assert np.all(rms > lo) and np.all(rms < hi), (rms, lo, hi)
    assert np.all(np.isfinite(tab.within_run_std)) and tab.runs == len(seeds)
    # the calibration-only sigma is the small part of the total (the simulated noise is 0.03 nT)
    assert np.all(tab.sigma_nT[0] > 0) and np.all(tab.sigma_nT[0] < 0.03)


@pytest.mark.slow
def test_terms_add_up_to_the_error_and_their_variances_to_the_reported_one():
    """One quick demo split by term (:func:`demo_sigma_terms_run`): the terms' errors sum to the L1's
    error (the chain is linear in each term to far below its sigma), the terms' variances to the L1's
    ``B_sc_sigma²``, the fully true chain leaves only the quantization (which a block mean removes), and
    the blocks are the coverage run's."""
    from fluxcal.demo_sigma import TERMS, demo_sigma_terms_run

    run = demo_sigma_terms_run(2007, quick=True)
    assert run.error_nT.shape == (len(TERMS), run.block_range.size, 3)
    assert np.all(np.abs(run.closure_nT) < 1e-3 * run.total_sigma_nT)
    np.testing.assert_allclose(np.sqrt((run.sigma_nT ** 2).sum(axis=0)), run.total_sigma_nT, rtol=1e-4)
    q = TERMS.index("quantization")
    assert np.all(np.abs(run.error_nT[q]) < 0.05 * run.sigma_nT[q])
    # the calibration's own terms are not negligible against their sigmas: the split tests something
    a = TERMS.index("alignment")
    assert np.sqrt(np.mean((run.error_nT[a] / run.sigma_nT[a]) ** 2)) > 0.2
    assert set(run.block_range.tolist()) == {0, 1} and len(run.param_pull) == len(run.param_names)
    assert np.all(np.isfinite(run.param_pull)) and np.all(np.isfinite(run.align_pull))
