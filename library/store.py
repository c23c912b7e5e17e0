"""The library: a versioned, crash-safe store of taught objects on local disk.

Lifecycle: ``Library(dir)`` opens (creating an empty library, version 0, if needed, and
recovering from a crashed writer); ``add`` / ``replace`` / ``remove`` / ``rollback`` each
commit one new immutable version; ``checkout(v)`` reads exactly what version ``v`` held.
"""

from __future__ import annotations

import functools
import os
import threading
import time
from collections import OrderedDict
from pathlib import Path

from demograsp.errors import FormatError, InputError, NotFoundError
from library.blobs import BlobStore, _fsync_dir, _pid_alive, parse_pid
from library.catalog import Catalog, EntryRow
from library.codecs import canonical_json, parse_json
from library.format import (
    CATALOG_PATH,
    FORMAT_NAME,
    FORMAT_VERSION,
    LIBRARY_INFO_PATH,
    MAX_VERSION,
    check_format_version,
    check_version,
    validate_name,
)
from library.manifest import Manifest, ManifestRoot, VersionInfo, parse_shard, shard_bytes, shard_of
from library.merge import merge_documents, summary_row
from library.record import Record
from library.record_codec import encode_record, record_blob_hashes
from library.view import VersionView

__all__ = ["Library"]


_INFO_TMP_PREFIX = ".library."  # + <pid>.tmp: library.json being created
_CACHED_VIEWS = 4  # versions whose index stays in memory (the head, and a few a reader asks for)


def _info_tmp_pid(name: str) -> int | None:
    """The pid in a creator's temp file name ``.library.<pid>.tmp``, or None for any other name."""
    if not (name.startswith(_INFO_TMP_PREFIX) and name.endswith(".tmp")):
        return None
    pid = name[len(_INFO_TMP_PREFIX) : -len(".tmp")]
    return parse_pid(pid)


def _is_library_part(name: str) -> bool:
    """Whether a file name may be in a library folder that has no library.json yet.

    A creator killed (or still running, racing this one) between writing its temp
    library.json and linking it leaves ``.library.<pid>.tmp``: the folder is still ours.
    """
    if name in (CATALOG_PATH, CATALOG_PATH + "-wal", CATALOG_PATH + "-shm", "blobs", "tmp"):
        return True
    return _info_tmp_pid(name) is not None


def _remove_dead_info_temps(root: Path) -> None:
    for tmp in root.glob(f"{_INFO_TMP_PREFIX}*.tmp"):
        pid = _info_tmp_pid(tmp.name)
        if pid is not None and pid != os.getpid() and not _pid_alive(pid):
            tmp.unlink(missing_ok=True)


def _locked(method):
    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with self._lock:
            return method(self, *args, **kwargs)

    return wrapper


class Library:
    """A library folder (see docs/library-format.md).

    Args:
        root: the library folder.
        create: create an empty library when ``root`` holds none (else NotFoundError).
        durable: fsync blobs and the catalog (off only for throwaway libraries).
        threadsafe: allow use from several threads of one process (a service).
    """

    def __init__(self, root: Path | str, create: bool = True, durable: bool = True, threadsafe: bool = False):
        self.root = Path(root).expanduser()
        self._lock = threading.RLock()
        self._views: OrderedDict[str, VersionView] = OrderedDict()  # by version hash, see checkout()
        self._open_info(create)
        self.blobs = BlobStore(self.root, durable=durable)
        self.catalog = Catalog(self.root / CATALOG_PATH, durable=durable, check_same_thread=not threadsafe)
        if create or not self.catalog.has_meta():
            # library.json exists, so a catalog without tables is one whose creator was
            # killed before initialising it: finish the job rather than refuse to open.
            self.catalog.initialise()
        self.catalog.check_format()
        if self.catalog.head() is None:
            self._create_version_zero()
        # Recovery: temp files of writers that died mid-blob; orphan blobs are harmless (see gc()).
        self.blobs.remove_stale_temp_files()

    def _open_info(self, create: bool) -> None:
        info = self.root / LIBRARY_INFO_PATH
        if not info.is_file():
            if not create:
                raise NotFoundError(
                    f"no library at {self.root}: add a record first "
                    f"(`demograsp library add RECORD_DIR --library {self.root}`)"
                )
            if self.root.is_dir() and any(not _is_library_part(p.name) for p in self.root.iterdir()):
                raise InputError(f"{self.root} is a non-empty folder that is not a library; choose another --library")
            self.root.mkdir(parents=True, exist_ok=True)
            tmp = self.root / f"{_INFO_TMP_PREFIX}{os.getpid()}.tmp"
            with open(tmp, "wb") as f:
                f.write(
                    canonical_json(
                        {"format": FORMAT_NAME, "format_version": FORMAT_VERSION, "created_unix": time.time()}
                    )
                )
                f.flush()
                os.fsync(f.fileno())  # library.json is never seen empty after a power loss
            try:
                os.link(tmp, info)  # atomic create-if-absent: a racing creator keeps the first file
            except FileExistsError:
                pass
            finally:
                tmp.unlink()
            _fsync_dir(self.root)
        _remove_dead_info_temps(self.root)  # left by a creator killed between writing and linking
        doc = parse_json(info.read_bytes(), str(info))
        if doc.get("format") != FORMAT_NAME:
            raise FormatError(f"{info}: not a demograsp library (format {doc.get('format')!r})")
        check_format_version(doc.get("format_version"), str(info))

    def _create_version_zero(self) -> None:
        with self.catalog.write():
            if self.catalog.head() is None:  # another process may have won the race
                manifest = Manifest(0, None, time.time(), {"op": "create", "names": [], "message": "empty library"})
                self.blobs.put(manifest.to_bytes())
                self.catalog.insert_version(manifest.info(), {})

    def close(self) -> None:
        self.catalog.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # Reading -------------------------------------------------------------------------

    @_locked
    def head(self) -> VersionInfo:
        return self.catalog.head()

    @_locked
    def head_number(self) -> int:
        """The head's number (one cheap query: services poll it)."""
        return self.catalog.head_number()

    @_locked
    def version(self, number: int | None = None) -> VersionInfo:
        if number is None:
            return self.catalog.head()
        number = check_version(number)
        if not 0 <= number <= MAX_VERSION:  # beyond SQLite's integers too: it cannot exist
            raise NotFoundError(
                f"library version {number} does not exist (versions are 0..{self.head_number()}); "
                "see `demograsp library log`"
            )
        return self.catalog.version(number)

    @_locked
    def log(self, since: int = 0) -> list[VersionInfo]:
        return self.catalog.versions(since)

    @_locked
    def list(self, version: int | None = None) -> list[EntryRow]:
        """The records of a version (head by default), with summary figures, sorted by name."""
        return self.catalog.entries(self.version(version).number)

    @_locked
    def checkout(self, version: int | None = None) -> VersionView:
        """A read-only view of exactly what ``version`` held (head by default).

        Views are cached by version hash (a version never changes), so reading the version's
        index (root + shards, O(records)) happens once per version, not once per call: a
        service answering ``records/<name>`` costs one catalog query plus the record. A new
        head has a new hash, so it is read afresh. Views are shared: do not mutate them.
        """
        info = self.version(version)
        view = self._views.get(info.hash)
        if view is None:
            manifest = Manifest.from_bytes(
                self.blobs.get(info.hash), f"manifest of version {info.number}", self.blobs.get
            )
            view = self._views[info.hash] = VersionView(manifest, self.blobs)
            while len(self._views) > _CACHED_VIEWS:
                self._views.popitem(last=False)  # least recently used
        self._views.move_to_end(info.hash)
        return view

    def get(self, name: str, version: int | None = None) -> Record:
        return self.checkout(version).record(name)

    @_locked
    def diff(self, a: int, b: int) -> dict:
        """What changed from version ``a`` to version ``b``: added, removed and changed names."""
        old, new = self.catalog.entry_map(self.version(a).number), self.catalog.entry_map(self.version(b).number)
        changed = sorted(n for n in set(old) & set(new) if old[n] != new[n])
        rows = {r.record_id: r for v in (a, b) for r in self.catalog.entries(v)}
        return {
            "from": a,
            "to": b,
            "added": [{"name": n, "record_id": new[n]} for n in sorted(set(new) - set(old))],
            "removed": [{"name": n, "record_id": old[n]} for n in sorted(set(old) - set(new))],
            "changed": [
                {
                    "name": n,
                    "from_record": old[n],
                    "to_record": new[n],
                    "grasps_from": rows[old[n]].n_grasps,
                    "grasps_to": rows[new[n]].n_grasps,
                }
                for n in changed
            ],
            "unchanged": len([n for n in set(old) & set(new) if old[n] == new[n]]),
        }

    # Writing -------------------------------------------------------------------------

    def add(self, record: Record, message: str = "") -> VersionInfo:
        """Add a taught object; for a known name, add its new grasps to the stored record.

        A new name makes an ``add`` version. A known name makes an ``update`` version whose
        record keeps the stored geometry and appends the grasps not already present (the
        caller gives them in the stored record's object frame). Adding nothing new makes no
        version and returns the head.
        """
        enc = encode_record(record)  # validates; refuses bad records before anything is written
        for digest, data in enc.blobs.items():
            self.blobs.put(data, digest)
        self.blobs.put(enc.document_bytes, enc.record_id)

        def change(records: dict[str, str]):
            old_id = records.get(enc.name)
            if old_id is None:
                doc, data, op, detail = enc.document, enc.document_bytes, "add", {}
            else:
                old = parse_json(self.blobs.get(old_id), f"record {enc.name!r}")
                doc = merge_documents(old, enc.document)
                if doc is None:
                    return None
                data, op = canonical_json(doc), "update"
                detail = {"mode": "merge", "grasps_added": len(doc["grasps"]) - len(old["grasps"])}
            return {enc.name: (doc, data)}, {"op": op, "names": [enc.name], **detail}, set()

        return self._commit(change, message)

    def replace(self, record: Record, message: str = "") -> VersionInfo:
        """Replace a stored record entirely (``update`` version); NotFoundError if unknown."""
        enc = encode_record(record)
        for digest, data in enc.blobs.items():
            self.blobs.put(data, digest)

        def change(records):
            if enc.name not in records:
                raise NotFoundError(f"no object named {enc.name!r} to replace; use add")
            if records[enc.name] == enc.record_id:
                return None
            return (
                {enc.name: (enc.document, enc.document_bytes)},
                {"op": "update", "names": [enc.name], "mode": "replace"},
                set(),
            )

        return self._commit(change, message)

    def remove(self, name: str, message: str = "") -> VersionInfo:
        """Make a version without ``name`` (older versions keep it)."""
        validate_name(name)

        def change(records):
            if name not in records:
                raise NotFoundError(f"no object named {name!r} in the head version; see `demograsp library list`")
            return {}, {"op": "remove", "names": [name]}, {name}

        return self._commit(change, message)

    def rollback(self, number: int, message: str = "") -> VersionInfo:
        """Make a new version holding exactly what version ``number`` held."""
        target = self.version(number)

        def change(records):
            old = self.catalog.entry_map(target.number)
            names = sorted(n for n in set(records) | set(old) if records.get(n) != old.get(n))
            return (
                {n: (None, None) for n in old if records.get(n) != old[n]},
                {"op": "rollback", "names": names, "to_version": target.number, "to_hash": target.hash},
                set(records) - set(old),
            )

        return self._commit(change, message)

    @_locked
    def _commit(self, change, message: str) -> VersionInfo:
        """Compute and commit the next version from the head, under the catalog's write lock."""
        with self.catalog.write():
            head = self.catalog.head()
            records = self.catalog.entry_map(head.number)
            out = change(dict(records))
            if out is None:
                return head
            updates, detail, removed = out
            for name in removed:
                records.pop(name, None)
            for name, (doc, data) in updates.items():
                if doc is None:  # rollback: the record already exists in the catalog
                    records[name] = self.catalog.entry_map(detail["to_version"])[name]
                    continue
                rid = self.blobs.put(data)
                blob_hashes = record_blob_hashes(doc)
                missing = [h for h in blob_hashes if not self.blobs.has(h)]
                if missing:  # cannot happen unless someone deleted blobs mid-write
                    raise FormatError(f"blobs {missing[:3]} of record {name!r} vanished before commit; retry")
                self.catalog.insert_record(summary_row(name, rid, doc, len(data)), blob_hashes)
                records[name] = rid
            if message:
                detail["message"] = message
            shards = self._write_shards(head, records, set(updates) | set(removed))
            manifest = Manifest(head.number + 1, head.hash, time.time(), detail, records, shards)
            self.blobs.put(manifest.to_bytes())
            info = manifest.info()
            self.catalog.insert_version(info, records)
        return info

    def _write_shards(self, head: VersionInfo, records: dict[str, str], touched: set[str]) -> tuple:
        """The new version's shard list: the head's, with only the shards of ``touched`` names rewritten.

        Each touched shard is read from the head's shard blob and patched, so a change costs
        O(records / SHARD_COUNT), not O(records); untouched shards stay the same blobs.
        """
        shards = list(ManifestRoot.from_bytes(self.blobs.get(head.hash), f"manifest of version {head.number}").shards)
        by_shard: dict[int, list[str]] = {}
        for name in touched:
            by_shard.setdefault(shard_of(name), []).append(name)
        for i, names in by_shard.items():
            entries = {} if shards[i] is None else parse_shard(self.blobs.get(shards[i]), i, f"shard {i} of the head")
            for name in names:
                if name in records:
                    entries[name] = records[name]
                else:
                    entries.pop(name, None)
            shards[i] = self.blobs.put(shard_bytes(entries)) if entries else None
        return tuple(shards)

    # Maintenance ---------------------------------------------------------------------

    def verify(self, progress=None):
        """Recompute every hash; returns a :class:`library.verify.VerifyReport`."""
        from library.verify import verify_library

        return verify_library(self, progress)

    @_locked
    def gc(self, grace_s: float = 3600.0) -> tuple[int, int]:
        """Delete blobs no version references (left by killed writers) older than ``grace_s``.

        Holds the write lock, so no writer can be between its last blob check and commit.
        Returns (blobs deleted, bytes freed).
        """
        with self.catalog.write():
            keep = set()
            for v in self.catalog.versions():
                keep.add(v.hash)
                try:
                    keep.update(ManifestRoot.from_bytes(self.blobs.get(v.hash)).shard_hashes())
                except (FormatError, NotFoundError) as exc:
                    # Without this root gc cannot tell which shard blobs it needs: delete nothing.
                    raise FormatError(
                        f"gc refused: the manifest of version {v.number} is unreadable ({exc}); "
                        "run `demograsp library verify`"
                    ) from None
            for rid in self.catalog.all_record_ids():
                keep.add(rid)
                keep.update(self.catalog.record_blobs(rid))
            count = freed = 0
            now = time.time()
            for h in list(self.blobs.hashes()):
                path = self.blobs.path(h)
                if h not in keep and now - path.stat().st_mtime >= grace_s:
                    freed += path.stat().st_size
                    self.blobs.delete(h)
                    count += 1
        return count, freed

    def disk_bytes(self) -> int:
        """Bytes used on disk by blobs and the catalog."""
        files = [self.root / CATALOG_PATH, self.root / (CATALOG_PATH + "-wal")]
        return self.blobs.disk_bytes() + sum(f.stat().st_size for f in files if f.exists())

    def to_json(self) -> dict:
        head = self.head()
        return {"root": str(self.root), "format_version": FORMAT_VERSION, "head": head.to_json()}

    def __repr__(self) -> str:
        return f"Library({str(self.root)!r})"
