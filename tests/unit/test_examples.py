"""Every script in ``examples/`` runs (offline, in a scratch folder) and exits 0.

A script that needs arguments to run offline is listed in ``ARGS``; any other script must run
as it is. Each run's stdout is checked for what the script promises to print.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
DATA = ROOT / "tests" / "data"

#: Arguments that make a script run offline; the text its stdout must contain.
ARGS: dict[str, tuple[list[str], list[str]]] = {
    "natural_real_data.py": (["--data", str(DATA / "conrad_wic_2024-05-10T17_900s.cdf"), "--out", "out"],
                             ["== all-free: condition number", "== offsets-only", "determined"]),
}


def test_there_are_examples():
    assert EXAMPLES, "examples/ is empty"


@pytest.mark.slow  # each example run end to end (seconds to half a minute), the slow tier's (scripts/test.sh)
@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(script, tmp_path):
    args, expected = ARGS.get(script.name, ([], []))
    proc = subprocess.run([sys.executable, str(script), *args], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for text in expected:
        assert text in proc.stdout, (text, proc.stdout[-2000:])
