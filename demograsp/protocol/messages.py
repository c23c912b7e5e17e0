"""Message types exchanged over zenoh (SPEC.md "Messages"); byte layout in codec.py.

Each type has ``to_bytes()`` and ``from_bytes(data)``; decoding validates every field and
raises :class:`demograsp.errors.FormatError` naming the first problem.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from demograsp.camera import CameraIntrinsics
from demograsp.errors import DemoGraspError, FormatError, InputError, NotBuiltError, NotFoundError, UnreachableError
from demograsp.protocol.codec import decode, encode

__all__ = [
    "SceneFrame",
    "FoundObject",
    "GraspResult",
    "GraspCommand",
    "GraspOutcome",
    "ErrorReport",
    "ERROR_KINDS",
    "kind_of",
]

MAX_IMAGE_PIXELS = 4096 * 4096


def _pose(value, name: str) -> np.ndarray:
    try:
        T = np.asarray(value, dtype=np.float64).reshape(4, 4)
    except (TypeError, ValueError):
        raise FormatError(f"{name}: expected a 4x4 pose (16 numbers, row-major)") from None
    if not np.all(np.isfinite(T)) or not np.allclose(T[3], [0, 0, 0, 1]):
        raise FormatError(f"{name}: not a homogeneous transform (last row must be 0 0 0 1)")
    if not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-4):
        raise FormatError(f"{name}: rotation part is not orthonormal")
    if np.linalg.det(T[:3, :3]) < 0:
        raise FormatError(f"{name}: rotation part is a mirror image (determinant -1), not a rigid motion")
    return T


def _get(fields: dict, key: str, kind, msg: str):
    if key not in fields:
        raise FormatError(f"{msg}: missing field {key!r}")
    value = fields[key]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        raise FormatError(f"{msg}: field {key!r} must be {getattr(kind, '__name__', kind)}, got {type(value).__name__}")
    return value


@dataclass
class SceneFrame:
    """One RGB-D frame from a camera, with the camera model and its pose in the robot base frame.

    ``depth`` is float32 metres (``depth_unit="m"``) or uint16 millimetres (``"mm"``);
    0 means no reading. Use :meth:`depth_m` to get metres either way. On the wire the
    intrinsics travel as fx, fy, cx, cy, width, height (SPEC "Scene frame").
    """

    frame_id: int
    camera_id: str
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 m or uint16 mm
    intrinsics: CameraIntrinsics
    T_base_camera: np.ndarray  # 4x4, optical frame
    depth_unit: str = "m"
    timestamp: float = field(default_factory=time.time)

    TYPE = "scene_frame"

    def depth_m(self) -> np.ndarray:
        if self.depth_unit == "mm":
            return self.depth.astype(np.float32) / 1000.0
        return self.depth.astype(np.float32, copy=False)

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    def to_bytes(self) -> bytes:
        k = self.intrinsics
        fields = {
            "frame_id": int(self.frame_id),
            "camera_id": self.camera_id,
            "timestamp": float(self.timestamp),
            "fx": float(k.fx),
            "fy": float(k.fy),
            "cx": float(k.cx),
            "cy": float(k.cy),
            "width": self.width,
            "height": self.height,
            "depth_unit": self.depth_unit,
            "T_base_camera": np.asarray(self.T_base_camera, dtype=float).reshape(-1).tolist(),
        }
        return encode(self.TYPE, fields, {"rgb": self.rgb, "depth": self.depth})

    @classmethod
    def from_bytes(cls, data: bytes) -> SceneFrame:
        _, f, arrays = decode(data, cls.TYPE)
        m = "scene frame"
        width, height = _get(f, "width", int, m), _get(f, "height", int, m)
        if not (0 < width and 0 < height and width * height <= MAX_IMAGE_PIXELS):
            raise FormatError(f"{m}: image size {width}x{height} out of range")
        rgb, depth = arrays.get("rgb"), arrays.get("depth")
        if rgb is None or rgb.dtype != np.uint8 or rgb.shape != (height, width, 3):
            raise FormatError(f"{m}: 'rgb' must be uint8 of shape ({height}, {width}, 3)")
        unit = _get(f, "depth_unit", str, m)
        want = {"m": np.float32, "mm": np.uint16}.get(unit)
        if want is None:
            raise FormatError(f"{m}: depth_unit must be 'm' (float32) or 'mm' (uint16), got {unit!r}")
        if depth is None or depth.dtype != want or depth.shape != (height, width):
            raise FormatError(f"{m}: 'depth' must be {np.dtype(want).name} of shape ({height}, {width})")
        fx, fy, cx, cy = (_get(f, k, float, m) for k in ("fx", "fy", "cx", "cy"))
        if not all(np.isfinite([fx, fy, cx, cy])) or fx <= 0 or fy <= 0:
            raise FormatError(f"{m}: intrinsics must be finite with positive focal lengths, got fx={fx} fy={fy}")
        intrinsics = CameraIntrinsics(width, height, fx, fy, cx, cy)
        return cls(
            _get(f, "frame_id", int, m),
            _get(f, "camera_id", str, m),
            rgb,
            depth,
            intrinsics,
            T_base_camera=_pose(_get(f, "T_base_camera", list, m), "T_base_camera"),
            depth_unit=unit,
            timestamp=_get(f, "timestamp", float, m),
        )


@dataclass
class FoundObject:
    """One stored object found in a frame, with the HSR grasp computed for it."""

    name: str
    record_id: str
    score: float
    T_base_object: np.ndarray
    T_camera_object: np.ndarray
    T_base_palm: np.ndarray  # hand_palm_link target, base frame
    T_base_pregrasp: np.ndarray  # 0.1 m back along the approach (palm z) axis
    opening_m: float
    grasp_source: str  # which demonstrated grasp it came from, e.g. "side#0"

    def to_json(self) -> dict:
        d = {k: getattr(self, k) for k in ("name", "record_id", "score", "opening_m", "grasp_source")}
        for k in ("T_base_object", "T_camera_object", "T_base_palm", "T_base_pregrasp"):
            d[k] = np.asarray(getattr(self, k), dtype=float).reshape(-1).tolist()
        return d

    @classmethod
    def from_json(cls, d: dict) -> FoundObject:
        m = "found object"
        if not isinstance(d, dict):
            raise FormatError(f"{m}: expected an object")
        return cls(
            _get(d, "name", str, m),
            _get(d, "record_id", str, m),
            _get(d, "score", float, m),
            *[
                _pose(_get(d, k, list, m), k)
                for k in ("T_base_object", "T_camera_object", "T_base_palm", "T_base_pregrasp")
            ],
            opening_m=_get(d, "opening_m", float, m),
            grasp_source=_get(d, "grasp_source", str, m),
        )


@dataclass
class GraspResult:
    """The grasper's answer for one frame."""

    frame_id: int
    library_version: int
    processing_time_s: float
    objects: list[FoundObject]
    camera_id: str = ""

    TYPE = "grasp_result"

    def to_bytes(self) -> bytes:
        return encode(
            self.TYPE,
            {
                "frame_id": self.frame_id,
                "library_version": self.library_version,
                "processing_time_s": self.processing_time_s,
                "camera_id": self.camera_id,
                "objects": [o.to_json() for o in self.objects],
            },
        )

    @classmethod
    def from_bytes(cls, data: bytes) -> GraspResult:
        _, f, _ = decode(data, cls.TYPE)
        m = "grasp result"
        return cls(
            _get(f, "frame_id", int, m),
            _get(f, "library_version", int, m),
            _get(f, "processing_time_s", float, m),
            [FoundObject.from_json(o) for o in _get(f, "objects", list, m)],
            _get(f, "camera_id", str, m),
        )


@dataclass
class GraspCommand:
    """A request to the sim process: try these palm poses (base frame) on ``target``, in order."""

    target: str
    T_base_palm: list[np.ndarray]
    opening_m: list[float]
    command_id: int = 0

    TYPE = "grasp_command"
    MAX_CANDIDATES = 256

    def to_bytes(self) -> bytes:
        poses = np.asarray(self.T_base_palm, dtype=np.float64).reshape(-1, 4, 4)
        return encode(
            self.TYPE,
            {"target": self.target, "command_id": self.command_id, "opening_m": [float(o) for o in self.opening_m]},
            {"T_base_palm": poses},
        )

    @classmethod
    def from_bytes(cls, data: bytes) -> GraspCommand:
        _, f, arrays = decode(data, cls.TYPE)
        m = "grasp command"
        poses = arrays.get("T_base_palm")
        if poses is None or poses.dtype != np.float64 or poses.ndim != 3 or poses.shape[1:] != (4, 4):
            raise FormatError(f"{m}: 'T_base_palm' must be float64 of shape (N, 4, 4)")
        openings = _get(f, "opening_m", list, m)
        if not 0 < len(poses) <= cls.MAX_CANDIDATES or len(openings) != len(poses):
            raise FormatError(f"{m}: need 1-{cls.MAX_CANDIDATES} candidates with one opening each")
        try:
            openings = [float(o) for o in openings]
        except (TypeError, ValueError):
            raise FormatError(f"{m}: opening_m must be numbers") from None
        return cls(
            _get(f, "target", str, m), [_pose(T, "T_base_palm") for T in poses], openings, _get(f, "command_id", int, m)
        )


@dataclass
class GraspOutcome:
    """The sim process's report of an executed grasp: decided by physics only.

    ``detail`` (optional on the wire) says in words what happened, e.g. what collided.
    """

    command_id: int
    success: bool
    reason: str
    planning_attempts: int
    timings_s: dict[str, float]
    detail: str = ""

    TYPE = "grasp_outcome"

    def to_bytes(self) -> bytes:
        return encode(
            self.TYPE,
            {
                "command_id": self.command_id,
                "success": self.success,
                "reason": self.reason,
                "planning_attempts": self.planning_attempts,
                "timings_s": self.timings_s,
                "detail": self.detail,
            },
        )

    @classmethod
    def from_bytes(cls, data: bytes) -> GraspOutcome:
        _, f, _ = decode(data, cls.TYPE)
        m = "grasp outcome"
        detail = _get(f, "detail", str, m) if "detail" in f else ""
        return cls(
            _get(f, "command_id", int, m),
            _get(f, "success", bool, m),
            _get(f, "reason", str, m),
            _get(f, "planning_attempts", int, m),
            _get(f, "timings_s", dict, m),
            detail,
        )


# What went wrong, for a machine: the receiver picks its exception (or a retry) from it, not from the text.
ERROR_KINDS = ("input", "not_found", "format", "busy", "internal")
_KIND_BY_CLASS = {  # first match along the exception's MRO wins
    InputError: "input",
    UnreachableError: "input",
    NotFoundError: "not_found",
    NotBuiltError: "not_found",
    FormatError: "format",
    TimeoutError: "busy",
    DemoGraspError: "input",
}


def kind_of(exc: BaseException) -> str:
    """The error kind of an exception: one of ``ERROR_KINDS``.

    An exception class may name its kind in an ``error_kind`` attribute (e.g. a store's
    "busy" error); otherwise the demograsp error classes map as documented in
    docs/protocol.md, ``TimeoutError`` is "busy" and anything else is a bug: "internal".
    """
    kind = getattr(type(exc), "error_kind", None)
    if kind in ERROR_KINDS:
        return kind
    for cls in type(exc).__mro__:
        if cls in _KIND_BY_CLASS:
            return _KIND_BY_CLASS[cls]
    return "internal"


@dataclass
class ErrorReport:
    """A rejected input or a failed query, published on ``errors/<process>``: what it was and why.

    ``kind`` (one of ``ERROR_KINDS``) says what went wrong for a machine; ``why`` says it for a
    person. Built directly, a report is a rejected input (kind "input"); use
    :meth:`from_exception` to derive the kind. A report decoded without a kind (from a peer
    older than the field) has kind "internal": not saying is not blaming the caller's input.
    """

    process: str
    what: str
    why: str
    timestamp: float = field(default_factory=time.time)
    kind: str = "input"

    TYPE = "error"
    KINDS = ERROR_KINDS
    MISSING_KIND = "internal"  # the kind of a report that names none, or one this build does not know

    def __post_init__(self):
        if self.kind not in ERROR_KINDS:
            raise ValueError(f"error kind {self.kind!r} is not one of {', '.join(ERROR_KINDS)}")

    @classmethod
    def from_exception(cls, process: str, what: str, exc: BaseException) -> ErrorReport:
        """The report of ``exc``: its kind from :func:`kind_of`, its message as ``why``."""
        kind = kind_of(exc)
        why = f"internal error ({type(exc).__name__}): {exc}" if kind == "internal" else str(exc) or type(exc).__name__
        return cls(process, what, why, kind=kind)

    def to_bytes(self) -> bytes:
        return encode(
            self.TYPE,
            {
                "process": self.process,
                "what": self.what,
                "why": self.why,
                "timestamp": self.timestamp,
                "kind": self.kind,
            },
        )

    @classmethod
    def from_bytes(cls, data: bytes) -> ErrorReport:
        _, f, _ = decode(data, cls.TYPE)
        m = "error report"
        kind = f.get("kind", cls.MISSING_KIND)
        if not isinstance(kind, str):
            raise FormatError(f"{m}: field 'kind' must be str, got {type(kind).__name__}")
        return cls(
            _get(f, "process", str, m),
            _get(f, "what", str, m),
            _get(f, "why", str, m),
            _get(f, "timestamp", float, m),
            kind if kind in ERROR_KINDS else cls.MISSING_KIND,
        )
