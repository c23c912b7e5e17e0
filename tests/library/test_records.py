"""Record format: folders, validation, size limits, format versions, codecs."""

from __future__ import annotations

import dataclasses
import io
import json
import sqlite3
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from demograsp.errors import FormatError, InputError, NotFoundError
from library.codecs import decode_npz, decode_ply, encode_npz, encode_ply, png_size
from library.format import LIMITS
from library.manifest import Manifest
from library.record import Geometry, Grasp
from library.record_codec import encode_record, read_record_dir, write_record_dir
from library.store import Library


def _state(lib):
    return lib.head().number, sorted(lib.blobs.hashes())


def test_record_folder_round_trip(tmp_path, make_record):
    rec = make_record("mug", 2, n_grasps=2)
    folder = write_record_dir(rec, tmp_path / "mug")
    doc = json.loads((folder / "record.json").read_text())
    assert doc["schema"] == "demograsp.library.record/1" and doc["format_version"] == 1
    assert all("file" in g["hand"]["mesh"] for g in doc["grasps"])
    assert encode_record(read_record_dir(folder)).record_id == encode_record(rec).record_id


@pytest.mark.parametrize(
    "damage, match",
    [
        (lambda d, doc: (d / "record.json").write_text("{not json"), "not valid UTF-8 JSON"),
        (lambda d, doc: (d / doc["geometry"]["mesh"]["file"]).unlink(), "missing or not a regular file"),
        (
            lambda d, doc: _set(d, doc, lambda x: x["geometry"]["mesh"].update(file="../../etc/passwd")),
            "plain file name",
        ),
        (lambda d, doc: _set(d, doc, lambda x: x.update(name="../evil")), "object name"),
        (lambda d, doc: _set(d, doc, lambda x: x["grasps"][0].update(kind="pinch")), "grasp kind"),
        (lambda d, doc: _set(d, doc, lambda x: x["grasps"][0].update(T_object_palm=[1] * 16)), "rigid"),
        (lambda d, doc: _set(d, doc, lambda x: x.update(format_version=7)), "newer than this software"),
        (lambda d, doc: _set(d, doc, lambda x: x.pop("geometry")), "missing or malformed field"),
        (lambda d, doc: (d / doc["geometry"]["cloud"]["file"]).write_bytes(b"PK\x03\x04garbage"), "sha256"),
    ],
)
def test_malformed_record_folder_refused_and_nothing_written(tmp_path, make_record, lib, damage, match):
    folder = write_record_dir(make_record("mug", 1), tmp_path / "mug")
    doc = json.loads((folder / "record.json").read_text())
    lib.add(make_record("drill", 2))
    before = _state(lib)
    damage(folder, doc)
    with pytest.raises((FormatError, InputError), match=match):
        lib.add(read_record_dir(folder))
    assert _state(lib) == before


def _set(folder, doc, edit):
    edit(doc)
    (folder / "record.json").write_text(json.dumps(doc))


def test_oversized_record_refused_with_nothing_written(lib, make_record, monkeypatch):
    before = _state(lib)
    monkeypatch.setattr(LIMITS, "max_points", 100)
    with pytest.raises(InputError, match="300 points exceed the limit of 100"):
        make_record("big", 1, n_points=300)
    monkeypatch.undo()
    rec = make_record("big", 1, n_points=2000)
    monkeypatch.setattr(LIMITS, "max_record_bytes", 20_000)
    with pytest.raises(InputError, match="exceed the limit of 20000 bytes"):
        lib.add(rec)
    monkeypatch.setattr(LIMITS, "max_blob_bytes", 1000)
    with pytest.raises(InputError, match="exceeds the blob limit"):
        lib.add(rec)
    assert _state(lib) == before


def test_record_values_validated(make_record, make_grasp):
    rec = make_record("mug", 1)
    g = rec.geometry
    with pytest.raises(InputError, match="normals: expected shape"):
        Geometry(g.vertices_m, g.faces, g.points_m, g.normals[:5])
    with pytest.raises(InputError, match="NaN"):
        Geometry(g.vertices_m, g.faces, np.full((3, 3), np.nan), np.zeros((3, 3)))
    with pytest.raises(InputError, match="face indices out of range"):
        Geometry(g.vertices_m, g.faces + 100, g.points_m, g.normals)
    grasp = make_grasp(1)
    with pytest.raises(InputError, match="opening_m"):
        Grasp(grasp.T_object_palm, 3.0, "side", grasp.hand)
    with pytest.raises(InputError, match="needs 1-256"):
        dataclasses.replace(rec, grasps=())
    with pytest.raises(InputError, match="not a PNG"):
        encode_record(dataclasses.replace(rec, thumbnail_png=b"GIF89a..."))


def test_unknown_format_version_is_an_explicit_error(library_dir, make_record):
    with Library(library_dir) as lib:
        lib.add(make_record("mug", 1))
    info = library_dir / "library.json"
    original = info.read_text()
    info.write_text(json.dumps({**json.loads(original), "format_version": 2}))
    with pytest.raises(FormatError, match="format version 2 is newer than this software reads"):
        Library(library_dir)
    info.write_text(json.dumps({**json.loads(original), "format_version": "x"}))
    with pytest.raises(FormatError, match="unknown library format version 'x'"):
        Library(library_dir)
    info.write_text(original)
    db = sqlite3.connect(library_dir / "catalog.sqlite")
    db.execute("UPDATE meta SET value='9' WHERE key='format_version'")
    db.commit()
    db.close()
    with pytest.raises(FormatError, match="version 9 is newer"):
        Library(library_dir)


def test_open_refuses_missing_or_foreign_folders(tmp_path):
    with pytest.raises(NotFoundError, match="no library at"):
        Library(tmp_path / "absent", create=False)
    (tmp_path / "photos").mkdir()
    (tmp_path / "photos" / "cat.jpg").write_bytes(b"x")
    with pytest.raises(InputError, match="not a library"):
        Library(tmp_path / "photos")


def test_npz_is_deterministic_and_never_unpickles():
    arrays = {"a": np.arange(6, dtype=np.float32).reshape(2, 3), "b": np.array([1, 2], np.int32)}
    assert encode_npz(arrays) == encode_npz(dict(reversed(list(arrays.items()))))
    back = decode_npz(encode_npz(arrays), "t")
    np.testing.assert_array_equal(back["a"], arrays["a"])
    buf = io.BytesIO()
    np.savez(buf, evil=np.array([{"x": 1}], dtype=object))
    with pytest.raises(FormatError, match="unreadable npz|not a stored numeric"):
        decode_npz(buf.getvalue(), "evil.npz")
    with pytest.raises(FormatError, match="exceed the limit"):
        decode_npz(encode_npz({"a": np.zeros(1000)}), "big.npz", max_bytes=100)


def test_ply_reads_binary_and_ascii(make_record):
    g = make_record("mug", 1).geometry
    v, f = decode_ply(encode_ply(g.vertices_m, g.faces), "t")
    np.testing.assert_allclose(v, g.vertices_m, atol=1e-7)
    np.testing.assert_array_equal(f, g.faces)
    ascii_ply = (
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\n"
        b"property double z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
        b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"
    )
    v, f = decode_ply(ascii_ply, "ascii")
    assert v.shape == (3, 3) and f.tolist() == [[0, 1, 2]]
    with pytest.raises(FormatError, match="out of range"):
        decode_ply(ascii_ply.replace(b"3 0 1 2", b"3 0 1 9"), "bad")
    with pytest.raises(FormatError, match="not a PLY"):
        decode_ply(b"solid stl", "stl")
    assert png_size(make_record("mug", 1).thumbnail_png, "t") == (32, 32)


def test_creator_killed_before_linking_library_json_leaves_an_openable_folder(tmp_path, make_record):
    # A creator SIGKILLed between writing its temp library.json and linking it (or one still
    # racing this opener) leaves .library.<pid>.tmp behind; the folder is still a library to be.
    root = tmp_path / "lib"
    root.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    leftover = root / f".library.{int(dead.stdout)}.tmp"
    leftover.write_bytes(b'{"format": "demograsp-lib')  # cut short by the kill
    with Library(root) as lib:
        assert lib.add(make_record("mug", 1)).number == 1
    assert not leftover.exists()  # the dead creator's temp file is cleaned up
    with Library(root, create=False) as lib:
        assert lib.verify().ok


def test_temp_file_names_with_non_ascii_digits_are_not_taken_for_pids(tmp_path, make_record):
    # str.isdigit() accepts "\u00b2" (superscript two), which int() then refuses: opening must not crash.
    root = tmp_path / "lib"
    Library(root).close()
    odd = root / ".library.\u00b2.tmp"
    odd.write_bytes(b"not ours")
    with Library(root) as lib:
        assert lib.add(make_record("mug", 1)).number == 1
    assert odd.exists()  # not a creator's temp file: left alone


def test_creator_killed_before_the_catalog_existed_opens_for_reading(tmp_path):
    # Killed after linking library.json but before initialising the catalog: a read-only open
    # (`library list`) must recover like a writing one instead of calling the folder foreign.
    root = tmp_path / "lib"
    Library(root).close()
    for suffix in ("", "-wal", "-shm"):
        (root / f"catalog.sqlite{suffix}").unlink(missing_ok=True)
    with Library(root, create=False) as lib:
        assert lib.head().number == 0 and lib.list() == []
        assert lib.verify().ok


def test_deeply_nested_json_is_a_format_error_not_a_crash(tmp_path):
    nested = b'{"schema": ' + b"[" * 100_000 + b"]" * 100_000 + b"}"
    folder = tmp_path / "rec"
    folder.mkdir()
    (folder / "record.json").write_bytes(nested)
    with pytest.raises(FormatError, match="nested too deeply"):
        read_record_dir(folder)
    with pytest.raises(FormatError, match="nested too deeply"):
        Manifest.from_bytes(nested)  # what a remote reader parses from a peer


def test_npz_declaring_a_huge_array_is_refused_before_allocating():
    # A few bytes whose .npy header declares 8 TB: np.load would try to allocate it first.
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)})
    member = io.BytesIO()
    with zipfile.ZipFile(member, "w") as zf:
        zf.writestr("points_m.npy", header.getvalue() + bytes(64))
    with pytest.raises(FormatError, match="declares shape"):
        decode_npz(member.getvalue(), "hostile cloud")
    good = encode_npz({"a": np.zeros((0, 3), np.float32), "b": np.arange(5, dtype=np.int64)})
    assert decode_npz(good, "good")["b"].tolist() == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("fmt, body", [("ascii", b"0 0 0 1 1 1 2 2 2\n"), ("binary_little_endian", bytes(24))])
def test_ply_with_a_negative_element_count_is_refused(fmt, body):
    data = (
        f"ply\nformat {fmt} 1.0\nelement vertex -1\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    ).encode() + body
    with pytest.raises(FormatError, match="negative count"):
        decode_ply(data, "hostile mesh")


def test_colours_camera_pose_and_provenance_round_trip(tmp_path, make_record):
    base = make_record("cube", seed=2)
    rng = np.random.default_rng(0)
    colors = rng.integers(0, 255, (len(base.geometry.points_m), 3), dtype=np.uint8)
    T = np.eye(4)
    T[:3, 3] = [0.01, -0.02, 0.5]
    record = dataclasses.replace(
        base,
        geometry=dataclasses.replace(base.geometry, colors=colors),
        T_camera0_object=T,
        provenance={"masks": "segmenter", "completion": {"ran": False}},
    )
    with Library(tmp_path / "lib") as lib:
        lib.add(record)
        back = lib.checkout().record("cube")
    assert np.array_equal(back.geometry.colors, colors)
    assert np.allclose(back.T_camera0_object, T) and back.provenance["completion"] == {"ran": False}
    plain = make_record("plain")
    assert plain.T_camera0_object is None and plain.geometry.colors is None  # both optional
    with pytest.raises(InputError, match="T_camera0_object"):
        dataclasses.replace(base, T_camera0_object=np.diag([1.0, 1.0, -1.0, 2.0]))
    with pytest.raises(InputError, match="colors"):
        dataclasses.replace(base.geometry, colors=colors[:3])


def test_observed_marks_round_trip_and_pick_the_seen_surface(tmp_path, make_record):
    base = make_record("cube", seed=3)
    g = base.geometry
    observed = np.arange(len(g.points_m)) % 3 != 0  # every third point "added by completion"
    record = dataclasses.replace(base, geometry=dataclasses.replace(g, observed=observed))
    with Library(tmp_path / "lib") as lib:
        lib.add(record)
        back = lib.checkout().record("cube").geometry
    assert back.observed.dtype == bool and np.array_equal(back.observed, observed)
    points, normals = back.observed_cloud()
    assert np.array_equal(points, g.points_m[observed]) and np.array_equal(normals, g.normals[observed])
    assert g.observed is None and g.observed_cloud()[0] is g.points_m  # unmarked: every point was seen
    with pytest.raises(InputError, match="observed"):
        dataclasses.replace(g, observed=observed[:-1])
    with pytest.raises(InputError, match="observed"):
        dataclasses.replace(g, observed=np.full(len(g.points_m), 2, np.uint8))
