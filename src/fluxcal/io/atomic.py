"""Atomic output: write to a temporary file in the target folder, then rename.

A command that fails part-way, or is killed, never leaves a partial or truncated
output file: the target either keeps its old content or gets the complete new one.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from fluxcal.errors import InputError

__all__ = ["atomic_write", "write_json", "write_text"]


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w",
                 encoding: str | None = "utf-8") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path`` and move it into place on success.

    Parameters
    ----------
    path : path-like
        The final output path.
    mode : {"w", "wb"}
        Text or binary.
    encoding : str or None
        Text encoding (ignored in binary mode).

    Yields
    ------
    file object
        Write to it; on a clean exit it is flushed, fsynced and renamed to ``path``.
        On an exception the temporary file is removed and ``path`` is untouched.

    Raises
    ------
    InputError
        The output folder does not exist, is not writable, or the disk is full.
    """
    from fluxcal.io import guard

    target = guard.check_output(path)
    folder = target.parent if str(target.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{guard.temp_stem(target.name)}.", suffix=".part", dir=folder)
    except OSError as exc:
        raise InputError(str(target), None, "a writable output folder",
                         f"{exc.strerror or exc}", "choose another --out") from None
    guard.register_temporary(tmp)
    binary = "b" in mode
    try:
        with os.fdopen(fd, mode, encoding=None if binary else encoding,
                       newline=None if binary else "") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        guard.publish(tmp, target)
    except OSError as exc:
        _unlink(tmp)
        raise InputError(str(target), None, "room to write the output",
                         f"{exc.strerror or exc}", "free disk space or choose another --out") from None
    except BaseException:
        _unlink(tmp)
        raise


def _unlink(p: str) -> None:
    from fluxcal.io import guard

    with contextlib.suppress(OSError):
        os.unlink(p)
    guard.forget_temporary(p)


def _jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays and non-finite floats into plain JSON values."""
    import numpy as np

    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    return obj


def write_json(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as indented JSON, atomically; NaN and inf become ``null``."""
    text = json.dumps(_jsonable(data), indent=2, sort_keys=False) + "\n"
    write_text(path, text)


def write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write a text file atomically."""
    with atomic_write(path) as fh:
        fh.write(text)
