"""Published ground-calibration values of the seed paper (Shimizu, H., et al.: Ground calibration of the
high-sensitivity SELENE lunar magnetometer LMAG, Earth Planets Space, 60, 353–363, 2008), section 2.1:
eq. 6, Tables 2-6, checked against careful computation.

Source of every printed number: the paper's Tables 3-6 as transcribed in ``fluxcal.ground.paper``.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from fluxcal import geometry as geo
from fluxcal.ground.identifiability import analyze_design
from fluxcal.ground.paper import (
    EQ6_SETUPS,
    TABLE3_SENSOR_DEG,
    TABLE4_COIL_DEG,
    TABLE5_INTERAXIS_DEG,
    TABLE6_SENSITIVITY,
)


def _interaxis(table3: list[float], table4: list[float]) -> tuple[list[float], list[float]]:
    ce = geo.c_epsilon(np.radians(table3[:3]), np.radians(table3[3:]))
    cd = geo.c_delta(np.radians(table4[:3]), np.radians(table4[3:]))
    s, c = geo.sensor_interaxis_angles(ce), geo.coil_interaxis_angles(cd)
    return ([float(np.degrees(s[k])) for k in ("xy", "yz", "zx")],
            [float(np.degrees(c[k])) for k in ("xy", "yz", "zx")])


@pytest.mark.parametrize("table", [TABLE3_SENSOR_DEG, TABLE4_COIL_DEG], ids=["table3", "table4"])
def test_printed_average_is_the_mean_of_ranges_1_to_3(table):
    """Tables 3-4: the 'Average of range-1,2,3' row is the plain mean of the three rows (to rounding)."""
    mean = np.mean([table[r] for r in (1, 2, 3)], axis=0)
    np.testing.assert_allclose(mean, table["avg"], atol=0.0008)


def test_table5_from_the_printed_averages():
    """Table 5 computed with eqs. (3)-(4) from the printed averages: sensor (89.70, 89.72, 89.90), coil
    (89.88, 89.98, 89.91); printed (89.61, 89.73, 89.89) and (89.84, 89.98, 89.97)."""
    s, c = _interaxis(TABLE3_SENSOR_DEG["avg"], TABLE4_COIL_DEG["avg"])
    np.testing.assert_allclose(s, [89.704, 89.717, 89.896], atol=0.001)
    np.testing.assert_allclose(c, [89.875, 89.979, 89.913], atol=0.001)
    # agreement with the print only for YZ (both) and sensor ZX
    assert abs(s[1] - TABLE5_INTERAXIS_DEG["sensor"][1]) < 0.015
    assert abs(c[1] - TABLE5_INTERAXIS_DEG["coil"][1]) < 0.005
    assert abs(s[0] - TABLE5_INTERAXIS_DEG["sensor"][0]) > 0.08


def test_printed_table5_is_out_of_reach_of_any_sign_convention():
    """To first order 90° − angle(x, y) = φx + φy (sensor) and ϕx + ϕy (coil), 90° − angle(z, x) = θx + φz
    and λx + ϕz.  Flipping the sign convention of any angle only changes the signs in these sums, so the
    printed deviations 0.39 (sensor XY), 0.16 (coil XY) and 0.03 (coil ZX) cannot follow from the printed
    averages: no signed sum of the two angles comes within 0.02 of them (second-order terms < 0.003°)."""
    t3, t4 = TABLE3_SENSOR_DEG["avg"], TABLE4_COIL_DEG["avg"]
    cases = [(90 - TABLE5_INTERAXIS_DEG["sensor"][0], t3[0], t3[1]),
             (90 - TABLE5_INTERAXIS_DEG["coil"][0], t4[0], t4[1]),
             (90 - TABLE5_INTERAXIS_DEG["coil"][2], t4[3], t4[2])]
    for printed, a, b in cases:
        sums = [abs(sa * a + sb * b) for sa, sb in itertools.product((1, -1), repeat=2)]
        assert min(abs(printed - v) for v in sums) > 0.02
    # the same, computed exactly: flip the signs of the two angles involved and compute Table 5 with Cε, Cδ
    for part, k, (i, j) in (("sensor", 0, (0, 1)), ("coil", 0, (0, 1)), ("coil", 2, (3, 2))):
        for si, sj in itertools.product((1, -1), repeat=2):
            a3, a4 = list(t3), list(t4)
            tab = a3 if part == "sensor" else a4
            tab[i], tab[j] = si * tab[i], sj * tab[j]
            s_, c_ = _interaxis(a3, a4)
            got = (s_ if part == "sensor" else c_)[k]
            assert abs(got - TABLE5_INTERAXIS_DEG[part][k]) > 0.02, (part, k, si, sj, got)
    # the exact angles differ from the first-order sums by less than 0.003 degrees
    s, _c = _interaxis(t3, t4)
    assert abs((90 - s[0]) - (t3[0] + t3[1])) < 0.003


def test_two_setups_do_not_suffice():
    """Section 2.1 claims two setups (21 conditions for 21 unknowns) suffice; the Jacobian of any two
    of eq. (6)'s setups has rank <= 14 of 15 (a common rotation about the shared axis is free)."""
    ks = {k: np.array(v, dtype=float) for k, v in EQ6_SETUPS.items()}
    for a, b in itertools.combinations("123", 2):
        assert analyze_design(np.stack([ks[a], ks[b]])).rank <= 14
    assert analyze_design(np.stack(list(ks.values()))).rank == 15


@pytest.fixture(scope="module")
def paper_fit():
    from fluxcal.ground import fit_campaign
    from fluxcal.simulate.ground import simulate_ground

    sim = simulate_ground(seed=2026)
    return sim, fit_campaign(sim.campaign())


@pytest.mark.parametrize("rng_index", [0, 1, 2, 3])
def test_table6_sensitivities_recovered_to_printed_precision(paper_fit, rng_index):
    """Table 6 as the truth of a simulated campaign: the estimates round to the printed value within one
    unit of its last digit (our one-sigma is 4-5e-6 nT/digit for ranges 0-1, comparable to that digit)."""
    _sim, res = paper_fit
    printed, _pm = TABLE6_SENSITIVITY[rng_index]
    dec = 3 if rng_index == 3 else 5
    est = res.ranges[rng_index].params[:3]
    assert np.all(np.abs(np.round(est, dec) - np.array(printed)) <= 1.01 * 10.0 ** -dec)
    if rng_index == 3:
        np.testing.assert_allclose(np.round(est, dec), printed)


def test_table3_table4_rows_recovered(paper_fit):
    """The ranges 1-3 rows of Tables 3-4 (the truth) come back within 3 sigma and the average of the used
    ranges matches the printed average to within its uncertainty."""
    sim, res = paper_fit
    assert res.ranges_used == (1, 2, 3)
    printed = np.radians(np.concatenate([TABLE3_SENSOR_DEG["avg"], TABLE4_COIL_DEG["avg"]]))
    assert np.all(np.abs(res.average - printed) < 3 * res.average_sigma + np.radians(0.0008))
    for r in (1, 2, 3):
        assert np.all(np.abs(res.ranges[r].params - sim.truth[r]) < 3 * res.ranges[r].sigma)
