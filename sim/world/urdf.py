"""The geometry of a single-body URDF: its base link's visual and collision elements.

Only what object models need is read (meshes and primitive shapes with their origin
and scale); articulated robots are loaded by PyBullet directly. Parsing uses
``xml.etree`` so a damaged file gives a :class:`~demograsp.errors.FormatError`
naming it instead of a PyBullet crash.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from demograsp.errors import FormatError
from demograsp.geometry import origin_matrix, rpy_matrix

__all__ = ["UrdfGeometry", "UrdfLink", "read_base_link", "rpy_matrix", "origin_matrix"]


@dataclass(frozen=True)
class UrdfGeometry:
    """One ``<visual>`` or ``<collision>`` element of a link.

    Attributes:
        kind: "mesh", "box", "sphere" or "cylinder".
        T_link_geometry: 4x4 pose of the geometry in the link frame (the element's <origin>).
        mesh_path: absolute mesh file for kind "mesh", else None.
        scale: per-axis mesh scale from ``<mesh scale=...>`` (1, 1, 1 when absent).
        size_m: box size (x, y, z) for "box"; (radius,) for "sphere"; (radius, length) for "cylinder".
        rgba: the element's material colour, if it gives one inline.
    """

    kind: str
    T_link_geometry: np.ndarray
    mesh_path: Path | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    size_m: tuple[float, ...] = ()
    rgba: tuple[float, float, float, float] | None = None


@dataclass(frozen=True)
class UrdfLink:
    """The base link of a URDF file: its name, visuals and collisions."""

    urdf_path: Path
    name: str
    visuals: tuple[UrdfGeometry, ...]
    collisions: tuple[UrdfGeometry, ...]
    mass_kg: float | None


def _floats(text: str | None, count: int, default: tuple[float, ...] | None, where: str) -> tuple[float, ...]:
    """Parse ``count`` space-separated numbers; a missing attribute gives ``default`` (None: required)."""
    if text is None:
        if default is None:
            raise FormatError(f"{where}: missing a required attribute of {count} number(s)")
        return default
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        raise FormatError(f"{where}: expected {count} numbers, got {text!r}") from None
    if len(values) == 1 and count == 3:  # some exporters write scale="0.7"
        values = values * 3
    if len(values) != count:
        raise FormatError(f"{where}: expected {count} numbers, got {text!r}")
    return values


def _geometry(element: ET.Element, urdf_path: Path) -> UrdfGeometry | None:
    where = f"{urdf_path} <{element.tag}>"
    origin = element.find("origin")
    T = origin_matrix(
        _floats(origin.get("xyz") if origin is not None else None, 3, (0.0, 0.0, 0.0), where),
        _floats(origin.get("rpy") if origin is not None else None, 3, (0.0, 0.0, 0.0), where),
    )
    colour = element.find("material/color")
    rgba = _floats(colour.get("rgba"), 4, (1.0, 1.0, 1.0, 1.0), where) if colour is not None else None
    shape = element.find("geometry/*")
    if shape is None:
        raise FormatError(f"{where}: has no <geometry> shape")
    if shape.tag == "mesh":
        filename = shape.get("filename")
        if not filename:
            raise FormatError(f"{where}: <mesh> has no filename")
        if filename.startswith("package://") or filename.startswith("file://"):
            filename = filename.split("://", 1)[1]
        mesh_path = Path(filename) if Path(filename).is_absolute() else urdf_path.parent / filename
        scale = _floats(shape.get("scale"), 3, (1.0, 1.0, 1.0), where)
        return UrdfGeometry("mesh", T, mesh_path=mesh_path, scale=scale, rgba=rgba)
    if shape.tag == "box":
        return UrdfGeometry("box", T, size_m=_floats(shape.get("size"), 3, None, where), rgba=rgba)
    if shape.tag == "sphere":
        return UrdfGeometry("sphere", T, size_m=_floats(shape.get("radius"), 1, None, where), rgba=rgba)
    if shape.tag == "cylinder":
        radius = _floats(shape.get("radius"), 1, None, where)
        length = _floats(shape.get("length"), 1, None, where)
        return UrdfGeometry("cylinder", T, size_m=radius + length, rgba=rgba)
    raise FormatError(f"{where}: unsupported geometry <{shape.tag}> (use mesh, box, sphere or cylinder)")


def read_base_link(urdf_path: Path) -> UrdfLink:
    """Parse a URDF file and return its base (root) link.

    Raises:
        FormatError: the file is missing, is not XML, or has no usable link.
    """
    urdf_path = Path(urdf_path)
    try:
        root = ET.parse(urdf_path).getroot()
    except FileNotFoundError:
        raise FormatError(f"{urdf_path}: URDF file not found") from None
    except (ET.ParseError, OSError, UnicodeDecodeError) as exc:
        raise FormatError(f"{urdf_path}: not a readable URDF ({exc}); fix or replace the file") from None
    if root.tag != "robot":
        raise FormatError(f"{urdf_path}: root element is <{root.tag}>, expected <robot>")
    links = root.findall("link")
    if not links:
        raise FormatError(f"{urdf_path}: has no <link>")
    children = {j.find("child").get("link") for j in root.findall("joint") if j.find("child") is not None}
    base = next((link for link in links if link.get("name") not in children), links[0])
    mass = base.find("inertial/mass")
    mass_kg = _floats(mass.get("value"), 1, None, f"{urdf_path} <mass>")[0] if mass is not None else None
    visuals = tuple(g for g in (_geometry(e, urdf_path) for e in base.findall("visual")) if g is not None)
    collisions = tuple(g for g in (_geometry(e, urdf_path) for e in base.findall("collision")) if g is not None)
    return UrdfLink(urdf_path, base.get("name", ""), visuals, collisions, mass_kg)
