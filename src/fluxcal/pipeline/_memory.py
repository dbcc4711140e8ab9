"""Allocator tuning for the streaming pipeline (glibc only; a no-op elsewhere).

Every chunk of ``apply`` allocates and frees some twenty arrays of a few MiB each.  glibc serves
blocks above its mmap threshold with fresh ``mmap`` pages and gives them back on ``free``, so every
chunk page-faults (and zeroes) all of its memory again: on this project's benchmark machine that
was 0.3-0.5 s of kernel time per 2e6 records, about a third of ``apply``'s wall.  Raising the mmap
threshold and the trim threshold makes glibc keep freed blocks on its heap and hand them to the
next chunk; peak memory is unchanged (the same chunks live at the same time), it is only not
returned to the system between chunks.
"""

from __future__ import annotations

import sys

__all__ = ["keep_freed_memory"]

_M_TRIM_THRESHOLD = -1   # glibc <malloc.h>
_M_MMAP_THRESHOLD = -3
_MMAP_THRESHOLD_BYTES = 1 << 30   # blocks up to 1 GiB come from the heap
_TRIM_THRESHOLD_BYTES = 1 << 31   # keep up to 2 GiB of freed heap for reuse
_done: bool | None = None


def keep_freed_memory() -> bool:
    """Make glibc reuse freed large blocks instead of returning them to the system (process-wide, once).

    Called by ``fluxcal apply`` (and its folder-mode workers) before the first chunk; a notebook
    that streams many chunks may call it too.  Returns whether the allocator was tuned (``False``
    on a system without glibc's ``mallopt``, where nothing changes).
    """
    global _done
    if _done is not None:
        return _done
    _done = False
    if not sys.platform.startswith("linux"):
        return False
    import ctypes  # here: only apply needs it (no ctypes.util: its find_library runs ldconfig in a subprocess)

    mallopt = None
    for lib in (None, "libc.so.6"):  # the process's own symbols (libc is linked in), else glibc by name
        try:
            mallopt = ctypes.CDLL(lib).mallopt
            break
        except (OSError, AttributeError):  # musl and others: no mallopt
            continue
    if mallopt is None:
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    _done = bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_BYTES)) and bool(
        mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD_BYTES))
    return _done
