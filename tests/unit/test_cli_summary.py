"""Human summaries at the precision of their sigma (issue 21 item 6): one formatter, ``format_pm``.

The rule: two significant digits of the sigma, the value rounded to the same decimal.  The expected
strings below are worked out by hand from that rule, not produced by the code under test.
"""

from __future__ import annotations

import re

import pytest

from fluxcal.cli._summary import format_pm, summarize_document
from tests.catalogue.harness import run_cli
from tests.unit.test_cli_grammar import FITS, run_fit


@pytest.mark.parametrize("value, sigma, unit, expected", [
    # the two surprises: "scale_z 1.001 ± 1.6e-07" for 1.0011, "g(1,0) 223 ± 0.0033 nT" for 223.035
    (1.0011, 1.6e-07, "", "1.00110000 ± 0.00000016"),
    (223.035, 0.0033, "nT", "223.0350 ± 0.0033 nT"),
    # sigma 0.0123 -> 0.012 (two digits: the last at 1e-3); the value to the same decimal
    (0.34567, 0.0123, "deg", "0.346 ± 0.012 deg"),
    # the sigma's rounding carries into a new digit: 0.00996 -> 0.010 (two significant digits, 3 decimals)
    (0.123456, 0.00996, "", "0.123 ± 0.010"),
    # a sigma above 10: the value rounded to the sigma's second digit (tens here), no decimals
    (-12345.6, 1234.0, "nT", "-12300 ± 1200 nT"),
    (2.08798160, 0.00032, "", "2.08798 ± 0.00032"),
    (-0.4939, 0.0055, "", "-0.4939 ± 0.0055"),
    # a value smaller than its last kept digit rounds to 0, never "-0"
    (-0.4, 300.0, "", "0 ± 300"),
    # tiny magnitudes: one power of ten shared by the value and its sigma
    (3.2e-12, 4.1e-14, "", "(3.200 ± 0.041)e-12"),
    (-1.452e-04, 2.5e-05, "/C", "(-1.45 ± 0.25)e-04 /C"),
    (1.0e7, 3.0e5, "", "(1.000 ± 0.030)e+07"),
    # a sigma that is not determined is not invented; an exact (held) value says so
    (1.5, None, "", "1.5"),
    (1.5, float("nan"), "nT", "1.5 nT"),
    (2.0, 0.0, "", "2 ± 0"),
])
def test_format_pm_against_hand_computed_strings(value, sigma, unit, expected):
    assert format_pm(value, sigma, unit) == expected


def _pairs(text: str) -> list[tuple[str, str]]:
    """Every ``value ± sigma`` pair of a summary, as typed (fixed point or with a shared exponent)."""
    return re.findall(r"(-?\d+(?:\.\d+)?) ± (\d+(?:\.\d+)?)", text)


def _decimals(x: str) -> int:
    return len(x.split(".")[1]) if "." in x else 0


def _significant(x: str) -> int:
    return len(x.replace(".", "").lstrip("0")) or 1


def test_a_summary_document_follows_the_rule():
    doc = {"parameters": {"scale_z": 1.0011, "offset_x": -0.25}, "sigma": {"scale_z": 1.6e-07, "offset_x": 0.0331},
           "condition_number": 12.0, "residual_std_nT_before": 3.0, "residual_std_nT_after": 0.1}
    text = summarize_document(doc, "scalar fit", "SCALAR.json")
    assert "scale_z 1.00110000 ± 0.00000016" in text and "offset_x -0.250 ± 0.033" in text


@pytest.mark.parametrize("fit", list(FITS))
def test_every_fit_summary_prints_each_value_at_its_sigma(fit, tmp_path):
    """Every ``v ± s`` of every fit's summary: s has two significant digits, v the same decimals."""
    _, res = run_fit(fit, tmp_path)
    pairs = _pairs(res.stdout)
    assert pairs, res.stdout
    for v, s in pairs:
        if float(s) == 0:
            continue
        assert _significant(s) == 2 or float(s) >= 10, (fit, v, s, res.stdout)
        assert _decimals(v) == _decimals(s), (fit, v, s, res.stdout)


def test_ground_fit_print_aligns_table_6_and_names_the_profiles_sensor(tmp_path):
    """``ground fit --print``: every row of Table 6 has its three columns ending at the same offsets as
    the header's AX AY AZ; Table 5 names the profile's sensor (MGF-S for selene-lmag), not a constant."""
    from tests.catalogue._fixtures import inputs

    f = inputs(tmp_path)
    res = run_cli(["ground", "fit", f["campaign"], "--print"])
    assert res.code == 0, res.stderr
    lines = res.stdout.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith("Table 6"))
    block = []
    for ln in lines[i + 1:]:
        if not ln.strip():
            break
        block.append(ln)
    head, rows = block[0], block[1:]
    ends = [m.end() for m in re.finditer(r"A[XYZ]", head)]
    assert len(ends) == 3 and rows
    for row in rows:
        cells = list(re.finditer(r"-?\d+\.\d+ ± \d+\.\d+", row))
        assert [c.end() for c in cells] == ends, (head, row)
    t5 = lines[next(k for k, ln in enumerate(lines) if ln.startswith("Table 5")) + 2]
    assert t5.startswith("MGF-S ")
