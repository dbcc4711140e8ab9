"""Figures and tables of natural-field calibration (fluxcal.report.natural)."""

from __future__ import annotations

import numpy as np

from fluxcal.experiments.natural import accuracy_table
from fluxcal.natural.davis_smith import estimate_offsets
from fluxcal.natural.scalar import fit_scalar
from fluxcal.report.natural import (
    figure_accuracy,
    figure_offset_intervals,
    figure_scalar_residuals,
    format_accuracy_markdown,
    scalar_rows,
)
from fluxcal.simulate.scalar import simulate_scalar
from fluxcal.simulate.solarwind import simulate_solar_wind


def test_accuracy_table_small_and_figures(artifacts_dir):
    rows = accuracy_table(compressibilities=(0.0, 0.05), intervals_s=(600.0, 1800.0), methods=("belcher",),
                          runs=4, hours=2.0)
    assert len(rows) == 4 and all(r["failed"] == 0 for r in rows)
    assert all(r["rms_error_nT"] < 0.1 for r in rows)
    md = format_accuracy_markdown(rows)
    assert md.count("\n") == 6 and "| belcher | 0.05 | 1800 |" in md
    fig = figure_accuracy(rows)
    fig.savefig(artifacts_dir / "natural_accuracy.png")
    sw = simulate_solar_wind(duration_s=3 * 3600, seed=2)
    res = estimate_offsets(sw.seconds, sw.b_meas, 600.0)
    figure_offset_intervals(res, sw.offset_nT).savefig(artifacts_dir / "natural_intervals.png")


def test_scalar_rows_and_residual_figure(artifacts_dir):
    d = simulate_scalar(500, seed=1)
    res = fit_scalar(d.r, d.f, hold={"scale_x": None})
    rows = scalar_rows(res)
    assert [r["parameter"] for r in rows] == list(res.parameter_names)
    assert rows[0]["held"] and not rows[1]["held"]
    before = np.linalg.norm(d.r, axis=1) - d.f
    figure_scalar_residuals(d.seconds, before, res.residuals).savefig(artifacts_dir / "natural_scalar.png")
