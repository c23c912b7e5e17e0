"""The scene in a frame: the support plane, and the clusters of points standing on it.

Everything is in the robot base frame (x forward, z up): the frame's depth is checked,
back-projected at a pixel stride and moved by ``T_base_camera``. The support is the
most populated horizontal plane above the floor (a height histogram finds it, a
least-squares fit refines it); what stands on it inside its x-y box is split into
connected components on a voxel grid, largest first.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from demograsp.errors import FormatError, InputError
from grasper.config import SceneConfig
from grasper.transforms import transform

__all__ = ["SupportPlane", "Cluster", "Scene", "check_depth", "segment_scene"]


@dataclass(frozen=True)
class SupportPlane:
    """The table: ``normal . p + offset`` is the height of ``p`` above it (base frame, normal up).

    Attributes:
        normal: unit normal, pointing up.
        offset: so that the height of p is ``normal @ p + offset``.
        footprint: the table's x-y box (xmin, xmax, ymin, ymax) in the base frame.
        inliers: points on the plane.
    """

    normal: np.ndarray
    offset: float
    footprint: tuple[float, float, float, float]
    inliers: int

    def height(self, points: np.ndarray) -> np.ndarray:
        return points @ self.normal + self.offset


@dataclass
class Cluster:
    """Points of one thing on the table.

    Attributes:
        points: (N, 3) base frame.
        pixels: (N, 2) integer (u, v) of each point in the full-resolution image.
    """

    points: np.ndarray
    pixels: np.ndarray

    @property
    def centre(self) -> np.ndarray:
        return self.points.mean(axis=0)


@dataclass
class Scene:
    """A frame taken apart: its checked depth, the support plane (or None) and the clusters on it."""

    depth_m: np.ndarray
    T_base_camera: np.ndarray
    plane: SupportPlane | None
    clusters: list[Cluster] = field(default_factory=list)


def check_depth(frame, config: SceneConfig = SceneConfig()) -> np.ndarray:
    """The frame's depth in metres, refused when it cannot be a depth image.

    Raises:
        FormatError: NaN or infinite or negative readings (0 is "no reading").
        InputError: fewer than ``min_points`` usable readings at the stride (e.g. all zero).
    """
    depth = frame.depth_m()
    if not np.isfinite(depth).all():
        raise FormatError("scene frame: depth holds NaN or infinite values (0 means no reading)")
    if (depth < 0).any():
        raise FormatError("scene frame: depth holds negative values (0 means no reading)")
    s = config.stride
    sub = depth[::s, ::s]
    usable = int(((sub > config.min_depth_m) & (sub < config.max_depth_m)).sum())
    if usable < config.min_points:
        raise InputError(
            f"scene frame: only {usable} usable depth readings at stride {s} (need {config.min_points}; "
            f"depth must be in {config.min_depth_m}-{config.max_depth_m} m, 0 = no reading)"
        )
    return depth


def _backproject(depth: np.ndarray, frame, stride: int, config: SceneConfig) -> tuple[np.ndarray, np.ndarray]:
    """Base-frame points and their full-resolution pixels, every ``stride``-th pixel with a usable reading."""
    k = frame.intrinsics
    v, u = np.mgrid[0 : depth.shape[0] : stride, 0 : depth.shape[1] : stride]
    z = depth[v, u]
    ok = (z > config.min_depth_m) & (z < config.max_depth_m)
    u, v, z = u[ok], v[ok], z[ok].astype(np.float64)
    cam = np.stack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z], axis=1)
    return transform(frame.T_base_camera, cam), np.stack([u, v], axis=1)


def _fit_plane(points: np.ndarray) -> tuple[np.ndarray, float]:
    centre = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
    n = vt[2] if vt[2, 2] >= 0 else -vt[2]
    return n, float(-n @ centre)


def find_plane(points: np.ndarray, config: SceneConfig = SceneConfig()) -> SupportPlane | None:
    """The most populated near-horizontal plane above the floor, or None (fitted on every
    ``plane_subsample``-th point: a plane needs far fewer than a frame has).
    """
    above = points[:: config.plane_subsample]
    above = above[above[:, 2] > config.floor_clearance_m]
    if len(above) < config.min_plane_points:
        return None
    z = above[:, 2]
    bins = np.arange(z.min(), z.max() + 2 * config.plane_bin_m, config.plane_bin_m)
    counts, edges = np.histogram(z, bins)
    peak = int(np.argmax(counts))
    z0 = (edges[peak] + edges[peak + 1]) / 2
    band = above[np.abs(z - z0) < config.plane_band_m]
    if len(band) < 3:
        return None
    n, d = _fit_plane(band)
    for _ in range(2):  # refit on the inliers of the last fit
        inliers = band[np.abs(band @ n + d) < config.plane_inlier_m]
        if len(inliers) < config.min_plane_points:
            return None
        n, d = _fit_plane(inliers)
    if np.degrees(np.arccos(np.clip(n[2], -1, 1))) > config.max_tilt_deg:
        return None
    inliers = above[np.abs(above @ n + d) < config.plane_inlier_m]
    p = config.footprint_percentile
    x0, x1 = np.percentile(inliers[:, 0], [p, 100 - p])
    y0, y1 = np.percentile(inliers[:, 1], [p, 100 - p])
    return SupportPlane(n, d, (float(x0), float(x1), float(y0), float(y1)), len(inliers))


def _components(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """Connected-component label (0..K-1) of every point on a voxel grid (26-neighbourhood)."""
    from scipy import ndimage

    cells = np.floor((points - points.min(axis=0)) / voxel_m).astype(np.int64)
    grid = np.zeros(cells.max(axis=0) + 1, dtype=bool)
    grid[cells[:, 0], cells[:, 1], cells[:, 2]] = True
    labels, _ = ndimage.label(grid, structure=np.ones((3, 3, 3), dtype=bool))
    return labels[cells[:, 0], cells[:, 1], cells[:, 2]] - 1


def segment_scene(frame, config: SceneConfig = SceneConfig()) -> Scene:
    """Check the frame's depth, find the support plane and the clusters standing on it.

    Raises:
        FormatError, InputError: see :func:`check_depth`.
    """
    depth = check_depth(frame, config)
    points, pixels = _backproject(depth, frame, config.stride, config)
    plane = find_plane(points, config)
    scene = Scene(depth, np.asarray(frame.T_base_camera, dtype=np.float64), plane)
    if plane is None:
        return scene
    h = plane.height(points)
    x0, x1, y0, y1 = plane.footprint
    m = config.footprint_margin_m
    keep = (h > config.min_height_m) & (h < config.max_height_m)
    keep &= (points[:, 0] > x0 - m) & (points[:, 0] < x1 + m) & (points[:, 1] > y0 - m) & (points[:, 1] < y1 + m)
    points, pixels = points[keep], pixels[keep]
    if len(points) < config.min_cluster_points:
        return scene
    labels = _components(points, config.cluster_voxel_m)
    sizes = np.bincount(labels)
    for k in np.argsort(-sizes)[: config.max_clusters]:
        if sizes[k] < config.min_cluster_points:
            break
        idx = np.flatnonzero(labels == k)
        scene.clusters.append(Cluster(points[idx], pixels[idx]))
    return scene
