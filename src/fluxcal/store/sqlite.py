"""The calibration store: versioned calibration sets with validity intervals and provenance, in SQLite.

Schema (``PRAGMA user_version = 1``)::

    calibration_set(id INTEGER PRIMARY KEY AUTOINCREMENT,
                    name TEXT, version INTEGER,              -- UNIQUE(name, version); versions count from 1
                    instrument TEXT,
                    valid_from TEXT NULL, valid_to TEXT NULL, -- ISO 8601 UTC; NULL = open
                    valid_from_ns INTEGER NULL, valid_to_ns INTEGER NULL,
                    method TEXT, software_version TEXT, created TEXT, note TEXT)
    document(set_id INTEGER REFERENCES calibration_set(id) ON DELETE CASCADE,
             kind TEXT CHECK (kind IN ('ground', 'offsets', 'alignment')),
             content TEXT,            -- the contract JSON, byte for byte as imported
             source TEXT, sha256 TEXT,
             PRIMARY KEY (set_id, kind))

A set and its documents are written in one ``BEGIN IMMEDIATE`` transaction, so a crash
during an import leaves either the whole set or nothing; the database runs in WAL mode
so readers (pipeline runs) proceed while a writer imports.  Where validity intervals of
several sets overlap, the most recently imported set wins (the highest id).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fluxcal import __version__
from fluxcal.errors import InputError
from fluxcal.io import write_text
from fluxcal.pipeline.calibration import NEVER, CalibrationSet, calibration_from_dicts, parse_time, read_json
from fluxcal.profile import load_profile

__all__ = ["CalibrationStore", "StoredSet"]

SCHEMA_VERSION = 1
KINDS = ("ground", "offsets", "alignment")
FILE_NAMES = {"ground": "RESULT.json", "offsets": "OFFSETS.json", "alignment": "ALIGNMENT.json"}

_SCHEMA = """
CREATE TABLE IF NOT EXISTS calibration_set (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    name TEXT NOT NULL,
    version INTEGER NOT NULL CHECK (version >= 1),
    instrument TEXT NOT NULL,
    valid_from TEXT, valid_to TEXT,
    valid_from_ns INTEGER, valid_to_ns INTEGER,
    method TEXT NOT NULL,
    software_version TEXT NOT NULL,
    created TEXT NOT NULL,
    note TEXT,
    UNIQUE (name, version),
    CHECK (valid_from_ns IS NULL OR valid_to_ns IS NULL OR valid_to_ns > valid_from_ns)
);
CREATE TABLE IF NOT EXISTS document (
    set_id INTEGER NOT NULL REFERENCES calibration_set(id) ON DELETE CASCADE,
    kind TEXT NOT NULL CHECK (kind IN ('ground', 'offsets', 'alignment')),
    content TEXT NOT NULL,
    source TEXT,
    sha256 TEXT NOT NULL,
    PRIMARY KEY (set_id, kind)
);
CREATE INDEX IF NOT EXISTS set_validity ON calibration_set (instrument, valid_from_ns, valid_to_ns);
"""


@dataclass(frozen=True)
class StoredSet:
    """One calibration set of the store (its row plus the hashes of its documents)."""

    id: int
    name: str
    version: int
    instrument: str
    valid_from: str | None
    valid_to: str | None
    method: str
    software_version: str
    created: str
    note: str | None
    sha256: dict[str, str]
    sources: dict[str, str | None]

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


class CalibrationStore:
    """A calibration store in one SQLite file (created on first use).

    Parameters
    ----------
    path : path-like
        The database file.
    create : bool
        Create the file if missing (otherwise a missing file is an :class:`InputError`).
    """

    def __init__(self, path: str | os.PathLike[str], create: bool = True) -> None:
        self.path = Path(path)
        if not create and not self.path.is_file():
            raise InputError(str(self.path), None, "an existing calibration store", "no such file",
                             "create one with `fluxcal store import`")
        if create and not self.path.parent.is_dir():
            raise InputError(str(self.path), None, "a store path in an existing folder", "no such folder")
        try:
            self._db = sqlite3.connect(str(self.path), timeout=30.0, isolation_level=None)
            self._db.execute("PRAGMA foreign_keys = ON")
            self._db.execute("PRAGMA journal_mode = WAL")
            self._db.execute("PRAGMA synchronous = FULL")
            ver = self._db.execute("PRAGMA user_version").fetchone()[0]
            if ver == 0:
                with self._tx():
                    for stmt in _SCHEMA.split(";"):
                        if stmt.strip():
                            self._db.execute(stmt)
                    self._db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            elif ver != SCHEMA_VERSION:
                raise InputError(str(self.path), "schema", f"store schema version {SCHEMA_VERSION}", str(ver))
        except sqlite3.DatabaseError as exc:
            raise InputError(str(self.path), None, "an SQLite calibration store", f"{exc}") from None

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> CalibrationStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        self._db.execute("BEGIN IMMEDIATE")
        try:
            yield self._db
        except BaseException:
            self._db.execute("ROLLBACK")
            raise
        self._db.execute("COMMIT")

    # ------------------------------------------------------------------ writing
    def import_files(self, ground: str | os.PathLike[str], offsets: str | os.PathLike[str],
                     alignment: str | os.PathLike[str] | None = None, *, name: str | None = None,
                     valid_from: str | None = None, valid_to: str | None = None, method: str | None = None,
                     note: str | None = None, instrument: str | None = None,
                     _hook: Any = None) -> StoredSet:
        """Validate the contract's JSON files and store them as a new version of set ``name``.

        Validity: ``valid_from``/``valid_to`` (ISO 8601) if given, else those of OFFSETS.json,
        else open.  The files are parsed into a :class:`CalibrationSet` first, so a malformed
        file or one of another instrument is refused before anything is written.
        """
        paths = {"ground": ground, "offsets": offsets, "alignment": alignment}
        texts: dict[str, str] = {}
        dicts: dict[str, dict[str, Any]] = {}
        for k, p in paths.items():
            if p is None:
                continue
            dicts[k] = read_json(p)
            texts[k] = Path(p).read_text(encoding="utf-8")
        from fluxcal.pipeline.calibration import _check_instrument

        inst = instrument or dicts["ground"].get("instrument") or "selene-lmag"
        profile = load_profile(inst)
        for k, d in dicts.items():
            _check_instrument(d, str(paths[k]), profile)
        od = dicts["offsets"]
        vf = valid_from if valid_from is not None else od.get("valid_from")
        vt = valid_to if valid_to is not None else od.get("valid_to")
        if od.get("valid_from") is None and od.get("valid_to") is None and valid_from is None and valid_to is None:
            vf = vt = None
        vf_ns = parse_time(vf, "--valid-from", None) if vf is not None else None
        vt_ns = parse_time(vt, "--valid-to", None) if vt is not None else None
        if vf_ns is not None and vt_ns is not None and vt_ns <= vf_ns:
            raise InputError("--valid-to", None, "a time later than --valid-from", f"{vf} .. {vt}")
        calibration_from_dicts(dicts["ground"], od, dicts.get("alignment"), profile,
                               {k: str(v) for k, v in paths.items() if v is not None})
        meth = method or od.get("method") or "ground sensor flips + ground alignment"
        if dicts.get("alignment") is not None:
            meth += " + in-flight SAM-C alignment"
        name = name or f"{profile.name}-calibration"
        created = _dt.datetime.now(_dt.UTC).isoformat(timespec="microseconds").replace("+00:00", "Z")
        with self._tx() as db:
            ver = db.execute("SELECT COALESCE(MAX(version), 0) + 1 FROM calibration_set WHERE name = ?",
                             (name,)).fetchone()[0]
            cur = db.execute(
                "INSERT INTO calibration_set (name, version, instrument, valid_from, valid_to, valid_from_ns, "
                "valid_to_ns, method, software_version, created, note) VALUES (?,?,?,?,?,?,?,?,?,?,?)",
                (name, ver, profile.name, vf, vt, vf_ns, vt_ns, meth, __version__, created, note))
            sid = int(cur.lastrowid)
            if _hook is not None:
                _hook()  # for the crash test: a kill lands inside the transaction
            for k, text in texts.items():
                db.execute("INSERT INTO document (set_id, kind, content, source, sha256) VALUES (?,?,?,?,?)",
                           (sid, k, text, str(Path(paths[k]).resolve()), hashlib.sha256(text.encode()).hexdigest()))
        return self.get(sid)

    # ------------------------------------------------------------------ reading
    def _row(self, row: tuple[Any, ...]) -> StoredSet:
        sid = int(row[0])
        docs = self._db.execute("SELECT kind, sha256, source FROM document WHERE set_id = ?", (sid,)).fetchall()
        return StoredSet(sid, row[1], int(row[2]), row[3], row[4], row[5], row[6], row[7], row[8], row[9],
                         {k: h for k, h, _ in docs}, {k: s for k, _, s in docs})

    _COLS = "id, name, version, instrument, valid_from, valid_to, method, software_version, created, note"

    def list(self, instrument: str | None = None) -> list[StoredSet]:
        """Every set (the history), oldest first."""
        q = f"SELECT {self._COLS} FROM calibration_set"
        args: tuple[Any, ...] = ()
        if instrument:
            q += " WHERE instrument = ?"
            args = (instrument,)
        return [self._row(r) for r in self._db.execute(q + " ORDER BY id", args).fetchall()]

    def get(self, set_id: int) -> StoredSet:
        """One set by id."""
        row = self._db.execute(f"SELECT {self._COLS} FROM calibration_set WHERE id = ?", (int(set_id),)).fetchone()
        if row is None:
            ids = [s.id for s in self.list()]
            raise InputError(str(self.path), f"set {set_id}", f"one of the stored ids {ids}", "no such set")
        return self._row(row)

    def documents(self, set_id: int) -> dict[str, str]:
        """The stored JSON texts of a set, by kind."""
        self.get(set_id)
        return {k: c for k, c in self._db.execute("SELECT kind, content FROM document WHERE set_id = ?",
                                                  (int(set_id),)).fetchall()}

    def export(self, set_id: int, folder: str | os.PathLike[str]) -> dict[str, Path]:
        """Write a set's RESULT.json, OFFSETS.json (and ALIGNMENT.json) into ``folder`` (atomically)."""
        f = Path(folder)
        if not f.is_dir():
            raise InputError(str(f), None, "an existing output folder", "no such folder", "create it first")
        out = {}
        for k, text in self.documents(set_id).items():
            out[k] = f / FILE_NAMES[k]
            write_text(out[k], text)
        return out

    def calibration_set(self, set_id: int) -> CalibrationSet:
        """A stored set as a :class:`CalibrationSet` with the stored validity and provenance."""
        s = self.get(set_id)
        docs = {k: json.loads(v) for k, v in self.documents(set_id).items()}
        row = self._db.execute("SELECT valid_from_ns, valid_to_ns FROM calibration_set WHERE id = ?",
                               (int(set_id),)).fetchone()
        prov = {"label": f"{s.name} v{s.version} (store id {s.id})", "store": str(self.path), "store_id": s.id,
                "method": s.method, "sha256": s.sha256, "created": s.created}
        return calibration_from_dicts(docs["ground"], docs["offsets"], docs.get("alignment"),
                                      load_profile(s.instrument), {k: f"{self.path}#{s.id}/{k}" for k in docs},
                                      NEVER[0] if row[0] is None else int(row[0]),
                                      NEVER[1] if row[1] is None else int(row[1]), prov)

    def select(self, instrument: str, t_from_ns: int | None = None,
               t_to_ns: int | None = None) -> list[CalibrationSet]:
        """The sets of ``instrument`` whose validity overlaps ``[t_from, t_to)``, in increasing
        priority (later imports win on overlaps), for :func:`fluxcal.pipeline.apply_file`."""
        lo = NEVER[0] if t_from_ns is None else int(t_from_ns)
        hi = NEVER[1] if t_to_ns is None else int(t_to_ns)
        rows = self._db.execute(
            "SELECT id FROM calibration_set WHERE instrument = ? AND (valid_to_ns IS NULL OR valid_to_ns > ?) "
            "AND (valid_from_ns IS NULL OR valid_from_ns < ?) ORDER BY id", (instrument, lo, hi)).fetchall()
        if not rows:
            have = sorted({s.instrument for s in self.list()})
            raise InputError(str(self.path), None, f"calibration sets of {instrument!r} for that time",
                             f"none (instruments stored: {have})", "import one with `fluxcal store import`")
        return [self.calibration_set(r[0]) for r in rows]
