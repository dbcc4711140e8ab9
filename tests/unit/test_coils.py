"""CoilModel: construction, files, evaluation conventions, current scaling."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fluxcal.coils import CoilModel, builtin_coil_models, load_coil_model
from fluxcal.errors import FluxcalError, InputError
from tests.strategies_coils import random_model, random_points, seeds

NOMINAL = np.array([11.724, 0.0, 0.0])


def test_builtins_listed_and_loaded():
    assert builtin_coil_models() == ["selene-samc-a", "selene-samc-b"]
    for name in builtin_coil_models():
        m = CoilModel.builtin(name)
        assert m.name == name
        assert m.reference_radius_m == 2.1 and m.current_A == 2.0 and m.max_current_A == 2.6
        assert m.degree == 4 and m.degrees.size == 14
    assert load_coil_model("selene-samc-a").coefficient("g", 1, 0) == 223.0395


def test_unknown_builtin_names_choices():
    with pytest.raises(InputError, match="selene-samc-a"):
        load_coil_model("selene-samc-c")


def test_dipole_g10_is_axial_and_signed():
    """g_1^0 > 0: V = a³ g10 cosθ / r², so on +z B = (0, 0, 2 g10 (a/r)³) (B = −∇V)."""
    m = CoilModel("d", 1.0, 1.0, [1], [0], [10.0], [0.0])
    np.testing.assert_allclose(m.field([0, 0, 2.0]), [0, 0, 2 * 10.0 / 8], atol=1e-14)
    np.testing.assert_allclose(m.field([2.0, 0, 0]), [0, 0, -10.0 / 8], atol=1e-14)
    np.testing.assert_allclose(m.potential([0, 0, 2.0]), 10.0 / 4, rtol=1e-14)


def test_dipole_g11_h11_follow_phi_from_x_toward_y():
    """g_1^1 is a dipole along x, h_1^1 along y (φ from +x toward +y)."""
    gx = CoilModel("x", 1.0, 1.0, [1], [1], [5.0], [0.0])
    hy = CoilModel("y", 1.0, 1.0, [1], [1], [0.0], [5.0])
    np.testing.assert_allclose(gx.field([3.0, 0, 0]), [2 * 5 / 27, 0, 0], atol=1e-14)
    np.testing.assert_allclose(hy.field([0, 3.0, 0]), [0, 2 * 5 / 27, 0], atol=1e-14)


def test_shapes_broadcast():
    m = CoilModel.builtin("selene-samc-a")
    pts = np.ones((4, 5, 3)) * [3.0, 1.0, -2.0]
    assert m.field(pts).shape == (4, 5, 3)
    assert m.potential(pts).shape == (4, 5)
    b, g = m.field_and_gradient(pts)
    assert b.shape == (4, 5, 3) and g.shape == (4, 5, 3, 3)
    assert m.field(NOMINAL).shape == (3,)


@given(seeds, st.floats(-5, 5).filter(lambda c: abs(c) > 1e-3))
@settings(max_examples=20)
def test_current_scaling_is_linear(seed, current):
    rng = np.random.default_rng(seed)
    m = random_model(rng, 5)
    p = random_points(rng, 7)
    b, g = m.field_and_gradient(p, current=current)
    b0, g0 = m.field_and_gradient(p)
    np.testing.assert_allclose(b, b0 * current / m.current_A, rtol=1e-13, atol=1e-13 * np.abs(b0).max())
    np.testing.assert_allclose(g, g0 * current / m.current_A, rtol=1e-13, atol=1e-13 * np.abs(g0).max())
    np.testing.assert_allclose(m.potential(p, current), m.potential(p) * current / m.current_A, rtol=1e-12)


def test_toml_round_trip(tmp_path):
    m = CoilModel.builtin("selene-samc-b")
    out = tmp_path / "m.toml"
    m.to_toml(out)
    back = CoilModel.from_toml(out)
    assert back.rows() == m.rows()
    assert back.reference_radius_m == m.reference_radius_m and back.current_A == m.current_A
    assert back.max_current_A == 2.6 and back.name == "selene-samc-b"


def test_toml_round_trip_with_sigma(tmp_path):
    m = CoilModel("s", 2.1, 2.0, [1, 1], [0, 1], [1.0, 2.0], [0.0, 3.0], g_sigma=[0.1, 0.2], h_sigma=[0.0, 0.3])
    m.to_toml(tmp_path / "s.toml")
    back = load_coil_model(tmp_path / "s.toml")
    np.testing.assert_array_equal(back.g_sigma, [0.1, 0.2])
    np.testing.assert_array_equal(back.h_sigma, [0.0, 0.3])


def test_origin_is_refused():
    m = CoilModel.builtin("selene-samc-a")
    with pytest.raises(InputError, match="origin"):
        m.field([[1.0, 0, 0], [0.0, 0.0, 0.0]])


@pytest.mark.parametrize("kw", [dict(degrees=[1], orders=[2]), dict(degrees=[0], orders=[0]),
                                dict(degrees=[1, 1], orders=[1, 1], g=[1.0, 1.0], h=[0.0, 0.0])])
def test_constructor_validates(kw):
    base = dict(name="x", reference_radius_m=1.0, current_A=1.0, g=[1.0], h=[0.0])
    base.update(kw)
    with pytest.raises(FluxcalError):
        CoilModel(**base)


def test_parameters_and_truncation():
    m = CoilModel.builtin("selene-samc-a")
    q = m.parameters()
    assert q.size == 24 and m.parameter_names[:3] == ["g_1_0", "g_1_1", "h_1_1"]
    assert q[2] == -0.3778
    t = m.truncated(2)
    assert t.degree == 2 and t.degrees.size == 5


def test_arrays_are_read_only():
    m = CoilModel.builtin("selene-samc-a")
    with pytest.raises(ValueError):
        m.g[0] = 1.0
