"""The paper's mapping from a human hand to the HSR gripper: thumb tip, index tip, wrist -> palm pose.

Shared by the teacher (fitted hand -> stored grasp) and by evaluation (the same mapping
applied to ground-truth keypoints, to measure the teacher against). In any frame F:

- grasp point ``g`` = midpoint of the thumb tip and the index tip;
- ``z`` = unit(g - wrist): the approach axis of ``hand_palm_link``;
- ``x`` = unit(z x v_grip), v_grip = index tip - thumb tip: across the plane of z and v_grip;
- ``y`` = z x x: in that plane, the direction the HSR fingers close along (the paper names
  x for it in words, its formulas give y; the HSR closes along hand_palm_link's y);
- ``hand_palm_link`` sits behind g along z by the gripper's palm-to-pad depth for the
  object's width there (:func:`demograsp.hsr.gripper.palm_to_pad_depth`), so the pads
  close where the person's thumb and index finger held the object;
- opening = thumb-index distance plus a margin, within the gripper's range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demograsp.errors import InputError
from demograsp.hsr.gripper import OPENING_MARGIN_M, palm_to_pad_depth
from demograsp.hsr.kinematics import MAX_OPENING_M

__all__ = ["HsrGrasp", "hsr_grasp_from_keypoints", "WRIST", "THUMB_TIP", "INDEX_TIP"]

# Keypoint indices (MANO / OpenPose order, demograsp.hand.KEYPOINT_NAMES).
WRIST, THUMB_TIP, INDEX_TIP = 0, 4, 8


@dataclass(frozen=True)
class HsrGrasp:
    """An HSR grasp in some frame F.

    Attributes:
        T_F_palm: 4x4 pose of ``hand_palm_link``.
        opening_m: fingertip opening to approach with.
        grasp_point: (3,) where the pads close (midpoint of thumb and index tips).
        approach: (3,) unit z of the palm (wrist -> grasp point).
        closing: (3,) unit y of the palm (the fingers close along it).
        width_m: the object width the pads close on (for the palm-to-pad depth).
    """

    T_F_palm: np.ndarray
    opening_m: float
    grasp_point: np.ndarray
    approach: np.ndarray
    closing: np.ndarray
    width_m: float


def hsr_grasp_from_keypoints(
    keypoints: np.ndarray, width_m: float | None = None, margin_m: float = OPENING_MARGIN_M
) -> HsrGrasp:
    """The HSR grasp of a hand's 21 keypoints (any frame; the result is in the same frame).

    Args:
        keypoints: (21, 3) keypoints, metres.
        width_m: the object's width between the pads, when known (e.g. measured on the
            object's surface along the closing axis); else the thumb-index distance.
        margin_m: added to the thumb-index distance for the opening.

    Raises:
        InputError: degenerate keypoints (thumb and index tips together, or in line with the wrist).
    """
    k = np.asarray(keypoints, dtype=float)
    if k.shape != (21, 3) or not np.all(np.isfinite(k)):
        raise InputError(f"hand keypoints: expected 21 finite 3D points, got shape {k.shape}")
    thumb, index, wrist = k[THUMB_TIP], k[INDEX_TIP], k[WRIST]
    grip = index - thumb
    spread = float(np.linalg.norm(grip))
    g = (thumb + index) / 2.0
    reach = g - wrist
    if spread < 1e-4 or np.linalg.norm(reach) < 1e-3:
        raise InputError("hand keypoints: thumb and index tips coincide or sit on the wrist; no grasp can be read")
    z = reach / np.linalg.norm(reach)
    x = np.cross(z, grip)
    if np.linalg.norm(x) < 1e-6:
        raise InputError("hand keypoints: the thumb-index line points along the approach; no closing axis")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    width = spread if width_m is None else float(width_m)
    depth = palm_to_pad_depth(min(width, MAX_OPENING_M))
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, g - z * depth
    opening = float(min(spread + margin_m, MAX_OPENING_M))
    return HsrGrasp(T, opening, g, z, y, width)
