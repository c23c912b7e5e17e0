"""Tiny synthetic records (a box, a few hundred points, a stick-figure hand) for tests and benchmarks.

They exercise every part of the record format with realistic shapes and sizes; they do not
come from a demonstration and are never used to measure grasping.
"""

from __future__ import annotations

import hashlib

import numpy as np

from library.codecs import encode_png
from library.record import Geometry, Grasp, Hand, Record

__all__ = ["box_mesh", "synthetic_grasp", "synthetic_record"]

_BOX_FACES = np.array(
    [
        [0, 2, 1],
        [0, 3, 2],
        [4, 5, 6],
        [4, 6, 7],
        [0, 1, 5],
        [0, 5, 4],
        [2, 3, 7],
        [2, 7, 6],
        [1, 2, 6],
        [1, 6, 5],
        [0, 4, 7],
        [0, 7, 3],
    ],
    dtype=np.int32,
)


def box_mesh(size_m=(0.06, 0.08, 0.20)) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned box centred at the origin: (8, 3) vertices and (12, 3) outward triangles."""
    sx, sy, sz = np.asarray(size_m, dtype=np.float64) / 2
    v = np.array(
        [
            [-sx, -sy, -sz],
            [sx, -sy, -sz],
            [sx, sy, -sz],
            [-sx, sy, -sz],
            [-sx, -sy, sz],
            [sx, -sy, sz],
            [sx, sy, sz],
            [-sx, sy, sz],
        ]
    )
    return v, _BOX_FACES.copy()


def _box_cloud(size_m, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Points on the box surface with their face normals."""
    half = np.asarray(size_m) / 2
    axis = rng.integers(0, 3, n)
    sign = rng.choice([-1.0, 1.0], n)
    pts = rng.uniform(-half, half, (n, 3))
    pts[np.arange(n), axis] = sign * half[axis]
    normals = np.zeros((n, 3))
    normals[np.arange(n), axis] = sign
    return pts.astype(np.float32), normals.astype(np.float32)


def _rotation_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def synthetic_grasp(seed: int = 0, kind: str | None = None, demo_digest: str | None = None) -> Grasp:
    """A side or top grasp with a 21-keypoint hand and a small hand mesh, object frame."""
    rng = np.random.default_rng(seed)
    kind = kind or ("side" if seed % 2 == 0 else "top")
    T = np.eye(4)
    T[:3, :3] = _rotation_z(rng.uniform(-np.pi, np.pi))
    T[:3, 3] = [0.0, -0.12, 0.02] if kind == "side" else [0.0, 0.0, 0.16]
    keypoints = T[:3, 3] + rng.normal(0, 0.03, (21, 3))
    hand_v = np.concatenate([keypoints, keypoints + rng.normal(0, 0.004, (21, 3))])
    hand_f = np.array([[i, (i + 1) % 21, 21 + i] for i in range(21)], dtype=np.int32)
    hand = Hand(
        {"pose": rng.normal(0, 0.3, 48), "shape": rng.normal(0, 1, 10), "trans": T[:3, 3].copy()},
        keypoints,
        hand_v,
        hand_f,
        fit_residual_m=float(rng.uniform(0.002, 0.01)),
    )
    digest = demo_digest if demo_digest is not None else hashlib.sha256(f"demo-{seed}".encode()).hexdigest()
    return Grasp(T, float(rng.uniform(0.04, 0.1)), kind, hand, digest)


def synthetic_record(
    name: str = "box",
    seed: int = 0,
    n_points: int = 300,
    n_grasps: int = 1,
    size_m=(0.06, 0.08, 0.20),
    created_unix: float | None = None,
) -> Record:
    """A complete, valid record of a box-shaped object.

    Args:
        name: object name.
        seed: everything random (cloud, features, grasps) derives from it.
        n_points: size of the point cloud.
        n_grasps: how many grasps (seeds ``seed*1000 + i``).
        size_m: box extents.
        created_unix: creation time (default: a fixed time derived from the seed, so the
            record id is reproducible).
    """
    rng = np.random.default_rng(seed)
    vertices, faces = box_mesh(size_m)
    points, normals = _box_cloud(size_m, n_points, rng)
    features = {
        "ppf_model": rng.normal(0, 1, (n_points, 4)).astype(np.float32),
        "ppf_index": rng.integers(0, n_points, (n_points, 2)).astype(np.int32),
    }
    geometry = Geometry(
        vertices,
        faces,
        points,
        normals,
        features,
        rng.normal(0, 1, 32).astype(np.float32),
        symmetry={"kind": "discrete", "axis_object": [0, 0, 1], "order": 2},
        completion_confidence=0.9,
    )
    thumb = np.zeros((32, 32, 3), np.uint8)
    thumb[8:24, 10:22] = (rng.integers(60, 255, 3)).astype(np.uint8)
    grasps = tuple(synthetic_grasp(seed * 1000 + i) for i in range(n_grasps))
    return Record(
        name,
        geometry,
        grasps,
        encode_png(thumb),
        demo_digest=grasps[0].demo_digest,
        created_unix=1.7e9 + seed if created_unix is None else created_unix,
        quality={"icp_rmse_m": 0.003},
    )
