"""The linearity verdict (fluxcal.ground.linearity): "out of spec" needs a detected non-linearity."""

from __future__ import annotations

import numpy as np

from fluxcal.ground.linearity import linearity_test


def _runs(nu_first: float, sigma: float, runs: int = 9, c: int = 2) -> tuple[np.ndarray, np.ndarray]:
    nu = np.zeros((runs, c))
    nu[0, 0] = nu_first
    cov = np.broadcast_to(np.eye(c) * sigma**2, (runs, c, c)).copy()
    return nu, cov


def test_one_large_uncertain_coefficient_in_an_undetected_set_is_not_out_of_spec():
    # 18 coefficients, one at 4.2 sigma: its Bonferroni lower bound with z clears the spec, but the joint
    # Wald test over all 18 is not significant -- the data do not show a non-linearity at all
    nu, cov = _runs(0.021, 0.005)
    t = linearity_test(nu, cov, dof=15.0)
    assert not t.detected
    assert t.verdict == "not resolved" and not t.out_of_spec


def test_a_clear_non_linearity_above_the_spec_is_out_of_spec():
    nu, cov = _runs(0.02, 0.001)
    t = linearity_test(nu, cov, dof=15.0)
    assert t.detected and t.out_of_spec and t.verdict == "out of spec"


def test_a_small_well_measured_linear_response_is_within_spec():
    nu, cov = _runs(1e-5, 1e-5)
    t = linearity_test(nu, cov, dof=np.inf)
    assert not t.detected and t.within_spec and t.verdict == "within spec"
