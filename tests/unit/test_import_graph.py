"""The package's import graph: presentation never fits or simulates, and nothing imports the CLI.

Every ``import`` statement of every module under ``src/fluxcal`` is read with :mod:`ast` (those at
module level and those inside functions; imports under ``if TYPE_CHECKING:`` are for type hints
and do not run). ``from PACKAGE import NAME`` is resolved to the module that defines NAME.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

import fluxcal

SRC = Path(fluxcal.__file__).parent

#: Modules that fit data or run an estimator (their functions compute science).
FITTERS = {
    "fluxcal.ground.fit", "fluxcal.ground.solver", "fluxcal.offsets.fit", "fluxcal.offsets.campaign",
    "fluxcal.offsets.sensitivity", "fluxcal.coils.fit", "fluxcal.inflight.fit", "fluxcal.inflight.api",
    "fluxcal.inflight.separate", "fluxcal.inflight.budget", "fluxcal.natural.davis_smith", "fluxcal.natural.scalar",
}


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(path: Path, me: str | None = None) -> list[tuple[str, str | None, int]]:
    """(module, name or None, line) of every import that runs, relative imports resolved."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    me = me or _module_name(path)
    pkg = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out: list[tuple[str, str | None, int]] = []

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                for sub in child.orelse:
                    visit(sub)
                continue
            if isinstance(child, ast.Import):
                out.extend((a.name, None, child.lineno) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - (child.level - 1)]
                    base = ".".join([*up, base] if base else up)
                out.extend((base, a.name, child.lineno) for a in child.names)
            visit(child)

    visit(tree)
    return out


def _targets(module: str, name: str | None) -> set[str]:
    """The modules an import reaches: the module itself, and what ``from module import name`` defines."""
    if not module.startswith("fluxcal"):
        return set()
    out = {module}
    if name is None or name == "*":
        return out
    try:
        obj = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError):
        return out | {f"{module}.{name}"}
    defined = obj.__name__ if isinstance(obj, type(fluxcal)) else getattr(obj, "__module__", None)
    return out | ({defined} if isinstance(defined, str) else set())


MODULES = sorted(SRC.rglob("*.py"))
REPORT = [p for p in MODULES if p.relative_to(SRC).parts[0] == "report"]


def _forbidden_for_report(target: str) -> bool:
    return (target in FITTERS or target == "fluxcal.simulate" or target.startswith("fluxcal.simulate.")
            or (target.startswith("fluxcal.experiments.") and target != "fluxcal.experiments.requirements"))


def test_the_graph_is_read():
    """The scan sees the imports it must (a test of the test)."""
    demo = _imports(SRC / "demo.py")
    assert any(m == "fluxcal.simulate.ground" for m, _, _ in demo)
    assert len(REPORT) >= 10
    assert "fluxcal.coils.fit" in _targets("fluxcal.coils.fit", "fit_coil_model")
    assert "fluxcal.offsets.fit" in _targets("fluxcal.offsets", "fit_offsets")


def test_a_report_module_that_refits_is_caught(tmp_path):
    """What the report did before: refit the shield campaign inside a section, and lazily import the CLI."""
    bad = tmp_path / "build.py"
    bad.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from fluxcal.coils.fit import CoilFit\n"
                   "def section():\n    from ..offsets.campaign import fit_shield_campaign\n"
                   "    from fluxcal.simulate.coilmap import simulate_coil_map\n"
                   "    from fluxcal.cli.main import main\n", encoding="utf-8")
    found = _imports(bad, "fluxcal.report.build")
    assert [m for m, _, _ in found] == ["typing", "fluxcal.offsets.campaign", "fluxcal.simulate.coilmap",
                                        "fluxcal.cli.main"]
    assert [_forbidden_for_report(m) for m, _, _ in found] == [False, True, True, False]


@pytest.mark.parametrize("path", REPORT, ids=lambda p: str(p.relative_to(SRC)))
def test_report_modules_import_no_fitter_and_no_simulator(path):
    bad = [(m, n, line) for m, n, line in _imports(path) if any(_forbidden_for_report(t) for t in _targets(m, n))]
    assert bad == [], f"{path.relative_to(SRC)} computes science: {bad}"


@pytest.mark.parametrize("path", [p for p in MODULES if p.relative_to(SRC).parts[0] != "cli"
                                  and p.name != "__main__.py"], ids=lambda p: str(p.relative_to(SRC)))
def test_no_module_outside_the_cli_imports_the_cli(path):
    bad = [(m, n, line) for m, n, line in _imports(path)
           if any(t == "fluxcal.cli" or t.startswith("fluxcal.cli.") for t in _targets(m, n))]
    assert bad == [], f"{path.relative_to(SRC)} imports the CLI: {bad}"
