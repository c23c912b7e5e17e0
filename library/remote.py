"""A library reader on another process or machine: fetch by hash, cache, switch atomically.

``RemoteLibrary`` keeps its own content-addressed cache. ``sync()`` asks the service for
the head, fetches only the blobs the cache lacks (manifest root, changed manifest shards,
record documents, data), checks each against its hash, and only then swaps the current
:class:`VersionView`, so a reader never sees a partial version. ``follow()`` syncs on
every ``library/events`` message and, every ``resync_s``, when the service's head differs
from its version (a version committed while the service was down has no event of its own).
Many readers can follow one writer.
"""

from __future__ import annotations

import json
import os
import threading
from dataclasses import dataclass, field
from pathlib import Path

from demograsp.errors import DemoGraspError, FormatError, InputError, NotFoundError
from demograsp.keys import DEFAULT_NAMESPACE
from demograsp.progress import NullProgress
from demograsp.protocol.messages import ErrorReport
from library.blobs import BlobStore
from library.codecs import parse_json
from library.config import RemoteConfig
from library.format import check_version
from library.keys import LibraryKeys
from library.manifest import Manifest, ManifestRoot, VersionInfo
from library.messages import EVENT_TYPE, decode_blob, decode_log, decode_version, encode_bundle
from library.record import Record
from library.record_codec import encode_record, record_blob_hashes
from library.view import VersionView

__all__ = ["RemoteLibrary", "SyncReport", "ServiceError"]

_CURRENT = "current.json"


class ServiceError(DemoGraspError):
    """The library service could not answer: busy, or an internal error on its side (not the caller's input)."""


# Refusals by their machine-readable kind (ErrorReport.kind), never by parsing the text; the
# other kinds (busy, internal) are the service's failure: ServiceError.
_REFUSALS = {"input": InputError, "not_found": NotFoundError, "format": FormatError}


@dataclass
class SyncReport:
    """What one ``sync()`` did."""

    number: int
    hash: str
    switched: bool
    fetched: list[str] = field(default_factory=list)  # blob hashes fetched over zenoh
    fetched_bytes: int = 0


class RemoteLibrary:
    """Reads a library served by ``demograsp library serve``.

    Args:
        session: an open ``zenoh.Session``.
        cache_dir: folder of the local blob cache (reused across runs).
        namespace: key prefix ``demograsp/<namespace>/``.
        timeout_s: how long to wait for each answer (default: ``config.timeout_s``).
        resync_s: while following, how often to ask the service for its head, so a version
            whose event was missed (committed while the service was down, or lost) still comes
            (default: ``config.resync_s``).
        config: the reader's typed config section.
    """

    def __init__(
        self,
        session,
        cache_dir: Path,
        namespace: str = DEFAULT_NAMESPACE,
        timeout_s: float | None = None,
        resync_s: float | None = None,
        config: RemoteConfig = RemoteConfig(),
    ):
        self.session = session
        self.config = config
        self.resync_s = config.resync_s if resync_s is None else resync_s
        self.keys = LibraryKeys(namespace)
        self.cache = BlobStore(Path(cache_dir))
        self.cache.remove_stale_temp_files()
        self.timeout_s = config.timeout_s if timeout_s is None else timeout_s
        self._view: VersionView | None = None
        self._sync_lock = threading.Lock()
        self._changed = threading.Condition()
        self._subscriber = None
        self._wake = threading.Event()
        self._worker: threading.Thread | None = None
        self._closed = threading.Event()
        self.last_error: Exception | None = None
        self._restore()

    # Current version ------------------------------------------------------------------

    def _restore(self) -> None:
        """Reopen the version the cache held last time, if all its blobs are there."""
        path = self.cache.root / _CURRENT
        try:
            doc = json.loads(path.read_text())
            manifest = Manifest.from_bytes(self.cache.get(doc["hash"]), "cached manifest", self.cache.get)
            if self._complete(manifest):
                self._view = VersionView(manifest, self.cache)
        except (OSError, ValueError, KeyError, TypeError, DemoGraspError):
            self._view = None

    def _complete(self, manifest: Manifest) -> bool:
        for rid in manifest.records.values():
            if not self.cache.has(rid):
                return False
            if not all(self.cache.has(h) for h in record_blob_hashes(parse_json(self.cache.get(rid), "record"))):
                return False
        return True

    def view(self) -> VersionView:
        """The current version (switched atomically by ``sync``); NotFoundError before the first sync."""
        view = self._view
        if view is None:
            raise NotFoundError("no library version fetched yet: call sync() (is `demograsp library serve` running?)")
        return view

    @property
    def number(self) -> int:
        return -1 if self._view is None else self._view.number

    def record(self, name: str) -> Record:
        return self.view().record(name)

    # Queries --------------------------------------------------------------------------

    def _get(self, selector: str, payload: bytes | None = None, timeout_s: float | None = None) -> bytes:
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        replies = list(self.session.get(selector, payload=payload, timeout=timeout_s))
        for reply in replies:
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
        for reply in replies:
            try:
                report = ErrorReport.from_bytes(reply.err.payload.to_bytes())
            except FormatError:
                raise FormatError(f"library service answered {selector} with an unreadable error") from None
            refusal = _REFUSALS.get(report.kind)
            if refusal is None:
                raise ServiceError(f"library service failed to answer {selector} ({report.kind}): {report.why}")
            raise refusal(f"library service refused {selector}: {report.why}")
        raise NotFoundError(
            f"no library service answered {selector} within {timeout_s:g} s: is "
            "`demograsp library serve` running with the same --namespace and transport flags?"
        )

    def head(self) -> VersionInfo:
        return decode_version(self._get(self.keys.head))

    def log(self, since: int = 0) -> list[VersionInfo]:
        return decode_log(self._get(f"{self.keys.log}?since={check_version(since, 'since')}"))

    def _fetch(self, hashes: list[str], report: SyncReport, progress) -> None:
        """Fetch the blobs the cache lacks, a batch of queries at a time, checking every hash."""
        missing = [h for h in dict.fromkeys(hashes) if not self.cache.has(h)]
        step = self.config.batch
        for start in range(0, len(missing), step):
            batch = missing[start : start + step]
            pending = [(h, self.session.get(self.keys.blob(h), timeout=self.timeout_s)) for h in batch]
            for digest, handler in pending:
                data = None
                for reply in handler:
                    if reply.ok is not None and data is None:
                        data, _ = decode_blob(reply.ok.payload.to_bytes(), digest)
                if data is None:
                    raise NotFoundError(f"library service did not deliver blob {digest}")
                self.cache.put(data, digest)
                report.fetched.append(digest)
                report.fetched_bytes += len(data)
                progress.update()

    def sync(self, number: int | None = None, progress=None) -> SyncReport:
        """Bring the cache to the head (or version ``number``) and switch to it atomically."""
        progress = progress or NullProgress()
        with self._sync_lock:
            sel = self.keys.manifest("head" if number is None else check_version(number))
            data, fields = decode_blob(self._get(sel))
            # The number comes from the hash-checked manifest, not from the reply's free fields.
            root = ManifestRoot.from_bytes(data, f"manifest from {sel}")
            if number is not None and root.number != number:
                raise FormatError(f"library service answered {sel} with the manifest of version {root.number}")
            current = self._view
            if current is not None and current.hash == fields["sha256"]:
                return SyncReport(current.number, current.hash, False)
            report = SyncReport(root.number, fields["sha256"], True)
            if not self.cache.has(report.hash):
                self.cache.put(data, report.hash)
                report.fetched.append(report.hash)
                report.fetched_bytes += len(data)
            # Shards the cache holds (from earlier versions) are the same blobs: only changed ones come.
            self._fetch(root.shard_hashes(), report, progress)
            manifest = Manifest.from_root(root, self.cache.get, f"manifest from {sel}")
            self._fetch(list(manifest.records.values()), report, progress)
            blob_hashes = []
            for rid in manifest.records.values():
                blob_hashes += record_blob_hashes(parse_json(self.cache.get(rid), f"record {rid[:12]}"))
            self._fetch(blob_hashes, report, progress)
            view = VersionView(manifest, self.cache)
            self._write_current(view)
            with self._changed:
                self._view = view  # the switch: readers see the old version or this one, whole
                self._changed.notify_all()
            return report

    def _write_current(self, view: VersionView) -> None:
        path = self.cache.root / _CURRENT
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps({"number": view.number, "hash": view.hash}))
        os.replace(tmp, path)

    # Following events -----------------------------------------------------------------

    def follow(self) -> None:
        """Sync now, on every ``library/events`` message and when a head check finds it moved (background thread)."""
        if self._subscriber is None:
            self._subscriber = self.session.declare_subscriber(self.keys.events, self._on_event)
            self._worker = threading.Thread(target=self._follow_loop, name="library-follow", daemon=True)
            self._worker.start()
        self._wake.set()

    def _on_event(self, sample) -> None:
        try:
            info = decode_version(sample.payload.to_bytes(), EVENT_TYPE)
        except FormatError as exc:
            self.last_error = exc
            return
        if info.number > self.number:
            self._wake.set()

    def _follow_loop(self) -> None:
        while not self._closed.is_set():
            woken = self._wake.wait(self.resync_s)
            if self._closed.is_set():
                return
            self._wake.clear()
            try:
                if woken or self._head_moved():
                    self.sync()
            except DemoGraspError as exc:  # service away or a bad reply: keep the current version
                self.last_error = exc
            except Exception as exc:  # anything else a peer provokes must not end following either
                self.last_error = exc

    def _head_moved(self) -> bool:
        """Whether the service's head differs from the current version (one small query)."""
        head = decode_version(self._get(self.keys.head, timeout_s=min(self.timeout_s, self.resync_s)))
        return self._view is None or head.hash != self._view.hash

    def wait_for(self, number: int, timeout_s: float = 10.0) -> bool:
        """Block until the current version is at least ``number``; False on timeout."""
        with self._changed:
            return self._changed.wait_for(lambda: self.number >= number, timeout_s)

    # Writing through the service -------------------------------------------------------

    def add(self, record: Record, message: str = "") -> VersionInfo:
        """Send a record to the service's writer; returns the version it made."""
        enc = encode_record(record)
        return decode_version(self._get(self.keys.add, payload=encode_bundle(enc.document_bytes, enc.blobs, message)))

    def close(self) -> None:
        self._closed.set()
        self._wake.set()
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None
        if self._worker is not None:
            self._worker.join(timeout=5)
