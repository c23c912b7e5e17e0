"""Version manifests: what one library version holds, hashed like a commit.

A manifest is a canonical JSON document naming the version number, the parent version's
hash, the change that made it and every record (name -> record id). Its sha256 is the
version hash; since record ids are hashes of record documents, which name their blobs by
hash, the version hash covers every byte of the version.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

from demograsp.errors import FormatError
from library.codecs import canonical_json, parse_json
from library.format import FORMAT_VERSION, LIMITS, MANIFEST_SCHEMA, check_format_version, validate_hash, validate_name

__all__ = ["VersionInfo", "Manifest", "CHANGE_OPS"]

CHANGE_OPS = ("create", "add", "update", "remove", "rollback")


@dataclass(frozen=True)
class VersionInfo:
    """One version in the log.

    Attributes:
        number: 0 for the empty library, then +1 per change.
        hash: sha256 of the manifest document (the version id).
        parent_hash: hash of version ``number - 1`` (None for version 0).
        created_unix: when the version was committed.
        op: the change: create, add, update, remove or rollback.
        change: details: ``names`` touched, ``message``, ``to_version`` for a rollback.
        n_records: how many records the version holds.
    """

    number: int
    hash: str
    parent_hash: str | None
    created_unix: float
    op: str
    change: dict
    n_records: int

    def to_json(self) -> dict:
        return {"number": self.number, "hash": self.hash, "parent_hash": self.parent_hash,
                "created_unix": self.created_unix, "op": self.op, "change": self.change,
                "n_records": self.n_records}


@dataclass(frozen=True)
class Manifest:
    """The content of one version."""

    number: int
    parent_hash: str | None
    created_unix: float
    change: dict
    records: dict[str, str] = field(default_factory=dict)  # name -> record id

    def to_bytes(self) -> bytes:
        return canonical_json({
            "schema": MANIFEST_SCHEMA,
            "format_version": FORMAT_VERSION,
            "number": self.number,
            "parent": self.parent_hash,
            "created_unix": self.created_unix,
            "change": self.change,
            "records": dict(sorted(self.records.items())),
        })

    def hash(self) -> str:
        return hashlib.sha256(self.to_bytes()).hexdigest()

    def info(self) -> VersionInfo:
        return VersionInfo(self.number, self.hash(), self.parent_hash, self.created_unix,
                           self.change.get("op", "?"), self.change, len(self.records))

    @classmethod
    def from_bytes(cls, data: bytes, what: str = "manifest") -> "Manifest":
        """Parse and validate a manifest document (from disk or from an untrusted peer)."""
        doc = parse_json(data, what)
        if doc.get("schema") != MANIFEST_SCHEMA:
            raise FormatError(f"{what}: schema {doc.get('schema')!r} is not {MANIFEST_SCHEMA!r}")
        check_format_version(doc.get("format_version"), what)
        try:
            number, parent, created = doc["number"], doc["parent"], float(doc["created_unix"])
            change, records = doc["change"], doc["records"]
            if not isinstance(number, int) or number < 0 or not isinstance(change, dict):
                raise ValueError("number must be an integer >= 0 and change an object")
            if parent is not None:
                validate_hash(parent, "parent")
            if not isinstance(records, dict) or len(records) > LIMITS.max_records:
                raise ValueError("records must be an object of at most "
                                 f"{LIMITS.max_records} entries")
            for name, rid in records.items():
                validate_name(name)
                validate_hash(rid, f"record id of {name!r}")
        except (KeyError, TypeError, ValueError) as exc:
            raise FormatError(f"{what}: missing or malformed field ({exc})") from None
        except Exception as exc:  # InputError from a name/hash check: the document is at fault
            raise FormatError(f"{what}: {exc}") from None
        return cls(number, parent, created, change, dict(records))
