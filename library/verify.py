"""Checking a library end to end: every blob hash, every record, every version.

Problems are collected, not raised, so one run names everything that is damaged: the
blob, the records that use it and the versions that hold those records.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

from demograsp.errors import DemoGraspError
from demograsp.progress import NullProgress
from library.codecs import parse_json
from library.manifest import Manifest, ManifestRoot
from library.record_codec import record_blob_hashes

__all__ = ["Problem", "VerifyReport", "verify_library"]


@dataclass(frozen=True)
class Problem:
    """One damaged thing: ``kind`` is blob, record, version or catalog; ``id`` its hash or number."""

    kind: str
    id: str
    message: str

    def __str__(self) -> str:
        return f"{self.kind} {self.id}: {self.message}"


@dataclass
class VerifyReport:
    """What ``verify`` checked and what it found."""

    blobs_checked: int = 0
    records_checked: int = 0
    versions_checked: int = 0
    bytes_checked: int = 0
    problems: list[Problem] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def to_json(self) -> dict:
        return {
            "ok": self.ok,
            "blobs_checked": self.blobs_checked,
            "records_checked": self.records_checked,
            "versions_checked": self.versions_checked,
            "bytes_checked": self.bytes_checked,
            "problems": [p.__dict__ for p in self.problems],
        }


def verify_library(lib, progress=None) -> VerifyReport:
    """Recompute every hash of ``lib`` (a :class:`library.Library`) and cross-check the catalog."""
    progress = progress or NullProgress()
    report = VerifyReport()
    bad_blobs: set[str] = set()
    hashes = list(lib.blobs.hashes())
    progress.set_description("blobs")
    for h in hashes:
        data = lib.blobs.path(h).read_bytes()
        report.blobs_checked += 1
        report.bytes_checked += len(data)
        if hashlib.sha256(data).hexdigest() != h:
            bad_blobs.add(h)
            report.problems.append(Problem("blob", h, f"content does not match its hash ({lib.blobs.path(h)})"))
        progress.update()
    present = set(hashes)

    def blob_state(h: str) -> str | None:
        if h in bad_blobs:
            return "damaged"
        return None if h in present else "missing"

    bad_records: dict[str, str] = {}
    progress.set_description("records")
    for rid in lib.catalog.all_record_ids():
        report.records_checked += 1
        state = blob_state(rid)
        if state:
            bad_records[rid] = f"record document blob is {state}"
        else:
            try:
                doc = parse_json(lib.blobs.path(rid).read_bytes(), f"record {rid}")
                broken = [(h, blob_state(h)) for h in record_blob_hashes(doc) if blob_state(h)]
                if set(record_blob_hashes(doc)) != set(lib.catalog.record_blobs(rid)):
                    bad_records[rid] = "catalog's blob list differs from the record document"
                elif broken:
                    bad_records[rid] = "uses " + ", ".join(f"{s} blob {h}" for h, s in broken)
            except DemoGraspError as exc:
                bad_records[rid] = str(exc)
        if rid in bad_records:
            report.problems.append(Problem("record", rid, bad_records[rid]))
        progress.update()

    progress.set_description("versions")
    parent = None
    shards: dict = {}  # (index, hash) -> records: versions share most shard blobs, parse each once
    for info in lib.catalog.versions():
        report.versions_checked += 1
        where = f"{info.number}"
        try:
            state = blob_state(info.hash)
            if state:
                raise ValueError(f"manifest blob {info.hash} is {state}")
            root = ManifestRoot.from_bytes(lib.blobs.path(info.hash).read_bytes(), f"manifest {info.hash}")
            for i, h in enumerate(root.shards):
                state = None if h is None else blob_state(h)
                if state:
                    raise ValueError(f"manifest shard {i} blob {h} is {state}")
            manifest = Manifest.from_root(
                root, lambda h: lib.blobs.path(h).read_bytes(), f"manifest {info.hash}", shards
            )
            if manifest.number != info.number:
                raise ValueError(f"manifest says number {manifest.number}")
            if manifest.parent_hash != parent:
                raise ValueError("parent hash does not match the previous version's hash")
            if manifest.records != lib.catalog.entry_map(info.number):
                raise ValueError("catalog entries differ from the manifest")
            damaged = {n: r for n, r in manifest.records.items() if r in bad_records}
            if damaged:
                raise ValueError("holds damaged records " + ", ".join(f"{n} ({r[:12]})" for n, r in damaged.items()))
        except (ValueError, DemoGraspError) as exc:
            report.problems.append(Problem("version", where, str(exc)))
        parent = info.hash
        progress.update()
    progress.close()
    return report
