"""Version manifests: what one library version holds, hashed like a commit.

A version is a two-level, content-addressed tree (docs/library-format.md). The root
document names the version number, the parent version's hash, the change that made it
and the hashes of ``SHARD_COUNT`` shard documents; a record's name picks its shard by a
hash of the name, and each shard document lists its records (name -> record id). The
root's sha256 is the version hash; since it names its shards by hash, shards name record
ids (hashes of record documents) and record documents name their blobs by hash, the
version hash covers every byte of the version. A change rewrites only the shards whose
names it touches plus the root, so a version costs O(records / SHARD_COUNT + SHARD_COUNT)
bytes instead of O(records); unchanged shards are the same blobs, shared by versions.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass, field

from demograsp.errors import FormatError
from library.codecs import canonical_json, parse_json
from library.format import (
    FORMAT_VERSION,
    LIMITS,
    MANIFEST_SCHEMA,
    SHARD_SCHEMA,
    check_format_version,
    validate_hash,
    validate_name,
)

__all__ = [
    "VersionInfo",
    "Manifest",
    "ManifestRoot",
    "CHANGE_OPS",
    "SHARD_COUNT",
    "shard_of",
    "shard_bytes",
    "parse_shard",
]

CHANGE_OPS = ("create", "add", "update", "remove", "rollback")
SHARD_COUNT = 64  # fixed by the format: root ~4.5 KiB, a shard ~1.2 KiB per 1,000 records


def shard_of(name: str) -> int:
    """The shard of an object name: the first byte of sha256(name), modulo ``SHARD_COUNT``."""
    return hashlib.sha256(name.encode("utf-8")).digest()[0] % SHARD_COUNT


def shard_bytes(records: dict[str, str]) -> bytes:
    """The canonical shard document listing ``records`` (name -> record id), all of one shard."""
    return canonical_json(
        {"schema": SHARD_SCHEMA, "format_version": FORMAT_VERSION, "records": dict(sorted(records.items()))}
    )


def parse_shard(data: bytes, index: int, what: str = "manifest shard") -> dict[str, str]:
    """Parse and validate shard ``index``'s document (from disk or from an untrusted peer)."""
    doc = parse_json(data, what)
    if doc.get("schema") != SHARD_SCHEMA:
        raise FormatError(f"{what}: schema {doc.get('schema')!r} is not {SHARD_SCHEMA!r}")
    check_format_version(doc.get("format_version"), what)
    records = doc.get("records")
    try:
        # Empty shards are omitted from the root (null), so a listed shard is never empty:
        # one content has one tree, hence one version hash.
        if not isinstance(records, dict) or not 0 < len(records) <= LIMITS.max_records:
            raise ValueError(f"records must be an object of 1 to {LIMITS.max_records} entries")
        for name, rid in records.items():
            validate_name(name)
            validate_hash(rid, f"record id of {name!r}")
            if shard_of(name) != index:
                raise ValueError(f"{name!r} belongs to shard {shard_of(name)}, not {index}")
    except ValueError as exc:
        raise FormatError(f"{what}: malformed records ({exc})") from None
    except Exception as exc:  # InputError from a name/hash check: the document is at fault
        raise FormatError(f"{what}: {exc}") from None
    return dict(records)


def shard_map(records: dict[str, str]) -> dict[int, dict[str, str]]:
    """``records`` grouped by shard (non-empty shards only)."""
    shards: dict[int, dict[str, str]] = {}
    for name, rid in records.items():
        shards.setdefault(shard_of(name), {})[name] = rid
    return shards


@dataclass(frozen=True)
class VersionInfo:
    """One version in the log.

    Attributes:
        number: 0 for the empty library, then +1 per change.
        hash: sha256 of the manifest (root) document (the version id).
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
        return {
            "number": self.number,
            "hash": self.hash,
            "parent_hash": self.parent_hash,
            "created_unix": self.created_unix,
            "op": self.op,
            "change": self.change,
            "n_records": self.n_records,
        }


def _root_bytes(number, parent_hash, created_unix, change, n_records, shards) -> bytes:
    return canonical_json(
        {
            "schema": MANIFEST_SCHEMA,
            "format_version": FORMAT_VERSION,
            "number": number,
            "parent": parent_hash,
            "created_unix": created_unix,
            "change": change,
            "n_records": n_records,
            "shards": list(shards),
        }
    )


@dataclass(frozen=True)
class ManifestRoot:
    """The root document of one version alone (what a reader fetches first)."""

    number: int
    parent_hash: str | None
    created_unix: float
    change: dict
    n_records: int
    shards: tuple  # SHARD_COUNT entries: a shard document's hash, or None for an empty shard
    hash: str

    def shard_hashes(self) -> list[str]:
        return [h for h in self.shards if h is not None]

    def info(self) -> VersionInfo:
        return VersionInfo(
            self.number,
            self.hash,
            self.parent_hash,
            self.created_unix,
            self.change.get("op", "?"),
            self.change,
            self.n_records,
        )

    @classmethod
    def from_bytes(cls, data: bytes, what: str = "manifest") -> ManifestRoot:
        """Parse and validate a root document (from disk or from an untrusted peer)."""
        doc = parse_json(data, what)
        if doc.get("schema") != MANIFEST_SCHEMA:
            raise FormatError(f"{what}: schema {doc.get('schema')!r} is not {MANIFEST_SCHEMA!r}")
        check_format_version(doc.get("format_version"), what)
        try:
            number, parent, created = doc["number"], doc["parent"], float(doc["created_unix"])
            change, n_records, shards = doc["change"], doc["n_records"], doc["shards"]
            if not isinstance(number, int) or number < 0 or not isinstance(change, dict):
                raise ValueError("number must be an integer >= 0 and change an object")
            if parent is not None:
                validate_hash(parent, "parent")
            if not isinstance(n_records, int) or not 0 <= n_records <= LIMITS.max_records:
                raise ValueError(f"n_records must be an integer from 0 to {LIMITS.max_records}")
            if not isinstance(shards, list) or len(shards) != SHARD_COUNT:
                raise ValueError(f"shards must be a list of {SHARD_COUNT} shard hashes or nulls")
            for i, h in enumerate(shards):
                if h is not None:
                    validate_hash(h, f"shard {i}")
        except (KeyError, TypeError, ValueError) as exc:
            raise FormatError(f"{what}: missing or malformed field ({exc})") from None
        except Exception as exc:  # InputError from a hash check: the document is at fault
            raise FormatError(f"{what}: {exc}") from None
        return cls(number, parent, created, change, n_records, tuple(shards), hashlib.sha256(data).hexdigest())


@dataclass(frozen=True)
class Manifest:
    """The content of one version: its root fields and every record (read from its shards).

    ``shard_hashes`` (the root's shard list) is computed from ``records`` when not given;
    the store passes it to avoid re-encoding untouched shards.
    """

    number: int
    parent_hash: str | None
    created_unix: float
    change: dict
    records: dict[str, str] = field(default_factory=dict)  # name -> record id
    shard_hashes: tuple | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        if self.shard_hashes is None:
            object.__setattr__(self, "shard_hashes", tuple(h for h, _ in self._all_shards()))

    def _all_shards(self) -> list[tuple[str | None, bytes | None]]:
        grouped = shard_map(self.records)
        out = []
        for i in range(SHARD_COUNT):
            data = shard_bytes(grouped[i]) if i in grouped else None
            out.append((None if data is None else hashlib.sha256(data).hexdigest(), data))
        return out

    def shard_documents(self) -> dict[str, bytes]:
        """Every non-empty shard document of this version, by hash (O(records): for new or small versions)."""
        return {h: data for h, data in self._all_shards() if h is not None}

    def to_bytes(self) -> bytes:
        """The root document, whose sha256 is the version hash."""
        return _root_bytes(
            self.number, self.parent_hash, self.created_unix, self.change, len(self.records), self.shard_hashes
        )

    def hash(self) -> str:
        return hashlib.sha256(self.to_bytes()).hexdigest()

    def info(self) -> VersionInfo:
        return VersionInfo(
            self.number,
            self.hash(),
            self.parent_hash,
            self.created_unix,
            self.change.get("op", "?"),
            self.change,
            len(self.records),
        )

    @classmethod
    def from_root(
        cls, root: ManifestRoot, shard_blob: Callable[[str], bytes], what: str = "manifest", parsed: dict | None = None
    ) -> Manifest:
        """The full manifest of ``root``, reading each shard with ``shard_blob(hash) -> bytes`` (hash-checked).

        ``parsed``: an optional cache {(index, hash): records} shared across calls, so a
        caller reading many versions (verify) parses each shared shard blob once.
        """
        records: dict[str, str] = {}
        for i, h in enumerate(root.shards):
            if h is None:
                continue
            if parsed is None or (i, h) not in parsed:
                entries = parse_shard(shard_blob(h), i, f"{what}, shard {i} ({h[:12]})")
                if parsed is None:
                    records.update(entries)
                    continue
                parsed[(i, h)] = entries
            records.update(parsed[(i, h)])
        if len(records) != root.n_records:
            raise FormatError(f"{what}: its shards list {len(records)} records, the root says {root.n_records}")
        return cls(root.number, root.parent_hash, root.created_unix, root.change, records, root.shards)

    @classmethod
    def from_bytes(
        cls, data: bytes, what: str = "manifest", shard_blob: Callable[[str], bytes] | None = None
    ) -> Manifest:
        """Parse and validate a root document and its shards (read with ``shard_blob``)."""
        root = ManifestRoot.from_bytes(data, what)
        if shard_blob is None and root.shard_hashes():
            raise FormatError(
                f"{what}: lists {len(root.shard_hashes())} shard blobs but no blob store was given to read them"
            )
        return cls.from_root(root, shard_blob or (lambda h: b""), what)
