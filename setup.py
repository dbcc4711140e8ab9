"""Build of fluxcal's one compiled piece: the fused correction kernel ``fluxcal.pipeline._ckernel``.

Everything else (metadata, packages, package data) is in ``pyproject.toml``; setuptools' build backend
reads both.  The extension is compiled by setuptools' ``build_ext`` when the wheel is built (``python -m
build``, ``pip install .``) or, for an editable install (``pip install -e .``, which
``scripts/setup-env.sh`` runs), into ``src/fluxcal/pipeline/`` beside its source.  Nothing is compiled
at run time.

Strict IEEE 754 arithmetic: no ``-ffast-math``, and ``-ffp-contract=off`` (GCC and Clang would otherwise
fuse multiply-adds into FMA where the target has them), so the kernel gives the same numbers on every
x86-64 or arm64 machine, and the numba kernel's numbers to rounding.  The build is ``optional``: without
a C compiler the install still succeeds, and ``engine="auto"`` then uses the numba JIT kernel.
"""

import sys

from setuptools import Extension, setup

if sys.platform == "win32":
    flags = ["/O2", "/fp:precise"]
else:
    flags = ["-O2", "-fno-fast-math", "-ffp-contract=off"]

setup(ext_modules=[Extension("fluxcal.pipeline._ckernel", sources=["src/fluxcal/pipeline/_ckernel.c"],
                             extra_compile_args=flags, optional=True)])
