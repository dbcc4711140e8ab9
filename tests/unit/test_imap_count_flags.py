"""fluxcal.pipeline.imap_l1a.count_flags against the rule written out element by element (NaN counts,
limits, non-integer counts, non-finite rescales, saturation at the rescaled full scale)."""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.pipeline.imap_l1a import ImapInstrument, ImapL1AChunk, count_flags
from fluxcal.pipeline.quality import FILL, INVALID_DIGITS, SATURATED


def _rule(d, rescale, rng, inst, lo, hi, integer) -> np.ndarray:
    q = np.zeros(len(d), np.uint16)
    for i in range(len(d)):
        fill = bad = sat = False
        for x in d[i]:
            if np.isnan(x):
                fill = True
                continue
            b = x < lo or x > hi or not np.isfinite(rescale[i]) or (integer and x != round(x))
            bad |= b
            with np.errstate(invalid="ignore", over="ignore"):
                c = x * rescale[i]
            sat |= (not b) and (c <= inst.digit_min or c >= inst.digit_max)
        q[i] = (FILL if fill or np.isnan(rng[i]) else 0) | (INVALID_DIGITS if bad else 0) | (SATURATED if sat else 0)
    return q


@pytest.mark.parametrize(("lo", "hi", "integer"), [(-np.inf, np.inf, False), (-40000.0, 40000.0, True),
                                                   (-np.inf, 30000.0, False)])
def test_count_flags_follow_the_rule(lo, hi, integer) -> None:
    g = np.random.default_rng(3)
    n = 400
    d = np.round(g.uniform(-45000, 45000, (n, 3)))
    d[g.random((n, 3)) < 0.05] = np.nan
    d[g.random((n, 3)) < 0.05] += 0.5
    rescale = 2.0 ** g.integers(-2, 3, n).astype(float)
    rescale[g.random(n) < 0.03] = np.nan
    rescale[g.random(n) < 0.03] = np.inf
    rng = g.integers(0, 4, n).astype(float)
    rng[g.random(n) < 0.03] = np.nan
    inst = ImapInstrument("imap-mag", 16, 4, 16, {})
    ch = ImapL1AChunk(0, np.arange(n, dtype=np.int64), rng, d, None, rescale=rescale)
    got = count_flags(ch, inst, lo, hi, integer)
    want = _rule(d, rescale, rng, inst, lo, hi, integer)
    np.testing.assert_array_equal(got, want)
    assert (got & SATURATED).any() and (got & FILL).any() and ((got & INVALID_DIGITS).any() or not integer)


def test_rows_any_is_any_along_the_rows() -> None:
    from fluxcal.pipeline.quality import rows_any

    g = np.random.default_rng(4)
    for shape in ((0, 3), (1, 3), (50, 1), (50, 3), (50, 4), (7, 0)):
        a = g.random(shape) < 0.2
        np.testing.assert_array_equal(rows_any(a), a.any(axis=1))
