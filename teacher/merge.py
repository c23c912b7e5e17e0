"""A second demonstration of a known object: register it to the stored shape, carry its grasp over.

The new demonstration's reconstruction (object frame of the new record) is registered to
the stored record's surface: FPFH features with RANSAC (Open3D), then point-to-plane ICP.
Both object frames stand the object upright (z up as the demonstration camera saw it), so
the search keeps hypotheses that keep z roughly up. The new grasp and hand are expressed
in the stored object frame and added to the stored record (the library's merge). A
demonstration whose object does not match the stored shape is refused, not stored.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import Field

from demograsp.config import Section
from demograsp.errors import InputError

__all__ = ["MergeConfig", "Alignment", "align_to_stored", "regrasp"]


class MergeConfig(Section):
    """How a new demonstration is registered to a stored record.

    Attributes:
        voxel_m: features and RANSAC work on clouds downsampled to this voxel.
        ransac_iterations: RANSAC tries.
        icp_distance_m: correspondence distance of the final ICP.
        min_fitness: share of the new surface that must lie on the stored one (within
            ``2 * voxel_m``) for the demonstration to count as the same object. A second
            demonstration of the same mug scores about 0.99; a duck registered onto the mug's
            seen surface 0.54-0.59 (and passed 0.6 now and then).
        max_rmse_m: largest accepted ICP residual.
        max_tilt_deg: how far the registration may tip the object's up axis.
    """

    voxel_m: float = Field(0.005, gt=0)
    ransac_iterations: int = Field(100000, ge=1000)
    icp_distance_m: float = 0.008
    min_fitness: float = Field(0.75, gt=0, le=1)
    max_rmse_m: float = Field(0.0045, gt=0)
    max_tilt_deg: float = 25.0


@dataclass(frozen=True)
class Alignment:
    """``T_stored_new``: the new record's object frame in the stored one, with its fit."""

    T_stored_new: np.ndarray
    fitness: float
    rmse_m: float


def _legacy(points: np.ndarray, normals: np.ndarray | None, voxel: float):
    import open3d as o3d

    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=float)))
    if normals is not None:
        pc.normals = o3d.utility.Vector3dVector(np.asarray(normals, dtype=float))
    pc = pc.voxel_down_sample(voxel)
    if normals is None or not pc.has_normals():
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * voxel, max_nn=30))
    return pc


def align_to_stored(
    new_points, new_normals, stored_points, stored_normals, name: str, config: MergeConfig = MergeConfig()
) -> Alignment:
    """Register the new demonstration's surface (its object frame) onto the stored one.

    Raises:
        InputError: the shapes do not match (another object, or too little seen).
    """
    import open3d as o3d

    reg = o3d.pipelines.registration
    v = config.voxel_m
    src = _legacy(new_points, new_normals, v)
    tgt = _legacy(stored_points, stored_normals, v)
    if len(src.points) < 30 or len(tgt.points) < 30:
        raise InputError(
            f"a second demonstration of {name!r}: too little surface to register "
            f"({len(src.points)} and {len(tgt.points)} points)"
        )
    feature = o3d.geometry.KDTreeSearchParamHybrid(radius=5 * v, max_nn=100)
    f_src, f_tgt = reg.compute_fpfh_feature(src, feature), reg.compute_fpfh_feature(tgt, feature)
    o3d.utility.random.seed(0)
    best = None
    for _ in range(3):  # RANSAC is random: a few tries, the best upright one kept
        ransac = reg.registration_ransac_based_on_feature_matching(
            src,
            tgt,
            f_src,
            f_tgt,
            True,
            1.5 * v,
            reg.TransformationEstimationPointToPoint(False),
            3,
            [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(1.5 * v)],
            reg.RANSACConvergenceCriteria(config.ransac_iterations, 0.999),
        )
        icp = reg.registration_icp(
            src, tgt, config.icp_distance_m, ransac.transformation, reg.TransformationEstimationPointToPlane()
        )
        tilt = float(np.degrees(np.arccos(np.clip(icp.transformation[2, 2], -1, 1))))
        if tilt <= config.max_tilt_deg and (best is None or icp.fitness > best.fitness):
            best = icp
    # Both frames are upright: also try the yaw-only hypotheses the features may have missed.
    for yaw in np.radians(np.arange(0, 360, 30)):
        c, s = np.cos(yaw), np.sin(yaw)
        T0 = np.eye(4)
        T0[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        T0[:3, 3] = np.asarray(tgt.get_center()) - T0[:3, :3] @ np.asarray(src.get_center())
        icp = reg.registration_icp(src, tgt, 2 * config.icp_distance_m, T0, reg.TransformationEstimationPointToPlane())
        icp = reg.registration_icp(
            src, tgt, config.icp_distance_m, icp.transformation, reg.TransformationEstimationPointToPlane()
        )
        tilt = float(np.degrees(np.arccos(np.clip(icp.transformation[2, 2], -1, 1))))
        if tilt <= config.max_tilt_deg and (best is None or icp.fitness > best.fitness):
            best = icp
    check = reg.evaluate_registration(src, tgt, 2 * v, best.transformation) if best is not None else None
    if check is None or check.fitness < config.min_fitness or best.inlier_rmse > config.max_rmse_m:
        fit = 0.0 if check is None else check.fitness
        raise InputError(
            f"this demonstration does not match the stored shape of {name!r} (only {100 * fit:.0f}% of its surface "
            f"lies on it, {config.min_fitness * 100:.0f}% needed): teach it under another name, or remove the "
            f"stored record first"
        )
    return Alignment(np.asarray(best.transformation), float(check.fitness), float(best.inlier_rmse))


def regrasp(record, T_stored_new: np.ndarray):
    """The record's grasps and hands expressed in the stored object frame (``T_stored_new`` applied)."""
    from library.record import Grasp, Hand

    out = []
    T = np.asarray(T_stored_new, dtype=float)
    for g in record.grasps:
        h = g.hand
        params = dict(h.params)
        if "T_object_hand" in params:
            params["T_object_hand"] = T @ np.asarray(params["T_object_hand"]).reshape(4, 4)
        hand = Hand(
            params,
            h.keypoints_m @ T[:3, :3].T + T[:3, 3],
            h.vertices_m @ T[:3, :3].T + T[:3, 3],
            h.faces,
            h.fit_residual_m,
        )
        out.append(Grasp(T @ g.T_object_palm, g.opening_m, g.kind, hand, g.demo_digest))
    return tuple(out)
