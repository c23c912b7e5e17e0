"""Records to bytes and back: the record document (record.json) and its blobs.

A record is stored as one JSON document whose blob references carry the sha256, size and
media type of every data file (mesh PLY, npz arrays, PNG thumbnail). The sha256 of the
canonical document bytes is the record id, so the id covers every byte of the record.
A record folder (``demograsp library add RECORD_DIR``) holds the same document with a
``file`` name in each reference; see docs/library-format.md.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from demograsp.errors import FormatError, InputError
from library.codecs import canonical_json, decode_npz, decode_ply, encode_npz, encode_ply, parse_json, png_size
from library.format import FORMAT_VERSION, LIMITS, RECORD_SCHEMA, check_format_version, validate_hash
from library.record import Geometry, Grasp, Hand, Record

__all__ = [
    "EncodedRecord",
    "encode_record",
    "decode_record",
    "record_blob_hashes",
    "write_record_dir",
    "read_record_dir",
    "RECORD_FILE",
]

RECORD_FILE = "record.json"
_PLY, _NPZ, _PNG = "model/ply", "application/x-npz", "image/png"


@dataclass(frozen=True)
class EncodedRecord:
    """A record as stored: its document bytes, id (= sha256 of them) and data blobs by hash."""

    name: str
    document: dict
    document_bytes: bytes
    record_id: str
    blobs: dict[str, bytes]

    @property
    def total_bytes(self) -> int:
        return len(self.document_bytes) + sum(len(b) for b in self.blobs.values())


class _Blobs:
    """Collects blobs while encoding; returns their references."""

    def __init__(self):
        self.blobs: dict[str, bytes] = {}

    def ref(self, data: bytes, media_type: str, **extra) -> dict:
        if len(data) > LIMITS.max_blob_bytes:
            raise InputError(
                f"a {media_type} part of {len(data)} bytes exceeds the blob limit of "
                f"{LIMITS.max_blob_bytes} bytes; decimate the mesh or cloud"
            )
        digest = hashlib.sha256(data).hexdigest()
        self.blobs[digest] = data
        return {"sha256": digest, "bytes": len(data), "media_type": media_type, **extra}


def encode_record(record: Record) -> EncodedRecord:
    """Serialise a record to its document and blobs (deterministic)."""
    b = _Blobs()
    g = record.geometry
    geometry = {
        "mesh": b.ref(encode_ply(g.vertices_m, g.faces), _PLY, vertices=len(g.vertices_m), faces=len(g.faces)),
        "cloud": b.ref(
            encode_npz(
                {
                    "points_m": g.points_m,
                    "normals": g.normals,
                    **({} if g.colors is None else {"colors": g.colors}),
                    **({} if g.observed is None else {"observed": g.observed.astype(np.uint8)}),
                }
            ),
            _NPZ,
            points=len(g.points_m),
        ),
        "features": b.ref(
            encode_npz(g.features),
            _NPZ,
            arrays={k: {"dtype": v.dtype.name, "shape": list(v.shape)} for k, v in g.features.items()},
        ),
        "descriptor": b.ref(encode_npz({"descriptor": g.descriptor}), _NPZ, dim=len(g.descriptor)),
        "symmetry": g.symmetry,
        "completion_confidence": g.completion_confidence,
    }
    grasps = []
    for grasp in record.grasps:
        h = grasp.hand
        arrays = {"keypoints_m": h.keypoints_m, **{f"param_{k}": v for k, v in h.params.items()}}
        grasps.append(
            {
                "T_object_palm": grasp.T_object_palm.reshape(-1).tolist(),
                "opening_m": grasp.opening_m,
                "kind": grasp.kind,
                "demo_digest": grasp.demo_digest,
                "hand": {
                    "arrays": b.ref(encode_npz(arrays), _NPZ, params=sorted(h.params)),
                    "mesh": b.ref(
                        encode_ply(h.vertices_m, h.faces), _PLY, vertices=len(h.vertices_m), faces=len(h.faces)
                    ),
                    "fit_residual_m": h.fit_residual_m,
                },
            }
        )
    width, height = png_size(record.thumbnail_png, f"record {record.name!r} thumbnail")
    if max(width, height) > LIMITS.max_thumbnail_px:
        raise InputError(
            f"record {record.name!r}: thumbnail {width}x{height} exceeds {LIMITS.max_thumbnail_px} px; make it smaller"
        )
    doc = {
        "schema": RECORD_SCHEMA,
        "format_version": FORMAT_VERSION,
        "name": record.name,
        "created_unix": float(record.created_unix),
        "software_version": record.software_version,
        "demo_digest": record.demo_digest,
        "notes": record.notes,
        "geometry": geometry,
        "grasps": grasps,
        "T_camera0_object": None if record.T_camera0_object is None else record.T_camera0_object.reshape(-1).tolist(),
        "provenance": record.provenance,
        "quality": {
            "completion_confidence": g.completion_confidence,
            "hand_fit_residual_m": [gr.hand.fit_residual_m for gr in record.grasps],
            **record.quality,
        },
        "thumbnail": b.ref(record.thumbnail_png, _PNG, width=width, height=height),
    }
    data = canonical_json(doc)
    enc = EncodedRecord(record.name, doc, data, hashlib.sha256(data).hexdigest(), b.blobs)
    if enc.total_bytes > LIMITS.max_record_bytes:
        raise InputError(
            f"record {record.name!r}: {enc.total_bytes} bytes exceed the limit of {LIMITS.max_record_bytes} bytes"
        )
    return enc


def _refs(doc: dict) -> list[dict]:
    geo = doc["geometry"]
    refs = [geo["mesh"], geo["cloud"], geo["features"], geo["descriptor"], doc["thumbnail"]]
    for g in doc["grasps"]:
        refs += [g["hand"]["arrays"], g["hand"]["mesh"]]
    return refs


def record_blob_hashes(doc: dict) -> list[str]:
    """The data blob hashes a record document references (not the document itself)."""
    try:
        return [validate_hash(r["sha256"], "blob reference") for r in _refs(doc)]
    except (KeyError, TypeError, InputError) as exc:
        raise FormatError(f"record document: malformed blob reference ({exc})") from None


def decode_record(document_bytes: bytes, fetch: Callable[[dict], bytes], what: str = "record") -> Record:
    """Rebuild a :class:`Record` from its document; ``fetch(ref)`` returns a referenced blob's bytes.

    Every blob is checked against the size and sha256 its reference declares (a reference
    without ``sha256``, allowed only in record folders, is taken as is).
    """
    doc = parse_json(document_bytes, what)
    if doc.get("schema") != RECORD_SCHEMA:
        raise FormatError(f"{what}: schema {doc.get('schema')!r} is not {RECORD_SCHEMA!r}")
    check_format_version(doc.get("format_version"), what)
    total = [0]

    def get(ref, part: str) -> bytes:
        if not isinstance(ref, dict):
            raise FormatError(f"{what}: {part} reference must be an object")
        declared = ref.get("bytes")
        if isinstance(declared, int) and declared > LIMITS.max_blob_bytes:
            raise FormatError(f"{what}: {part} declares {declared} bytes, over the limit {LIMITS.max_blob_bytes}")
        data = fetch(ref)
        total[0] += len(data)
        if len(data) > LIMITS.max_blob_bytes or total[0] > LIMITS.max_record_bytes:
            raise FormatError(f"{what}: {part} makes the record exceed the size limits")
        if "sha256" in ref and hashlib.sha256(data).hexdigest() != ref["sha256"]:
            raise FormatError(f"{what}: {part} does not match its sha256 {str(ref['sha256'])[:16]}...")
        return data

    try:
        geo = doc["geometry"]
        v, f = decode_ply(get(geo["mesh"], "geometry mesh"), f"{what} mesh")
        cloud = decode_npz(get(geo["cloud"], "point cloud"), f"{what} cloud")
        feats = decode_npz(get(geo["features"], "features"), f"{what} features")
        desc = decode_npz(get(geo["descriptor"], "descriptor"), f"{what} descriptor")
        geometry = Geometry(
            v,
            f,
            cloud["points_m"],
            cloud["normals"],
            feats,
            desc["descriptor"],
            geo.get("symmetry"),
            geo.get("completion_confidence", 0.0),
            cloud.get("colors"),
            cloud.get("observed"),
        )
        grasps = []
        for i, g in enumerate(doc["grasps"][: LIMITS.max_grasps + 1]):
            arrays = decode_npz(get(g["hand"]["arrays"], f"grasp {i} hand arrays"), f"{what} hand {i}")
            hv, hf = decode_ply(get(g["hand"]["mesh"], f"grasp {i} hand mesh"), f"{what} hand mesh {i}")
            params = {k[len("param_") :]: a for k, a in arrays.items() if k.startswith("param_")}
            hand = Hand(params, arrays["keypoints_m"], hv, hf, g["hand"].get("fit_residual_m", 0.0))
            T = np.asarray(g["T_object_palm"], dtype=np.float64).reshape(4, 4)
            grasps.append(Grasp(T, g["opening_m"], g["kind"], hand, g.get("demo_digest", "")))
        thumb = get(doc["thumbnail"], "thumbnail")
        quality = {k: v for k, v in doc.get("quality", {}).items() if isinstance(v, (int, float))}
        quality.pop("completion_confidence", None)
        return Record(
            doc["name"],
            geometry,
            tuple(grasps),
            thumb,
            doc.get("demo_digest", ""),
            doc.get("created_unix", 0.0),
            quality,
            doc.get("software_version", ""),
            doc.get("notes", ""),
            None
            if doc.get("T_camera0_object") is None
            else np.asarray(doc["T_camera0_object"], np.float64).reshape(4, 4),
            doc.get("provenance", {}),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise FormatError(f"{what}: missing or malformed field ({type(exc).__name__}: {exc})") from None
    except InputError as exc:
        raise FormatError(f"{what}: {exc}") from None


def write_record_dir(record: Record, folder: Path) -> Path:
    """Write a record folder (record.json + files) that ``read_record_dir`` reads back."""
    enc = encode_record(record)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    names = {}
    doc = parse_json(enc.document_bytes, "record")
    for i, ref in enumerate(_refs(doc)):
        ext = {_PLY: "ply", _NPZ: "npz", _PNG: "png"}[ref["media_type"]]
        name = names.setdefault(ref["sha256"], f"{i:03d}-{ref['sha256'][:12]}.{ext}")
        ref["file"] = name
        (folder / name).write_bytes(enc.blobs[ref["sha256"]])
    (folder / RECORD_FILE).write_bytes(canonical_json(doc))
    return folder


def read_record_dir(folder: Path) -> Record:
    """Read a record folder; files must be plain names inside the folder (no traversal, no links)."""
    folder = Path(folder)
    doc_path = folder / RECORD_FILE
    if not doc_path.is_file():
        raise InputError(f"record folder {folder}: no {RECORD_FILE} (see docs/library-format.md)")
    if doc_path.stat().st_size > LIMITS.max_json_bytes:
        raise InputError(f"{doc_path}: larger than {LIMITS.max_json_bytes} bytes")
    root = folder.resolve()

    def fetch(ref: dict) -> bytes:
        name = ref.get("file")
        if not isinstance(name, str) or not name or "/" in name or "\\" in name or name in (".", ".."):
            raise FormatError(f"{doc_path}: file reference {name!r} must be a plain file name in the folder")
        path = folder / name
        if path.is_symlink() or not path.is_file() or path.resolve().parent != root:
            raise FormatError(f"{doc_path}: referenced file {name!r} is missing or not a regular file")
        if path.stat().st_size > LIMITS.max_blob_bytes:
            raise FormatError(f"{path}: {path.stat().st_size} bytes exceeds the limit of {LIMITS.max_blob_bytes}")
        return path.read_bytes()

    return decode_record(doc_path.read_bytes(), fetch, what=str(doc_path))
