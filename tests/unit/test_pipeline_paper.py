"""Published values behind the pipeline: Table 1 (ranges, resolution) against Table 6 (sensitivities).

Source: Shimizu, H., et al.: Ground calibration of the high-sensitivity SELENE lunar magnetometer LMAG,
Earth Planets Space, 60, 353–363, 2008, Table 1 (dynamic range ±64, ±256, ±1024, ±65536 nT; 16-bit
resolution 0.002, 0.008, 0.03, 2.0 nT)
and Table 6 (sensitivities A in nT/digit).
"""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.pipeline import calibrate, quality
from fluxcal.profile import load_profile
from tests.strategies_pipeline import calibration

TABLE1 = {0: (64.0, 0.002), 1: (256.0, 0.008), 2: (1024.0, 0.03), 3: (65536.0, 2.0)}


@pytest.mark.parametrize("r", [0, 1, 2, 3])
def test_table1_resolution_is_the_nominal_span_over_2_to_the_15(r):
    """Table 1's resolution is the nominal span / 2^15, printed to one significant figure."""
    span, res = TABLE1[r]
    assert float(f"{span / 2**15:.1g}") == pytest.approx(res, rel=0.03)


@pytest.mark.parametrize("r", [0, 1, 2, 3])
def test_measured_sensitivity_exceeds_nominal_resolution(r):
    """Table 6's A is 17-19 % (ranges 0-2) and 4-6 % (range 3) above span / 2^15: the real full scale
    32767·A exceeds Table 1's span, so the pipeline flags saturation at the ADC limits, not at the span."""
    span, _ = TABLE1[r]
    a = load_profile("selene-lmag").ranges[r].sensitivity
    ratio = a / (span / 2**15)
    lo, hi = (1.16, 1.20) if r < 3 else (1.04, 1.07)
    assert np.all((ratio > lo) & (ratio < hi))
    assert np.all(32767 * a > span)


def test_near_full_scale_not_flagged_but_adc_limit_is():
    cal = calibration()
    d = np.array([[32766.0, 0, 0], [32767.0, 0, 0]])
    out = calibrate(np.zeros(2, np.int64), np.zeros(2), d, np.full(2, 14.7), quality.digit_flags(d), [cal])
    assert out["quality"][0] == 0 and out["quality"][1] == quality.SATURATED
    assert out["b_sensor"][0, 0] > 64.0  # beyond Table 1's nominal ±64 nT, still a valid reading


def test_accuracy_budget_range0_10nT_is_about_0p1_nT():
    """Section 4 of the paper: about 0.1 nT accuracy. For a 10 nT field in range 0 the propagated
    per-component sigma is 0.100-0.105 nT, dominated by the 0.1 nT offset uncertainty."""
    from fluxcal.simulate.telemetry import digits_from_field
    from tests.strategies_pipeline import truth

    cal = truth(temperature_model=False)   # the parameters of calibration(temperature_model=False)'s documents
    b = np.array([[10.0, 0, 0], [0, 10.0, 0], [0, 0, 10.0]])
    d, _ = digits_from_field(b, np.zeros(3, int), np.full(3, 20.0), cal)
    out = calibrate(np.zeros(3, np.int64), np.zeros(3), d.astype(float), np.full(3, 20.0), np.zeros(3, np.uint16),
                    [calibration(temperature_model=False)])
    assert np.all((out["sigma_sc"] > 0.0999) & (out["sigma_sc"] < 0.106))
