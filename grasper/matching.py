"""Local features and robust matching: scene cluster to model, chosen by name from a registry.

A matcher turns a cloud (points + normals) into per-point features, and registers a
scene cluster against a model with them: ``register`` returns pose hypotheses
``T_model_scene`` (scene points into the model frame), best first. The model's side is
computed once per record when a library version is loaded (:mod:`grasper.models`), so
a new matcher needs new features, never a new demonstration.

- ``fpfh_ransac``: FPFH features, RANSAC over feature correspondences (Open3D), the
  family of the paper's PPF-FoldNet + RANSAC.
- ``fpfh_fgr``: the same features, Fast Global Registration (Open3D): no sampling loop,
  faster, less robust to clutter.
- ``fpfh_upright``: the same features and correspondences, RANSAC over poses that stand
  the model on the support plane in one of its resting orientations (a turn about the
  plane's normal and a shift): two correspondences make a hypothesis instead of three,
  so the sampling needs about ten times fewer draws at the same inlier ratio, and all
  draws are scored at once in NumPy. Falls back to ``fpfh_ransac`` hypotheses when asked
  for more (an object lying in an unusual pose).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from demograsp.errors import NotFoundError
from grasper.config import MatchingConfig

__all__ = [
    "Cloud",
    "Hypothesis",
    "Matcher",
    "FpfhRansac",
    "FpfhFgr",
    "FpfhUpright",
    "MATCHERS",
    "make_matcher",
    "prepare_cloud",
    "upright_sweep",
]


@dataclass
class Cloud:
    """A downsampled cloud with normals and its matcher features (an Open3D cloud and feature kept for reuse)."""

    points: np.ndarray
    normals: np.ndarray
    features: np.ndarray  # (N, D)
    pcd: object = None
    feature: object = None
    point_tree: object = None  # a KD-tree of ``points`` (built on first use)


@dataclass(frozen=True)
class Hypothesis:
    """A pose from matching: ``T_model_scene`` and the matcher's own inlier fraction."""

    T_model_scene: np.ndarray
    fitness: float


def _pcd(points: np.ndarray, normals: np.ndarray | None = None):
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    if normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(np.asarray(normals, dtype=np.float64))
    return pcd


def prepare_cloud(
    points: np.ndarray, normals: np.ndarray | None, config: MatchingConfig, viewpoint: np.ndarray | None = None
):
    """Voxel-downsample; keep the given normals (averaged) or estimate them facing ``viewpoint``."""
    import open3d as o3d

    pcd = _pcd(points, normals).voxel_down_sample(config.voxel_m)
    if normals is None:
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(config.normal_radius_m, config.max_nn))
        if viewpoint is not None:
            pcd.orient_normals_towards_camera_location(np.asarray(viewpoint, dtype=np.float64))
    else:
        pcd.normalize_normals()
    return pcd


class FpfhRansac:
    """FPFH features; RANSAC over their nearest-neighbour correspondences, then the best hypotheses.

    Args:
        config: voxel, radii and RANSAC criteria.
    """

    name = "fpfh_ransac"

    def __init__(self, config: MatchingConfig = MatchingConfig()):
        self.config = config

    def features(self, points: np.ndarray, normals: np.ndarray | None, viewpoint=None) -> Cloud:
        import open3d as o3d

        c = self.config
        pcd = prepare_cloud(points, normals, c, viewpoint)
        feature = o3d.pipelines.registration.compute_fpfh_feature(
            pcd, o3d.geometry.KDTreeSearchParamHybrid(c.feature_radius_m, c.max_nn)
        )
        return Cloud(np.asarray(pcd.points), np.asarray(pcd.normals), np.asarray(feature.data).T, pcd, feature)

    def _run(self, scene: Cloud, model: Cloud):
        import open3d as o3d

        reg = o3d.pipelines.registration
        c = self.config
        distance = c.distance_factor * c.voxel_m
        return reg.registration_ransac_based_on_feature_matching(
            scene.pcd,
            model.pcd,
            scene.feature,
            model.feature,
            c.mutual_filter,
            distance,
            reg.TransformationEstimationPointToPoint(False),
            3,
            [
                reg.CorrespondenceCheckerBasedOnEdgeLength(c.edge_similarity),
                reg.CorrespondenceCheckerBasedOnDistance(distance),
            ],
            reg.RANSACConvergenceCriteria(c.max_iterations, c.confidence),
        )

    def register(self, scene: Cloud, model: Cloud, up=None, model_up=(), full: bool = False) -> list[Hypothesis]:
        """Pose hypotheses ``T_model_scene``, best first (``up``/``model_up``/``full``: see :class:`FpfhUpright`)."""
        import open3d as o3d

        out = []
        for k in range(self.config.hypotheses):
            o3d.utility.random.seed(self.config.seed + k)
            result = self._run(scene, model)
            out.append(Hypothesis(np.asarray(result.transformation).copy(), float(result.fitness)))
        return sorted(out, key=lambda h: -h.fitness)


class FpfhFgr(FpfhRansac):
    """FPFH features; Fast Global Registration (one robust optimisation instead of sampling)."""

    name = "fpfh_fgr"

    def _run(self, scene: Cloud, model: Cloud):
        import open3d as o3d

        reg = o3d.pipelines.registration
        option = reg.FastGlobalRegistrationOption(
            maximum_correspondence_distance=self.config.distance_factor * self.config.voxel_m
        )
        return reg.registration_fgr_based_on_feature_matching(
            scene.pcd, model.pcd, scene.feature, model.feature, option
        )

    def register(self, scene: Cloud, model: Cloud, up=None, model_up=(), full: bool = False) -> list[Hypothesis]:
        result = self._run(scene, model)
        return [Hypothesis(np.asarray(result.transformation).copy(), float(result.fitness))]


def _about(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(P, 3, 3) rotations by ``angles`` about one unit ``axis`` (Rodrigues, vectorised)."""
    from demograsp.geometry import skew

    K = skew(axis)
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def _align(u: np.ndarray, n: np.ndarray) -> np.ndarray:
    """A rotation taking unit vector ``u`` onto unit vector ``n``."""
    from demograsp.geometry import axis_angle_matrix

    axis = np.cross(u, n)
    s, c = np.linalg.norm(axis), float(np.clip(u @ n, -1.0, 1.0))
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        other = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        axis = np.cross(u, other)
        return axis_angle_matrix(axis / np.linalg.norm(axis), np.pi)
    return axis_angle_matrix(axis / s, float(np.arctan2(s, c)))


class FpfhUpright(FpfhRansac):
    """FPFH correspondences; RANSAC over poses standing the model upright on the support plane.

    ``register`` needs the plane's normal (``up``, scene frame) and the model's resting
    orientations (``model_up``: unit "up" vectors in the object frame). Without them, or
    with ``full=True``, it gives :class:`FpfhRansac`'s six-degree-of-freedom hypotheses.
    """

    name = "fpfh_upright"

    def _correspondences(self, scene: Cloud, model: Cloud) -> tuple[np.ndarray, np.ndarray]:
        """Each scene point with its ``neighbours`` nearest model points in feature space (brute force:
        one matrix product is faster than a KD-tree in 33 dimensions).
        """
        step = max(1, -(-len(scene.features) // self.config.max_scene_points))
        a = np.ascontiguousarray(scene.features[::step], dtype=np.float32)
        b = np.ascontiguousarray(model.features, dtype=np.float32)
        d2 = (a * a).sum(axis=1)[:, None] - 2.0 * (a @ np.ascontiguousarray(b.T)) + (b * b).sum(axis=1)[None, :]
        k = min(self.config.neighbours, len(b))
        idx = np.argpartition(d2, k - 1, axis=1)[:, :k] if k < len(b) else np.tile(np.arange(len(b)), (len(a), 1))
        return np.repeat(np.arange(len(a)) * step, idx.shape[1]), idx.reshape(-1)

    def register(self, scene: Cloud, model: Cloud, up=None, model_up=(), full: bool = False) -> list[Hypothesis]:
        if full or up is None or not len(model_up) or len(scene.points) < 3 or len(model.points) < 3:
            return super().register(scene, model)
        c = self.config
        n = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
        src, dst = self._correspondences(scene, model)
        S = scene.points[src]
        rng = np.random.default_rng(c.seed)
        i = rng.integers(0, len(src), c.upright_draws)
        j = rng.integers(0, len(src), c.upright_draws)
        distance = c.distance_factor * c.voxel_m
        found = []
        for u in model_up:
            R0 = _align(np.asarray(u, dtype=np.float64), n)
            M = model.points[dst] @ np.ascontiguousarray(R0.T)
            a, b = M[j] - M[i], S[j] - S[i]
            av, bv = a @ n, b @ n
            ah, bh = a - av[:, None] * n, b - bv[:, None] * n
            la, lb = np.linalg.norm(ah, axis=1), np.linalg.norm(bh, axis=1)
            ok = (np.abs(av - bv) < distance) & (la > c.upright_min_span_m) & (lb > c.upright_min_span_m)
            ok &= np.minimum(la, lb) > c.edge_similarity * np.maximum(la, lb)
            if not ok.any():
                continue
            ii, jj, ah, bh = i[ok], j[ok], ah[ok], bh[ok]
            theta = np.arctan2(np.cross(ah, bh) @ n, np.einsum("ij,ij->i", ah, bh))
            R = _about(n, theta)  # (P, 3, 3)
            mid_m, mid_s = (M[ii] + M[jj]) / 2, (S[ii] + S[jj]) / 2
            t = mid_s - np.einsum("pab,pb->pa", R, mid_m)
            moved = np.einsum("pab,cb->pca", R.astype(np.float32), M.astype(np.float32)) + t[:, None, :]
            inliers = (np.linalg.norm(moved - S.astype(np.float32), axis=2) < distance).sum(axis=1)
            for p in np.argsort(-inliers)[: c.upright_rescore]:
                T = np.eye(4)
                T[:3, :3], T[:3, 3] = R[p] @ R0, t[p]
                found.append(T)
        if not found:
            return []
        # Re-score the best by geometry: how much of the scene lands on the model (features of
        # flat or round faces are alike, so correspondence counts favour sliding alignments).
        tree = model.point_tree
        if tree is None:
            from scipy.spatial import cKDTree

            tree = model.point_tree = cKDTree(model.points)
        probe = scene.points[:: max(1, len(scene.points) // c.upright_probe_points)]
        scores = []
        for T_scene_model in found:
            inv = np.linalg.inv(T_scene_model)
            d, _ = tree.query(probe @ np.ascontiguousarray(inv[:3, :3].T) + inv[:3, 3], distance_upper_bound=distance)
            scores.append(float(np.isfinite(d).mean()))
        hypotheses = []
        for k in np.argsort(scores)[::-1]:
            T_model_scene = np.linalg.inv(found[k])
            if all(np.abs(T_model_scene - h.T_model_scene).max() > 1e-6 for h in hypotheses):
                hypotheses.append(Hypothesis(T_model_scene, scores[k]))
            if len(hypotheses) >= c.hypotheses:
                break
        return hypotheses


def upright_sweep(
    scene_points: np.ndarray,
    model_points: np.ndarray,
    model_up,
    up,
    table_height,
    step_deg: float,
    model_normals: np.ndarray | None = None,
    viewpoint=None,
):
    """Hypotheses standing the model on the plane under the cluster, in every resting orientation and turn.

    Args:
        scene_points: (N, 3) the cluster.
        model_points: (M, 3) the model.
        model_up: the model's resting "up" vectors (object frame).
        up: the plane's unit normal (scene frame).
        table_height: ``height(p) = up @ p + table_height`` is 0 on the plane.
        step_deg: the turn about ``up`` between hypotheses.
        model_normals: (M, 3) the model's outward normals, with ``viewpoint`` (the camera's
            position, scene frame): then the model's side facing the camera is put on the
            cluster (the camera sees only the near side: a box centred on it would stand half
            in front of what was seen), else its centre.
        viewpoint: see ``model_normals``.

    Returns:
        :class:`Hypothesis` values, ``T_model_scene``, fitness 0 (not scored: ICP and the render check judge them).
    """
    n = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    centre = scene_points.mean(axis=0)
    facing = model_normals is not None and viewpoint is not None
    if facing:
        view = centre - np.asarray(viewpoint, dtype=np.float64)
        view /= max(np.linalg.norm(view), 1e-9)
    turns = _about(n, np.radians(np.arange(0.0, 360.0, step_deg)))
    Rm = np.concatenate([turns @ _align(np.asarray(u, dtype=np.float64), n) for u in model_up])  # (H, 3, 3)
    if not len(Rm):
        return []
    points = np.asarray(model_points, dtype=np.float64)
    # every hypothesis at once: a model point p goes to Rm p, so its height is p . (Rm^T n) and
    # its normal's view cosine normal . (Rm^T view)
    heights = points @ np.einsum("hji,j->ih", Rm, n)  # (M, H)
    if facing:
        # facing the camera, not at a grazing angle (beyond about 78 degrees it sees little)
        near = (np.asarray(model_normals, dtype=np.float64) @ np.einsum("hji,j->ih", Rm, view)) < -0.2
        count = near.sum(axis=0)
        mean = np.where(count[:, None] > 0, (near.T @ points) / np.maximum(count, 1)[:, None], points.mean(axis=0))
    else:
        mean = np.broadcast_to(points.mean(axis=0), (len(Rm), 3))
    t = centre - np.einsum("hij,hj->hi", Rm, mean)  # the model's (near side's) centre on the cluster's
    t -= (t @ n)[:, None] * n
    # the bottom on the plane: a low percentile, not the lowest point (a record's few stray
    # points would lift the whole model off the table)
    t += (-table_height - np.percentile(heights, 1.0, axis=0))[:, None] * n
    T = np.tile(np.eye(4), (len(Rm), 1, 1))
    T[:, :3, :3], T[:, :3, 3] = Rm, t
    return [Hypothesis(T_model_scene, 0.0) for T_model_scene in np.linalg.inv(T)]


class Matcher:
    """What a matcher offers (see :class:`FpfhRansac`)."""

    name: str

    def features(self, points: np.ndarray, normals: np.ndarray | None, viewpoint=None) -> Cloud: ...

    def register(self, scene: Cloud, model: Cloud, up=None, model_up=(), full: bool = False) -> list[Hypothesis]: ...


# name -> factory(MatchingConfig) -> matcher
MATCHERS: dict[str, Callable[[MatchingConfig], Matcher]] = {
    "fpfh_ransac": FpfhRansac,
    "fpfh_fgr": FpfhFgr,
    "fpfh_upright": FpfhUpright,
}


def make_matcher(config: MatchingConfig = MatchingConfig()) -> Matcher:
    """The matcher registered under ``config.method``; NotFoundError lists the names."""
    try:
        factory = MATCHERS[config.method]
    except KeyError:
        raise NotFoundError(
            f"grasper matching method {config.method!r}: choose one of {', '.join(sorted(MATCHERS))}"
        ) from None
    return factory(config)
