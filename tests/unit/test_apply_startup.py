"""What ``apply`` pays once per process, and what it no longer pays twice.

- A built-in instrument profile is parsed once per process (a run asks for it several times); every
  caller gets its own copy, equal to a fresh parse of the file, and a change to one copy reaches no other.
- A folder run's worker limits numba's threads only where numba's JIT kernel is the engine: with the
  compiled kernel numba is not imported at all (its import cost every dask worker ~0.3 s).
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

import fluxcal
from fluxcal.io.tomlio import load_toml
from fluxcal.profile import _profile_from, builtin_profiles, load_profile

PROFILES = Path(fluxcal.__file__).parent / "profiles"


@pytest.mark.parametrize("name", builtin_profiles())
def test_a_builtin_profile_is_the_files_fresh_parse(name):
    fresh = _profile_from(load_toml(PROFILES / f"{name}.toml"), name)
    assert repr(dataclasses.asdict(load_profile(name))) == repr(dataclasses.asdict(fresh))
    assert load_profile(name).source == name


def test_each_caller_gets_its_own_copy():
    a = load_profile("selene-lmag")
    before = repr(dataclasses.asdict(load_profile("selene-lmag")))
    a.raw["name"] = "changed"
    a.ranges[0].sensitivity[0] = -1.0
    a.ranges.pop(max(a.ranges))
    b = load_profile("selene-lmag")
    assert b is not a
    assert repr(dataclasses.asdict(b)) == before
    assert b.raw["name"] == "selene-lmag" and b.ranges[0].sensitivity[0] > 0


def test_builtin_names_are_the_profile_files():
    assert builtin_profiles() == sorted(p.stem for p in PROFILES.glob("*.toml"))
    names = builtin_profiles()
    names.append("changed")  # the caller's list: the next call is unchanged
    assert "changed" not in builtin_profiles()


def _worker_modules(engine_code: str) -> list[str]:
    code = ("import sys\nimport fluxcal.pipeline.chain as chain\n" + engine_code +
            "from fluxcal.pipeline.run import _limit_threads\n_limit_threads(1, 'x.cdf')\n"
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'numba', 'pyarrow'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    return eval(out.stdout.strip().splitlines()[-1])  # a list of module names


def test_a_worker_with_the_compiled_kernel_imports_no_numba():
    from fluxcal.pipeline.chain import compiled_kernel

    if compiled_kernel()[0] is None:
        pytest.skip("the compiled kernel is not built here")
    assert _worker_modules("") == []


def test_a_worker_with_the_jit_kernel_limits_numbas_threads():
    pytest.importorskip("numba")
    # the JIT kernel as the engine (as where no compiled kernel is installed): numba is loaded and limited
    assert _worker_modules("chain.resolve_engine = lambda engine: 'numba'\n"
                           "import fluxcal.pipeline.run as run\nrun.resolve_engine = chain.resolve_engine\n") \
        == ["numba"]


def test_the_iaga2002_writers_table_is_as_large_as_the_values_need():
    """The digit table of the IAGA-2002 writer grows with the values written (10^4 integer parts for a field
    in nT, not 10^6 on every run); the text is ``f"{x:10.2f}"`` before and after it grows."""
    import numpy as np

    from fluxcal.io import iaga2002

    def text(v):
        return np.array([list(f"{(99999.0 if np.isnan(x) else x):10.2f}".encode()) for x in v], dtype=np.uint8)

    rng = np.random.default_rng(25)
    field = np.concatenate([rng.uniform(-60000.0, 60000.0, 2000), [0.0, -0.0, 0.005, -0.005, 1.005, np.nan]])
    wide = np.concatenate([rng.uniform(-99999.99, 9999999.99, 2000), [9999999.99, -99999.99, 123456.785]])
    iaga2002._TABLES.clear()
    try:
        assert np.array_equal(iaga2002._format_values(field), text(field))
        assert len(iaga2002._TABLES["top"]) == 10_000
        assert np.array_equal(iaga2002._format_values(wide), text(wide))
        assert len(iaga2002._TABLES["top"]) == 1_000_000
        assert np.array_equal(iaga2002._format_values(field), text(field))  # the larger table serves both
    finally:
        iaga2002._TABLES.clear()
