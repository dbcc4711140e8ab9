"""Numerical honesty (issue 8): ill-conditioned designs warn with the condition number and
non-convergence is reported (status/message in the result, a ConvergenceWarning), never silent.

One test per estimator: ground (near-degenerate setups; an iteration limit), shield offsets
(orientations that barely reverse an axis), in-flight alignment (the 6-parameter problem; an
iteration limit), coil fit (degree too high for the map), scalar calibration (an iteration
limit; a design whose columns are nearly dependent), Belcher offsets (an iteration limit), and
the CLI's one-line rendering of such warnings.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from fluxcal.errors import ConvergenceWarning, IllConditionedWarning
from tests.catalogue.harness import run_cli

K1 = np.array([[0, 0, -1], [0, 1, 0], [1, 0, 0]], dtype=float)
K2 = np.array([[0, 0, -1], [-1, 0, 0], [0, 1, 0]], dtype=float)


def _near_degenerate_ground(eps: float):
    from fluxcal.geometry import rotation
    from fluxcal.ground.campaign import make_campaign
    from fluxcal.profile import load_profile
    from fluxcal.simulate.ground import simulate_ground

    setups = {"1": K1, "2": K2, "3": rotation(eps, 0.0, 0.0) @ K2}
    sim = simulate_ground(seed=1, ranges=[1], samples_per_level=4, setups=setups)
    return make_campaign(load_profile("selene-lmag"), setups, sim.table)


def test_ground_ill_conditioned_design_warns_with_condition_number_and_says_so_in_message():
    from fluxcal.ground.fit import fit_range

    camp = _near_degenerate_ground(1e-7)     # setup 3 is setup 2 turned by 1e-7 rad
    with pytest.warns(IllConditionedWarning, match=r"condition number \d\.\d+e\+\d\d"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            fit = fit_range(camp, 1)
    assert "ill-conditioned" in fit.message and "condition number" in fit.message


def test_ground_iteration_limit_is_reported(monkeypatch):
    import fluxcal.ground.fit as gf

    real = gf.gauss_newton
    monkeypatch.setattr(gf, "gauss_newton", lambda *a, **k: real(*a, **{**k, "max_iter": 1}))
    camp = _near_degenerate_ground(0.5)      # a sound design (setup 3 turned by 0.5 rad)
    with pytest.warns(ConvergenceWarning, match="iteration limit"):
        fit = gf.fit_range(camp, 1)
    assert fit.status == "max_iter" and "iteration limit" in fit.message


def _rot(axis: str, t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def test_shield_offsets_ill_conditioned_orientations_warn():
    """Flips that reverse x and y but turn z only by 1e-7 rad: z offset and residual barely separable."""
    from fluxcal.offsets.fit import fit_offsets

    rng = np.random.default_rng(3)
    ors = [np.eye(3), _rot("z", np.pi), _rot("x", 1e-7), _rot("y", 1e-7)]
    o = np.stack([m for m in ors for _ in range(3)])
    temp = np.tile([-10.0, 0.0, 10.0], 4)
    block = np.repeat(np.arange(4), 3)
    readings = rng.normal(scale=0.05, size=(12, 3)) + 3.0
    with pytest.warns(IllConditionedWarning, match=r"condition number \d"):
        fit = fit_offsets(readings, o, temp, block, slope_axes=(False, False, False))
    assert fit.status == "ill_conditioned" and "condition number" in fit.message


def test_inflight_iteration_limit_is_reported():
    from fluxcal.inflight.api import events_from_columns
    from fluxcal.inflight.fit import fit_alignment
    from fluxcal.inflight.model import coil_fields, resolve_profile
    from fluxcal.simulate.samc import simulate_samc

    sim = simulate_samc(3, seed=2)
    prof = resolve_profile("selene-lmag")
    ev = events_from_columns(sim.columns, prof)
    fields = coil_fields(prof)
    with pytest.warns(ConvergenceWarning, match="iteration limit"):
        fit = fit_alignment(ev, fields, prof.position_m, prof.attitude_deg, max_iter=1)
    assert not fit.converged and "iteration limit" in fit.message
    # (the 6-parameter IllConditionedWarning is tested in test_inflight_fit.py)


def test_coil_fit_with_two_nearly_coincident_magnetometers_warns(tmp_path):
    """Magnetometer 2 sits 1e-9 m from magnetometer 1: the degree-3 design is nearly rank deficient."""
    from fluxcal.coils.fit import fit_coil_model
    from fluxcal.coils.turntable import CoilMap
    from tests.catalogue.test_coils import MAP_TOML, _map_rows

    (tmp_path / "map.toml").write_text(MAP_TOML.replace("2 = [0.0, 1.6, 0.5]", "2 = [1.2, 0.0, 1e-9]"))
    rows = _map_rows(angles=tuple(float(a) for a in range(0, 360, 30)))
    (tmp_path / "map.csv").write_text("magnetometer,turntable_deg,current_A,bx,by,bz\n" + "\n".join(rows) + "\n")
    cmap = CoilMap.from_toml(tmp_path / "map.toml")
    with pytest.warns(IllConditionedWarning, match=r"condition number \d"):
        fit = fit_coil_model(cmap, degree=3)
    assert fit.status == "ill-conditioned" and "condition number" in fit.message


def test_scalar_iteration_limit_is_reported():
    from fluxcal.natural.scalar import fit_scalar as calibrate_scalar
    from fluxcal.simulate.scalar import simulate_scalar

    d = simulate_scalar(400, seed=4)
    with pytest.warns(ConvergenceWarning, match="iteration limit"):
        res = calibrate_scalar(d.r, d.f, max_iterations=1)
    assert res.status == "not_converged" and "iteration limit" in res.message
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)
        assert calibrate_scalar(d.r, d.f).status == "ok"


def test_scalar_ill_conditioned_design_warns_with_condition_number():
    from fluxcal.natural.scalar import fit_scalar as calibrate_scalar

    rng = np.random.default_rng(5)
    n = 300
    u = np.array([1.0, 0.0, 0.0]) + 1e-6 * rng.normal(size=(n, 3))     # one field direction only
    r = 30000.0 * u / np.linalg.norm(u, axis=1)[:, None]
    f = np.linalg.norm(r, axis=1) + rng.normal(scale=0.05, size=n)
    with pytest.warns(IllConditionedWarning, match=r"condition number \d"):
        res = calibrate_scalar(r, f)
    assert res.undetermined and res.status == "undetermined"


def test_belcher_non_convergence_rejects_the_interval_and_says_why():
    from fluxcal.natural import davis_smith as ds
    from fluxcal.simulate.solarwind import simulate_solar_wind

    sw = simulate_solar_wind(duration_s=1200, rate_Hz=1.0, seed=5)
    b = sw.b_meas[:600]
    info: dict = {}
    ds.belcher_offset(b, start=np.zeros(3), iterations=1, info=info)
    assert info["converged"] is False and info["last_step_nT"] > ds.CONVERGED_STEP_NT
    info = {}
    ds.belcher_offset(b, info=info)
    assert info["converged"] is True


def test_cli_shows_a_warning_as_one_line_and_still_succeeds(tmp_path):
    from tests.catalogue import test_natural as tn

    rng = np.random.default_rng(5)
    n = 300
    u = np.array([1.0, 0.0, 0.0]) + 1e-6 * rng.normal(size=(n, 3))
    r = 30000.0 * u / np.linalg.norm(u, axis=1)[:, None]
    f = np.linalg.norm(r, axis=1) + rng.normal(scale=0.05, size=n)
    t0 = np.datetime64("2008-01-01T00:00:00", "s")
    rows = [f"{t0 + np.timedelta64(i, 's')}Z,{a:.5f},{b:.5f},{c:.5f},{g:.5f}" for i, ((a, b, c), g) in
            enumerate(zip(r, f, strict=True))]
    p = tn._write(tmp_path, "sc.csv", "time,bx,by,bz,f", rows)
    res = run_cli(["scalar", "fit", str(p), "--out", str(tmp_path / "S.json")])
    assert res.code == 0, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert lines and all(ln.startswith("fluxcal: warning: IllConditionedWarning:") for ln in lines), lines
    assert "condition number" in lines[0]
    import json

    doc = json.loads((tmp_path / "S.json").read_text())
    assert doc["undetermined"] and doc["condition_number"] > 1e6
