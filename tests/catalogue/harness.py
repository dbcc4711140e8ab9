"""The bad-input catalogue: one declarative case per malformed input.

Each ``tests/catalogue/test_*.py`` module defines ``CASES``, a list of
:class:`BadInput`, and runs them with :func:`run_case`.  ``scripts/errors_table.py``
collects every case and writes the summary table of ``docs/errors.md``.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from fluxcal.cli.main import main

__all__ = ["Accepted", "BadInput", "CliRun", "run_case", "run_cli"]


@dataclass(frozen=True)
class BadInput:
    """One malformed input.

    Attributes
    ----------
    id : str
        Short unique name (the pytest id).
    command : str
        The command, e.g. ``"ground fit"``.
    description : str
        What is wrong with the input, for docs/errors.md.
    build : callable
        ``build(tmp_path) -> (argv, outputs)``: writes the input files under ``tmp_path``
        and returns the argument list (without ``fluxcal``) and the output paths that must
        not exist after the failed run.
    expect : tuple of str
        Substrings the one-line message must contain (e.g. the file name and the field).
    env : dict of str to str
        Environment variables set for the run only (e.g. ``SOURCE_DATE_EPOCH``), restored after it.
    """

    id: str
    command: str
    description: str
    build: Callable[[Path], tuple[list[str], list[Path]]]
    expect: tuple[str, ...] = field(default=())
    env: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Accepted:
    """One hostile-looking input that is *valid* and must be accepted with the right numbers.

    Since issue 21 the catalogue also holds the reverse failure: a valid input refused (a leap
    second, an ISO time with an offset) or accepted with wrong values.  Such a case must exit 0,
    write every named output, and ``check`` must verify the *numbers* of the output, not only
    the exit status.

    Attributes
    ----------
    id, command, description : str
        As for :class:`BadInput`.
    build : callable
        ``build(tmp_path) -> (argv, outputs)``: the outputs that must exist after the run.
    check : callable
        ``check(tmp_path, run) -> str``: asserts on the output's values (raises
        ``AssertionError`` when wrong) and returns a one-line summary of what it verified,
        for the documentation table (e.g. ``"8 leap-second epochs kept, increasing"``).
    env : dict of str to str
        As for :class:`BadInput`.
    """

    id: str
    command: str
    description: str
    build: Callable[[Path], tuple[list[str], list[Path]]]
    check: Callable[[Path, CliRun], str]
    env: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class CliRun:
    """The outcome of one in-process CLI run."""

    code: int
    stdout: str
    stderr: str


def run_cli(argv: list[str]) -> CliRun:
    """Run ``fluxcal argv`` in-process and capture its exit status and output."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:  # argparse usage errors
            code = int(exc.code or 0)
    return CliRun(code, out.getvalue(), err.getvalue())


@contextlib.contextmanager
def _environment(env: dict[str, str]) -> Iterator[None]:
    """Set ``env`` for one run and restore every variable as it was (unset ones removed again)."""
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_case(case: BadInput | Accepted, tmp_path: Path) -> str:
    """Run one case and check the contract: exit 2, one line, no traceback, no output, no new file,
    every input unchanged (sha256), done within :data:`LIMIT_S` seconds.  An :class:`Accepted`
    case must instead exit 0, write its outputs, leave no temporary and pass its ``check``.

    Returns the message (or ``"exit 0: "`` and the check's summary), for the documentation table.
    """
    if isinstance(case, Accepted):
        return _run_accepted(case, tmp_path)
    outputs, before, sums, res, seconds = _run_built(case, tmp_path)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.code == 2, f"{case.id}: exit {res.code}, stderr {res.stderr!r}"
    assert len(lines) == 1, f"{case.id}: expected one line on stderr, got {lines!r}"
    assert "Traceback" not in res.stderr
    msg = lines[0]
    for s in case.expect:
        assert s in msg, f"{case.id}: message {msg!r} lacks {s!r}"
    for p in outputs:
        assert not Path(p).exists(), f"{case.id}: output {p} was left behind"
    leftovers = [p for p in set(tmp_path.rglob("*")) - before if p.name.endswith(".part")]
    assert not leftovers, f"{case.id}: temporary files left: {leftovers}"
    new = sorted(set(tmp_path.rglob("*")) - before)
    assert not new, f"{case.id}: the failed run left {new}"
    changed = [p for p, h in sums.items() if _checksums({p}).get(p) != h]
    assert not changed, f"{case.id}: the failed run changed its inputs {changed}"
    assert seconds < LIMIT_S, f"{case.id}: took {seconds:.0f} s"
    return msg


def _run_built(case: BadInput | Accepted, tmp_path: Path
               ) -> tuple[list[Path], set[Path], dict[Path, str], CliRun, float]:
    """Build the case's inputs, snapshot the folder and its checksums, run the command in the case's
    environment; return the outputs, the snapshot, the checksums, the run and its wall time (s)."""
    argv, outputs = case.build(tmp_path)
    before = set(tmp_path.rglob("*"))
    sums = _checksums(before)
    t0 = time.monotonic()
    with _environment(case.env):
        res = run_cli(argv)
    return outputs, before, sums, res, time.monotonic() - t0


def _run_accepted(case: Accepted, tmp_path: Path) -> str:
    outputs, before, sums, res, seconds = _run_built(case, tmp_path)
    assert res.code == 0, f"{case.id}: exit {res.code}, stderr {res.stderr!r}"
    assert "Traceback" not in res.stderr
    for p in outputs:
        assert Path(p).exists(), f"{case.id}: output {p} was not written"
    leftovers = [p for p in set(tmp_path.rglob("*")) - before if p.name.endswith(".part") or ".part." in p.name]
    assert not leftovers, f"{case.id}: temporary files left: {leftovers}"
    changed = [p for p, h in sums.items() if p.exists() and _checksums({p}).get(p) != h and p not in outputs]
    assert not changed, f"{case.id}: the run changed its inputs {changed}"
    assert seconds < LIMIT_S, f"{case.id}: took {seconds:.0f} s"
    summary = case.check(tmp_path, res)
    assert isinstance(summary, str) and summary, f"{case.id}: check returned no summary"
    return f"exit 0: {summary}"


#: Every case must be refused within this many seconds.
LIMIT_S = 60.0


def _checksums(paths: set[Path]) -> dict[Path, str]:
    """sha256 of every regular file among ``paths`` (FIFOs and devices are skipped)."""
    out = {}
    for p in paths:
        if p.is_file() and not p.is_symlink():
            out[p] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out
