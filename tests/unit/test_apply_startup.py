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
