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
"""

from __future__ import annotations

import importlib
import sys
import threading
import types
from typing import Any

__all__ = ["DEFERRED", "defer_unused_modules"]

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
