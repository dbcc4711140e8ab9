"""Build of fluxcal's one compiled piece: the fused correction kernel ``fluxcal.pipeline._ckernel``.

Everything else (metadata, packages, package data) is in ``pyproject.toml``; setuptools' build backend
reads both.  The extension is compiled by setuptools' ``build_ext`` when the wheel is built (``python -m
build``, ``pip install .``) or, for an editable install (``pip install -e .``, which
``scripts/setup-env.sh`` runs), into ``src/fluxcal/pipeline/`` beside its source.  Nothing is compiled
at run time.

Strict IEEE 754 arithmetic: no ``-ffast-math``, and ``-ffp-contract=off`` (GCC and Clang would otherwise
fuse multiply-adds into FMA where the target has them), so the kernel gives the same numbers on every
x86-64 or arm64 machine, and the numba kernel's numbers to rounding.  ``-fno-math-errno`` changes no
value (``sqrt`` of a negative number is still NaN; only C's ``errno``, which the kernel never reads, is
left unset): without it GCC 12 called libm's ``sqrt`` for each of the kernel's 13 square roots instead
of the one-instruction ``sqrtsd`` (9 % of the kernel's time with a constant alignment).  The build is
``optional``: without a C compiler the install still succeeds, and ``engine="auto"`` then uses the
numba JIT kernel.
"""

import hashlib
import sys
from pathlib import Path

from setuptools import Extension, setup

SOURCE = "src/fluxcal/pipeline/_ckernel.c"

if sys.platform == "win32":
    flags = ["/O2", "/fp:precise"]
else:
    flags = ["-O2", "-fno-fast-math", "-ffp-contract=off", "-fno-math-errno"]
# the module records the SHA-256 of the source it was built from: a checkout whose _ckernel.c changed
# since its in-place build is seen as stale (fluxcal.pipeline.chain.compiled_kernel) until rebuilt
digest = hashlib.sha256((Path(__file__).resolve().parent / SOURCE).read_bytes()).hexdigest()

setup(ext_modules=[Extension("fluxcal.pipeline._ckernel", sources=[SOURCE], extra_compile_args=flags,
                             define_macros=[("KERNEL_SOURCE_SHA256", f'"{digest}"')], optional=True)])
