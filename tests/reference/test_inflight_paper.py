"""Published values of the in-flight error budget.

Source: the seed paper (Shimizu, H., et al.: Ground calibration of the high-sensitivity SELENE lunar
magnetometer LMAG, Earth Planets Space, 60, 353–363, 2008), section 3.3: condition numbers "about 2400"
(six parameters, eq. 17) and "about 17" (five,
eqs. 20-23) at α = β = 0, γ = 0 or 45°, Table 9 models at 2.0 A; the one-measurement errors of
eqs. (24)-(25) at 2.0 A and the one-calibration-set errors of eqs. (26)-(27) (2.6 A, 288
samples).  The paper does not state the noise level behind eqs. (24)-(25); the tests below
find it (0.1 nT / √2 per component) and show which printed values are mutually inconsistent.
"""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.inflight import ALL_PARAMS, DEFAULT_FREE, PAPER_NOISE_NT, budget_for_profile

EQ24_25 = {"dx_m": 8.8e-2, "dz_m": 3.7e-1, "alpha_deg": 1.59, "beta_deg": 3.86, "gamma_deg": 2.22}
EQ26_27 = {"dx_m": 4.0e-3, "dz_m": 1.6e-2, "alpha_deg": 6.9e-2, "beta_deg": 1.8e-1, "gamma_deg": 1.0e-1}
# half a unit in the last printed digit
HALF_ULP = {"dx_m": 0.05e-2, "dz_m": 0.05e-1, "alpha_deg": 0.005, "beta_deg": 0.005, "gamma_deg": 0.005}
HALF_ULP_27 = {"dx_m": 0.05e-3, "dz_m": 0.05e-2, "alpha_deg": 0.05e-2, "beta_deg": 0.05e-1, "gamma_deg": 0.05e-1}


@pytest.mark.parametrize("gamma", [0.0, 45.0])
def test_condition_numbers(gamma: float) -> None:
    six = budget_for_profile(current_A=2.0, free=ALL_PARAMS, attitude_deg=(0, 0, gamma))
    five = budget_for_profile(current_A=2.0, free=DEFAULT_FREE, attitude_deg=(0, 0, gamma))
    assert six.condition_number == pytest.approx(2400, rel=0.02)      # ours: 2417
    assert five.condition_number == pytest.approx(17, rel=0.02)       # ours: 16.89


def test_condition_number_is_the_same_for_any_gamma_at_alpha_beta_zero() -> None:
    """At α = β = 0, V(γ) = diag(R1(γ), R1(γ)) V(0): the singular values do not depend on γ."""
    ref = budget_for_profile(free=ALL_PARAMS).singular_values
    for g in (10.0, 45.0, 90.0, 170.0):
        np.testing.assert_allclose(budget_for_profile(free=ALL_PARAMS, attitude_deg=(0, 0, g)).singular_values,
                                   ref, rtol=1e-10)
    # β ≠ 0 changes it (the Euler angles approach gimbal lock at β = 90°)
    assert (budget_for_profile(attitude_deg=(0, 89, 0)).condition_number
            > 5 * budget_for_profile().condition_number)


def test_noise_assumption_behind_eqs_24_25() -> None:
    """Every printed error of eqs. (24)-(25) implies the same per-component noise: 0.1/√2 nT."""
    unit = budget_for_profile(current_A=2.0, noise_nT=1.0, samples=1).sigma
    implied = np.array([EQ24_25[k] / unit[k] for k in EQ24_25])
    assert np.all(np.abs(implied / PAPER_NOISE_NT - 1) < 0.01), implied
    assert np.std(implied) / np.mean(implied) < 0.003


@pytest.mark.parametrize(("label", "noise", "matches"), [
    ("Table 1 noise 0.1 nT per component", 0.1, False),
    ("0.1 nT / sqrt(2): mean of a +I/-I pair, or 0.1 nT on each of 2 readings differenced", 0.1 / np.sqrt(2), True),
    ("0.1 nT as the length of the noise vector (0.1/sqrt(3) per component)", 0.1 / np.sqrt(3), False),
    ("0.05 nT calibration-coil accuracy", 0.05, False),
    ("0.002 nT range-0 resolution", 0.002, False),
    ("quantization 0.002/sqrt(12) nT", 0.002 / np.sqrt(12), False),
])
def test_candidate_noise_assumptions(label: str, noise: float, matches: bool) -> None:
    """Systematic test of candidate noise levels against all five printed values of eqs. (24)-(25)."""
    b = budget_for_profile(current_A=2.0, noise_nT=noise, samples=1).sigma
    within = all(abs(b[k] - v) <= HALF_ULP[k] + 0.01 * v for k, v in EQ24_25.items())
    assert within is matches, (label, {k: b[k] for k in EQ24_25})


def test_eqs_24_25_reproduced() -> None:
    b = budget_for_profile(current_A=2.0, noise_nT=PAPER_NOISE_NT, samples=1).sigma
    for k, v in EQ24_25.items():
        assert b[k] == pytest.approx(v, abs=HALF_ULP[k] + 0.005 * v), k


def test_eqs_26_27_scalings_and_the_inconsistent_values() -> None:
    """2.6 A divides the errors by 1.3 and 288 samples by √288.  dx, β, γ of eqs. (26)-(27) follow
    within rounding; α (printed 0.069, computed 0.0722) and Δz (printed 1.6e-2, computed 1.68e-2)
    do not, and no single factor maps eq. (25) onto eq. (27)."""
    b20 = budget_for_profile(current_A=2.0, noise_nT=PAPER_NOISE_NT, samples=1).sigma
    b26 = budget_for_profile(current_A=2.6, noise_nT=PAPER_NOISE_NT, samples=288).sigma
    for k in b20:
        assert b26[k] == pytest.approx(b20[k] / (1.3 * np.sqrt(288)), rel=1e-12)
    for k in ("dx_m", "beta_deg", "gamma_deg"):
        assert abs(b26[k] - EQ26_27[k]) <= HALF_ULP_27[k] + 0.005 * EQ26_27[k], k
    assert b26["alpha_deg"] == pytest.approx(0.0722, abs=0.0005)      # printed 6.9e-2: 4.6 % lower
    assert b26["dz_m"] == pytest.approx(0.0168, abs=0.0001)           # printed 1.6e-2: truncated, not rounded
    # the computed scaling from one measurement to one set is a single factor, 1.3 sqrt(288) = 22.06 ...
    factor = {k: b20[k] / b26[k] for k in b20}
    assert all(f == pytest.approx(22.06, abs=0.01) for f in factor.values()), factor
    # ... and it maps the printed eq. 25 onto the printed eq. 27 within rounding except for alpha and dz
    off = sorted(k for k in EQ24_25 if abs(EQ24_25[k] / factor[k] - EQ26_27[k]) > HALF_ULP_27[k] + 0.005 * EQ26_27[k])
    assert off == ["alpha_deg", "dz_m"]


def test_one_calibration_set_reaches_order_0_1_degree() -> None:
    """The paper's conclusion: one set at 2.6 A and 288 samples gives about 0.1° (β: 0.17°)."""
    b = budget_for_profile(current_A=2.6, noise_nT=PAPER_NOISE_NT, samples=288).sigma
    assert max(b["alpha_deg"], b["beta_deg"], b["gamma_deg"]) < 0.2
