"""Seeded Monte Carlo coverage of every spin-fit sigma (the full 200-seed table: benchmarks/spin_coverage.py)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from fluxcal.spin import NAMES

ROOT = Path(__file__).resolve().parents[2]


def _bench():
    spec = importlib.util.spec_from_file_location("spin_coverage", ROOT / "benchmarks" / "spin_coverage.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_coverage_of_every_parameter_over_seeds():
    """40 seeds (compressive 0-20 %, spin 3-20 s, 1-8 h): the ±1σ and ±1.96σ rates within 3 binomial sd."""
    b = _bench()
    rows = [b.run_seed(s, hours=float(np.exp(np.random.default_rng(s).uniform(0, np.log(8))))) for s in range(40)]
    cov = b.coverage(rows)
    for n in NAMES:
        c = cov[n]
        if n == "z":
            assert c["determined"] >= 10
        else:
            assert c["determined"] == 40
        k = c["determined"]
        sd68, sd95 = 3 * np.sqrt(0.683 * 0.317 / k), 3 * np.sqrt(0.95 * 0.05 / k)
        assert abs(c["cover_68"] - 0.683) <= sd68 + 1e-9, (n, c)
        assert c["cover_95"] >= 0.95 - sd95 - 1e-9, (n, c)
