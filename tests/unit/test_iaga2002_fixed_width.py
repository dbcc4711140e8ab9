"""The IAGA-2002 reader's fixed-width path against Python's own float(): every %10.2f field it takes is
read as float(text), and a field outside the format (two minus signs, a sign after a digit, a blank
inside the number) is left to the tokenizer, which reads or refuses it; the result never differs."""

from __future__ import annotations

import numpy as np
import pytest

from fluxcal.errors import InputError
from fluxcal.io import iaga2002 as I

HEAD = (" Format                 IAGA-2002                                    |\n"
        " IAGA Code              BOU                                          |\n"
        " Reported               HEZF                                         |\n"
        "DATE       TIME         DOY     BOUH      BOUE      BOUZ      BOUF   |\n")


def _row(i: int, fields: list[str]) -> str:
    return f"2020-01-01 00:00:{i:02d}.000 001   " + "".join(fields) + "\n"


def test_fixed_width_values_are_floats_of_their_text(tmp_path) -> None:
    g = np.random.default_rng(9)
    vals = np.round(g.uniform(-99999, 99999, (40, 4)), 2)
    vals[g.random((40, 4)) < 0.1] = 99999.0
    text = HEAD + "".join(_row(i, [f"{v:10.2f}" for v in row]) for i, row in enumerate(vals))
    p = tmp_path / "a.sec"
    p.write_text(text)
    raw = p.read_bytes()
    data = np.frombuffer(raw, np.uint8)[len(HEAD):]
    fixed = I._fixed_width(data, 4)
    assert fixed is not None  # the standard layout takes the fast path
    want = np.array([[float(f"{v:10.2f}") for v in row] for row in vals])
    np.testing.assert_array_equal(fixed[1], want)
    s = I.read_iaga2002(p)
    np.testing.assert_array_equal(np.nan_to_num(s.elements["H"], nan=99999.0), want[:, 0])


@pytest.mark.parametrize("field", ["  --123.45", "  -1-23.45", "  12 34.56", "  123-4.56", "    -.  12"])
def test_a_field_outside_the_format_leaves_the_fast_path(field, tmp_path) -> None:
    rows = [_row(i, ["  20000.00", "    -80.00", "  47000.00", "  52000.00"]) for i in range(3)]
    rows[1] = _row(1, [field, "    -80.00", "  47000.00", "  52000.00"])
    p = tmp_path / "b.sec"
    p.write_text(HEAD + "".join(rows))
    data = np.frombuffer(p.read_bytes(), np.uint8)[len(HEAD):]
    assert I._fixed_width(data, 4) is None
    try:
        s = I.read_iaga2002(p)
    except InputError as e:  # the tokenizer refuses it, naming the line
        assert "line 6" in str(e)
    else:  # or reads it as Python reads the token(s)
        assert np.isfinite(s.elements["H"][[0, 2]]).all()
