"""Pinhole RGB-D camera rendered with PyBullet's TinyRenderer.

Frames: every camera pose here is ``T_world_camera`` of the *optical* frame
(z forward, x right, y down), as the HSR's ``head_rgbd_sensor_link`` and Open3D use.
Pixel coordinates follow the OpenCV convention: the centre of pixel (u, v) = (column, row)
is at integer coordinates, so a point projects to ``u = fx * x / z + cx``.

The projection matrix handed to the renderer is built from the intrinsics (not from a
field of view), so rendering and back-projection agree by construction; a test checks it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "CameraIntrinsics",
    "HSR_HEAD_INTRINSICS",
    "DepthNoise",
    "RGBDFrame",
    "render",
    "look_at",
    "project",
    "backproject",
    "linearize_depth",
]

# OpenGL camera axes (x right, y up, z backward) expressed in the optical frame.
_T_OPTICAL_GL = np.diag([1.0, -1.0, -1.0, 1.0])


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
    def from_fov(cls, width: int, height: int, hfov_deg: float) -> "CameraIntrinsics":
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

    def scaled(self, factor: float) -> "CameraIntrinsics":
        """The same camera at a different resolution (e.g. 0.25 for fast tests)."""
        w, h = int(round(self.width * factor)), int(round(self.height * factor))
        sx, sy = w / self.width, h / self.height
        return CameraIntrinsics(w, h, self.fx * sx, self.fy * sy,
                                (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5)

    def to_open3d_json(self) -> dict:
        """Open3D ``PinholeCameraIntrinsic`` JSON layout (matrix column-major)."""
        return {
            "width": int(self.width),
            "height": int(self.height),
            "intrinsic_matrix": [float(x) for x in self.matrix().T.reshape(-1)],
        }

    @classmethod
    def from_open3d_json(cls, data: dict) -> "CameraIntrinsics":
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


@dataclass
class DepthNoise:
    """Structured-light depth noise after Nguyen, Izadi & Lovell (3DIMPVT 2012).

    Axial noise sigma = ``sigma0_m + k_m * (z - 0.4)^2``; depth quantised in disparity
    steps (``z^2 / (focal_px * baseline_m) * disparity_step_px``, so coarser with distance);
    readings outside ``[min_range_m, max_range_m]`` and, with probability
    ``edge_dropout``, pixels next to depth discontinuities are lost (0).
    """

    enabled: bool = True
    sigma0_m: float = 0.0012
    k_m: float = 0.0019
    focal_px: float = 575.0
    baseline_m: float = 0.075
    disparity_step_px: float = 0.125
    min_range_m: float = 0.2
    max_range_m: float = 3.5
    edge_jump_m: float = 0.03
    edge_dropout: float = 0.6
    random_dropout: float = 0.002

    def apply(self, depth_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Return a noisy copy of ``depth_m`` (0 = no reading stays 0)."""
        if not self.enabled:
            return depth_m.copy()
        z = depth_m.astype(np.float64)
        valid = z > 0
        sigma = self.sigma0_m + self.k_m * (z - 0.4) ** 2
        noisy = z + rng.standard_normal(z.shape) * sigma
        # Quantise in disparity space: steps grow with z^2.
        fb = self.focal_px * self.baseline_m
        with np.errstate(divide="ignore"):
            disparity = np.where(noisy > 0, fb / np.maximum(noisy, 1e-6), 0.0)
        disparity = np.round(disparity / self.disparity_step_px) * self.disparity_step_px
        with np.errstate(divide="ignore"):
            noisy = np.where(disparity > 0, fb / np.maximum(disparity, 1e-9), 0.0)
        # Dropouts at depth edges (the projector pattern is occluded there) and at random.
        edge = _depth_edges(z, self.edge_jump_m)
        drop = (edge & (rng.random(z.shape) < self.edge_dropout)) | (rng.random(z.shape) < self.random_dropout)
        keep = valid & ~drop & (noisy >= self.min_range_m) & (noisy <= self.max_range_m)
        return np.where(keep, noisy, 0.0).astype(np.float32)


def _depth_edges(z: np.ndarray, jump_m: float) -> np.ndarray:
    """Pixels whose 4-neighbourhood spans a depth jump larger than ``jump_m`` (or a hole)."""
    edge = np.zeros(z.shape, dtype=bool)
    dx = np.abs(np.diff(z, axis=1)) > jump_m
    dy = np.abs(np.diff(z, axis=0)) > jump_m
    edge[:, 1:] |= dx
    edge[:, :-1] |= dx
    edge[1:, :] |= dy
    edge[:-1, :] |= dy
    return edge


@dataclass
class RGBDFrame:
    """One rendered camera frame."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth_m: np.ndarray  # (H, W) float32 metres, 0 = no reading
    segmentation: np.ndarray  # (H, W) int32 body unique id, -1 background
    link_segmentation: np.ndarray  # (H, W) int32 link index (-1 = base), -1 background
    intrinsics: CameraIntrinsics
    T_world_camera: np.ndarray = field(default_factory=lambda: np.eye(4))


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


def linearize_depth(buffer: np.ndarray, near_m: float, far_m: float) -> np.ndarray:
    """Metric z-depth from an OpenGL depth buffer in [0, 1]; the far plane maps to 0."""
    buf = np.asarray(buffer, dtype=np.float64)
    z = far_m * near_m / (far_m - (far_m - near_m) * buf)
    return np.where(buf >= 1.0 - 1e-7, 0.0, z).astype(np.float32)


def render(
    client: int,
    T_world_camera: np.ndarray,
    intrinsics: CameraIntrinsics,
    noise: DepthNoise | None = None,
    rng: np.random.Generator | None = None,
    near_m: float = 0.05,
    far_m: float = 5.0,
    light_direction=(0.4, -0.3, 1.0),
) -> RGBDFrame:
    """Render RGB, metric depth and segmentation from ``T_world_camera`` (optical frame).

    Works in DIRECT mode (TinyRenderer). ``noise`` (None = exact depth) is applied to the
    depth only; pass ``rng`` for reproducible noise.
    """
    import pybullet as p

    T_world_gl = np.asarray(T_world_camera, dtype=float) @ _T_OPTICAL_GL
    view = np.linalg.inv(T_world_gl)
    proj = intrinsics.projection_matrix_gl(near_m, far_m)
    _, _, rgba, depth_buf, seg = p.getCameraImage(
        intrinsics.width,
        intrinsics.height,
        viewMatrix=view.T.reshape(-1).tolist(),  # column-major
        projectionMatrix=proj.T.reshape(-1).tolist(),
        renderer=p.ER_TINY_RENDERER,
        lightDirection=list(light_direction),
        flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
        physicsClientId=client,
    )
    shape = (intrinsics.height, intrinsics.width)
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(shape + (4,))[..., :3].copy()
    depth = linearize_depth(np.asarray(depth_buf, dtype=np.float32).reshape(shape), near_m, far_m)
    seg = np.asarray(seg, dtype=np.int64).reshape(shape)
    background = seg < 0
    body = np.where(background, -1, seg & ((1 << 24) - 1)).astype(np.int32)
    link = np.where(background, -1, (seg >> 24) - 1).astype(np.int32)
    if noise is not None:
        depth = noise.apply(depth, rng if rng is not None else np.random.default_rng())
    return RGBDFrame(rgb, depth, body, link, intrinsics, np.asarray(T_world_camera, dtype=float).copy())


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
