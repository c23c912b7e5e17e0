"""URDF text of the simulated HSR, generated from :mod:`demograsp.hsr.kinematics`.

The joints (origins, axes, limits, speeds) come from :data:`demograsp.hsr.kinematics.JOINTS` and
the geometry (boxes, cylinders, spheres) from :data:`demograsp.hsr.geometry.LINK_SHAPES`; this
module only adds masses per link. The
text is written once per content hash into a cache folder and loaded from there, so the
numbers live in one place and a changed model never reuses a stale file.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from demograsp.hsr.geometry import LINK_SHAPES, Shape
from demograsp.hsr.kinematics import JOINTS

__all__ = ["Shape", "LINK_SHAPES", "LINK_MASSES_KG", "urdf_text", "urdf_path"]


LINK_MASSES_KG: dict[str, float] = {
    "world": 0.0,
    "base_link": 40.0,
    "torso_lift_link": 3.4,
    "head_pan_link": 0.57,
    "head_tilt_link": 2.1,
    "arm_lift_link": 1.3,
    "arm_flex_link": 1.3,
    "arm_roll_link": 0.25,
    "wrist_flex_link": 0.68,
    "wrist_ft_sensor_mount_link": 0.3,
    "wrist_roll_link": 0.46,
    "hand_palm_link": 0.3,
    "hand_l_proximal_link": 0.05,
    "hand_r_proximal_link": 0.05,
    "hand_l_distal_link": 0.03,
    "hand_r_distal_link": 0.03,
}
_DEFAULT_MASS_KG = 0.01  # frames and virtual links: light but not massless (PyBullet needs mass)


def _fmt(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def _geometry(shape: Shape) -> str:
    if shape.kind == "box":
        return f'<box size="{_fmt(shape.size)}"/>'
    if shape.kind == "cylinder":
        return f'<cylinder radius="{shape.size[0]:.6g}" length="{shape.size[1]:.6g}"/>'
    return f'<sphere radius="{shape.size[0]:.6g}"/>'


def _inertia(shape: Shape | None, mass: float) -> tuple[float, float, float]:
    """Diagonal inertia of a solid primitive (a floor keeps tiny links numerically stable)."""
    if shape is None:
        return (1e-5, 1e-5, 1e-5)
    if shape.kind == "box":
        x, y, z = shape.size
        d = (y * y + z * z, x * x + z * z, x * x + y * y)
        values = tuple(mass * v / 12.0 for v in d)
    elif shape.kind == "cylinder":
        r, h = shape.size
        values = (mass * (3 * r * r + h * h) / 12, mass * (3 * r * r + h * h) / 12, mass * r * r / 2)
    else:
        values = (0.4 * mass * shape.size[0] ** 2,) * 3
    return tuple(max(v, 1e-5) for v in values)


def _link(name: str) -> str:
    shapes = LINK_SHAPES.get(name, ())
    mass = LINK_MASSES_KG.get(name, _DEFAULT_MASS_KG)
    com = shapes[0].xyz if shapes else (0.0, 0.0, 0.0)
    ixx, iyy, izz = _inertia(shapes[0] if shapes else None, mass)
    parts = [f'  <link name="{name}">']
    parts.append(
        f'    <inertial><origin xyz="{_fmt(com)}"/><mass value="{mass:.6g}"/>'
        f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/></inertial>'
    )
    for i, shape in enumerate(shapes):
        parts.append(
            f'    <visual><origin xyz="{_fmt(shape.xyz)}"/><geometry>{_geometry(shape)}</geometry>'
            f'<material name="{name}_{i}"><color rgba="{_fmt(shape.rgba)}"/></material></visual>'
        )
        if shape.collide:
            parts.append(
                f'    <collision><origin xyz="{_fmt(shape.xyz)}"/><geometry>{_geometry(shape)}</geometry></collision>'
            )
    parts.append("  </link>")
    return "\n".join(parts)


def urdf_text() -> str:
    """The complete URDF of the simulated HSR."""
    links = ["world"] + [j.child for j in JOINTS]
    parts = ['<?xml version="1.0"?>', '<robot name="hsrb4s_demograsp">']
    parts += [_link(name) for name in links]
    for j in JOINTS:
        parts.append(f'  <joint name="{j.name}" type="{j.kind}">')
        parts.append(f'    <parent link="{j.parent}"/><child link="{j.child}"/>')
        parts.append(f'    <origin xyz="{_fmt(j.xyz)}" rpy="{_fmt(j.rpy)}"/>')
        if j.kind != "fixed":
            parts.append(f'    <axis xyz="{_fmt(j.axis)}"/>')
            parts.append(
                f'    <limit lower="{j.lower:.6g}" upper="{j.upper:.6g}" effort="{j.effort:.6g}" '
                f'velocity="{j.velocity:.6g}"/>'
            )
        parts.append("  </joint>")
    parts.append("</robot>")
    return "\n".join(parts) + "\n"


def urdf_path(cache_dir: Path | None = None) -> Path:
    """Write the URDF (once per content) and return its path.

    Args:
        cache_dir: where to write; defaults to ``<user cache>/robots`` (see
            :func:`sim.world.builtins.cache_dir`). Not ``<tmp>/demograsp``: a folder of that name
            in the current directory would shadow the ``demograsp`` package.
    """
    text = urdf_text()
    digest = hashlib.sha1(text.encode()).hexdigest()[:12]
    if cache_dir is None:
        from sim.world.builtins import cache_dir as user_cache

        cache_dir = user_cache() / "robots"
    folder = Path(cache_dir)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"hsrb4s_{digest}.urdf"
    if not path.exists():
        tmp = path.with_suffix(f".{id(text)}.tmp")
        tmp.write_text(text)
        tmp.replace(path)  # atomic: parallel test workers never read a half-written file
    return path
