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

from grasper.config import RefineConfig

__all__ = ["Refined", "refine", "refine_many"]


@dataclass(frozen=True)
class Refined:
    """A refined pose ``T_model_scene``, the fraction of scene points matched and their RMS distance (m)."""

    T_model_scene: np.ndarray
    fitness: float
    rmse_m: float


def refine(
    scene_points: np.ndarray, model, T_model_scene: np.ndarray, config: RefineConfig = RefineConfig()
) -> Refined:
    """Point-to-plane ICP of ``scene_points`` onto ``model`` (its ``dense``, ``dense_normals`` and ``tree``;
    each correspondence weighted by ``icp_weights`` when the model has them).

    One run per correspondence distance of ``config.distances_m``, each up to
    ``config.iterations`` steps.
    """
    return refine_many(scene_points, model, [T_model_scene], config)[0]


def _steps(x: np.ndarray) -> np.ndarray:
    """(H, 4, 4) motions of (H, 6) solutions (rotation vector, translation), as :func:`_step` builds them."""
    out = np.tile(np.eye(4), (len(x), 1, 1))
    angle = np.linalg.norm(x[:, :3], axis=1)
    turn = angle > 1e-12
    if turn.any():
        a = x[turn, :3] / angle[turn, None]
        K = np.zeros((len(a), 3, 3))
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
        K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = a[:, 2], -a[:, 1], a[:, 0]
        s, c = np.sin(angle[turn])[:, None, None], np.cos(angle[turn])[:, None, None]
        out[turn, :3, :3] = np.eye(3) + s * K + (1.0 - c) * (K @ K)
    out[:, :3, 3] = x[:, 3:]
    return out


def refine_many(
    scene_points: np.ndarray, model, T_model_scenes: list[np.ndarray], config: RefineConfig = RefineConfig()
) -> list[Refined]:
    """:func:`refine` of many hypotheses at once: one KD-tree query and one batched solve per step.

    Each hypothesis runs its own steps (it stops where it converges or loses its
    correspondences); the batch only shares the work (the upright sweep's coarse ranking
    refines dozens of poses per cluster).
    """
    if not len(T_model_scenes):
        return []
    T = np.array([np.asarray(t, dtype=np.float64) for t in T_model_scenes])  # (H, 4, 4)
    src = np.asarray(scene_points, dtype=np.float64)
    src = src[:: max(1, -(-len(src) // config.max_points))]
    H, n = len(T), len(src)
    fitness, rmse = np.zeros(H), np.full(H, np.inf)
    lost = np.zeros(H, dtype=bool)
    dense, normals, tree = model.dense, model.dense_normals, model.tree
    weights = getattr(model, "icp_weights", None)
    for distance in config.distances_m:
        active = ~lost
        for _ in range(config.iterations):
            if not active.any():
                break
            idx_h = np.flatnonzero(active)
            R = np.ascontiguousarray(T[idx_h, :3, :3].transpose(0, 2, 1))
            p = np.matmul(src[None], R) + T[idx_h, None, :3, 3]
            d, idx = tree.query(p.reshape(-1, 3), distance_upper_bound=distance)
            d, idx = d.reshape(len(idx_h), n), idx.reshape(len(idx_h), n)
            ok = idx < len(dense)  # a miss is given the index len(dense) (and distance inf)
            count = ok.sum(axis=1)
            few = count < 6
            if few.any():
                gone = idx_h[few]
                lost[gone], active[gone] = True, False
                fitness[gone], rmse[gone] = count[few] / n, np.inf
                keep = ~few
                if not keep.any():
                    break
                idx_h, p, d, idx, ok, count = idx_h[keep], p[keep], d[keep], idx[keep], ok[keep], count[keep]
            safe = np.where(ok, idx, 0)
            q, nrm = dense[safe], normals[safe] * ok[..., None]  # a miss weighs nothing
            if weights is not None:  # completed surface less than seen surface
                nrm = nrm * weights[safe][..., None]
            px, py, pz = p[..., 0], p[..., 1], p[..., 2]
            nx, ny, nz = nrm[..., 0], nrm[..., 1], nrm[..., 2]
            A = np.stack([py * nz - pz * ny, pz * nx - px * nz, px * ny - py * nx, nx, ny, nz], axis=2)  # p x n, n
            b = np.einsum("hni,hni->hn", nrm, q - p)
            At = np.ascontiguousarray(A.transpose(0, 2, 1))
            AtA, Atb = np.matmul(At, A), np.matmul(At, b[..., None])[..., 0]
            try:
                x = np.linalg.solve(AtA, Atb[..., None])[..., 0]
            except np.linalg.LinAlgError:
                x = np.array([np.linalg.lstsq(M, v, rcond=None)[0] for M, v in zip(AtA, Atb)])
            step = _steps(x)
            T[idx_h] = np.matmul(step, T[idx_h])
            fitness[idx_h] = count / n
            rmse[idx_h] = np.sqrt(np.where(ok, d * d, 0.0).sum(axis=1) / count)
            still = (np.abs(step[:, :3, 3]).max(axis=1) >= config.converged_m) | (
                np.abs(step[:, :3, :3] - np.eye(3)).max(axis=(1, 2)) >= 1e-4
            )
            active[idx_h[~still]] = False
    return [Refined(T[h], float(fitness[h]), float(rmse[h])) for h in range(H)]
