"""ICP refinement of a pose hypothesis: the scene cluster onto the model, point to plane.

The cluster (one side of the object) is the source and the model (all of it) the target,
so every source point has a true counterpart; the other way round the model's far side
would pull towards the nearest visible points. The model's KD-tree is built once when
its record is loaded (Open3D's ICP rebuilds the target's tree on every call, which cost
more than the whole alignment here). Runs coarse to fine.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demograsp.geometry import axis_angle_matrix
from grasper.config import RefineConfig
from grasper.transforms import transform

__all__ = ["Refined", "refine"]


@dataclass(frozen=True)
class Refined:
    """A refined pose ``T_model_scene``, the fraction of scene points matched and their RMS distance (m)."""

    T_model_scene: np.ndarray
    fitness: float
    rmse_m: float


def _step(p: np.ndarray, q: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The small motion (4x4) that best moves points ``p`` onto the planes (``q``, ``n``)."""
    A = np.empty((len(p), 6))
    A[:, 0] = p[:, 1] * n[:, 2] - p[:, 2] * n[:, 1]  # p x n, written out (np.cross is slow on small arrays)
    A[:, 1] = p[:, 2] * n[:, 0] - p[:, 0] * n[:, 2]
    A[:, 2] = p[:, 0] * n[:, 1] - p[:, 1] * n[:, 0]
    A[:, 3:] = n
    b = np.einsum("ij,ij->i", n, q - p)
    AtA, Atb = A.T @ A, A.T @ b
    try:
        x = np.linalg.solve(AtA, Atb)
    except np.linalg.LinAlgError:  # degenerate (a plane slides along itself): the least-squares motion
        x, *_ = np.linalg.lstsq(AtA, Atb, rcond=None)
    T = np.eye(4)
    angle = float(np.linalg.norm(x[:3]))
    if angle > 1e-12:
        T[:3, :3] = axis_angle_matrix(x[:3] / angle, angle)
    T[:3, 3] = x[3:]
    return T


def refine(
    scene_points: np.ndarray, model, T_model_scene: np.ndarray, config: RefineConfig = RefineConfig()
) -> Refined:
    """Point-to-plane ICP of ``scene_points`` onto ``model`` (its ``dense``, ``dense_normals`` and ``tree``).

    One run per correspondence distance of ``config.distances_m``, each up to
    ``config.iterations`` steps.
    """
    T = np.asarray(T_model_scene, dtype=np.float64).copy()
    src = np.asarray(scene_points, dtype=np.float64)
    src = src[:: max(1, -(-len(src) // config.max_points))]
    fitness, rmse = 0.0, float("inf")
    for distance in config.distances_m:
        for _ in range(config.iterations):
            p = transform(T, src)
            d, idx = model.tree.query(p, distance_upper_bound=distance)
            ok = np.isfinite(d)
            if ok.sum() < 6:
                return Refined(T, float(ok.mean()), float("inf"))
            step = _step(p[ok], model.dense[idx[ok]], model.dense_normals[idx[ok]])
            T = step @ T
            if np.abs(step[:3, 3]).max() < config.converged_m and np.abs(step[:3, :3] - np.eye(3)).max() < 1e-4:
                break
        fitness, rmse = float(ok.mean()), float(np.sqrt(np.mean(d[ok] ** 2)))
    return Refined(T, fitness, rmse)
