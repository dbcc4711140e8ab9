"""The C kernel's two-lane code (issue 25): ``_ckernel.c`` computes some independent sums two to a vector
register (GCC's and Clang's vector extensions: SSE2 on x86-64, NEON on arm64), each lane the scalar
code's operations in the scalar code's order; other compilers take the scalar code.  Both builds must give
the same bits: the installed build against the same source compiled here with ``-DFLUXCAL_NO_V2D`` (the
scalar code, setup.py's strict IEEE flags), on every branch of the kernel (counts and nT offsets,
temperature, covariances, no/fixed/slerped rotation of each kind and arc branch, NaN rows, two
calibrations, with and without sigma) and every count flag (the vector build tests the usual case,
every component inside the limits, first).  Skipped where there is no C compiler, no Python headers or
no source beside the installed module (a wheel)."""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import shutil
import subprocess
import sysconfig
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fluxcal.calibration.model import Calibration
from fluxcal.pipeline import calibrate_arrays, chain, quality
from tests.unit.test_calibration_model import HOUR, T0, general_calibration, general_sensor
from tests.unit.test_kernel_series import KEY_T, _cal, _stage
from tests.unit.test_pipeline_model import KEYS, _compiled_or_skip, _stream

#: setup.py's flags (strict IEEE 754: no fast-math, no FMA contraction)
FLAGS = ["-O2", "-fno-fast-math", "-ffp-contract=off", "-fno-math-errno"]


@pytest.fixture(scope="module")
def scalar_kernel(tmp_path_factory):
    """The ``correct`` of ``_ckernel.c`` built here without the vector code."""
    _compiled_or_skip()
    src = Path(chain.__file__).with_name("_ckernel.c")
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    include = Path(sysconfig.get_paths()["include"])
    if not src.exists() or cc is None or not (include / "Python.h").exists():
        pytest.skip("no _ckernel.c beside the module, no C compiler or no Python headers")
    out = tmp_path_factory.mktemp("scalar") / f"_ckernel{sysconfig.get_config_var('EXT_SUFFIX')}"
    digest = hashlib.sha256(src.read_bytes()).hexdigest()
    subprocess.run([cc, "-shared", "-fPIC", *FLAGS, "-DFLUXCAL_NO_V2D", f'-DKERNEL_SOURCE_SHA256="{digest}"',
                    f"-I{include}", str(src), "-o", str(out)], check=True, capture_output=True)
    loader = importlib.machinery.ExtensionFileLoader("_ckernel", str(out))
    spec = importlib.util.spec_from_file_location("_ckernel", str(out), loader=loader)
    assert spec is not None
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module.correct


def _cases():
    """(name, sets, sensor, counts, ranges, times, temperatures, rescale) on every branch of the kernel."""
    c, rng, t, temp, k = _stream(3000, seed=5)
    c[::97] = np.nan  # NaN rows (fill)
    rng[5::211], rng[7::211] = 0.5, -1.0  # invalid ranges
    c[3::101, 0], c[4::103, 1], c[6::107, 2] = 2**19 - 1, -(2**19), 1e7  # saturated, saturated, invalid digits
    two = [general_calibration(), Calibration("test-fgm", {"S1": general_sensor(series=False)},
                                              valid_from_ns=T0 + 4 * HOUR)]
    yield "two calibrations, slerped and fixed Euler stages", two, "S1", c, rng, t, temp, k
    yield "fixed rotation", [Calibration("test-fgm", {"S1": general_sensor(series=False)})], "S1", c, rng, t, temp, k
    whole = c.copy()
    whole[::2] = np.round(whole[::2])  # integer counts where the ADC gives integers, invalid digits elsewhere
    integer = replace(general_sensor(series=False), integer_counts=True)
    yield "integer counts", [Calibration("test-fgm", {"S1": integer})], "S1", whole, rng, t, temp, k
    no_rot = replace(general_sensor(series=False), rotations=())
    yield "no rotation", [Calibration("test-fgm", {"S1": no_rot})], "S1", c, rng, t, temp, k
    ts = KEY_T[0] - HOUR + np.arange(3000, dtype=np.int64) * (9 * HOUR // 3000)  # every arc branch
    for kind in ("matrix", "euler-eq12", "euler-eq12-transposed"):
        yield f"series of {kind}", _cal(_stage(kind)), None, c, rng, ts, temp, k


@pytest.mark.parametrize("with_sigma", [True, False])
def test_vector_build_gives_the_scalar_builds_bits(scalar_kernel, monkeypatch, with_sigma):
    installed = chain.compiled_kernel()
    for name, sets, sensor, c, rng, t, temp, k in _cases():
        got = {}
        for build in ("installed", "scalar"):
            monkeypatch.setattr(chain, "_COMPILED", installed if build == "installed" else (scalar_kernel, "scalar"))
            got[build] = calibrate_arrays(t, rng, c, temp, None, sets, with_sigma=with_sigma, rescale=k,
                                          sensor=sensor, engine="compiled")
        a, b = got["installed"], got["scalar"]
        ok = (a["quality"] & chain.NAN_MASK) == 0
        assert ok.sum() > 300 and (~ok).sum() > 0, name
        np.testing.assert_array_equal(a["quality"], b["quality"], err_msg=name)
        for bit in ("FILL", "SATURATED", "INVALID_DIGITS", "INVALID_RANGE"):
            assert (a["quality"] & quality.BITS[bit]).any(), (name, bit)
        for key in KEYS:
            if key.startswith("sigma") and not with_sigma:
                assert np.isnan(a[key]).all(), (name, key)
            else:
                assert np.isfinite(a[key][ok]).all(), (name, key)
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{name}: {key}")
