"""Tests of the in-flight report tables and figures (ours vs paper)."""

from __future__ import annotations

import json
from pathlib import Path

from matplotlib.figure import Figure

from fluxcal.capability import inflight_capability
from fluxcal.experiments.inflight import budget_rows, noise_candidate_rows
from fluxcal.report.inflight import figure_alignment_series, figure_error_vs_events


def test_budget_rows_flag_exactly_the_inconsistent_printed_values() -> None:
    rows = {r["quantity"]: r for r in budget_rows()}
    bad = {q for q, r in rows.items() if not r["agrees"]}
    assert bad == {"eq. 26-27 sigma alpha_deg", "eq. 26-27 sigma dz_m"}
    assert len(rows) == 14


def test_only_the_root_two_candidate_reproduces_eqs_24_25() -> None:
    rows = noise_candidate_rows()
    assert [r["noise_nT"] for r in rows if r["reproduces"]] == [rows[1]["noise_nT"]]
    assert abs(rows[1]["noise_nT"] - 0.0707107) < 1e-6


def test_capability_writes_figures_alignment_and_summary(tmp_path: Path) -> None:
    s = inflight_capability(tmp_path, seed=0)
    for p in s["files"].values():
        assert Path(p).is_file()
    doc = json.loads((tmp_path / "ALIGNMENT.json").read_text())
    assert isinstance(figure_alignment_series(doc), Figure)
    ev = s["error_vs_events"]
    assert isinstance(figure_error_vs_events(ev["n"], ev["achieved_deg"], ev["predicted_deg"]), Figure)
    assert max(ev["achieved_deg"][k][-1] for k in ev["achieved_deg"]) < 0.1
