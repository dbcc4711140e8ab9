"""fluxcal.spin.fit: exact recovery without noise, honest errors with solar wind, what is undetermined."""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.errors import InputError
from fluxcal.simulate.spinner import simulate_spinner
from fluxcal.spin import K_NAMES, NAMES, apply_spin, fit_spin, k_matrix, spin_frame

TRUE_K = {"k_yx": 0.012, "k_yy": 1.021, "k_zx": -0.007, "k_zy": 0.004}
TRUE_O = np.array([0.8, -1.3, 2.2])


def _times(n: int) -> np.ndarray:
    return np.datetime64("2026-01-01T00:00:00", "ns") + (np.arange(n) * 1e9).astype("timedelta64[ns]")


def test_a_steady_field_gives_the_spin_parameters_exactly_and_names_o_z_undetermined():
    n = 3600
    t = np.arange(n, dtype=float)
    ph = 2 * np.pi * t / 11.0
    b = np.tile([2.0, 3.5, -1.0], (n, 1))
    m = apply_spin(spin_frame(b, ph), k_matrix(*TRUE_K.values()), TRUE_O)
    iv = fit_spin(_times(n), np.mod(np.rad2deg(ph), 360), m).intervals[0]
    assert iv.values["x"] == pytest.approx(TRUE_O[0], abs=1e-9)
    assert iv.values["y"] == pytest.approx(TRUE_O[1], abs=1e-9)
    for name, v in TRUE_K.items():
        assert iv.values[name] == pytest.approx(v, abs=1e-9)
    # a field that does not turn cannot fix the spin-axis offset: named, no number
    assert "z" in iv.undetermined and np.isnan(iv.values["z"])
    assert any(note.startswith("z:") for note in iv.notes)
    assert iv.n_spins == 327 and iv.spin_period_s == pytest.approx(11.0, rel=1e-9)


def test_a_field_along_the_spin_axis_leaves_the_gains_undetermined():
    n = 3600
    t = np.arange(n, dtype=float)
    ph = 2 * np.pi * t / 11.0
    rng = np.random.default_rng(4)
    b = np.column_stack([0.01 * rng.standard_normal(n), 0.01 * rng.standard_normal(n), np.full(n, 5.0)])
    m = apply_spin(spin_frame(b, ph), k_matrix(*TRUE_K.values()), TRUE_O) + 0.05 * rng.standard_normal((n, 3))
    iv = fit_spin(_times(n), np.mod(np.rad2deg(ph), 360), m).intervals[0]
    assert set(K_NAMES) <= set(iv.undetermined)
    assert {"x", "y"} <= set(iv.determined)
    assert abs(iv.values["x"] - TRUE_O[0]) < 5 * iv.sigmas["x"]


@pytest.mark.parametrize(("period", "comp", "seed"), [(3.0, 0.0, 11), (15.0, 0.05, 12), (20.0, 0.2, 13)])
def test_simulated_spinners_are_fitted_within_their_sigmas(period, comp, seed):
    sim = simulate_spinner(hours=3, spin_period_s=period, compressive_fraction=comp, heater_moment=0.0, seed=seed)
    iv = fit_spin(sim.time, sim.phase_deg, sim.m["outboard"]).intervals[0]
    tr = sim.truth["sensors"]["outboard"]
    truth = dict(tr["effective_offset_nT"]) | dict(tr["matrix"])
    assert {"x", "y", *K_NAMES} <= set(iv.determined)
    for n in iv.determined:
        assert abs(iv.values[n] - truth[n]) < 4.5 * iv.sigmas[n], (n, iv.values[n], truth[n], iv.sigmas[n])
    assert set(iv.determined) | set(iv.undetermined) == set(NAMES)


def test_intervals_split_the_file_and_each_is_a_calibration():
    sim = simulate_spinner(hours=2, spin_period_s=8, seed=3, heater_moment=0.0)
    fit = fit_spin(sim.time, sim.phase_deg, sim.m["inboard"], interval_hours=0.5)
    assert len(fit.intervals) == 4
    assert sum(iv.n_samples for iv in fit.intervals) == sim.time.size
    doc = fit.to_dict("spinner", "0")
    for key in ("instrument", "fluxcal_version", "method", "intervals"):
        assert key in doc
    for iv in doc["intervals"]:
        for key in ("start", "end", "n_samples", "n_spins", "spin_period_s", "offset_nT", "offset_sigma_nT",
                    "matrix", "matrix_sigma", "determined", "undetermined", "sigma_method"):
            assert key in iv
        assert set(iv["offset_nT"]) == {"x", "y", "z"} and set(iv["matrix"]) == set(K_NAMES)
        assert all((iv["offset_nT"] | iv["matrix"])[n] is None for n in iv["undetermined"])


def test_fewer_than_a_few_spins_is_refused():
    n = 40
    ph = 360.0 * np.arange(n) / 10.0
    with pytest.raises(InputError, match="at least 5 whole spins"):
        fit_spin(_times(n), np.mod(ph, 360), np.ones((n, 3)), source="short.csv")


def test_a_short_last_interval_determines_nothing_and_says_why():
    sim = simulate_spinner(hours=1.05, spin_period_s=15, seed=8, heater_moment=0.0)
    fit = fit_spin(sim.time, sim.phase_deg, sim.m["outboard"], interval_hours=1.0)
    last = fit.intervals[-1]
    assert last.undetermined == NAMES and last.determined == ()
    assert "bins are needed" in last.notes[0]
    doc = last.to_dict()
    assert all(v is None for v in (doc["offset_nT"] | doc["matrix"]).values())
