"""The object library: a versioned, incremental, crash-safe store of taught objects.

``Library`` is the local store (content-addressed blobs + SQLite catalog);
``RemoteLibrary`` reads one served over zenoh by ``LibraryService``. Records are
``Record`` values (``Geometry``, ``Hand``, ``Grasp``). Format: docs/library-format.md.

Names are imported lazily so ``import library`` (and ``demograsp --help``) stays instant.
"""

from __future__ import annotations

import importlib

__all__ = [
    "Library",
    "VersionView",
    "VersionInfo",
    "Manifest",
    "EntryRow",
    "Record",
    "Geometry",
    "Hand",
    "Grasp",
    "encode_record",
    "decode_record",
    "read_record_dir",
    "write_record_dir",
    "VerifyReport",
    "RemoteLibrary",
    "SyncReport",
    "LibraryService",
    "LibraryKeys",
    "export_record",
    "synthetic_record",
    "FORMAT_VERSION",
]

_WHERE = {
    "Library": "library.store",
    "VersionView": "library.view",
    "VersionInfo": "library.manifest",
    "Manifest": "library.manifest",
    "EntryRow": "library.catalog",
    "Record": "library.record",
    "Geometry": "library.record",
    "Hand": "library.record",
    "Grasp": "library.record",
    "encode_record": "library.record_codec",
    "decode_record": "library.record_codec",
    "read_record_dir": "library.record_codec",
    "write_record_dir": "library.record_codec",
    "VerifyReport": "library.verify",
    "RemoteLibrary": "library.remote",
    "SyncReport": "library.remote",
    "LibraryService": "library.service",
    "LibraryKeys": "library.keys",
    "export_record": "library.export",
    "synthetic_record": "library.synthetic",
    "FORMAT_VERSION": "library.format",
}


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'library' has no attribute {name!r}")
