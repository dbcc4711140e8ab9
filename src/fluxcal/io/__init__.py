"""File I/O shared by every capability: atomic writes, checked CSV and TOML readers."""

from fluxcal.io.atomic import atomic_write, write_json, write_text
from fluxcal.io.tables import Column, read_csv
from fluxcal.io.tomlio import get_key, load_toml, resolve_path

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
