"""File I/O shared by every capability: atomic writes, checked CSV and TOML readers.

The submodules load on first use (``fluxcal.io.guard`` and ``fluxcal.io.limits`` need only the
standard library, so the command line starts without importing numpy):

- :mod:`fluxcal.io.atomic` — ``atomic_write``, ``write_json``, ``write_text``;
- :mod:`fluxcal.io.guard` — the output rules and publishing all outputs together;
- :mod:`fluxcal.io.limits` — bounded reading of inputs (regular files, size and nesting limits);
- :mod:`fluxcal.io.bounds` — physical bounds on calibration values;
- :mod:`fluxcal.io.tables` — ``Column``, ``read_csv``; :mod:`fluxcal.io.tomlio` — ``load_toml``, ``get_key``;
- :mod:`fluxcal.io.inspect` — the binary formats' magic numbers, an L0 file's record count.
- :mod:`fluxcal.io.geomag` — ``GeomagSeries``, ``read_geomag``, ``write_geomag``, ``sniff``: INTERMAGNET
  observatory data, :mod:`fluxcal.io.iaga2002` (IAGA-2002) and :mod:`fluxcal.io.imagcdf` (ImagCDF).
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "Column",
    "atomic_write",
    "get_key",
    "load_toml",
    "read_csv",
    "resolve_path",
    "write_json",
    "write_text",
]

_WHERE = {"atomic_write": "atomic", "write_json": "atomic", "write_text": "atomic", "Column": "tables",
          "read_csv": "tables", "get_key": "tomlio", "load_toml": "tomlio", "resolve_path": "tomlio"}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(f"fluxcal.io.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'fluxcal.io' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
