"""The simulated RGB-D camera: PyBullet's TinyRenderer and a structured-light depth-noise model.

The camera model itself (:class:`demograsp.camera.CameraIntrinsics`, projection and
back-projection) is shared with the teacher and grasper; this module only renders. Every
pose here is ``T_world_camera`` of the optical frame (z forward, x right, y down). The
projection matrix handed to the renderer is built from the intrinsics (not from a field of
view), so rendering and back-projection agree by construction; a test checks it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from demograsp.camera import CameraIntrinsics
from demograsp.config import Section

__all__ = ["DepthNoise", "RGBDFrame", "render", "linearize_depth"]

# OpenGL camera axes (x right, y up, z backward) expressed in the optical frame.
_T_OPTICAL_GL = np.diag([1.0, -1.0, -1.0, 1.0])


class DepthNoise(Section):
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
    light_color=(1.0, 1.0, 1.0),
    light_ambient: float = 0.6,
    light_diffuse: float = 0.35,
    light_specular: float = 0.05,
    shadow: bool = False,
) -> RGBDFrame:
    """Render RGB, metric depth and segmentation from ``T_world_camera`` (optical frame).

    Works in DIRECT mode (TinyRenderer). ``noise`` (None = exact depth) is applied to the
    depth only; pass ``rng`` for reproducible noise. The light (direction in the world
    frame, colour, ambient/diffuse/specular coefficients, shadows) defaults to PyBullet's
    own defaults; every value is passed on each call because PyBullet keeps the last
    values a client was given.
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
        lightDirection=[float(v) for v in light_direction],
        lightColor=[float(v) for v in light_color],
        lightAmbientCoeff=float(light_ambient),
        lightDiffuseCoeff=float(light_diffuse),
        lightSpecularCoeff=float(light_specular),
        shadow=int(bool(shadow)),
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
