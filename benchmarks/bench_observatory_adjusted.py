"""Benchmark of ``fluxcal observatory adjusted fit`` (fluxcal.observatory.adjusted) on USGS's BOU readings.

The input is ``tests/data/observatory/usgs-bou/BOU20191001.json`` (84 DI-flux readings, 72 valid; 233 kB).
Baseline, same run: the cost of reading that input (``read_readings`` + ``inputs_from_readings``: JSON
parse, validation, the readings' model) — what any fit must pay before it starts.

1. USGS's default schedule (rotation-translation-xy over 100 days, then translate-origins over 10,
   causal, weekly: 14 matrices for 2019-11-01 .. 2020-01-31) with the covariance, the undetermined
   combinations and the residual noise of every matrix;
2. the same schedule without the uncertainty (the matrices only, as USGS computes them);
3. the block-spread check (4 blocks, one matrix and covariance each).

``ratio`` = seconds / baseline_seconds (how many reads of the input the step costs); best of 3 runs each.
"""

from __future__ import annotations

import sys
from datetime import UTC, datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import best_of as _best

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "observatory" / "usgs-bou" / "BOU20191001.json"




def run(quick: bool = False) -> list[dict]:
    from fluxcal.observatory.adjusted import DAY_S, DEFAULT_STAGES, block_spread, fit_adjusted, inputs_from_readings
    from fluxcal.observatory.readings import read_readings

    start = datetime(2019, 11, 1, tzinfo=UTC).timestamp()
    end = datetime(2020, 1, 31, 23, 59, tzinfo=UTC).timestamp()
    repeat = 1 if quick else 3

    def read():
        return inputs_from_readings(read_readings(DATA), DATA.name)

    base = _best(read, repeat)
    inputs = read()

    def full():
        return fit_adjusted(inputs, DEFAULT_STAGES, start_s=start, end_s=end, update_interval_s=7 * DAY_S)

    def bare():
        return fit_adjusted(inputs, DEFAULT_STAGES, start_s=start, end_s=end, update_interval_s=7 * DAY_S,
                            uncertainty=False)

    rows = []
    what = "read BOU20191001.json (84 readings, 233 kB) into the fit's inputs"
    for name, fn in (("adjusted fit: 14 weekly matrices + covariance, USGS default chain", full),
                     ("adjusted fit: 14 weekly matrices, no uncertainty (USGS's work)", bare),
                     ("block-spread check: 4 blocks of 18 readings", lambda: block_spread(inputs, DEFAULT_STAGES, 4))):
        sec = _best(fn, repeat)
        rows.append({"name": name, "seconds": sec, "baseline": what, "baseline_seconds": base, "ratio": sec / base,
                     "note": "ratio = fit / read"})
    return rows
