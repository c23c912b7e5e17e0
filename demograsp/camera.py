"""The pinhole camera model shared by every process (intrinsics, projection, back-projection).

Frames: camera poses are ``T_<frame>_camera`` of the *optical* frame (z forward, x right,
y down), as the HSR's ``head_rgbd_sensor_link``, Open3D and OpenCV use. Pixel coordinates
follow OpenCV: the centre of pixel (u, v) = (column, row) is at integer coordinates, so a
point projects to ``u = fx * x / z + cx``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["CameraIntrinsics", "HSR_HEAD_INTRINSICS", "project", "backproject", "look_at"]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels (OpenCV convention, square pixels by default)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float) -> CameraIntrinsics:
        """Square pixels, principal point at the image centre, horizontal field of view."""
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan((self.height / 2.0) / self.fy))

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan((self.width / 2.0) / self.fx))

    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, factor: float) -> CameraIntrinsics:
        """The same camera at a different resolution (e.g. 0.25 for fast tests)."""
        w, h = int(round(self.width * factor)), int(round(self.height * factor))
        sx, sy = w / self.width, h / self.height
        return CameraIntrinsics(
            w, h, self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5
        )

    def to_open3d_json(self) -> dict:
        """Open3D ``PinholeCameraIntrinsic`` JSON layout (matrix column-major)."""
        return {
            "width": int(self.width),
            "height": int(self.height),
            "intrinsic_matrix": [float(x) for x in self.matrix().T.reshape(-1)],
        }

    @classmethod
    def from_open3d_json(cls, data: dict) -> CameraIntrinsics:
        """Inverse of :meth:`to_open3d_json`; raises FormatError on a malformed dict."""
        from demograsp.errors import FormatError

        try:
            k = np.asarray(data["intrinsic_matrix"], dtype=float).reshape(3, 3).T
            width, height = int(data["width"]), int(data["height"])
        except (KeyError, TypeError, ValueError) as exc:
            raise FormatError(
                "intrinsics: expected Open3D layout {width, height, intrinsic_matrix: 9 numbers, "
                f"column-major}}: {exc}"
            ) from None
        if width <= 0 or height <= 0 or k[0, 0] <= 0 or k[1, 1] <= 0:
            raise FormatError(f"intrinsics: width/height/focal lengths must be positive, got {data}")
        return cls(width, height, float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]))

    def projection_matrix_gl(self, near_m: float, far_m: float) -> np.ndarray:
        """OpenGL projection matrix that reproduces these intrinsics exactly."""
        w, h, n, f = self.width, self.height, near_m, far_m
        return np.array(
            [
                [2.0 * self.fx / w, 0.0, 1.0 - (2.0 * self.cx + 1.0) / w, 0.0],
                [0.0, 2.0 * self.fy / h, (2.0 * self.cy + 1.0) / h - 1.0, 0.0],
                [0.0, 0.0, -(f + n) / (f - n), -2.0 * f * n / (f - n)],
                [0.0, 0.0, -1.0, 0.0],
            ]
        )


# ASUS Xtion PRO LIVE class sensor of the HSR head: 640x480, 58 deg x ~45 deg.
HSR_HEAD_INTRINSICS = CameraIntrinsics.from_fov(640, 480, 58.0)


def look_at(eye_world, target_world, up_world=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``T_world_camera`` (optical frame) of a camera at ``eye`` looking at ``target``."""
    eye = np.asarray(eye_world, dtype=float)
    z = np.asarray(target_world, dtype=float) - eye
    z /= np.linalg.norm(z)
    up = np.asarray(up_world, dtype=float)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking straight along up: pick any right vector
        x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def project(points_camera: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Pixel coordinates (N, 2) as (u, v) of camera-frame points (N, 3), z > 0."""
    pts = np.asarray(points_camera, dtype=float).reshape(-1, 3)
    u = intrinsics.fx * pts[:, 0] / pts[:, 2] + intrinsics.cx
    v = intrinsics.fy * pts[:, 1] / pts[:, 2] + intrinsics.cy
    return np.stack([u, v], axis=1)


def backproject(depth_m: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Camera-frame points (H*W, 3) of every pixel, row-major; pixels without depth give z = 0."""
    h, w = depth_m.shape
    v, u = np.mgrid[0:h, 0:w]
    z = depth_m.astype(np.float64)
    x = (u - intrinsics.cx) / intrinsics.fx * z
    y = (v - intrinsics.cy) / intrinsics.fy * z
    return np.stack([x, y, z], axis=-1).reshape(-1, 3)
