"""Graspable objects by name: a few PyBullet built-ins and any folder of URDF models.

An object is an :class:`ObjectSpec` (a URDF plus a scale). Specs come from two
registries: :func:`builtin_objects` (objects that ship with ``pybullet_data``, rewritten
at hand size into a cache folder, see ``sim/builtins.py``) and :func:`folder_objects`
(``<root>/<Name>/model.urdf``, e.g. the shared YCB models). The object frame is the
URDF base-link frame; "z up" in it is the object's natural resting pose.
"""

from __future__ import annotations

import colorsys
import difflib
import zlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from demograsp.errors import FormatError, NotFoundError
from demograsp.geometry import pose_matrix, quaternion_xyzw
from sim.world.builtins import builtin_specs
from sim.world.spec import MODEL_FILENAME, ObjectSpec, load_mesh_file
from sim.world.urdf import UrdfGeometry, read_base_link

__all__ = [
    "ObjectSpec",
    "builtin_objects",
    "folder_objects",
    "resolve_object",
    "object_mesh",
    "load_object",
    "object_pose",
    "set_object_pose",
    "object_colour",
    "MODEL_FILENAME",
]


def builtin_objects() -> dict[str, ObjectSpec]:
    """The built-in objects (from ``pybullet_data``, scaled to hand size), by name."""
    return builtin_specs()


def folder_objects(root: Path) -> dict[str, ObjectSpec]:
    """The objects of a folder laid out as ``<root>/<Name>/model.urdf``, by folder name.

    Raises:
        NotFoundError: ``root`` is not a folder or holds no ``<Name>/model.urdf``.
    """
    root = Path(root).expanduser()
    if not root.is_dir():
        raise NotFoundError(f"object folder {root} does not exist; pass a folder holding <Name>/{MODEL_FILENAME}")
    specs = {
        d.name: ObjectSpec(d.name, (d / MODEL_FILENAME).resolve(), 1.0, "folder")
        for d in sorted(root.iterdir())
        if (d / MODEL_FILENAME).is_file()
    }
    if not specs:
        raise NotFoundError(f"object folder {root} holds no objects: expected subfolders <Name>/{MODEL_FILENAME}")
    return specs


def resolve_object(name: str, object_dirs: Sequence[Path] = ()) -> ObjectSpec:
    """Find an object by name among the built-ins and then the given folders.

    Raises:
        NotFoundError: no such object; the message lists the known names and where they come from.
    """
    sources = [("built-in", builtin_objects())] + [(str(d), folder_objects(d)) for d in object_dirs]
    for _, specs in sources:
        if name in specs:
            return specs[name]
    known = [n for _, specs in sources for n in specs]
    close = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
    hint = f" Did you mean {', '.join(close)}?" if close else ""
    listing = "; ".join(f"{where}: {', '.join(specs)}" for where, specs in sources)
    raise NotFoundError(
        f"unknown object {name!r}.{hint} Known objects ({listing}). "
        f"To use your own models pass --object-dir DIR with subfolders <Name>/{MODEL_FILENAME}."
    )


def _geometry_mesh(geometry: UrdfGeometry):
    """One URDF geometry as a trimesh in the link frame (scale and origin applied)."""
    import trimesh

    if geometry.kind == "mesh":
        mesh = load_mesh_file(geometry.mesh_path)
        mesh.apply_scale(np.asarray(geometry.scale, dtype=float))
    elif geometry.kind == "box":
        mesh = trimesh.creation.box(extents=geometry.size_m)
    elif geometry.kind == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=geometry.size_m[0])
    else:
        mesh = trimesh.creation.cylinder(radius=geometry.size_m[0], height=geometry.size_m[1])
    mesh.apply_transform(geometry.T_link_geometry)
    return mesh


def object_mesh(spec: ObjectSpec, collision: bool = False):
    """The object's visual mesh in the object (URDF base link) frame, in metres.

    The URDF ``<mesh scale>``, the visual ``<origin>`` and ``spec.global_scaling`` are
    all applied. ``collision=True`` returns the collision geometry instead.

    Raises:
        FormatError: the URDF or a mesh it references is unreadable.
    """
    import trimesh

    link = read_base_link(spec.urdf_path)
    geometries = link.collisions if collision else link.visuals
    if not geometries:
        kind = "collision" if collision else "visual"
        raise FormatError(f"{spec.urdf_path}: base link {link.name!r} has no {kind} geometry")
    meshes = [_geometry_mesh(g) for g in geometries]
    mesh = meshes[0] if len(meshes) == 1 else trimesh.util.concatenate(meshes)
    if spec.global_scaling != 1.0:
        mesh.apply_scale(spec.global_scaling)
    return mesh


def _validate(spec: ObjectSpec) -> bool:
    """Check the URDF and every mesh it uses can be read; returns whether its visual is textured."""
    link = read_base_link(spec.urdf_path)
    if not link.collisions:
        raise FormatError(f"{spec.urdf_path}: base link {link.name!r} has no <collision>; the object cannot be grasped")
    for geometry in link.visuals + link.collisions:
        if geometry.kind == "mesh":
            load_mesh_file(geometry.mesh_path)
    return any(g.kind == "mesh" and _has_texture(g.mesh_path) for g in link.visuals)


def _has_texture(mesh_path: Path) -> bool:
    """Whether an OBJ's material library names a texture image that exists."""
    if mesh_path.suffix.lower() != ".obj":
        return False
    try:
        with open(mesh_path, encoding="utf-8", errors="replace") as f:
            libraries = [line.split(None, 1)[1].strip() for line in f if line.startswith("mtllib ")]
        for library in libraries:
            for line in (mesh_path.parent / library).read_text(encoding="utf-8", errors="replace").splitlines():
                parts = line.split()
                if parts and parts[0] == "map_Kd" and (mesh_path.parent / parts[-1]).is_file():
                    return True
    except OSError:
        return False
    return False


def object_colour(name: str) -> tuple[float, float, float, float]:
    """A deterministic, distinct-looking RGBA colour for an object name (for untextured models)."""
    hue = (zlib.crc32(name.encode("utf-8")) % 360) / 360.0
    return (*colorsys.hsv_to_rgb(hue, 0.6, 0.85), 1.0)


def _pose_tuple(T: np.ndarray) -> tuple[list[float], list[float]]:
    return list(map(float, T[:3, 3])), list(map(float, quaternion_xyzw(T)))


def _T_link_inertial(client: int, body_id: int) -> np.ndarray:
    import pybullet as p

    info = p.getDynamicsInfo(body_id, -1, physicsClientId=client)
    return pose_matrix(info[3], info[4])


def object_pose(client: int, body_id: int) -> np.ndarray:
    """Current T_world_object of a loaded object (its URDF base-link frame, not the COM)."""
    import pybullet as p

    # PyBullet reports the base's inertial frame; undo the URDF <inertial><origin>
    T_world_inertial = pose_matrix(*p.getBasePositionAndOrientation(body_id, physicsClientId=client))
    return T_world_inertial @ np.linalg.inv(_T_link_inertial(client, body_id))


def set_object_pose(client: int, body_id: int, T_world_object: np.ndarray) -> None:
    """Teleport a loaded object so its base-link frame is at ``T_world_object`` (velocity zeroed)."""
    import pybullet as p

    position, quaternion = _pose_tuple(np.asarray(T_world_object) @ _T_link_inertial(client, body_id))
    p.resetBasePositionAndOrientation(body_id, position, quaternion, physicsClientId=client)
    p.resetBaseVelocity(body_id, [0, 0, 0], [0, 0, 0], physicsClientId=client)


def load_object(client: int, spec: ObjectSpec, T_world_object: np.ndarray) -> int:
    """Load an object into a PyBullet world with its base-link frame at ``T_world_object``.

    Untextured models get the deterministic colour :func:`object_colour` so renders
    tell objects apart.

    Returns:
        The PyBullet body unique id.

    Raises:
        FormatError: the URDF or one of its meshes cannot be read.
    """
    import pybullet as p

    textured = _validate(spec)
    position, quaternion = _pose_tuple(np.asarray(T_world_object, dtype=float))
    try:
        body_id = p.loadURDF(
            str(spec.urdf_path), position, quaternion, globalScaling=spec.global_scaling, physicsClientId=client
        )
    except p.error as exc:
        raise FormatError(f"{spec.urdf_path}: PyBullet cannot load it ({exc})") from None
    if spec.source == "folder" and not textured:
        p.changeVisualShape(body_id, -1, rgbaColor=object_colour(spec.name), physicsClientId=client)
    return body_id
