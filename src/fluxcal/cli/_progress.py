"""Progress bars of the command line: a total and an ETA, on stderr, only where someone watches.

A bar is shown when stderr is a terminal, or when ``--progress`` is given (``--no-progress`` hides it);
the default output of a non-interactive run is unchanged (one JSON line or summary on stdout, the
contract's one-line errors on stderr).  Every bar has a known total (samples, events, files or steps),
from which tqdm shows ``n/total``, the rate and the time left.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable, Iterator, Sequence
from typing import Any, TypeVar

__all__ = ["add_progress_options", "bar", "steps", "track", "wanted"]

T = TypeVar("T")


def add_progress_options(p: argparse.ArgumentParser) -> None:
    """Add ``--progress`` / ``--no-progress`` to a command (default: a bar when stderr is a terminal)."""
    p.add_argument("--progress", dest="progress", action="store_true", default=None,
                   help="show a progress bar with total and ETA on stderr (default: only on a terminal)")
    p.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")


def wanted(args: argparse.Namespace | None) -> bool:
    """Whether to show a bar: ``--progress``/``--no-progress`` if given, else whether stderr is a terminal."""
    choice = getattr(args, "progress", None) if args is not None else None
    if choice is not None:
        return bool(choice)
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def bar(args: argparse.Namespace | None, total: int | None, desc: str, unit: str = "it", scale: bool = False) -> Any:
    """A tqdm bar on stderr with ``total`` (disabled, at no cost, where :func:`wanted` is false)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, unit_scale=scale, file=sys.stderr, disable=not wanted(args),
                dynamic_ncols=True)


def track(args: argparse.Namespace | None, items: Iterable[T], total: int | None, desc: str, unit: str = "it",
          size: Any = None, scale: bool = False) -> Iterator[T]:
    """Yield ``items`` while advancing a bar by ``size(item)`` (default 1) each; the bar closes at the end."""
    with bar(args, total, desc, unit, scale) as b:
        for item in items:
            yield item
            b.update(size(item) if size is not None else 1)


class steps:
    """A bar over named steps: ``with steps(args, ["read", "fit", "write"], "inflight fit") as s: ...; s.next()``.

    ``next()`` marks the current step done and names the following one on the bar.
    """

    def __init__(self, args: argparse.Namespace | None, names: Sequence[str], desc: str) -> None:
        self._names = list(names)
        self._i = 0
        self._bar = bar(args, len(self._names), desc, "step")
        if self._names:
            self._bar.set_postfix_str(self._names[0], refresh=False)

    def next(self) -> None:
        """The current step is done."""
        self._i += 1
        self._bar.update(1)
        if self._i < len(self._names):
            self._bar.set_postfix_str(self._names[self._i])

    def close(self) -> None:
        """Close the bar (also done on leaving a ``with`` block)."""
        self._bar.close()

    def __enter__(self) -> steps:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
