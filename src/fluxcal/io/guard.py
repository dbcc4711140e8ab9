"""Never destroy: the output rules of every command, and publishing all outputs together.

A command-line run opens one :class:`OutputSession` (``fluxcal.cli.main`` does it). While it is
active every output path, whichever writer makes it (:func:`fluxcal.io.atomic_write`, the streaming
L1 writers, the L0 CDF writer), goes through :func:`check_output` when it is opened and through
:func:`publish` when it is complete:

- an output that **is an input** of the same command (the same file by ``st_dev``/``st_ino``, so a
  link or another spelling of the path is caught too) is refused, ``--overwrite`` or not;
- an output that exists and is **not a regular file** (a device node such as ``/dev/null``, a FIFO,
  a socket, a folder) is refused, always (also outside a session);
- an output that **exists** is refused unless ``--overwrite`` is given. How "the command did not
  create it" is known: fluxcal keeps no record of earlier runs, so *any* existing file counts as not
  ours (the simple, safe rule); ``--overwrite`` says it may be replaced;
- missing parent folders of an output are created (and removed again when the command fails);
- outputs are **published together or not at all**: each is written to a hidden temporary file
  (``.NAME.<random>.part``) beside its target and renamed into place only when the whole command
  has succeeded, all renames in one go with SIGINT/SIGTERM blocked. A failure, an exception, an
  interrupt removes every temporary file and leaves every target as it was.

Outside a session (library use) only the non-regular-file rule applies and each file is renamed
into place as soon as it is complete.
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import os
import signal
import stat
import threading
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from fluxcal.errors import InputError
from fluxcal.io.limits import file_kind

__all__ = ["OutputSession", "abort_hook", "building_folder", "check_out_folder", "check_output", "current_session",
           "defer_interrupt", "generation_date", "interrupt_note", "interrupts_deferred", "live_temporaries",
           "note_input", "prepare_folder", "publish", "publish_folder", "published_outputs", "temp_stem"]

_SESSION: contextvars.ContextVar[OutputSession | None] = contextvars.ContextVar("fluxcal_output_session",
                                                                                   default=None)
#: Every temporary output file of this process not yet renamed (removed by the signal handlers).
_LIVE: set[str] = set()

_NAME_MAX = 255


def temp_stem(name: str) -> str:
    """The part of a temporary file's name taken from the output's name.

    Short enough that ``.STEM.<random>.part.cdf`` fits the 255-byte name limit for any legal
    output name (a 245-character name keeps its first 200 characters and a hash of the rest).
    """
    if len(name.encode()) <= 200:
        return name
    digest = hashlib.sha1(name.encode()).hexdigest()[:10]
    return name.encode()[:180].decode("utf-8", "ignore") + "~" + digest


def live_temporaries() -> set[str]:
    """The temporary files of this process that are not yet published (a live view)."""
    return _LIVE


def _identity(p: Path) -> tuple[int, int] | None:
    try:
        st = os.stat(p)
    except OSError:
        return None
    return (st.st_dev, st.st_ino)


@dataclass
class OutputSession:
    """The outputs of one command: checks, deferred publication, rollback.

    Parameters
    ----------
    overwrite : bool
        Whether existing regular files may be replaced (``--overwrite``).
    defer : bool
        Publish every output at the end of the session (all or nothing); False publishes each
        output when it is complete (for commands that read their own outputs back, e.g. ``demo``).
    """

    overwrite: bool = False
    defer: bool = True
    inputs: dict[tuple[int, int], str] = field(default_factory=dict)
    pending: list[tuple[str, Path]] = field(default_factory=list)
    created_dirs: list[Path] = field(default_factory=list)
    planned: list[Path] = field(default_factory=list)
    opened: set[str] = field(default_factory=set)
    _token: contextvars.Token | None = None

    # ----------------------------------------------------------------- inputs
    def add_input(self, path: str | os.PathLike[str], children: bool = True) -> None:
        """Record an input file (or every file directly inside an input folder)."""
        p = Path(path)
        ident = _identity(p)
        if ident is None:
            return
        self.inputs.setdefault(ident, str(p))
        if children and p.is_dir():
            with contextlib.suppress(OSError):
                for c in p.iterdir():
                    ci = _identity(c)
                    if ci is not None:
                        self.inputs.setdefault(ci, str(c))

    # ----------------------------------------------------------------- life cycle
    def __enter__(self) -> OutputSession:
        if _SESSION.get() is None:  # a command's outermost session: what it publishes is counted afresh
            _PUBLISHED.clear()
        self._token = _SESSION.set(self)
        _PUBLISH["state"] = None
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is None or getattr(exc, "keep_outputs", False) or isinstance(exc, BrokenPipeError):
                # a partial failure (``keep_outputs``: e.g. a folder run with some inputs refused) publishes
                # the complete outputs of the others, then the error goes on to the command's exit status; so
                # does a closed stdout pipe (outputs are regular files, never pipes: only the printout is lost)
                self.commit()
            else:
                self.rollback()
        finally:
            if self._token is not None:
                _SESSION.reset(self._token)
                self._token = None

    def commit(self) -> None:
        """Rename every pending output into place, with SIGINT and SIGTERM held off."""
        if not self.pending:
            return
        for _tmp, target in self.pending:  # last look: nothing appeared meanwhile that must not be replaced
            try:
                _check_existing(target, self)
            except InputError:  # e.g. a concurrent run wrote the same output first: this run loses whole
                self.rollback()  # its complete temporaries go too, none is left behind
                raise InputError(str(target), None, "an output that no other process writes at the same time",
                                 f"{str(target)!r} written by another process while this run was making it",
                                 "nothing of this run was published; rerun with --overwrite to replace it, or "
                                 "choose another output name") from None
        blocked = _block_signals()
        published = False
        _PUBLISH["state"] = "publishing"  # an interrupt delivered to another thread meanwhile must not undo it
        try:
            for tmp, target in self.pending:
                _rename(tmp, target)
            _fsync_dirs({t.parent for _, t in self.pending})
            published = True
        except OSError as exc:
            raise InputError(str(self.pending[0][1]), None, "room to publish the outputs",
                             f"{exc.strerror or exc}", "free disk space or choose another --out") from None
        finally:
            self.pending.clear()
            _PUBLISH["state"] = "published" if published else None
            if published:  # the run's work is complete and in place: an interrupt held off meanwhile is moot
                _discard_pending_interrupts()
            _unblock_signals(blocked)

    def rollback(self) -> None:
        """Remove every temporary file and every folder this session created (when empty)."""
        for tmp, _ in self.pending:
            _remove(tmp)
        self.pending.clear()
        for target in self.planned:
            _remove_stale(target)
        for d in reversed(self.created_dirs):  # with the empty folders a command made inside them
            with contextlib.suppress(OSError):
                for sub in sorted((p for p in d.rglob("*") if p.is_dir() and not p.is_symlink()),
                                  key=lambda p: len(p.parts), reverse=True):
                    with contextlib.suppress(OSError):
                        sub.rmdir()
                d.rmdir()
        self.created_dirs.clear()

    def make_parents(self, folder: Path) -> None:
        """Create ``folder`` and its missing parents, remembering them for :meth:`rollback`."""
        missing = []
        f = folder
        while not f.exists() and f != f.parent:
            missing.append(f)
            f = f.parent
        if f.exists() and not f.is_dir():
            raise InputError(str(folder), None, "an output folder", f"{str(f)!r} is a file",
                             "choose another --out")
        for d in reversed(missing):
            try:
                d.mkdir()
            except FileExistsError:
                continue
            except OSError as exc:
                raise InputError(str(d), None, "a folder fluxcal can create for the output",
                                 f"{exc.strerror or exc}", "choose another --out") from None
            self.created_dirs.append(d)


def current_session() -> OutputSession | None:
    """The active output session, if a command-line run is in progress."""
    return _SESSION.get()


def note_input(path: str | os.PathLike[str]) -> None:
    """Record a file a reader has opened as an input of the current command (if any)."""
    s = _SESSION.get()
    if s is not None:
        s.add_input(path, children=False)


def _check_existing(target: Path, session: OutputSession | None, option: str | None = None) -> None:
    src = option or str(target)
    try:
        st = os.stat(target)
    except (FileNotFoundError, NotADirectoryError):
        return
    except OSError as exc:
        raise InputError(src, None, "an output path fluxcal can check", f"{exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise InputError(src, None, "an output that is a new or regular file",
                         f"{str(target)!r} is {file_kind(st.st_mode)}", "choose another output name")
    if session is None:
        return
    ident = (st.st_dev, st.st_ino)
    if ident in session.inputs:
        same = session.inputs[ident]
        raise InputError(src, None, "an output that is not an input of the same command",
                         f"{str(target)!r} is the input {same!r}", "choose another output name")
    if not session.overwrite:
        raise InputError(src, None, "an output that does not exist yet", f"an existing file {str(target)!r}",
                         "give --overwrite to replace it, or choose another output name")


def check_output(target: str | os.PathLike[str], option: str | None = None, opening: bool = True) -> Path:
    """Check an output path against the rules above and make its folder; returns the path.

    Raises
    ------
    InputError
        The output is an input, not a regular file, exists without ``--overwrite``, is opened twice
        by one command (``opening``: a writer is about to open it), or its folder does not exist
        (outside a session) or cannot be created.
    """
    p = Path(target)
    s = _SESSION.get()
    _check_existing(p, s, option)
    if s is not None and opening:
        here = os.path.abspath(p)
        if any(os.path.abspath(t) == here for _, t in s.pending) or here in s.opened:
            raise InputError(option or str(p), None, "one output per name",
                             f"two outputs of this command named {str(p)!r}", "give each output its own name")
        s.opened.add(here)
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        if s is None:
            raise InputError(str(p), None, "an output path in an existing folder", f"no folder {str(folder)!r}",
                             "create the folder first")
        s.make_parents(folder)
    return p


def prepare_folder(folder: str | os.PathLike[str], option: str = "--out") -> Path:
    """Check (and in a session create, with its parents) an output folder."""
    p = Path(folder)
    if p.exists() and not p.is_dir():
        raise InputError(option, None, "an output folder", f"the file {str(p)!r}", "choose another --out")
    if not p.exists():
        s = _SESSION.get()
        if s is None:
            if not (p.parent if str(p.parent) else Path(".")).is_dir():
                raise InputError(option, None, "an output folder whose parent exists", f"no folder {str(p.parent)!r}")
            p.mkdir()
        else:
            s.make_parents(p)
    return p


def check_out_folder(folder: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> None:
    """Refuse an output folder that is the L0 folder or lies inside it (a rerun would read the outputs as L0).

    Raises
    ------
    InputError
        ``--out`` resolves to ``folder`` or to a folder below it (links followed).
    """
    src, dst = Path(folder).resolve(), Path(out_dir).resolve()
    if dst == src or src in dst.parents:
        where = "the L0 folder itself" if dst == src else f"a folder inside the L0 folder {str(folder)!r}"
        raise InputError("--out", None, "an output folder outside the L0 folder", f"{str(out_dir)!r}, {where}",
                         "its *_l1 outputs would be read as L0 files by the next run: choose a folder beside it")


def building_folder(final: str | os.PathLike[str]) -> Path:
    """A new hidden folder beside ``final`` (``.NAME.<pid>.<random>.part``) in which a whole output folder is
    built, registered as a temporary (removed, with its content, when the run is cut short); its parents are
    created (in a session: removed again when the command fails).  Published by :func:`publish_folder`."""
    import tempfile

    p = Path(final)
    parent = p.parent if str(p.parent) else Path(".")
    s = _SESSION.get()
    if s is not None:
        s.make_parents(parent)
    elif not parent.is_dir():
        raise InputError(str(p), None, "an output folder whose parent exists", f"no folder {str(parent)!r}")
    try:
        tmp = tempfile.mkdtemp(prefix=f".{temp_stem(p.name)}.{os.getpid()}.", suffix=".part", dir=parent)
    except OSError as exc:
        raise InputError(str(p), None, "a writable output folder", f"{exc.strerror or exc}",
                         "choose another --out") from None
    register_temporary(tmp)
    return Path(tmp)


def publish_folder(build: str | os.PathLike[str], final: str | os.PathLike[str]) -> None:
    """Put the folder ``build`` (:func:`building_folder`) in place as ``final``, whole, with SIGINT/SIGTERM held.

    A missing or empty ``final`` is replaced by one rename.  An existing ``final`` (an earlier output, or any
    folder the command may write into) is renamed aside, ``build`` renamed into place, and the entries of the
    old folder that the new one does not have are moved into it (nothing of the user's is lost) before the old
    folder is removed: a reader sees the old folder or the new one, never a half-written one.
    """
    import shutil

    b, f = Path(build), Path(final)
    blocked = _block_signals()
    _PUBLISH["state"] = "publishing"
    try:
        if f.is_dir() and not f.is_symlink() and any(f.iterdir()):
            old = Path(f"{b}.old")
            os.rename(f, old)
            os.rename(b, f)
            for e in old.iterdir():
                if not os.path.lexists(f / e.name):
                    os.rename(e, f / e.name)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(b, f)
        forget_temporary(str(b))
        _fsync_dirs({f.parent if str(f.parent) else Path(".")})
        _PUBLISHED.append(str(f))
    except OSError as exc:
        raise InputError(str(f), None, "room to publish the output folder", f"{exc.strerror or exc}",
                         "free disk space or choose another --out") from None
    finally:
        _PUBLISH["state"] = None
        _unblock_signals(blocked)


def register_temporary(tmp: str | os.PathLike[str]) -> None:
    """Note a temporary output file (removed by the signal handlers if the run is cut short)."""
    _LIVE.add(str(tmp))


def forget_temporary(tmp: str | os.PathLike[str]) -> None:
    """The temporary file was renamed or removed."""
    _LIVE.discard(str(tmp))


def publish(tmp: str | os.PathLike[str], target: str | os.PathLike[str]) -> None:
    """Move a complete temporary file into place: now, or with the session's other outputs.

    The file gets the permission bits of an ordinary new file (0666 less the umask).
    """
    t = Path(target)
    with contextlib.suppress(OSError):
        os.chmod(tmp, _file_mode())
    s = _SESSION.get()
    if s is not None and s.defer:
        s.pending.append((str(tmp), t))
        return
    _check_existing(t, s)
    _rename(str(tmp), t)


def _rename(tmp: str, target: Path) -> None:
    os.replace(tmp, target)
    forget_temporary(tmp)
    _PUBLISHED.append(str(target))


#: The outputs this command has put in place so far (their final paths, in order).
_PUBLISHED: list[str] = []


def published_outputs() -> list[str]:
    """The outputs of the current command that are in place now (published and not removed since)."""
    return [p for p in dict.fromkeys(_PUBLISHED) if os.path.lexists(p)]


def interrupt_note() -> str:
    """What an interrupted command leaves, for its last stderr line: ``"no output was written"`` when none of
    its outputs is in place, else how many are and which (a command that publishes as it goes, or whose
    interrupt came after the outputs were put in place)."""
    done = published_outputs()
    if not done:
        return "no output was written"
    names = ", ".join(done[:3]) + (f" and {len(done) - 3} more" if len(done) > 3 else "")
    return f"{len(done)} complete output(s) had been published before it ({names}); nothing else was written"


#: Interrupts held while a start-up that must not be cut in half runs (:func:`interrupts_deferred`).
_DEFER: dict[str, int | None] = {"depth": 0, "signal": None}
#: Functions run by :func:`remove_live_temporaries` (temporaries of helper processes, see :func:`abort_hook`).
_ABORT_HOOKS: list = []


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Hold a SIGINT/SIGTERM that arrives inside the block until the block ends, then deliver it.

    For start-ups that leave a mess when cut in half (a dask cluster whose processes are half started
    prints tracebacks at exit): the block completes, then the signal is raised again (main thread) and
    the run unwinds normally, closing what was started.  A second signal inside the block ends the
    process at once (the handlers of ``fluxcal.cli._safety``).  Without those handlers (library use)
    signals are not affected.
    """
    _DEFER["depth"] = int(_DEFER["depth"] or 0) + 1
    try:
        yield
    finally:
        _DEFER["depth"] = int(_DEFER["depth"] or 1) - 1
        held = _DEFER["signal"] if _DEFER["depth"] == 0 else None
        if held is not None:
            _DEFER["signal"] = None
            if threading.current_thread() is threading.main_thread():
                signal.raise_signal(int(held))


def defer_interrupt(signum: int) -> str | None:
    """Called by an interrupt handler: ``"deferred"`` (held until :func:`interrupts_deferred` ends),
    ``"again"`` (a second signal while one is held) or None (no deferral active: handle it now)."""
    if not _DEFER["depth"]:
        return None
    if _DEFER["signal"] is None:
        _DEFER["signal"] = signum
        return "deferred"
    return "again"


@contextlib.contextmanager
def abort_hook(fn) -> Iterator[None]:
    """Within the block, :func:`remove_live_temporaries` (an interrupt that cannot unwind) also calls ``fn()``
    (e.g. removing the temporary files of worker processes)."""
    _ABORT_HOOKS.append(fn)
    try:
        yield
    finally:
        with contextlib.suppress(ValueError):
            _ABORT_HOOKS.remove(fn)


def _remove(tmp: str) -> None:
    import shutil

    p = Path(tmp)
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    else:
        with contextlib.suppress(OSError):
            p.unlink()
    forget_temporary(tmp)


def _remove_stale(target: Path) -> None:
    """Remove this process's temporary files of ``target`` (e.g. of a writer cut short)."""
    stem = temp_stem(target.name)
    with contextlib.suppress(OSError):
        for p in target.parent.glob(f".{stem}.*.part*"):
            if str(p) in _LIVE:
                _remove(str(p))


def remove_live_temporaries() -> None:
    """Remove every unpublished temporary file of this process, and run the :func:`abort_hook` functions
    (used on SIGINT/SIGTERM when the run cannot unwind)."""
    for t in list(_LIVE):
        _remove(t)
    for fn in list(_ABORT_HOOKS):
        with contextlib.suppress(Exception):
            fn()


#: Whether the current session is putting its outputs in place ("publishing") or has ("published"):
#: the interrupt handlers of ``fluxcal.cli._safety`` then let the run finish instead of undoing it.
#: (Blocking SIGINT/SIGTERM in the main thread during the renames is not enough: the kernel may hand a
#: process-directed signal to any other thread, and Python runs the handler in the main thread later.)
_PUBLISH: dict[str, str | None] = {"state": None}


def publishing_state() -> str | None:
    """None, "publishing" or "published" (see :data:`_PUBLISH`)."""
    return _PUBLISH["state"]


def block_interrupts_in_this_thread() -> None:
    """Block SIGINT/SIGTERM in the calling (helper) thread, so that the kernel delivers them to the main
    thread, whose handlers unwind the run (called at the start of fluxcal's own worker threads)."""
    if threading.current_thread() is not threading.main_thread():
        _block_signals()


def _fsync_dirs(folders: Iterable[Path]) -> None:
    for d in folders:
        with contextlib.suppress(OSError):
            fd = os.open(d, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)


def _block_signals() -> set[int] | None:
    try:
        return signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    except (AttributeError, OSError, ValueError):
        return None


def _discard_pending_interrupts() -> None:
    """Drop a SIGINT/SIGTERM that arrived while the outputs were being renamed (signals still blocked).

    POSIX discards a pending signal whose action is set to ``SIG_IGN``; the handlers are put back at once.
    Only the main thread may change signal actions: elsewhere nothing is done.
    """
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "sigpending"):
        return
    try:
        pending = signal.sigpending() & {signal.SIGINT, signal.SIGTERM}
    except OSError:
        return
    for sig in pending:
        with contextlib.suppress(ValueError, OSError, TypeError):
            previous = signal.signal(sig, signal.SIG_IGN)
            signal.signal(sig, previous)


def _unblock_signals(old: set[int] | None) -> None:
    if old is not None:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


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


@contextlib.contextmanager
def no_session() -> Iterator[None]:
    """Run a block outside any output session (its writes are published at once)."""
    token = _SESSION.set(None)
    try:
        yield
    finally:
        _SESSION.reset(token)


def generation_date(*inputs: str | os.PathLike[str]) -> str:
    """A ``Generation_date`` that a rerun reproduces: :func:`fluxcal.io.dates.reproducible_date`.

    ``$SOURCE_DATE_EPOCH`` when set (a malformed one is refused), else the newest modification time
    of the input files, as ``YYYY-MM-DDThh:mm:ssZ``; never the clock, so reruns on the same inputs
    write byte-identical files.
    """
    from fluxcal.io.dates import reproducible_date

    return reproducible_date(*inputs)


#: Room kept free beyond a write's own bytes (HDF5 allocates whole chunks and writes metadata on close).
ROOM_MARGIN = 4 * 1024 * 1024


def ensure_room(path: str | os.PathLike[str], nbytes: int) -> None:
    """Raise ``OSError`` (ENOSPC or EFBIG) unless ``nbytes`` more (plus :data:`ROOM_MARGIN`) fit in ``path``.

    For writers whose library cannot fail cleanly on a full disk (h5py/HDF5 may crash the process
    when a write fails): they ask before each write, so a full disk or a file-size limit
    (``ulimit -f``) becomes the usual one-line error and the temporary file is removed.
    """
    import errno
    import resource

    p = Path(path)
    need = 2 * int(nbytes) + ROOM_MARGIN
    try:
        current = p.stat().st_size
    except OSError:
        current = 0
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    if soft != resource.RLIM_INFINITY and current + need > soft:
        raise OSError(errno.EFBIG, os.strerror(errno.EFBIG), str(p))
    try:
        st = os.statvfs(p.parent if str(p.parent) else ".")
    except OSError:
        return
    if st.f_bavail * st.f_frsize < need:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(p))


@contextlib.contextmanager
def collect() -> Iterator[list[tuple[str, Path]]]:
    """Write outputs without publishing them: yields the list that receives ``(temporary, target)`` pairs.

    For work done on behalf of a command in another process (a dask worker of ``apply`` in folder
    mode): the worker writes complete temporary files and hands the pairs back; the command's own
    process publishes all of them together with :func:`adopt` (or removes them when a file failed).
    On an exception inside the block every temporary file is removed. Existing targets were checked
    by the command before the work began, so they may be replaced here.
    """
    pairs: list[tuple[str, Path]] = []
    s = OutputSession(overwrite=True, defer=True)
    token = _SESSION.set(s)
    try:
        yield pairs
    except BaseException:
        s.rollback()
        raise
    finally:
        _SESSION.reset(token)
    pairs.extend(s.pending)
    s.pending.clear()


def adopt(pairs: Iterable[tuple[str, Path]], publish_now: bool = True) -> None:
    """Publish temporary files written elsewhere (see :func:`collect`): with the current session's
    outputs, or at once outside a session; ``publish_now=False`` removes them instead (a failed run)."""
    pairs = [(str(t), Path(p)) for t, p in pairs]
    if not publish_now:
        for t, _ in pairs:
            _remove(t)
        return
    s = _SESSION.get()
    for t, p in pairs:
        register_temporary(t)
        if s is not None and s.defer:
            s.pending.append((t, p))
        else:
            _rename(t, p)
