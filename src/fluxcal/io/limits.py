"""Bounded reading: refuse non-regular inputs up front, cap document sizes and nesting.

Every input fluxcal reads is a regular file (or a folder of them): a FIFO would block for
ever, ``/dev/zero`` or ``/dev/urandom`` would be read without end.  JSON and TOML documents
(campaigns, calibrations, coil models) are small; a file beyond :data:`MAX_DOCUMENT_BYTES`
or nested deeper than :data:`MAX_DEPTH` is refused before it can exhaust memory or the stack.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
from pathlib import Path
from typing import Any

from fluxcal.errors import InputError

__all__ = ["MAX_DEPTH", "MAX_DOCUMENT_BYTES", "check_input_path", "file_sha256", "load_json", "parse_json",
           "read_document"]

#: Largest JSON/TOML document read, bytes (the biggest the project writes is ~1 MB).
MAX_DOCUMENT_BYTES = 64 * 1024 * 1024
#: Deepest nesting of arrays/tables accepted in a JSON or TOML document.
MAX_DEPTH = 64
#: Integers in documents with more digits than this are read as floats (then refused as non-finite
#: or out of bounds by the readers instead of overflowing).
_MAX_INT_DIGITS = 30


def file_kind(mode: int) -> str:
    """What a non-regular file is, in words (for the one-line refusals), from its ``st_mode``."""
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device node"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def check_input_path(path: str | os.PathLike[str], option: str | None = None, folder_ok: bool = True) -> None:
    """Refuse an existing input that is neither a regular file nor (if allowed) a folder.

    A missing path passes: the reader says "no such file" with its own context.
    """
    try:
        st = os.stat(path)
    except OSError:
        return
    if stat.S_ISREG(st.st_mode) or (folder_ok and stat.S_ISDIR(st.st_mode)):
        return
    raise InputError(option or str(path), None, "a regular file", f"{str(path)!r} is {file_kind(st.st_mode)}",
                     "give the path of an ordinary file")


def read_document(path: str | os.PathLike[str], what: str = "file", limit: int = MAX_DOCUMENT_BYTES) -> bytes:
    """Read a small document (JSON, TOML) whole, after checking it is a regular file of bounded size.

    Raises
    ------
    InputError
        Missing, a folder, not a regular file, larger than ``limit`` or unreadable.
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputError(str(p), None, f"an existing {what}", "no such file") from None
    except OSError as exc:
        raise InputError(str(p), None, f"a readable {what}", str(exc.strerror or exc)) from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(str(p), None, f"a {what}", "a folder")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(str(p), None, f"a {what} (a regular file)", file_kind(st.st_mode),
                         "give the path of an ordinary file")
    if st.st_size > limit:
        raise InputError(str(p), None, f"a {what} of at most {limit // (1024 * 1024)} MiB", f"{st.st_size} bytes")
    try:
        with open(p, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise InputError(str(p), None, f"a readable {what}", str(exc.strerror or exc)) from None
    if len(data) > limit:
        raise InputError(str(p), None, f"a {what} of at most {limit // (1024 * 1024)} MiB", "more")
    from fluxcal.io.guard import note_input

    note_input(p)
    return data


def nesting_depth(text: str) -> int:
    """The deepest bracket nesting of a JSON/TOML text (brackets inside strings are counted too:
    an upper bound, cheap and enough to refuse a hostile file before the parser recurses)."""
    import numpy as np

    b = np.frombuffer(text.encode("utf-8", "replace"), dtype=np.uint8)
    step = np.zeros(b.size, dtype=np.int32)
    step[(b == 0x5B) | (b == 0x7B)] = 1
    step[(b == 0x5D) | (b == 0x7D)] = -1
    return int(np.cumsum(step).max()) if b.size else 0


def _int(text: str) -> int | float:
    return int(text) if len(text.lstrip("-")) <= _MAX_INT_DIGITS else float(text)


class _DuplicateKey(Exception):
    """A JSON object names one key twice (which value is meant? the standard parser keeps the last)."""


def _unique_pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key)
        out[key] = value
    return out


def parse_json(text: str, source: str) -> Any:
    """Parse JSON text with the nesting and integer limits; errors name ``source``.

    An object that names one key twice is refused (the standard parser silently keeps the last
    value, so a calibration document with two ``"gain"`` entries would apply one unseen).
    """
    depth = nesting_depth(text)
    if depth > MAX_DEPTH:
        raise InputError(source, None, f"JSON nested at most {MAX_DEPTH} deep", f"{depth} levels")
    try:
        return json.loads(text, parse_int=_int, object_pairs_hook=_unique_pairs)
    except _DuplicateKey as exc:
        raise InputError(source, f"key {str(exc.args[0])!r}", "each key once in its object",
                         "it twice (which value is meant?)") from None
    except json.JSONDecodeError as exc:
        raise InputError(source, f"line {exc.lineno}", "valid JSON", exc.msg) from None
    except (RecursionError, ValueError, OverflowError) as exc:
        raise InputError(source, None, "valid JSON of bounded size", f"{type(exc).__name__}") from None


def load_json(path: str | os.PathLike[str], what: str = "JSON file") -> Any:
    """Read a JSON document with every limit of this module.

    Raises
    ------
    InputError
        Not a regular file, too large, not UTF-8, too deeply nested, or not valid JSON.
    """
    raw = read_document(path, what)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(str(path), None, "UTF-8 JSON text", "undecodable bytes") from None
    return parse_json(text, str(path))


def file_sha256(path: str | os.PathLike[str]) -> str:
    """SHA-256 hex digest of a file's bytes, read in 1 MiB blocks (the provenance of inputs)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
