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
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(str(target), None, "an output path in an existing folder",
                         f"no folder {str(folder)!r}", "create the folder first")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=folder)
    except OSError as exc:
        raise InputError(str(target), None, "a writable output folder",
                         f"{exc.strerror or exc}", "choose another --out") from None
    binary = "b" in mode
    try:
        with os.fdopen(fd, mode, encoding=None if binary else encoding,
                       newline=None if binary else "") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp creates the file private (0600); give the output the mode of an ordinary new file
        os.chmod(tmp, _file_mode())
        os.replace(tmp, target)
    except OSError as exc:
        _unlink(tmp)
        raise InputError(str(target), None, "room to write the output",
                         f"{exc.strerror or exc}", "free disk space or choose another --out") from None
    except BaseException:
        _unlink(tmp)
        raise


def _file_mode() -> int:
    """The permission bits a newly created file gets here (0o666 less the umask)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def _unlink(p: str) -> None:
    with contextlib.suppress(OSError):
        os.unlink(p)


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
