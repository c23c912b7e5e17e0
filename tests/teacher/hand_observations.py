"""Test infrastructure: hand-fit observations built from recorded simulated demonstrations.

Fuses the hand and object depth of a demonstration folder into point clouds in the model
frame (camera frame 0) with the ground-truth masks and object poses of ``gt/``. This is
what the teacher's segmentation + fusion stages will produce; here ground truth stands in
for them, so it lives with the tests (and the benchmark), never in ``teacher/``.

Frames: the object is rigid and the hand holds it rigidly, so a point seen in camera frame
``t`` is, in the model frame (camera frame 0), ``T_model_camera_t @ p`` with
``T_model_camera_t = T_camera_object[0] @ inv(T_camera_object[t])`` (object frame in
between). The camera of frame ``t`` in the model frame is that transform; its inverse is
``T_camera_model`` of a silhouette keyframe.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from demograsp.camera import backproject
from demograsp.demo_folder import MASK_HAND, MASK_OBJECT, read_demo_folder
from teacher.hand_fit import HandObservation, Silhouette

__all__ = ["GroundTruth", "record", "observation_from_demo", "keypoint_errors_mm"]


@dataclass
class GroundTruth:
    """The demonstration's ground truth in the model frame (camera frame 0), metres."""

    keypoints_model: np.ndarray  # (21, 3)
    T_model_hand: np.ndarray  # (4, 4)
    joint_angles: dict[str, float]
    info: dict


def record(
    out_dir: Path,
    object_name: str = "mug",
    grasp: str = "side",
    seed: int = 0,
    frames: int = 60,
    image_scale: float = 0.5,
    object_dirs: tuple[Path, ...] = (),
    write_masks: bool = False,
) -> Path:
    """Record one simulated demonstration (``demograsp sim record-demo``) into ``out_dir``
    (``write_masks``: with the optional top-level mask/, for ``teach --masks``)."""
    from sim.demonstrator.recorder import DemoConfig, record_demo

    config = DemoConfig(
        object_name=object_name,
        grasp=grasp,
        frames=frames,
        seed=seed,
        image_scale=image_scale,
        object_dirs=list(object_dirs),
        write_masks=write_masks,
    )
    record_demo(config, Path(out_dir))
    return Path(out_dir)


def _erode(mask: np.ndarray) -> np.ndarray:
    """One-pixel erosion (drops the mixed depth readings on mask borders)."""
    from scipy.ndimage import binary_erosion

    return binary_erosion(mask, iterations=1)


def _frame_points(depth_m, mask, intrinsics, T_model_camera):
    """Masked depth points and camera-facing normals of one frame, in the model frame."""
    import open3d as o3d

    valid = mask & (depth_m > 0)
    pts = backproject(depth_m, intrinsics)[valid.reshape(-1)]
    if len(pts) < 10:
        return np.zeros((0, 3)), np.zeros((0, 3))
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.012, max_nn=20))
    cloud.orient_normals_towards_camera_location(np.zeros(3))
    normals = np.asarray(cloud.normals)
    R, t = T_model_camera[:3, :3], T_model_camera[:3, 3]
    return pts @ R.T + t, normals @ R.T


def _fuse(chunks, voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    import open3d as o3d

    pts = np.concatenate([c[0] for c in chunks])
    nrm = np.concatenate([c[1] for c in chunks])
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    cloud.normals = o3d.utility.Vector3dVector(nrm)
    cloud = cloud.voxel_down_sample(voxel_m)
    # statistical outlier removal: isolated noisy readings off the surface
    cloud, _ = cloud.remove_statistical_outlier(nb_neighbors=12, std_ratio=2.5)
    points, normals = np.asarray(cloud.points), np.asarray(cloud.normals)
    normals = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-9)
    return points, normals


def observation_from_demo(
    demo_dir: Path, voxel_m: float = 0.004, cut_m: float = 0.13, keyframes: int = 4, frame_step: int = 1
) -> tuple[HandObservation, GroundTruth]:
    """The hand fit's input from a recorded demonstration, fused with gt masks and poses.

    Args:
        demo_dir: a simulated demonstration folder (with gt/).
        voxel_m: voxel size of the fused clouds.
        cut_m: hand points farther than this from the nearest object point are dropped
            (the pipeline keeps the hand near the object; the rest of the arm is cut).
        keyframes: silhouettes (hand and object masks) of this many evenly spaced frames.
        frame_step: fuse every ``frame_step``-th frame.
    """
    from scipy.spatial import cKDTree

    demo = read_demo_folder(demo_dir)
    info, gt = demo.gt()
    T_co = gt["T_camera_object"]
    n = demo.frame_count
    hand_chunks, object_chunks = [], []
    for t in range(0, n, frame_step):
        depth, mask = demo.depth_m(t), demo.gt_mask(t)
        T_model_camera = T_co[0] @ np.linalg.inv(T_co[t])
        hand_chunks.append(_frame_points(depth, _erode(mask == MASK_HAND), demo.intrinsics, T_model_camera))
        object_chunks.append(_frame_points(depth, _erode(mask == MASK_OBJECT), demo.intrinsics, T_model_camera))
    hand_points, hand_normals = _fuse(hand_chunks, voxel_m)
    object_points, object_normals = _fuse(object_chunks, voxel_m)
    near = cKDTree(object_points).query(hand_points)[0] <= cut_m
    silhouettes = []
    for t in np.linspace(0, n - 1, keyframes).round().astype(int) if keyframes > 0 else []:
        mask = demo.gt_mask(int(t))
        silhouettes.append(
            Silhouette(mask == MASK_HAND, mask == MASK_OBJECT, demo.intrinsics, T_co[t] @ np.linalg.inv(T_co[0]))
        )
    names = info["joint_names"]
    truth = GroundTruth(
        keypoints_model=gt["keypoints_camera"][0],
        T_model_hand=gt["T_camera_hand"][0],
        joint_angles=dict(zip(names, gt["hand_joint_angles"][0].tolist())),
        info=info,
    )
    observation = HandObservation(
        hand_points[near], hand_normals[near], object_points, object_normals, tuple(silhouettes)
    )
    return observation, truth


def keypoint_errors_mm(keypoints_model: np.ndarray, truth: GroundTruth) -> dict[str, float]:
    """Thumb tip (4), index tip (8), wrist (0) errors and the mean over all 21, millimetres."""
    err = np.linalg.norm(np.asarray(keypoints_model) - truth.keypoints_model, axis=1) * 1000.0
    return {
        "thumb_tip": float(err[4]),
        "index_tip": float(err[8]),
        "wrist": float(err[0]),
        "mean21": float(err.mean()),
        "max21": float(err.max()),
    }
