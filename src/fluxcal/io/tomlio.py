"""Checked TOML loading: every problem becomes an :class:`~fluxcal.errors.InputError`."""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path
from typing import Any

from fluxcal.errors import InputError

__all__ = ["get_key", "load_toml", "resolve_path"]

_MISSING = object()


def load_toml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a TOML file.

    Raises
    ------
    InputError
        The file is missing, unreadable or not valid TOML.
    """
    from fluxcal.io.limits import MAX_DEPTH, nesting_depth, read_document

    p = Path(path)
    raw = read_document(p, "TOML file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(str(p), None, "UTF-8 TOML text", "undecodable bytes") from None
    depth = nesting_depth(text)
    if depth > MAX_DEPTH:
        raise InputError(str(p), None, f"TOML nested at most {MAX_DEPTH} deep", f"{depth} levels")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(str(p), None, "valid TOML", f"a syntax error ({exc})") from None
    except (RecursionError, ValueError, OverflowError) as exc:
        raise InputError(str(p), None, "valid TOML of bounded size", type(exc).__name__) from None


def get_key(table: dict[str, Any], key: str, source: str, kind: type | tuple[type, ...] | None = None,
            default: Any = _MISSING, where: str | None = None) -> Any:
    """Return ``table[key]`` checked against ``kind``.

    Parameters
    ----------
    table : dict
        A parsed TOML table.
    key : str
        The key to read.
    source : str
        The file name for messages.
    kind : type or tuple of types, optional
        Accepted Python types (``float`` also accepts ``int``; ``bool`` is never a number).
    default : object, optional
        Returned when the key is missing; without it a missing key is an error.
    where : str, optional
        The key path for messages (defaults to ``key``).
    """
    label = f"key {where or key!r}"
    if key not in table:
        if default is _MISSING:
            raise InputError(source, label, "this key to be present", "it is missing")
        return default
    value = table[key]
    if kind is not None:
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if float in kinds:
            kinds = (*kinds, int)
        bad_bool = isinstance(value, bool) and bool not in kinds
        if bad_bool or not isinstance(value, kinds):
            names = " or ".join(k.__name__ for k in (kind if isinstance(kind, tuple) else (kind,)))
            raise InputError(source, label, f"a {names}", repr(value))
        if float in kinds and isinstance(value, float) and not math.isfinite(value):
            raise InputError(source, label, "a finite number", repr(value))
    return value


def resolve_path(base_file: str | os.PathLike[str], rel: str) -> Path:
    """Resolve ``rel`` relative to the folder of ``base_file`` (absolute paths pass through)."""
    p = Path(rel)
    return p if p.is_absolute() else Path(base_file).resolve().parent / p
