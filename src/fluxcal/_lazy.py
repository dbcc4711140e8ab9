"""A package's exports loaded on first use (PEP 562 module ``__getattr__`` and ``__dir__``).

A package ``__init__`` that re-exports names from its submodules runs every one of those imports when any
submodule is imported (``import fluxcal.pipeline.run`` runs ``fluxcal/pipeline/__init__.py`` first).  With
:func:`lazy_exports` the package names where each export lives and each module loads when one of its names
is first asked for (issue 25: a process pays only for the modules its command uses).  The names stay
importable as before (``from fluxcal.pipeline import apply_file``); type checkers see them through the
package's ``TYPE_CHECKING`` imports.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(package: str, exports: Mapping[str, str], submodules: tuple[str, ...] = ()
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The module ``__getattr__`` and ``__dir__`` of ``package``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    exports : mapping of str to str
        Each exported name and the module it lives in (``{"apply_file": "fluxcal.pipeline.run"}``).
    submodules : tuple of str
        Submodules of ``package`` that are exports themselves (``"quality"``): imported when asked for.

    Returns
    -------
    getattr : callable
        ``getattr(name)``: the export ``name``, imported from its module and kept in the package's namespace
        (the next access is an ordinary attribute); :class:`AttributeError` for a name that is not exported.
    dir : callable
        ``dir()``: the package's names with every export.
    """

    def __getattr__(name: str) -> Any:
        if name in submodules:
            return importlib.import_module(f"{package}.{name}")
        mod = exports.get(name)
        if mod is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(mod), name)
        vars(sys.modules[package])[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(exports) | set(submodules))

    return __getattr__, __dir__
