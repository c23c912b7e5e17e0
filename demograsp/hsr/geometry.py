"""The HSR's collision geometry: simple primitives (boxes, cylinders, spheres) per link.

The robot's own model, like :mod:`demograsp.hsr.kinematics`: the simulator builds its URDF
from it (:mod:`sim.robot.hsr_urdf`), and the grasper samples points on the arm's shapes to
check a whole-body IK solution against the table and the other objects it sees, so both
sides check the same body.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demograsp.hsr.kinematics import BASE_HEIGHT_M, BASE_RADIUS_M

__all__ = ["Shape", "LINK_SHAPES", "surface_points"]


@dataclass(frozen=True)
class Shape:
    """A primitive on a link: kind "box" (size x y z), "cylinder" (radius, length, along z) or "sphere" (radius)."""

    kind: str
    size: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.85, 0.85, 0.85, 1.0)
    collide: bool = True


_WHITE = (0.92, 0.92, 0.92, 1.0)
_GREY = (0.35, 0.35, 0.38, 1.0)
_DARK = (0.12, 0.12, 0.14, 1.0)
_PAD = (0.15, 0.15, 0.15, 1.0)


def _finger(side: float) -> dict[str, tuple[Shape, ...]]:
    """Proximal and distal shapes of one finger; ``side`` is +1 for the left finger, -1 for the right.

    The distal box's inner face lies on the fingertip frame's y (0.01865 m inwards), so the
    pads are what touches an object; they span the distal link from its joint to the tip.
    """
    name = "l" if side > 0 else "r"
    inner_y = 0.01865 * side
    outer_y = -0.006 * side
    return {
        f"hand_{name}_proximal_link": (Shape("box", (0.02, 0.012, 0.07), (0.01675, 0.0, 0.035), _GREY),),
        f"hand_{name}_distal_link": (
            Shape("box", (0.025, abs(inner_y - outer_y), 0.045), (0.01675, (inner_y + outer_y) / 2, 0.0225), _PAD),
        ),
    }


# Geometry in each link's own frame. The head box stays below and behind the camera so the
# head camera's view of the table is not blocked.
LINK_SHAPES: dict[str, tuple[Shape, ...]] = {
    "base_link": (
        Shape("cylinder", (BASE_RADIUS_M, BASE_HEIGHT_M - 0.02), (0, 0, 0.02 + (BASE_HEIGHT_M - 0.02) / 2), _WHITE),
        Shape("box", (0.14, 0.16, 0.46), (-0.05, 0.0, BASE_HEIGHT_M + 0.23), _WHITE),
    ),
    "torso_lift_link": (Shape("box", (0.12, 0.14, 0.08), (-0.04, 0.0, -0.05), _WHITE),),
    "head_pan_link": (Shape("cylinder", (0.05, 0.03), (0.0, 0.0, 0.0), _DARK),),
    "head_tilt_link": (
        Shape("box", (0.15, 0.22, 0.13), (-0.075, 0.0, 0.055), _WHITE),
        Shape("box", (0.03, 0.18, 0.03), (-0.085, 0.022, 0.215), _DARK, collide=False),
    ),
    "arm_lift_link": (Shape("box", (0.18, 0.12, 0.12), (0.07, 0.05, 0.0), _WHITE),),
    "arm_flex_link": (Shape("box", (0.08, 0.08, 0.27), (0.0, 0.0, 0.17), _WHITE),),
    "arm_roll_link": (Shape("cylinder", (0.035, 0.05), (0.0, 0.0, -0.035), _WHITE),),
    "wrist_flex_link": (Shape("sphere", (0.035,), (0.0, 0.0, 0.0), _GREY),),
    "wrist_ft_sensor_mount_link": (Shape("cylinder", (0.035, 0.06), (0.0, 0.0, 0.055), _DARK),),
    "wrist_roll_link": (Shape("cylinder", (0.04, 0.05), (0.0, 0.0, 0.11), _GREY),),
    "hand_palm_link": (Shape("box", (0.05, 0.09, 0.025), (0.0, 0.0, -0.0175), _GREY),),
    **_finger(+1.0),
    **_finger(-1.0),
}


def surface_points(link: str, spacing_m: float = 0.02) -> np.ndarray:
    """(N, 3) points on the surfaces of ``link``'s colliding shapes, in the link's frame, about ``spacing_m`` apart."""
    out = [_shape_points(s, spacing_m) for s in LINK_SHAPES.get(link, ()) if s.collide]
    return np.concatenate(out) if out else np.zeros((0, 3))


def _shape_points(shape: Shape, step: float) -> np.ndarray:
    centre = np.asarray(shape.xyz, dtype=float)
    if shape.kind == "box":
        half = np.asarray(shape.size, dtype=float) / 2
        axes = [np.linspace(-h, h, max(2, int(np.ceil(2 * h / step)) + 1)) for h in half]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        on_face = np.any(np.isclose(np.abs(grid), half), axis=1)
        return centre + grid[on_face]
    if shape.kind == "cylinder":
        r, length = shape.size
        turns = max(8, int(np.ceil(2 * np.pi * r / step)))
        a = np.linspace(0, 2 * np.pi, turns, endpoint=False)
        zs = np.linspace(-length / 2, length / 2, max(2, int(np.ceil(length / step)) + 1))
        ring = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
        side = np.concatenate([np.column_stack([ring, np.full(turns, z)]) for z in zs])
        caps = np.concatenate([np.column_stack([ring * f, np.full(turns, z)]) for f in (0.0, 0.5) for z in zs[[0, -1]]])
        return centre + np.concatenate([side, caps])
    r = shape.size[0]
    n = max(12, int(np.ceil(4 * np.pi * r * r / step**2)))
    k = np.arange(n) + 0.5
    phi, theta = np.arccos(1 - 2 * k / n), np.pi * (1 + 5**0.5) * k
    return centre + r * np.column_stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)])
