"""The model-free baseline: antipodal grasps sampled on the scene point cloud (a stand-in for 6-DoF GraspNet).

Like 6-DoF GraspNet in the paper's comparison it knows no object model and no
demonstration: it sees only the head-camera frame. It removes the table plane, keeps the
largest cluster standing on it (single-object trials) and makes two families of
candidates from the points it sees: antipodal point pairs (normals roughly opposite, closer
than the gripper opens) turned into palm poses approaching from several directions around
the closing axis, and top-down pinches across the cluster's observed horizontal extent at
several closing angles (a head camera sees few opposite faces, so pairs alone miss boxes).
Candidates whose palm or fingers would sweep through scene points are dropped; the rest
are scored by geometry (antipodality or narrowness, approach from above or from the
robot's side, pinch near the cluster's centre) and returned best first: the planner tries
them in that order until one is feasible.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from demograsp.camera import backproject
from demograsp.config import Section
from demograsp.hsr.gripper import approach_opening, palm_to_pad_depth
from demograsp.hsr.kinematics import MAX_OPENING_M

__all__ = ["BaselineConfig", "antipodal_grasps"]


class BaselineConfig(Section):
    """The baseline's sampling and scoring.

    Attributes:
        workspace_m: the part of the scene looked at, (x, y, z) ranges in the base frame
            (in front of the robot, above the floor).
        voxel_m: the scene cloud is downsampled to this voxel.
        plane_distance_m: RANSAC inlier distance of the table plane.
        above_table_m: points this far above the plane belong to objects.
        cluster_eps_m, cluster_min_points: DBSCAN of the object points.
        pairs: antipodal pairs sampled.
        max_angle_deg: normals of a pair within this angle of the line between them.
        approaches: palm approach directions tried per pair (turns about the closing axis).
        candidates: how many are returned, best first.
        finger_radius_m: points within this of a finger's sweep reject a candidate.
        extent_step_deg: closing angles of the top-down extent pinches.
        extent_slab_m: half-width of the slab across the centre whose extent is pinched.
        palm_clearance_m: kept between the palm and the cluster's top.
        seed: of the sampling (per frame: seed + frame id).
    """

    workspace_m: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] = (
        (0.3, 1.8),
        (-0.9, 0.9),
        (0.15, 1.6),
    )
    voxel_m: float = Field(0.004, gt=0)
    plane_distance_m: float = 0.006
    above_table_m: float = 0.008
    cluster_eps_m: float = 0.015
    cluster_min_points: int = 20
    pairs: int = Field(400, ge=10)
    max_angle_deg: float = 30.0
    approaches: int = Field(8, ge=1)
    candidates: int = Field(100, ge=1, le=256)
    finger_radius_m: float = 0.012
    extent_step_deg: float = Field(15.0, gt=0)
    extent_slab_m: float = 0.015
    palm_clearance_m: float = 0.008
    seed: int = 0


def _scene_points(frame) -> np.ndarray:
    """Frame depth as points in the robot base frame."""
    depth = frame.depth_m()
    pts = backproject(depth, frame.intrinsics)[depth.reshape(-1) > 0]
    T = frame.T_base_camera
    return pts @ T[:3, :3].T + T[:3, 3]


def _object_cluster(points: np.ndarray, config: BaselineConfig):
    """(object points with normals, other scene points, table plane) in the base frame."""
    import open3d as o3d

    (x0, x1), (y0, y1), (z0, z1) = config.workspace_m
    inside = (points[:, 0] > x0) & (points[:, 0] < x1) & (points[:, 1] > y0) & (points[:, 1] < y1)
    inside &= (points[:, 2] > z0) & (points[:, 2] < z1)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points[inside])).voxel_down_sample(config.voxel_m)
    if len(pc.points) < 50:
        return None
    o3d.utility.random.seed(config.seed)
    plane, inliers = pc.segment_plane(config.plane_distance_m, 3, 200)
    normal = np.asarray(plane[:3])
    if normal[2] < 0:
        plane = [-v for v in plane]
        normal = -normal
    p = np.asarray(pc.points)
    height = p @ normal + plane[3]
    above = p[height > config.above_table_m]
    if len(above) < config.cluster_min_points:
        return None
    obj = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(above))
    labels = np.asarray(obj.cluster_dbscan(config.cluster_eps_m, config.cluster_min_points))
    if labels.max() < 0:
        return None
    biggest = np.bincount(labels[labels >= 0]).argmax()
    cluster = obj.select_by_index(np.flatnonzero(labels == biggest))
    cluster.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * config.cluster_eps_m / 2, max_nn=30))
    centre = np.asarray(cluster.points).mean(axis=0)
    pts, nrm = np.asarray(cluster.points), np.asarray(cluster.normals)
    outward = np.einsum("ij,ij->i", nrm, pts - centre) < 0
    nrm[outward] *= -1
    return pts, nrm, p, (normal, plane[3])


def _rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    from demograsp.geometry import axis_angle_matrix

    return axis_angle_matrix(axis, angle)


def antipodal_grasps(frame, config: BaselineConfig = BaselineConfig(), robot_xy=(0.0, 0.0)) -> list[tuple]:
    """Ranked ``(T_base_palm, opening_m, label)`` candidates from one frame, best first."""
    found = _object_cluster(_scene_points(frame), config)
    if found is None:
        return []
    pts, nrm, scene, (up, offset) = found
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(config.seed + int(frame.frame_id))
    tree = cKDTree(pts)
    scene_tree = cKDTree(scene)
    centre = pts.mean(axis=0)
    cos_max = np.cos(np.radians(config.max_angle_deg))
    robot = np.array([*robot_xy, 0.0])
    out = []
    for i in rng.choice(len(pts), min(config.pairs, len(pts)), replace=False):
        p1, n1 = pts[i], nrm[i]
        # the other contact: points roughly along -n1, within the gripper's reach
        near = tree.query_ball_point(p1 - n1 * MAX_OPENING_M / 2, MAX_OPENING_M / 2)
        best = None
        for j in near:
            d = pts[j] - p1
            w = np.linalg.norm(d)
            if w < 0.005 or w > MAX_OPENING_M - 0.01:
                continue
            y = d / w
            a1, a2 = -n1 @ y, nrm[j] @ y
            if a1 >= cos_max and a2 >= cos_max and (best is None or a1 + a2 > best[0]):
                best = (a1 + a2, j, w, y)
        if best is None:
            continue
        quality, j, width, y = best
        opening = approach_opening(width)
        if opening is None:
            continue
        grip = (p1 + pts[j]) / 2
        depth = palm_to_pad_depth(width)
        base = np.cross(y, up)
        if np.linalg.norm(base) < 1e-6:
            base = np.cross(y, [1.0, 0.0, 0.0])
        base /= np.linalg.norm(base)
        for k in range(config.approaches):
            z = _rotation_about(y, 2 * np.pi * k / config.approaches) @ base  # approach, across the closing axis
            if z @ up > 0.2:  # from below the table: never
                continue
            palm = grip - z * depth
            if palm @ up + offset < 0.02:
                continue
            # palm and the two finger sweeps must not pass through scene points (the pads may)
            fingers = [grip - y * (width / 2 + config.finger_radius_m), grip + y * (width / 2 + config.finger_radius_m)]
            probes = [palm, (palm + grip) / 2] + [f - z * s for f in fingers for s in (0.0, depth / 2)]
            if any(scene_tree.query_ball_point(q, config.finger_radius_m) for q in probes):
                continue
            from_above = max(0.0, -z @ up)
            towards = grip[:2] - robot[:2]
            from_robot = max(0.0, z[:2] @ towards / max(np.linalg.norm(towards), 1e-6))
            centred = 1.0 / (1.0 + 20.0 * np.linalg.norm((grip - centre)[:2]))
            score = quality + 0.5 * max(from_above, from_robot) + centred
            T = np.eye(4)
            T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = np.cross(y, z), y, z, palm
            out.append((score, T, opening, f"antipodal {len(out)}"))
    out += _extent_grasps(pts, up, offset, scene_tree, config)
    out.sort(key=lambda c: -c[0])
    return [(T, o, label) for _, T, o, label in out[: config.candidates]]


def _extent_grasps(pts: np.ndarray, up: np.ndarray, offset: float, scene_tree, config: BaselineConfig) -> list:
    """Top-down pinches across the observed horizontal extent of the cluster, every ``extent_step_deg``."""
    from demograsp.hsr.gripper import PAD_CONTACT_FROM_TIP_M

    height = pts @ up + offset  # above the table
    top = float(height.max())
    centre = pts.mean(axis=0)
    z = -up
    out = []
    for angle in np.radians(np.arange(0.0, 180.0, config.extent_step_deg)):
        y = np.array([np.cos(angle), np.sin(angle), 0.0])
        y -= up * (y @ up)
        y /= np.linalg.norm(y)
        x = np.cross(y, z)
        slab = np.abs((pts - centre) @ x) <= config.extent_slab_m
        if slab.sum() < 10:
            continue
        along = (pts[slab] - centre) @ y
        width = float(along.max() - along.min())
        opening = approach_opening(width)
        if opening is None:
            continue
        depth = palm_to_pad_depth(width)
        # as deep as the palm allows, the pads at least their contact length above the table
        pinch_height = max(top + config.palm_clearance_m - depth, PAD_CONTACT_FROM_TIP_M + 0.002, 0.5 * top)
        grip = centre + y * (along.max() + along.min()) / 2
        grip = grip - up * (grip @ up + offset) + up * pinch_height
        palm = grip - z * depth
        fingers = [grip - y * (width / 2 + config.finger_radius_m), grip + y * (width / 2 + config.finger_radius_m)]
        probes = [palm] + [f - z * s for f in fingers for s in (0.0, depth / 2, depth)]
        if any(scene_tree.query_ball_point(q, config.finger_radius_m) for q in probes):
            continue
        score = 1.0 + 0.5 + 1.0 / (1.0 + 20.0 * width)
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = np.cross(y, z), y, z, palm
        out.append((score, T, opening, f"extent {np.degrees(angle):.0f}"))
        T2 = T @ np.diag([-1.0, -1.0, 1.0, 1.0])  # the gripper turned half a turn: the same pinch
        out.append((score - 0.01, T2, opening, f"extent {np.degrees(angle):.0f} turned"))
    return out
