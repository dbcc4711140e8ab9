"""Write the summary table of docs/errors.md from the bad-input catalogue in tests/catalogue/.

Usage: .venv/bin/python scripts/errors_table.py [--check]

Runs every case of every ``tests/catalogue/test_*.py`` module in a temporary folder and
writes one row per case (command, input, message) between the markers of docs/errors.md.
With ``--check`` it only reports whether the file is up to date (exit 1 if not).
"""

from __future__ import annotations

import importlib
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

BEGIN = "<!-- catalogue:begin -->"
END = "<!-- catalogue:end -->"


def collect():
    from tests.catalogue.harness import Accepted, BadInput

    cases: list[tuple[str, BadInput | Accepted]] = []
    for path in sorted((ROOT / "tests" / "catalogue").glob("test_*.py")):
        mod = importlib.import_module(f"tests.catalogue.{path.stem}")
        for case in getattr(mod, "CASES", []):
            cases.append((path.stem[len("test_"):], case))
    return cases


def table() -> str:
    from tests.catalogue.harness import run_case

    head = "| # | area | command | input | message (or, for a valid input, what its output was checked for) |"
    lines = [head, "|---|---|---|---|---|"]
    for i, (area, case) in enumerate(collect(), 1):
        with tempfile.TemporaryDirectory() as d:
            try:
                msg = run_case(case, Path(d)).replace(d + "/", "").replace(d, ".")
            except AssertionError as exc:
                msg = f"**FAILS**: {exc}"
        msg = msg.replace("|", "\\|")
        lines.append(f"| {i} | {area} | `fluxcal {case.command}` | {case.description} | {msg} |")
    return "\n".join(lines)


def main() -> int:
    doc = ROOT / "docs" / "errors.md"
    text = doc.read_text()
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    new = f"{head}{BEGIN}\n{table()}\n{END}{tail}"
    if "--check" in sys.argv:
        return 0 if new == text else 1
    doc.write_text(new)
    print(f"wrote {doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
