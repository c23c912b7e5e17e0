"""A read-only view of one library version, the same for the local store and a remote cache."""

from __future__ import annotations

from collections.abc import Iterator

from demograsp.errors import NotFoundError
from library.blobs import BlobStore
from library.codecs import parse_json
from library.format import validate_name
from library.manifest import Manifest, VersionInfo
from library.record import Record
from library.record_codec import decode_record

__all__ = ["VersionView"]


class VersionView:
    """Exactly what one version held: its manifest and access to its records.

    Every blob read is checked against its hash, so a view never returns damaged data.

    Args:
        manifest: the version's manifest.
        blobs: a store holding every blob of the version.
    """

    def __init__(self, manifest: Manifest, blobs: BlobStore):
        self.manifest = manifest
        self.blobs = blobs
        self.info: VersionInfo = manifest.info()

    @property
    def number(self) -> int:
        return self.manifest.number

    @property
    def hash(self) -> str:
        return self.info.hash

    def names(self) -> list[str]:
        return sorted(self.manifest.records)

    def __len__(self) -> int:
        return len(self.manifest.records)

    def __contains__(self, name: str) -> bool:
        return name in self.manifest.records

    def record_id(self, name: str) -> str:
        validate_name(name)
        try:
            return self.manifest.records[name]
        except KeyError:
            known = ", ".join(self.names()[:20]) or "none"
            raise NotFoundError(
                f"no object named {name!r} in library version {self.number} (it holds: {known})"
            ) from None

    def document(self, name: str) -> dict:
        """The record document (record.json content) of ``name``."""
        return parse_json(self.blobs.get(self.record_id(name)), f"record {name!r}")

    def record(self, name: str) -> Record:
        """The full record of ``name``, decoded and hash-checked."""
        rid = self.record_id(name)
        return decode_record(
            self.blobs.get(rid), lambda ref: self.blobs.get(ref["sha256"]), what=f"record {name!r} ({rid[:12]})"
        )

    def records(self) -> Iterator[Record]:
        for name in self.names():
            yield self.record(name)
