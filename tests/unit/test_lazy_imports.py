"""Heavy third-party modules load at the point of use, never on ``import fluxcal`` or ``fluxcal --help``.

The one mechanism: a heavy module (scipy, numba, pandas, xarray, cdflib, matplotlib, distributed, dask,
pyarrow, h5py, h5netcdf) is imported inside the function that needs it, so the first call pays for it and
nothing else does; a module of an optional extra (matplotlib, distributed) goes through
:func:`fluxcal._optional.require`, which names the extra when it is missing. No module of the package
imports one at module level, except the two kernel modules whose every function is compiled by numba
(listed below); they are themselves imported only at the point of use.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import fluxcal

SRC = Path(fluxcal.__file__).parent

HEAVY = ("scipy", "numba", "pandas", "xarray", "cdflib", "matplotlib", "distributed", "dask", "pyarrow", "h5py",
         "h5netcdf")

#: Modules that may import a heavy module at module level, with the reason.
KERNELS = {
    "coils/_fast.py": "the fused coil-field kernel: its functions are numba.njit-decorated at import",
    "pipeline/_kernels.py": "the calibration kernels: numba-compiled at import (cache=True)",
}

MODULES = sorted(p for p in SRC.rglob("*.py") if "__pycache__" not in p.parts)


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def module_level_heavy(path: Path) -> list[tuple[int, str]]:
    """(line, module) of each heavy import that runs when ``path`` is imported (not in a function body)."""
    out: list[tuple[int, str]] = []

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                continue
            if isinstance(child, ast.If) and _is_type_checking(child):
                for sub in child.orelse:
                    visit(sub)
                continue
            if isinstance(child, ast.Import):
                out.extend((child.lineno, a.name) for a in child.names if a.name.split(".")[0] in HEAVY)
            elif isinstance(child, ast.ImportFrom) and not child.level and child.module:
                if child.module.split(".")[0] in HEAVY:
                    out.append((child.lineno, child.module))
            visit(child)

    visit(ast.parse(path.read_text(encoding="utf-8"), str(path)))
    return out


def test_the_scan_finds_a_module_level_import(tmp_path):
    """A planted module-level import is found, in a class body or a try block too; imports in functions and
    under TYPE_CHECKING are not."""
    p = tmp_path / "m.py"
    p.write_text("from typing import TYPE_CHECKING\nimport numpy as np\nif TYPE_CHECKING:\n    import xarray\n"
                 "try:\n    import scipy.stats as st\nexcept ImportError:\n    pass\n"
                 "class A:\n    from pandas import DataFrame\n"
                 "def f():\n    import cdflib\n    return cdflib\n", encoding="utf-8")
    assert module_level_heavy(p) == [(6, "scipy.stats"), (10, "pandas")]


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(SRC)))
def test_no_heavy_import_at_module_level(path):
    rel = path.relative_to(SRC).as_posix()
    found = module_level_heavy(path)
    if rel in KERNELS:
        return
    assert found == [], (f"{rel} imports {', '.join(m for _, m in found)} at module level (line "
                         f"{', '.join(str(n) for n, _ in found)}): import it inside the function that uses it")


def test_kernel_modules_are_imported_at_the_point_of_use():
    """Nobody imports a kernel module at module level (else its numba would load with the importer)."""
    names = {"fluxcal." + k[:-3].replace("/", ".") for k in KERNELS}
    bad = []
    for path in MODULES:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in tree.body:
            if isinstance(node, ast.ImportFrom) and node.module:
                mods = {node.module} | {f"{node.module}.{a.name}" for a in node.names}
                if mods & names:
                    bad.append(f"{path.relative_to(SRC)}:{node.lineno}")
    assert bad == []


def _loaded_by(code: str) -> list[str]:
    """The heavy top-level modules in ``sys.modules`` after running ``code`` in a fresh interpreter."""
    probe = (f"import sys\n{code}\n"
             f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True)
    return ast.literal_eval(out.stdout.strip().splitlines()[-1])


def test_import_fluxcal_and_every_package_load_no_heavy_module():
    packages = sorted({p.relative_to(SRC).parts[0].removesuffix(".py") for p in MODULES} - {"__main__"})
    assert _loaded_by("import fluxcal") == []
    assert _loaded_by("\n".join(f"import fluxcal.{p}" for p in packages)) == []


def test_fluxcal_help_loads_no_heavy_module():
    code = ("from fluxcal.cli.main import main\ntry:\n    main(['--help'])\nexcept SystemExit as e:\n"
            "    assert e.code == 0, e.code\n")
    assert _loaded_by(code) == []


def test_the_probe_sees_a_heavy_import():
    """The subprocess probe is not blind: importing scipy.stats shows scipy."""
    assert _loaded_by("import scipy.stats") == ["scipy"]


def test_apply_of_a_csv_and_a_cdf_loads_only_their_readers_and_writer(tmp_path):
    """``apply`` of a well-formed L0 CSV reads it with pyarrow without pandas (pandas' import is 0.3 s of
    a small file's run), and of an L0 CDF with cdflib alone; neither loads scipy or numba (the C kernel)."""
    from fluxcal.simulate.telemetry import (
        simulate_telemetry,
        true_calibration,
        write_calibration_files,
        write_l0_cdf,
        write_l0_csv,
    )

    sim = simulate_telemetry(n=500, seed=2)
    files = write_calibration_files(tmp_path, true_calibration())
    cal = ["--ground", str(files["ground"]), "--offsets", str(files["offsets"]), "--alignment", str(files["alignment"])]
    from fluxcal.pipeline.chain import compiled_kernel

    compiled = compiled_kernel()[0] is not None
    for l0, want in ((write_l0_csv(tmp_path / "l0.csv", sim), ["cdflib", "pyarrow"]),
                     (write_l0_cdf(tmp_path / "l0.cdf", sim), ["cdflib"])):
        code = ("import contextlib, io\nfrom fluxcal.cli.main import main\n"
                "with contextlib.redirect_stdout(io.StringIO()):\n"
                f"    assert main(['apply', {str(l0)!r}, *{cal!r}, '--out', {str(tmp_path / 'l1.cdf')!r}, "
                "'--overwrite', '--no-progress']) == 0\n")
        got = _loaded_by(code)
        assert "pandas" not in got and "scipy" not in got, got
        if compiled:  # the numba kernel is the fallback of a missing compiled one
            assert got == want, got
