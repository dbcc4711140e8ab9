"""docs/api.md: every ```python block runs, in order, in one namespace, in an empty scratch folder.

The blocks carry their own asserts (known answers: g c - o_b of a hand-made calibration, the
B_sc = R^T B sign, the JSON round trip, the simulators' truths within a few sigma, from_results
reproducing the fits' numbers); a block that raises fails this test and names the block.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "api.md"
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def blocks() -> list[str]:
    return BLOCK.findall(DOC.read_text(encoding="utf-8"))


def test_the_doc_has_snippets_for_every_part():
    text = "\n".join(blocks())
    for name in ("Calibration.from_results", "Calibration.from_json", "Calibration.from_profile",
                 "Calibration.from_imap_cdf", "GroundDocument", "GroundFitter", "fit_shield_campaign", "fit_events",
                 "estimate_offsets", "fit_scalar", "calibrate(", "calibrate_arrays", "apply_file", "apply_directory",
                 "iter_l0", "open_writer", "CalibrationStore", "simulate_telemetry"):
        assert name in text, name


@pytest.mark.slow
def test_api_doc_snippets_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": "api_doc"}
    found = blocks()
    assert len(found) >= 10
    for i, code in enumerate(found):
        try:
            exec(compile(code, f"docs/api.md block {i + 1}", "exec"), ns)
        except Exception as exc:  # name the block
            pytest.fail(f"docs/api.md block {i + 1} failed: {type(exc).__name__}: {exc}\n{code}")
