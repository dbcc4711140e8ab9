"""The catalogue as a whole: size, unique ids, and the documented table in docs/errors.md."""

from __future__ import annotations

import importlib
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent


def _cases():
    out = []
    for path in sorted(HERE.glob("test_*.py")):
        if path.stem == "test_zz_catalogue":
            continue
        mod = importlib.import_module(f"tests.catalogue.{path.stem}")
        out.extend((path.stem, c) for c in getattr(mod, "CASES", []))
    return out


def test_catalogue_has_at_least_sixty_distinct_cases():
    cases = _cases()
    ids = [f"{m}:{c.id}" for m, c in cases]
    assert len(ids) == len(set(ids)), "duplicate case ids"
    descriptions = {(c.command, c.description) for _, c in cases}
    assert len(descriptions) >= 60, f"only {len(descriptions)} distinct bad inputs"


def test_every_case_is_documented():
    text = (ROOT / "docs" / "errors.md").read_text()
    for _, c in _cases():
        assert c.description in text, f"docs/errors.md lacks {c.description!r}: run scripts/errors_table.py"


def test_issue_13_catalogue_covers_every_category():
    """Issue 13 grew the catalogue by at least 150 cases (179 before), across every category it names."""
    cases = _cases()
    assert len({(c.command, c.description) for _, c in cases}) >= 179 + 150
    ids = " ".join(c.id for _, c in cases)
    for category in ("out-is-input", "out-devnull", "out-fifo", "out-existing", "input-fifo", "input-zero",
                     "json-deep", "toml-deep", "json-huge", "date-", "duplicate-column-", "absurd-",
                     "degenerate-", "store-locked", "together-", "grammar-"):
        assert category in ids, f"no case of {category!r}"
