"""SPIN.json as calibrations of the one calibration model (fluxcal.calibration.spin)."""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.calibration.model import Calibration
from fluxcal.calibration.spin import calibrations_from_spin
from fluxcal.errors import InputError
from fluxcal.simulate.spinner import simulate_spinner
from fluxcal.spin import correct_spin, fit_spin


def test_each_interval_applies_as_the_spin_correction_and_survives_cal_json():
    sim = simulate_spinner(hours=2, spin_period_s=9, seed=21, heater_moment=0.0)
    m = sim.m["outboard"]
    fit = fit_spin(sim.time, sim.phase_deg, m, interval_hours=1.0)
    cals = calibrations_from_spin(fit.to_dict("spinner", "0"), sensor="MAGo")
    assert len(cals) == len(fit.intervals) == 2
    t = sim.time.astype(np.int64)
    for cal, iv in zip(cals, fit.intervals, strict=True):
        inside = cal.covers(t)
        assert inside.sum() == iv.n_samples
        got = cal.apply(m[inside], np.zeros(inside.sum(), int))
        np.testing.assert_allclose(got["b_sensor"], correct_spin(m[inside], iv.k, iv.offset_nT), rtol=0, atol=1e-9)
        assert np.all(np.isfinite(got["sigma_sensor"]))
        back = Calibration.from_json(cal.to_json())
        np.testing.assert_allclose(back.apply(m[inside], np.zeros(inside.sum(), int))["b_sensor"], got["b_sensor"],
                                   rtol=0, atol=1e-12)
        assert cal.provenance["kind"] == "spin" and set(cal.provenance["undetermined"]) == set(iv.undetermined)


def test_a_document_without_intervals_is_refused():
    with pytest.raises(InputError, match="at least one interval"):
        calibrations_from_spin({"instrument": "x", "intervals": []})
    with pytest.raises(InputError, match=r"intervals\[0\]"):
        calibrations_from_spin({"instrument": "x", "intervals": [{"matrix": {}}]})
