"""Where numba's cache of fluxcal's kernels goes (``fluxcal.io.user_cache``): the user's cache folder, a
private folder in the temporary directory for a user without a writable home, never a folder that
another user can write to, and a ``NUMBA_CACHE_DIR`` of the user's own as it is."""

from __future__ import annotations

import os
import stat
import sys
from pathlib import Path

import pytest

from fluxcal.io import user_cache

pytestmark = pytest.mark.skipif(sys.platform in ("win32", "darwin"), reason="the XDG layout is Linux's")


def test_xdg_cache_home_then_home(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert user_cache._numba_dir() == str(tmp_path / "xdg" / "fluxcal" / "numba")
    assert (tmp_path / "xdg" / "fluxcal" / "numba").is_dir()
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")  # the XDG spec: only absolute paths count
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert user_cache._numba_dir() == str(tmp_path / "home" / ".cache" / "fluxcal" / "numba")


def test_no_writable_home_gives_a_private_folder_in_tmp(tmp_path, monkeypatch):
    (tmp_path / "not-a-folder").write_text("")
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "not-a-folder"))  # ~/.cache cannot be made under a file
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(user_cache.tempfile, "tempdir", None)  # gettempdir() reads TMPDIR again
    got = Path(user_cache._numba_dir())
    shared = tmp_path / "tmp" / f"fluxcal-{os.getuid()}"
    assert got == shared / "numba" and got.is_dir()
    assert stat.S_IMODE(shared.stat().st_mode) == 0o700


def test_a_folder_others_can_write_to_is_not_used(tmp_path, monkeypatch):
    """numba loads pickles from its cache: a planted ``<tmp>/fluxcal-<uid>`` that is group- or world-writable
    is refused, and a folder of this process alone (removed at exit) is used instead."""
    (tmp_path / "not-a-folder").write_text("")
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "not-a-folder"))
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(user_cache.tempfile, "tempdir", None)
    planted = tmp_path / "tmp" / f"fluxcal-{os.getuid()}"
    planted.mkdir()
    planted.chmod(0o777)
    registered = []
    monkeypatch.setattr(user_cache.atexit, "register", lambda *a: registered.append(a))
    got = Path(user_cache._numba_dir())
    assert not got.is_relative_to(planted) and got.parent == tmp_path / "tmp"
    assert got.name.startswith("fluxcal-numba-") and stat.S_IMODE(got.stat().st_mode) == 0o700
    assert registered and registered[0][1] == str(got)  # removed at exit
    assert not (planted / "numba").exists()


def test_the_users_own_setting_is_kept(monkeypatch, tmp_path):
    monkeypatch.setattr(user_cache, "_configured", None)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    assert user_cache.configure_numba_cache() == str(tmp_path / "mine")
    assert os.environ["NUMBA_CACHE_DIR"] == str(tmp_path / "mine")
