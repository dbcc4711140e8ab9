"""Provenance of a report: when, by which fluxcal, from which files, with which seeds and settings."""

from __future__ import annotations

import os
import platform
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fluxcal import __version__
from fluxcal.io.limits import file_sha256

__all__ = ["InputFile", "Provenance", "make_provenance", "sha256_of"]


def sha256_of(path: str | os.PathLike[str]) -> str:
    """SHA-256 of a file's bytes, hexadecimal (:func:`fluxcal.io.limits.file_sha256`)."""
    return file_sha256(path)


@dataclass(frozen=True)
class InputFile:
    """One input of the report: its role, its path and its SHA-256."""

    role: str
    path: str
    sha256: str
    size_bytes: int


@dataclass(frozen=True)
class Provenance:
    """Where a report's numbers come from.

    Attributes
    ----------
    created_utc : str
        ISO 8601 UTC date of the report, ``YYYY-MM-DDThh:mm:ssZ``: ``$SOURCE_DATE_EPOCH`` when set, else
        the newest modification time of its inputs (:func:`fluxcal.io.dates.reproducible_date`), never
        the clock.
    fluxcal_version : str
        Version of the package that made it.
    python : str
        Python version.
    inputs : tuple of InputFile
        Every file the report read, with its checksum.
    seeds : dict of str to int
        Seeds of every simulation (empty for a report of a user's files).
    settings : dict of str to Any
        Settings of the steps (fit options, thresholds), as used.
    """

    created_utc: str
    fluxcal_version: str
    python: str
    inputs: tuple[InputFile, ...] = ()
    seeds: dict[str, int] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)


def make_provenance(files: Mapping[str, str | os.PathLike[str] | None], seeds: Mapping[str, int] | None = None,
                    settings: Mapping[str, Any] | None = None) -> Provenance:
    """Provenance of a report of ``files`` (``role -> path``; None entries are skipped).

    The paths are kept absolute (resolved); the report writes them relative to its own folder
    (:meth:`fluxcal.report.html.Report.write`).

    Raises
    ------
    InputError
        A malformed ``$SOURCE_DATE_EPOCH``.
    """
    inputs = []
    for role, p in files.items():
        if p is None or not Path(p).is_file():
            continue
        inputs.append(InputFile(role, str(Path(p).resolve()), sha256_of(p), Path(p).stat().st_size))
        data = _data_file(Path(p))
        if data is not None:
            inputs.append(InputFile(f"{role} data", str(data), sha256_of(data), data.stat().st_size))
    from fluxcal.io.dates import reproducible_date

    # never the clock: $SOURCE_DATE_EPOCH, else the newest input's time, so a rerun writes the same report
    created = reproducible_date(*(f.path for f in inputs))
    return Provenance(created, __version__, platform.python_version(), tuple(inputs), dict(seeds or {}),
                      dict(settings or {}))


def _data_file(path: Path) -> Path | None:
    """The data file a campaign TOML names (its ``data`` key, relative to the TOML), if it exists."""
    if path.suffix.lower() != ".toml":
        return None
    import tomllib

    try:
        data = tomllib.loads(path.read_text(encoding="utf-8")).get("data")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None
    if not isinstance(data, str):
        return None
    p = (path.parent / data).resolve()
    return p if p.is_file() else None
