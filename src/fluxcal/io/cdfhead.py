"""A CDF file's header, read once per process: its global attributes and its variable list.

One ``fluxcal apply`` asks the same input CDF several questions before it reads a record: is it an
ImagCDF (``FormatDescription``), an IMAP product (``Logical_source``), spinner data (a
``spin_phase_deg`` variable), which instrument it names (``Logical_source`` again).  Each question
used to open the file with cdflib and parse its attribute records again (about 1.7 ms each on a
SELENE L0 CDF).  :func:`global_attrs` and :func:`cdf_info` answer them from one parse.

The cache holds the last :data:`KEEP` files, each keyed by its resolved path, its ``stat`` identity
(device, inode, size, modification and change times in ns) and its first and last bytes
(:data:`EDGE` bytes each; a CDF's attribute records sit at one end or the other): a file that is
replaced or rewritten between two questions is read again, even within one tick of the file
system's clock.  The values are shared: callers must not change them.
Errors are not cached (each caller maps cdflib's exceptions to its own message).
"""

from __future__ import annotations

import os
import threading
from collections import OrderedDict
from typing import Any

__all__ = ["KEEP", "cdf_info", "clear", "global_attrs", "header_cdf"]

#: files whose header is kept (a folder run asks about one file at a time)
KEEP = 4
#: bytes read from each end of the file into its key
EDGE = 1 << 16

_lock = threading.Lock()
_cache: OrderedDict[tuple[Any, ...], dict[str, Any]] = OrderedDict()


def _key(path: str | os.PathLike[str]) -> tuple[Any, ...]:
    p = os.path.realpath(os.fspath(path))
    with open(p, "rb") as fh:
        st = os.fstat(fh.fileno())
        head = fh.read(EDGE)
        tail = b""
        if st.st_size > EDGE:
            fh.seek(max(EDGE, st.st_size - EDGE))
            tail = fh.read(EDGE)
    return (p, st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns, head, tail)


def _entry(path: str | os.PathLike[str]) -> dict[str, Any]:
    key = _key(path)
    with _lock:
        hit = _cache.get(key)
        if hit is not None:
            _cache.move_to_end(key)
            return hit
    import cdflib

    entry: dict[str, Any] = {"cdf": cdflib.CDF(key[0])}
    with _lock:
        _cache[key] = entry
        while len(_cache) > KEEP:
            _cache.popitem(last=False)
    return entry


def header_cdf(path: str | os.PathLike[str]) -> Any:
    """The cached cdflib ``CDF`` of ``path``, for questions about its header (``varinq``, attributes); shared:
    a reader of its records opens its own."""
    return _entry(path)["cdf"]


def global_attrs(path: str | os.PathLike[str]) -> dict[str, Any]:
    """cdflib's ``globalattsget()`` of the CDF at ``path`` (``{}`` when it has none), parsed once.

    Raises whatever ``open`` or cdflib raise on a missing or unreadable file.
    """
    e = _entry(path)
    if "globals" not in e:
        e["globals"] = e["cdf"].globalattsget() or {}
    return e["globals"]


def cdf_info(path: str | os.PathLike[str]) -> Any:
    """cdflib's ``cdf_info()`` of the CDF at ``path`` (its variable lists, encoding, ...), parsed once."""
    e = _entry(path)
    if "info" not in e:
        e["info"] = e["cdf"].cdf_info()
    return e["info"]


def clear() -> None:
    """Forget every cached header."""
    with _lock:
        _cache.clear()
