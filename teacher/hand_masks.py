"""The masks corrected by the fitted hand: object pixels where the fitted hand is are hand.

The segmenter calls fingers lying over the object "object" where the two look alike: a dark
red can in a dark hand (the soup can's side demonstration: 0.70 object IoU, most of its
error fingers over the can), where the colour steps stand down because the colours overlap.
After the hand fit the teacher knows where the hand is in every tracked frame: the fitted
hand's mesh (model frame) seen through that frame's camera (``T_camera_model``). An object
pixel whose measured depth lies within ``tolerance_m`` of the fitted hand's surface along
that pixel's ray is hand. Pixels are only moved from object to hand, only where the hand's
surface is what the camera measured there (a fitted finger floating in front of the object,
or hidden behind it, moves nothing), and only in frames with a tracked pose.

The corrected masks are the teacher's masks from then on: the object surface is voted on
again with them (:func:`teacher.fusion.object_consensus`), the record's mesh too, and
``TeachResult.labels`` holds them.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from demograsp.camera import CameraIntrinsics
from demograsp.config import Section

__all__ = ["HandMaskConfig", "relabel_by_fitted_hand"]

MASK_HAND, MASK_OBJECT = 1, 2
_POSED = ("first", "tracked", "relocalised", "hand")  # the frames whose pose the tracking gave


class HandMaskConfig(Section):
    """Settings of :func:`relabel_by_fitted_hand`.

    Attributes:
        enabled: correct the masks by the fitted hand at all.
        tolerance_m: an object pixel whose depth is within this of the fitted hand's surface
            on its ray is hand (about the fitted hand's error at the fingers, a few mm, plus
            the depth noise).
        margin_px: the fitted hand's projected bounding box is widened by this before its
            object pixels are looked at.
    """

    enabled: bool = True
    tolerance_m: float = Field(0.008, gt=0.0, le=0.05)
    margin_px: int = Field(4, ge=0, le=100)


def relabel_by_fitted_hand(
    labels: np.ndarray,
    depth_mm: np.ndarray,
    intrinsics: CameraIntrinsics,
    T_camera_model: np.ndarray,
    status: list[str],
    vertices_m: np.ndarray,
    faces: np.ndarray,
    config: HandMaskConfig = HandMaskConfig(),
) -> tuple[np.ndarray, float]:
    """The masks with object pixels on the fitted hand made hand.

    Args:
        labels: (N, H, W) uint8 masks (0 background, 1 hand, 2 object).
        depth_mm: (N, H, W) uint16 depth, 0 = no measurement.
        intrinsics: the camera's.
        T_camera_model: (N, 4, 4) each frame's tracked pose (model frame to camera).
        status: each frame's tracking status; frames without a tracked pose keep their masks.
        vertices_m, faces: the fitted hand's mesh in the model frame.
        config: the settings.

    Returns:
        ``(labels, moved)``: a corrected copy and the share of the object pixels made hand.
    """
    out = labels.copy()
    total = int((labels == MASK_OBJECT).sum())
    if not config.enabled or len(faces) == 0 or total == 0:
        return out, 0.0
    import open3d as o3d

    mesh = o3d.t.geometry.TriangleMesh()
    mesh.vertex.positions = o3d.core.Tensor(np.ascontiguousarray(vertices_m, dtype=np.float32))
    mesh.triangle.indices = o3d.core.Tensor(np.ascontiguousarray(faces, dtype=np.uint32))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(mesh)
    k = intrinsics
    h, w = labels.shape[1:]
    moved = 0
    for t in range(len(labels)):
        if status[t] not in _POSED:
            continue
        T = T_camera_model[t]
        p = vertices_m @ T[:3, :3].T + T[:3, 3]
        p = p[p[:, 2] > 1e-3]
        if len(p) == 0:
            continue
        u = k.fx * p[:, 0] / p[:, 2] + k.cx
        v = k.fy * p[:, 1] / p[:, 2] + k.cy
        m = config.margin_px
        u0, u1 = max(int(np.floor(u.min())) - m, 0), min(int(np.ceil(u.max())) + m + 1, w)
        v0, v1 = max(int(np.floor(v.min())) - m, 0), min(int(np.ceil(v.max())) + m + 1, h)
        if u0 >= u1 or v0 >= v1:
            continue
        window = labels[t, v0:v1, u0:u1]
        depth = depth_mm[t, v0:v1, u0:u1]
        vv, uu = np.nonzero((window == MASK_OBJECT) & (depth > 0))
        if len(vv) == 0:
            continue
        # each pixel's ray through its centre, with camera z = 1: the hit distance is the depth
        # (the pixel convention of teacher.fusion.object_consensus: u = floor(fx x / z + cx))
        d_camera = np.column_stack([(uu + u0 + 0.5 - k.cx) / k.fx, (vv + v0 + 0.5 - k.cy) / k.fy, np.ones(len(uu))])
        T_model_camera = np.linalg.inv(T)
        rays = np.empty((len(uu), 6), dtype=np.float32)
        rays[:, :3] = T_model_camera[:3, 3]
        rays[:, 3:] = d_camera @ T_model_camera[:3, :3].T
        hit_m = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        on_hand = np.isfinite(hit_m) & (np.abs(hit_m - depth[vv, uu] / 1000.0) <= config.tolerance_m)
        out[t, vv[on_hand] + v0, uu[on_hand] + u0] = MASK_HAND
        moved += int(on_hand.sum())
    return out, moved / total
