"""Where the grasper's library versions come from: a local folder, or a library served over zenoh.

A feed has ``start(session)``, ``latest()`` (the newest version view it holds, or None) and
``close()``. The service asks ``latest()`` on its reload thread and builds a new planner
when the version number moved; nothing here runs on the frame worker's thread.
"""

from __future__ import annotations

import threading
from pathlib import Path

from demograsp import keys

__all__ = ["FolderFeed", "RemoteFeed", "StaticFeed"]


class StaticFeed:
    """No library changes: the planner the service started with is all there is."""

    def start(self, session) -> None:
        pass

    def latest(self):
        return None

    def close(self) -> None:
        pass


class FolderFeed:
    """A library folder on this machine, polled for a new head version every ``poll_s``.

    Args:
        root: the library folder (``demograsp library`` layout).
        poll_s: how often the head is read.
    """

    def __init__(self, root: Path, poll_s: float = 1.0):
        self.root = Path(root)
        self.poll_s = poll_s
        self._library = None
        self._lock = threading.Lock()

    def start(self, session) -> None:
        from library.store import Library

        self._library = Library(self.root, create=False, threadsafe=True)

    def latest(self):
        with self._lock:
            if self._library is None:
                return None
            return self._library.checkout(self._library.head_number())

    def close(self) -> None:
        with self._lock:
            if self._library is not None:
                self._library.close()
                self._library = None


class RemoteFeed:
    """A library served by ``demograsp library serve``: mirrored into ``cache_dir`` and followed
    (``library/events``, plus a head check every ``resync_s``) by :class:`library.RemoteLibrary`.
    """

    def __init__(
        self, cache_dir: Path, namespace: str = keys.DEFAULT_NAMESPACE, timeout_s: float = 10.0, resync_s: float = 2.0
    ):
        self.cache_dir = Path(cache_dir)
        self.namespace = namespace
        self.timeout_s = timeout_s
        self.resync_s = resync_s
        self.poll_s = min(1.0, resync_s)
        self.remote = None

    def start(self, session) -> None:
        from library.remote import RemoteLibrary

        self.remote = RemoteLibrary(session, self.cache_dir, self.namespace, self.timeout_s, self.resync_s)
        self.remote.follow()

    def latest(self):
        if self.remote is None or self.remote.number < 0:
            return None
        return self.remote.view()

    def close(self) -> None:
        if self.remote is not None:
            self.remote.close()
