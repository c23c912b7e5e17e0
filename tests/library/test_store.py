"""Versions: add, merge-update, replace, remove, rollback, checkout, diff, log."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from demograsp.errors import InputError, NotFoundError
from library.format import validate_hash
from library.record_codec import encode_record
from library.store import Library


def _same_record(a, b):
    assert encode_record(a).record_id == encode_record(b).record_id
    np.testing.assert_array_equal(a.geometry.points_m, b.geometry.points_m)
    assert len(a.grasps) == len(b.grasps)


def test_new_library_has_empty_version_zero(lib):
    head = lib.head()
    assert head.number == 0 and head.op == "create" and head.n_records == 0 and head.parent_hash is None
    assert lib.list() == []


def test_add_makes_one_version_per_change_with_parent_chain(lib, make_record):
    v1 = lib.add(make_record("mug", 1))
    v2 = lib.add(make_record("drill", 2))
    assert (v1.number, v1.op, v1.change["names"]) == (1, "add", ["mug"])
    assert v2.parent_hash == v1.hash and v1.parent_hash == lib.version(0).hash
    assert [r.name for r in lib.list()] == ["drill", "mug"]
    assert [r.name for r in lib.list(1)] == ["mug"]


def test_record_round_trips_exactly(lib, make_record):
    rec = make_record("mug", 5, n_grasps=3)
    lib.add(rec)
    got = lib.get("mug")
    _same_record(rec, got)
    np.testing.assert_array_equal(got.grasps[2].T_object_palm, rec.grasps[2].T_object_palm)
    np.testing.assert_array_equal(got.grasps[0].hand.keypoints_m, rec.grasps[0].hand.keypoints_m)
    assert got.geometry.features.keys() == rec.geometry.features.keys()
    assert got.thumbnail_png == rec.thumbnail_png and got.geometry.symmetry == rec.geometry.symmetry


def test_known_object_gets_grasps_added_not_a_duplicate(lib, make_record, make_grasp):
    lib.add(make_record("mug", 1))
    second_demo = dataclasses.replace(make_record("mug", 1), grasps=(make_grasp(99, "top"),))
    v = lib.add(second_demo)
    assert v.op == "update" and v.change["mode"] == "merge" and v.change["grasps_added"] == 1
    assert [r.name for r in lib.list()] == ["mug"]
    merged = lib.get("mug")
    assert [g.kind for g in merged.grasps] == ["side", "top"]
    # The stored geometry is kept byte for byte (same blobs), only grasp blobs are new.
    old_doc, new_doc = lib.checkout(1).document("mug"), lib.checkout(2).document("mug")
    assert old_doc["geometry"] == new_doc["geometry"]
    # The same demonstration again adds nothing and makes no version.
    assert lib.add(second_demo).number == 2


def test_replace_remove_rollback(lib, make_record):
    lib.add(make_record("mug", 1))
    lib.add(make_record("drill", 2))
    v3 = lib.replace(make_record("mug", 7, n_grasps=2))
    assert v3.op == "update" and v3.change["mode"] == "replace" and len(lib.get("mug").grasps) == 2
    v4 = lib.remove("drill")
    assert v4.op == "remove" and [r.name for r in lib.list()] == ["mug"]
    v5 = lib.rollback(2)
    assert v5.op == "rollback" and v5.change["to_version"] == 2 and sorted(v5.change["names"]) == ["drill", "mug"]
    assert lib.checkout(5).manifest.records == lib.checkout(2).manifest.records
    assert v5.hash != lib.version(2).hash  # a new version, history not rewritten
    with pytest.raises(NotFoundError, match="no object named 'nope'"):
        lib.remove("nope")
    with pytest.raises(NotFoundError, match="version 42 does not exist"):
        lib.rollback(42)
    with pytest.raises(NotFoundError, match="to replace"):
        lib.replace(make_record("newone", 3))


def test_checkout_reads_exactly_what_each_version_held(library_dir, make_record, make_grasp):
    history = []
    with Library(library_dir) as lib:
        lib.add(make_record("mug", 1))
        history.append(({"mug": encode_record(lib.get("mug")).record_id}, lib.head().hash))
        lib.add(make_record("drill", 2))
        lib.add(dataclasses.replace(make_record("mug", 1), grasps=(make_grasp(5),)))
        lib.remove("drill")
        lib.rollback(1)
        snapshots = {
            v.number: (
                lib.checkout(v.number).manifest.records,
                v.hash,
                {n: encode_record(lib.get(n, v.number)).record_id for n in lib.checkout(v.number).names()},
            )
            for v in lib.log()
        }
    with Library(library_dir) as lib:  # reopened: same answers
        for number, (records, vhash, rids) in snapshots.items():
            view = lib.checkout(number)
            assert view.manifest.records == records and view.hash == vhash
            assert {n: encode_record(view.record(n)).record_id for n in view.names()} == rids
            assert rids == records  # decoded records re-encode to their stored ids: nothing lost
    assert snapshots[1][0] == history[0][0] and snapshots[1][1] == history[0][1]
    assert snapshots[2][0].keys() == {"mug", "drill"} and snapshots[4][0].keys() == {"mug"}
    assert snapshots[5][0] == snapshots[1][0]


def test_diff_names_added_removed_changed(lib, make_record, make_grasp):
    lib.add(make_record("mug", 1))
    lib.add(make_record("drill", 2))
    lib.add(dataclasses.replace(make_record("mug", 1), grasps=(make_grasp(8),)))
    lib.remove("drill")
    lib.add(make_record("box", 3))
    d = lib.diff(2, 5)
    assert [a["name"] for a in d["added"]] == ["box"]
    assert [r["name"] for r in d["removed"]] == ["drill"]
    assert [(c["name"], c["grasps_from"], c["grasps_to"]) for c in d["changed"]] == [("mug", 1, 2)]


def test_bad_names_refused(lib):
    for bad in ["", "a" * 65, "../x", "a/b", "a b", "caf\u00e9", "..", "x.y", "*", "a$b"]:
        with pytest.raises(InputError, match="object name"):
            lib.remove(bad)
    assert lib.head().number == 0


def test_names_and_hashes_with_a_trailing_newline_are_refused(lib, make_record):
    # `$` also matches before a final newline: "mug\n" must not become a second "mug".
    lib.add(make_record("mug", 1))
    with pytest.raises(InputError, match="object name"):
        make_record("mug\n", 1)
    with pytest.raises(InputError, match="object name"):
        lib.remove("mug\n")
    with pytest.raises(InputError, match="expected 64 lowercase hex"):
        validate_hash("a" * 64 + "\n")
    assert [r.name for r in lib.list()] == ["mug"] and lib.head().number == 1


def test_checkout_reuses_the_view_of_a_version_until_the_head_moves(lib, make_record):
    """Reading a version's index (root + 64 shards) costs O(records): once per version, not per query."""
    lib.add(make_record("mug", 1))
    head = lib.checkout()
    assert lib.checkout() is head and lib.checkout(1) is head  # same version, same view
    lib.add(make_record("drill", 2))
    moved = lib.checkout()
    assert moved is not head and moved.names() == ["drill", "mug"] and head.names() == ["mug"]
    with Library(lib.root) as other:  # another writer (here: another handle) moves the head
        other.add(make_record("box", 3))
    assert lib.checkout().names() == ["box", "drill", "mug"] and lib.checkout(2) is moved


def test_gc_removes_orphans_only(lib, make_record):
    lib.add(make_record("mug", 1))
    orphan = lib.blobs.put(b"left by a writer killed before its commit")
    kept = set(lib.blobs.hashes()) - {orphan}
    assert lib.gc(grace_s=3600) == (0, 0)  # too young: a live writer may be about to commit it
    count, freed = lib.gc(grace_s=0)
    assert count == 1 and freed > 0 and set(lib.blobs.hashes()) == kept
    assert lib.verify().ok
