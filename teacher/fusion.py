"""Stage 3: joint hand-object tracking into a TSDF, then separate object and hand volumes.

After the paper (KinectFusion with the hand steadying the tracking): the camera is
static and the hand holds the object rigidly, so hand and object move as one body. Each
frame's hand+object surface (masks from the segmentation stage; the arm beyond the wrist
and the background left out) is registered frame-to-model by Open3D's point-to-plane ICP
against the surface of a joint TSDF (Open3D's tensor ``VoxelBlockGrid``) seen from the
predicted pose, then integrated into it. A frame whose registration fails is re-localised
against the whole model (FPFH features + RANSAC, then ICP). After a full turn the last
frames are registered to the first ones, every fused frame to its neighbours and to frames
a few steps on, and a pose graph of those registrations spreads the drift (loop closure).
Then every third fused frame is registered again, twice, to the surface fused from those
frames at their poses so far (refinement: a stretch that drifted while the hand alone was
tracked is drawn back onto what the other frames agree on, and the trajectory's translation
drift goes). Finally object and hand are fused into separate volumes with the corrected poses.

Frames: the MODEL frame is the camera frame of the first frame; ``T_camera_model[t]``
maps model points into camera frame t (the TSDF's extrinsic). Depth in metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydantic import Field

from demograsp.camera import CameraIntrinsics
from demograsp.config import Section
from demograsp.errors import InputError
from demograsp.progress import NullProgress

__all__ = ["FusionConfig", "Track", "Fusion", "track_and_fuse", "MASK_HAND", "MASK_OBJECT"]

MASK_HAND, MASK_OBJECT = 1, 2


class FusionConfig(Section):
    """Tracking and fusion settings (metres unless named otherwise).

    Attributes:
        voxel_size_m: TSDF voxel edge of the tracking, object and hand volumes.
        trunc_voxels: TSDF truncation, in voxels.
        block_count: voxel blocks (8^3 voxels each) allocated per volume: 8,000 cover about
            4 m^2 of surface at 3 mm voxels, far more than a hand and a held object.
        depth_min_m, depth_max_m: depth readings used.
        forearm_cut_m: hand points farther than this from the object's centre are the arm
            beyond the wrist: left out of tracking and fusion.
        min_object_pixels: fewer object pixels than this and a frame is not fused.
        min_hand_pixels: such a frame with at least this many hand pixels is tracked by the
            hand (into the tracking volume only: the turn goes on while the hand hides the
            object or the segmenter calls all of it hand).
        icp_voxels_m, icp_distances_m, icp_iterations: the multi-scale ICP, coarse to fine.
        model_refresh_frames: the model surface is re-extracted from the TSDF this often.
        predict_window_frames: the next frame's pose is predicted from the turn over up to this
            many frames before the last tracked one (:func:`_predict`).
        icp_max_source_points, icp_max_model_points: caps on the points per ICP level (an
            even spread is kept), so large objects cost no more than small ones.
        lost_fitness, lost_rmse_m: a registration below this fitness or above this RMSE has
            lost track; the frame is re-localised against the whole model.
        relocalise_voxel_m: voxel of the FPFH features used to re-localise.
        track_max_deg: a frame registered from the frame just before it (by the object and
            hand, or the hand alone) ends at most this far from the predicted pose; else it is
            re-localised, or lost.
        relocalise_max_deg: a re-localisation this far from the predicted pose is not believed
            (a symmetric object matched the wrong way round); the bound grows by the tracked
            turn per frame for every frame since the last tracked one.
        loop_fraction: after a full turn, this share of the sequence at each end is
            registered across (loop closure).
        loop_min_turn_deg: loop closure only when the tracked turn reaches this angle.
        loop_max_correction_deg: a loop registration that turns the tracked relative pose of its
            two frames by more than this is left out (chosen on demonstrations of validation
            training shapes: the edges that turned more made the trajectory worse there).
        pair_odometry: the pose graph's edge between two fused frames at most two apart is their
            own registration (pairwise ICP from the tracked relative pose), not the tracked relative
            pose: frame-to-model tracking snaps back where it sees surface fused before, and the
            tracked relative poses of the frames where it does hold that correction, which a pose
            graph of them would keep in the stretch before (:func:`_close_loop`).
        pair_stride, pair_key_steps, pair_max_turn_deg: every ``pair_stride``-th fused frame is also
            registered to the ones ``pair_key_steps`` such frames later, those the tracking puts
            at most ``pair_max_turn_deg`` apart (enough surface in common), each an edge of the
            pose graph: a stretch stays rigid where the tracked relative poses drift.
        pair_voxel_m, pair_distances_m, pair_iterations, pair_max_points: those registrations:
            point-to-plane ICP at one voxel, correspondence distance coarse to fine, iterations
            per distance, a cap on each frame's points.
        pair_max_correction_deg: a pairwise registration that turns the tracked relative pose by
            more than this slid (a flat or round face), and is left out.
        refine_rounds: after loop closure, the frames are registered again this many times to
            the surface fused from them at their poses so far (:func:`_refine`; 0: never): a
            frame that drifted while the hand alone was tracked (the object hidden) is drawn
            back toward the surface the other frames agree on.
        refine_stride: every this-many-th fused frame is fused and registered again; the
            corrections of the frames between are interpolated.
        refine_levels: the finest this-many ICP scales are used to register again.
        refine_max_deg: a registration that would turn a frame by more than this is not believed
            (the frame keeps its pose that round).
        model_weight_threshold: TSDF weight a voxel must exceed to be part of the tracking model.
        surface_weight_threshold: TSDF weight a voxel must exceed to be part of the fused surfaces.
        seed: seeds Open3D's random draws (the RANSAC of re-localisation and loop closure), so
            a demonstration is taught the same way twice (up to thread scheduling).
        consensus_frames: frames (evenly spread over the fused ones) that vote on each fused
            object point's label (:func:`object_consensus`).
        consensus_tolerance_m: a frame sees a point when its depth there is within this of the
            point's; only such frames vote.
        consensus_min_share: an object point stays when at least this share of the frames
            that see it labelled it object (a hand part the segmenter called object in a
            few frames is voted out by the others: hand and object move together, so the
            model frame alone cannot tell them apart).
        stray_gap_m, stray_min_share, stray_far_m: the fused object surface falls into pieces
            joined within the gap; pieces with fewer than this share of the largest one's
            points, all of them farther than ``stray_far_m`` from the larger ones, are dropped
            (:func:`main_surface`; share 0: none are).
    """

    voxel_size_m: float = Field(0.003, gt=0.0005, le=0.02)
    trunc_voxels: float = Field(4.0, gt=1)
    block_count: int = Field(8000, ge=500)
    depth_min_m: float = 0.15
    depth_max_m: float = 1.5
    forearm_cut_m: float = Field(0.14, gt=0.02)
    min_object_pixels: int = Field(50, ge=1)
    min_hand_pixels: int = Field(2000, ge=1)
    icp_voxels_m: tuple[float, ...] = (0.008, 0.004, 0.0025)
    icp_distances_m: tuple[float, ...] = (0.02, 0.008, 0.005)
    icp_iterations: tuple[int, ...] = (20, 15, 10)
    model_refresh_frames: int = Field(5, ge=1)
    predict_window_frames: int = Field(8, ge=1)
    icp_max_source_points: int = Field(3000, ge=100)
    icp_max_model_points: int = Field(20000, ge=500)
    lost_fitness: float = 0.5
    lost_rmse_m: float = 0.005
    relocalise_voxel_m: float = 0.008
    track_max_deg: float = Field(15.0, gt=0)
    relocalise_max_deg: float = Field(45.0, gt=0)
    loop_fraction: float = Field(0.12, ge=0, le=0.5)
    loop_min_turn_deg: float = 300.0
    loop_max_correction_deg: float = Field(3.0, gt=0)
    pair_odometry: bool = True
    pair_stride: int = Field(3, ge=1)
    pair_key_steps: tuple[int, ...] = (1, 2, 4, 8)
    pair_max_turn_deg: float = Field(30.0, gt=0)
    pair_voxel_m: float = Field(0.004, gt=0.0005)
    pair_distances_m: tuple[float, ...] = (0.012, 0.006)
    pair_iterations: int = Field(15, ge=1)
    pair_max_points: int = Field(1500, ge=100)
    pair_max_correction_deg: float = Field(3.0, gt=0)
    refine_rounds: int = Field(2, ge=0, le=20)
    refine_stride: int = Field(3, ge=1)
    refine_levels: int = Field(2, ge=1)
    refine_max_deg: float = Field(4.0, gt=0)
    model_weight_threshold: float = 0.5
    surface_weight_threshold: float = 1.5
    seed: int = 0
    consensus_frames: int = Field(60, ge=1)
    consensus_tolerance_m: float = Field(0.006, gt=0)
    consensus_min_share: float = Field(0.5, ge=0, le=1)
    stray_gap_m: float = Field(0.015, gt=0)
    stray_min_share: float = Field(0.05, ge=0, le=1)
    stray_far_m: float = Field(0.05, ge=0)


@dataclass
class Track:
    """The tracked trajectory.

    Attributes:
        T_camera_model: (N, 4, 4) pose of every frame (identity for frame 0).
        status: per frame "first", "tracked", "relocalised", "lost" (not fused), "hand"
            (too few object pixels, tracked by the hand into the tracking volume, not fused)
            or "skipped" (too few object pixels, not tracked).
        fitness, rmse_m: of each frame's final registration (NaN where none).
        loop_edges: loop-closure registrations that were added to the pose graph.
        first: the frame whose camera frame is the model frame (the first usable one).
    """

    T_camera_model: np.ndarray
    status: list[str]
    fitness: np.ndarray
    rmse_m: np.ndarray
    loop_edges: int = 0
    first: int = 0

    @property
    def used(self) -> np.ndarray:
        return np.array([s in ("first", "tracked", "relocalised") for s in self.status])

    @property
    def turned_deg(self) -> float:
        """How far the object turned over the frames tracked (fused, or tracked by the hand): the
        sum of the rotations between them, degrees.
        """
        used = np.flatnonzero(self.used | np.array([s == "hand" for s in self.status]))
        poses = self.T_camera_model
        return float(sum(_rotation_deg(poses[b] @ np.linalg.inv(poses[a])) for a, b in zip(used[:-1], used[1:])))

    @property
    def residual_m(self) -> float:
        """RMS of the per-frame ICP residuals over the frames used."""
        r = self.rmse_m[self.used & np.isfinite(self.rmse_m)]
        return float(np.sqrt(np.mean(r**2))) if len(r) else float("nan")


@dataclass
class Fusion:
    """Stage output: the trajectory and the separate object and hand volumes."""

    track: Track
    object_volume: object  # open3d.t.geometry.VoxelBlockGrid
    hand_volume: object
    config: FusionConfig
    timings_s: dict[str, float] = field(default_factory=dict)

    def object_cloud(self):
        """The object's fused surface (model frame): an Open3D tensor point cloud with normals and colours."""
        return self.object_volume.extract_point_cloud(self.config.surface_weight_threshold)

    def hand_cloud(self):
        return self.hand_volume.extract_point_cloud(self.config.surface_weight_threshold)

    def object_mesh(self):
        """Marching cubes of the object volume (model frame), an Open3D tensor triangle mesh."""
        return self.object_volume.extract_triangle_mesh(self.config.surface_weight_threshold)


def _o3c():
    import open3d.core as o3c

    return o3c


def _new_volume(config: FusionConfig):
    import open3d as o3d

    o3c = _o3c()
    return o3d.t.geometry.VoxelBlockGrid(
        attr_names=("tsdf", "weight", "color"),
        attr_dtypes=(o3c.float32, o3c.float32, o3c.float32),
        attr_channels=((1), (1), (3)),
        voxel_size=config.voxel_size_m,
        block_resolution=8,
        block_count=config.block_count,
        device=o3c.Device("CPU:0"),
    )


class _Frame:
    """One frame's masked depth images (uint16 mm) and the foreground points for tracking.

    A frame with enough object pixels is ``usable``: its points are the object and the hand
    within ``forearm_cut_m`` of the object's median point. A frame without them (the object
    hidden behind the hand, or all of it called hand) but with ``min_hand_pixels`` of hand is
    ``hand_only``: it can still be tracked by the hand that holds the object
    (:meth:`crop_about`, about where the object is predicted to be), never fused.
    """

    def __init__(self, color, depth_mm, labels, intrinsics: CameraIntrinsics, config: FusionConfig):
        self.color = color
        self.config = config
        lo, hi = int(config.depth_min_m * 1000), int(config.depth_max_m * 1000)
        rows, cols = np.nonzero((labels > 0) & (depth_mm >= lo) & (depth_mm <= hi))
        z = depth_mm[rows, cols].astype(np.float32) / 1000.0
        x = (cols - intrinsics.cx) / intrinsics.fx * z
        y = (rows - intrinsics.cy) / intrinsics.fy * z
        is_object = labels[rows, cols] == MASK_OBJECT
        self.object_pixels = int(is_object.sum())
        self.usable = self.object_pixels >= config.min_object_pixels
        self.hand_only = not self.usable and int((~is_object).sum()) >= config.min_hand_pixels
        self.shape = depth_mm.shape
        self._all = (np.stack([x, y, z], axis=1), rows, cols, depth_mm[rows, cols], is_object)
        self.centre = None
        if self.usable:
            self.centre = np.median(np.stack([x[is_object], y[is_object], z[is_object]], axis=1), axis=0)
            self.crop_about(self.centre)
        elif not self.hand_only:
            self.crop_about(None)

    def crop_about(self, centre_camera: np.ndarray | None) -> None:
        """Keep the object and the hand within ``forearm_cut_m`` of ``centre_camera`` (the arm
        beyond the wrist is left out); None: the object alone. Once: the rest is let go.
        """
        xyz, rows, cols, mm, is_object = self._all
        self._all = None
        keep = is_object.copy()
        if centre_camera is not None:
            keep |= ~is_object & (np.sum((xyz - centre_camera) ** 2, axis=1) <= self.config.forearm_cut_m**2)
        self.points = xyz[keep].astype(np.float32)
        self._pixels = (rows[keep], cols[keep], mm[keep], is_object[keep])

    def depth(self, which: str) -> np.ndarray:
        """Depth (uint16 mm) of "object", "hand" or "joint" pixels, 0 elsewhere."""
        rows, cols, mm, is_object = self._pixels
        pick = {"object": is_object, "hand": ~is_object, "joint": np.ones_like(is_object)}[which]
        out = np.zeros(self.shape, np.uint16)
        out[rows[pick], cols[pick]] = mm[pick]
        return out


_MIN_TRACK_POINTS = 50  # a frame tracked by the hand with fewer points left by its crop is skipped
_MIN_INTEGRATED_PX = 16  # fewer readings of a kind in a frame are not integrated (one reading touched no block)


def _integrate(volume, depth_mm: np.ndarray, color: np.ndarray, K, T_camera_model: np.ndarray, config: FusionConfig):
    import open3d as o3d

    if np.count_nonzero((depth_mm > 0) & (depth_mm <= 1000.0 * config.depth_max_m)) < _MIN_INTEGRATED_PX:
        return  # (almost) nothing of this kind in the frame: Open3D aborts on a depth that touches no block
    o3c = _o3c()
    depth = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(depth_mm)))
    colour = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(color)))
    extrinsic = o3c.Tensor(np.ascontiguousarray(T_camera_model), o3c.float64)
    blocks = volume.compute_unique_block_coordinates(
        depth, K, extrinsic, 1000.0, config.depth_max_m, config.trunc_voxels
    )
    volume.integrate(blocks, depth, colour, K, extrinsic, 1000.0, config.depth_max_m, config.trunc_voxels)


def _cloud(points: np.ndarray, normals: np.ndarray | None = None):
    import open3d as o3d

    o3c = _o3c()
    pc = o3d.t.geometry.PointCloud(o3c.Tensor(np.ascontiguousarray(points, dtype=np.float32)))
    if normals is not None:
        pc.point.normals = o3c.Tensor(np.ascontiguousarray(normals, dtype=np.float32))
    return pc


class _Model:
    """The joint TSDF's surface in the model frame, re-extracted every few frames and kept
    downsampled at each ICP scale.
    """

    def __init__(self, volume, config: FusionConfig):
        self.volume = volume
        self.config = config
        self.points = np.zeros((0, 3), np.float32)
        self.normals = np.zeros((0, 3), np.float32)
        self.centre = np.zeros(3)
        self.levels: list[tuple[np.ndarray, np.ndarray]] = []

    def refresh(self) -> None:
        pc = self.volume.extract_point_cloud(self.config.model_weight_threshold)
        if "positions" not in pc.point or len(pc.point.positions) == 0:
            return
        # the volume hands its points out in its hash map's order: sorted, the points each level
        # keeps do not depend on that order (Open3D's parallel ICP still differs run to run)
        self.points, self.normals = _ordered(pc.point.positions.numpy(), pc.point.normals.numpy())
        self.centre = self.points.astype(np.float64).mean(axis=0)
        self.levels = []
        for voxel in self.config.icp_voxels_m:
            down = pc.voxel_down_sample(voxel)
            points, normals = _ordered(down.point.positions.numpy(), down.point.normals.numpy())
            keep = _spread(len(points), self.config.icp_max_model_points)
            self.levels.append((points[keep], normals[keep]))

    def seen_from(self, T_camera_model: np.ndarray, level: int | None = None):
        """The surface points facing a camera at ``T_camera_model`` (a point cloud with normals)."""
        points, normals = (self.points, self.normals) if level is None else self.levels[level]
        eye = np.linalg.inv(T_camera_model)[:3, 3]
        facing = np.einsum("ij,ij->i", normals, eye - points) > 0
        return _cloud(points[facing], normals[facing])


def _ordered(points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (and their normals) sorted by position: x, then y, then z."""
    order = np.lexsort((points[:, 2], points[:, 1], points[:, 0]))
    return points[order], normals[order]


def _downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """One point per occupied voxel (the first), a fast stand-in for a centroid grid."""
    cells = np.floor(points / voxel).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    _, first = np.unique(keys, return_index=True)
    return points[np.sort(first)]


def _spread(count: int, most: int) -> np.ndarray:
    """Indices of at most ``most`` of ``count`` items, evenly spread (deterministic)."""
    return np.arange(count) if count <= most else np.linspace(0, count - 1, most).astype(np.int64)


def _cap(points: np.ndarray, most: int) -> np.ndarray:
    """At most ``most`` of the points, evenly spread."""
    return points[_spread(len(points), most)]


def _icp(points_camera: np.ndarray, model: _Model, init_model_camera: np.ndarray, config: FusionConfig):
    """Coarse-to-fine point-to-plane ICP of a frame's points (camera frame) onto the model surface."""
    import open3d as o3d

    o3c = _o3c()
    reg = o3d.t.pipelines.registration
    T = np.asarray(init_model_camera, dtype=np.float64)
    result = None
    finest = _downsample(points_camera, min(config.icp_voxels_m))  # coarser levels start from it
    for level, (voxel, distance, iterations) in enumerate(
        zip(config.icp_voxels_m, config.icp_distances_m, config.icp_iterations)
    ):
        source = _cloud(_cap(_downsample(finest, voxel), config.icp_max_source_points))
        target = model.seen_from(np.linalg.inv(T), level)
        try:
            result = reg.icp(
                source,
                target,
                distance,
                o3c.Tensor(T, o3c.float64),
                reg.TransformationEstimationPointToPlane(),
                reg.ICPConvergenceCriteria(1e-6, 1e-6, int(iterations)),
            )
        except RuntimeError:  # Open3D: "Singular 6x6 linear system" (too few or degenerate correspondences)
            return _Failed(o3c.Tensor(T, o3c.float64))
        T = result.transformation.numpy()
    return result


@dataclass
class _Failed:
    """An ICP that could not be solved: the frame counts as lost."""

    transformation: object
    fitness: float = 0.0
    inlier_rmse: float = float("inf")


def _relocalise(source_points: np.ndarray, model: _Model, config: FusionConfig) -> np.ndarray | None:
    """T_model_camera of a frame against the whole model by FPFH + RANSAC, or None."""
    import open3d as o3d

    if len(model.points) < 50 or len(source_points) < 50:
        return None
    reg = o3d.pipelines.registration
    voxel = config.relocalise_voxel_m
    src = _cloud(_downsample(source_points, voxel)).to_legacy()
    tgt = _cloud(model.points, model.normals).voxel_down_sample(voxel).to_legacy()
    for pc in (src, tgt):
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * voxel, max_nn=30))
    feature = o3d.geometry.KDTreeSearchParamHybrid(radius=6 * voxel, max_nn=100)
    f_src = reg.compute_fpfh_feature(src, feature)
    f_tgt = reg.compute_fpfh_feature(tgt, feature)
    result = reg.registration_ransac_based_on_feature_matching(
        src,
        tgt,
        f_src,
        f_tgt,
        True,
        2 * voxel,
        reg.TransformationEstimationPointToPoint(False),
        3,
        [reg.CorrespondenceCheckerBasedOnDistance(2 * voxel)],
        reg.RANSACConvergenceCriteria(20000, 0.999),
    )
    return result.transformation if result.fitness > 0.2 else None


def _predict(poses: np.ndarray, good: list[int], t: int, centre_model: np.ndarray, window: int) -> np.ndarray:
    """The pose of frame ``t`` if the hand keeps turning as it did over the last tracked frames.

    Constant velocity, per frame, measured between the last tracked frame and the earliest
    tracked one at most ``window`` frames before it (over one frame, the noise of two poses
    multiplied by a long gap puts the prediction far off): the turn about ``centre_model``
    (the model's centre, model frame) and the straight motion of that centre. The last pose
    when only one is known.
    """
    from scipy.spatial.transform import Rotation

    if len(good) < 2:
        return poses[good[-1]]
    b = good[-1]
    a = good[-2]
    for k in reversed(good[:-1]):
        if b - k > window:
            break
        a = k
    rate = (t - b) / max(b - a, 1)
    turn = poses[b][:3, :3] @ poses[a][:3, :3].T  # the turn from a to b, in the camera frame
    centre_a = poses[a][:3, :3] @ centre_model + poses[a][:3, 3]
    centre_b = poses[b][:3, :3] @ centre_model + poses[b][:3, 3]
    out = np.eye(4)
    out[:3, :3] = Rotation.from_rotvec(Rotation.from_matrix(turn).as_rotvec() * rate).as_matrix() @ poses[b][:3, :3]
    out[:3, 3] = centre_b + rate * (centre_b - centre_a) - out[:3, :3] @ centre_model
    return out


def _relocalise_bound_deg(poses: np.ndarray, good: list[int], t: int, config: FusionConfig) -> float:
    """How far from the prediction a re-localisation may be: the config's bound, plus the tracked
    turn per frame for each frame since the last tracked one (the prediction's doubt grows).
    """
    if len(good) < 2:
        return 180.0
    a, b = good[-2], good[-1]
    per_frame = _rotation_deg(poses[b] @ np.linalg.inv(poses[a])) / max(b - a, 1)
    return config.relocalise_max_deg + per_frame * (t - b - 1)


def _rotation_deg(T: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(T[:3, :3]) - 1) / 2, -1, 1))))


def track_and_fuse(
    color: np.ndarray,
    depth_mm: np.ndarray,
    labels: np.ndarray,
    intrinsics: CameraIntrinsics,
    config: FusionConfig = FusionConfig(),
    progress=None,
) -> Fusion:
    """Track hand and object through the frames, close the loop, fuse object and hand apart.

    Args:
        color: (N, H, W, 3) uint8 RGB frames.
        depth_mm: (N, H, W) uint16 depth in millimetres (0 = no reading).
        labels: (N, H, W) uint8 masks, 0 background, 1 hand (with forearm), 2 object.
        intrinsics: the camera model of every frame.
        config: tracking and fusion settings.
        progress: updated once per frame.

    Raises:
        InputError: the object is not seen in the first usable frames, or tracking was lost
            in most frames.
    """
    import time

    import open3d as o3d

    progress = progress or NullProgress()
    o3d.utility.random.seed(config.seed)
    o3c = _o3c()
    n = len(depth_mm)
    K = o3c.Tensor(intrinsics.matrix(), o3c.float64)
    poses = np.tile(np.eye(4), (n, 1, 1))
    status = ["skipped"] * n
    fitness = np.full(n, np.nan)
    rmse = np.full(n, np.nan)
    joint = _new_volume(config)
    model = _Model(joint, config)
    frames: list[_Frame | None] = [None] * n
    t0 = time.perf_counter()
    first = None
    good: list[int] = []
    object_centres: list[np.ndarray] = []  # the object's median point of each fused frame, model frame
    since_refresh = 0
    for t in range(n):
        frame = _Frame(color[t], depth_mm[t], labels[t], intrinsics, config)
        frames[t] = frame
        progress.update(1)
        if not frame.usable and not (frame.hand_only and first is not None):
            if frame.hand_only:  # before the first usable frame: nothing to track it against
                frame.crop_about(None)
            continue
        if first is None:
            first = t
            poses[t] = np.eye(4)  # the model frame is the camera frame of the first usable frame
            status[t] = "first"
            object_centres.append(frame.centre)
            _integrate(joint, frame.depth("joint"), frame.color, K, poses[t], config)
            model.refresh()
            good.append(t)
            continue
        T_pred = _predict(poses, good, t, model.centre, config.predict_window_frames)
        if frame.hand_only:  # tracked by the hand about where the object should be; never fused
            centre_model = np.median(object_centres, axis=0)
            frame.crop_about(T_pred[:3, :3] @ centre_model + T_pred[:3, 3])
            if len(frame.points) < _MIN_TRACK_POINTS:  # no hand near where the object should be: skipped
                continue
        result = _icp(frame.points, model, np.linalg.inv(T_pred), config)
        ok = float(result.fitness) >= config.lost_fitness and float(result.inlier_rmse) <= config.lost_rmse_m
        T_model_camera = result.transformation.numpy()
        if ok and t - good[-1] > 1:
            # after a gap, ICP from a doubtful prediction can settle on a turned copy of a
            # symmetric shape: a registration far from the prediction is not believed
            ok = _rotation_deg(T_model_camera @ T_pred) <= _relocalise_bound_deg(poses, good, t, config)
        elif ok:
            # nor, from the frame before, one that turns much more than the steady turn predicts
            # (the duck's side demonstration, 6 runs in 18: ICP slid 36-54 degrees in one frame
            # where the object came back into view after 50 frames tracked by the hand)
            ok = _rotation_deg(T_model_camera @ T_pred) <= config.track_max_deg
        how = "hand" if frame.hand_only else "tracked"
        if not ok and not frame.hand_only:
            guess = _relocalise(frame.points, model, config)
            # a symmetric object can be matched upside down: a re-localisation far from where the
            # steady turn puts the frame is not believed
            if guess is not None and _rotation_deg(np.linalg.inv(guess) @ np.linalg.inv(T_pred)) <= (
                _relocalise_bound_deg(poses, good, t, config)
            ):
                result = _icp(frame.points, model, guess, config)
                ok = float(result.fitness) >= config.lost_fitness and float(result.inlier_rmse) <= config.lost_rmse_m
                T_model_camera = result.transformation.numpy()
                # and where ICP took it from there, too
                ok = ok and _rotation_deg(T_model_camera @ T_pred) <= _relocalise_bound_deg(poses, good, t, config)
                how = "relocalised"
        fitness[t], rmse[t] = float(result.fitness), float(result.inlier_rmse)
        if not ok:
            status[t] = "skipped" if frame.hand_only else "lost"
            continue
        poses[t] = np.linalg.inv(T_model_camera)
        status[t] = how
        if not frame.hand_only:
            object_centres.append(T_model_camera[:3, :3] @ frame.centre + T_model_camera[:3, 3])
        _integrate(joint, frame.depth("joint"), frame.color, K, poses[t], config)
        good.append(t)
        since_refresh += 1
        if since_refresh >= config.model_refresh_frames:
            model.refresh()
            since_refresh = 0
    if first is None:
        raise InputError(
            "the object is never separated from the hand and background in any frame "
            f"(fewer than {config.min_object_pixels} object pixels each); check the masks/segmentation"
        )
    track = Track(poses, status, fitness, rmse, first=first)
    used = int(track.used.sum())
    if used < max(3, 0.5 * sum(s not in ("skipped", "hand") for s in status)):
        raise InputError(
            f"tracking failed: only {used} of {n} frames could be registered; "
            "turn the object more slowly or keep it and the hand in view"
        )
    timings = {"tracking": time.perf_counter() - t0}

    t1 = time.perf_counter()
    track.loop_edges = _close_loop(track, frames, config)
    timings["loop_closure"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    _refine(track, frames, K, config)
    timings["refinement"] = time.perf_counter() - t1

    t2 = time.perf_counter()
    object_volume, hand_volume = _new_volume(config), _new_volume(config)
    for t in np.flatnonzero(track.used):
        frame = frames[t]
        _integrate(object_volume, frame.depth("object"), frame.color, K, track.T_camera_model[t], config)
        _integrate(hand_volume, frame.depth("hand"), frame.color, K, track.T_camera_model[t], config)
    timings["fusion"] = time.perf_counter() - t2
    del o3d
    return Fusion(track, object_volume, hand_volume, config, timings)


def object_consensus(
    points_model: np.ndarray,
    labels: np.ndarray,
    depth_mm: np.ndarray,
    intrinsics: CameraIntrinsics,
    track: Track,
    config: FusionConfig,
    label: int = MASK_OBJECT,
) -> np.ndarray:
    """Which fused object points the frames agree are object (or ``label``): a boolean mask.

    Each point (model frame) is projected into up to ``consensus_frames`` fused frames; a
    frame whose depth at that pixel is within ``consensus_tolerance_m`` of the point sees it
    and votes its label there. A point stays when the object votes reach
    ``consensus_min_share`` of the votes; points no frame sees (under the fingers) stay.
    """
    used = np.flatnonzero(track.used)
    if len(used) == 0 or len(points_model) == 0:
        return np.ones(len(points_model), dtype=bool)
    pick = used[_spread(len(used), config.consensus_frames)]
    h, w = depth_mm.shape[1:]
    votes_object = np.zeros(len(points_model), np.int32)
    votes_all = np.zeros(len(points_model), np.int32)
    for t in pick:
        T = track.T_camera_model[t]
        p = points_model @ T[:3, :3].T + T[:3, 3]
        z = p[:, 2]
        ok = z > 1e-3
        u = np.full(len(p), -1, np.int64)
        v = np.full(len(p), -1, np.int64)
        u[ok] = np.floor(intrinsics.fx * p[ok, 0] / z[ok] + intrinsics.cx).astype(np.int64)
        v[ok] = np.floor(intrinsics.fy * p[ok, 1] / z[ok] + intrinsics.cy).astype(np.int64)
        ok &= (u >= 0) & (u < w) & (v >= 0) & (v < h)
        idx = np.flatnonzero(ok)
        measured = depth_mm[t][v[idx], u[idx]].astype(np.float64) / 1000.0
        sees = (measured > 0) & (np.abs(measured - z[idx]) <= config.consensus_tolerance_m)
        said = labels[t][v[idx], u[idx]]
        seen = idx[sees & (said > 0)]
        votes_all[seen] += 1
        votes_object[seen] += said[sees & (said > 0)] == label
    return (votes_all == 0) | (votes_object >= config.consensus_min_share * votes_all)


def main_surface(points_model: np.ndarray, config: FusionConfig) -> np.ndarray:
    """Which fused object points belong to the object's body: a boolean mask.

    The points fall into pieces, each joined within ``stray_gap_m``. The largest piece stays,
    and so does every piece with at least ``stray_min_share`` of its points (the body);
    smaller pieces all farther than ``stray_far_m`` from the body are dropped: background or
    arm the segmenter called object in a few frames, fused into small scraps away from the
    object (a scrap of wall 0.37 m behind a banana). Nearer ones stay (the object seen in
    pieces). All stay when the share is 0.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = len(points_model)
    if n == 0 or config.stray_min_share <= 0:
        return np.ones(n, dtype=bool)
    pairs = cKDTree(points_model).query_pairs(config.stray_gap_m, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, piece = connected_components(graph, directed=False)
    sizes = np.bincount(piece)
    body = ((sizes >= config.stray_min_share * sizes.max()) | (sizes == sizes.max()))[piece]
    if body.all():
        return body
    # a small piece near the body is most likely the object seen in pieces (past a finger)
    near, _ = cKDTree(points_model[body]).query(points_model[~body], distance_upper_bound=config.stray_far_m)
    close = np.zeros(len(sizes), dtype=bool)
    close[piece[~body][np.isfinite(near)]] = True
    return body | close[piece]


def _close_loop(track: Track, frames, config: FusionConfig) -> int:
    """Register the last frames of a full turn to the first ones and optimise a pose graph.

    The graph's nodes are the fused frames. Its edges: the loop registrations (last frames to
    first ones, which may be pruned as outliers); between consecutive fused frames, their own
    registration (``pair_odometry``; the tracked relative pose across a longer gap, or where
    that registration fails); and the registrations of every ``pair_stride``-th frame to the
    ones a few such frames later (``pair_key_steps``). Pairwise registrations rather than the
    tracked relative poses: frame-to-model tracking draws a drifted stretch back onto surface
    fused before as it comes into view again, over a few frames, and the tracked relative poses
    of those frames hold that correction. Optimised with them, the stretch before kept its
    drift (the duck's side demonstration: 1.5-2 degrees over the 70 frames after the object
    came out from behind the hand, 3 degrees at most); the pairwise edges say the stretch is
    rigid with the frames after it, which the loop ties to the first ones.

    Returns the number of loop edges added (0 when the turn is not full or none registers:
    then the poses are left as tracked).
    """
    import open3d as o3d

    used = np.flatnonzero(track.used)
    if len(used) < 10 or config.loop_fraction <= 0:
        return 0
    poses = track.T_camera_model
    if track.turned_deg < config.loop_min_turn_deg:
        return 0
    k = max(1, int(round(config.loop_fraction * len(used))))
    heads, tails = used[:k], used[-k:]
    reg = o3d.pipelines.registration
    graph = reg.PoseGraph()
    for t in used:
        graph.nodes.append(reg.PoseGraphNode(np.linalg.inv(poses[t])))  # node pose: T_model_camera
    index = {t: i for i, t in enumerate(used)}
    voxel = config.icp_voxels_m[0]
    clouds: dict[tuple[int, float], object] = {}

    def cloud(t, at=voxel, most=None, normals=False):
        """Frame t's points at voxel ``at``; normals only where asked (a point-to-plane target:
        the sources and the information matrices use the points alone).
        """
        if (t, at) not in clouds:
            points = _downsample(frames[t].points, at)
            clouds[t, at] = _cloud(points if most is None else _cap(points, most)).to_legacy()
        pc = clouds[t, at]
        if normals and not pc.has_normals():
            pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * at, max_nn=30))
        return pc

    def relative(a, b):  # the tracked camera a -> camera b
        return poses[b] @ np.linalg.inv(poses[a])

    def edge(a, b, T_ab, uncertain):
        info = reg.get_information_matrix_from_point_clouds(cloud(a), cloud(b), 2 * voxel, T_ab)
        graph.edges.append(reg.PoseGraphEdge(index[a], index[b], T_ab, info, uncertain=uncertain))

    added = 0
    step = max(1, k // 4)
    for a in heads[::step]:
        for b in tails[::step]:
            T_init = relative(a, b)
            result = reg.registration_icp(
                cloud(a),
                cloud(b, normals=True),
                2.5 * config.icp_distances_m[0],
                T_init,
                reg.TransformationEstimationPointToPlane(),
            )
            if result.fitness < config.lost_fitness or result.inlier_rmse > config.lost_rmse_m:
                continue
            # an edge that turns the tracked relative pose by more than a turn's drift slid (flat
            # faces): the cracker box's one edge turned it 6.4 degrees where tracking had drifted 0.9
            correction = np.asarray(result.transformation) @ np.linalg.inv(T_init)
            if _rotation_deg(correction) > config.loop_max_correction_deg:
                continue
            edge(a, b, np.asarray(result.transformation), uncertain=True)
            added += 1
    if not added:
        return 0

    def pairwise(a, b):
        """Frame a registered to frame b (T camera a -> camera b), or None."""
        T_init = T = relative(a, b)
        source = cloud(a, config.pair_voxel_m, config.pair_max_points)
        target = cloud(b, config.pair_voxel_m, config.pair_max_points, normals=True)
        for distance in config.pair_distances_m:
            result = reg.registration_icp(
                source,
                target,
                distance,
                T,
                reg.TransformationEstimationPointToPlane(),
                reg.ICPConvergenceCriteria(1e-7, 1e-7, config.pair_iterations),
            )
            T = np.asarray(result.transformation)
        if result.fitness < config.lost_fitness or result.inlier_rmse > config.lost_rmse_m:
            return None
        return T if _rotation_deg(T @ np.linalg.inv(T_init)) <= config.pair_max_correction_deg else None

    for a, b in zip(used[:-1], used[1:]):  # odometry
        T_ab = pairwise(a, b) if config.pair_odometry and b - a <= 2 else None
        edge(a, b, relative(a, b) if T_ab is None else T_ab, uncertain=False)
    keys = used[:: config.pair_stride]
    for i, a in enumerate(keys):
        for s in config.pair_key_steps:
            if i + s >= len(keys) or _rotation_deg(relative(a, keys[i + s])) > config.pair_max_turn_deg:
                continue
            T_ab = pairwise(a, keys[i + s])
            if T_ab is not None:
                edge(a, keys[i + s], T_ab, uncertain=False)
    option = reg.GlobalOptimizationOption(
        max_correspondence_distance=2 * voxel, edge_prune_threshold=0.25, reference_node=0
    )
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        reg.global_optimization(
            graph, reg.GlobalOptimizationLevenbergMarquardt(), reg.GlobalOptimizationConvergenceCriteria(), option
        )
    for t in used:
        track.T_camera_model[t] = np.linalg.inv(graph.nodes[index[t]].pose)
    return added


def _refine(track: Track, frames, K, config: FusionConfig) -> None:
    """Register the fused frames again to the surface fused from them, ``refine_rounds`` times.

    Frame-to-model tracking keeps the error of a stretch tracked by the hand alone (the object
    hidden behind it) in every frame after it, and loop closure spreads the error at the turn's
    end over the whole turn: the duck's side demonstration came back 2.5-3.5 degrees off where the
    object reappeared, and most side demonstrations drifted 2-5 mm. Each round fuses every
    ``refine_stride``-th frame at its pose so far into one surface and registers those frames to
    it again (the finest ``refine_levels`` ICP scales, half their iterations); the corrections of
    the frames between are interpolated, and the first frame stays the model frame. A
    registration that fails, or turns a frame by more than ``refine_max_deg``, leaves it where it
    was that round. Each frame's own surface is part of the one it is registered to, and a nearly
    round object lets a registration slide about its axis: more rounds spread a drift rather than
    remove it (two were chosen; see ``benchmarks/tracking_bench.py --refine-rounds``).
    """
    from scipy.spatial.transform import Rotation

    used = np.flatnonzero(track.used)
    if config.refine_rounds <= 0 or len(used) < 3:
        return
    levels = min(config.refine_levels, len(config.icp_voxels_m))
    fine = config.model_copy(
        update={
            "icp_voxels_m": config.icp_voxels_m[-levels:],
            "icp_distances_m": config.icp_distances_m[-levels:],
            "icp_iterations": tuple(max(1, i // 2) for i in config.icp_iterations[-levels:]),
            "icp_max_source_points": min(config.icp_max_source_points, 1500),
            "icp_max_model_points": min(config.icp_max_model_points, 8000),
        }
    )
    keys = np.unique(np.r_[used[:: config.refine_stride], used[-1]])
    sources = {t: _downsample(frames[t].points, min(fine.icp_voxels_m)) for t in keys}
    poses = track.T_camera_model
    for _ in range(config.refine_rounds):
        volume = _new_volume(config)
        for t in keys:
            _integrate(volume, frames[t].depth("joint"), frames[t].color, K, poses[t], config)
        model = _Model(volume, fine)
        model.refresh()
        rotvecs = np.zeros((len(keys), 3))
        shifts = np.zeros((len(keys), 3))
        for i, t in enumerate(keys):
            result = _icp(sources[t], model, np.linalg.inv(poses[t]), fine)
            if float(result.fitness) < config.lost_fitness or float(result.inlier_rmse) > config.lost_rmse_m:
                continue
            correction = np.linalg.inv(result.transformation.numpy()) @ np.linalg.inv(poses[t])  # camera frame
            if _rotation_deg(correction) > config.refine_max_deg:
                continue
            rotvecs[i] = Rotation.from_matrix(correction[:3, :3]).as_rotvec()
            shifts[i] = correction[:3, 3]
        corrections = np.tile(np.eye(4), (len(used), 1, 1))
        rv = np.stack([np.interp(used, keys, rotvecs[:, j]) for j in range(3)], axis=1)
        corrections[:, :3, :3] = Rotation.from_rotvec(rv).as_matrix()
        corrections[:, :3, 3] = np.stack([np.interp(used, keys, shifts[:, j]) for j in range(3)], axis=1)
        first = list(used).index(track.first)
        anchor = np.linalg.inv(corrections[first] @ poses[track.first]) @ poses[track.first]
        for i, t in enumerate(used):
            poses[t] = corrections[i] @ poses[t] @ anchor
