"""Object-centred voxel grids: what depth frames say about each voxel, and what a mesh occupies.

Shape completion works on these grids: its input is :func:`observe` (which voxels hold
observed object surface, which ones a camera ray passed through on its way to something
farther away), its target :func:`mesh_occupancy` (which voxels the true solid fills).
The teacher builds the input from a demonstration, the simulator's data maker and the
benchmarks from renders of known meshes, all with these functions, so the network sees the
same kind of grid in training and in use.

Frames and units: the grid, the points and the meshes are in one frame, the MODEL frame
(the teacher's: the camera frame of the first fused frame); every depth view comes with
``T_camera_model`` (model points into that camera's frame). Metres throughout. A grid is
indexed ``[i, j, k]`` = model ``x, y, z``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "GridBox",
    "DepthView",
    "grid_around",
    "observe",
    "mesh_occupancy",
    "SURFACE",
    "FREE",
    "CHANNELS",
]

SURFACE, FREE = 0, 1  # channels of an observation grid
CHANNELS = ("surface", "free")


@dataclass(frozen=True)
class GridBox:
    """A cube of ``size``^3 voxels of edge ``voxel_m``; ``origin_m`` is the outer corner of voxel (0, 0, 0)."""

    origin_m: tuple[float, float, float]
    voxel_m: float
    size: int

    @property
    def edge_m(self) -> float:
        return self.voxel_m * self.size

    def centres(self) -> np.ndarray:
        """Voxel centres (size^3, 3), in the order of ``grid.reshape(-1)``."""
        axis = (np.arange(self.size) + 0.5) * self.voxel_m
        i, j, k = np.meshgrid(axis, axis, axis, indexing="ij")
        return np.stack([i, j, k], axis=-1).reshape(-1, 3) + np.asarray(self.origin_m)

    def cells(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Integer voxel index (N, 3) of each point and whether it lies inside the grid."""
        idx = np.floor((np.asarray(points, dtype=np.float64) - np.asarray(self.origin_m)) / self.voxel_m)
        inside = np.all((idx >= 0) & (idx < self.size), axis=1)
        return idx.astype(np.int64), inside

    def to_dict(self) -> dict:
        return {"origin_m": [float(v) for v in self.origin_m], "voxel_m": float(self.voxel_m), "size": int(self.size)}

    @classmethod
    def from_dict(cls, d: dict) -> GridBox:
        return cls(tuple(float(v) for v in d["origin_m"]), float(d["voxel_m"]), int(d["size"]))


@dataclass(frozen=True)
class DepthView:
    """One depth image and where its camera was.

    Attributes:
        depth_m: (H, W) depth in metres, 0 where there is no reading.
        T_camera_model: model points into this camera's frame.
        fx, fy, cx, cy: pinhole intrinsics of the image, pixels.
    """

    depth_m: np.ndarray
    T_camera_model: np.ndarray
    fx: float
    fy: float
    cx: float
    cy: float


def grid_around(
    points: np.ndarray,
    size: int = 32,
    pad_fraction: float = 0.3,
    pad_m: float = 0.02,
    min_edge_m: float = 0.06,
    max_edge_m: float = 0.45,
) -> GridBox:
    """The cube centred on the points' bounding box, its edge the longest side times
    ``1 + pad_fraction`` plus ``pad_m`` (room for what was not seen), within the edge limits.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        raise ValueError("grid_around needs at least one 3D point")
    lo, hi = p.min(axis=0), p.max(axis=0)
    edge = float(np.clip(np.max(hi - lo) * (1.0 + pad_fraction) + pad_m, min_edge_m, max_edge_m))
    centre = (lo + hi) / 2.0
    return GridBox(tuple(float(v) for v in centre - edge / 2.0), edge / size, int(size))


def observe(
    box: GridBox,
    surface_points: np.ndarray,
    views: list[DepthView],
    free_margin_voxels: float = 1.0,
    free_margin_m: float = 0.004,
) -> np.ndarray:
    """What the views say about each voxel: a (2, size, size, size) float32 grid.

    Channel ``SURFACE`` is 1 where an observed object surface point falls; channel ``FREE``
    is 1 where the camera rays through the voxel's whole image footprint passed it by more
    than ``max(free_margin_voxels voxels, free_margin_m)`` before reaching whatever they
    measured (object, hand, background: all of it lies behind, so the voxel is empty); the
    footprint test (the nearest reading within it, so a voxel at an object's silhouette is
    never carved by the rays beside the object) makes the answer the same at any image
    resolution. Everything else is unknown (behind a surface, under the hand, never in
    view). A surface voxel is never free.
    """
    from scipy.ndimage import minimum_filter

    n = box.size
    out = np.zeros((2, n, n, n), dtype=np.float32)
    idx, inside = box.cells(surface_points)
    if inside.any():
        i, j, k = idx[inside].T
        out[SURFACE, i, j, k] = 1.0
    centres = box.centres()
    free = np.zeros(len(centres), dtype=bool)
    margin = max(free_margin_voxels * box.voxel_m, free_margin_m)
    for view in views:
        T = np.asarray(view.T_camera_model, dtype=np.float64)
        p = centres @ T[:3, :3].T + T[:3, 3]
        z = p[:, 2]
        ok = z > 1e-3
        h, w = view.depth_m.shape
        u = np.full(len(p), -1, np.int64)
        v = np.full(len(p), -1, np.int64)
        u[ok] = np.floor(view.fx * p[ok, 0] / z[ok] + view.cx).astype(np.int64)
        v[ok] = np.floor(view.fy * p[ok, 1] / z[ok] + view.cy).astype(np.int64)
        ok &= (u >= 0) & (u < w) & (v >= 0) & (v < h)
        at = np.flatnonzero(ok)
        if len(at) == 0:
            continue
        # the nearest reading within a voxel's footprint, over the part of the image the grid covers
        half = int(np.ceil(0.5 * max(view.fx, view.fy) * box.voxel_m / float(np.min(z[at]))))
        u0, u1 = max(int(u[at].min()) - half, 0), min(int(u[at].max()) + half + 1, w)
        v0, v1 = max(int(v[at].min()) - half, 0), min(int(v[at].max()) + half + 1, h)
        crop = view.depth_m[v0:v1, u0:u1]
        nearest = minimum_filter(np.where(crop > 0, crop, np.inf), size=2 * half + 1, mode="nearest")
        d = nearest[v[at] - v0, u[at] - u0]
        free[at[(d > 0) & np.isfinite(d) & (z[at] < d - margin)]] = True
    out[FREE] = free.reshape(n, n, n)
    out[FREE][out[SURFACE] > 0] = 0.0
    return out


def mesh_occupancy(vertices: np.ndarray, faces: np.ndarray, box: GridBox, surface_samples: int = 60000) -> np.ndarray:
    """Which voxels the mesh's solid fills or its surface touches: a (size, size, size) bool grid.

    The mesh is split into connected pieces (a shape made of overlapping convex parts, as the
    procedurally made training objects are) and each piece's inside is tested on its own
    (Open3D's ray-parity occupancy, 3 rays); voxels the surface passes through count too, so
    parts thinner than a voxel are kept.
    """
    import open3d as o3d
    import trimesh

    o3c = o3d.core
    mesh = trimesh.Trimesh(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64), process=True)
    n = box.size
    centres = o3c.Tensor(box.centres().astype(np.float32))
    occupied = np.zeros(n**3, dtype=bool)
    for piece in mesh.split(only_watertight=False) or [mesh]:
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3c.Tensor(piece.vertices.astype(np.float32)), o3c.Tensor(piece.faces.astype(np.uint32)))
        occupied |= scene.compute_occupancy(centres, nsamples=3).numpy().reshape(-1) > 0.5
    grid = occupied.reshape(n, n, n)
    points, _ = trimesh.sample.sample_surface(mesh, surface_samples, seed=0)
    idx, inside = box.cells(points)
    if inside.any():
        i, j, k = idx[inside].T
        grid[i, j, k] = True
    return grid
