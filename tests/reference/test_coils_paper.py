"""Published values of the coil field models.

Source: the seed paper (Shimizu, H., et al.: Ground calibration of the high-sensitivity SELENE lunar
magnetometer LMAG, Earth Planets Space, 60, 353–363, 2008), section 3.2: Table 9 (Gauss coefficients,
a = 2.1 m, +2 A), eqs. (8)-(9) (field at the nominal MGF-S position (11.724, 0, 0) m) and eq. (19)
(Q_xyz of SAM-C(A), nT/m).

The tests pin the careful computation from Table 9 and compare it with the printed values
to their printed precision.  Where a printed value does not follow from Table 9 the test
asserts the *evidence* (see docs/paper-reproduction.md, "Coil field models"); the code is
never bent to a misprint.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fluxcal.coils import CoilModel

NOMINAL = np.array([11.724, 0.0, 0.0])

TABLE9 = {  # [n, m, g, h], exactly as printed (h = 0 where printed "—")
    "selene-samc-a": [
        [1, 0, 223.0395, 0.0], [1, 1, -155.1038, -0.3778],
        [2, 0, -4.2798, 0.0], [2, 1, -6.2950, 1.3071], [2, 2, 1.2032, -0.7165],
        [3, 0, -4.2728, 0.0], [3, 1, -3.9164, 0.0298], [3, 2, 0.9133, -0.0184], [3, 3, -1.1781, -0.0031],
        [4, 0, 0.3858, 0.0], [4, 1, -0.0314, -0.0150], [4, 2, 0.0592, -0.0594], [4, 3, -0.0191, -0.0038],
        [4, 4, -0.0429, 0.0288]],
    "selene-samc-b": [
        [1, 0, 226.5080, 0.0], [1, 1, 159.8948, -5.1260],
        [2, 0, 5.3552, 0.0], [2, 1, 3.9018, 0.5415], [2, 2, -0.5657, 0.8414],
        [3, 0, -4.1738, 0.0], [3, 1, 4.0347, -0.1824], [3, 2, 0.8367, -0.0123], [3, 3, 1.2309, -0.0158],
        [4, 0, 0.3723, 0.0], [4, 1, -0.0322, 0.0785], [4, 2, -0.0039, 0.0860], [4, 3, 0.1400, 0.0220],
        [4, 4, 0.0369, 0.0069]],
}

EQ8 = {"B": [-1.79, 0.00, -1.27], "F": 2.19}   # SAM-C(A), printed
EQ9 = {"B": [1.83, 0.03, -1.31], "F": 2.33}    # SAM-C(B), printed
EQ19 = np.array([[4.569e-1, -9.909e-4, 3.248e-1],
                 [-9.909e-4, -2.280e-1, -1.977e-4],
                 [3.248e-1, -1.977e-4, -2.288e-1]])

# Our computation from Table 9 (fluxcal, cross-checked against ppigrf in tests/unit/test_coils_sh.py)
OURS_A = [-1.771798, 0.003448, -1.272062]
OURS_B = [1.826927, 0.027947, -1.310131]
OURS_Q_A = np.array([[0.4523511, -9.908674e-4, 0.3248022],
                     [-9.908674e-4, -0.2268843, -1.976900e-4],
                     [0.3248022, -1.976900e-4, -0.2254668]])


@pytest.mark.parametrize("name", list(TABLE9))
def test_builtin_models_are_table9(name):
    m = CoilModel.builtin(name)
    assert m.rows() == [[n, mm, float(g), float(h)] for n, mm, g, h in TABLE9[name]]
    assert (m.reference_radius_m, m.current_A) == (2.1, 2.0)


def test_eq8_samc_a_field_at_nominal_position():
    b = CoilModel.builtin("selene-samc-a").field(NOMINAL)
    np.testing.assert_allclose(b, OURS_A, atol=1e-6)
    # By and Bz agree with eq. (8) to the printed two decimals
    assert round(b[1], 2) == EQ8["B"][1] and round(b[2], 2) == EQ8["B"][2]
    # Bx does not: -1.772 from Table 9 against -1.79 printed (see the g_2^0 test below)
    assert round(b[0], 2) == -1.77 and round(b[0], 2) != EQ8["B"][0]
    assert round(float(np.linalg.norm(b)), 2) == 2.18  # printed 2.19


def test_eq9_samc_b_field_at_nominal_position():
    b = CoilModel.builtin("selene-samc-b").field(NOMINAL)
    np.testing.assert_allclose(b, OURS_B, atol=1e-6)
    assert [round(v, 2) for v in b] == EQ9["B"]  # every component as printed
    F = float(np.linalg.norm(b))
    assert round(F, 2) == 2.25
    # the printed F = 2.33 is not even the norm of the printed components (2.25): a misprint in F
    assert round(F, 2) == round(float(np.linalg.norm(EQ9["B"])), 2) != EQ9["F"]


def test_eq19_gradient_of_samc_a():
    _, G = CoilModel.builtin("selene-samc-a").field_and_gradient(NOMINAL)
    np.testing.assert_allclose(G, OURS_Q_A, rtol=1e-6, atol=1e-10)
    off = ~np.eye(3, dtype=bool)
    # every off-diagonal entry agrees with eq. (19) to its four printed digits
    np.testing.assert_allclose(G[off], EQ19[off], rtol=6e-4)
    # the diagonal does not: 0.4524/-0.2269/-0.2255 against 0.4569/-0.2280/-0.2288
    assert np.all(np.abs(np.diag(G) - np.diag(EQ19)) > 1e-3)
    # ours is traceless (div B = 0), and eq. (19)'s trace equals ours to its printing precision
    assert abs(np.trace(G)) < 1e-9
    assert abs(np.trace(EQ19) - np.trace(G)) < 2e-4


def test_eq8_and_eq19_printed_values_follow_from_g20_with_the_opposite_sign():
    """Evidence: with g_2^0 of SAM-C(A) = +4.2798 (Table 9 prints −4.2798) every printed value
    of eqs. (8) and (19) is reproduced to its printed digits, including F = 2.19.

    g_2^0 changes exactly the quantities that disagree (Bx and the diagonal of Q at a point on
    the x axis) and none of those that agree.
    """
    m = CoilModel.builtin("selene-samc-a")
    g = m.g.copy()
    i = int(np.flatnonzero((m.degrees == 2) & (m.orders == 0))[0])
    g[i] = -g[i]
    flipped = replace(m, g=g)
    b, G = flipped.field_and_gradient(NOMINAL)
    assert [round(v, 2) for v in b] == [-1.79, 0.0, -1.27]
    assert round(float(np.linalg.norm(b)), 2) == EQ8["F"]
    for i in range(3):
        for j in range(3):
            assert f"{G[i, j]:.3e}" == f"{EQ19[i, j]:.3e}", (i, j, G[i, j], EQ19[i, j])


def test_samc_b_gradient_has_the_same_tendency():
    """Section 3.3: 'The tendency is the same for the matrix for SAM-C(B)' — small y-derivatives."""
    _, G = CoilModel.builtin("selene-samc-b").field_and_gradient(NOMINAL)
    big = np.abs(G[[0, 0, 2], [0, 2, 2]]).min()
    small = np.abs(G[[0, 1, 2], [1, 2, 1]]).max()
    assert small < big / 30


@pytest.mark.parametrize("name", list(TABLE9))
def test_flight_current_scales_the_nominal_field(name):
    """2.6 A in flight (section 3.2): the field is 1.3 times that of eqs. (8)-(9)."""
    m = CoilModel.builtin(name)
    np.testing.assert_allclose(m.field(NOMINAL, current=2.6), 1.3 * m.field(NOMINAL), rtol=1e-14)


def test_degree_contributions_at_nominal_position():
    """Degrees 3-4 contribute < 0.01 nT at the nominal position (cf. 'n >= 5 ... less than 0.01 nT')."""
    for name in TABLE9:
        m = CoilModel.builtin(name)
        d = np.abs(m.field(NOMINAL) - m.truncated(2).field(NOMINAL)).max()
        assert d < 0.01
