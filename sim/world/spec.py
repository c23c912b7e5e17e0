"""How an object is loaded (:class:`ObjectSpec`) and how its mesh files are read."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from demograsp.errors import FormatError

__all__ = ["ObjectSpec", "MODEL_FILENAME", "load_mesh_file"]

MODEL_FILENAME = "model.urdf"


@dataclass(frozen=True)
class ObjectSpec:
    """How to load one object.

    Attributes:
        name: registry name, e.g. "mug", "YcbMustardBottle".
        urdf_path: the URDF file; its mesh paths are relative to it (or absolute).
        global_scaling: passed to ``p.loadURDF(globalScaling=...)``; 1.0 for folder
            objects, whose URDF ``<mesh scale>`` already applies.
        source: "builtin" or "folder".
    """

    name: str
    urdf_path: Path
    global_scaling: float = 1.0
    source: str = "folder"


_MESH_CACHE: dict[tuple[str, int, int], object] = {}


def load_mesh_file(path: Path):
    """A mesh file as trimesh (cached on path, size, mtime); FormatError if unreadable or empty."""
    import trimesh

    try:
        stat = path.stat()
    except OSError:
        raise FormatError(f"mesh file {path} is missing; the URDF references it") from None
    key = (str(path), stat.st_size, stat.st_mtime_ns)
    if key not in _MESH_CACHE:
        try:
            # materials are not needed for geometry and their textures are slow to read
            mesh = trimesh.load(str(path), force="mesh", skip_materials=True)
        except Exception as exc:  # trimesh raises many unrelated types on bad input
            raise FormatError(f"mesh file {path} is not readable ({type(exc).__name__}: {exc})") from None
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.vertices) == 0 or len(mesh.faces) == 0:
            raise FormatError(f"mesh file {path} holds no triangles; re-export it as OBJ/STL")
        _MESH_CACHE[key] = mesh
    return _MESH_CACHE[key].copy()
