"""The benchmarks keep working and stay fair (no timings asserted: those are the benchmarks' own output).

* the I/O floor writes exactly the L1 variables fluxcal's CDF writer writes, and imports nothing of
  fluxcal (the pipeline's import, numba included, is fluxcal's cost, not the floor's);
* the L0 builders of ``bench_io`` and ``pipeline_memory`` still match the simulator's API (a renamed
  keyword broke them once, silently: ``benchmarks/run.py`` reports a failed area and goes on).
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import cdflib
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "benchmarks"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, BENCH / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


def test_floor_writes_the_writers_variables():
    from fluxcal.pipeline.writers import CDFWriter

    assert _load("io_floor").L1_VARIABLES == CDFWriter._VARS


def test_floor_imports_nothing_of_fluxcal(tmp_path):
    bench_io = _load("bench_io")
    for fmt in ("cdf", "csv"):
        l0 = bench_io._l0(tmp_path, 3000, fmt)
        out = tmp_path / f"floor_{fmt}.cdf"
        code = ("import runpy, sys\n"
                f"floor = runpy.run_path({str(BENCH / 'io_floor.py')!r})\n"
                "assert floor['main'](sys.argv[1:]) == 0\n"
                "print(sorted(m for m in sys.modules if m.split('.')[0] in ('fluxcal', 'numba', 'scipy')))")
        res = subprocess.run([sys.executable, "-c", code, str(l0), str(out)], capture_output=True, text=True,
                             check=True, cwd=tmp_path)
        assert res.stdout.strip() == "[]", res.stdout
        cdf = cdflib.CDF(str(out))
        assert cdf.varget("B_sensor").shape == (3000, 3)
        assert np.asarray(cdf.varget("Epoch")).shape == (3000,)


def test_l0_builders_match_the_simulator(tmp_path):
    from fluxcal.pipeline import iter_l0

    bench_io = _load("bench_io")
    for fmt in ("cdf", "csv"):
        path = bench_io._l0(tmp_path, 2500, fmt)
        assert sum(len(ch) for ch in iter_l0(path)) == 2500
    n = _load("pipeline_memory").build_l0(tmp_path / "mem.cdf", 29 * 2000)
    assert sum(len(ch) for ch in iter_l0(tmp_path / "mem.cdf")) == n == 2000
