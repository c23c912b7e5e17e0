"""Rigid-body geometry helpers, one implementation for every package.

Conventions: 4x4 homogeneous matrices ``T_a_b`` map points in frame ``b`` to frame ``a``;
quaternions are ``(x, y, z, w)`` (PyBullet's and SciPy's order); roll-pitch-yaw follows
URDF (``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``); angles in radians, lengths in metres.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "skew",
    "axis_angle_matrix",
    "rotation_about",
    "rpy_matrix",
    "origin_matrix",
    "pose_matrix",
    "quaternion_xyzw",
    "translation",
    "yaw_pose",
    "rotation_angle",
    "pose_error",
    "is_rigid_transform",
    "frame_from_axes",
]


def skew(v) -> np.ndarray:
    """The cross-product matrix ``[v]x`` with ``skew(a) @ b == cross(a, b)``."""
    x, y, z = (float(c) for c in v)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def axis_angle_matrix(axis, angle: float) -> np.ndarray:
    """Rodrigues' 3x3 rotation by ``angle`` about a unit ``axis``."""
    K = skew(axis)
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def rotation_about(axis: str, angle: float) -> np.ndarray:
    """4x4 rotation about the frame's own ``"x"``, ``"y"`` or ``"z"`` axis."""
    unit = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}[axis]
    T = np.eye(4)
    T[:3, :3] = axis_angle_matrix(unit, angle)
    return T


def rpy_matrix(rpy) -> np.ndarray:
    """3x3 rotation of URDF roll-pitch-yaw (fixed axes x, then y, then z)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def origin_matrix(xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    """4x4 transform of a URDF ``<origin xyz rpy>``."""
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(rpy)
    T[:3, 3] = np.asarray(xyz, dtype=float)
    return T


def pose_matrix(position, quaternion_xyzw) -> np.ndarray:
    """4x4 transform from a position and a unit quaternion ``(x, y, z, w)``."""
    x, y, z, w = (float(v) for v in quaternion_xyzw)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    T = np.eye(4)
    T[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    T[:3, 3] = np.asarray(position, dtype=float)
    return T


def quaternion_xyzw(R) -> np.ndarray:
    """Unit quaternion ``(x, y, z, w)`` of a rotation matrix (3x3, or the rotation of a 4x4)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(R, dtype=float)[:3, :3]).as_quat()


def translation(xyz) -> np.ndarray:
    """4x4 pure translation."""
    T = np.eye(4)
    T[:3, 3] = np.asarray(xyz, dtype=float)
    return T


def yaw_pose(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    """4x4 pose at ``(x, y, z)`` turned by ``yaw`` about z."""
    T = rotation_about("z", yaw)
    T[:3, 3] = (x, y, z)
    return T


def rotation_angle(R_a, R_b) -> float:
    """The angle (rad) of the rotation taking ``R_a`` to ``R_b`` (3x3 or 4x4)."""
    Ra, Rb = np.asarray(R_a, dtype=float)[:3, :3], np.asarray(R_b, dtype=float)[:3, :3]
    cos = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def pose_error(T: np.ndarray, T_target: np.ndarray) -> tuple[float, float]:
    """(position error in m, rotation error in rad) between two poses."""
    return float(np.linalg.norm(T[:3, 3] - T_target[:3, 3])), rotation_angle(T, T_target)


def is_rigid_transform(T, atol: float = 1e-4) -> bool:
    """Finite, last row ``0 0 0 1``, rotation orthonormal with determinant +1 (no mirror images)."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not np.allclose(T[3], [0, 0, 0, 1]):
        return False
    R = T[:3, :3]
    return bool(np.allclose(R @ R.T, np.eye(3), atol=atol) and np.linalg.det(R) > 0)


def frame_from_axes(z_axis, y_hint, position) -> np.ndarray:
    """A right-handed 4x4 frame: z along ``z_axis``, y the part of ``y_hint`` across z, at ``position``."""
    z = np.asarray(z_axis, dtype=float)
    z = z / np.linalg.norm(z)
    y = np.asarray(y_hint, dtype=float)
    y = y - z * (y @ z)
    y = y / np.linalg.norm(y)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = np.cross(y, z), y, z, np.asarray(position, dtype=float)
    return T
