"""A small, safe, language-neutral envelope: JSON header + raw little-endian arrays.

Layout (all integers little-endian)::

    b"DGM1" | u32 header_len | header (UTF-8 JSON) | array bytes ...

The header is ``{"schema": 1, "type": "...", "fields": {...}, "arrays": [{"name", "dtype",
"shape", "offset", "nbytes"}]}``; offsets are relative to the end of the header. Only a
whitelist of dtypes is accepted, every size is checked against the message length and
the bounds below before anything is decoded, and nothing is ever unpickled.
"""

from __future__ import annotations

import json
import struct

import numpy as np

from demograsp.errors import FormatError

__all__ = ["MAGIC", "SCHEMA_VERSION", "MAX_MESSAGE_BYTES", "MAX_HEADER_BYTES", "encode", "decode"]

MAGIC = b"DGM1"
SCHEMA_VERSION = 1
MAX_MESSAGE_BYTES = 64 * 1024 * 1024  # a 1280x960 RGB-D frame is ~6 MB
MAX_HEADER_BYTES = 1024 * 1024
MAX_ARRAYS = 64
_DTYPES = {"uint8", "uint16", "int32", "int64", "float32", "float64", "bool"}


def encode(msg_type: str, fields: dict, arrays: dict[str, np.ndarray] | None = None) -> bytes:
    """Serialise a message; ``fields`` must be JSON-serialisable."""
    descs, blobs, offset = [], [], 0
    for name, arr in (arrays or {}).items():
        a = np.ascontiguousarray(arr)
        if a.dtype.name not in _DTYPES:
            raise TypeError(f"array {name!r}: dtype {a.dtype} is not allowed on the wire")
        a = a.astype(a.dtype.newbyteorder("<"), copy=False)
        raw = a.tobytes()
        descs.append({"name": name, "dtype": a.dtype.name, "shape": list(a.shape), "offset": offset,
                      "nbytes": len(raw)})
        blobs.append(raw)
        offset += len(raw)
    header = json.dumps({"schema": SCHEMA_VERSION, "type": msg_type, "fields": fields, "arrays": descs},
                        separators=(",", ":")).encode()
    return b"".join([MAGIC, struct.pack("<I", len(header)), header, *blobs])


def decode(data: bytes, expect_type: str | None = None,
           max_bytes: int = MAX_MESSAGE_BYTES) -> tuple[str, dict, dict[str, np.ndarray]]:
    """Parse a message; raises FormatError saying what is wrong with it.

    Returns ``(type, fields, arrays)``. Arrays are read-only views into ``data``.
    """
    data = bytes(data) if not isinstance(data, (bytes, memoryview)) else data
    if len(data) > max_bytes:
        raise FormatError(f"message of {len(data)} bytes exceeds the limit of {max_bytes} bytes")
    if len(data) < 8 or bytes(data[:4]) != MAGIC:
        raise FormatError("not a DemoGrasp message (bad magic; expected b'DGM1' envelope, see docs/protocol.md)")
    (hlen,) = struct.unpack("<I", bytes(data[4:8]))
    if hlen > MAX_HEADER_BYTES or 8 + hlen > len(data):
        raise FormatError(f"message header length {hlen} is out of bounds for a {len(data)}-byte message")
    try:
        header = json.loads(bytes(data[8:8 + hlen]).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(f"message header is not valid JSON: {exc}") from None
    except RecursionError:
        raise FormatError("message header is nested too deeply") from None
    if not isinstance(header, dict):
        raise FormatError("message header must be a JSON object")
    schema = header.get("schema")
    if schema != SCHEMA_VERSION:
        raise FormatError(f"message schema version {schema!r} is not supported (this build speaks {SCHEMA_VERSION})")
    msg_type, fields, descs = header.get("type"), header.get("fields"), header.get("arrays", [])
    if not isinstance(msg_type, str) or not isinstance(fields, dict) or not isinstance(descs, list):
        raise FormatError("message header needs 'type' (string), 'fields' (object) and 'arrays' (list)")
    if expect_type is not None and msg_type != expect_type:
        raise FormatError(f"expected a {expect_type!r} message, got {msg_type!r}")
    if len(descs) > MAX_ARRAYS:
        raise FormatError(f"message has {len(descs)} arrays; at most {MAX_ARRAYS} are allowed")
    body = memoryview(data)[8 + hlen:]
    arrays = {}
    for d in descs:
        try:
            name, dtype, shape = str(d["name"]), str(d["dtype"]), [int(s) for s in d["shape"]]
            offset, nbytes = int(d["offset"]), int(d["nbytes"])
        except (KeyError, TypeError, ValueError):
            raise FormatError(f"malformed array descriptor {d!r}") from None
        if dtype not in _DTYPES:
            raise FormatError(f"array {name!r}: dtype {dtype!r} is not allowed")
        if any(s < 0 for s in shape) or offset < 0 or offset + nbytes > len(body):
            raise FormatError(f"array {name!r}: shape/offset out of bounds")
        dt = np.dtype(dtype).newbyteorder("<")
        if int(np.prod(shape, dtype=np.int64)) * dt.itemsize != nbytes:
            raise FormatError(f"array {name!r}: {nbytes} bytes do not match shape {shape} of {dtype}")
        arrays[name] = np.frombuffer(body[offset:offset + nbytes], dtype=dt).reshape(shape)
    return msg_type, fields, arrays
