"""The fused kernel on a rotation series, branch by branch (issue 25): the slerp set up once per key
interval (``M(f) = A + cos sin B + sin² C``: an arc of 0 rad, a small arc taking sin and cos from their
series, a large one from libm) and the angle derivatives of ``B_out`` from ``M`` itself, for a matrix
stage and both Euler kinds, in the numba and the C kernel, against the model's numpy reference; and the
OUTSIDE_VALIDITY flags of a restricted stage with the chunk's span inside, across a gap and outside."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fluxcal.calibration.model import Calibration, RotationStage
from fluxcal.geometry import rotation_matrices as euler_rotations
from fluxcal.pipeline import calibrate_arrays, quality
from fluxcal.pipeline.chain import _flag_restricted, make_tables
from tests.unit.test_calibration_model import HOUR, T0, general_sensor
from tests.unit.test_pipeline_model import KEYS, _compiled_or_skip, _stream

# keys 0 -> 1: the same rotation (arc 0); 1 -> 2: 0.2 deg (series); 2 -> 3: about 40 deg (libm);
# 3 -> 4: just over the series' bound of 1/32 rad (half angle); 4 -> 5: just under it
ANGLES_DEG = np.array([[1.0, -2.0, 3.0], [1.0, -2.0, 3.0], [1.1, -2.1, 3.15], [30.0, 15.0, -20.0],
                       [30.0, 15.0 + 3.6, -20.0], [30.0, 15.0 + 3.6 + 3.5, -20.0]])
KEY_T = T0 + np.array([0, 1, 2, 4, 6, 7]) * HOUR
SIGMA_DEG = np.array([[0.5, 1.0, 0.7], [0.6, 0.9, 0.8], [0.4, 1.1, 0.6], [0.5, 0.5, 0.5], [0.9, 0.2, 0.4],
                      [0.3, 0.8, 1.2]])


def _stage(kind: str, sigma_deg: np.ndarray = SIGMA_DEG) -> RotationStage:
    ang = np.radians(ANGLES_DEG)
    if kind == "matrix":
        return RotationStage("sensor -> despun", "sensor-mirror", "despun", "matrix", KEY_T, euler_rotations(ang))
    return RotationStage.euler(ang, np.radians(sigma_deg), KEY_T, transposed=kind == "euler-eq12-transposed")


def _cal(stage: RotationStage) -> list[Calibration]:
    return [Calibration("test-fgm", {"S1": replace(general_sensor("S1", series=False), rotations=(stage,))})]


def test_the_keys_reach_every_arc_branch():
    """The fixture's arcs: 0 rad, small, large, and either side of the 1/32-rad series bound (half angles)."""
    from fluxcal.geometry import quaternion_from_matrix

    q = quaternion_from_matrix(euler_rotations(np.radians(ANGLES_DEG)))
    half = np.arccos(np.clip(np.abs(np.sum(q[1:] * q[:-1], axis=1)), 0.0, 1.0))
    assert half[0] < 1e-12
    assert 1e-12 < half[1] < 1 / 32 and half[2] > 0.3
    assert 1 / 32 < half[3] < 1.1 / 32 and 0.9 / 32 < half[4] < 1 / 32


@pytest.mark.parametrize("engine", ["numba", "compiled"])
@pytest.mark.parametrize("kind", ["matrix", "euler-eq12", "euler-eq12-transposed"])
@pytest.mark.parametrize("n", [4000, 60_000])  # serial, and multi-threaded / one piece per core
def test_series_kernel_equals_the_reference_on_every_arc(kind, engine, n):
    if engine == "compiled":
        _compiled_or_skip()
    c, rng, _t, temp, k = _stream(n, seed=7, lim=3e5)
    t = T0 - HOUR + np.arange(n, dtype=np.int64) * (9 * HOUR // n)  # before, across and after the keys
    cal = _cal(_stage(kind))
    a = calibrate_arrays(t, rng, c, temp, None, cal, rescale=k, sensor="S1", engine=engine)
    b = calibrate_arrays(t, rng, c, temp, None, cal, rescale=k, sensor="S1", engine="numpy")
    np.testing.assert_array_equal(a["quality"], b["quality"])
    ok = np.isfinite(b["b_sc"][:, 0])
    assert ok.mean() > 0.5
    for key in KEYS:
        np.testing.assert_allclose(a[key], b[key], rtol=1e-11, atol=1e-9, err_msg=key)
    if kind != "matrix":  # the angle terms are a large part of sigma_sc: a wrong derivative would show
        z = calibrate_arrays(t, rng, c, temp, None, _cal(_stage(kind, 0 * SIGMA_DEG)), rescale=k, sensor="S1",
                             engine=engine)
        grow = a["sigma_sc"][ok] / z["sigma_sc"][ok]
        assert np.median(grow) > 2.0


@pytest.mark.parametrize("engine", ["numba", "compiled"])
def test_series_kernel_derivatives_per_angle(engine):
    """Each angle's sigma alone (the others 0) gives the reference's sigma_sc: each derivative vector is
    checked on its own, for both Euler kinds."""
    if engine == "compiled":
        _compiled_or_skip()
    c, rng, _t, temp, k = _stream(3000, seed=8, lim=3e5)
    t = T0 + np.arange(3000, dtype=np.int64) * (7 * HOUR // 3000)
    for kind in ("euler-eq12", "euler-eq12-transposed"):
        for ax in range(3):
            sig = np.zeros_like(SIGMA_DEG)
            sig[:, ax] = 2.0
            cal = _cal(_stage(kind, sig))
            a = calibrate_arrays(t, rng, c, temp, None, cal, rescale=k, sensor="S1", engine=engine)
            b = calibrate_arrays(t, rng, c, temp, None, cal, rescale=k, sensor="S1", engine="numpy")
            for key in ("sigma_sc", "sigma_total_sc"):
                np.testing.assert_allclose(a[key], b[key], rtol=1e-11, atol=1e-9, err_msg=f"{kind} {ax} {key}")


def test_restricted_stage_flags_with_the_span_inside_across_a_gap_and_outside():
    """OUTSIDE_VALIDITY of a restricted stage equals ``RotationStage.outside`` per sample whether the
    chunk's span lies inside one validity interval (the fast path: nothing flagged), straddles the gap
    between two, or lies before all of them; with two calibrations in one chunk too."""
    st = RotationStage.euler(np.radians(ANGLES_DEG[:3]), np.radians(SIGMA_DEG[:3]), KEY_T[:3],
                             valid_from_ns=T0 + np.array([-1, 0, 3]) * HOUR,
                             valid_to_ns=T0 + np.array([1, 2, 5]) * HOUR, restricted=True)
    cal = _cal(st)[0]
    other = Calibration("test-fgm", {"S1": general_sensor("S1", series=False)}, valid_from_ns=T0 + 4 * HOUR)
    for sets in ([cal], [cal, other]):
        tables = make_tables(sets, "S1")
        # the union of the validities: [-1 h, 2 h) and [3 h, 5 h); span (h) -> whether any sample is outside
        for (lo, hi), some in {(0.5, 1.5): False, (1.5, 3.5): True, (-3.0, -2.0): True, (-1.0, 4.99): True,
                               (1.9, 2.1): True, (3.5, 4.5): False}.items():
            t = T0 + np.linspace(lo * HOUR, hi * HOUR, 500).astype(np.int64)
            set_idx = np.zeros(t.size, np.int64) if len(sets) == 1 else (t >= T0 + 4 * HOUR).astype(np.int64)
            q = np.zeros(t.size, np.uint16)
            _flag_restricted(tables, set_idx, t, q)
            want = st.outside(t) & (set_idx == 0)
            np.testing.assert_array_equal((q & quality.OUTSIDE_VALIDITY) != 0, want, err_msg=f"{lo}..{hi}")
            assert want.any() == some
