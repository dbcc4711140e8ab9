"""Published values of section 2.2 of the seed paper (Shimizu, H., et al.: Ground calibration of the
high-sensitivity SELENE lunar magnetometer LMAG, Earth Planets Space, 60, 353–363, 2008): Table 7,
Fig. 4's average of four readings, the temperature ranges of both experiments, the 14.7 °C reference and
the Fig. 6 numbers (components about 1.7%, total
less than 0.34%).  Values as printed: fluxcal/data/paper_tables.toml (from shared/seed/tables.toml)."""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.experiments.offsets import simulated_paper_experiments
from fluxcal.offsets import fig4_orientations, fit_offsets, sensitivity_vs_temperature
from fluxcal.offsets.campaign import load_sensitivities
from fluxcal.offsets.model import orientation_array
from fluxcal.paper import paper_tables
from fluxcal.profile import load_profile
from fluxcal.report.offsets import offset_temperature_figure, paper_rows, sensitivity_figure, table7_rows
from fluxcal.simulate.shield import simulate_sensitivity, simulate_shield

PROFILE = load_profile("selene-lmag")
TABLE7 = {0: [0.0, -0.5, -1.7], 1: [0.1, -0.5, -1.8], 2: [0.2, -0.6, -1.8]}   # Table 7, nT


def test_table7_is_the_profile_and_the_shipped_table():
    pt = paper_tables()["table7_offset_nT"]
    for r, v in TABLE7.items():
        np.testing.assert_allclose(PROFILE.ranges[r].offset_nT, v)
        np.testing.assert_allclose(pt[f"range{r}"], v)
    assert "range3" not in pt            # "range-3 not shown ... because the resolution of this mode is low"


def test_section_2_2_temperature_ranges_and_reference():
    t = PROFILE.section("temperature")
    assert t["offset_sweep_C"] == [-35.0, 33.0]
    assert t["sensitivity_sweep_C"] == [-45.0, 32.0]
    assert t["sensitivity_reference_C"] == 14.7
    te = paper_tables()["temperature_experiments"]
    assert te["sensitivity_applied_nT"] == [-60, 0, 60]


def test_table7_recovered_from_simulated_flips_within_three_sigma():
    """Simulated Fig. 4 flips with Table 7 as truth, -35..33 °C: every offset within 3 sigma."""
    data, truth = simulate_shield(PROFILE, seed=2026)
    fits = {}
    for r in TABLE7:
        s = data.range == r
        fits[r] = fit_offsets(data.digits[s] * truth.sensitivity[r],
                              orientation_array(data.orientation[s], data.orientations),
                              data.temperature_C[s], data.block[s], c_eps=truth.c_eps)
    rows = table7_rows(fits)
    assert len(rows) == 9
    for row in rows:
        assert abs(row["difference"]) < 3 * row["ours_sigma"], row
        assert row["ours_sigma"] < 0.02                     # far below the paper's 0.1-nT accuracy


@pytest.mark.parametrize("r", [0, 1, 2])
def test_average_of_four_readings_is_the_least_squares_offset(r):
    """Section 2.2: 'the average of the four readings is the zero-offset value for the z component'."""
    data, truth = simulate_shield(PROFILE, ranges=(r,), orientations=fig4_orientations("z"),
                                  temperatures_C=(20.0,), seed=r)
    y = data.digits * truth.sensitivity[r]
    o = orientation_array(data.orientation, data.orientations)
    fit = fit_offsets(y, o, data.temperature_C, data.block, slope_axes=None)   # Cε = I: the paper's average
    assert fit.offset_nT[2] == pytest.approx(y[:, 2].mean(), abs=1e-12)
    assert abs(fit.offset_nT[2] - TABLE7[r][2]) < 3 * fit.offset_sigma_nT[2] + 0.01   # + Cε cross-talk


def test_fig6_numbers_mean_a_movement_not_a_gain_change():
    """Fig. 6: components changed by about 1.7% while the total changed by less than 0.34%.

    A 0.7-degree turn of an oblique sensor gives exactly that pattern and is diagnosed a rotation;
    a gain change that moves the components by 1.7% would move the total by as much."""
    te = paper_tables()["temperature_experiments"]
    a0 = PROFILE.ranges[0].sensitivity
    data, _ = simulate_sensitivity(PROFILE, rotation_deg=0.7, seed=1)
    ce = load_sensitivities(PROFILE).c_eps
    rot = sensitivity_vs_temperature(data.temperature_C, data.applied_nT, data.digits, a0, ce, reference_C=14.7)
    comp = np.max(np.abs(rot.component_change))
    assert comp == pytest.approx(te["max_component_change"], abs=0.004)
    assert np.max(np.abs(rot.intensity_change)) < te["max_total_change"]
    assert rot.diagnosis == "rotation"
    data, _ = simulate_sensitivity(PROFILE, gain_change=0.017, seed=1)
    gain = sensitivity_vs_temperature(data.temperature_C, data.applied_nT, data.digits, a0, ce, reference_C=14.7)
    assert np.max(np.abs(gain.intensity_change)) > te["max_total_change"]
    assert gain.diagnosis == "gain"
    # the paper's conclusion: the total-intensity change of a typical 10-nT field is far below the 0.1-nT
    # accuracy -- measured on the simulated movement, not the printed bound
    assert np.max(np.abs(rot.intensity_change)) * 10.0 < 0.1


def test_report_demo_rows_and_figures():
    fits, sweep = simulated_paper_experiments(seed=0)
    figs = [offset_temperature_figure(fits), sensitivity_figure(sweep)]
    assert [len(f.axes) for f in figs] == [3, 1]
    rows = paper_rows(fits, sweep)
    assert len(rows) == 9 + 3
    t7 = [r for r in rows if r["table"] == "Table 7"]
    assert all(abs(r["difference"]) < 3 * r["ours_sigma"] for r in t7)
    fig6 = {r["quantity"]: r for r in rows if r["table"] == "Fig. 6"}
    assert "rotation" in fig6["direction change (deg)"]["note"]
    assert paper_rows({}) == []
