"""The χ² acceptance limits live on the result objects, and the requirements read the same numbers.

The limit 1 + 3 √(2/dof) is three standard deviations of a reduced χ² above its mean of 1; a fit of
simulated data with the right model and noise falls below it (the simulations here are seeded).
"""

from __future__ import annotations

import math
import warnings

import pytest

from fluxcal._results import chi2_limit
from fluxcal.experiments.requirements import ground_requirements, lack_of_fit_dof
from fluxcal.ground import GroundFitter
from fluxcal.ground.model import lack_of_fit_dof as model_dof
from fluxcal.inflight import fit_events
from fluxcal.profile import load_profile
from fluxcal.simulate.ground import simulate_ground
from fluxcal.simulate.samc import simulate_samc


def test_the_limit_is_three_sigma_of_the_reduced_chi2():
    for dof in (1, 12, 200, 10_000):
        assert chi2_limit(dof) == pytest.approx(1 + 3 * math.sqrt(2 / dof))
        assert chi2_limit(dof, n_sigma=1.0) - 1 == pytest.approx((chi2_limit(dof) - 1) / 3)
    assert chi2_limit(0.2) == chi2_limit(1)          # fewer than one degree of freedom counts as one


def test_the_model_counts_nine_slopes_per_setup_less_fifteen_parameters():
    assert [model_dof(s) for s in (1, 2, 3, 6)] == [1, 3, 12, 39]


def test_the_ground_result_carries_its_limit_and_the_requirement_uses_it():
    prof = load_profile("selene-lmag")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = GroundFitter(random_state=0).fit(simulate_ground(prof, seed=3, samples_per_level=16).campaign())
    doc = res.to_dict()
    for r, fit in res.ranges.items():
        assert fit.lack_of_fit_dof == model_dof(len(fit.setups)) == lack_of_fit_dof(doc["ranges"][str(r)])
        assert fit.lack_of_fit_chi2_limit == chi2_limit(fit.lack_of_fit_dof)
        assert fit.lack_of_fit_chi2 < fit.lack_of_fit_chi2_limit   # right model, simulated noise
    limits = [q.limit for q in ground_requirements(doc) if "χ²" in q.name]
    assert limits == [res.ranges[r].lack_of_fit_chi2_limit for r in sorted(res.ranges, key=str)]


def test_the_alignment_fit_carries_its_limit():
    sim = simulate_samc(n_events=6, seed=5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_events(sim.columns, load_profile("selene-lmag"))
    assert fit.chi2_limit == chi2_limit(fit.dof)
    assert fit.chi2_reduced < fit.chi2_limit
