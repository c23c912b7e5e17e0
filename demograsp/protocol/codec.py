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
import math
import struct

import numpy as np

from demograsp.errors import FormatError

__all__ = [
    "MAGIC",
    "SCHEMA_VERSION",
    "MAX_MESSAGE_BYTES",
    "MAX_HEADER_BYTES",
    "MAX_ARRAYS",
    "MAX_NDIM",
    "encode",
    "decode",
]

MAGIC = b"DGM1"
SCHEMA_VERSION = 1
MAX_MESSAGE_BYTES = 64 * 1024 * 1024  # a 1280x960 RGB-D frame is ~6 MB
MAX_HEADER_BYTES = 1024 * 1024
MAX_ARRAYS = 64
MAX_NDIM = 32  # numpy's own limit is 64
_INT_MIN, _INT_MAX = -(2**63), 2**63 - 1  # integers in a header: signed 64-bit, as any JSON peer can hold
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
        descs.append(
            {"name": name, "dtype": a.dtype.name, "shape": list(a.shape), "offset": offset, "nbytes": len(raw)}
        )
        blobs.append(raw)
        offset += len(raw)
    header = json.dumps(
        {"schema": SCHEMA_VERSION, "type": msg_type, "fields": fields, "arrays": descs}, separators=(",", ":")
    ).encode()
    return b"".join([MAGIC, struct.pack("<I", len(header)), header, *blobs])


class _IntRangeError(ValueError):
    """An integer in a header that does not fit in 64 bits."""


def _parse_int(text: str) -> int:
    """JSON integers must fit in 64 bits: bounded before conversion (no int-str limit, no bignum work)."""
    if len(text.lstrip("-")) > 19 or not _INT_MIN <= int(text) <= _INT_MAX:
        raise _IntRangeError(f"integer out of range (more than 64 bits): {text[:24]}...")
    return int(text)


def _parse_header(raw: bytes) -> dict:
    try:
        header = json.loads(raw.decode("utf-8"), parse_int=_parse_int)
    except _IntRangeError as exc:
        raise FormatError(f"message header: {exc}") from None
    except (UnicodeDecodeError, ValueError) as exc:  # JSONDecodeError is a ValueError
        raise FormatError(f"message header is not valid JSON: {str(exc)[:200]}") from None
    except RecursionError:
        raise FormatError("message header is nested too deeply") from None
    if not isinstance(header, dict):
        raise FormatError("message header must be a JSON object")
    schema = header.get("schema")
    if type(schema) is not int or schema != SCHEMA_VERSION:  # not True, not 1.0
        raise FormatError(
            f"message schema version {_short(schema)} is not supported (this build speaks {SCHEMA_VERSION})"
        )
    return header


def _short(value, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def _count(value, what: str, high: int) -> int:
    """A JSON integer (not a bool, not a float) from 0 to ``high``."""
    if type(value) is not int:
        raise FormatError(f"{what} must be an integer, got {_short(value)}")
    if not 0 <= value <= high:
        raise FormatError(f"{what} {value} is out of bounds (0 to {high})")
    return value


def _descriptor(d, body_len: int) -> tuple[str, np.dtype, tuple[int, ...], int, int]:
    """Check one array descriptor against the body; returns (name, dtype, shape, offset, nbytes)."""
    if not isinstance(d, dict) or not {"name", "dtype", "shape", "offset", "nbytes"} <= set(d):
        raise FormatError(f"malformed array descriptor {_short(d)}: needs name, dtype, shape, offset, nbytes")
    name, dtype, shape = d["name"], d["dtype"], d["shape"]
    if not isinstance(name, str) or len(name) > 64:
        raise FormatError(f"array descriptor: name must be a string of at most 64 characters, got {_short(name)}")
    if not isinstance(dtype, str) or dtype not in _DTYPES:
        raise FormatError(f"array {name!r}: dtype {_short(dtype)} is not allowed")
    if not isinstance(shape, list):
        raise FormatError(f"array {name!r}: shape must be a list of integers, got {_short(shape)}")
    if len(shape) > MAX_NDIM:
        raise FormatError(f"array {name!r}: {len(shape)} dimensions; at most {MAX_NDIM} are allowed")
    # Every bound in Python ints: no int64 product can wrap around to match nbytes.
    dims = tuple(_count(n, f"array {name!r}: shape entry", MAX_MESSAGE_BYTES) for n in shape)
    offset = _count(d["offset"], f"array {name!r}: offset", body_len)
    nbytes = _count(d["nbytes"], f"array {name!r}: nbytes", body_len)
    if offset + nbytes > body_len:
        raise FormatError(f"array {name!r}: shape/offset out of bounds of the {body_len}-byte body")
    if math.prod(n for n in dims if n) > MAX_MESSAGE_BYTES:
        raise FormatError(f"array {name!r}: shape {list(dims)} out of bounds (more elements than a message holds)")
    dt = np.dtype(dtype).newbyteorder("<")
    if math.prod(dims) * dt.itemsize != nbytes:
        raise FormatError(f"array {name!r}: {nbytes} bytes do not match shape {list(dims)} of {dtype}")
    return name, dt, dims, offset, nbytes


def decode(
    data: bytes, expect_type: str | None = None, max_bytes: int = MAX_MESSAGE_BYTES
) -> tuple[str, dict, dict[str, np.ndarray]]:
    """Parse a message; raises FormatError saying what is wrong with it (and nothing else, whatever the bytes).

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
    header = _parse_header(bytes(data[8 : 8 + hlen]))
    msg_type, fields, descs = header.get("type"), header.get("fields"), header.get("arrays", [])
    if not isinstance(msg_type, str) or not isinstance(fields, dict) or not isinstance(descs, list):
        raise FormatError("message header needs 'type' (string), 'fields' (object) and 'arrays' (list)")
    if expect_type is not None and msg_type != expect_type:
        raise FormatError(f"expected a {expect_type!r} message, got {_short(msg_type)}")
    if len(descs) > MAX_ARRAYS:
        raise FormatError(f"message has {len(descs)} arrays; at most {MAX_ARRAYS} are allowed")
    body = memoryview(data)[8 + hlen :]
    arrays = {}
    for d in descs:
        name, dt, dims, offset, nbytes = _descriptor(d, len(body))
        if name in arrays:
            raise FormatError(f"array {name!r} is described twice")
        try:
            arrays[name] = np.frombuffer(body[offset : offset + nbytes], dtype=dt).reshape(dims)
        except ValueError as exc:  # unreachable after the checks above; a peer must still get a FormatError
            raise FormatError(f"array {name!r}: {exc}") from None
    return msg_type, fields, arrays
