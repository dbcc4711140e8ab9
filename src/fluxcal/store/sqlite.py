"""The calibration store: versioned calibration sets with validity intervals and provenance, in SQLite.

Schema (``PRAGMA user_version = 3``; a version-1 or -2 store is read as it is and upgraded in place,
in one transaction, by its next import)::

    calibration_set(id INTEGER PRIMARY KEY AUTOINCREMENT,
                    name TEXT, version INTEGER,              -- UNIQUE(name, version); versions count from 1
                    instrument TEXT,
                    valid_from TEXT NULL, valid_to TEXT NULL, -- ISO 8601 UTC; NULL = open
                    valid_from_ns INTEGER NULL, valid_to_ns INTEGER NULL,
                    method TEXT, software_version TEXT, created TEXT, note TEXT)
    document(set_id INTEGER REFERENCES calibration_set(id) ON DELETE CASCADE,
             kind TEXT CHECK (kind IN ('ground', 'offsets', 'alignment', 'scalar', 'calibration', 'spin')),
             content TEXT,            -- the contract JSON, byte for byte as imported (calibration:
                                      -- fluxcal's CAL.json; an IMAP calibration CDF is stored converted;
                                      -- spin: SPIN.json of `fluxcal spin fit`)
             source TEXT, sha256 TEXT,
             PRIMARY KEY (set_id, kind))

A set and its documents are written in one ``BEGIN IMMEDIATE`` transaction, so a crash
during an import leaves either the whole set or nothing; the database runs in WAL mode
so readers (pipeline runs) proceed while a writer imports.

A set holds any non-empty subset of the kinds (ground RESULT.json, offsets OFFSETS.json for some
ranges, alignment ALIGNMENT.json, scalar SCALAR.json, or a general calibration of contract
section 7), or a spin calibration (SPIN.json, contract section 8: alone in its set, the set's validity
the span of its intervals, each interval valid over its own span).  Calibrations layer by kind: for
each sample and each kind (offsets: per range) the newest valid set holding it applies
(:mod:`fluxcal.store.layers`; spin sets among themselves, :func:`~fluxcal.store.layers.build_spin_layers`).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import os
import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fluxcal import __version__
from fluxcal.calibration.documents import DOCUMENTS, check_instrument, parse_json_text, parse_time
from fluxcal.calibration.model import NEVER
from fluxcal.calibration.selene import from_documents
from fluxcal.errors import InputError
from fluxcal.io import write_text
from fluxcal.profile import load_profile

__all__ = ["CalibrationStore", "StoredSet"]

SCHEMA_VERSION = 3
#: Store schema versions this code reads (older ones are upgraded by the next import).
READABLE_VERSIONS = (1, 2, 3)
#: Seconds to wait for another process's lock on the store before refusing (exit 2).
LOCK_TIMEOUT_S = 10.0
KINDS = ("ground", "offsets", "alignment", "scalar", "calibration", "spin")
FILE_NAMES = {"ground": "RESULT.json", "offsets": "OFFSETS.json", "alignment": "ALIGNMENT.json",
              "scalar": "SCALAR.json", "calibration": "CAL.json", "spin": "SPIN.json"}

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
    kind TEXT NOT NULL CHECK (kind IN ('ground', 'offsets', 'alignment', 'scalar', 'calibration', 'spin')),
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

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields of the record."""
        return dict(self.__dict__)


def _writable(path: Path) -> bool:
    """Whether this process may write the store file and create its ``-wal``/``-shm`` files beside it."""
    parent = path.parent if str(path.parent) else Path(".")
    return os.access(path, os.W_OK) and os.access(parent, os.W_OK | os.X_OK)


class CalibrationStore:
    """A calibration store in one SQLite file (created on first use).

    Parameters
    ----------
    path : path-like
        The database file.
    create : bool
        Create the file if missing (otherwise a missing file is an :class:`InputError`).

    A store opened only to be read (``create=False``) that this process cannot write (a read-only file,
    folder or mount) is opened read-only and immutable (SQLite's ``mode=ro&immutable=1``: no lock, no
    ``-wal``/``-shm`` file created beside it); :attr:`readonly` says so, and writing to it is refused.
    """

    def __init__(self, path: str | os.PathLike[str], create: bool = True) -> None:
        self.path = Path(path)
        self.readonly = False
        if not create and not self.path.is_file():
            raise InputError(str(self.path), None, "an existing calibration store", "no such file",
                             "create one with `fluxcal store import`")
        if create and not self.path.parent.is_dir():
            raise InputError(str(self.path), None, "a store path in an existing folder", "no such folder")
        from fluxcal.io.limits import check_input_path

        check_input_path(self.path, folder_ok=False)  # a FIFO or a device is no store
        if self.path.is_dir():
            raise InputError(str(self.path), None, "a calibration store file", "a folder")
        sidecars = [Path(f"{self.path}{s}") for s in ("-wal", "-shm", "-journal")]
        had = {p for p in sidecars if p.exists()}
        self._db = None
        try:
            self.readonly = not create and not _writable(self.path)
            if self.readonly:  # a read-only mount or file: nothing may be created beside it, no lock taken
                from urllib.parse import quote

                uri = f"file:{quote(str(self.path.resolve()))}?mode=ro&immutable=1"
                self._db = sqlite3.connect(uri, uri=True, timeout=LOCK_TIMEOUT_S, isolation_level=None)
            else:
                self._db = sqlite3.connect(str(self.path), timeout=LOCK_TIMEOUT_S, isolation_level=None)
            ver = self._db.execute("PRAGMA user_version").fetchone()[0]
            tables = self._db.execute("SELECT count(*) FROM sqlite_master").fetchone()[0]
            if ver == 0 and (tables or not create):  # never add our tables to someone else's database
                raise InputError(str(self.path), None, "a fluxcal calibration store",
                                 f"an SQLite database without the store's schema ({tables} other objects)",
                                 "name the store that `fluxcal store import` created")
            self._db.execute("PRAGMA foreign_keys = ON")
            if not self.readonly:
                self._db.execute("PRAGMA journal_mode = WAL")
                self._db.execute("PRAGMA synchronous = FULL")
            if ver == 0:
                with self._tx():
                    for stmt in _SCHEMA.split(";"):
                        if stmt.strip():
                            self._db.execute(stmt)
                    self._db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            elif ver not in READABLE_VERSIONS:
                raise InputError(str(self.path), "schema", f"store schema version {SCHEMA_VERSION}", str(ver))
            self._version = SCHEMA_VERSION if ver == 0 else int(ver)
        except BaseException as exc:
            if self._db is not None:
                self._db.close()
            for p in sidecars:  # a refused store is left exactly as it was
                if p not in had:
                    p.unlink(missing_ok=True)
            if isinstance(exc, sqlite3.OperationalError) and "locked" in str(exc):
                raise InputError(str(self.path), None, "a store no other process holds locked",
                                 f"{exc} (waited {LOCK_TIMEOUT_S:g} s)",
                                 "retry when the other process is done") from None
            if isinstance(exc, sqlite3.DatabaseError):
                raise InputError(str(self.path), None, "an intact SQLite calibration store", f"{exc}",
                                 "restore it from a backup or an export") from None
            raise

    def close(self) -> None:
        self._db.close()

    def relocate_sources(self, old: str | os.PathLike[str], new: str | os.PathLike[str]) -> int:
        """Rename the folder ``old`` to ``new`` in the documents' recorded source paths (a store built in one
        folder and published under another name, as the demo does); returns how many were changed."""
        a, b = str(old), str(new)
        with self._tx() as db:
            cur = db.execute("UPDATE document SET source = ? || substr(source, ?) WHERE substr(source, 1, ?) = ?",
                             (b, len(a) + 1, len(a), a))
        return int(cur.rowcount)

    def __enter__(self) -> CalibrationStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        if self.readonly:
            raise InputError(str(self.path), None, "a calibration store fluxcal can write",
                             "a read-only file, folder or mount", "copy the store somewhere writable")
        with self._errors():
            self._db.execute("BEGIN IMMEDIATE")
        try:
            yield self._db
        except BaseException:
            with contextlib.suppress(sqlite3.Error):
                self._db.execute("ROLLBACK")
            raise
        with self._errors():
            self._db.execute("COMMIT")

    @contextmanager
    def _errors(self) -> Iterator[None]:
        """Map SQLite failures after opening (a locked or damaged file) to one-line InputErrors."""
        try:
            yield
        except sqlite3.OperationalError as exc:
            if "locked" in str(exc) or "busy" in str(exc):
                raise InputError(str(self.path), None, "a store no other process holds locked",
                                 f"{exc} (waited {LOCK_TIMEOUT_S:g} s)",
                                 "retry when the other process is done") from None
            raise InputError(str(self.path), None, "an intact SQLite calibration store", f"{exc}",
                             "restore it from a backup or an export") from None
        except sqlite3.DatabaseError as exc:
            raise InputError(str(self.path), None, "an intact SQLite calibration store", f"{exc}",
                             "restore it from a backup or an export") from None

    def _q(self, sql: str, args: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
        with self._errors():
            return self._db.execute(sql, args).fetchall()

    def _upgrade(self) -> None:
        """Version 1 or 2 -> 3: the document table accepts the kinds scalar, calibration (2) and spin (3), in one
        transaction."""
        if self._version >= SCHEMA_VERSION:
            return
        with self._tx() as db:
            db.execute("ALTER TABLE document RENAME TO document_v1")
            stmt = _SCHEMA.split("CREATE TABLE IF NOT EXISTS document")[1].split(";")[0]
            db.execute("CREATE TABLE document" + stmt)
            db.execute("INSERT INTO document (set_id, kind, content, source, sha256) "
                       "SELECT set_id, kind, content, source, sha256 FROM document_v1")
            db.execute("DROP TABLE document_v1")
            db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
        self._version = SCHEMA_VERSION

    # ------------------------------------------------------------------ writing
    def import_files(self, ground: str | os.PathLike[str] | None = None, offsets: str | os.PathLike[str] | None = None,
                     alignment: str | os.PathLike[str] | None = None, *, scalar: str | os.PathLike[str] | None = None,
                     calibration: str | os.PathLike[str] | None = None, spin: str | os.PathLike[str] | None = None,
                     name: str | None = None,
                     valid_from: str | None = None, valid_to: str | None = None, method: str | None = None,
                     note: str | None = None, instrument: str | None = None,
                     _hook: Any = None) -> StoredSet:
        """Validate calibration documents and store them as a new version of set ``name``.

        Parameters
        ----------
        ground, offsets, alignment, scalar : path, optional
            RESULT.json, OFFSETS.json (any subset of the ranges), ALIGNMENT.json, SCALAR.json.
        calibration : path, optional
            A general calibration (contract section 7): fluxcal's CAL.json, or IMAP MAG's L1B
            calibration CDF (stored converted to CAL.json).  Not combined with the documents.
        spin : path, optional
            A SPIN.json of ``fluxcal spin fit`` (contract section 8), alone in its set; its instrument is the
            document's (or ``instrument``), not a telemetry profile.
        valid_from, valid_to : str, optional
            ISO 8601 UTC; default those of OFFSETS.json, else those of the general calibration, else (SPIN.json)
            the first interval's start and the last one's end (+1 ns), else open.

        Any non-empty subset is accepted.  Each file is read once (a regular file of bounded size:
        a pipe, an empty file or a file that is not the expected document is refused) and checked
        against the instrument's profile before anything is written.
        """
        from fluxcal.io.limits import read_document

        if spin is not None:
            others = [k for k, v in (("ground", ground), ("offsets", offsets), ("alignment", alignment),
                                     ("scalar", scalar), ("calibration", calibration)) if v is not None]
            if others:
                raise InputError("--spin", None, "a SPIN.json alone in its set", f"also --{' --'.join(others)}",
                                 "import the documents as a set of their own")
            return self._import_spin(spin, name, valid_from, valid_to, method, note, instrument, _hook)
        paths = {k: v for k, v in (("ground", ground), ("offsets", offsets), ("alignment", alignment),
                                   ("scalar", scalar), ("calibration", calibration)) if v is not None}
        if not paths:
            raise InputError("store import", None, "at least one of --ground, --offsets, --alignment, --scalar, "
                             "--calibration, --spin", "none given")
        if "calibration" in paths and len(paths) > 1:
            raise InputError("--calibration", None, "a general calibration alone in its set (it is complete)",
                             f"also --{' --'.join(k for k in paths if k != 'calibration')}",
                             "import the documents as a set of their own")
        texts: dict[str, str] = {}
        docs: dict[str, Any] = {}
        for k, p in paths.items():
            src = str(p)
            if k == "calibration":
                texts[k], docs[k] = _read_calibration(p, instrument)
                continue
            data = read_document(p, f"{FILE_NAMES[k]} document")
            if not data.strip():  # e.g. a shell redirect that produced nothing: never store an empty document
                raise InputError(src, None, f"a {FILE_NAMES[k]} document", "an empty file")
            try:
                text = data.decode("utf-8")
            except UnicodeDecodeError:
                raise InputError(src, None, f"a UTF-8 {FILE_NAMES[k]}", "bytes that are not UTF-8") from None
            docs[k] = DOCUMENTS[k].from_dict(parse_json_text(text, src), src)
            texts[k] = text
        inst = instrument or next((getattr(d, "instrument", None) for d in docs.values()
                                   if getattr(d, "instrument", None)), None)
        if inst is None:
            first = next(iter(paths.values()))
            raise InputError(str(first), "key 'instrument'", "the instrument's profile name", "it is missing",
                             "pass --instrument")
        profile = load_profile(inst)
        for k, d in docs.items():
            check_instrument(d, profile.name, str(paths[k]))
        dicts = {k: d.to_dict() for k, d in docs.items() if k != "calibration"}
        for k in ("ground", "offsets", "alignment", "scalar"):  # the physical bounds of the instrument, by each class
            if k in docs:
                docs[k].check_bounds(profile)
        od = dicts.get("offsets") or {}
        if "offsets" in docs:
            extra = sorted(set(docs["offsets"].ranges) - set(profile.ranges))
            if extra:
                raise InputError(str(paths["offsets"]), f"key 'ranges.{extra[0]}'",
                                 f"a range of {profile.name} ({', '.join(map(str, sorted(profile.ranges)))})",
                                 repr(extra[0]))
        if "scalar" in docs:
            from fluxcal.store.layers import scalar_matrix

            try:
                scalar_matrix(docs["scalar"].parameters)
            except InputError:
                q = docs["scalar"].parameters
                raise InputError(str(paths["scalar"]), "key 'parameters.nonorth_*_deg'",
                                 "non-orthogonality angles with sin²ε_xz + sin²ε_yz < 1",
                                 f"nonorth_xz_deg {q[7]:g}, nonorth_yz_deg {q[8]:g}") from None
        cal_vf = cal_vt = None
        if "calibration" in docs:
            c = docs["calibration"]
            cal_vf = None if c.valid_from_ns == NEVER[0] else _iso_ns(c.valid_from_ns)
            cal_vt = None if c.valid_to_ns == NEVER[1] else _iso_ns(c.valid_to_ns)
        vf = valid_from if valid_from is not None else (od.get("valid_from") or cal_vf)
        vt = valid_to if valid_to is not None else (od.get("valid_to") or cal_vt)
        vf_ns = parse_time(vf, "--valid-from", None) if vf is not None else None
        vt_ns = parse_time(vt, "--valid-to", None) if vt is not None else None
        if vf_ns is not None and vt_ns is not None and vt_ns <= vf_ns:
            raise InputError("--valid-to", None, "a time later than --valid-from", f"{vf} .. {vt}")
        if "ground" in dicts:  # the documents of this set together build a calibration
            offs = od if od.get("ranges") else {"ranges": {str(r): _nominal(profile, r) for r in profile.ranges}}
            from_documents(dicts["ground"], {k: v for k, v in offs.items() if k not in ("valid_from", "valid_to")},
                           dicts.get("alignment"), profile, sources={k: str(v) for k, v in paths.items()})
        if set(docs) >= {"ground", "offsets"}:
            meth = method or od.get("method") or "ground sensor flips + ground alignment"
            if "alignment" in docs:
                meth += " + in-flight SAM-C alignment"
        elif method:
            meth = method
        elif "calibration" in docs:
            what = "IMAP MAG L1B calibration CDF" if Path(paths["calibration"]).suffix.lower() == ".cdf" else "CAL.json"
            meth = f"general calibration ({what})"
        else:
            meth = " + ".join(f"{k}" + (f" ({od['method']})" if k == "offsets" and od.get("method") else "")
                              for k in docs) + " only"
        name = name or f"{profile.name}-calibration"
        return self._insert(name, profile.name, vf, vt, vf_ns, vt_ns, meth, note, texts, paths, _hook)

    def _import_spin(self, path: str | os.PathLike[str], name: str | None, valid_from: str | None,
                     valid_to: str | None, method: str | None, note: str | None, instrument: str | None,
                     _hook: Any) -> StoredSet:
        """Store a SPIN.json (checked by :func:`fluxcal.calibration.spin.calibrations_from_spin`) as a set."""
        from fluxcal.calibration.spin import calibrations_from_spin
        from fluxcal.io.limits import check_input_path, read_document

        src = str(path)
        check_input_path(Path(path), "--spin", folder_ok=False)
        data = read_document(path, "SPIN.json document")
        if not data.strip():
            raise InputError(src, None, "a SPIN.json document", "an empty file")
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            raise InputError(src, None, "a UTF-8 SPIN.json", "bytes that are not UTF-8") from None
        doc = parse_json_text(text, src)
        if not isinstance(doc, dict):
            raise InputError(src, None, "a SPIN.json object", type(doc).__name__)
        cals = calibrations_from_spin(doc, instrument=instrument)
        cals[0].provenance["source"] = src
        inst = cals[0].instrument
        if not inst:
            raise InputError(src, "key 'instrument'", "the instrument's name", "it is empty", "pass --instrument")
        lo = min(c.valid_from_ns for c in cals)
        hi = max(c.valid_to_ns for c in cals)
        vf = valid_from if valid_from is not None else _iso_ns_exact(lo)
        vt = valid_to if valid_to is not None else _iso_ns_exact(hi)
        vf_ns = parse_time(vf, "--valid-from", None)
        vt_ns = parse_time(vt, "--valid-to", None)
        if vt_ns <= vf_ns:
            raise InputError("--valid-to", None, "a time later than --valid-from", f"{vf} .. {vt}")
        meth = method or f"spin calibration (SPIN.json, {len(cals)} interval(s)): {doc.get('method') or 'spin fit'}"
        return self._insert(name or f"{inst}-spin", inst, vf, vt, vf_ns, vt_ns, meth, note, {"spin": text},
                            {"spin": path}, _hook)

    def _insert(self, name: str, instrument: str, vf: str | None, vt: str | None, vf_ns: int | None,
                vt_ns: int | None, meth: str, note: str | None, texts: dict[str, str],
                paths: dict[str, Any], _hook: Any) -> StoredSet:
        """Write one set and its documents in one transaction (a new version of ``name``)."""
        created = _dt.datetime.now(_dt.UTC).isoformat(timespec="microseconds").replace("+00:00", "Z")
        self._upgrade()
        with self._tx() as db:
            ver = db.execute("SELECT COALESCE(MAX(version), 0) + 1 FROM calibration_set WHERE name = ?",
                             (name,)).fetchone()[0]
            cur = db.execute(
                "INSERT INTO calibration_set (name, version, instrument, valid_from, valid_to, valid_from_ns, "
                "valid_to_ns, method, software_version, created, note) VALUES (?,?,?,?,?,?,?,?,?,?,?)",
                (name, ver, instrument, vf, vt, vf_ns, vt_ns, meth, __version__, created, note))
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
        docs = self._q("SELECT kind, sha256, source FROM document WHERE set_id = ?", (sid,))
        order = {k: i for i, k in enumerate(KINDS)}
        docs = sorted(docs, key=lambda d: order.get(d[0], 99))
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
        return [self._row(r) for r in self._q(q + " ORDER BY id", args)]

    def get(self, set_id: int) -> StoredSet:
        """One set by id."""
        rows = self._q(f"SELECT {self._COLS} FROM calibration_set WHERE id = ?", (int(set_id),))
        if not rows:
            ids = [s.id for s in self.list()]
            raise InputError(str(self.path), f"set {set_id}", f"one of the stored ids {ids}", "no such set")
        return self._row(rows[0])

    def documents(self, set_id: int) -> dict[str, str]:
        """The stored JSON texts of a set, by kind (in the order of :data:`KINDS`)."""
        self.get(set_id)
        got = dict(self._q("SELECT kind, content FROM document WHERE set_id = ?", (int(set_id),)))
        return {k: got[k] for k in KINDS if k in got}

    def export(self, set_id: int, folder: str | os.PathLike[str]) -> dict[str, Path]:
        """Write a set's documents (RESULT/OFFSETS/ALIGNMENT/SCALAR.json, CAL.json: those it holds) into ``folder``.

        All or nothing: the files are published together at the end (inside a command-line run
        by its output session; in library use by a session of this call, which replaces
        existing files), and a failure leaves none of them.
        """
        from fluxcal.io import guard

        f = Path(folder)
        if not f.is_dir():
            raise InputError(str(f), None, "an existing output folder", "no such folder", "create it first")
        texts = self.documents(set_id)
        out = {k: f / FILE_NAMES[k] for k in texts}
        if guard.current_session() is not None:
            for k, text in texts.items():
                write_text(out[k], text)
            return out
        with guard.OutputSession(overwrite=True, defer=True):
            for k, text in texts.items():
                write_text(out[k], text)
        return out

    def layer(self, set_id: int) -> Any:
        """A stored set as a :class:`fluxcal.store.layers.Layer` (documents parsed and validated)."""
        from fluxcal.calibration.model import Calibration
        from fluxcal.store.layers import Layer

        s = self.get(set_id)
        docs: dict[str, Any] = {}
        for k, v in self.documents(set_id).items():
            src = f"{self.path}#{s.id}/{k}"
            d = parse_json_text(v, src)
            if k == "calibration":
                docs[k] = Calibration.from_dict(d, src)
            elif k == "spin":
                from fluxcal.calibration.spin import calibrations_from_spin

                docs[k] = calibrations_from_spin(d, version=str(s.version), instrument=s.instrument)
                for c in docs[k]:
                    c.provenance.update(source=src, label=f"{s.name} v{s.version} (store id {s.id})")
            else:
                docs[k] = DOCUMENTS[k].from_dict(d, src).to_dict()
        if not docs:
            raise InputError(f"{self.path}#{s.id}", None, "a set with at least one document", "none")
        row = self._q("SELECT valid_from_ns, valid_to_ns FROM calibration_set WHERE id = ?", (int(set_id),))[0]
        return Layer(s.id, f"{s.name} v{s.version}", NEVER[0] if row[0] is None else int(row[0]),
                     NEVER[1] if row[1] is None else int(row[1]), docs)

    def calibration_set(self, set_id: int) -> Any:
        """A stored set alone, as the pipeline applies it.

        A set with ground and offsets (no scalar calibration): a :class:`~fluxcal.calibration.model.Calibration`
        with the stored validity and provenance (as before layering existed).  Any other set: its layering
        alone (:func:`fluxcal.store.layers.build_layers`), which must give one segment (a set
        without a ground or general calibration is refused).
        """
        s = self.get(set_id)
        lay = self.layer(set_id)
        docs = lay.docs
        if {"ground", "offsets"} <= set(docs) and "scalar" not in docs:
            prov = {"label": f"{s.name} v{s.version} (store id {s.id})", "store": str(self.path), "store_id": s.id,
                    "method": s.method, "sha256": s.sha256, "created": s.created}
            return from_documents(docs["ground"], docs["offsets"], docs.get("alignment"), load_profile(s.instrument),
                                  "events", lay.valid_from_ns, lay.valid_to_ns, prov,
                                  {k: f"{self.path}#{s.id}/{k}" for k in docs})
        from fluxcal.store.layers import build_layers

        return build_layers([lay], load_profile(s.instrument), store=str(self.path)).calibrations[0]

    def layers(self, instrument: str, t_from_ns: int | None = None, t_to_ns: int | None = None,
               alignment_source: str = "events", spin: bool | None = None) -> Any:
        """The sets of ``instrument`` valid in ``[t_from, t_to)`` layered by kind.

        ``spin``: True takes the sets holding a SPIN.json only (for spinner data), False the others only
        (telemetry), None (default) the spin sets when every candidate set is one, else the others.

        Returns
        -------
        fluxcal.store.layers.Layering
            Its ``calibrations`` (one per time segment) go to :func:`fluxcal.pipeline.apply_file`;
            its ``warnings`` and :meth:`~fluxcal.store.layers.Layering.attributes` say which set
            supplied what.
        """
        from fluxcal.store.layers import build_layers

        lo = NEVER[0] if t_from_ns is None else int(t_from_ns)
        hi = NEVER[1] if t_to_ns is None else int(t_to_ns)
        rows = self._q(
            "SELECT id FROM calibration_set WHERE instrument = ? AND (valid_to_ns IS NULL OR valid_to_ns > ?) "
            "AND (valid_from_ns IS NULL OR valid_from_ns < ?) ORDER BY id", (instrument, lo, hi))
        if not rows:
            have = sorted({s.instrument for s in self.list()})
            raise InputError(str(self.path), None, f"calibration sets of {instrument!r} for that time",
                             f"none (instruments stored: {have})", "import one with `fluxcal store import`")
        lays = [self.layer(r[0]) for r in rows]
        spins = [L for L in lays if "spin" in L.docs]
        if spin is None:
            spin = len(spins) == len(lays)
        lays = spins if spin else [L for L in lays if "spin" not in L.docs]
        if not lays:
            what = "spin calibrations (SPIN.json)" if spin else "telemetry calibration sets"
            raise InputError(str(self.path), None, f"{what} of {instrument!r} for that time",
                             "none (only " + ("telemetry sets" if spin else "spin sets") + ")",
                             "import one with `fluxcal store import" + (" --spin SPIN.json`" if spin else "`"))
        if spin:
            from fluxcal.store.layers import build_spin_layers

            lay = build_spin_layers(lays, store=str(self.path))
        else:
            lay = build_layers(lays, load_profile(instrument), alignment_source, store=str(self.path))
        att = lay.attributes(str(self.path))
        for c in lay.calibrations:  # the L1 writer takes its global attributes from here
            c.provenance["l1_attributes"] = att
        return lay

    def select(self, instrument: str, t_from_ns: int | None = None,
               t_to_ns: int | None = None) -> list[Any]:
        """The layered calibrations of ``instrument`` valid in ``[t_from, t_to)``: one per time segment
        (see :meth:`layers`), for :func:`fluxcal.pipeline.apply_file`."""
        return self.layers(instrument, t_from_ns, t_to_ns).calibrations


def _nominal(profile: Any, r: int) -> dict[str, Any]:
    from fluxcal.store.layers import _nominal_offsets

    return _nominal_offsets(profile, r)


def _iso_ns(ns: int) -> str:
    from fluxcal.store.layers import format_time

    return format_time(ns)


def _iso_ns_exact(ns: int) -> str:
    """ISO 8601 UTC of int64 ns to the nanosecond (a SPIN.json interval's bounds)."""
    return str(np.datetime_as_string(np.datetime64(int(ns), "ns"), unit="ns")) + "Z"


def _read_calibration(path: str | os.PathLike[str], instrument: str | None) -> tuple[str, Any]:
    """(CAL.json text, Calibration) of a general calibration file: IMAP's calibration CDF or CAL.json."""
    from fluxcal.calibration.imap import is_imap_calibration_cdf
    from fluxcal.calibration.model import Calibration
    from fluxcal.io.limits import check_input_path, read_document

    p = Path(path)
    check_input_path(p, "--calibration", folder_ok=False)
    if p.is_file() and is_imap_calibration_cdf(p):
        cal = Calibration.from_imap_cdf(p, instrument or "imap-mag")
        return cal.to_json(), cal
    data = read_document(p, "calibration file (CAL.json or IMAP calibration CDF)")
    if not data.strip():
        raise InputError(str(p), None, "a calibration file (CAL.json or IMAP calibration CDF)", "an empty file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(str(p), None, "fluxcal's CAL.json (UTF-8 JSON) or IMAP's calibration CDF",
                         "bytes that are neither") from None
    cal = Calibration.from_dict(parse_json_text(text, str(p)), str(p))
    return text, cal
