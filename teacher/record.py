"""Stage 6: the library record of a taught object (docs/library-format.md).

Mesh (marching cubes of the object volume), point cloud with normals and colour, a
rotational-symmetry estimate, a thumbnail, the grasp with its fitted hand, quality figures
and ``T_camera0_object``, everything in the object frame (see :mod:`teacher.grasp`).
"""

from __future__ import annotations

import io

import numpy as np
from pydantic import Field

from demograsp.config import Section
from demograsp.errors import InputError

__all__ = ["RecordConfig", "symmetry_estimate", "thumbnail_png", "transform_points", "decimate"]


class RecordConfig(Section):
    """What goes into a record.

    Attributes:
        cloud_voxel_m: the stored point cloud is downsampled to this voxel.
        max_mesh_triangles: the object mesh is decimated to at most this many triangles.
        symmetry_tolerance_m: a turn about the object's z axis that maps the cloud onto itself
            within this mean distance counts as a symmetry.
        thumbnail_px: edge of the square thumbnail.
    """

    cloud_voxel_m: float = Field(0.003, gt=0)
    max_mesh_triangles: int = Field(40000, ge=100)
    symmetry_tolerance_m: float = Field(0.0025, gt=0)
    thumbnail_px: int = Field(192, ge=32, le=512)


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (N, 3) mapped by a 4x4 transform."""
    p = np.asarray(points, dtype=np.float64)
    return p @ T[:3, :3].T + T[:3, 3]


def decimate(vertices: np.ndarray, faces: np.ndarray, most: int) -> tuple[np.ndarray, np.ndarray]:
    """A mesh with at most ``most`` triangles (Open3D's quadric decimation)."""
    import open3d as o3d

    if len(faces) <= most:
        return vertices, faces
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(faces))
    mesh = mesh.simplify_quadric_decimation(most)
    mesh.remove_unreferenced_vertices()
    return np.asarray(mesh.vertices), np.asarray(mesh.triangles)


def symmetry_estimate(points_object: np.ndarray, config: RecordConfig = RecordConfig()) -> dict | None:
    """Rotational symmetry of the cloud about the object's z axis (through the cloud's centre).

    Returns ``{"kind": "rotational", "axis_object": [0, 0, 1], "point_object": [...], "order": k,
    "residual_m": ...}`` (order 0 = continuous: every tested turn maps it onto itself), or None.
    """
    from scipy.spatial import cKDTree

    p = np.asarray(points_object, dtype=float)
    if len(p) < 50:
        return None
    rng = np.random.default_rng(0)
    sample = p[rng.choice(len(p), min(len(p), 3000), replace=False)]
    centre = np.array([*np.median(sample[:, :2], axis=0), 0.0])
    tree = cKDTree(p)

    def residual(angle: float) -> float:
        c, s = np.cos(angle), np.sin(angle)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        turned = (sample - centre) @ R.T + centre
        d, _ = tree.query(turned)
        return float(np.mean(d))

    tol = config.symmetry_tolerance_m
    turns = {k: residual(2 * np.pi / k) for k in (2, 3, 4, 6)}
    fine = [residual(np.radians(a)) for a in range(15, 360, 15)]
    if max(fine) <= tol:
        order, res = 0, max(fine)
    else:
        found = [k for k in (6, 4, 3, 2) if turns[k] <= tol]
        if not found:
            return None
        order, res = found[0], turns[found[0]]
    return {
        "kind": "rotational",
        "axis_object": [0.0, 0.0, 1.0],
        "point_object": centre.tolist(),
        "order": order,
        "residual_m": round(res, 6),
    }


def thumbnail_png(points_object: np.ndarray, colors: np.ndarray | None, px: int = 192) -> bytes:
    """A picture of the coloured cloud from the front and above (orthographic, z-buffered splats)."""
    from PIL import Image

    p = np.asarray(points_object, dtype=float)
    if len(p) == 0:
        raise InputError("thumbnail: no object points to draw")
    # View from the object's -y side and 30 degrees above (rows of R: image right, image up, towards the viewer).
    a = np.radians(30.0)
    R = np.array([[1.0, 0.0, 0.0], [0.0, np.sin(a), np.cos(a)], [0.0, -np.cos(a), np.sin(a)]])
    q = (p - p.mean(axis=0)) @ R.T
    span = max(np.ptp(q[:, 0]), np.ptp(q[:, 1]), 1e-6) * 1.1
    u = ((q[:, 0] / span + 0.5) * (px - 1)).astype(int)
    v = ((0.5 - q[:, 1] / span) * (px - 1)).astype(int)
    depth = q[:, 2]
    rgb = np.full((len(p), 3), 180, np.uint8) if colors is None else np.asarray(colors, np.uint8)
    image = np.full((px, px, 3), 255, np.uint8)
    zbuf = np.full((px, px), -np.inf)
    order = np.argsort(depth)  # far to near: among duplicates the last (nearest) write wins
    for du in (-1, 0, 1):
        for dv in (-1, 0, 1):
            uu, vv = np.clip(u[order] + du, 0, px - 1), np.clip(v[order] + dv, 0, px - 1)
            nearer = depth[order] >= zbuf[vv, uu]
            idx, uu, vv = order[nearer], uu[nearer], vv[nearer]
            image[vv, uu] = rgb[idx]
            zbuf[vv, uu] = depth[idx]
    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="PNG")
    return buf.getvalue()
