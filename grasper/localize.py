"""Which library object a cluster is, if any, and its 6D pose: shortlist, match, refine, verify.

For one cluster: the global descriptor shortlists a few models (:mod:`grasper.descriptors`);
each is registered with local features and robust matching (:mod:`grasper.matching`),
refined by ICP (:mod:`grasper.refine`) and checked against the depth image
(:mod:`grasper.verify`). The best accepted pose wins; none accepted means no known object.
The winner's symmetric poses (turns about a symmetry axis, half turns about its principal
axes) are refined and checked too: those that explain the data about as well are kept, so
grasp choice can pick among them by what the robot can do.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from demograsp.geometry import pose_error
from grasper.config import GrasperConfig
from grasper.descriptors import cluster_descriptor
from grasper.matching import upright_sweep
from grasper.refine import refine_many
from grasper.transforms import rotate, transform
from grasper.verify import Verdict, verify_many

__all__ = ["Pose", "Detection", "localize"]


@dataclass(frozen=True)
class Pose:
    """One pose hypothesis of a model in the base frame, with its render-check verdict."""

    T_base_object: np.ndarray
    verdict: Verdict


@dataclass
class Detection:
    """A cluster identified: the model, its best pose and every pose that explains the data about equally."""

    model: object
    cluster_index: int
    poses: list[Pose] = field(default_factory=list)  # best first

    @property
    def best(self) -> Pose:
        return self.poses[0]

    @property
    def score(self) -> float:
        return self.best.verdict.score


@dataclass(frozen=True)
class _Probe:
    """The cluster points the render check explains, with their colours."""

    points: np.ndarray
    colours: np.ndarray
    normals: np.ndarray  # base frame, facing the camera: those of the nearest matcher cloud point
    alone: bool = False  # no other cluster within ``lean_gap_m``: only the table can hold the object up


def _alone(scene, index: int, gap_m: float) -> bool:
    """Whether cluster ``index`` has no other cluster within ``gap_m`` (nothing it could lean on)."""
    from scipy.spatial import cKDTree

    others = [c.points for k, c in enumerate(scene.clusters) if k != index and len(c.points)]
    if not others:
        return True
    tree = cKDTree(scene.clusters[index].points)
    return all(np.isinf(tree.query(points, distance_upper_bound=gap_m)[0]).all() for points in others)


def _probe(frame, cluster, scene_cloud, count: int, alone: bool = False) -> _Probe:
    from scipy.spatial import cKDTree

    step = max(1, -(-len(cluster.points) // count))
    pixels = cluster.pixels[::step]
    points = cluster.points[::step]
    if scene_cloud.point_tree is None:
        scene_cloud.point_tree = cKDTree(scene_cloud.points)
    _, nearest = scene_cloud.point_tree.query(points)
    return _Probe(points, frame.rgb[pixels[:, 1], pixels[:, 0]], scene_cloud.normals[nearest], alone)


def _check_many(frame, scene, probe: _Probe, model, T_model_scenes, config: GrasperConfig) -> list[Pose]:
    """The render check of several poses of one model (:func:`grasper.verify.verify_many`), in order."""
    if not len(T_model_scenes):
        return []
    T_model_scene = np.asarray(T_model_scenes, dtype=np.float64)
    T_base_object = np.linalg.inv(T_model_scene)
    T_camera_object = np.linalg.inv(scene.T_base_camera) @ T_base_object
    support = None
    if scene.plane is not None:  # the table in the camera frame
        R, t = scene.T_base_camera[:3, :3], scene.T_base_camera[:3, 3]
        support = (R.T @ scene.plane.normal, float(scene.plane.normal @ t + scene.plane.offset))
    verdicts = verify_many(
        scene.depth_m,
        frame.intrinsics,
        T_camera_object,
        model,
        np.stack([transform(T, probe.points) for T in T_model_scene]),
        config.verify,
        probe.colours,
        np.stack([rotate(T, probe.normals) for T in T_model_scene]),
        support,
        probe.alone,
    )
    return [Pose(T, verdict) for T, verdict in zip(T_base_object, verdicts)]


def _distinct(pose: Pose, kept: list[Pose], config: GrasperConfig) -> bool:
    tol_m, tol_rad = config.verify.distinct_m, np.radians(config.verify.distinct_deg)
    for other in kept:
        dt, dr = pose_error(pose.T_base_object, other.T_base_object)
        if dt < tol_m and dr < tol_rad:
            return False
    return True


def _symmetric_poses(frame, scene, scene_cloud, cluster_points, model, best: Pose, config: GrasperConfig) -> list[Pose]:
    kept = [best]
    floor = best.verdict.score - config.verify.equal_score
    quick = config.refine.model_copy(update={"distances_m": config.refine.symmetric_distances_m})
    turned = [np.linalg.inv(best.T_base_object @ S) for S in model.symmetries[1:]]
    before = _check_many(frame, scene, cluster_points, model, turned, config)
    # far off before refinement: not a symmetry of what the camera sees
    near = [T for T, pose in zip(turned, before) if pose.verdict.score >= floor - config.verify.symmetric_margin]
    refined = [r.T_model_scene for r in refine_many(scene_cloud.points, model, near, quick)]
    for pose in _check_many(frame, scene, cluster_points, model, refined, config):
        if pose.verdict.accepted and pose.verdict.score >= floor and _distinct(pose, kept, config):
            kept.append(pose)
    return sorted(kept, key=lambda p: -p.verdict.score)


def localize(frame, scene, index: int, models, matcher, config: GrasperConfig, allowed=None) -> Detection | None:
    """Identify cluster ``index`` of ``scene`` among ``models`` (a :class:`grasper.models.ModelSet`).

    Args:
        frame: the scene frame (intrinsics).
        scene: its :class:`grasper.scene.Scene`.
        index: which cluster.
        models: the loaded library version.
        matcher: the configured matcher.
        config: every setting.
        allowed: optional (M,) mask: the models that may be tried (e.g. only a named target's).

    Returns:
        The :class:`Detection`, or None when no shortlisted model explains the cluster.
    """
    cluster = scene.clusters[index]
    viewpoint = scene.T_base_camera[:3, 3]
    scene_cloud = matcher.features(cluster.points, None, viewpoint)
    if len(scene_cloud.points) < 4:
        return None
    colours = frame.rgb[cluster.pixels[:, 1], cluster.pixels[:, 0]]
    descriptor = cluster_descriptor(scene_cloud.points, scene_cloud.features, viewpoint, colours, config.descriptor)
    candidates = models.index.shortlist(descriptor, allowed)
    alone = _alone(scene, index, config.verify.lean_gap_m)
    check_points = _probe(frame, cluster, scene_cloud, config.verify.probe_points, alone)
    up = scene.plane.normal
    best: tuple[Pose, object] | None = None

    def consider(model, hypotheses):
        nonlocal best
        starts = [h.T_model_scene for h in hypotheses]  # matcher hypotheses or coarse ICP results
        for group in (starts[:1], starts[1:]):  # the likeliest alone first: often the one
            refined = [r.T_model_scene for r in refine_many(scene_cloud.points, model, group, config.refine)]
            for pose in _check_many(frame, scene, check_points, model, refined, config):
                if pose.verdict.accepted and (best is None or pose.verdict.score > best[0].verdict.score):
                    best = (pose, model)
                if pose.verdict.score >= config.verify.confident_score:
                    return  # the later hypotheses are weaker ones of the same model: not taken

    m = config.matching

    def sweep(model):
        # no correspondence was right (a flat face's features are alike): stand the model under the
        # cluster in every resting orientation and turn, and let ICP and the check decide
        hypotheses = upright_sweep(
            scene_cloud.points,
            model.dense,
            model.up_axes,
            up,
            scene.plane.offset,
            m.sweep_deg,
            model.dense_normals,
            viewpoint,
        )
        # a quick coarse ICP ranks them; the best few get the full refinement and the render check
        quick = config.refine.model_copy(
            update={"distances_m": config.refine.distances_m[:1], "iterations": 5, "max_points": m.sweep_points}
        )
        coarse = refine_many(scene_cloud.points, model, [h.T_model_scene for h in hypotheses], quick)
        consider(model, sorted(coarse, key=lambda r: (-r.fitness, r.rmse_m))[: m.sweep_checks])

    sweeps = list(candidates)[: m.sweep_models] if m.sweep_deg > 0 else []
    swept = set()
    for i in candidates:
        model = models.models[i]
        consider(model, matcher.register(scene_cloud, model.match, up, model.up_axes))
        if best is None and m.sweep_early and i in sweeps:
            sweep(model)  # before the next model's features: the likeliest one standing as it may
            swept.add(i)
        if best is not None and best[0].verdict.score >= config.verify.decisive_score:
            break  # explained this well: no other model has been seen to explain it as well
    for i in sweeps:  # the likeliest models, until one verifies
        if best is not None:
            break
        if i not in swept:
            sweep(models.models[i])
    if best is None and candidates and config.matching.full_fallback:
        # nothing stood upright: the likeliest model once more, in any orientation
        model = models.models[candidates[0]]
        consider(model, matcher.register(scene_cloud, model.match, up, model.up_axes, full=True))
    if best is None:
        return None
    pose, model = best
    return Detection(model, index, _symmetric_poses(frame, scene, scene_cloud, check_points, model, pose, config))
