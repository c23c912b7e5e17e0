"""Zenoh key expressions of the library service, in one place (docs/library-format.md).

All live under ``demograsp/<namespace>/library/`` (:func:`demograsp.keys.library_all`).
Queries on ``records/<name>`` and ``manifests/<number>`` take an optional selector
parameter ``version=<number>``; ``head`` may be used for the number.
"""

from __future__ import annotations

from demograsp.keys import DEFAULT_NAMESPACE, errors, library_events, prefix

__all__ = ["LibraryKeys", "PROCESS"]

PROCESS = "library"  # name on errors/<process>


class LibraryKeys:
    """Every key of one namespace's library.

    Attributes:
        head: queryable, the head version (number, hash, what changed).
        log: queryable, the version log (``since=<number>`` parameter).
        manifests: queryable ``manifests/<number|head>``: a version's manifest document.
        records: queryable ``records/<name>?version=<number>``: a record document.
        blobs: queryable ``blobs/<sha256>``: any blob (manifest, record document, data).
        add: queryable, the one writer's entry point: a record bundle in, the new version out.
        events: publication, one message per new version.
        errors: publication, a rejected query: what and why.
    """

    def __init__(self, namespace: str = DEFAULT_NAMESPACE):
        base = f"{prefix(namespace)}/library"
        self.namespace = namespace
        self.base = base
        self.all = f"{base}/**"
        self.head = f"{base}/head"
        self.log = f"{base}/log"
        self.manifests = f"{base}/manifests/*"
        self.records = f"{base}/records/*"
        self.blobs = f"{base}/blobs/*"
        self.add = f"{base}/add"
        self.events = library_events(namespace)
        self.errors = errors(PROCESS, namespace)

    def manifest(self, number: int | str = "head") -> str:
        return f"{self.base}/manifests/{number}"

    def record(self, name: str) -> str:
        return f"{self.base}/records/{name}"

    def blob(self, sha256: str) -> str:
        return f"{self.base}/blobs/{sha256}"

    def last_chunk(self, key_expr: str) -> str:
        """The part after the queryable's prefix, e.g. the hash of ``.../blobs/<hash>``."""
        return str(key_expr).rsplit("/", 1)[-1]
