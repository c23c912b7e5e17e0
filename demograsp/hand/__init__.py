"""The articulated human hand shared by the demonstrator and the teacher (see :mod:`demograsp.hand.model`)."""

from demograsp.hand.model import (
    ADULT_HAND,
    FINGER_NAMES,
    KEYPOINT_NAMES,
    SKIN_RGBA,
    WRIST_JOINTS,
    FingerGeometry,
    HandGeometry,
    forward_kinematics,
    hand_length_m,
    joint_limits,
    joint_names,
    keypoint_links,
    link_poses,
)
from demograsp.hand.shapes import HandShape, hand_shapes
from demograsp.hand.urdf import hand_urdf

__all__ = [
    "ADULT_HAND",
    "FINGER_NAMES",
    "KEYPOINT_NAMES",
    "SKIN_RGBA",
    "WRIST_JOINTS",
    "FingerGeometry",
    "HandGeometry",
    "forward_kinematics",
    "hand_length_m",
    "hand_urdf",
    "HandShape",
    "hand_shapes",
    "joint_limits",
    "joint_names",
    "keypoint_links",
    "link_poses",
]
