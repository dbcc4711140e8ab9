"""Start-up of the ``fluxcal`` process: standard-library modules a dependency imports but a run never uses.

cdflib's reader imports ``urllib.request`` at module level (it can open a CDF at a URL), and with it
``http.client``, ``ssl``, ``socket`` and ``email``: about 30 ms of every process that reads a CDF, the
largest import of a small ``fluxcal apply`` after numpy (``python -X importtime``, issue 25).  fluxcal
opens local files only, so :func:`defer_unused_modules` puts a stand-in for ``urllib.request`` in
``sys.modules`` before anything is imported; the real module loads the first time any of its
attributes is asked for (``urllib.request.urlopen`` by cdflib given a URL, ``from urllib.request
import ...`` anywhere), and from then on the stand-in and ``urllib.request`` are the real module's
names.  Nothing behaves differently; a process that never opens a URL never loads them.

Only the process entry point (:func:`fluxcal.cli.main.entry`) calls it: ``import fluxcal`` and
:func:`fluxcal.cli.main.main` in another program leave ``sys.modules`` alone.

The entry point also calls :func:`single_blas_thread` for the commands that make no use of a threaded
BLAS (:data:`NO_BLAS_COMMANDS`): numpy's OpenBLAS starts one thread per core when numpy is imported, and
those threads spin for about 0.1 s of CPU before they sleep, in every process (``python -c "import numpy"``:
0.26 s CPU for 0.18 s wall on 2 cores, 0.16 s with one thread).  ``apply``'s chain is the C kernel (or
numba's) and its own reader and writer threads, never a BLAS call on large matrices.
"""

from __future__ import annotations

import importlib
import sys
import threading
import types
from typing import Any

__all__ = ["DEFERRED", "NO_BLAS_COMMANDS", "defer_unused_modules", "single_blas_thread"]

#: The commands that run no threaded BLAS work (their processes get one OpenBLAS thread).
NO_BLAS_COMMANDS = frozenset({"apply"})

#: Modules replaced by a stand-in until first use.
DEFERRED = ("urllib.request",)

_LOCK = threading.Lock()


class _Deferred(types.ModuleType):
    """Stands in ``sys.modules`` for a module until one of its attributes is asked for."""

    def __getattr__(self, attr: str) -> Any:
        return getattr(_load(self.__name__), attr)


def _load(name: str) -> types.ModuleType:
    """Import the real module in place of its stand-in (once; the stand-in takes the real names)."""
    with _LOCK:
        current = sys.modules.get(name)
        if current is not None and not isinstance(current, _Deferred):
            return current
        sys.modules.pop(name, None)
        real = importlib.import_module(name)
        parent, _, child = name.rpartition(".")
        if parent:
            setattr(sys.modules[parent], child, real)
        if current is not None:
            current.__dict__.update({k: v for k, v in real.__dict__.items() if k not in ("__name__", "__spec__")})
        return real


def defer_unused_modules() -> list[str]:
    """Put a stand-in for each module of :data:`DEFERRED` that is not imported yet.

    Returns
    -------
    list of str
        The modules deferred (none when they are already loaded).
    """
    done = []
    for name in DEFERRED:
        if name in sys.modules:
            continue
        parent, _, child = name.rpartition(".")
        stub = _Deferred(name)
        if parent:
            setattr(importlib.import_module(parent), child, stub)
        sys.modules[name] = stub
        done.append(name)
    return done


def single_blas_thread(argv: list[str]) -> bool:
    """One OpenBLAS thread (``OPENBLAS_NUM_THREADS=1``) for a command of :data:`NO_BLAS_COMMANDS`, set before
    numpy is imported and only where the user has not set it (their value always wins); the variable is
    inherited by the processes the command starts (``apply FOLDER``'s dask workers).

    Parameters
    ----------
    argv : list of str
        The command line after the program name (``sys.argv[1:]``).

    Returns
    -------
    bool
        Whether the variable was set here (False: another command, numpy already imported, or set already).
    """
    import os

    if not argv or argv[0] not in NO_BLAS_COMMANDS or "numpy" in sys.modules or "OPENBLAS_NUM_THREADS" in os.environ:
        return False
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    return True
