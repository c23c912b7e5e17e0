"""Where objects go on the table: seeded random poses whose footprints do not overlap.

A footprint is the object's bounding rectangle in its own x-y plane (from its mesh
bounds), turned by the sampled yaw. Placement is rejection sampling: each object in
turn (largest first, so the hard ones get the room) draws a centre and a yaw until its
footprint lies on the table and clears every footprint already placed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from demograsp.errors import InputError

__all__ = ["Footprint", "Placement", "footprints_overlap", "sample_placements"]


@dataclass(frozen=True)
class Footprint:
    """An object's outline on the table, in the object frame (metres).

    Attributes:
        name: the object it belongs to (for error messages).
        lo_xy: (2,) minimum x, y of the object's mesh in its frame.
        hi_xy: (2,) maximum x, y.
    """

    name: str
    lo_xy: np.ndarray
    hi_xy: np.ndarray

    @property
    def centre_xy(self) -> np.ndarray:
        """Centre of the rectangle in the object frame."""
        return (np.asarray(self.lo_xy) + np.asarray(self.hi_xy)) / 2

    def corners_world(self, centre_world_xy, yaw: float) -> np.ndarray:
        """(4, 2) corners on the table when the rectangle's centre is at ``centre_world_xy``."""
        half = (np.asarray(self.hi_xy) - np.asarray(self.lo_xy)) / 2
        local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
        c, s = np.cos(yaw), np.sin(yaw)
        return local @ np.array([[c, s], [-s, c]]) + np.asarray(centre_world_xy)


@dataclass(frozen=True)
class Placement:
    """A sampled pose on the table: object-frame origin (x, y), yaw, and footprint centre."""

    x: float
    y: float
    yaw: float
    centre_xy: tuple[float, float]


def _edge_axes(polygon: np.ndarray) -> np.ndarray:
    edges = np.roll(polygon, -1, axis=0) - polygon
    normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def footprints_overlap(a: np.ndarray, b: np.ndarray, clearance_m: float = 0.0) -> bool:
    """Whether two convex polygons ((N, 2) corners) come closer than ``clearance_m``.

    Separating-axis test: a gap of at least ``clearance_m`` along any edge normal
    means the polygons are at least that far apart.
    """
    for axis in np.concatenate([_edge_axes(a), _edge_axes(b)]):
        pa, pb = a @ axis, b @ axis
        if max(pb.min() - pa.max(), pa.min() - pb.max()) >= clearance_m:
            return False
    return True


def sample_placements(
    footprints: Sequence[Footprint],
    region: tuple[float, float, float, float],
    bounds: tuple[float, float, float, float],
    rng: np.random.Generator,
    clearance_m: float = 0.02,
    tries_per_object: int = 300,
    restarts: int = 20,
) -> list[Placement]:
    """Draw non-overlapping poses for the given footprints.

    Args:
        footprints: one per object, in the caller's order.
        region: (xmin, xmax, ymin, ymax) allowed for footprint centres.
        bounds: (xmin, xmax, ymin, ymax) every footprint corner must stay inside (the table top).
        rng: the scene's random generator (the only source of randomness).
        clearance_m: minimum gap between footprints.

    Returns:
        One Placement per footprint, in the caller's order.

    Raises:
        InputError: the objects cannot be fitted in the region.
    """
    xmin, xmax, ymin, ymax = region
    order = sorted(range(len(footprints)), key=lambda i: -float(np.prod(footprints[i].hi_xy - footprints[i].lo_xy)))
    for _ in range(restarts):
        placed: dict[int, tuple[Placement, np.ndarray]] = {}
        for i in order:
            fp = footprints[i]
            for _ in range(tries_per_object):
                centre = np.array([rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)])
                yaw = float(rng.uniform(-np.pi, np.pi))
                corners = fp.corners_world(centre, yaw)
                on_table = (
                    corners[:, 0].min() >= bounds[0]
                    and corners[:, 0].max() <= bounds[1]
                    and corners[:, 1].min() >= bounds[2]
                    and corners[:, 1].max() <= bounds[3]
                )
                clear = not any(footprints_overlap(corners, other, clearance_m) for _, other in placed.values())
                if on_table and clear:
                    c, s = np.cos(yaw), np.sin(yaw)
                    origin = centre - np.array([[c, -s], [s, c]]) @ fp.centre_xy
                    place = Placement(float(origin[0]), float(origin[1]), yaw, (float(centre[0]), float(centre[1])))
                    placed[i] = (place, corners)
                    break
            else:
                break  # this object found no room: start over with fresh draws
        if len(placed) == len(footprints):
            return [placed[i][0] for i in range(len(footprints))]
    names = ", ".join(fp.name for fp in footprints)
    raise InputError(
        f"cannot place {len(footprints)} objects ({names}) without overlap in x {xmin:.2f}..{xmax:.2f}, "
        f"y {ymin:.2f}..{ymax:.2f} m; use fewer or smaller objects, or no --area for the whole front half"
    )
