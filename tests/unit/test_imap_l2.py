"""fluxcal.calibration.imap_l2 without the oracle: conventions, IMAP's rules, the offsets CDF, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.calibration.imap_l2 import (
    IMAP_FILLVAL,
    apply_gradiometry,
    apply_l1d_calibration,
    apply_l2_offsets,
    apply_spin_offsets,
    spin_l1d_calibration,
    write_l1d_calibration_cdf,
    write_l2_offsets_cdf,
)
from fluxcal.errors import InputError

T0 = 771_681_679_651_590_332  # a TT2000 of 2024


def test_gradiometry_convention_and_compat():
    rng = np.random.default_rng(1)
    t = T0 + np.arange(50, dtype=np.int64) * 500_000_000
    bo, bi = rng.normal(0, 10, (50, 3)), rng.normal(0, 10, (50, 3))
    k = np.array([[0.2, 0.05, 0.0], [0.0, 0.3, 0.0], [0.1, 0.0, 0.25]])
    g, d = apply_gradiometry(t, bo, t, bi, k)
    np.testing.assert_allclose(d, bi - bo, atol=1e-12)
    np.testing.assert_allclose(g, bo - (k @ (bi - bo).T).T, atol=1e-12)
    gc, _ = apply_gradiometry(t, bo, t, bi, k, imap_compat=True)
    np.testing.assert_allclose(gc, bo - (k.T @ (bi - bo).T).T, atol=1e-12)
    gs, _ = apply_gradiometry(t, bo, t, bi, 0.3)
    np.testing.assert_allclose(gs, bo - 0.3 * (bi - bo), atol=1e-12)


def test_spin_offsets_interval_rule():
    t = T0 + np.arange(10, dtype=np.int64) * 10**9
    v = np.ones((10, 3))
    v[4, 0] = IMAP_FILLVAL
    te = np.array([t[0] - 5, t[3], t[7]])
    out = apply_spin_offsets(t, v, te, [1.0, 2.0, 3.0], [10.0, 20.0, 30.0], 0.5)
    np.testing.assert_array_equal(out[:3, 0], 1 - 0.5)  # interval 0
    np.testing.assert_array_equal(out[5:, 0], 1 - 1.0)  # the last interval (offset 1) runs to the end
    assert out[4, 0] == IMAP_FILLVAL and out[4, 1] == IMAP_FILLVAL
    np.testing.assert_array_equal(out[:, 2], 1.0)
    one = apply_spin_offsets(t, v, te[:1], [1.0], [1.0], 1.0)  # fewer than two offsets: nothing corrected
    assert np.all(one[:, :2] == IMAP_FILLVAL)


def test_l1d_calibration_and_l2_times():
    v = np.array([[1.0, 2.0, 3.0, 0.0], [1.0, 2.0, 3.0, 3.0]])
    off = np.zeros((2, 4, 3))
    off[1, 3] = [10, 20, 30]
    np.testing.assert_array_equal(apply_l1d_calibration(v, None, off, "MAGi")[1], [11, 22, 33])
    np.testing.assert_array_equal(apply_l1d_calibration(v, None, off, "MAGo")[1], [1, 2, 3])
    with pytest.raises(InputError, match="range"):
        apply_l1d_calibration(np.array([[1.0, 2, 3, 1.5]]), None, off, "MAGo")
    t = np.array([T0, T0 + 1], np.int64)
    te, _ = apply_l2_offsets(t, np.zeros((2, 3)), np.zeros((2, 3)), [1e-9, -3e-9])
    np.testing.assert_array_equal(te, t + np.array([1, -3]))
    tc, _ = apply_l2_offsets(t, np.zeros((2, 3)), np.zeros((2, 3)), [1e-9, -3e-9], imap_compat=True)
    assert np.all(tc % 128 == 0)  # float64 near 7.7e17 ns: 128 ns steps


def test_offsets_cdf(tmp_path):
    import cdflib

    t = T0 + np.arange(5, dtype=np.int64)
    o = np.arange(15.0).reshape(5, 3)
    p = write_l2_offsets_cdf(tmp_path / "off.cdf", t, o, np.full(5, 1e-9), np.array([0, 1, 0, 0, 0]))
    f = cdflib.CDF(str(p))
    np.testing.assert_array_equal(f.varget("epoch"), t)
    np.testing.assert_array_equal(f.varget("offsets"), o)
    np.testing.assert_array_equal(f.varget("quality_flag"), [0, 1, 0, 0, 0])
    assert f.globalattsget()["Logical_source"] == ["imap_mag_l2-offsets"]
    with pytest.raises(InputError, match="one per epoch"):
        write_l2_offsets_cdf(tmp_path / "bad.cdf", t, o[:4], np.zeros(5))
    assert not (tmp_path / "bad.cdf").exists()


def _spin_doc(o, k_yy=None):
    iv = {"start": "2026-01-01T00:00:00Z", "end": "2026-01-02T00:00:00Z", "offset_nT": dict(zip("xyz", o)),
          "offset_sigma_nT": dict.fromkeys("xyz", 0.1),
          "matrix": {"k_yx": None, "k_yy": k_yy, "k_zx": None, "k_zy": None},
          "matrix_sigma": {"k_yx": None, "k_yy": 0.01, "k_zx": None, "k_zy": None},
          "determined": [], "undetermined": []}
    return {"instrument": "imap-mag", "intervals": [iv]}


def test_l1d_calibration_values_and_cdf(tmp_path):
    import cdflib

    k = np.array([[0.5, 0.1, 0.0], [0.0, 0.4, 0.0], [0.0, 0.0, 0.3]])
    v = spin_l1d_calibration(_spin_doc([1.0, 2.0, 3.0]), _spin_doc([-1.0, 0.5, 0.0], k_yy=1.25), k)
    np.testing.assert_allclose(v["offsets"][0], np.tile([-1.0, -2.0, -3.0], (4, 1)))
    np.testing.assert_allclose(v["URFTOORFI"][:, :, 2], np.diag([1.0, 0.8, 1.0]))
    np.testing.assert_allclose(v["offsets"][1, 3], [1.0, -0.4, 0.0])  # -K^-1 O
    np.testing.assert_array_equal(v["gradiometer_factor"], k.T)
    p = write_l1d_calibration_cdf(tmp_path / "imap_mag_l1d-calibration_20260101_v001.cdf", v)
    f = cdflib.CDF(str(p))
    np.testing.assert_array_equal(f.varget("offsets"), v["offsets"])
    assert int(f.varget("number_of_spins")) == 240
    bad = dict(v)
    bad["offsets"] = np.zeros((2, 3, 3))
    with pytest.raises(InputError, match="shape"):
        write_l1d_calibration_cdf(tmp_path / "bad.cdf", bad)
    two = _spin_doc([0.0, 0.0, 0.0])
    two["intervals"] = two["intervals"] * 2
    with pytest.raises(InputError, match="one interval"):
        spin_l1d_calibration(two, two)
