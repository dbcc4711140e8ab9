"""Optional third-party packages: imported on first use, and named with their extra when absent.

The core install (``pip install fluxcal``) calibrates without matplotlib and without
dask.distributed.  The report needs ``matplotlib`` (extra ``report``) and a run on a dask cluster
needs ``distributed`` (extra ``cluster``).  Code that needs one calls :func:`require` at the point
of use (or before writing anything), which either returns the module or raises an
:class:`~fluxcal.errors.InputError` whose one line says which extra to install; the CLI prints it
and exits with status 2.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from types import ModuleType

__all__ = ["EXTRAS", "available", "require"]

#: top-level module -> the extra of ``pyproject.toml`` that installs it
EXTRAS: dict[str, str] = {"matplotlib": "report", "distributed": "cluster", "dask": "cluster"}


def _top(name: str) -> str:
    return name.split(".", 1)[0]


def available(name: str) -> bool:
    """Whether module ``name`` can be imported here, without importing it.

    Parameters
    ----------
    name : str
        A module name (``"distributed"``, ``"matplotlib.figure"``).

    Returns
    -------
    bool
        False where the top-level package is not installed or is hidden (``sys.modules[name]``
        set to None, as the tests do).
    """
    top = _top(name)
    if top in sys.modules:
        return sys.modules[top] is not None
    try:
        return importlib.util.find_spec(top) is not None
    except (ImportError, ValueError):
        return False


def require(name: str, purpose: str) -> ModuleType:
    """Import module ``name`` for ``purpose``, or refuse in one line naming the extra to install.

    Parameters
    ----------
    name : str
        The module to import (its top-level package must be a key of :data:`EXTRAS`).
    purpose : str
        What needs it, as the user asked for it (``"fluxcal report"``, ``"--scheduler"``): the
        source part of the message.

    Returns
    -------
    types.ModuleType
        The imported module.

    Raises
    ------
    fluxcal.errors.InputError
        When the package is not installed: ``PURPOSE: expected matplotlib (the optional 'report'
        extra), found it is not installed (pip install 'fluxcal[report]')``.  A package that is
        installed but fails to import for another reason raises its own error.
    """
    top = _top(name)
    extra = EXTRAS[top]
    try:
        if not available(top):  # checked first: a submodule imported before would be returned from sys.modules
            raise ModuleNotFoundError(f"No module named {top!r}", name=top)
        return importlib.import_module(name)
    except ImportError as exc:
        missing = getattr(exc, "name", None)
        if missing is not None and _top(missing) != top:
            raise  # the package is there but one of its own dependencies is broken: not ours to rename
        from fluxcal.errors import InputError

        raise InputError(
            purpose,
            None,
            f"{top} (the optional '{extra}' extra)",
            "it is not installed",
            f"pip install 'fluxcal[{extra}]'",
        ) from None
