"""What the grasper computes from a library version: one model per record, cached by record id.

A record holds geometry (mesh, points with normals) and grasps in its object frame. The
matching features (whatever the configured matcher uses), the global descriptor, the
dense cloud of ICP and verification and the candidate symmetries are computed here when
a version is loaded, never stored in the library: a new matcher needs no re-teaching.
A record id is the sha256 of the record, so a model cached under it stays valid across
versions; loading version N+1 computes only the records that changed.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from demograsp.geometry import axis_angle_matrix
from grasper.config import GrasperConfig
from grasper.descriptors import DescriptorIndex, ModelDescriptor, model_descriptor
from grasper.matching import Cloud, make_matcher
from grasper.metrics import diameter

__all__ = ["ModelGrasp", "ObjectModel", "ModelCache", "ModelSet", "build_model", "load_models", "features_key"]


@dataclass(frozen=True)
class ModelGrasp:
    """One stored grasp: hand_palm_link in the object frame, opening, and its label (``kind#index``)."""

    T_object_palm: np.ndarray
    opening_m: float
    source: str


@dataclass
class ObjectModel:
    """One record, ready to match.

    Attributes:
        name, record_id: the record.
        match: the matcher's cloud (downsampled points, normals, features), object frame.
        dense: (N, 3) points of ICP, verification and grasp checks; dense_normals their normals,
            dense_colours their RGB (0-255 floats) or None when the record has no colours.
        descriptor: global descriptor of the shortlist.
        diameter: largest distance between two points of the model (m).
        centre: centre of the dense cloud's bounding box (object frame).
        symmetries: 4x4 object-frame transforms that may map the visible shape onto itself
            (identity first): turns about a declared symmetry axis, quarter, half and three-quarter
            turns about the object frame's axes (a box's faces, a bottle's two ends), half turns
            about principal axes that lie elsewhere.
        up_axes: (K, 3) unit vectors of the object frame that point up when it rests on a table:
            its +z (the library's convention: a record stands on z = 0) and the likeliest other
            stable poses of its convex hull.
        grasps: the record's grasps.
        partial: the record holds only the surface its demonstration saw (taught, shape
            completion not run); the render check expects less of a cluster explained.
        short: the record was taught from a demonstration that turned the object less than
            ``verify.short_turn_deg`` (provenance ``turn_deg``), or fused from fewer than
            ``verify.short_frames`` frames (``frames_fused``): much of its shape is a guess, and
            the render check expects less of a cluster explained.
        fused: the record's shape was fused from a demonstration's frames (provenance
            ``frames_fused``), not taken from a mesh: it is off by a centimetre in places (where
            the fingers were), and the render check expects less of a cluster explained.
        seen_directions: (K, 3) unit outward normals of the surface the demonstration saw
            (the record's observed points, thinned on the unit sphere; every point when the
            record marks none): the render check does not hold a record to explain scene
            surface facing a way its demonstration never saw.
        dense_observed: (N,) bool: which ``dense`` points stand for surface the demonstration
            saw (their nearest record point is an observed one); None when all were seen.
    """

    name: str
    record_id: str
    match: Cloud
    dense: np.ndarray
    dense_normals: np.ndarray
    dense_colours: np.ndarray | None
    descriptor: ModelDescriptor
    diameter: float
    centre: np.ndarray
    symmetries: list[np.ndarray]
    up_axes: np.ndarray
    grasps: list[ModelGrasp]
    partial: bool = False
    short: bool = False
    fused: bool = False
    seen_directions: np.ndarray | None = None
    dense_observed: np.ndarray | None = None
    _tree: object = field(default=None, repr=False)
    _seen_tree: object = field(default=None, repr=False)
    _icp: object = field(default=None, repr=False)

    @property
    def icp_weights(self):
        """(N,) weight of each ``dense`` point in ICP, or None (all 1): of a record of a whole turn,
        completed (unseen) surface weighs ``COMPLETED_ICP_WEIGHT`` of seen surface (completion's
        guess bulges: a soup can completed 12 mm over its top was pulled 13 mm into the table).
        """
        if self._icp is None:
            seen = self.dense_observed
            if seen is None or self.short or self.partial:
                self._icp = (None,)
            else:
                self._icp = (np.where(np.asarray(seen, dtype=bool), 1.0, COMPLETED_ICP_WEIGHT),)
        return self._icp[0]

    @property
    def tree(self):
        """A KD-tree of ``dense`` (object frame)."""
        if self._tree is None:
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self.dense)
        return self._tree

    @property
    def seen_tree(self):
        """A KD-tree of ``seen_directions`` (None when the model has none)."""
        if self._seen_tree is None and self.seen_directions is not None and len(self.seen_directions):
            from scipy.spatial import cKDTree

            self._seen_tree = cKDTree(self.seen_directions)
        return self._seen_tree


COMPLETED_ICP_WEIGHT = 0.1


def _turn_about(axis: np.ndarray, angle: float, centre: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = axis_angle_matrix(axis / np.linalg.norm(axis), angle)
    T[:3, 3] = centre - T[:3, :3] @ centre
    return T


def _symmetries(record, dense: np.ndarray, centre: np.ndarray, config: GrasperConfig) -> list[np.ndarray]:
    """Identity, turns about the record's declared axis, then half turns about the principal axes."""
    out = [np.eye(4)]
    sym = record.geometry.symmetry or {}
    axis = sym.get("axis_object") if isinstance(sym, dict) else None
    if axis is not None and np.asarray(axis, dtype=float).shape == (3,) and np.linalg.norm(axis) > 0:
        order = int(sym.get("order", 0) or 0)
        steps = order if order > 1 else config.model.symmetry_steps
        out += [_turn_about(np.asarray(axis, float), 2 * np.pi * k / steps, centre) for k in range(1, steps)]
    if config.model.flips:
        for axis in np.eye(3):  # the object frame's axes: a box's faces, a bottle's ends
            out += [_turn_about(axis, a * np.pi / 2, centre) for a in (1, 2, 3)]
        _, _, vt = np.linalg.svd(dense - dense.mean(axis=0), full_matrices=False)
        for axis in vt:  # principal axes not along the frame's own: half turns
            if np.max(np.abs(axis)) < np.cos(np.radians(10.0)):
                out.append(_turn_about(axis, np.pi, centre))
    return out


def _partial(record) -> bool:
    """A taught record whose shape was not completed: the fused surface only."""
    completion = (record.provenance or {}).get("completion")
    return isinstance(completion, dict) and not completion.get("ran", False)


def _fused(record) -> bool:
    """A record whose shape was fused from a demonstration (not taken from a mesh)."""
    frames = (record.provenance or {}).get("frames_fused")
    return isinstance(frames, int) and not isinstance(frames, bool) and frames > 0


def _short(record, config: GrasperConfig) -> bool:
    """A taught record whose demonstration turned the object less than ``verify.short_turn_deg``,
    or that was fused from fewer than ``verify.short_frames`` frames.
    """
    provenance = record.provenance or {}
    frames = provenance.get("frames_fused")
    if isinstance(frames, int) and not isinstance(frames, bool) and 0 < frames < config.verify.short_frames:
        return True
    turn = provenance.get("turn_deg")
    if isinstance(turn, bool) or not isinstance(turn, (int, float)) or not np.isfinite(turn):
        return False  # not recorded (a record from before it, or not taught): judged as a full record
    return float(turn) < config.verify.short_turn_deg


def _resting_up(points: np.ndarray, config: GrasperConfig) -> np.ndarray:
    """+z, then the up directions of the likeliest stable poses of the cloud's convex hull (object frame)."""
    ups = [np.array([0.0, 0.0, 1.0])]
    try:
        import trimesh

        hull = trimesh.convex.convex_hull(points)
        transforms, probabilities = trimesh.poses.compute_stable_poses(hull)
    except Exception:  # a flat or degenerate cloud has no hull  # noqa: BLE001
        return np.asarray(ups)
    for T, probability in zip(transforms, probabilities):
        if len(ups) >= config.model.resting_orientations or probability < config.model.resting_min_probability:
            break
        up = np.asarray(T)[:3, :3].T @ np.array([0.0, 0.0, 1.0])
        if all(np.degrees(np.arccos(np.clip(up @ u, -1, 1))) > config.model.resting_distinct_deg for u in ups):
            ups.append(up)
    return np.asarray(ups)


def _seen_directions(geometry, config: GrasperConfig) -> np.ndarray:
    """The observed points' unit normals, one per cell of a grid on the unit sphere that holds
    at least ``seen_min_share`` of them (a few stray normals are not a seen side).
    """
    _, normals = geometry.observed_cloud()
    n = np.asarray(normals, dtype=np.float64)
    n = n[np.all(np.isfinite(n), axis=1)]
    length = np.linalg.norm(n, axis=1)
    n = n[length > 1e-9] / length[length > 1e-9, None]
    if not len(n):
        return np.zeros((0, 3))
    cell = 2 * np.sin(np.radians(config.model.seen_direction_deg) / 2)
    _, first, counts = np.unique(np.floor(n / cell).astype(np.int64), axis=0, return_index=True, return_counts=True)
    keep = counts >= max(3, config.model.seen_min_share * len(n))
    return n[np.sort(first[keep])]


def _dense_observed(geometry, dense: np.ndarray) -> np.ndarray | None:
    if geometry.observed is None or bool(np.all(geometry.observed)):
        return None
    from scipy.spatial import cKDTree

    _, nearest = cKDTree(np.asarray(geometry.points_m, dtype=np.float64)).query(dense)
    return np.asarray(geometry.observed, dtype=bool)[nearest]


def _dense(points: np.ndarray, normals: np.ndarray, colours, config: GrasperConfig):
    """The dense cloud: points, normals and colours (0-255 floats, or None) on a voxel grid."""
    import open3d as o3d

    from grasper.matching import _pcd

    pcd = _pcd(points, normals)
    if colours is not None:
        pcd.colors = o3d.utility.Vector3dVector(np.asarray(colours, dtype=np.float64) / 255.0)
    pcd = pcd.voxel_down_sample(config.model.dense_voxel_m)
    pcd.normalize_normals()
    p, n = np.asarray(pcd.points), np.asarray(pcd.normals)
    c = np.asarray(pcd.colors) * 255.0 if colours is not None else None
    if len(p) > config.model.max_dense_points:
        keep = np.linspace(0, len(p) - 1, config.model.max_dense_points).astype(int)
        p, n = p[keep], n[keep]
        c = c[keep] if c is not None else None
    return p, n, c


def build_model(record, record_id: str, config: GrasperConfig = GrasperConfig(), matcher=None) -> ObjectModel:
    """The :class:`ObjectModel` of a library record (features by ``config.matching.method``)."""
    matcher = matcher or make_matcher(config.matching)
    g = record.geometry
    points = np.asarray(g.points_m, dtype=np.float64)
    normals = np.asarray(g.normals, dtype=np.float64)
    match = matcher.features(points, normals)
    dense, dense_normals, dense_colours = _dense(points, normals, g.colors, config)
    centre = (dense.min(axis=0) + dense.max(axis=0)) / 2
    grasps = [
        ModelGrasp(np.asarray(gr.T_object_palm, dtype=np.float64), float(gr.opening_m), f"{gr.kind}#{i}")
        for i, gr in enumerate(record.grasps)
    ]
    model = ObjectModel(
        record.name,
        record_id,
        match,
        dense,
        dense_normals,
        dense_colours,
        model_descriptor(points, normals, g.colors, matcher, config.descriptor),
        diameter(dense),
        centre,
        _symmetries(record, dense, centre, config),
        _resting_up(dense, config),
        grasps,
        partial=_partial(record),
        short=_short(record, config),
        fused=_fused(record),
        seen_directions=_seen_directions(g, config),
        dense_observed=_dense_observed(g, dense),
    )
    _ = model.tree, model.seen_tree  # built here, off the frame worker's thread
    return model


class ModelCache:
    """Models by record id (and features key), least recently used dropped beyond ``size``; thread-safe."""

    def __init__(self, size: int = 512):
        self.size = size
        self._models: OrderedDict[str, ObjectModel] = OrderedDict()
        self._lock = threading.Lock()
        self.built = 0  # how many models were computed (not found in the cache)

    def get(self, key: str) -> ObjectModel | None:
        with self._lock:
            model = self._models.get(key)
            if model is not None:
                self._models.move_to_end(key)
            return model

    def put(self, model: ObjectModel, key: str | None = None) -> None:
        key = key or model.record_id
        with self._lock:
            self._models[key] = model
            self._models.move_to_end(key)
            while len(self._models) > self.size:
                self._models.popitem(last=False)
            self.built += 1


@dataclass
class ModelSet:
    """The models of one library version, with their descriptors stacked for the shortlist."""

    version: int
    models: list[ObjectModel]
    index: DescriptorIndex

    def named(self, name: str) -> list[int]:
        return [i for i, m in enumerate(self.models) if m.name == name]


def _record_id(record) -> str:
    from library.record_codec import encode_record

    return encode_record(record).record_id


def features_key(config: GrasperConfig) -> str:
    """What a model's computed parts depend on besides the record: the matching, descriptor and model sections."""
    import hashlib
    import json

    parts = {k: getattr(config, k).model_dump(mode="json") for k in ("matching", "descriptor", "model")}
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]


def load_models(source, config: GrasperConfig = GrasperConfig(), cache: ModelCache | None = None) -> ModelSet:
    """The models of a library version view (``names()``, ``record_id()``, ``record()``, ``number``)
    or of a sequence of records (version 0), computing only those the cache lacks.

    The cache key is the record id and :func:`features_key`: a planner with another matcher
    computes its own features from the same records.
    """
    cache = cache if cache is not None else ModelCache(config.model.cache_size)
    matcher = make_matcher(config.matching)
    suffix = "/" + features_key(config)
    models = []
    if hasattr(source, "record_id") and hasattr(source, "names"):
        version = int(source.number)
        items = [(source.record_id(name), lambda name=name: source.record(name)) for name in source.names()]
    else:
        version = 0
        items = [(_record_id(record), lambda record=record: record) for record in source]
    for rid, record in items:
        model = cache.get(rid + suffix)
        if model is None:
            model = build_model(record(), rid, config, matcher)
            cache.put(model, rid + suffix)
        models.append(model)
    return ModelSet(version, models, DescriptorIndex([m.descriptor for m in models], config.descriptor))
