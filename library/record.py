"""A record: one taught object, its hand and its grasps, all in the object frame.

These are plain in-memory values; :mod:`library.record_codec` turns them into the
documented files (record.json + npz/PLY/PNG blobs). Constructors check shapes, ranges and
limits so a malformed record is refused before anything is written.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from demograsp.errors import InputError
from demograsp.grasp_kinds import GRASP_KINDS
from library.format import LIMITS, validate_name

__all__ = ["Geometry", "Hand", "Grasp", "Record", "GRASP_KINDS"]  # GRASP_KINDS re-exported from demograsp

HAND_KEYPOINTS = 21


def _array(value, dtype, shape: tuple, what: str) -> np.ndarray:
    """Coerce to an array of ``shape`` (-1 = any length), finite, or raise InputError."""
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError):
        raise InputError(f"{what}: expected a numeric array of shape {shape}") from None
    if arr.ndim != len(shape) or any(s not in (-1, a) for s, a in zip(shape, arr.shape)):
        raise InputError(f"{what}: expected shape {shape}, got {arr.shape}")
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        raise InputError(f"{what}: contains NaN or infinite values")
    return arr


def _mesh(vertices, faces, what: str) -> tuple[np.ndarray, np.ndarray]:
    v = _array(vertices, np.float64, (-1, 3), f"{what} vertices_m")
    f = _array(faces, np.int64, (-1, 3), f"{what} faces")
    if len(v) > LIMITS.max_mesh_vertices or len(f) > LIMITS.max_mesh_faces:
        raise InputError(
            f"{what}: {len(v)} vertices / {len(f)} faces exceed the limits "
            f"({LIMITS.max_mesh_vertices} / {LIMITS.max_mesh_faces})"
        )
    if len(f) and (f.min() < 0 or f.max() >= len(v)):
        raise InputError(f"{what}: face indices out of range for {len(v)} vertices")
    return v, f.astype(np.int32)


@dataclass(frozen=True, eq=False)
class Geometry:
    """The object: completed mesh, point cloud with normals, matching features, descriptor.

    Attributes:
        vertices_m: (V, 3) completed mesh vertices, object frame, metres.
        faces: (F, 3) triangle vertex indices.
        points_m: (N, 3) point cloud, object frame, metres.
        normals: (N, 3) unit normals of ``points_m``.
        features: named numeric arrays the grasper matches with (e.g. a PPF model).
        descriptor: (D,) global descriptor for retrieval.
        symmetry: JSON-able symmetry description if known, e.g.
            ``{"kind": "rotational", "axis_object": [0, 0, 1], "order": 0}`` (0 = continuous).
        completion_confidence: 0..1, how sure shape completion was.
        colors: (N, 3) uint8 RGB of ``points_m``, or None when not known.
        observed: (N,) bool, True where the point was seen in a demonstration and False where
            shape completion added it; None when every point is observed (no completion ran,
            or a record from before this field).
    """

    vertices_m: np.ndarray
    faces: np.ndarray
    points_m: np.ndarray
    normals: np.ndarray
    features: dict[str, np.ndarray] = field(default_factory=dict)
    descriptor: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    symmetry: dict | None = None
    completion_confidence: float = 0.0
    colors: np.ndarray | None = None
    observed: np.ndarray | None = None

    def __post_init__(self):
        v, f = _mesh(self.vertices_m, self.faces, "geometry mesh")
        object.__setattr__(self, "vertices_m", v)
        object.__setattr__(self, "faces", f)
        p = _array(self.points_m, np.float32, (-1, 3), "geometry points_m")
        n = _array(self.normals, np.float32, (len(p), 3), "geometry normals")
        if len(p) > LIMITS.max_points:
            raise InputError(f"geometry: {len(p)} points exceed the limit of {LIMITS.max_points}")
        object.__setattr__(self, "points_m", p)
        object.__setattr__(self, "normals", n)
        if self.colors is not None:
            c = np.asarray(self.colors)
            if c.shape != (len(p), 3) or c.dtype != np.uint8:
                raise InputError(f"geometry colors: expected uint8 of shape ({len(p)}, 3), got {c.dtype} {c.shape}")
            object.__setattr__(self, "colors", np.ascontiguousarray(c))
        if self.observed is not None:
            o = np.asarray(self.observed)
            if o.shape != (len(p),) or o.dtype.kind not in "bu" or (o.dtype.kind == "u" and o.max(initial=0) > 1):
                raise InputError(f"geometry observed: expected booleans of shape ({len(p)},), got {o.dtype} {o.shape}")
            object.__setattr__(self, "observed", np.ascontiguousarray(o.astype(bool)))
        if not isinstance(self.features, dict) or len(self.features) > LIMITS.max_feature_arrays:
            raise InputError(f"geometry features: a dict of at most {LIMITS.max_feature_arrays} named arrays")
        feats = {}
        for key, arr in self.features.items():
            validate_name(key)
            a = np.asarray(arr)
            if a.dtype.kind not in "fiub":
                raise InputError(f"geometry feature {key!r}: must be a numeric array, got dtype {a.dtype}")
            feats[key] = a
        object.__setattr__(self, "features", feats)
        object.__setattr__(self, "descriptor", _array(self.descriptor, np.float32, (-1,), "geometry descriptor"))
        if self.symmetry is not None and not isinstance(self.symmetry, dict):
            raise InputError("geometry symmetry: a JSON object (dict) or None")
        c = float(self.completion_confidence)
        if not 0.0 <= c <= 1.0:
            raise InputError(f"geometry completion_confidence {c}: must be within 0..1")
        object.__setattr__(self, "completion_confidence", c)

    def observed_cloud(self) -> tuple[np.ndarray, np.ndarray]:
        """``points_m`` and ``normals`` of the points a demonstration saw (all of them when not marked)."""
        if self.observed is None:
            return self.points_m, self.normals
        return self.points_m[self.observed], self.normals[self.observed]


@dataclass(frozen=True, eq=False)
class Hand:
    """The fitted human hand of one demonstration, in the object frame.

    Attributes:
        params: fitted model parameters by name (e.g. MANO ``pose``, ``shape``, ``trans``).
        keypoints_m: (21, 3) joint keypoints, object frame, metres.
        vertices_m: (V, 3) hand mesh vertices, object frame, metres.
        faces: (F, 3) hand mesh triangles.
        fit_residual_m: RMS residual of the fit, metres.
    """

    params: dict[str, np.ndarray]
    keypoints_m: np.ndarray
    vertices_m: np.ndarray
    faces: np.ndarray
    fit_residual_m: float = 0.0

    def __post_init__(self):
        if not isinstance(self.params, dict) or len(self.params) > LIMITS.max_hand_params:
            raise InputError(f"hand params: a dict of at most {LIMITS.max_hand_params} named arrays")
        params = {
            validate_name(k): _array(v, np.float64, np.shape(v), f"hand param {k!r}") for k, v in self.params.items()
        }
        object.__setattr__(self, "params", params)
        object.__setattr__(
            self, "keypoints_m", _array(self.keypoints_m, np.float64, (HAND_KEYPOINTS, 3), "hand keypoints_m")
        )
        v, f = _mesh(self.vertices_m, self.faces, "hand mesh")
        object.__setattr__(self, "vertices_m", v)
        object.__setattr__(self, "faces", f)
        r = float(self.fit_residual_m)
        if not (np.isfinite(r) and r >= 0):
            raise InputError(f"hand fit_residual_m {r}: must be finite and >= 0")
        object.__setattr__(self, "fit_residual_m", r)


@dataclass(frozen=True, eq=False)
class Grasp:
    """One demonstrated grasp, in the object frame.

    Attributes:
        T_object_palm: 4x4 palm pose in the object frame.
        opening_m: gripper opening (fingertip distance), metres.
        kind: which demonstration it came from: ``"side"`` or ``"top"``.
        hand: the fitted hand of that demonstration.
        demo_digest: digest of the demonstration folder it came from.
    """

    T_object_palm: np.ndarray
    opening_m: float
    kind: str
    hand: Hand
    demo_digest: str = ""

    def __post_init__(self):
        T = _array(self.T_object_palm, np.float64, (4, 4), "grasp T_object_palm")
        if not np.allclose(T[3], [0, 0, 0, 1]) or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-5):
            raise InputError("grasp T_object_palm: not a rigid homogeneous transform")
        object.__setattr__(self, "T_object_palm", T)
        o = float(self.opening_m)
        if not (np.isfinite(o) and 0.0 <= o <= 1.0):
            raise InputError(f"grasp opening_m {o}: must be within 0..1 m")
        object.__setattr__(self, "opening_m", o)
        if self.kind not in GRASP_KINDS:
            raise InputError(f"grasp kind {self.kind!r}: use one of {', '.join(GRASP_KINDS)}")
        if not isinstance(self.hand, Hand):
            raise InputError("grasp hand: expected a library.Hand")
        if not isinstance(self.demo_digest, str) or len(self.demo_digest) > 128:
            raise InputError("grasp demo_digest: a string of at most 128 characters")


@dataclass(frozen=True, eq=False)
class Record:
    """One taught object (see docs/library-format.md for its files).

    Attributes:
        name: object name (1-64 letters, digits, ``_``, ``-``).
        geometry: the object's shape and matching data.
        grasps: one or more demonstrated grasps.
        thumbnail_png: a PNG image of the object.
        demo_digest: digest of the demonstration that created the record.
        created_unix: creation time, seconds since the epoch.
        quality: extra quality figures by name (numbers), e.g. ``{"icp_rmse_m": 0.002}``.
        software_version: version of the software that made the record.
        notes: free text.
        T_camera0_object: 4x4 pose of the record's object frame in the camera frame of the
            demonstration's first frame (lets evaluation compare the record with ground
            truth), or None when the record did not come from a demonstration.
        provenance: JSON-able facts about how the record was made (stages that ran, model
            hashes, whether user masks were used).
    """

    name: str
    geometry: Geometry
    grasps: tuple[Grasp, ...]
    thumbnail_png: bytes
    demo_digest: str = ""
    created_unix: float = field(default_factory=time.time)
    quality: dict[str, float] = field(default_factory=dict)
    software_version: str = ""
    notes: str = ""
    T_camera0_object: np.ndarray | None = None
    provenance: dict = field(default_factory=dict)

    def __post_init__(self):
        validate_name(self.name)
        if self.T_camera0_object is not None:
            T = _array(self.T_camera0_object, np.float64, (4, 4), f"record {self.name!r} T_camera0_object")
            if not np.allclose(T[3], [0, 0, 0, 1]) or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-5):
                raise InputError(f"record {self.name!r}: T_camera0_object is not a rigid homogeneous transform")
            object.__setattr__(self, "T_camera0_object", T)
        if not isinstance(self.provenance, dict):
            raise InputError(f"record {self.name!r}: provenance must be a JSON object (dict)")
        if not isinstance(self.geometry, Geometry):
            raise InputError(f"record {self.name!r}: geometry must be a library.Geometry")
        grasps = tuple(self.grasps)
        if not 1 <= len(grasps) <= LIMITS.max_grasps or not all(isinstance(g, Grasp) for g in grasps):
            raise InputError(f"record {self.name!r}: needs 1-{LIMITS.max_grasps} library.Grasp values")
        object.__setattr__(self, "grasps", grasps)
        if not isinstance(self.thumbnail_png, (bytes, bytearray)):
            raise InputError(f"record {self.name!r}: thumbnail_png must be PNG bytes")
        object.__setattr__(self, "thumbnail_png", bytes(self.thumbnail_png))
        if not self.thumbnail_png.startswith(b"\x89PNG\r\n\x1a\n"):
            raise InputError(f"record {self.name!r}: thumbnail_png is not a PNG image (bad signature)")
        quality = {}
        for k, v in dict(self.quality).items():
            if not isinstance(k, str) or not isinstance(v, (int, float)) or not np.isfinite(v):
                raise InputError(f"record {self.name!r}: quality {k!r} must map a name to a finite number")
            quality[k] = float(v)
        object.__setattr__(self, "quality", quality)
        if not self.software_version:
            from demograsp import __version__

            object.__setattr__(self, "software_version", __version__)
        if len(self.notes) > 10_000 or len(self.demo_digest) > 128:
            raise InputError(f"record {self.name!r}: notes (10000) or demo_digest (128 chars) too long")
