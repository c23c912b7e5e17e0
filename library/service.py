"""``demograsp library serve``: the library on zenoh (keys in library/keys.py).

Queryables answer head, log, manifests, records and blobs by version or hash, and accept
records to add (the one writer). Every new version, whoever committed it (this service or
a ``demograsp library add`` beside it), is published on ``library/events``; so is the head
at start and whenever followers appear, for versions committed while no service ran. A malformed
query gets an error reply, is reported on ``errors/library``, and the service keeps running.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from demograsp.errors import DemoGraspError, FormatError, InputError
from demograsp.keys import DEFAULT_NAMESPACE
from demograsp.service import ErrorPolicy
from library.config import LibraryServiceConfig
from library.format import parse_version, validate_hash, validate_name
from library.keys import PROCESS, LibraryKeys
from library.messages import EVENT_TYPE, decode_bundle, encode_blob, encode_log, encode_version
from library.record_codec import decode_record
from library.store import Library

__all__ = ["LibraryService", "serve", "main"]


def _version_param(query) -> int | None:
    """The selector parameter ``version`` as a version number; None for the head (absent or "head")."""
    raw = query.parameters.get("version")
    if raw is None or raw == "head":
        return None
    return parse_version(raw, "selector parameter version=")


class LibraryService:
    """Serves one :class:`Library` on an open zenoh session.

    Args:
        library: the store (opened with ``threadsafe=True``: zenoh calls back on its threads).
        session: an open ``zenoh.Session``.
        namespace: key prefix ``demograsp/<namespace>/``.
        poll_s: how often to look for versions committed by other processes.
    """

    def __init__(self, library: Library, session, namespace: str = DEFAULT_NAMESPACE, poll_s: float = 0.1):
        self.library = library
        self.session = session
        self.keys = LibraryKeys(namespace)
        self.poll_s = poll_s
        self._publish_lock = threading.Lock()
        self._published = library.head().number
        self._events = session.declare_publisher(self.keys.events)
        self._errors = ErrorPolicy(session, PROCESS, namespace)
        # A follower (re)appearing on events (e.g. reconnecting after this service restarted) is
        # told the head, which may have moved while no service was running to announce it.
        self._announce = threading.Event()
        self._matching = self._events.declare_matching_listener(self._on_matching)
        handlers: dict[str, Callable] = {
            self.keys.head: self._head,
            self.keys.log: self._log,
            self.keys.manifests: self._manifest,
            self.keys.records: self._record,
            self.keys.blobs: self._blob,
            self.keys.add: self._add,
        }
        self._queryables = [session.declare_queryable(key, self._wrap(fn)) for key, fn in handlers.items()]

    @property
    def errors_reported(self) -> int:
        return self._errors.rejected

    def _wrap(self, fn):
        def callback(query):
            with query:
                key = str(query.key_expr)

                def handle():
                    if any(c in key for c in "*$"):
                        raise InputError(f"query {key!r}: ask for one concrete key (no wildcards)")
                    query.reply(key, fn(query))

                # the peer's mistake (or a bug): reported with its kind, never fatal
                self._errors.guard(key, handle, query.reply_err)

        return callback

    # Handlers: query -> reply payload -------------------------------------------------

    def _head(self, query) -> bytes:
        return encode_version(self.library.head())

    def _log(self, query) -> bytes:
        raw = query.parameters.get("since")
        return encode_log(self.library.log(0 if raw is None else parse_version(raw, "selector parameter since=")))

    def _manifest(self, query) -> bytes:
        chunk = self.keys.last_chunk(query.key_expr)
        number = None if chunk == "head" else parse_version(chunk, "manifests/<number or head>:")
        info = self.library.version(number)
        return encode_blob(info.hash, self.library.blobs.get(info.hash), number=info.number)

    def _record(self, query) -> bytes:
        name = validate_name(self.keys.last_chunk(query.key_expr))
        view = self.library.checkout(_version_param(query))
        rid = view.record_id(name)
        return encode_blob(rid, self.library.blobs.get(rid), name=name, version=view.number)

    def _blob(self, query) -> bytes:
        digest = validate_hash(self.keys.last_chunk(query.key_expr), "blob key")
        return encode_blob(digest, self.library.blobs.get(digest))

    def _add(self, query) -> bytes:
        if query.payload is None:
            raise InputError("library/add: the query needs a record bundle payload")
        document, blobs, message = decode_bundle(query.payload.to_bytes())

        def fetch(ref: dict) -> bytes:
            try:
                return blobs[ref["sha256"]]
            except (KeyError, TypeError):
                raise FormatError(f"record bundle lacks blob {str(ref.get('sha256'))[:16]}...") from None

        record = decode_record(document, fetch, what="record bundle")
        info = self.library.add(record, message=message)
        self.publish_new_versions()
        return encode_version(info)

    # Events ---------------------------------------------------------------------------

    def publish_new_versions(self) -> int:
        """Publish an event for every version committed since the last one published."""
        with self._publish_lock:
            return self._publish_new_locked()

    def _publish_new_locked(self) -> int:
        count = 0
        for info in self.library.log(self._published + 1):
            self._events.put(encode_version(info, EVENT_TYPE))
            self._published = info.number
            count += 1
        return count

    def announce_head(self) -> None:
        """Publish the head on events (it may repeat one already published: followers skip what they hold).

        Versions committed while no service ran were never announced; a follower that missed
        them learns the head from this, at service start and when followers appear.
        """
        with self._publish_lock:
            if self._publish_new_locked() == 0:
                self._events.put(encode_version(self.library.head(), EVENT_TYPE))

    def _on_matching(self, status) -> None:
        if status.matching:
            self._announce.set()  # published from run(), not from zenoh's callback thread

    def run(self, stop: threading.Event) -> None:
        """Announce the head, then publish new versions (and re-announce to new followers) until ``stop``."""
        self.announce_head()
        while not stop.wait(self.poll_s):
            if self._announce.is_set():
                self._announce.clear()
                self.announce_head()
            elif self.library.head_number() > self._published:
                self.publish_new_versions()

    def close(self) -> None:
        self._matching.undeclare()
        for q in self._queryables:
            q.undeclare()
        self._events.undeclare()
        self._errors.close()


@dataclass
class ServeConfig:
    """Where and how the library is served.

    Attributes:
        namespace: key prefix ``demograsp/<namespace>/``.
        poll_s: how often to look for versions committed by other processes.
    """

    namespace: str = DEFAULT_NAMESPACE
    poll_s: float = LibraryServiceConfig().poll_s


def serve(
    library: Library,
    config: ServeConfig,
    zenoh_config,
    *,
    stop: threading.Event | None = None,
    on_ready: Callable[[str], None] | None = None,
) -> None:
    """Serve an open ``library`` (``threadsafe=True``) on a session of ``zenoh_config`` until ``stop``.

    ``on_ready`` gets one line saying what is served, once the queryables are declared.
    """
    from demograsp.transport import open_session

    stop = stop or threading.Event()
    with open_session(zenoh_config) as session:
        service = LibraryService(library, session, config.namespace, config.poll_s)
        head = library.head()
        if on_ready is not None:
            on_ready(f"library {library.root} serving version {head.number} ({head.hash[:12]}) on {service.keys.all}")
        try:
            service.run(stop)
        finally:
            service.close()


def add_serve_args(parser: argparse.ArgumentParser) -> None:
    from demograsp.cligroup import add_config_flag
    from demograsp.transport import add_transport_args

    add_config_flag(parser)
    add_transport_args(parser)


def run_from_args(args) -> int:
    """Serve with parsed flags (``--library`` + transport flags) until SIGINT/SIGTERM."""
    from demograsp.config import load_config
    from demograsp.transport import zenoh_config_from_args
    from library.config import LibraryConfig

    conf = zenoh_config_from_args(args)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    library = Library(Path(args.library), threadsafe=True)
    try:
        settings = load_config(LibraryConfig, "library", getattr(args, "config", None)).service
        serve(
            library,
            ServeConfig(args.namespace, settings.poll_s),
            conf,
            stop=stop,
            on_ready=lambda s: print(s, flush=True),
        )
    finally:
        library.close()
    return 0


def main() -> int:
    from library.format import default_library_dir

    parser = argparse.ArgumentParser(prog="python -m library.service", description=__doc__.splitlines()[0])
    parser.add_argument("--library", type=Path, default=default_library_dir())
    add_serve_args(parser)
    args = parser.parse_args()
    try:
        return run_from_args(args)
    except DemoGraspError as exc:
        print(f"library serve: error: {exc}", file=sys.stderr)
        return exc.exit_code


if __name__ == "__main__":
    sys.exit(main())
