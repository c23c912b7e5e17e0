"""The teacher: a chain of stages, each a pure function ``(inputs, config) -> output``, and a runner.

    frames     (teacher.frames)        demonstration folder -> frames in memory, checked
    segment    (teacher.segmentation)  RGB-D -> background / hand / object masks (or the user's, --masks)
    fuse       (teacher.fusion)        joint tracking into a TSDF, loop closure, refinement, object and hand volumes
    complete   (teacher.completion)    the 3D U-Net fills in what was never seen (off with --no-completion)
    object     (teacher.grasp)         the object frame (T_camera0_object)
    hand       (teacher.hand_fit)      the articulated hand fitted to the fused hand surface and masks
    grasp      (teacher.grasp)         the HSR grasp from thumb, index and wrist
    record     (teacher.record)        the library record

:class:`Teacher` runs them with a progress bar per stage and returns a :class:`TeachResult`;
:func:`teach` also writes the record into a library. Transport-free: the teacher service
and the CLI wrap it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from demograsp.errors import InputError
from teacher.config import TeacherConfig
from teacher.frames import DemoFrames, load_frames

__all__ = ["Teacher", "TeachResult", "teach", "STAGES"]

STAGES = ("frames", "segment", "fuse", "complete", "object", "hand", "masks", "grasp", "record")


@dataclass
class TeachResult:
    """Everything the teacher produced for one demonstration.

    Attributes:
        record: the library record (not yet stored).
        frames_used: frames fused / frames in the folder.
        timings_s: wall time per stage.
        quality: the record's quality figures.
        mask_source: "segmenter" or "user" (``--masks``).
        labels: (N, H, W) the masks the stages used.
        fusion, hand_fit, grasp: the stages' full outputs (for the debug pages and benchmarks).
        completion: shape completion's output (:class:`teacher.completion.Completion`), None
            with ``--no-completion``.
        observed_points, observed_normals: the fused object surface before completion (model frame).
        T_model_object: the object frame in the model frame (camera frame 0).
        hand_observation: what the hand fit saw (:class:`teacher.hand_fit.HandObservation`),
            to fit it again with other settings (``benchmarks/hand_fit_taught_bench.py``).
    """

    record: object
    frames_used: int
    frames_total: int
    timings_s: dict[str, float]
    quality: dict[str, float]
    mask_source: str
    labels: np.ndarray
    fusion: object
    hand_fit: object
    grasp: object
    T_model_object: np.ndarray
    frames: DemoFrames | None = None
    version: int | None = None
    record_id: str | None = None
    warnings: list[str] = field(default_factory=list)
    alignment: object | None = None  # set when the demonstration joined a stored record
    completion: object | None = None
    observed_points: np.ndarray | None = None
    observed_normals: np.ndarray | None = None
    hand_observation: object | None = None

    def summary(self) -> dict:
        """The figures the CLI prints (and --json carries)."""
        g = self.grasp
        return {
            "name": self.record.name,
            "frames_used": self.frames_used,
            "frames_total": self.frames_total,
            "mask_source": self.mask_source,
            "timings_s": {k: round(v, 3) for k, v in self.timings_s.items()},
            "tracking_residual_m": self.quality.get("tracking_residual_m"),
            "hand_fit_residual_m": self.quality.get("hand_fit_residual_m"),
            "segmentation_confidence": self.quality.get("segmentation_confidence"),
            "grasp_kind": g.kind,
            "opening_m": round(float(g.opening_m), 4),
            "completion": self.record.provenance.get("completion", {}),
            "version": self.version,
            "record_id": self.record_id,
            "joined_stored_record": None
            if self.alignment is None
            else {
                "fitness": round(self.alignment.fitness, 3),
                "rmse_m": round(self.alignment.rmse_m, 5),
                "T_stored_new": np.round(self.alignment.T_stored_new, 6).reshape(-1).tolist(),
            },
            "warnings": self.warnings,
        }


class _Stages:
    """Times each stage and shows a progress bar for it."""

    def __init__(self, show: bool):
        self.show = show
        self.timings: dict[str, float] = {}

    def bar(self, total: int | None, name: str):
        from demograsp.progress import progress_bar

        return progress_bar(total, name, unit="frame" if total else "step", enabled=self.show)

    def run(self, name: str, fn, *args, total: int | None = None, **kwargs):
        import open3d as o3d

        t0 = time.perf_counter()
        # Open3D's warnings go to stdout (they would break --json) and say nothing a user can act on
        with self.bar(total, name) as bar, o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            out = fn(*args, progress=bar, **kwargs) if total else fn(*args, **kwargs)
            if not total:
                bar.update(1)
        self.timings[name] = time.perf_counter() - t0
        return out


def _labels(frames: DemoFrames, config: TeacherConfig, progress) -> tuple[np.ndarray, float, str, dict | None]:
    """The masks: the user's (``--masks``) or the segmenter's corrected by the demonstration's
    colours (:mod:`teacher.mask_colour`), with a confidence and what the colours moved.
    """
    if frames.masks is not None:
        progress.update(frames.count)
        return frames.masks, 1.0, "user", None
    from teacher.segmentation import Segmenter

    segmenter = Segmenter.load(config.segmenter_weights)
    labels = np.zeros(frames.depth_mm.shape, dtype=np.uint8)
    confidence = np.zeros(frames.count)
    step = config.segmenter_batch
    for start in range(0, frames.count, step):
        stop = min(start + step, frames.count)
        depth_m = frames.depth_mm[start:stop].astype(np.float32) / 1000.0
        for k, (frame_labels, conf) in enumerate(segmenter.predict_many(frames.color[start:stop], depth_m, step)):
            labels[start + k], confidence[start + k] = frame_labels, conf
        progress.update(stop - start)
    from teacher.mask_colour import relabel_by_colour

    labels, moved = relabel_by_colour(frames.color, labels, config.mask_colour)
    return labels, float(np.mean(confidence)), "segmenter", moved.to_dict()


def _check_masks(labels: np.ndarray, root: Path) -> None:
    hand = (labels == 1).reshape(len(labels), -1).sum(axis=1)
    obj = (labels == 2).reshape(len(labels), -1).sum(axis=1)
    if not hand.any():
        raise InputError(
            f"{root}: the hand is never visible in any frame; record the object held in a hand, "
            "turning it once in front of the camera"
        )
    if not obj.any():
        raise InputError(
            f"{root}: the object is never separated from the hand in any frame; hold it so that "
            "part of it is visible beside the hand"
        )


def _silhouettes(fusion, labels: np.ndarray, intrinsics, count: int):
    from teacher.hand_fit import Silhouette

    used = np.flatnonzero(fusion.track.used)
    picks = used[np.linspace(0, len(used) - 1, min(count, len(used))).astype(int)] if len(used) else []
    return tuple(Silhouette(labels[t] == 1, labels[t] == 2, intrinsics, fusion.track.T_camera_model[t]) for t in picks)


def _cloud_arrays(cloud) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    if "positions" not in cloud.point or len(cloud.point.positions) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), None
    points = cloud.point.positions.numpy().astype(np.float64)
    normals = cloud.point.normals.numpy().astype(np.float64)
    colors = None
    if "colors" in cloud.point:
        colors = np.clip(cloud.point.colors.numpy() * 255.0 + 0.5, 0, 255).astype(np.uint8)
    return points, normals, colors


class Teacher:
    """Runs the stages on one demonstration folder.

    Args:
        config: every tuning value of the teacher.
        show_progress: a progress bar per stage on stderr.
    """

    def __init__(self, config: TeacherConfig = TeacherConfig(), show_progress: bool = False):
        self.config = config
        self.show_progress = show_progress

    def run(self, demo_dir: Path, name: str, use_masks: bool = False, completion: bool = True) -> TeachResult:
        """Teach ``name`` from ``demo_dir``; nothing is written anywhere.

        Raises:
            InputError, FormatError, NotFoundError: bad input, with a message saying what to do.
        """
        from library.format import validate_name

        validate_name(name)
        cfg = self.config
        stages = _Stages(self.show_progress)
        frames = stages.run("frames", load_frames, Path(demo_dir), use_masks)
        labels, seg_confidence, source, colour_moved = stages.run("segment", _labels, frames, cfg, total=frames.count)
        _check_masks(labels, frames.root)
        fusion = stages.run("fuse", _fuse, frames, labels, cfg, total=frames.count)
        obj_points, obj_normals, obj_colors = _cloud_arrays(fusion.object_cloud())
        obj_points, obj_normals, obj_colors = _consensus(fusion, labels, frames, obj_points, obj_normals, obj_colors)
        if len(obj_points) < 50:
            raise InputError(
                f"{frames.root}: the object could not be reconstructed ({len(obj_points)} surface points); "
                "keep it in view, about 0.3-0.8 m from the camera"
            )
        fit, hand_observation, hand_colors, share_before_fit = stages.run(
            "hand", _fit_hand, fusion, labels, frames, obj_points, obj_normals, obj_colors, cfg
        )
        share_relabelled = 0.0
        if source == "segmenter" and cfg.hand_masks.enabled:  # the user's masks are taken as they are
            labels, share_relabelled, obj_points, obj_normals, obj_colors = stages.run(
                "masks", _masks_by_hand, fusion, labels, frames, fit, obj_points, obj_normals, obj_colors, cfg
            )
        hand_points, hand_normals = hand_observation.hand_points_m, hand_observation.hand_normals
        from teacher.hand_colour import split_by_colour
        from teacher.hand_fit import on_hand_surface

        on_hand = on_hand_surface(obj_points, obj_normals, fit, cfg.hand_fit)
        # and, by colour: fingers farther from the fitted hand than that, and object surface
        # fused as hand (a small object held before the palm)
        by_colour, object_coloured = split_by_colour(
            obj_points, obj_colors, hand_points, hand_colors, fit.mesh_vertices_m, fit.mesh_faces, cfg.hand_colour
        )
        by_colour &= ~on_hand
        on_hand |= by_colour
        if len(obj_points) - on_hand.sum() < 50:  # nearly all of it "on the hand": the fit, not the surface, is wrong
            on_hand[:] = by_colour[:] = False
        share_on_hand = float(on_hand.mean())
        share_by_colour = float(by_colour.mean())
        removed_points = obj_points[on_hand]
        obj_points, obj_normals = obj_points[~on_hand], obj_normals[~on_hand]
        obj_colors = obj_colors[~on_hand] if obj_colors is not None else None
        # the share of the object surface that came from the hand volume
        share_from_hand = float(object_coloured.sum() / max(1, len(obj_points) + object_coloured.sum()))
        if object_coloured.any():  # then obj_colors is not None: split_by_colour needs them
            obj_points = np.concatenate([obj_points, hand_points[object_coloured]])
            obj_normals = np.concatenate([obj_normals, hand_normals[object_coloured]])
            obj_colors = np.concatenate([obj_colors, hand_colors[object_coloured]])
        completed = None
        all_points, all_normals, all_colors = obj_points, obj_normals, obj_colors
        if completion:
            completed = stages.run("complete", _complete, fusion, frames, obj_points, cfg)
            clearance = cfg.hand_fit.completion_clearance_m
            if clearance is not None:
                from teacher.hand_fit import inside_hand

                completed = completed.without(
                    inside_hand(completed.added_points, fit, clearance),
                    inside_hand(completed.added_vertices, fit, clearance),
                )
            all_points, all_normals, all_colors = _with_completion(obj_points, obj_normals, obj_colors, completed)
        from teacher.grasp import object_frame, taught_grasp

        T_model_object = stages.run("object", object_frame, all_points, cfg.grasp)
        T_object_model = np.linalg.inv(T_model_object)
        from teacher.record import transform_points

        keypoints_object = transform_points(T_object_model, fit.keypoints_model)
        points_object = transform_points(T_object_model, all_points)
        palm_normal = -(T_object_model @ fit.T_model_hand)[:3, 2]  # the palm faces the hand frame's -z
        grasp = stages.run("grasp", taught_grasp, keypoints_object, points_object, palm_normal, cfg.grasp)
        quality = {
            "tracking_residual_m": fusion.track.residual_m,
            "tracked_fraction": float(fusion.track.used.mean()),
            "loop_closure_edges": float(fusion.track.loop_edges),
            "hand_fit_residual_m": float(fit.residual_m),
            "segmentation_confidence": seg_confidence,
            "grasp_width_m": float(grasp.width_m),
            "object_points_on_hand": share_on_hand,
            "object_points_hand_coloured": share_by_colour,
            "object_points_hand_coloured_before_fit": share_before_fit,
            "object_pixels_on_fitted_hand": share_relabelled,
            "object_points_from_hand": share_from_hand,
        }
        provenance = {
            "teacher": "demograsp teach",
            "masks": source,
            "completion": completed.provenance()
            if completed is not None
            else {"ran": False, "requested": False, "why": "--no-completion: the fused surface is stored"},
            "frames_total": frames.count,
            "frames_fused": int(fusion.track.used.sum()),
            "turn_deg": round(fusion.track.turned_deg, 1),  # how far the demonstration turned the object
            "model_frame_index": int(fusion.track.first),  # T_camera0_object holds at this frame
            "hand_length_m": round(float(fit.hand_length_m), 4),
        }
        if source == "segmenter":
            from teacher.segmentation import Segmenter

            manifest = Segmenter.load(cfg.segmenter_weights).manifest
            provenance["segmenter"] = {
                "weights_sha256": manifest.get("weights_sha256"),
                "trained": manifest.get("created", manifest.get("trained_unix")),
                "colour_relabel": colour_moved,  # what the demonstration's colours moved (teacher.mask_colour)
            }
        record = stages.run(
            "record",
            _record,
            name,
            frames,
            labels,
            fusion,
            T_model_object,
            all_points,
            all_normals,
            all_colors,
            fit,
            grasp,
            quality,
            provenance,
            cfg,
            completed,
            removed_points,
        )
        warnings = []
        if completed is not None and completed.confidence < cfg.completion.warn_below_confidence:
            warnings.append(
                f"shape completion was unsure (confidence {completed.confidence:.2f}): record more of the "
                "object's sides, or teach with --no-completion"
            )
        return TeachResult(
            record,
            int(fusion.track.used.sum()),
            frames.count,
            stages.timings,
            quality,
            source,
            labels,
            fusion,
            fit,
            grasp,
            T_model_object,
            frames,
            warnings=warnings,
            completion=completed,
            observed_points=obj_points,
            observed_normals=obj_normals,
            hand_observation=hand_observation,
        )


def _fuse(frames: DemoFrames, labels: np.ndarray, config: TeacherConfig, progress=None):
    from teacher.fusion import track_and_fuse

    return track_and_fuse(frames.color, frames.depth_mm, labels, frames.intrinsics, config.fusion, progress)


def _complete(fusion, frames: DemoFrames, obj_points: np.ndarray, config: TeacherConfig):
    """Shape completion from the fused object surface and the depth of fused frames spread over the turn."""
    from demograsp.volume_grid import DepthView
    from teacher.completion import complete

    used = np.flatnonzero(fusion.track.used)
    pick = used[np.unique(np.linspace(0, len(used) - 1, min(config.completion.views, len(used))).astype(int))]
    k = frames.intrinsics
    views = []
    for t in pick:
        depth_m = frames.depth_mm[t].astype(np.float32) / 1000.0
        depth_m[(depth_m < fusion.config.depth_min_m) | (depth_m > fusion.config.depth_max_m)] = 0.0
        views.append(DepthView(depth_m, fusion.track.T_camera_model[t], k.fx, k.fy, k.cx, k.cy))
    return complete(obj_points, views, config.completion)


def _with_completion(points, normals, colors, completed):
    """The observed surface plus the completed surface far from it; added points take the nearest observed colour."""
    from scipy.spatial import cKDTree

    if len(completed.added_points) == 0:
        return points, normals, colors
    all_points = np.concatenate([points, completed.added_points])
    all_normals = np.concatenate([normals, completed.added_normals])
    if colors is None:
        return all_points, all_normals, None
    _, nearest = cKDTree(points).query(completed.added_points)
    return all_points, all_normals, np.concatenate([colors, colors[nearest]])


def _fit_hand(fusion, labels, frames: DemoFrames, obj_points, obj_normals, obj_colors, config: TeacherConfig):
    """The hand fit, what it was fitted to (:class:`teacher.hand_fit.HandObservation`, model frame),
    the colours of its hand points and the share of object points left out of it as hand-coloured.
    """
    from teacher.fusion import MASK_HAND, object_consensus
    from teacher.hand_colour import hand_coloured_before_fit
    from teacher.hand_fit import HandObservation, fit_hand

    hand_points, hand_normals, hand_colors = _cloud_arrays(fusion.hand_cloud())
    # as the object: hand surface most frames that see it call object is the object's
    keep = object_consensus(
        hand_points, labels, frames.depth_mm, frames.intrinsics, fusion.track, fusion.config, MASK_HAND
    )
    hand_points, hand_normals = hand_points[keep], hand_normals[keep]
    hand_colors = hand_colors[keep] if hand_colors is not None else None
    if len(hand_points) < config.hand_fit.min_hand_points:
        raise InputError(
            f"{frames.root}: too little of the hand was reconstructed ({len(hand_points)} points); "
            "hold the object with the hand visible to the camera"
        )
    # fingers the segmenter called object would read to the fit as object surface on the fingers
    drop = np.zeros(len(obj_points), dtype=bool)
    if config.hand_colour.before_fit:
        drop = hand_coloured_before_fit(obj_points, obj_colors, hand_points, hand_colors, config.hand_colour)
        if len(obj_points) - drop.sum() < config.hand_fit.min_object_points:
            drop[:] = False
    observation = HandObservation(
        hand_points,
        hand_normals,
        obj_points[~drop],
        obj_normals[~drop],
        _silhouettes(fusion, labels, frames.intrinsics, config.silhouette_frames),
    )
    return fit_hand(observation, config.hand_fit), observation, hand_colors, float(drop.mean()) if len(drop) else 0.0


def _masks_by_hand(fusion, labels, frames: DemoFrames, fit, points, normals, colors, config: TeacherConfig):
    """The masks corrected by the fitted hand (:mod:`teacher.hand_masks`), the share of object pixels
    moved, and the object surface voted on again with them.
    """
    from teacher.hand_masks import relabel_by_fitted_hand

    track = fusion.track
    labels, moved = relabel_by_fitted_hand(
        labels,
        frames.depth_mm,
        frames.intrinsics,
        track.T_camera_model,
        track.status,
        fit.mesh_vertices_m,
        fit.mesh_faces,
        config.hand_masks,
    )
    if moved > 0:
        from teacher.fusion import object_consensus

        keep = object_consensus(points, labels, frames.depth_mm, frames.intrinsics, track, fusion.config)
        if keep.sum() >= 50:  # else the fit, not the surface, is wrong: keep the surface
            points, normals, colors = points[keep], normals[keep], (colors[keep] if colors is not None else None)
    return labels, moved, points, normals, colors


def _consensus(fusion, labels, frames: DemoFrames, points, normals, colors):
    """The fused object points the frames agree are object (:func:`teacher.fusion.object_consensus`),
    small scraps apart from the object's body left out (:func:`teacher.fusion.main_surface`).
    """
    from teacher.fusion import main_surface, object_consensus

    keep = object_consensus(points, labels, frames.depth_mm, frames.intrinsics, fusion.track, fusion.config)
    keep[keep] = main_surface(points[keep], fusion.config)  # and small scraps away from the object go
    return points[keep], normals[keep], (colors[keep] if colors is not None else None)


def _record(
    name,
    frames,
    labels,
    fusion,
    T_model_object,
    obj_points,
    obj_normals,
    obj_colors,
    fit,
    grasp,
    quality,
    provenance,
    config: TeacherConfig,
    completed=None,
    removed_points=None,
):
    from library.record import Geometry, Grasp, Hand, Record
    from teacher.record import decimate, symmetry_estimate, thumbnail_png, transform_points

    rc = config.record
    T_object_model = np.linalg.inv(T_model_object)
    from teacher.fusion import object_consensus

    mesh = fusion.object_mesh()
    vertices_model = mesh.vertex.positions.numpy()
    faces = mesh.triangle.indices.numpy().astype(np.int64)
    # the surface where the frames agree it is object (as the cloud); faces of dropped vertices go
    keep = object_consensus(vertices_model, labels, frames.depth_mm, frames.intrinsics, fusion.track, fusion.config)
    if len(obj_points) and keep.any():  # and, as the cloud, no scraps apart from the object's body
        from scipy.spatial import cKDTree

        near, _ = cKDTree(obj_points).query(vertices_model[keep], distance_upper_bound=fusion.config.stray_gap_m)
        if removed_points is not None and len(removed_points):  # nor the hand surface taken out of the cloud
            nearer = cKDTree(removed_points).query(vertices_model[keep])[0] < near
            near[nearer] = np.inf
        keep[keep] = np.isfinite(near)
    faces = faces[keep[faces].all(axis=1)]
    used = np.unique(faces)
    remap = np.full(len(vertices_model), -1, np.int64)
    remap[used] = np.arange(len(used))
    vertices_model, faces = vertices_model[used], remap[faces]
    if completed is not None and len(completed.added_faces):  # the completed surface beside the fused one
        faces = np.concatenate([faces, completed.added_faces + len(vertices_model)])
        vertices_model = np.concatenate([vertices_model, completed.added_vertices])
    vertices = transform_points(T_object_model, vertices_model)
    vertices, faces = decimate(vertices, faces, rc.max_mesh_triangles)
    points = transform_points(T_object_model, obj_points)
    normals = obj_normals @ T_object_model[:3, :3].T
    keep = _voxel_pick(points, rc.cloud_voxel_m)
    points, normals = points[keep], normals[keep]
    colors = obj_colors[keep] if obj_colors is not None else None
    observed = None
    if completed is not None:  # the cloud is the fused surface first, then what completion added
        observed = (np.arange(len(obj_points)) < len(obj_points) - len(completed.added_points))[keep]
    geometry = Geometry(
        vertices,
        faces,
        points,
        normals,
        symmetry=symmetry_estimate(points, rc),
        colors=colors,
        completion_confidence=completed.confidence if completed is not None else 0.0,
        observed=observed,
    )
    params = {
        "joint_angles": np.array([fit.joint_angles[k] for k in sorted(fit.joint_angles)]),
        "scale": np.array([fit.scale]),
        "finger_length": np.array([fit.finger_length[k] for k in sorted(fit.finger_length)]),
        "T_object_hand": T_object_model @ fit.T_model_hand,
    }
    hand = Hand(
        params,
        transform_points(T_object_model, fit.keypoints_model),
        transform_points(T_object_model, fit.mesh_vertices_m),
        fit.mesh_faces,
        float(fit.residual_m),
    )
    taught = Grasp(grasp.T_object_palm, grasp.opening_m, grasp.kind, hand, frames.digest)
    provenance = {**provenance, "joint_names": sorted(fit.joint_angles), "fingers": sorted(fit.finger_length)}
    return Record(
        name,
        geometry,
        (taught,),
        thumbnail_png(points, colors, rc.thumbnail_px),
        frames.digest,
        quality={k: float(v) for k, v in quality.items() if np.isfinite(v)},
        notes=f"taught from {frames.root.name} ({frames.count} frames)",
        T_camera0_object=T_model_object,
        provenance=provenance,
    )


def _voxel_pick(points: np.ndarray, voxel: float) -> np.ndarray:
    """Indices of one point per occupied voxel."""
    cells = np.floor(points / voxel).astype(np.int64)
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    _, first = np.unique(keys, return_index=True)
    return np.sort(first)


def teach(
    demo_dir: Path,
    name: str,
    library_dir: Path,
    *,
    use_masks: bool = False,
    completion: bool = True,
    config: TeacherConfig = TeacherConfig(),
    show_progress: bool = False,
) -> TeachResult:
    """Teach and store into a library folder: a new version (or nothing is written at all)."""
    from teacher.store import LocalStore, commit

    store = LocalStore(library_dir)  # checked before any work
    try:
        result = Teacher(config, show_progress).run(demo_dir, name, use_masks, completion)
        return commit(result, store, config, f"teach {name} from {Path(demo_dir).name}")
    finally:
        store.close()
