"""Stage 5: the object frame, and the HSR grasp from the fitted hand (the paper's mapping).

The record's OBJECT FRAME (convention, documented in docs/library-format.md): z is "up" as
the demonstration camera saw it in its first frame (the camera's -y image axis: a person
records with the camera roughly level and holds the object upright), the origin is the
bottom centre of the object's bounding box in that frame (so the object stands on z = 0
like a resting pose), x is the object's longest horizontal extent (sign: towards the
camera's +x in the first frame), y = z x x. ``T_model_object`` places it in the model
frame (camera frame 0); it is the record's ``T_camera0_object``. "Longest horizontal extent"
means: across the direction in which the object is narrowest (minimum-width rectangle).

The grasp follows :mod:`demograsp.hsr.hand_mapping` from the fitted thumb tip, index tip
and wrist; the palm-to-pad depth uses the object's width measured on its surface along
the closing axis. The kind (side or top) is read from the geometry: in a top grasp the palm
faces down onto the object (within ``top_within_deg`` of straight down in the object frame;
the wrist-to-pinch approach of a top grasp is often tilted 40-60 degrees, the palm is not).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import Field

from demograsp.config import Section
from demograsp.errors import InputError
from demograsp.hsr.gripper import OPENING_MARGIN_M
from demograsp.hsr.hand_mapping import HsrGrasp, hsr_grasp_from_keypoints

__all__ = ["GraspConfig", "TaughtGrasp", "object_frame", "taught_grasp"]


class GraspConfig(Section):
    """How the grasp is read from the hand.

    Attributes:
        up_camera0: "up" in the optical frame of the first camera frame.
        opening_margin_m: added to the thumb-index distance for the opening.
        width_slab_m: object points within this distance of the closing line measure its width.
        fingertip_pad_m: a fingertip keypoint sits this far from the surface it presses
            (used for the width when too few object points lie on the closing line).
        top_within_deg: a palm facing down within this angle = a top grasp.
    """

    up_camera0: tuple[float, float, float] = (0.0, -1.0, 0.0)
    opening_margin_m: float = OPENING_MARGIN_M
    width_slab_m: float = Field(0.008, gt=0)
    fingertip_pad_m: float = 0.008
    top_within_deg: float = Field(45.0, gt=0, lt=90)


@dataclass(frozen=True)
class TaughtGrasp:
    """The grasp in the object frame.

    Attributes:
        T_object_palm: hand_palm_link pose.
        opening_m: gripper opening.
        kind: "side" or "top".
        width_m: the object width the pads close on.
        approach_down_deg: angle between the approach axis and straight down.
        palm_down_deg: angle between the hand's palm normal and straight down.
        grasp: the full mapping result in the object frame.
    """

    T_object_palm: np.ndarray
    opening_m: float
    kind: str
    width_m: float
    approach_down_deg: float
    palm_down_deg: float
    grasp: HsrGrasp


def object_frame(points_model: np.ndarray, config: GraspConfig = GraspConfig()) -> np.ndarray:
    """``T_model_object`` of the convention above from the object's surface points (model frame)."""
    p = np.asarray(points_model, dtype=float)
    if len(p) < 10 or not np.all(np.isfinite(p)):
        raise InputError(f"object surface: {len(p)} points; too few to define the object frame")
    z = np.asarray(config.up_camera0, dtype=float)
    z /= np.linalg.norm(z)
    # Horizontal axes: the direction of least width (0.25 degree steps) is y, across it is x.
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    e1 = a - z * (a @ z)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(z, e1)
    angles = np.radians(np.arange(0.0, 180.0, 0.25))
    directions = np.outer(np.cos(angles), e1) + np.outer(np.sin(angles), e2)
    s = p @ directions.T
    narrow = directions[int(np.argmin(s.max(axis=0) - s.min(axis=0)))]
    x = np.cross(narrow, z)
    x /= np.linalg.norm(x)
    if x[0] < 0:  # deterministic sign: towards the camera's +x
        x = -x
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=1)
    local = p @ R
    lo, hi = local.min(axis=0), local.max(axis=0)
    origin_local = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = R @ origin_local
    return T


def _width_along(points: np.ndarray, point: np.ndarray, axis: np.ndarray, slab_m: float) -> float | None:
    """Extent of the points within ``slab_m`` of the line ``point + s * axis``, along it."""
    d = points - point
    along = d @ axis
    off = np.linalg.norm(d - np.outer(along, axis), axis=1)
    near = along[off <= slab_m]
    return float(near.max() - near.min()) if len(near) >= 4 else None


def taught_grasp(
    keypoints_object: np.ndarray,
    points_object: np.ndarray,
    palm_normal_object: np.ndarray,
    config: GraspConfig = GraspConfig(),
) -> TaughtGrasp:
    """The HSR grasp of the fitted hand, everything in the object frame.

    Args:
        keypoints_object: (21, 3) fitted hand keypoints.
        points_object: (N, 3) the object's surface.
        palm_normal_object: (3,) the direction the fitted hand's palm faces (its -z).
        config: the reading settings.
    """
    first = hsr_grasp_from_keypoints(keypoints_object, margin_m=config.opening_margin_m)
    width = _width_along(np.asarray(points_object, float), first.grasp_point, first.closing, config.width_slab_m)
    if width is None:
        width = max(0.0, first.width_m - 2 * config.fingertip_pad_m)
    grasp = hsr_grasp_from_keypoints(keypoints_object, width_m=width, margin_m=config.opening_margin_m)
    down = float(np.degrees(np.arccos(np.clip(-grasp.approach[2], -1.0, 1.0))))
    n = np.asarray(palm_normal_object, dtype=float)
    palm_down = float(np.degrees(np.arccos(np.clip(-n[2] / np.linalg.norm(n), -1.0, 1.0))))
    kind = "top" if palm_down <= config.top_within_deg else "side"
    return TaughtGrasp(grasp.T_F_palm, grasp.opening_m, kind, width, down, palm_down, grasp)
