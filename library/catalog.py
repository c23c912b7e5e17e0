"""The SQLite catalog: versions, their entries and record summaries, in WAL mode.

The catalog is the commit point. Blobs are made durable first; a version exists once the
``BEGIN IMMEDIATE`` transaction that inserts its row commits, so a writer killed at any
point leaves either the whole version or none of it. ``BEGIN IMMEDIATE`` takes the write
lock before the head is read, so two writers never compute a version from the same head.
"""

from __future__ import annotations

import json
import sqlite3
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from demograsp.errors import DemoGraspError, FormatError, NotFoundError
from library.format import FORMAT_NAME, FORMAT_VERSION, check_format_version
from library.manifest import VersionInfo

__all__ = ["Catalog", "CatalogBusyError", "EntryRow"]


class CatalogBusyError(DemoGraspError):
    """Another writer held the catalog's write lock for longer than this one would wait."""

    error_kind = "busy"  # for error replies (demograsp.protocol.messages.kind_of): retrying may help


_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS versions (
    number INTEGER PRIMARY KEY,
    hash TEXT NOT NULL UNIQUE,
    parent_hash TEXT,
    created_unix REAL NOT NULL,
    op TEXT NOT NULL,
    change_json TEXT NOT NULL,
    n_records INTEGER NOT NULL
);
CREATE TABLE IF NOT EXISTS records (
    record_id TEXT PRIMARY KEY,
    name TEXT NOT NULL,
    created_unix REAL NOT NULL,
    n_grasps INTEGER NOT NULL,
    n_points INTEGER NOT NULL,
    n_faces INTEGER NOT NULL,
    total_bytes INTEGER NOT NULL,
    blobs_json TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS entries (
    name TEXT NOT NULL,
    record_id TEXT NOT NULL,
    from_version INTEGER NOT NULL,
    to_version INTEGER,
    PRIMARY KEY (name, from_version)
) WITHOUT ROWID;
CREATE INDEX IF NOT EXISTS entries_live ON entries (to_version, name);
CREATE INDEX IF NOT EXISTS entries_from ON entries (from_version);
"""
# An entry holds name -> record_id for versions from_version <= v < to_version (NULL: still
# held by the head), so a change writes rows only for the names it touches, not the whole list.
_IN_VERSION = "e.from_version <= :v AND (e.to_version IS NULL OR e.to_version > :v)"


@dataclass(frozen=True)
class EntryRow:
    """One record of a version, as listed: name, id and summary figures."""

    name: str
    record_id: str
    created_unix: float
    n_grasps: int
    n_points: int
    n_faces: int
    total_bytes: int

    def to_json(self) -> dict:
        return dict(self.__dict__)


def _version(row) -> VersionInfo:
    return VersionInfo(row[0], row[1], row[2], row[3], row[4], json.loads(row[5]), row[6])


_VERSION_COLS = "number, hash, parent_hash, created_unix, op, change_json, n_records"


class Catalog:
    """Connection to ``catalog.sqlite``; one per thread (or guarded by the caller)."""

    def __init__(self, path: Path, durable: bool = True, check_same_thread: bool = True, busy_timeout_s: float = 60.0):
        self.path = Path(path)
        self.busy_timeout_s = busy_timeout_s
        try:
            self.db = sqlite3.connect(
                self.path, timeout=busy_timeout_s, isolation_level=None, check_same_thread=check_same_thread
            )
            self._set_wal()
            self.db.execute(f"PRAGMA synchronous={'FULL' if durable else 'OFF'}")
            self.db.execute(f"PRAGMA busy_timeout={int(busy_timeout_s * 1000)}")
        except sqlite3.DatabaseError as exc:
            raise FormatError(f"{self.path}: not a readable library catalog ({exc})") from None

    def _set_wal(self) -> None:
        """Switch to WAL. Two processes creating one library race for this switch, and
        SQLite may answer "database is locked" at once instead of waiting: retry.
        """
        deadline = time.monotonic() + 60.0
        while True:
            try:
                self.db.execute("PRAGMA journal_mode=WAL")
                return
            except sqlite3.OperationalError as exc:
                if "locked" not in str(exc) and "busy" not in str(exc) or time.monotonic() > deadline:
                    raise
                time.sleep(0.02)

    def close(self) -> None:
        self.db.close()

    def initialise(self) -> bool:
        """Create tables and the format marker if missing; True if this call created them."""
        with self.write():
            for statement in filter(str.strip, _SCHEMA.split(";")):
                self.db.execute(statement)  # not executescript(): it would commit the open transaction
            row = self.db.execute("SELECT value FROM meta WHERE key='format_version'").fetchone()
            if row is None:
                self.db.execute(
                    "INSERT INTO meta VALUES ('format', ?), ('format_version', ?)", (FORMAT_NAME, str(FORMAT_VERSION))
                )
                return True
        return False

    def has_meta(self) -> bool:
        """Whether the catalog has its ``meta`` table (False for a file no creator initialised)."""
        try:
            row = self.db.execute("SELECT 1 FROM sqlite_master WHERE type='table' AND name='meta'").fetchone()
        except sqlite3.DatabaseError as exc:
            raise FormatError(f"{self.path}: not a readable library catalog ({exc})") from None
        return row is not None

    def check_format(self) -> None:
        try:
            row = self.db.execute("SELECT value FROM meta WHERE key='format_version'").fetchone()
        except sqlite3.DatabaseError as exc:
            raise FormatError(f"{self.path}: not a library catalog ({exc})") from None
        if row is None:
            raise FormatError(f"{self.path}: catalog has no format version; not a demograsp library")
        try:
            found = int(row[0])
        except ValueError:
            found = row[0]
        check_format_version(found, str(self.path))

    @contextmanager
    def write(self):
        """A write transaction holding the database's write lock (BEGIN IMMEDIATE)."""
        try:
            self.db.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as exc:
            if exc.sqlite_errorname not in ("SQLITE_BUSY", "SQLITE_LOCKED"):
                raise
            raise CatalogBusyError(
                f"{self.path}: the write lock was held by another writer for more than {self.busy_timeout_s:g} s; retry"
            ) from None
        try:
            yield self.db
        except BaseException:
            self.db.execute("ROLLBACK")
            raise
        else:
            self.db.execute("COMMIT")

    def head(self) -> VersionInfo | None:
        row = self.db.execute(f"SELECT {_VERSION_COLS} FROM versions ORDER BY number DESC LIMIT 1").fetchone()
        return _version(row) if row else None

    def head_number(self) -> int:
        row = self.db.execute("SELECT MAX(number) FROM versions").fetchone()
        return -1 if row[0] is None else int(row[0])

    def version(self, number: int) -> VersionInfo:
        row = self.db.execute(f"SELECT {_VERSION_COLS} FROM versions WHERE number=?", (number,)).fetchone()
        if row is None:
            head = self.head_number()
            raise NotFoundError(
                f"library version {number} does not exist (versions are 0..{head}); see `demograsp library log`"
            )
        return _version(row)

    def version_by_hash(self, hash_: str) -> VersionInfo:
        row = self.db.execute(f"SELECT {_VERSION_COLS} FROM versions WHERE hash=?", (hash_,)).fetchone()
        if row is None:
            raise NotFoundError(f"no library version has hash {hash_}")
        return _version(row)

    def versions(self, since: int = 0) -> list[VersionInfo]:
        rows = self.db.execute(f"SELECT {_VERSION_COLS} FROM versions WHERE number>=? ORDER BY number", (since,))
        return [_version(r) for r in rows]

    def entries(self, number: int) -> list[EntryRow]:
        rows = self.db.execute(
            "SELECT e.name, e.record_id, r.created_unix, r.n_grasps, r.n_points, r.n_faces, r.total_bytes "
            f"FROM entries e JOIN records r ON r.record_id = e.record_id WHERE {_IN_VERSION} ORDER BY e.name",
            {"v": number},
        )
        return [EntryRow(*r) for r in rows]

    def entry_map(self, number: int) -> dict[str, str]:
        return dict(self.db.execute(f"SELECT e.name, e.record_id FROM entries e WHERE {_IN_VERSION}", {"v": number}))

    def record_blobs(self, record_id: str) -> list[str]:
        row = self.db.execute("SELECT blobs_json FROM records WHERE record_id=?", (record_id,)).fetchone()
        return json.loads(row[0]) if row else []

    def all_record_ids(self) -> list[str]:
        return [r[0] for r in self.db.execute("SELECT record_id FROM records ORDER BY record_id")]

    def insert_record(self, row: EntryRow, blob_hashes: list[str]) -> None:
        self.db.execute(
            "INSERT OR IGNORE INTO records VALUES (?,?,?,?,?,?,?,?)",
            (
                row.record_id,
                row.name,
                row.created_unix,
                row.n_grasps,
                row.n_points,
                row.n_faces,
                row.total_bytes,
                json.dumps(blob_hashes),
            ),
        )

    def insert_version(self, info: VersionInfo, records: dict[str, str]) -> None:
        """Insert version ``info`` holding ``records`` (name -> id); call inside ``write()``."""
        parent = self.entry_map(info.number - 1) if info.number > 0 else {}
        self.db.execute(
            f"INSERT INTO versions ({_VERSION_COLS}) VALUES (?,?,?,?,?,?,?)",
            (
                info.number,
                info.hash,
                info.parent_hash,
                info.created_unix,
                info.op,
                json.dumps(info.change, sort_keys=True),
                info.n_records,
            ),
        )
        ended = [n for n, r in parent.items() if records.get(n) != r]
        self.db.executemany(
            "UPDATE entries SET to_version=? WHERE name=? AND to_version IS NULL", [(info.number, n) for n in ended]
        )
        self.db.executemany(
            "INSERT INTO entries VALUES (?,?,?,NULL)",
            [(n, r, info.number) for n, r in sorted(records.items()) if parent.get(n) != r],
        )
