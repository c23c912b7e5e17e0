"""The hand's solids, described once: the URDF is written from them and the teacher fits them.

Every solid is a capsule (a segment along the link's x axis with a radius) or a box, in
the frame of one link of :func:`demograsp.hand.model.link_poses`. The palm is a box with
the thenar eminence (the ball of the thumb) as a capsule on it; the forearm and the three
segments of every finger are capsules. Everything scales with the hand's geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from demograsp.geometry import origin_matrix
from demograsp.hand.model import ADULT_HAND, HandGeometry

__all__ = ["HandShape", "hand_shapes", "FOREARM_GAP_M"]

# The forearm capsule's cylinder ends this far behind the wrist centre (scaled with the palm).
FOREARM_GAP_M = 0.025


@dataclass(frozen=True)
class HandShape:
    """One solid of the hand.

    Attributes:
        link: the link it moves with.
        kind: "capsule" (cylinder along the shape frame's z axis, hemispherical caps) or "box".
        size_m: capsule (radius, cylinder length); box (x, y, z) full extents.
        xyz, rpy: the shape frame in the link frame (a URDF ``<origin>``).
        part: "palm", "forearm" or a finger name.
    """

    link: str
    kind: str
    size_m: tuple[float, ...]
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    part: str

    @property
    def T_link_shape(self) -> np.ndarray:
        return origin_matrix(self.xyz, self.rpy)

    def segment_in_link(self) -> tuple[np.ndarray, np.ndarray]:
        """A capsule's cylinder axis end points in the link frame."""
        half = self.size_m[1] / 2.0
        axis = self.T_link_shape[:3, 2]
        centre = self.T_link_shape[:3, 3]
        return centre - half * axis, centre + half * axis


def _capsule_x(link: str, start_x: float, end_x: float, radius: float, part: str) -> HandShape:
    """A capsule whose cylinder spans x in [start_x, end_x] of the link."""
    length = max(end_x - start_x, 1e-4)
    return HandShape(
        link, "capsule", (radius, length), ((start_x + end_x) / 2.0, 0.0, 0.0), (0.0, math.pi / 2, 0.0), part
    )


def hand_shapes(geometry: HandGeometry = ADULT_HAND) -> list[HandShape]:
    """Every solid of the hand, palm first, then the forearm, then finger by finger (proximal first)."""
    g = geometry
    k = g.palm_length_m / ADULT_HAND.palm_length_m  # the palm's own scale, for the details on it
    half_t = g.palm_thickness_m / 2.0
    box_length = g.palm_length_m - 0.01 * k
    shapes = [
        HandShape(
            "palm",
            "box",
            (box_length, g.palm_width_m, g.palm_thickness_m),
            (box_length / 2 + 0.002 * k, 0.0, 0.0),
            (0.0, 0.0, 0.0),
            "palm",
        ),
        # Thenar eminence: the ball of the thumb, palmar and radial on the palm.
        HandShape(
            "palm",
            "capsule",
            (0.0125 * k, 0.030 * k),
            (0.030 * k, 0.020 * k, -half_t + 0.004 * k),
            (0.0, math.pi / 2, 0.7),
            "palm",
        ),
        _capsule_x("forearm", -g.forearm_length_m, -FOREARM_GAP_M * k, g.forearm_radius_m, "forearm"),
    ]
    for f in g.fingers:
        (l0, l1, l2), (r0, r1, r2) = f.lengths_m, f.radii_m
        shapes.append(_capsule_x(f"{f.name}_proximal", 0.0, l0, r0, f.name))
        shapes.append(_capsule_x(f"{f.name}_middle", 0.0, l1, r1, f.name))
        # The distal capsule's cap ends at the fingertip point.
        shapes.append(_capsule_x(f"{f.name}_distal", 0.0, l2 - r2, r2, f.name))
    return shapes
