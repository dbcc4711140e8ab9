"""The package's import graph: layers declared once, no cycles between packages, no private module
reached from another package; presentation never fits or simulates, and nothing imports the CLI.

Every import of every module under ``src/fluxcal`` is read with :mod:`ast`: ``import`` and
``from ... import`` at module level and inside functions, relative imports (``from . import x``,
``from ..io import y``) resolved against the importing module, and the string literals given to
``importlib.import_module``, ``__import__`` and ``fluxcal._optional.require`` (an f-string counts by
its constant prefix, ``f"fluxcal.cli.{name}"`` reaches ``fluxcal.cli``). Imports under
``if TYPE_CHECKING:`` are for type hints and never run; they are left out.

The unit of the layer rules is the *package*: the first name under ``fluxcal`` (``fluxcal.io.tables``
belongs to ``io``, ``fluxcal.geometry`` is the package ``geometry``, ``fluxcal/__init__.py`` is
``fluxcal``). Run this file as a script (``python tests/unit/test_import_graph.py``) to print the
counts and every finding.
"""

from __future__ import annotations

import ast
import importlib
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

import fluxcal

SRC = Path(fluxcal.__file__).parent

#: The layers, lowest first. A module may import its own package and any package of a strictly lower
#: layer; the packages of one layer are independent of each other.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors", "data", "profiles"),  # the error classes (standard library only); the shipped data files
    # leaves over the errors: the standard library and numpy. ``fluxcal`` is the package's own ``__init__``
    # (``__version__``, the error classes; every submodule import runs it first); ``_optional`` imports an
    # optional extra's module at the point of use or names the extra to install; ``_lazy`` a package's
    # exports loaded on first use (PEP 562)
    ("fluxcal", "geometry", "_results", "_thresholds", "_optional", "_lazy", "paper"),
    ("io",),                # files: atomic writes, bounded readers, CSV/TOML/JSON, TT2000
    ("profile",),           # instrument profiles (read with io)
    ("coils",),             # coil field models: inflight's forward model evaluates them
    # the science, one package per kind of calibration; independent of one another
    ("ground", "offsets", "inflight", "natural", "observatory"),
    ("spin",),              # spin calibration: natural's Davis-Smith fit of O_z and its long-run covariance
    ("calibration",),       # one calibration model and its documents, built from the science's results
    ("pipeline",),          # telemetry to calibrated field, driven by a calibration
    ("store", "simulate"),  # the calibration store; simulators (their truth runs through the pipeline)
    ("experiments",),       # studies that simulate, fit and compare: frozen result objects
    ("report",),            # draws the experiments' results and the documents; computes no science
    ("demo", "capability"),  # end-to-end runs: simulate, fit, apply, report
    ("demo_sigma",),        # the demo's steps over many seeds (coverage of its calibration-only sigma)
    ("cli",),               # the command line, over everything
    ("__main__",),          # ``python -m fluxcal``
)

#: Imports that break a rule on purpose, each with its reason: (importing package, imported package). They
#: are left out of the layer rule and of the cycle search.
EXCEPTIONS: dict[tuple[str, str], str] = {
    # ``fluxcal.InstrumentProfile`` and ``fluxcal.load_profile``: the public facade resolves them on first
    # attribute access (PEP 562 ``__getattr__`` in fluxcal/__init__.py), so that ``import fluxcal``, which every
    # submodule import runs, stays free of numpy. The import runs only when a user asks for the attribute, after
    # ``fluxcal`` has finished loading, so it cannot close an import-order cycle with the ``__version__`` that
    # lower packages read from ``fluxcal``.
    ("fluxcal", "profile"): "the facade's lazy re-export of the profile API",
}

#: Findings of code that another change is rewriting as this test is written, each with its reason and
#: the rule it breaks: (file relative to src/fluxcal, imported module). Kept empty or nearly so.
ALLOWED: dict[tuple[str, str], str] = {}

#: Modules that fit data or run an estimator (their functions compute science).
FITTERS = {
    "fluxcal.ground.fit", "fluxcal.ground.solver", "fluxcal.offsets.fit", "fluxcal.offsets.campaign",
    "fluxcal.offsets.sensitivity", "fluxcal.coils.fit", "fluxcal.inflight.fit", "fluxcal.inflight.api",
    "fluxcal.inflight.separate", "fluxcal.inflight.budget", "fluxcal.natural.davis_smith", "fluxcal.natural.scalar",
}

_DYNAMIC = {"import_module", "__import__", "require"}


@dataclass(frozen=True)
class Import:
    """One import that runs.

    Attributes
    ----------
    path : Path
        The importing file.
    line : int
    module : str
        The importing module (``fluxcal.io.tables``).
    target : str
        The imported module, resolved (``from fluxcal.io import tables`` -> ``fluxcal.io.tables`` when
        ``tables`` is a module of the tree, else ``fluxcal.io``).
    name : str or None
        The name of a ``from ... import name``.
    in_function : bool
        Inside a function body (runs when the function is called).
    dynamic : bool
        A string given to ``importlib.import_module``, ``__import__`` or ``fluxcal._optional.require``.
    """

    path: Path
    line: int
    module: str
    target: str
    name: str | None
    in_function: bool
    dynamic: bool = False


def module_name(path: Path, root: Path = SRC) -> str:
    """``fluxcal.io.tables`` of ``<root>/io/tables.py`` (``root`` is the package folder)."""
    parts = [root.name, *path.relative_to(root).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def package_of(module: str) -> str:
    """The layer unit of a module: ``fluxcal.io.tables`` -> ``io``, ``fluxcal`` -> ``fluxcal``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _is_module(dotted: str, root: Path) -> bool:
    rel = Path(*dotted.split(".")[1:]) if "." in dotted else Path()
    return (root / rel).with_suffix(".py").is_file() or (root / rel / "__init__.py").is_file()


def _string_prefix(node: ast.expr) -> str | None:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr) and node.values and isinstance(node.values[0], ast.Constant):
        head = str(node.values[0].value)
        return head.rstrip(".") if head.endswith(".") else head.rpartition(".")[0]
    return None


def scan_file(path: Path, root: Path = SRC) -> list[Import]:
    """Every import of one file that runs (``TYPE_CHECKING`` blocks left out), fluxcal's own only."""
    me = module_name(path, root)
    pkg = me if path.name == "__init__.py" else me.rpartition(".")[0]
    top = root.name
    out: list[Import] = []

    def add(line: int, target: str, name: str | None, in_function: bool, dynamic: bool = False) -> None:
        if target == top or target.startswith(top + "."):
            if name is not None and name != "*" and _is_module(f"{target}.{name}", root):
                target = f"{target}.{name}"
            out.append(Import(path, line, me, target, name, in_function, dynamic))

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                for sub in child.orelse:
                    visit(sub, in_function)
                continue
            if isinstance(child, ast.Import):
                for a in child.names:
                    add(child.lineno, a.name, None, in_function)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - (child.level - 1)]
                    base = ".".join([*up, base] if base else up)
                for a in child.names:
                    add(child.lineno, base, a.name, in_function)
            elif isinstance(child, ast.Call) and child.args:
                f = child.func
                fname = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else None
                prefix = _string_prefix(child.args[0]) if fname in _DYNAMIC else None
                if prefix:
                    add(child.lineno, prefix, None, in_function, dynamic=True)
            visit(child, in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))

    visit(ast.parse(path.read_text(encoding="utf-8"), str(path)), False)
    return out


def scan(root: Path = SRC) -> list[Import]:
    """Every import of every module of the package at ``root`` (e.g. ``src/fluxcal``)."""
    return [imp for p in sorted(root.rglob("*.py")) if "__pycache__" not in p.parts for imp in scan_file(p, root)]


def layer_of(package: str) -> int | None:
    """The index of ``package`` in :data:`LAYERS` (None: not in the table)."""
    return next((i for i, layer in enumerate(LAYERS) if package in layer), None)


def _where(imp: Import, root: Path) -> str:
    return f"{imp.path.relative_to(root.parent)}:{imp.line}"


def _statements(imports: list[Import]) -> list[Import]:
    """One import per statement and imported module (``from m import a, b`` is one)."""
    seen: set[tuple[Path, int, str]] = set()
    out = []
    for imp in imports:
        if (imp.path, imp.line, imp.target) not in seen:
            seen.add((imp.path, imp.line, imp.target))
            out.append(imp)
    return out


def layer_violations(imports: list[Import], root: Path = SRC) -> list[str]:
    """(a) An import of a package of the same or a higher layer; a package missing from the table."""
    out = []
    for imp in _statements(imports):
        a, b = package_of(imp.module), package_of(imp.target)
        if a == b or (a, b) in EXCEPTIONS:
            continue
        la, lb = layer_of(a), layer_of(b)
        if la is None or lb is None:
            missing = a if la is None else b
            out.append(f"{_where(imp, root)}: package {missing!r} is in no layer of LAYERS: add it to the table")
        elif lb >= la:
            how = "the same layer (its packages are independent)" if lb == la else "a higher layer"
            out.append(f"{_where(imp, root)}: {a} (layer {la}) imports {imp.target} ({b}, layer {lb}): "
                       f"an import from {how}{' inside a function' if imp.in_function else ''}")
    return out


def private_violations(imports: list[Import], root: Path = SRC) -> list[str]:
    """(c) A private module (``_name``) of one package imported from another package.

    The leaves ``fluxcal._results``, ``fluxcal._thresholds`` and ``fluxcal._optional`` are private to the
    distribution as a whole and shared by every package.
    """
    out = []
    for imp in _statements(imports):
        parts = imp.target.split(".")
        if package_of(imp.module) == package_of(imp.target) or len(parts) < 3:
            continue
        private = [p for p in parts[2:] if p.startswith("_") and not p.startswith("__")]
        if private:
            out.append(f"{_where(imp, root)}: {imp.module} imports {imp.target}, a private module of "
                       f"{package_of(imp.target)!r}: import what the package exports, or move the helper")
    return out


def package_graph(imports: list[Import]) -> dict[str, dict[str, Import]]:
    """Package -> imported package -> the first import that makes the edge."""
    graph: dict[str, dict[str, Import]] = {}
    for imp in imports:
        a, b = package_of(imp.module), package_of(imp.target)
        graph.setdefault(a, {})
        if a != b and (a, b) not in EXCEPTIONS:
            graph[a].setdefault(b, imp)
            graph.setdefault(b, {})
    return graph


def strongly_connected(graph: dict[str, dict[str, Import]]) -> list[list[str]]:
    """Tarjan's strongly connected components of ``graph`` with more than one package (each sorted)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return sorted(out)


def cycle_violations(imports: list[Import], root: Path = SRC) -> list[str]:
    """(b) Import cycles between packages, each named with the imports that close it."""
    graph = package_graph(imports)
    out = []
    for comp in strongly_connected(graph):
        edges = [f"{a} -> {b} ({_where(imp, root)})" for a in comp for b, imp in sorted(graph[a].items())
                 if b in comp]
        out.append(f"import cycle between packages {', '.join(comp)}: {'; '.join(edges)}")
    return out


def check(root: Path = SRC) -> list[str]:
    """Every finding of rules (a), (b) and (c) over the package at ``root``, allow-listed ones removed."""
    imports = scan(root)
    allowed = [imp for imp in imports if (str(imp.path.relative_to(root)), imp.target) in ALLOWED]
    kept = [imp for imp in imports if imp not in allowed]
    return layer_violations(kept, root) + private_violations(kept, root) + cycle_violations(kept, root)


def counts(root: Path = SRC) -> dict[str, int]:
    """The numbers the layering is judged by (allow-list not applied)."""
    imports = scan(root)
    return {"imports of fluxcal modules": len(_statements(imports)),
            "function-level imports": sum(imp.in_function and not imp.dynamic for imp in _statements(imports)),
            "upward imports": sum("a higher layer" in v for v in layer_violations(imports, root)),
            "same-layer imports": sum("the same layer" in v for v in layer_violations(imports, root)),
            "private modules across packages": len(private_violations(imports, root)),
            "cycles between packages": len(strongly_connected(package_graph(imports)))}


# ---------------------------------------------------------------------------------------------------------------
# the layer rules on the tree


def test_the_layers_hold():
    """(a) no upward or sideways import, (b) no cycle, (c) no private module across packages."""
    found = check()
    assert found == [], "the import graph breaks the layers:\n" + "\n".join(found)


def test_every_package_is_in_the_table_once():
    units = {package_of(module_name(p)) for p in SRC.rglob("*.py") if "__pycache__" not in p.parts}
    declared = [u for layer in LAYERS for u in layer]
    assert len(declared) == len(set(declared))
    assert units - set(declared) == set(), "packages in no layer"
    for a, b in EXCEPTIONS:
        assert layer_of(a) is not None and layer_of(b) is not None


def test_the_allow_list_is_current():
    """An allow-listed import that no longer exists is removed from the list."""
    present = {(str(imp.path.relative_to(SRC)), imp.target) for imp in scan()}
    assert set(ALLOWED) <= present


# ---------------------------------------------------------------------------------------------------------------
# the checker on a planted tree: it can fail


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "fluxcal"
    for rel, text in {"__init__.py": "", **files}.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
    return root


def test_a_planted_upward_import_is_reported(tmp_path):
    """An upward import inside a function, a relative one, one by string and a sideways one are all caught."""
    root = _tree(tmp_path, {
        "io/__init__.py": "",
        "io/tables.py": "import numpy as np\n\n\ndef read():\n    from fluxcal.store import sqlite\n"
                        "    return sqlite\n",
        "io/atomic.py": "from ..pipeline import run\n",
        "io/guard.py": "import importlib\n\n\ndef load(name):\n"
                       "    return importlib.import_module(f'fluxcal.report.{name}')\n",
        "store/__init__.py": "", "store/sqlite.py": "from fluxcal.io import tables\n",
        "pipeline/__init__.py": "", "pipeline/run.py": "from . import run as again\n",
        "report/__init__.py": "",
        "ground/__init__.py": "from fluxcal.offsets import fit\n", "offsets/__init__.py": "",
        "offsets/fit.py": "",
        "geometry.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from fluxcal.cli import main\n",
    })
    found = layer_violations(scan(root), root)
    g, io, pipe, rep, store = (layer_of(p) for p in ("ground", "io", "pipeline", "report", "store"))
    assert found == [
        f"fluxcal/ground/__init__.py:1: ground (layer {g}) imports fluxcal.offsets.fit (offsets, layer {g}): an "
        "import from the same layer (its packages are independent)",
        f"fluxcal/io/atomic.py:1: io (layer {io}) imports fluxcal.pipeline.run (pipeline, layer {pipe}): an import "
        "from a higher layer",
        f"fluxcal/io/guard.py:5: io (layer {io}) imports fluxcal.report (report, layer {rep}): an import from a "
        "higher layer inside a function",
        f"fluxcal/io/tables.py:5: io (layer {io}) imports fluxcal.store.sqlite (store, layer {store}): an import "
        "from a higher layer inside a function",
    ]
    assert counts(root)["upward imports"] == 3 and counts(root)["function-level imports"] == 1
    # the same-package relative import resolved to the module itself, the TYPE_CHECKING import left out
    assert [i.target for i in scan_file(root / "pipeline/run.py", root)] == ["fluxcal.pipeline.run"]
    assert scan_file(root / "geometry.py", root) == []


def test_a_planted_cycle_is_reported(tmp_path):
    """A cycle closed by a function-level import is named with both of its edges."""
    root = _tree(tmp_path, {
        "simulate/__init__.py": "", "simulate/telemetry.py": "from fluxcal.pipeline.chain import x\n",
        "pipeline/__init__.py": "", "pipeline/chain.py": "x = 1\n",
        "pipeline/_aot.py": "def build():\n    from fluxcal.simulate.telemetry import x\n    return x\n",
    })
    assert strongly_connected(package_graph(scan(root))) == [["pipeline", "simulate"]]
    assert cycle_violations(scan(root), root) == [
        "import cycle between packages pipeline, simulate: pipeline -> simulate (fluxcal/pipeline/_aot.py:2); "
        "simulate -> pipeline (fluxcal/simulate/telemetry.py:1)"]
    assert f"(simulate, layer {layer_of('simulate')})" in layer_violations(scan(root), root)[0]


def test_a_planted_private_import_is_reported(tmp_path):
    root = _tree(tmp_path, {
        "pipeline/__init__.py": "", "pipeline/_time.py": "", "_results.py": "",
        "io/__init__.py": "", "io/inspect.py": "from fluxcal.pipeline import _time\nfrom fluxcal import _results\n",
        "io/tables.py": "from fluxcal.io import inspect\n",
    })
    assert private_violations(scan(root), root) == [
        "fluxcal/io/inspect.py:1: fluxcal.io.inspect imports fluxcal.pipeline._time, a private module of "
        "'pipeline': import what the package exports, or move the helper"]


def test_a_package_missing_from_the_table_is_reported(tmp_path):
    root = _tree(tmp_path, {"weather/__init__.py": "from fluxcal import geometry\n", "geometry.py": ""})
    assert layer_violations(scan(root), root) == [
        "fluxcal/weather/__init__.py:1: package 'weather' is in no layer of LAYERS: add it to the table"]


# ---------------------------------------------------------------------------------------------------------------
# presentation computes no science; nothing imports the CLI


def _targets(module: str, name: str | None) -> set[str]:
    """The modules an import reaches: the module itself, and the module that defines ``name``."""
    out = {module}
    if name is None or name == "*" or module.endswith(f".{name}"):
        return out
    try:
        obj = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError):
        return out | {f"{module}.{name}"}
    defined = obj.__name__ if isinstance(obj, type(fluxcal)) else getattr(obj, "__module__", None)
    return out | ({defined} if isinstance(defined, str) else set())


MODULES = sorted(p for p in SRC.rglob("*.py") if "__pycache__" not in p.parts)
REPORT = [p for p in MODULES if p.relative_to(SRC).parts[0] == "report"]


def _forbidden_for_report(target: str) -> bool:
    return (target in FITTERS or target == "fluxcal.simulate" or target.startswith("fluxcal.simulate.")
            or (target.startswith("fluxcal.experiments.") and target != "fluxcal.experiments.requirements"))


def test_the_graph_is_read():
    """The scan sees the imports it must (a test of the test)."""
    demo = scan_file(SRC / "demo.py")
    assert any(i.target == "fluxcal.simulate.ground" and i.in_function for i in demo)
    assert len(REPORT) >= 10
    assert "fluxcal.coils.fit" in _targets("fluxcal.coils.fit", "fit_coil_model")
    assert "fluxcal.offsets.fit" in _targets("fluxcal.offsets", "fit_offsets")
    assert any(i.dynamic and i.target == "fluxcal.cli" for i in scan_file(SRC / "cli" / "main.py"))


def test_a_report_module_that_refits_is_caught(tmp_path):
    """What the report did before: refit the shield campaign inside a section, and lazily import the CLI."""
    root = _tree(tmp_path, {"report/__init__.py": "", "report/build.py": (
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from fluxcal.coils.fit import CoilFit\n"
        "def section():\n    from ..offsets.campaign import fit_shield_campaign\n"
        "    from fluxcal.simulate.coilmap import simulate_coil_map\n    from fluxcal.cli.main import main\n")})
    found = scan_file(root / "report" / "build.py", root)
    assert [i.target for i in found] == ["fluxcal.offsets.campaign", "fluxcal.simulate.coilmap", "fluxcal.cli.main"]
    assert [_forbidden_for_report(i.target) for i in found] == [True, True, False]
    assert [i.line for i in found] == [5, 6, 7] and all(i.in_function for i in found)


@pytest.mark.parametrize("path", REPORT, ids=lambda p: str(p.relative_to(SRC)))
def test_report_modules_import_no_fitter_and_no_simulator(path):
    bad = [(i.target, i.name, i.line) for i in scan_file(path)
           if any(_forbidden_for_report(t) for t in _targets(i.target, i.name))]
    assert bad == [], f"{path.relative_to(SRC)} computes science: {bad}"


@pytest.mark.parametrize("path", [p for p in MODULES if p.relative_to(SRC).parts[0] != "cli"
                                  and p.name != "__main__.py"], ids=lambda p: str(p.relative_to(SRC)))
def test_no_module_outside_the_cli_imports_the_cli(path):
    bad = [(i.target, i.name, i.line) for i in scan_file(path)
           if any(t == "fluxcal.cli" or t.startswith("fluxcal.cli.") for t in _targets(i.target, i.name))]
    assert bad == [], f"{path.relative_to(SRC)} imports the CLI: {bad}"


if __name__ == "__main__":  # the counts and every finding, for a closing note
    for key, value in counts().items():
        print(f"{key}: {value}")
    for finding in check():
        print(finding)
    sys.exit(0)
