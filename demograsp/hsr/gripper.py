"""The HSR gripper's geometry: how the fingertips move with the motor, and where a pinch sits.

Pure kinematics (no simulator): the sim executes grasps with it, the oracle and the
teacher place the palm with it, the grasper checks openings with it. Frames: the
``hand_palm_link`` of :mod:`demograsp.hsr.kinematics`, z the approach axis (out of the palm
towards the fingertips), y the closing direction.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from demograsp.hsr.geometry import LINK_SHAPES
from demograsp.hsr.kinematics import DISTAL_OFFSET_RAD, JOINTS_BY_NAME, MAX_OPENING_M, forward_kinematics

__all__ = [
    "MAX_OPENING_M",
    "OPENING_MARGIN_M",
    "PAD_CONTACT_FROM_TIP_M",
    "finger_joint_positions",
    "opening_to_motor",
    "motor_to_opening",
    "fingertip_depth",
    "fingertip_depths",
    "palm_to_pad_depth",
    "approach_opening",
    "GRIPPER_LINKS",
    "PAD_LINKS",
    "PAD_WIDTH_M",
    "gripper_link_boxes",
]

# Approach this much wider than the object (1.5 cm each side).
OPENING_MARGIN_M = 0.03
# A pinch holds the object this far back from the fingertips (the middle of the pads).
PAD_CONTACT_FROM_TIP_M = 0.012
# The links of the hand, palm first; the distal links carry the pads.
PAD_LINKS = ("hand_l_distal_link", "hand_r_distal_link")
GRIPPER_LINKS = ("hand_palm_link", "hand_l_proximal_link", "hand_r_proximal_link", *PAD_LINKS)
# How wide the pads are across the closing plane (palm x): the distal box's x size.
PAD_WIDTH_M = float(LINK_SHAPES[PAD_LINKS[0]][0].size[0])


def finger_joint_positions(motor_rad: float) -> dict[str, float]:
    """Positions of all gripper joints for a ``hand_motor_joint`` angle (the real mimic rule)."""
    spec = JOINTS_BY_NAME["hand_l_distal_joint"]
    distal = float(np.clip(-motor_rad + DISTAL_OFFSET_RAD, spec.lower, spec.upper))
    q = {"hand_motor_joint": motor_rad}
    for side in ("l", "r"):
        q[f"hand_{side}_proximal_joint"] = motor_rad
        q[f"hand_{side}_mimic_distal_joint"] = 0.0  # the passive spring joint, at rest
        q[f"hand_{side}_distal_joint"] = distal
    return q


def _opening_table() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fingertip distance (palm y) and depth (palm z) over the motor's range (monotonic part only)."""
    spec = JOINTS_BY_NAME["hand_motor_joint"]
    motors = np.linspace(spec.lower, spec.upper, 600)
    openings, depths = [], []
    for m in motors:
        q = finger_joint_positions(float(m))
        left = forward_kinematics("hand_l_finger_tip_frame", q)
        right = forward_kinematics("hand_r_finger_tip_frame", q)
        T_palm = forward_kinematics("hand_palm_link", q)
        T_palm_inv = np.linalg.inv(T_palm)
        openings.append(float((T_palm_inv @ (right[:, 3] - left[:, 3]))[1]))
        depths.append(float((T_palm_inv @ left[:, 3])[2]))
    openings = np.asarray(openings)
    start = int(np.argmin(openings))  # below this the fingers would cross
    return motors[start:], openings[start:], np.asarray(depths)[start:]


_MOTORS, _OPENINGS, _DEPTHS = _opening_table()


def opening_to_motor(opening_m: float) -> float:
    """``hand_motor_joint`` angle whose fingertips are ``opening_m`` apart (negative: squeezing)."""
    return float(np.interp(opening_m, _OPENINGS, _MOTORS, left=_MOTORS[0], right=_MOTORS[-1]))


def fingertip_depth(opening_m: float) -> float:
    """How far in front of the palm (along its z) the fingertips reach at an opening (m)."""
    return float(np.interp(opening_m, _OPENINGS, _DEPTHS))


def fingertip_depths(openings_m) -> np.ndarray:
    """:func:`fingertip_depth` of each of many openings (m)."""
    return np.interp(np.asarray(openings_m, dtype=np.float64), _OPENINGS, _DEPTHS)


def motor_to_opening(motor_rad: float) -> float:
    """Fingertip distance (m) at a ``hand_motor_joint`` angle."""
    return float(np.interp(motor_rad, _MOTORS, _OPENINGS))


def palm_to_pad_depth(width_m: float) -> float:
    """How far in front of the palm (along z) the pads close on an object ``width_m`` wide."""
    return fingertip_depth(width_m) - PAD_CONTACT_FROM_TIP_M


def approach_opening(width_m: float) -> float | None:
    """The opening to approach an object ``width_m`` wide with, or None if the gripper cannot.

    ``width_m`` plus :data:`OPENING_MARGIN_M`, capped at the gripper's range when at least
    1 cm of margin is left.
    """
    opening = width_m + OPENING_MARGIN_M
    if opening > MAX_OPENING_M:
        opening = MAX_OPENING_M if width_m + 0.01 <= MAX_OPENING_M else None
    return opening


def gripper_link_boxes(opening_m: float) -> tuple[tuple[str, np.ndarray, np.ndarray], ...]:
    """The hand's collision boxes (:data:`demograsp.hsr.geometry.LINK_SHAPES`) with the fingers at ``opening_m``.

    Returns:
        ``(link, T_palm_box, half_size_m)`` per box of :data:`GRIPPER_LINKS`: the box's pose
        in hand_palm_link (4x4, the box centred on its origin, axes along its edges) and its
        half extents. The same shapes the simulator collides, so a check on them is a check
        on the body that will move (the distal boxes reach about 4 mm past the fingertip
        frames and 2.5 cm outwards from the pads).
    """
    return _link_boxes(round(float(opening_m), 4))


@lru_cache(maxsize=512)
def _link_boxes(opening_m: float) -> tuple[tuple[str, np.ndarray, np.ndarray], ...]:
    q = finger_joint_positions(opening_to_motor(opening_m))
    T_palm_inv = np.linalg.inv(forward_kinematics("hand_palm_link", q))
    out = []
    for link in GRIPPER_LINKS:
        T_palm_link = T_palm_inv @ forward_kinematics(link, q)
        for shape in LINK_SHAPES[link]:
            if not shape.collide or shape.kind != "box":
                continue
            offset = np.eye(4)
            offset[:3, 3] = shape.xyz
            box = T_palm_link @ offset
            box.flags.writeable = False
            half = np.asarray(shape.size, dtype=float) / 2
            half.flags.writeable = False
            out.append((link, box, half))
    return tuple(out)
