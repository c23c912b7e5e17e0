"""Blob store durability: a blob's name is fsynced before a version that needs it can commit.

A power loss after the catalog commit must not lose a blob's directory entry, so every
``put`` (also of a blob already on disk, which a killed writer may have renamed into place
without fsyncing its folders) fsyncs the shard folder and ``blobs/`` (the shard's entry).
The fsyncs are observed by wrapping the real ``_fsync_dir`` (it still runs).
"""

from __future__ import annotations

import hashlib
import os

import pytest

import library.blobs as blobs_module
from library.blobs import BlobStore


@pytest.fixture
def synced_dirs(monkeypatch):
    seen = []
    real = blobs_module._fsync_dir

    def spy(path):
        seen.append(os.path.realpath(path))
        real(path)

    monkeypatch.setattr(blobs_module, "_fsync_dir", spy)
    return seen


def test_new_blob_in_a_new_shard_fsyncs_the_shard_and_blobs_folder(tmp_path, synced_dirs):
    store = BlobStore(tmp_path / "store")
    digest = store.put(b"first blob of its shard")
    assert os.path.realpath(store.path(digest).parent) in synced_dirs
    assert os.path.realpath(store.blobs_dir) in synced_dirs  # the new shard folder's own entry


def test_blob_renamed_by_a_killed_writer_is_made_durable_when_reused(tmp_path, synced_dirs):
    store = BlobStore(tmp_path / "store")
    data = b"renamed into place, then SIGKILL before the folder fsync"
    digest = hashlib.sha256(data).hexdigest()
    final = store.path(digest)
    final.parent.mkdir()  # what the killed writer did: mkdir, write, rename; no fsync of folders
    tmp = store.tmp_dir / "1-dead.tmp"
    tmp.write_bytes(data)
    os.replace(tmp, final)
    assert store.put(data) == digest  # the next writer finds it present and reuses it
    assert os.path.realpath(final.parent) in synced_dirs
    assert os.path.realpath(store.blobs_dir) in synced_dirs


def test_throwaway_store_does_not_fsync(tmp_path, synced_dirs):
    store = BlobStore(tmp_path / "store", durable=False)
    store.put(b"x")
    store.put(b"x")
    assert synced_dirs == []
