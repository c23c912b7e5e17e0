"""The ``teach`` queryable's messages: a demonstration uploaded in bounded chunks, then taught.

A demonstration of 300 frames at 640x480 is 100-200 MB of PNGs, above the protocol's
64 MiB message cap, so it travels as (docs/protocol.md, "Teaching over zenoh"):

1. ``teach_begin`` {name, files: [[path, bytes], ...], masks, completion} -> ``teach_ack``
   {upload_id, chunk_bytes}; or an error (kind "busy" when the teacher's queue is full).
2. ``teach_chunk`` {upload_id, files: [[path, offset, bytes], ...]} + array ``data`` (uint8,
   the files' bytes back to back, at most ``chunk_bytes``) -> ``teach_ack`` {received_bytes}.
3. ``teach_end`` {upload_id} -> a stream of replies: ``teach_progress`` {stage, done, total}
   while it waits and works, then ``teach_result`` {summary} (what ``demograsp teach --json``
   prints) or an error.

Paths are relative to the demonstration folder and limited to what the teacher reads:
``intrinsic.json``, ``meta.json``, ``color/NNNNNN.png``, ``depth/NNNNNN.png`` and, with
masks, ``mask/NNNNNN.png``. Never ``gt/``.
"""

from __future__ import annotations

import re

import numpy as np

from demograsp.errors import FormatError
from demograsp.protocol.codec import decode, encode

__all__ = [
    "BEGIN",
    "CHUNK",
    "END",
    "ACK",
    "PROGRESS",
    "RESULT",
    "ALLOWED_PATH",
    "encode_begin",
    "encode_chunk",
    "encode_end",
    "encode_ack",
    "encode_progress",
    "encode_result",
    "decode_request",
    "decode_reply",
]

BEGIN, CHUNK, END = "teach_begin", "teach_chunk", "teach_end"
ACK, PROGRESS, RESULT = "teach_ack", "teach_progress", "teach_result"
# What a demonstration upload may contain: exactly what the teacher reads.
ALLOWED_PATH = re.compile(r"intrinsic\.json|meta\.json|(color|depth|mask)/[0-9]{6}\.png")
MAX_FILES = 3 * 2000 + 2
MAX_FILE_BYTES = 16 * 1024 * 1024


def _files(value, with_offset: bool, what: str) -> list[tuple]:
    if not isinstance(value, list) or len(value) > MAX_FILES:
        raise FormatError(f"{what}: 'files' must be a list of at most {MAX_FILES} entries")
    out = []
    for item in value:
        n = 3 if with_offset else 2
        if not isinstance(item, list) or len(item) != n:
            raise FormatError(f"{what}: each file entry must be [path{', offset' if with_offset else ''}, bytes]")
        path, *numbers = item
        if not isinstance(path, str) or not ALLOWED_PATH.fullmatch(path):
            raise FormatError(
                f"{what}: {str(path)[:60]!r} is not a demonstration file the teacher reads "
                "(intrinsic.json, meta.json, color|depth|mask/NNNNNN.png)"
            )
        if not all(isinstance(x, int) and not isinstance(x, bool) and 0 <= x <= MAX_FILE_BYTES for x in numbers):
            raise FormatError(f"{what}: sizes of {path} must be integers within 0..{MAX_FILE_BYTES}")
        out.append((path, *numbers))
    return out


def encode_begin(name: str, files: list[tuple[str, int]], masks: bool = False, completion: bool = True) -> bytes:
    return encode(
        BEGIN,
        {"name": name, "files": [[p, int(n)] for p, n in files], "masks": bool(masks), "completion": bool(completion)},
    )


def encode_chunk(upload_id: str, files: list[tuple[str, int, int]], data: bytes) -> bytes:
    return encode(
        CHUNK,
        {"upload_id": upload_id, "files": [[p, int(o), int(n)] for p, o, n in files]},
        {"data": np.frombuffer(data, np.uint8)},
    )


def encode_end(upload_id: str) -> bytes:
    return encode(END, {"upload_id": upload_id})


def encode_ack(**fields) -> bytes:
    return encode(ACK, fields)


def encode_progress(stage: str, done: int, total: int) -> bytes:
    return encode(PROGRESS, {"stage": stage, "done": int(done), "total": int(total)})


def encode_result(summary: dict) -> bytes:
    return encode(RESULT, {"summary": summary})


def decode_request(data: bytes) -> tuple[str, dict, bytes | None]:
    """(type, checked fields, chunk bytes or None) of a message to the teacher."""
    kind, f, arrays = decode(data)
    what = f"teach request {kind!r}"
    if kind == BEGIN:
        name = f.get("name")
        if not isinstance(name, str):
            raise FormatError(f"{what}: 'name' must be a string")
        files = _files(f.get("files"), False, what)
        if not any(p == "intrinsic.json" for p, _ in files) or not any(p.startswith("color/") for p, _ in files):
            raise FormatError(f"{what}: the upload needs intrinsic.json and at least one color/ frame")
        return (
            kind,
            {
                "name": name,
                "files": files,
                "masks": bool(f.get("masks", False)),
                "completion": bool(f.get("completion", True)),
            },
            None,
        )
    if kind in (CHUNK, END):
        upload = f.get("upload_id")
        if not isinstance(upload, str) or not re.fullmatch(r"[0-9a-f]{32}", upload):
            raise FormatError(f"{what}: 'upload_id' must be the 32 hex digits the teacher gave")
        if kind == END:
            return kind, {"upload_id": upload}, None
        data = arrays.get("data")
        if data is None or data.dtype != np.uint8 or data.ndim != 1:
            raise FormatError(f"{what}: 'data' must be a 1-D uint8 array")
        files = _files(f.get("files"), True, what)
        if sum(n for _, _, n in files) != len(data):
            raise FormatError(
                f"{what}: the file entries cover {sum(n for _, _, n in files)} bytes, data has {len(data)}"
            )
        return kind, {"upload_id": upload, "files": files}, data.tobytes()
    raise FormatError(f"not a teach request: message type {kind!r} (expected {BEGIN}, {CHUNK} or {END})")


def decode_reply(data: bytes) -> tuple[str, dict]:
    """(type, fields) of a reply from the teacher."""
    kind, f, _ = decode(data)
    if kind not in (ACK, PROGRESS, RESULT):
        raise FormatError(f"not a teach reply: message type {kind!r}")
    return kind, f
