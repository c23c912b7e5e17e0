"""Where taught records go: a local library folder, or a library served over zenoh.

Both answer the same two calls, so the teacher (CLI or service) does not care which:
``view()`` (the head version: names, records) and ``add(record, message)`` (a new version).
A second demonstration of a known object joins the stored record (:mod:`teacher.merge`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from demograsp.errors import InputError

__all__ = ["LocalStore", "RemoteStore", "open_local_store", "commit"]


class LocalStore:
    """A library folder on this machine (created on the first commit, never by a failed teaching)."""

    def __init__(self, root: Path):
        from library.format import LIBRARY_INFO_PATH
        from library.store import Library

        self.root = Path(root).expanduser()
        # A bad library fails before any work, and a failed teaching creates no library folder.
        if (self.root / LIBRARY_INFO_PATH).is_file():
            Library(self.root, create=False).close()
        elif self.root.exists() and (not self.root.is_dir() or any(self.root.iterdir())):
            raise InputError(f"--library {self.root}: exists and is not a library; choose another folder")
        self._library = None

    def _open(self):
        from library.store import Library

        if self._library is None:
            self._library = Library(self.root)
        return self._library

    def view(self):
        return self._open().checkout()

    def add(self, record, message: str = ""):
        return self._open().add(record, message=message)

    def record_id(self, number: int, name: str) -> str:
        return self._open().checkout(number).record_id(name)

    def close(self) -> None:
        if self._library is not None:
            self._library.close()
            self._library = None


def open_local_store(root: Path) -> LocalStore:
    return LocalStore(root)


class RemoteStore:
    """A library served by ``demograsp library serve``, written through its ``add`` queryable."""

    def __init__(self, session, cache_dir: Path, namespace: str):
        from library.remote import RemoteLibrary

        self.remote = RemoteLibrary(session, cache_dir, namespace)

    def view(self):
        self.remote.sync()
        return self.remote.view()

    def add(self, record, message: str = ""):
        return self.remote.add(record, message)

    def record_id(self, number: int, name: str) -> str:
        self.remote.sync(number)
        return self.remote.view().record_id(name)

    def close(self) -> None:
        self.remote.close()


def commit(result, store, config, message: str):
    """Store a teaching result: a new record, or the new grasp joining a stored one. Sets the
    result's version and record id.
    """
    import dataclasses

    from teacher.merge import align_to_stored, regrasp

    record = result.record
    head = store.view()
    if record.name in head:
        stored = head.record(record.name)
        g, s = record.geometry, stored.geometry
        new_points, new_normals = g.points_m, g.normals
        if result.completion is not None and result.observed_points is not None:
            # what this demonstration saw must lie on the stored shape, not what completion made of it
            T_object_model = np.linalg.inv(result.T_model_object)
            new_points = result.observed_points @ T_object_model[:3, :3].T + T_object_model[:3, 3]
            new_normals = result.observed_normals @ T_object_model[:3, :3].T
        # and it is checked against what the stored record's demonstrations saw, never its completed part:
        # another object's surface lying on filled-in volume would pass for the stored object
        stored_points, stored_normals = s.observed_cloud()
        alignment = align_to_stored(new_points, new_normals, stored_points, stored_normals, record.name, config.merge)
        T_camera0_stored = None
        if record.T_camera0_object is not None:
            T_camera0_stored = record.T_camera0_object @ np.linalg.inv(alignment.T_stored_new)
        record = dataclasses.replace(
            record, geometry=s, grasps=regrasp(record, alignment.T_stored_new), T_camera0_object=T_camera0_stored
        )
        result.record, result.alignment = record, alignment
    info = store.add(record, message)
    result.version = info.number
    result.record_id = store.record_id(info.number, record.name)
    return result
