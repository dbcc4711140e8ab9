"""Report figures and tables of the coil capability (smoke and content)."""

from __future__ import annotations

import json

from fluxcal.capability import coil_capability
from fluxcal.experiments import coils as ec
from fluxcal.report import coils as rc


def test_nominal_field_rows_flag_the_documented_discrepancies():
    rows = {r["quantity"]: r for r in ec.nominal_field_rows()}
    assert len(rows) == 8 + 9
    assert not rows["eq. (8) Bx, selene-samc-a"]["agrees"]
    assert rows["eq. (8) Bz, selene-samc-a"]["agrees"]
    assert rows["eq. (9) Bx, selene-samc-b"]["agrees"]
    assert "misprint" in rows["eq. (9) F, selene-samc-b"]["note"]
    assert rows["eq. (19) dBx/dz, selene-samc-a"]["agrees"]
    assert not rows["eq. (19) dBx/dx, selene-samc-a"]["agrees"]


def test_figures_render():
    rows = ec.truncation_rows(seed=1, max_degree=3)
    for fig in (rc.figure_truncation(rows), rc.figure_field_map(n=11)):
        assert len(fig.axes) >= 1
        fig.canvas.draw()


def test_coil_capability_writes_outputs(tmp_path):
    s = coil_capability(tmp_path, seed=2, max_degree=4)
    assert s["fit_back"]["within_3_sigma"]
    for p in s["files"].values():
        assert (tmp_path / p.split("/")[-1]).exists()
    doc = json.loads((tmp_path / "coils-summary.json").read_text())
    assert doc["instrument"] == "selene-lmag" and len(doc["truncation"]) == 16
