"""Ahead-of-time build of the fused kernel, so that ``fluxcal apply`` starts without numba.

``python -m fluxcal.pipeline._aot`` compiles :func:`fluxcal.pipeline._kernels._correct` (the serial
variant) with ``numba.pycc`` into the extension module ``fluxcal.pipeline._kernel_aot`` beside this
file, and writes ``_kernel_aot.json``: the SHA-256 of the kernel's and the chain's source, and the
Python, numpy and numba versions it was built with.  ``scripts/setup-env.sh`` runs it.

Why: importing numba and the first call of a cached numba function cost about 0.5 s of every
process (numba's own imports, ``scipy.linalg`` among them, and the load of the machine code), as
much as reading and writing a 2e6-record file.  The compiled module imports in under a millisecond
and needs neither numba nor scipy.

:func:`load` returns the compiled kernel only when the record matches the current sources and
versions exactly; otherwise ``apply``'s ``engine="auto"`` builds it once on the spot
(:func:`ensure_built`) or, where it cannot, uses the numba JIT kernel (same code, the same results
to 1e-12: tested), and :func:`status` says why.  ``numba.pycc`` is deprecated by
numba; when it goes, the build fails, says so, and everything runs on the JIT kernel.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib
import json
import os
import platform
import sys
from pathlib import Path
from typing import Any

__all__ = ["build", "ensure_built", "load", "status"]

HERE = Path(__file__).resolve().parent
MODULE = "_kernel_aot"
RECORD = HERE / f"{MODULE}.json"
_loaded: tuple[Any, str, Path, bool] | None = None  # (function, status, record path, releases the GIL)
_tried = False


@functools.lru_cache(maxsize=1)
def _versions() -> dict[str, str]:
    import numpy

    try:
        from importlib.metadata import version

        nb = version("numba")
    except Exception:  # numba not installed: nothing can be built, a build made elsewhere may still load
        nb = "absent"
    return {"python": platform.python_version(), "numpy": numpy.__version__, "numba": nb}


@functools.lru_cache(maxsize=1)
def source_digest() -> str:
    """SHA-256 of the kernel's source, of the chain that builds its arguments (their dtypes) and of this
    build."""
    h = hashlib.sha256()
    for name in ("_kernels.py", "chain.py", "_aot.py"):
        h.update((HERE / name).read_bytes())
    return h.hexdigest()


def status() -> tuple[bool, str]:
    """Whether the compiled kernel is present and current, and a sentence saying so (or why not)."""
    try:
        rec = json.loads(RECORD.read_text())
    except (OSError, ValueError):
        return False, f"no compiled kernel ({RECORD.name} missing: run `python -m fluxcal.pipeline._aot`)"
    want = {"source_sha256": source_digest(), **_versions()}
    for k, v in want.items():
        if rec.get(k) != v and not (k == "numba" and v == "absent"):
            return False, (f"the compiled kernel is stale ({k} {rec.get(k)!r}, now {v!r}: run "
                           "`python -m fluxcal.pipeline._aot`)")
    return True, f"compiled kernel of {rec.get('built', '?')} (numba {rec.get('numba')})"


def load() -> Any | None:
    """The compiled ``correct`` function when it is present and current, else None (decided once per
    process and record path)."""
    global _loaded
    if _loaded is not None and _loaded[2] == RECORD:
        return _loaded[0]
    ok, why = status()
    fn = None
    if ok:
        try:
            fn = importlib.import_module(f"fluxcal.pipeline.{MODULE}").correct
        except (ImportError, AttributeError):
            fn = None
    gil = False
    if fn is not None:
        try:
            gil = bool(json.loads(RECORD.read_text()).get("releases_gil", False))
        except (OSError, ValueError):
            gil = False
    _loaded = (fn, why, RECORD, gil)
    return fn


def releases_gil() -> bool:
    """Whether the current build drops the GIL while it runs (recorded at build time; read with the
    build by :func:`load`, once per process, not per chunk)."""
    load()
    return bool(_loaded is not None and _loaded[3])


def ensure_built() -> bool:
    """Build the compiled kernel now when it is missing or stale and can be built here (numba and a C
    compiler present, the package folder writable), once per process; True when it is then current.

    ``apply`` calls it (``engine="auto"``), so an installation without ``scripts/setup-env.sh`` gets the
    compiled kernel on its first run (a one-line note on stderr: the build takes the time numba's own
    first compilation takes, about 20 s); every later run starts without numba.  A build that fails is
    recorded (``_kernel_aot.failed``, for these sources and versions) and not tried again; the JIT
    kernel is then used, and a one-line note says why (also when no compiler, numba or writable folder
    is there).  ``FLUXCAL_AOT_BUILD=0`` turns the build (and the note) off.
    """
    global _tried, _loaded
    if load() is not None:
        return True
    if _tried or os.environ.get("FLUXCAL_AOT_BUILD", "1") == "0":
        return False
    _tried = True
    import shutil

    key = json.dumps({"source_sha256": source_digest(), **_versions()}, sort_keys=True)
    failed = RECORD.with_suffix(".failed")
    why = None
    try:
        if failed.read_text() == key:
            why = "its build failed earlier for these sources"
    except OSError:
        pass
    if why is None and not os.access(HERE, os.W_OK):
        why = f"{HERE} is not writable"
    if why is None and not (shutil.which("cc") or shutil.which("gcc")):
        why = "no C compiler"
    if why is None and _versions()["numba"] == "absent":
        why = "numba is not installed"
    if why is not None:  # never silent: the run goes on with the JIT kernel (same numbers, slower start)
        print(f"fluxcal: note: no compiled pipeline kernel ({why}); the numba JIT kernel is used",
              file=sys.stderr)
        return False
    import fcntl

    with open(HERE / f".{MODULE}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another process building meanwhile: wait for its build
        _loaded = None
        if load() is not None:
            return True
        print("fluxcal: compiling the pipeline kernel for this machine (once, about 20 s; "
              "`python -m fluxcal.pipeline._aot` does it ahead)", file=sys.stderr, flush=True)
        try:
            build(verbose=False)
        except Exception as exc:
            with contextlib.suppress(OSError):
                _replace(failed, key.encode())
            print(f"fluxcal: warning: could not compile the pipeline kernel ({type(exc).__name__}: {exc}); "
                  "the numba JIT kernel is used", file=sys.stderr)
            return False
    _loaded = None
    return load() is not None


def _signature() -> Any:
    """The kernel's argument types, from a one-sample call of the JIT kernel with the chain's own
    argument construction (so the compiled module takes exactly what ``calibrate_arrays`` passes)."""
    from numba.core import types

    from fluxcal.pipeline import _kernels
    from fluxcal.pipeline.chain import make_tables, warm_kernels
    from fluxcal.simulate.telemetry import true_calibration

    warm_kernels(make_tables([true_calibration()]), True, parallel=False, engine="numba")
    sigs = _kernels._correct_serial.signatures
    if len(sigs) != 1:
        raise RuntimeError(f"expected one signature of the serial kernel, found {len(sigs)}")
    return types.void(*sigs[0])


def build(verbose: bool = True) -> Path:
    """Compile the kernel into ``_kernel_aot`` beside this module; returns the extension's path."""
    import datetime as _dt
    import inspect
    import tempfile
    import warnings

    from fluxcal.pipeline import _kernels

    sig = _signature()
    # the exported function calls the JIT dispatcher, so the kernel is compiled with its own options
    # (fastmath as in the JIT build: the two agree to the last bits), for this machine's CPU
    names = list(inspect.signature(_kernels._correct).parameters)
    ns: dict[str, Any] = {"_correct_serial": _kernels._correct_serial}
    exec(f"def correct({', '.join(names)}):\n    _correct_serial({', '.join(names)})\n", ns)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numba.pycc's own deprecation notice: said in the module docstring
        import numba.pycc.compiler as pcc
        from numba.pycc import CC

        base = pcc.Flags
        gil_free = hasattr(base(), "release_gil")

        class _Flags(base):  # type: ignore[misc, valid-type]
            """numba's compile flags with ``release_gil``: the exported wrapper drops the GIL around
            the native call, as ``nogil=True`` does for the JIT kernel (the kernel touches no Python
            object)."""

            def __init__(self, *a: Any, **k: Any) -> None:
                super().__init__(*a, **k)
                if gil_free:
                    self.release_gil = True

        with tempfile.TemporaryDirectory(prefix="fluxcal-aot-") as tmp:
            cc = CC(MODULE)
            cc.output_dir = tmp
            cc.verbose = False
            cc.target_cpu = "host"
            cc.export("correct", sig)(ns["correct"])
            pcc.Flags = _Flags  # numba.pycc builds its flags from this name; put back at once
            try:
                cc.compile()
            finally:
                pcc.Flags = base
            built = sorted(Path(tmp).glob(f"{MODULE}*"))
            if len(built) != 1:
                raise RuntimeError(f"numba.pycc produced {[p.name for p in built]}")
            target = HERE / built[0].name
            _replace(target, built[0].read_bytes())  # atomic: a process importing meanwhile sees one or the other
            for old in HERE.glob(f"{MODULE}*.so"):
                if old != target:
                    old.unlink()
    rec = {"source_sha256": source_digest(), **_versions(),
           "built": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"), "module": target.name,
           "releases_gil": gil_free}
    _replace(RECORD, (json.dumps(rec, indent=1) + "\n").encode())  # last: the record vouches for the module
    global _loaded
    _loaded = None
    if verbose:
        print(f"fluxcal: compiled the pipeline kernel into {target} ({target.stat().st_size / 1e6:.1f} MB)")
    return target


def _replace(path: Path, data: bytes) -> None:
    import os

    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    """``python -m fluxcal.pipeline._aot [--check]``: build (or, with --check, report) the compiled kernel."""
    args = sys.argv[1:] if argv is None else argv
    if args == ["--check"]:
        ok, why = status()
        print(why)
        return 0 if ok else 1
    if args:
        print(__doc__.split("\n")[0] + "\nusage: python -m fluxcal.pipeline._aot [--check]", file=sys.stderr)
        return 2
    if status()[0]:
        print(f"fluxcal: {status()[1]}: up to date")
        return 0
    try:
        build()
    except Exception as exc:  # the JIT kernel still works: say so, do not fail the set-up
        print(f"fluxcal: warning: could not compile the pipeline kernel ahead of time ({type(exc).__name__}: "
              f"{exc}); `apply` uses the numba JIT kernel (about 0.5 s more start-up)", file=sys.stderr)
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
