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


def test_issue_21_catalogue_grows_by_150_in_its_families():
    """Issue 21 grew the catalogue by at least 150 distinct cases (541 before), in the modules of its families
    (instrument match, bounds, time, folders, grammar, report), and valid inputs are checked by their numbers."""
    from tests.catalogue.harness import Accepted

    cases = _cases()
    assert len({(c.command, c.description) for _, c in cases}) >= 541 + 150
    new = [(m, c) for m, c in cases if m.startswith("test_r21_")]
    assert len(new) >= 150, f"only {len(new)} issue-21 cases"
    families = {m for m, _ in new}
    for family in ("test_r21_instrument", "test_r21_bounds", "test_r21_time", "test_r21_folders",
                   "test_r21_grammar", "test_r21_report"):
        assert family in families, f"no case in {family}"
    assert any(isinstance(c, Accepted) for _, c in new), "no valid input checked by its numbers"
