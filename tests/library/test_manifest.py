"""Two-level manifests: a change writes O(shard) manifest bytes, trees are canonical, shards are checked."""

from __future__ import annotations

import pytest

from demograsp.errors import FormatError
from library.codecs import canonical_json
from library.manifest import SHARD_COUNT, Manifest, ManifestRoot, parse_shard, shard_bytes, shard_of
from library.record_codec import encode_record
from library.store import Library


def _root(lib, number=None) -> ManifestRoot:
    info = lib.version(number)
    return ManifestRoot.from_bytes(lib.blobs.get(info.hash))


def test_one_add_to_a_large_library_writes_one_shard_and_the_root(tmp_path, make_record):
    with Library(tmp_path / "lib", durable=False) as lib:
        for i in range(200):
            lib.add(make_record(f"obj_{i:03d}", i, n_points=50))
        head_root = _root(lib)
        rec = make_record("newcomer", 999, n_points=50)
        enc = encode_record(rec)
        before = set(lib.blobs.hashes())
        v = lib.add(rec)
        new = set(lib.blobs.hashes()) - before - {enc.record_id} - set(enc.blobs)
        root = _root(lib)
        i = shard_of("newcomer")
        assert new == {v.hash, root.shards[i]}  # the root and newcomer's shard, nothing else
        # Every other shard is the head's blob, shared, not rewritten.
        assert [h for k, h in enumerate(root.shards) if k != i] == [h for k, h in enumerate(head_root.shards) if k != i]
        full_listing = len(canonical_json(lib.checkout().manifest.records))
        shard_size, root_size = lib.blobs.size(root.shards[i]), lib.blobs.size(v.hash)
        assert shard_size < full_listing / 10  # ~201/64 entries, not 201
        assert root_size < SHARD_COUNT * 70 + 1024  # bounded by the shard count, whatever the records
        assert parse_shard(lib.blobs.get(root.shards[i]), i)["newcomer"] == enc.record_id
        assert lib.verify().ok


def test_incremental_tree_equals_the_tree_built_from_scratch(lib, make_record):
    lib.add(make_record("mug", 1))
    lib.add(make_record("drill", 2))
    lib.add(make_record("box", 3))
    lib.replace(make_record("mug", 7, n_grasps=2))
    lib.remove("drill")
    lib.rollback(2)  # drops box, brings drill back
    lib.remove("mug")
    for info in lib.log():
        view = lib.checkout(info.number)
        m = view.manifest
        scratch = Manifest(m.number, m.parent_hash, m.created_unix, m.change, dict(m.records))
        assert scratch.hash() == info.hash == view.hash  # one content, one tree, one version hash
        assert scratch.shard_documents().keys() == set(_root(lib, info.number).shard_hashes())
    assert lib.checkout(7).names() == ["drill"] and _root(lib, 0).shard_hashes() == []


def test_malformed_or_misplaced_shards_are_format_errors(lib, make_record):
    i = shard_of("mug")
    wrong = (i + 1) % SHARD_COUNT
    rid = "a" * 64
    with pytest.raises(FormatError, match="belongs to shard"):
        parse_shard(shard_bytes({"mug": rid}), wrong)
    with pytest.raises(FormatError, match="1 to"):
        parse_shard(shard_bytes({}), i)
    with pytest.raises(FormatError, match="schema"):
        parse_shard(canonical_json({"schema": "x", "records": {"mug": rid}}), i)
    # A root whose record count disagrees with its shards, or with a wrong number of shards.
    m = Manifest(1, None, 0.0, {"op": "add"}, {"mug": rid})
    docs = m.shard_documents()
    lying = m.to_bytes().replace(b'"n_records":1', b'"n_records":2')
    with pytest.raises(FormatError, match="shards list 1 records"):
        Manifest.from_bytes(lying, "m", docs.__getitem__)
    short = m.to_bytes().replace(b'"shards":[null,', b'"shards":[')
    with pytest.raises(FormatError, match=f"list of {SHARD_COUNT}"):
        ManifestRoot.from_bytes(short)
    assert Manifest.from_bytes(m.to_bytes(), "m", docs.__getitem__).records == {"mug": rid}


def test_verify_names_a_missing_shard_and_gc_keeps_shards(two_object_library):
    lib = two_object_library
    assert lib.gc(grace_s=0) == (0, 0)  # every shard blob is referenced by a version
    assert lib.verify().ok
    shard = _root(lib, 2).shards[shard_of("drill")]
    lib.blobs.delete(shard)
    problems = {(p.kind, p.id): p.message for p in lib.verify().problems}
    assert f"manifest shard {shard_of('drill')} blob {shard} is missing" in problems[("version", "2")]
    assert ("version", "1") not in problems or shard_of("drill") == shard_of("mug")
    with pytest.raises(Exception, match=shard):
        lib.checkout(2)
