"""verify: a flipped byte, a missing blob or a damaged manifest is named, and the CLI exits non-zero."""

from __future__ import annotations

import json

import pytest

from demograsp.cli import main
from demograsp.errors import FormatError


def _flip(path, at=40):
    data = bytearray(path.read_bytes())
    data[min(at, len(data) - 1)] ^= 0x01
    path.write_bytes(bytes(data))


def test_clean_library_verifies(two_object_library):
    report = two_object_library.verify()
    assert report.ok and report.versions_checked == 3 and report.records_checked == 2 and report.blobs_checked > 10


def test_flipped_byte_in_a_blob_is_named_with_its_record_and_versions(two_object_library, capsys):
    lib = two_object_library
    drill = lib.list()[0]
    assert drill.name == "drill"
    victim = lib.catalog.record_blobs(drill.record_id)[1]  # the point cloud
    _flip(lib.blobs.path(victim))
    report = lib.verify()
    assert not report.ok
    kinds = {(p.kind, p.id) for p in report.problems}
    assert ("blob", victim) in kinds and ("record", drill.record_id) in kinds and ("version", "2") in kinds
    assert ("version", "1") not in kinds  # version 1 (mug only) is intact
    with pytest.raises(FormatError, match=f"blob {victim} .* is damaged"):
        lib.get("drill")
    assert lib.get("mug", 1).name == "mug"
    code = main(["library", "verify", "--library", str(lib.root)])
    out = capsys.readouterr().out
    assert code == 1 and "DAMAGED" in out and victim in out and drill.record_id in out
    code = main(["library", "verify", "--library", str(lib.root), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 1 and doc["ok"] is False and any(p["id"] == victim for p in doc["problems"])


def test_damaged_manifest_and_missing_blob_are_named(two_object_library):
    lib = two_object_library
    _flip(lib.blobs.path(lib.version(1).hash), at=5)
    mug_mesh = lib.catalog.record_blobs(lib.list(1)[0].record_id)[0]
    lib.blobs.delete(mug_mesh)
    problems = {(p.kind, p.id): p.message for p in lib.verify().problems}
    assert "version 1" not in problems and ("version", "1") in problems
    assert ("blob", lib.version(1).hash) in problems
    assert any("missing blob " + mug_mesh in m for m in problems.values())
