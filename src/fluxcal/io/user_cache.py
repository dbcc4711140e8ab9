"""Where fluxcal's compiled numba functions are cached: the user's cache folder, never the installed package.

numba's ``cache=True`` writes the machine code of a function into ``__pycache__`` beside its source
whenever that folder is writable, that is, into ``site-packages/fluxcal`` (or the source checkout), where
``pip uninstall`` leaves it behind.  :func:`configure_numba_cache` points numba at a folder of the user
instead, by setting ``NUMBA_CACHE_DIR`` (numba's own setting; numba then keys the entries by source file,
function, signature and CPU) before fluxcal's first numba function is defined.  A ``NUMBA_CACHE_DIR``
the user set is kept as it is.

The folder: ``$XDG_CACHE_HOME/fluxcal/numba``, else ``~/.cache/fluxcal/numba`` (macOS:
``~/Library/Caches/fluxcal/numba``; Windows: ``%LOCALAPPDATA%/fluxcal/Cache/numba``); where neither can be
created or written (a service account whose home does not exist), ``<tmp>/fluxcal-<uid>/numba``, made
private (mode 0700) and used only while this user owns it and nobody else can write to it (numba loads
pickles from there); failing that, a private folder for this process alone (removed at exit).

Only the standard library is imported here; numba is not.
"""

from __future__ import annotations

import atexit
import os
import shutil
import stat
import sys
import tempfile
from pathlib import Path

__all__ = ["configure_numba_cache", "user_cache_dir"]

_configured: str | None = None


def user_cache_dir() -> Path:
    """The user's cache folder for fluxcal (not created here; see the module docstring for the order)."""
    if sys.platform == "win32":
        base = os.environ.get("LOCALAPPDATA") or str(Path.home() / "AppData" / "Local")
        return Path(base) / "fluxcal" / "Cache"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "fluxcal"
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    return base / "fluxcal"


def _writable(path: Path) -> bool:
    """Create ``path`` (and parents) if needed and check a file can be made in it."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except (OSError, RuntimeError):  # RuntimeError: Path.home() without a home
        return False
    return True


def _private(path: Path) -> bool:
    """Make ``path`` (one level, in a shared folder such as /tmp) this user's private folder; False when it
    exists and is not a folder of this user's that only this user can write (left as it is)."""
    try:
        path.mkdir(mode=0o700, exist_ok=True)
        st = os.lstat(path)
    except OSError:
        return False
    uid = os.getuid() if hasattr(os, "getuid") else st.st_uid
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != uid or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return False
    return True


def _numba_dir() -> str:
    """The folder for numba's cache (created), chosen as the module docstring says."""
    try:
        home = user_cache_dir() / "numba"
    except RuntimeError:  # no home directory to be found
        home = None
    if home is not None and _writable(home):
        return str(home)
    uid = os.getuid() if hasattr(os, "getuid") else os.getpid()
    shared = Path(tempfile.gettempdir()) / f"fluxcal-{uid}"
    if _private(shared) and _writable(shared / "numba"):
        return str(shared / "numba")
    own = tempfile.mkdtemp(prefix="fluxcal-numba-")  # private (0700); this process only
    atexit.register(shutil.rmtree, own, True)
    return own


def configure_numba_cache() -> str:
    """Set ``NUMBA_CACHE_DIR`` to fluxcal's user cache folder unless the user set it; returns the folder used.

    Call it before the first ``numba.njit(cache=True)`` of a module runs (numba picks a function's cache
    folder when the function is defined).  When numba is already imported its configuration is reloaded
    from the environment, so the setting applies to the functions defined from then on.  Once per process.
    """
    global _configured
    if _configured is not None:
        return _configured
    if os.environ.get("NUMBA_CACHE_DIR"):
        _configured = os.environ["NUMBA_CACHE_DIR"]
        return _configured
    _configured = os.environ["NUMBA_CACHE_DIR"] = _numba_dir()
    if "numba" in sys.modules:  # read at numba's import: read it again
        from numba.core import config

        config.reload_config()
    return _configured
