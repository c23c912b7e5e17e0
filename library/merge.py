"""Merging a new demonstration of a known object into its stored record, at document level.

Working on documents (not decoded arrays) keeps every unchanged blob reference identical,
so the merged record shares its geometry blobs with the old one and a remote reader
fetches only the new grasps' blobs.
"""

from __future__ import annotations

import copy

from demograsp.errors import InputError
from library.catalog import EntryRow
from library.codecs import canonical_json
from library.format import LIMITS

__all__ = ["merge_documents", "summary_row"]


def merge_documents(old: dict, new: dict) -> dict | None:
    """The old record document with the new document's grasps appended (duplicates skipped).

    Returns None when the new document adds no grasp. Geometry, thumbnail, creation time
    and demo digest stay the old record's.
    """
    seen = {canonical_json(g) for g in old["grasps"]}
    added = [g for g in new["grasps"] if canonical_json(g) not in seen]
    if not added:
        return None
    if len(old["grasps"]) + len(added) > LIMITS.max_grasps:
        raise InputError(f"record {old['name']!r}: merging would exceed {LIMITS.max_grasps} grasps")
    doc = copy.deepcopy(old)
    doc["grasps"].extend(copy.deepcopy(added))
    doc["quality"]["hand_fit_residual_m"] = [g["hand"]["fit_residual_m"] for g in doc["grasps"]]
    doc["software_version"] = new.get("software_version", doc.get("software_version", ""))
    return doc


def summary_row(name: str, record_id: str, doc: dict, doc_bytes: int) -> EntryRow:
    """The catalog's summary of a record document (for fast listing)."""
    geo = doc["geometry"]
    refs = [geo["mesh"], geo["cloud"], geo["features"], geo["descriptor"], doc["thumbnail"]]
    for g in doc["grasps"]:
        refs += [g["hand"]["arrays"], g["hand"]["mesh"]]
    total = doc_bytes + sum(int(r["bytes"]) for r in {r["sha256"]: r for r in refs}.values())
    return EntryRow(
        name,
        record_id,
        float(doc["created_unix"]),
        len(doc["grasps"]),
        int(geo["cloud"].get("points", 0)),
        int(geo["mesh"].get("faces", 0)),
        total,
    )
