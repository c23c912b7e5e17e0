"""Library messages on zenoh, in the project envelope (demograsp.protocol.codec).

Every message is ``DGM1 | header JSON (schema, type, fields) | raw bytes``: JSON fields
plus, where there is content, the exact stored bytes as a uint8 array so the receiver can
check their sha256. Decoders bound sizes before decoding and raise FormatError.
"""

from __future__ import annotations

import hashlib

import numpy as np

from demograsp.errors import FormatError
from demograsp.protocol.codec import MAX_MESSAGE_BYTES, decode, encode
from library.format import LIMITS, validate_hash
from library.manifest import VersionInfo

__all__ = [
    "encode_version", "decode_version", "encode_blob", "decode_blob",
    "encode_log", "decode_log", "encode_bundle", "decode_bundle", "MAX_BUNDLE_BYTES",
    "VERSION_TYPE", "EVENT_TYPE", "BLOB_TYPE", "LOG_TYPE", "BUNDLE_TYPE",
]

VERSION_TYPE = "library_version"  # reply to head/manifests and to add
EVENT_TYPE = "library_event"  # publication on library/events
BLOB_TYPE = "library_blob"  # reply to blobs/<hash>, records/<name>, manifests/<n>
LOG_TYPE = "library_log"
BUNDLE_TYPE = "library_record_bundle"  # request to add: a record document + its blobs
MAX_BUNDLE_BYTES = MAX_MESSAGE_BYTES


def _bytes(arr: np.ndarray | None, what: str) -> bytes:
    if arr is None or arr.dtype != np.uint8 or arr.ndim != 1:
        raise FormatError(f"{what}: expected a 1-D uint8 array 'data'")
    return arr.tobytes()


def encode_version(info: VersionInfo, msg_type: str = VERSION_TYPE) -> bytes:
    return encode(msg_type, info.to_json())


def decode_version(data: bytes, msg_type: str = VERSION_TYPE) -> VersionInfo:
    _, f, _ = decode(data, msg_type, max_bytes=LIMITS.max_json_bytes)
    try:
        info = VersionInfo(int(f["number"]), validate_hash(f["hash"], "version hash"),
                           f["parent_hash"] and validate_hash(f["parent_hash"], "parent hash"),
                           float(f["created_unix"]), str(f["op"]), dict(f["change"]), int(f["n_records"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise FormatError(f"{msg_type} message: missing or malformed field ({exc})") from None
    except Exception as exc:  # an InputError from a hash check: the peer sent a bad message
        raise FormatError(f"{msg_type} message: {exc}") from None
    return info


def encode_blob(sha256: str, data: bytes, **fields) -> bytes:
    return encode(BLOB_TYPE, {"sha256": sha256, "bytes": len(data), **fields},
                  {"data": np.frombuffer(data, dtype=np.uint8)})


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
    return [decode_version(encode_version(VersionInfo(**v)), VERSION_TYPE) for v in f.get("versions", [])]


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
    return encode(BUNDLE_TYPE, {"message": message, "index": index},
                  {"document": np.frombuffer(document_bytes, np.uint8), "blobs": np.frombuffer(body, np.uint8)})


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
            digest, offset, size = validate_hash(item[0], "bundle blob"), int(item[1]), int(item[2])
        except (TypeError, ValueError, IndexError) as exc:
            raise FormatError(f"record bundle: malformed index entry ({exc})") from None
        except Exception as exc:
            raise FormatError(f"record bundle: {exc}") from None
        if offset < 0 or size < 0 or offset + size > len(body):
            raise FormatError("record bundle: index entry out of bounds")
        content = body[offset:offset + size]
        if hashlib.sha256(content).hexdigest() != digest:
            raise FormatError(f"record bundle: blob {digest[:16]}... does not match its hash")
        blobs[digest] = content
    return document, blobs, str(f.get("message", ""))[:1000]
