"""The Toyota HSR's kinematic chain as data, and forward kinematics over it.

The numbers are those of the public robot description (``hsrb_description``, robot
``hsrb4s``) as listed in ``../shared/hsr/KINEMATICS.md``: joint origins, axes, limits and
velocities. Everything else in the simulated robot (the URDF in :mod:`sim.robot.hsr_urdf`, the
whole-body IK in :mod:`sim.robot.collisions`) reads them from here, so they live in one place.

Frames follow ROS: x forward, y left, z up; metres and radians. The omnidirectional base
is three virtual joints ``odom_x``, ``odom_y`` (prismatic) and ``odom_t`` (yaw) from the
fixed ``world`` frame to ``base_footprint``, the same joint names the HSR whole-body
planner uses for its base.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np

from demograsp.geometry import axis_angle_matrix, origin_matrix

__all__ = [
    "JointSpec",
    "JOINTS",
    "JOINTS_BY_NAME",
    "BASE_JOINTS",
    "ARM_JOINTS",
    "WHOLE_BODY_JOINTS",
    "HEAD_JOINTS",
    "FINGER_JOINTS",
    "TORSO_PER_ARM_LIFT",
    "DISTAL_OFFSET_RAD",
    "BASE_RADIUS_M",
    "BASE_HEIGHT_M",
    "MAX_OPENING_M",
    "PALM_LINK",
    "CAMERA_LINK",
    "chain_to",
    "joint_transform",
    "joint_origin",
    "joint_motion",
    "forward_kinematics",
    "forward_kinematics_many",
]


@dataclass(frozen=True)
class JointSpec:
    """One URDF joint.

    Attributes:
        name: joint name as on the real robot.
        kind: "prismatic", "revolute" or "fixed".
        parent, child: link names.
        xyz, rpy: the joint origin in the parent link frame (m, rad).
        axis: unit axis in the joint frame.
        lower, upper: position limits (m or rad); 0, 0 for fixed joints.
        velocity: maximum speed (m/s or rad/s).
        effort: maximum force/torque the simulated actuator may apply (N or N m).
    """

    name: str
    kind: str
    parent: str
    child: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    lower: float = 0.0
    upper: float = 0.0
    velocity: float = 0.0
    effort: float = 0.0


_PI = math.pi
_FIXED = "fixed"
_REV = "revolute"
_PRI = "prismatic"

# Root -> leaves; every parent appears before its children.
JOINTS: tuple[JointSpec, ...] = (
    # Omnidirectional base (virtual joints; the real base is holonomic with these speeds).
    JointSpec(
        "odom_x", _PRI, "world", "odom_x_link", axis=(1, 0, 0), lower=-10.0, upper=10.0, velocity=0.2, effort=5000.0
    ),
    JointSpec(
        "odom_y",
        _PRI,
        "odom_x_link",
        "odom_y_link",
        axis=(0, 1, 0),
        lower=-10.0,
        upper=10.0,
        velocity=0.2,
        effort=5000.0,
    ),
    JointSpec(
        "odom_t",
        _REV,
        "odom_y_link",
        "base_footprint",
        axis=(0, 0, 1),
        lower=-2 * _PI,
        upper=2 * _PI,
        velocity=1.0,
        effort=5000.0,
    ),
    JointSpec("base_footprint_joint", _FIXED, "base_footprint", "base_link"),
    # Torso and head.
    JointSpec(
        "torso_lift_joint",
        _PRI,
        "base_link",
        "torso_lift_link",
        xyz=(0, 0, 0.752),
        axis=(0, 0, 1),
        lower=0.0,
        upper=0.345,
        velocity=0.1,
        effort=1000.0,
    ),
    JointSpec(
        "head_pan_joint",
        _REV,
        "torso_lift_link",
        "head_pan_link",
        axis=(0, 0, 1),
        lower=-3.84,
        upper=1.75,
        velocity=1.0,
        effort=50.0,
    ),
    JointSpec(
        "head_tilt_joint",
        _REV,
        "head_pan_link",
        "head_tilt_link",
        xyz=(0.02, 0, 0),
        axis=(0, -1, 0),
        lower=-1.57,
        upper=0.52,
        velocity=1.0,
        effort=50.0,
    ),
    JointSpec(
        "head_rgbd_sensor_joint",
        _FIXED,
        "head_tilt_link",
        "head_rgbd_sensor_link",
        xyz=(-0.079796, 0.022, 0.215172),
        rpy=(-_PI / 2, 0, -_PI / 2),
    ),
    # Arm.
    JointSpec(
        "arm_lift_joint",
        _PRI,
        "base_link",
        "arm_lift_link",
        xyz=(0, 0, 0.340),
        axis=(0, 0, 1),
        lower=0.0,
        upper=0.69,
        velocity=0.2,
        effort=1000.0,
    ),
    JointSpec(
        "arm_flex_joint",
        _REV,
        "arm_lift_link",
        "arm_flex_link",
        xyz=(0.141, 0.078, 0.0),
        axis=(0, -1, 0),
        lower=-2.62,
        upper=0.0,
        velocity=1.2,
        effort=500.0,
    ),
    JointSpec(
        "arm_roll_joint",
        _REV,
        "arm_flex_link",
        "arm_roll_link",
        xyz=(0.005, 0.0, 0.345),
        axis=(0, 0, 1),
        lower=-2.09,
        upper=3.84,
        velocity=2.0,
        effort=300.0,
    ),
    JointSpec(
        "wrist_flex_joint",
        _REV,
        "arm_roll_link",
        "wrist_flex_link",
        axis=(0, -1, 0),
        lower=-1.92,
        upper=1.22,
        velocity=1.5,
        effort=300.0,
    ),
    JointSpec(
        "wrist_roll_joint",
        _REV,
        "wrist_flex_link",
        "wrist_ft_sensor_mount_link",
        axis=(0, 0, 1),
        lower=-1.92,
        upper=3.67,
        velocity=1.5,
        effort=300.0,
    ),
    # The force/torque sensor frame: two opposite half-turns whose product is the identity.
    JointSpec(
        "wrist_ft_sensor_frame_joint",
        _FIXED,
        "wrist_ft_sensor_mount_link",
        "wrist_ft_sensor_frame",
        xyz=(0, 0, 0.0735),
        rpy=(_PI, 0, 0),
    ),
    JointSpec(
        "wrist_ft_sensor_frame_inverse_joint",
        _FIXED,
        "wrist_ft_sensor_frame",
        "wrist_roll_link",
        xyz=(0, 0, 0.0735),
        rpy=(-_PI, 0, 0),
    ),
    JointSpec(
        "hand_palm_joint", _FIXED, "wrist_roll_link", "hand_palm_link", xyz=(0.012, 0.0, 0.1405), rpy=(0, 0, _PI)
    ),
    # Gripper: one motor; both proximal joints follow it, the distal joints counter-rotate.
    JointSpec(
        "hand_motor_joint",
        _REV,
        "hand_palm_link",
        "hand_motor_dummy_link",
        axis=(1, 0, 0),
        lower=-0.798,
        upper=1.24,
        velocity=1.0,
        effort=10.0,
    ),
    JointSpec(
        "hand_l_proximal_joint",
        _REV,
        "hand_palm_link",
        "hand_l_proximal_link",
        xyz=(-0.01675, -0.0245, -0.0175),
        axis=(1, 0, 0),
        lower=-0.798,
        upper=1.24,
        velocity=1.0,
        effort=10.0,
    ),
    JointSpec(
        "hand_l_mimic_distal_joint",
        _REV,
        "hand_l_proximal_link",
        "hand_l_mimic_distal_link",
        xyz=(0, 0, 0.07),
        axis=(1, 0, 0),
        lower=-0.698,
        upper=0.0,
        velocity=1.0,
        effort=10.0,
    ),
    JointSpec(
        "hand_l_distal_joint",
        _REV,
        "hand_l_mimic_distal_link",
        "hand_l_distal_link",
        axis=(1, 0, 0),
        lower=-1.24,
        upper=0.798,
        velocity=1.0,
        effort=10.0,
    ),
    JointSpec(
        "hand_l_finger_tip_frame_joint",
        _FIXED,
        "hand_l_distal_link",
        "hand_l_finger_tip_frame",
        xyz=(0.01675, 0.01865, 0.04289),
    ),
    JointSpec(
        "hand_r_proximal_joint",
        _REV,
        "hand_palm_link",
        "hand_r_proximal_link",
        xyz=(-0.01675, 0.0245, -0.0175),
        axis=(-1, 0, 0),
        lower=-0.798,
        upper=1.24,
        velocity=1.0,
        effort=10.0,
    ),
    JointSpec(
        "hand_r_mimic_distal_joint",
        _REV,
        "hand_r_proximal_link",
        "hand_r_mimic_distal_link",
        xyz=(0, 0, 0.07),
        axis=(-1, 0, 0),
        lower=-0.698,
        upper=0.0,
        velocity=1.0,
        effort=10.0,
    ),
    JointSpec(
        "hand_r_distal_joint",
        _REV,
        "hand_r_mimic_distal_link",
        "hand_r_distal_link",
        axis=(-1, 0, 0),
        lower=-1.24,
        upper=0.798,
        velocity=1.0,
        effort=10.0,
    ),
    JointSpec(
        "hand_r_finger_tip_frame_joint",
        _FIXED,
        "hand_r_distal_link",
        "hand_r_finger_tip_frame",
        xyz=(0.01675, -0.01865, 0.04289),
    ),
)

JOINTS_BY_NAME: dict[str, JointSpec] = {j.name: j for j in JOINTS}
_JOINT_BY_CHILD: dict[str, JointSpec] = {j.child: j for j in JOINTS}

BASE_JOINTS = ("odom_x", "odom_y", "odom_t")
ARM_JOINTS = ("arm_lift_joint", "arm_flex_joint", "arm_roll_joint", "wrist_flex_joint", "wrist_roll_joint")
WHOLE_BODY_JOINTS = BASE_JOINTS + ARM_JOINTS
HEAD_JOINTS = ("head_pan_joint", "head_tilt_joint")
FINGER_JOINTS = (
    "hand_motor_joint",
    "hand_l_proximal_joint",
    "hand_l_mimic_distal_joint",
    "hand_l_distal_joint",
    "hand_r_proximal_joint",
    "hand_r_mimic_distal_joint",
    "hand_r_distal_joint",
)

# The torso rises at half the arm lift's travel on the real robot (0.69 m -> 0.345 m).
TORSO_PER_ARM_LIFT = 0.5
# hand_*_distal_joint = -hand_motor_joint + DISTAL_OFFSET_RAD (the real robot's mimic rule):
# the fingertips stay nearly parallel while the gripper opens.
DISTAL_OFFSET_RAD = -0.087
BASE_RADIUS_M = 0.215
BASE_HEIGHT_M = 0.30
# Public HSR specification: the fingertips open to about 0.135 m.
MAX_OPENING_M = 0.135
PALM_LINK = "hand_palm_link"
CAMERA_LINK = "head_rgbd_sensor_link"


def chain_to(link: str) -> tuple[JointSpec, ...]:
    """The joints from ``world`` down to ``link``, root first.

    Raises:
        KeyError: unknown link.
    """
    chain = []
    while link != "world":
        joint = _JOINT_BY_CHILD[link]
        chain.append(joint)
        link = joint.parent
    return tuple(reversed(chain))


@cache
def _origin(name: str) -> np.ndarray:
    j = JOINTS_BY_NAME[name]
    return origin_matrix(j.xyz, j.rpy)


def joint_transform(joint: JointSpec, q: float = 0.0) -> np.ndarray:
    """T_parent_child of ``joint`` at position ``q`` (URDF: origin, then the motion)."""
    T = _origin(joint.name)
    if joint.kind == _FIXED:
        return T.copy()
    return T @ joint_motion(joint, q)


def joint_origin(joint: JointSpec) -> np.ndarray:
    """T_parent_jointframe: the joint's fixed origin (a copy)."""
    return _origin(joint.name).copy()


def joint_motion(joint: JointSpec, q: float) -> np.ndarray:
    """The joint's own motion at ``q``, in its joint frame (identity for fixed joints)."""
    M = np.eye(4)
    if joint.kind == _PRI:
        M[:3, 3] = np.asarray(joint.axis, dtype=float) * q
    elif joint.kind == _REV:
        M[:3, :3] = axis_angle_matrix(joint.axis, q)
    return M


def forward_kinematics(link: str, q: dict[str, float]) -> np.ndarray:
    """T_world_link for joint positions ``q`` (missing joints are 0)."""
    T = np.eye(4)
    for joint in chain_to(link):
        T = T @ joint_transform(joint, q.get(joint.name, 0.0))
    return T


def forward_kinematics_many(links, q: dict[str, float]) -> list[np.ndarray]:
    """T_world_link for each of ``links`` (missing joints are 0), the chains they share walked once.

    Each joint's motion is applied to the running transform in place (a revolute joint's
    rotation by Rodrigues' formula with its axis' cross-product matrices computed once), not
    as a 4x4 product: the grasper's arm check runs this for every IK solution it tries.
    """
    done: dict[str, np.ndarray] = {}

    def pose(link: str) -> np.ndarray:
        if link not in done:
            if link == "world":
                done[link] = np.eye(4)
            else:
                joint = _JOINT_BY_CHILD[link]
                T = pose(joint.parent) @ _origin(joint.name)
                if joint.kind != _FIXED:
                    axis, K, K2 = _axis_matrices(joint.name)
                    value = q.get(joint.name, 0.0)
                    if joint.kind == _PRI:
                        T[:3, 3] += T[:3, :3] @ (axis * value)
                    else:
                        T[:3, :3] = T[:3, :3] @ (_I3 + math.sin(value) * K + (1.0 - math.cos(value)) * K2)
                done[link] = T
        return done[link]

    return [pose(link) for link in links]


_I3 = np.eye(3)


@cache
def _axis_matrices(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A joint's unit axis, its cross-product matrix K and K @ K."""
    axis = np.asarray(JOINTS_BY_NAME[name].axis, dtype=float)
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return axis, K, K @ K
