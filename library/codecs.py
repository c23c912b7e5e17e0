"""Byte codecs of the library's files: canonical JSON, npz, PLY meshes, PNG headers.

Everything is deterministic (same content, same bytes, same hash) so unchanged parts of a
record dedupe across versions, and every decoder checks sizes before it allocates.
Arrays are read with ``allow_pickle=False`` always.
"""

from __future__ import annotations

import io
import json
import struct
import zipfile
import zlib

import numpy as np

from demograsp.errors import FormatError
from library.format import LIMITS

__all__ = [
    "canonical_json",
    "parse_json",
    "encode_npz",
    "decode_npz",
    "encode_ply",
    "decode_ply",
    "png_size",
    "encode_png",
]

_NPZ_DTYPES = {"uint8", "int32", "int64", "uint32", "float32", "float64", "bool"}


def canonical_json(doc) -> bytes:
    """Sorted keys, no spaces, UTF-8: the byte form that is hashed."""
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False).encode()


def parse_json(data: bytes, what: str, max_bytes: int = LIMITS.max_json_bytes) -> dict:
    """Parse a JSON object, refusing oversized or non-object documents."""
    if len(data) > max_bytes:
        raise FormatError(f"{what}: {len(data)} bytes exceeds the limit of {max_bytes} bytes")
    try:
        doc = json.loads(bytes(data).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(f"{what}: not valid UTF-8 JSON ({exc})") from None
    except RecursionError:  # a few MiB of '[' from a hostile peer or folder, not a record
        raise FormatError(f"{what}: JSON nested too deeply to be a library document") from None
    if not isinstance(doc, dict):
        raise FormatError(f"{what}: expected a JSON object, got {type(doc).__name__}")
    return doc


def encode_npz(arrays: dict[str, np.ndarray]) -> bytes:
    """An ``.npz`` readable by ``np.load`` with fixed zip timestamps (deterministic bytes)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for key in sorted(arrays):
            arr = np.ascontiguousarray(arrays[key])
            if arr.dtype.name not in _NPZ_DTYPES:
                raise TypeError(f"array {key!r}: dtype {arr.dtype} is not stored in a library")
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, arr, allow_pickle=False)
    return buf.getvalue()


def decode_npz(data: bytes, what: str, max_bytes: int = LIMITS.max_record_bytes) -> dict[str, np.ndarray]:
    """Read an ``.npz`` (never unpickling), bounding the uncompressed size before reading."""
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
        infos = zf.infolist()
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise FormatError(f"{what}: not a valid npz archive ({exc})") from None
    total = sum(i.file_size for i in infos)
    if total > max_bytes:
        raise FormatError(f"{what}: arrays of {total} bytes exceed the limit of {max_bytes} bytes")
    for info in infos:
        _check_npy_header(zf, info, what)
    out = {}
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            for key in npz.files:
                arr = npz[key]
                if arr.dtype.name not in _NPZ_DTYPES:
                    raise FormatError(f"{what}: array {key!r} has dtype {arr.dtype}, not a stored numeric type")
                out[key] = arr
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise FormatError(f"{what}: unreadable npz ({exc})") from None
    return out


def _check_npy_header(zf: zipfile.ZipFile, info: zipfile.ZipInfo, what: str) -> None:
    """Refuse a member whose header declares a non-stored dtype or more bytes than the member holds.

    ``np.load`` allocates the declared shape before reading, so a few bytes declaring a
    terabyte array would otherwise raise MemoryError instead of being refused.
    """
    try:
        with zf.open(info) as f:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(f)
            elif version == (2, 0):
                shape, _, dtype = np.lib.format.read_array_header_2_0(f)
            else:
                raise ValueError(f"npy format version {version} is not read")
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise FormatError(f"{what}: member {info.filename!r} is not a valid .npy array ({exc})") from None
    if dtype.name not in _NPZ_DTYPES:
        raise FormatError(f"{what}: array {info.filename!r} has dtype {dtype}, not a stored numeric type")
    declared = dtype.itemsize
    for n in shape:
        declared *= int(n)
    if declared > info.file_size:
        raise FormatError(
            f"{what}: array {info.filename!r} declares shape {tuple(shape)} "
            f"({declared} bytes) but its file holds only {info.file_size} bytes"
        )


def encode_ply(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """Binary little-endian PLY: float32 x y z, uchar/int32 triangle lists."""
    v = np.ascontiguousarray(vertices, dtype="<f4")
    f = np.ascontiguousarray(faces, dtype="<i4")
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment demograsp library mesh, metres\n"
        f"element vertex {len(v)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode("ascii")
    face_rec = np.empty(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    face_rec["n"] = 3
    face_rec["i"] = f
    return header + v.tobytes() + face_rec.tobytes()


_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}


def _ply_header(data: bytes, what: str):
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0 or end > 65536:
        raise FormatError(f"{what}: not a PLY file (missing 'ply' magic or 'end_header')")
    body_start = data.index(b"\n", end) + 1
    fmt, elements = None, []
    for line in data[:end].decode("ascii", "replace").splitlines()[1:]:
        parts = line.split()
        if not parts or parts[0] in ("comment", "obj_info"):
            continue
        if parts[0] == "format":
            fmt = parts[1]
        elif parts[0] == "element":
            count = int(parts[2])
            if count < 0:  # numpy would read "-1" as "all that is left", and ascii slicing silently shrinks
                raise ValueError(f"element {parts[1]!r} has a negative count {count}")
            elements.append((parts[1], count, []))
        elif parts[0] == "property" and elements:
            elements[-1][2].append(parts[1:])
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise FormatError(f"{what}: unsupported PLY format {fmt!r}")
    return fmt, elements, body_start


def decode_ply(data: bytes, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Read a triangle mesh from PLY (ascii or binary); returns float64 vertices (V,3), int32 faces (F,3)."""
    try:
        fmt, elements, pos = _ply_header(data, what)
    except (ValueError, IndexError) as exc:
        raise FormatError(f"{what}: malformed PLY header ({exc})") from None
    counts = {name: n for name, n, _ in elements}
    if counts.get("vertex", 0) > LIMITS.max_mesh_vertices or counts.get("face", 0) > LIMITS.max_mesh_faces:
        raise FormatError(
            f"{what}: mesh of {counts} exceeds the limits "
            f"({LIMITS.max_mesh_vertices} vertices, {LIMITS.max_mesh_faces} faces)"
        )
    end = "<" if fmt != "binary_big_endian" else ">"
    text = data[pos:].decode("ascii", "replace").split() if fmt == "ascii" else None
    tpos = 0
    vertices, faces = None, np.zeros((0, 3), np.int32)
    try:
        for name, n, props in elements:
            if all(p[0] != "list" for p in props):
                dt = np.dtype([(p[1], end + _PLY_TYPES[p[0]]) for p in props])
                if text is None:
                    arr = np.frombuffer(data, dtype=dt, count=n, offset=pos)
                    pos += n * dt.itemsize
                else:
                    vals = np.array(text[tpos : tpos + n * len(props)], dtype=np.float64).reshape(n, len(props))
                    tpos += n * len(props)
                    arr = {p[1]: vals[:, k] for k, p in enumerate(props)}
                if name == "vertex":
                    vertices = np.stack([np.asarray(arr[c], np.float64) for c in "xyz"], axis=1)
            elif name == "face" and len(props) == 1:
                _, ctype, itype, _pname = props[0]
                if text is None:
                    dt = np.dtype([("n", end + _PLY_TYPES[ctype]), ("i", end + _PLY_TYPES[itype], (3,))])
                    arr = np.frombuffer(data, dtype=dt, count=n, offset=pos)
                    pos += n * dt.itemsize
                    ok, idx = np.all(arr["n"] == 3), arr["i"]
                else:
                    vals = np.array(text[tpos : tpos + 4 * n], dtype=np.int64).reshape(n, 4)
                    tpos += 4 * n
                    ok, idx = np.all(vals[:, 0] == 3), vals[:, 1:]
                if not ok:
                    raise FormatError(f"{what}: only triangle faces are supported")
                faces = np.asarray(idx, dtype=np.int32)
            else:
                raise FormatError(f"{what}: unsupported PLY element {name!r} with list properties")
    except (KeyError, ValueError, IndexError) as exc:
        raise FormatError(f"{what}: malformed PLY body ({exc})") from None
    if vertices is None:
        raise FormatError(f"{what}: PLY has no vertex element with x, y, z")
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise FormatError(f"{what}: face indices out of range for {len(vertices)} vertices")
    return vertices, faces


def png_size(data: bytes, what: str) -> tuple[int, int]:
    """Width and height of a PNG from its header, without decoding pixels."""
    if len(data) < 24 or data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
        raise FormatError(f"{what}: not a PNG image (bad signature)")
    width, height = struct.unpack(">II", data[16:24])
    return int(width), int(height)


def encode_png(rgb: np.ndarray) -> bytes:
    """A minimal 8-bit RGB PNG (no dependency), used for synthetic thumbnails."""
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w = rgb.shape[:2]
    raw = b"".join(b"\x00" + rgb[y].tobytes() for y in range(h))

    def chunk(tag: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + tag + body + struct.pack(">I", zlib.crc32(tag + body) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
