"""Built-in objects: meshes that ship with ``pybullet_data``, rewritten at hand size.

The original URDFs have placeholder physics (unit inertia, 1 kg mugs) and arbitrary
frames, so each object gets a derived URDF in the cache folder (never an edit of
``pybullet_data``): the mesh scaled to hand size, turned upright, its object frame at
the bottom centre of its bounding box (z up), and a plausible mass, inertia and friction.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from demograsp.geometry import rpy_matrix
from sim.world.spec import ObjectSpec, load_mesh_file

__all__ = ["BuiltinObject", "BUILTIN_OBJECTS", "builtin_specs", "cache_dir", "derived_urdf"]


@dataclass(frozen=True)
class BuiltinObject:
    """Recipe for one built-in object.

    Attributes:
        visual_mesh: mesh file relative to ``pybullet_data``.
        collision_mesh: collision mesh relative to ``pybullet_data``; None = a box of the visual bounds.
        scale: uniform scale applied to both meshes (their units are arbitrary).
        rpy_upright: rotation (URDF roll, pitch, yaw) taking the mesh to its resting pose, z up.
        mass_kg: mass.
        friction: lateral friction coefficient.
        rgba: visual colour (multiplies the texture where the mesh has one).
    """

    visual_mesh: str
    collision_mesh: str | None
    scale: float
    rpy_upright: tuple[float, float, float]
    mass_kg: float
    friction: float
    rgba: tuple[float, float, float, float]


# Sizes after scaling (x, y, z, metres) are listed in docs/objects-and-scenes.md. (The teddy
# from pybullet_data is left out: its convex pieces tip over and sink into the table.)
BUILTIN_OBJECTS: dict[str, BuiltinObject] = {
    "mug": BuiltinObject("objects/mug.obj", "objects/mug_col.obj", 1.0, (0.0, 0.0, 0.0), 0.25, 1.0, (0.8, 0.2, 0.2, 1)),
    "duck": BuiltinObject("duck.obj", "duck_vhacd.obj", 0.05, (math.pi / 2, 0.0, 0.0), 0.1, 0.9, (1.0, 1.0, 0.4, 1)),
    "block": BuiltinObject("cube.obj", None, 0.06, (0.0, 0.0, 0.0), 0.15, 0.9, (0.2, 0.4, 0.9, 1)),
    "lego": BuiltinObject("lego/lego.obj", None, 0.25, (math.pi / 2, 0.0, 0.0), 0.12, 0.9, (0.95, 0.75, 0.1, 1)),
}


def cache_dir() -> Path:
    """Where derived files go: ``$DEMOGRASP_CACHE`` or the platform's user cache folder."""
    env = os.environ.get("DEMOGRASP_CACHE")
    if env:
        return Path(env)
    from platformdirs import user_cache_path

    return user_cache_path("demograsp", appauthor=False)


def _fmt(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def derived_urdf(name: str, recipe: BuiltinObject, data_dir: Path) -> str:
    """URDF text for one built-in: upright, frame at bottom centre, hand-size, real inertia."""
    visual = data_dir / recipe.visual_mesh
    R = rpy_matrix(recipe.rpy_upright)
    vertices = np.asarray(load_mesh_file(visual).vertices) * recipe.scale @ R.T
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    extents = hi - lo
    # shift so the bounding box is centred in x, y and rests on z = 0
    offset = -np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    origin = f'<origin xyz="{_fmt(offset)}" rpy="{_fmt(recipe.rpy_upright)}"/>'
    scale = _fmt([recipe.scale] * 3)
    if recipe.collision_mesh is None:
        collision = (
            f'<origin xyz="0 0 {extents[2] / 2:.6g}" rpy="0 0 0"/><geometry><box size="{_fmt(extents)}"/></geometry>'
        )
    else:
        mesh = data_dir / recipe.collision_mesh
        collision = f'{origin}<geometry><mesh filename="{mesh}" scale="{scale}"/></geometry>'
    # solid box inertia about the bounding-box centre: a fair stand-in for these shapes
    m = recipe.mass_kg
    ex, ey, ez = extents
    ixx, iyy, izz = m * (ey**2 + ez**2) / 12, m * (ex**2 + ez**2) / 12, m * (ex**2 + ey**2) / 12
    return f"""<?xml version="1.0"?>
<!-- derived by demograsp (sim/world) from {visual}; do not edit -->
<robot name="{name}">
  <link name="base_link">
    <contact><lateral_friction value="{recipe.friction}"/><rolling_friction value="0.0005"/>
      <spinning_friction value="0.001"/></contact>
    <inertial><origin xyz="0 0 {ez / 2:.6g}" rpy="0 0 0"/><mass value="{m}"/>
      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/></inertial>
    <visual>{origin}<geometry><mesh filename="{visual}" scale="{scale}"/></geometry>
      <material name="{name}"><color rgba="{_fmt(recipe.rgba)}"/></material></visual>
    <collision>{collision}</collision>
  </link>
</robot>
"""


@functools.cache
def _write_all(target: Path) -> tuple[tuple[str, Path], ...]:
    import pybullet_data

    data_dir = Path(pybullet_data.getDataPath())
    target.mkdir(parents=True, exist_ok=True)
    written = []
    for name, recipe in BUILTIN_OBJECTS.items():
        text = derived_urdf(name, recipe, data_dir)
        path = target / f"{name}.urdf"
        if not path.is_file() or path.read_text() != text:
            # write-then-rename so concurrent test workers never read half a file
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(text)
            os.replace(tmp, path)
        written.append((name, path))
    return tuple(written)


def builtin_specs():
    """ObjectSpecs of the built-ins, writing their derived URDFs on first use."""
    target = cache_dir() / "builtin_objects"
    written = _write_all(target)
    if not all(path.is_file() for _, path in written):  # the cache was cleaned while we ran
        _write_all.cache_clear()
        written = _write_all(target)
    return {name: ObjectSpec(name, path, 1.0, "builtin") for name, path in written}
