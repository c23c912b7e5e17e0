"""Pose accuracy measures for evaluation (benchmarks and tests; the service never has ground truth)."""

from __future__ import annotations

import numpy as np

from grasper.transforms import transform

__all__ = ["add_s", "diameter"]


def add_s(points_object: np.ndarray, T_estimated: np.ndarray, T_true: np.ndarray) -> float:
    """ADD-S (m): mean over model points posed by ``T_estimated`` of the distance to the closest
    point of the model posed by ``T_true`` (symmetric objects are not penalised for their symmetry).
    """
    from scipy.spatial import cKDTree

    estimated = transform(T_estimated, points_object)
    true = transform(T_true, points_object)
    distance, _ = cKDTree(true).query(estimated)
    return float(distance.mean())


def diameter(points_object: np.ndarray) -> float:
    """The model's diameter (m): the largest distance between two of its points (over the convex hull)."""
    from scipy.spatial import ConvexHull

    points = np.asarray(points_object, dtype=np.float64)
    try:
        points = points[ConvexHull(points).vertices]
    except Exception:  # flat or degenerate: every point  # noqa: BLE001
        pass
    points = points[:: max(1, len(points) // 2000)]
    return float(np.sqrt(((points[:, None, :] - points[None, :, :]) ** 2).sum(-1)).max())
