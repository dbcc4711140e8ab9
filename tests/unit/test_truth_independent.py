"""The telemetry simulator's truth is built independently of the pipeline's geometry.

Layer 2 (exact cross-checks): eq. (3) written out in :mod:`fluxcal.simulate._truth` against
:func:`fluxcal.geometry.c_epsilon_from_angles`, hand-computed rows, and a check that a wrong Cε in
the pipeline's geometry (hence in the calibration model the pipeline applies) does not reach the
simulated digits (so it cannot cancel in the round trip).
"""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.geometry import c_epsilon_from_angles
from fluxcal.simulate._truth import c_epsilon_truth
from fluxcal.simulate.telemetry import TelemetryTruth, digits_from_field, simulate_telemetry, true_calibration


def test_eq3_written_out_matches_geometry_for_random_angles() -> None:
    g = np.random.default_rng(16)
    for a in g.uniform(-0.3, 0.3, (100, 6)):
        np.testing.assert_allclose(c_epsilon_truth(a), c_epsilon_from_angles(a), rtol=0, atol=1e-15)


@pytest.mark.parametrize(("k", "row", "expected"), [
    (0, 0, (0.0, 1.0, 0.0)),   # φx = 90°: the x sensor lies along mirror y
    (1, 1, (1.0, 0.0, 0.0)),   # φy = 90°: the y sensor lies along mirror x
    (2, 2, (1.0, 0.0, 0.0)),   # φz = 90°: the z sensor lies along mirror x
    (3, 0, (0.0, 0.0, 1.0)),   # θx = 90°: out of plane towards z
    (4, 1, (0.0, 0.0, 1.0)),   # θy = 90°: out of plane towards z
    (5, 2, (0.0, 1.0, 0.0)),   # θz = 90°: out of the z-x plane towards y
])
def test_eq3_rows_by_hand(k: int, row: int, expected: tuple[float, float, float]) -> None:
    a = np.zeros(6)
    a[k] = np.pi / 2
    m = c_epsilon_truth(a)
    np.testing.assert_allclose(m[row], expected, atol=1e-15)
    others = [i for i in range(3) if i != row]
    np.testing.assert_allclose(m[others], np.eye(3)[others], atol=0)


def test_wrong_pipeline_c_eps_does_not_reach_the_simulated_digits(monkeypatch: pytest.MonkeyPatch) -> None:
    cal = true_calibration("selene-lmag")
    sim = simulate_telemetry(n=256, seed=4, cal=cal)
    right = cal.model.sensor().ranges[0].matrix
    # a convention error in the pipeline's Cε (transposed rows), in geometry and on the truth's helper ...
    import fluxcal.geometry

    wrong = fluxcal.geometry.c_epsilon_from_angles
    monkeypatch.setattr(fluxcal.geometry, "c_epsilon_from_angles", lambda a: wrong(a).T)
    monkeypatch.setattr(TelemetryTruth, "c_eps", property(lambda self: c_epsilon_from_angles(
        self.sensor_angles_rad).T))
    assert not np.allclose(cal.c_eps, c_epsilon_truth(cal.sensor_angles_rad))
    fresh = true_calibration("selene-lmag")   # its model is built with the wrong Cε: the pipeline would see it
    assert not np.allclose(fresh.model.sensor().ranges[0].matrix, right)
    # ... leaves the forward model untouched: the simulator uses its own eq. (3)
    again = simulate_telemetry(n=256, seed=4, cal=cal)
    np.testing.assert_array_equal(again.digits, sim.digits)
    np.testing.assert_array_equal(again.range, sim.range)
    d, _ = digits_from_field(sim.b_sc, sim.range, sim.temperature_C, cal, sim.time_ns)
    np.testing.assert_array_equal(d, sim.digits)
