"""Library messages on zenoh, in the project envelope (demograsp.protocol.codec).

Every message is ``DGM1 | header JSON (schema, type, fields) | raw bytes``: JSON fields
plus, where there is content, the exact stored bytes as a uint8 array so the receiver can
check their sha256. Decoders bound sizes before decoding and raise FormatError.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np

from demograsp.errors import FormatError, InputError
from demograsp.protocol.codec import MAX_MESSAGE_BYTES, decode, encode
from library.format import LIMITS, MAX_VERSION, validate_hash
from library.manifest import VersionInfo

__all__ = [
    "encode_version",
    "decode_version",
    "encode_blob",
    "decode_blob",
    "encode_log",
    "decode_log",
    "encode_bundle",
    "decode_bundle",
    "MAX_BUNDLE_BYTES",
    "VERSION_TYPE",
    "EVENT_TYPE",
    "BLOB_TYPE",
    "LOG_TYPE",
    "BUNDLE_TYPE",
]

VERSION_TYPE = "library_version"  # reply to head/manifests and to add
EVENT_TYPE = "library_event"  # publication on library/events
BLOB_TYPE = "library_blob"  # reply to blobs/<hash>, records/<name>, manifests/<n>
LOG_TYPE = "library_log"
BUNDLE_TYPE = "library_record_bundle"  # request to add: a record document + its blobs
MAX_BUNDLE_BYTES = MAX_MESSAGE_BYTES
_VERSION_FIELDS = {"number", "hash", "parent_hash", "created_unix", "op", "change", "n_records"}


def _bytes(arr: np.ndarray | None, what: str) -> bytes:
    if arr is None or arr.dtype != np.uint8 or arr.ndim != 1:
        raise FormatError(f"{what}: expected a 1-D uint8 array 'data'")
    return arr.tobytes()


def encode_version(info: VersionInfo, msg_type: str = VERSION_TYPE) -> bytes:
    return encode(msg_type, info.to_json())


def _integer(value, what: str, low: int = 0, high: int = 2**63 - 1) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
        raise ValueError(f"{what} must be an integer from {low} to {high}, got {str(value)[:40]!r}")
    return value


def _version_info(f, what: str) -> VersionInfo:
    """A VersionInfo from a peer's fields, every field type-checked (FormatError naming ``what``)."""
    try:
        if not isinstance(f, dict) or not _VERSION_FIELDS <= set(f):  # extra fields: a newer peer's additions
            raise ValueError(f"expected an object with the fields {sorted(_VERSION_FIELDS)}")
        created, op, change = f["created_unix"], f["op"], f["change"]
        if not isinstance(created, (int, float)) or isinstance(created, bool) or not math.isfinite(created):
            raise ValueError("created_unix must be a finite number")
        if not isinstance(op, str) or not isinstance(change, dict):
            raise ValueError("op must be a string and change an object")
        parent = f["parent_hash"]
        return VersionInfo(
            _integer(f["number"], "number", high=MAX_VERSION),
            validate_hash(f["hash"], "version hash"),
            None if parent is None else validate_hash(parent, "parent hash"),
            float(created),
            op,
            change,
            _integer(f["n_records"], "n_records", high=LIMITS.max_records),
        )
    except (ValueError, OverflowError) as exc:
        raise FormatError(f"{what}: malformed version ({exc})") from None
    except InputError as exc:  # a hash check: the peer sent a bad message
        raise FormatError(f"{what}: {exc}") from None


def decode_version(data: bytes, msg_type: str = VERSION_TYPE) -> VersionInfo:
    _, f, _ = decode(data, msg_type, max_bytes=LIMITS.max_json_bytes)
    return _version_info(f, f"{msg_type} message")


def encode_blob(sha256: str, data: bytes, **fields) -> bytes:
    return encode(
        BLOB_TYPE, {"sha256": sha256, "bytes": len(data), **fields}, {"data": np.frombuffer(data, dtype=np.uint8)}
    )


def decode_blob(data: bytes, expect_sha256: str | None = None) -> tuple[bytes, dict]:
    """The blob's bytes (checked against the sha256 in the message and ``expect_sha256``) and fields."""
    _, f, arrays = decode(data, BLOB_TYPE)
    content = _bytes(arrays.get("data"), "blob message")
    digest = hashlib.sha256(content).hexdigest()
    if digest != f.get("sha256") or (expect_sha256 is not None and digest != expect_sha256):
        raise FormatError(f"blob message: content hashes to {digest[:16]}..., not the requested blob")
    return content, f


def encode_log(versions: list[VersionInfo]) -> bytes:
    return encode(LOG_TYPE, {"versions": [v.to_json() for v in versions]})


def decode_log(data: bytes) -> list[VersionInfo]:
    _, f, _ = decode(data, LOG_TYPE)
    versions = f.get("versions")
    if not isinstance(versions, list):
        raise FormatError(f"{LOG_TYPE} message: 'versions' must be a list of versions")
    return [_version_info(v, f"{LOG_TYPE} message, entry {i}") for i, v in enumerate(versions)]


def encode_bundle(document_bytes: bytes, blobs: dict[str, bytes], message: str = "") -> bytes:
    """A record to add: its document and every blob it references, concatenated with an index."""
    index, parts, offset = [], [], 0
    for digest in sorted(blobs):
        index.append([digest, offset, len(blobs[digest])])
        parts.append(blobs[digest])
        offset += len(blobs[digest])
    body = b"".join(parts)
    if len(body) + len(document_bytes) > MAX_BUNDLE_BYTES - 65536:
        raise FormatError(f"record bundle of {len(body)} bytes exceeds the message limit of {MAX_BUNDLE_BYTES} bytes")
    return encode(
        BUNDLE_TYPE,
        {"message": message, "index": index},
        {"document": np.frombuffer(document_bytes, np.uint8), "blobs": np.frombuffer(body, np.uint8)},
    )


def decode_bundle(data: bytes) -> tuple[bytes, dict[str, bytes], str]:
    """(document bytes, blobs by hash, message); every blob is checked against its hash."""
    _, f, arrays = decode(data, BUNDLE_TYPE, max_bytes=MAX_BUNDLE_BYTES)
    document = _bytes(arrays.get("document"), "record bundle document")
    body = _bytes(arrays.get("blobs"), "record bundle blobs")
    index = f.get("index")
    if not isinstance(index, list) or len(index) > 2 * LIMITS.max_grasps + 8:
        raise FormatError("record bundle: 'index' must be a list of [sha256, offset, size]")
    blobs = {}
    for item in index:
        try:
            if not isinstance(item, list) or len(item) != 3:
                raise ValueError("an entry must be [sha256, offset, size]")
            digest = validate_hash(item[0], "bundle blob")
            offset, size = _integer(item[1], "offset"), _integer(item[2], "size")
        except ValueError as exc:
            raise FormatError(f"record bundle: malformed index entry ({exc})") from None
        except InputError as exc:
            raise FormatError(f"record bundle: {exc}") from None
        if offset + size > len(body):
            raise FormatError("record bundle: index entry out of bounds")
        content = body[offset : offset + size]
        if hashlib.sha256(content).hexdigest() != digest:
            raise FormatError(f"record bundle: blob {digest[:16]}... does not match its hash")
        blobs[digest] = content
    return document, blobs, str(f.get("message", ""))[:1000]
