"""The simulated Toyota HSR in PyBullet.

The robot is one multibody on a fixed ``world`` anchor: the omnidirectional base is the
virtual joints ``odom_x``, ``odom_y``, ``odom_t`` (see :mod:`demograsp.hsr.kinematics`), followed by
the real arm, torso, head and gripper joints. Joints are driven by PyBullet position
control with the real robot's speed limits; ``reset_joints`` teleports (for setting up a
scene and for moves in free space). The couplings of the real robot are applied here: the
torso rises at half the arm lift, and both fingers follow ``hand_motor_joint`` with their
distal joints counter-rotating.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from demograsp.errors import InputError
from demograsp.geometry import pose_matrix
from demograsp.hsr.gripper import finger_joint_positions, opening_to_motor
from demograsp.hsr.kinematics import (
    CAMERA_LINK,
    DISTAL_OFFSET_RAD,
    JOINTS_BY_NAME,
    MAX_OPENING_M,
    TORSO_PER_ARM_LIFT,
    forward_kinematics,
)
from sim.config import RobotConfig
from sim.robot.hsr_urdf import urdf_path

__all__ = ["HSR"]

# Only the motor-driven joints squeeze with the grip torque; the distal joints hold their pads.
_SQUEEZING_JOINTS = ("hand_motor_joint", "hand_l_proximal_joint", "hand_r_proximal_joint")


class HSR:
    """A Toyota HSR loaded in a PyBullet world.

    Attributes:
        client: PyBullet physics client id.
        body_id: the robot's body unique id.
        joint_index: joint name -> PyBullet joint index (fixed joints included).
        link_index: link name -> PyBullet link index (``world`` is -1).
    """

    def __init__(self, client: int, body_id: int, config: RobotConfig = RobotConfig()):
        import pybullet as p

        self.client = client
        self.body_id = body_id
        self.config = config
        self.joint_index: dict[str, int] = {}
        self.link_index: dict[str, int] = {"world": -1}
        for i in range(p.getNumJoints(body_id, physicsClientId=client)):
            info = p.getJointInfo(body_id, i, physicsClientId=client)
            self.joint_index[info[1].decode()] = i
            self.link_index[info[12].decode()] = i
        self.movable = [n for n, s in JOINTS_BY_NAME.items() if s.kind != "fixed"]
        self.targets: dict[str, float] = {n: 0.0 for n in self.movable}
        self.finger_links = {
            side: tuple(self.link_index[f"hand_{side}_{part}_link"] for part in ("proximal", "distal"))
            for side in ("l", "r")
        }
        for side in ("l", "r"):
            p.changeDynamics(
                body_id,
                self.link_index[f"hand_{side}_distal_link"],
                lateralFriction=config.pad_lateral_friction,
                spinningFriction=config.pad_spinning_friction,
                frictionAnchor=True,
                physicsClientId=client,
            )
        self._grip_torque = None
        # One motor drives both fingers on the real hand: a gear constraint keeps the two
        # proximal joints equal, so a pinched object is centred, not left to drift.
        self.finger_gear = p.createConstraint(
            body_id,
            self.joint_index["hand_l_proximal_joint"],
            body_id,
            self.joint_index["hand_r_proximal_joint"],
            p.JOINT_GEAR,
            [1, 0, 0],
            [0, 0, 0],
            [0, 0, 0],
            physicsClientId=client,
        )
        p.changeConstraint(
            self.finger_gear, gearRatio=-1, maxForce=config.gear_force_n, erp=0.2, physicsClientId=client
        )
        self.command()

    @classmethod
    def load(
        cls, client: int, base_pose: Sequence[float] = (0.0, 0.0, 0.0), config: RobotConfig = RobotConfig()
    ) -> HSR:
        """Load the robot with its base_footprint at ``(x, y, yaw)`` in the world, arm stowed.

        The world's solver iterations are set where it is made
        (:func:`sim.world.scene.create_world`, ``PhysicsConfig.solver_iterations``).

        Args:
            client: PyBullet client id.
            base_pose: base position (m) and heading (rad) in the world frame.
            config: the body's friction, grip and control settings.
        """
        import pybullet as p

        body = p.loadURDF(
            str(urdf_path()), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client
        )
        robot = cls(client, body, config)
        x, y, yaw = (float(v) for v in base_pose)
        robot.reset_joints({"odom_x": x, "odom_y": y, "odom_t": yaw})
        return robot

    # -- state -------------------------------------------------------------------------

    def coupled(self, q: Mapping[str, float]) -> dict[str, float]:
        """Add the joints that follow others on the real robot (torso, fingers)."""
        unknown = sorted(set(q) - set(self.movable))
        if unknown:
            raise InputError(f"unknown HSR joint(s) {unknown}; known: {sorted(self.movable)}")
        out = dict(q)
        if "arm_lift_joint" in q:
            out["torso_lift_joint"] = TORSO_PER_ARM_LIFT * q["arm_lift_joint"]
        if "hand_motor_joint" in q:
            out.update(finger_joint_positions(q["hand_motor_joint"]))
        return out

    def reset_joints(self, q: Mapping[str, float]) -> None:
        """Teleport the named joints (zero velocity) and hold them there with the motors."""
        import pybullet as p

        q = self.coupled(q)
        for name, value in q.items():
            p.resetJointState(self.body_id, self.joint_index[name], float(value), 0.0, physicsClientId=self.client)
        self.command(q)

    def joint_positions(self) -> dict[str, float]:
        """Current position of every movable joint (m or rad)."""
        import pybullet as p

        ids = [self.joint_index[n] for n in self.movable]
        states = p.getJointStates(self.body_id, ids, physicsClientId=self.client)
        return {n: s[0] for n, s in zip(self.movable, states)}

    def T_world_link(self, link_name: str) -> np.ndarray:
        """4x4 pose of a link frame (its URDF frame, not its centre of mass) in the world."""
        import pybullet as p

        if link_name not in self.link_index:
            raise InputError(f"unknown HSR link {link_name!r}; known: {sorted(self.link_index)}")
        index = self.link_index[link_name]
        if index < 0:
            pos, quat = p.getBasePositionAndOrientation(self.body_id, physicsClientId=self.client)
        else:
            state = p.getLinkState(self.body_id, index, computeForwardKinematics=True, physicsClientId=self.client)
            pos, quat = state[4], state[5]
        return pose_matrix(pos, quat)

    def T_world_camera(self) -> np.ndarray:
        """Pose of ``head_rgbd_sensor_link`` (optical frame: z forward, x right, y down)."""
        return self.T_world_link(CAMERA_LINK)

    # -- commands ----------------------------------------------------------------------

    def command(self, q: Mapping[str, float] | None = None) -> None:
        """Set position-control targets (coupled joints follow); physics moves them when stepped."""
        import pybullet as p

        if q:
            self.targets.update(self.coupled(q))
        squeezing = _SQUEEZING_JOINTS if self._grip_torque is not None else ()
        for name in self.movable:
            spec = JOINTS_BY_NAME[name]
            force = self._grip_torque if name in squeezing else spec.effort
            p.setJointMotorControl2(
                self.body_id,
                self.joint_index[name],
                p.POSITION_CONTROL,
                targetPosition=self.targets[name],
                force=force,
                maxVelocity=spec.velocity,
                positionGain=self.config.position_gain,
                velocityGain=1.0,
                physicsClientId=self.client,
            )

    def step(self, steps: int = 1) -> None:
        """Advance the physics, keeping each distal joint coupled to its proximal joint as it is now.

        On the real hand a linkage ties them; here the distal targets follow the measured
        proximal angles each step, so a finger blocked by an object keeps its pad upright.
        """
        import pybullet as p

        spec = JOINTS_BY_NAME["hand_l_distal_joint"]
        for _ in range(steps):
            for side in ("l", "r"):
                proximal = p.getJointState(
                    self.body_id, self.joint_index[f"hand_{side}_proximal_joint"], physicsClientId=self.client
                )[0]
                name = f"hand_{side}_distal_joint"
                self.targets[name] = float(np.clip(-proximal + DISTAL_OFFSET_RAD, spec.lower, spec.upper))
                p.setJointMotorControl2(
                    self.body_id,
                    self.joint_index[name],
                    p.POSITION_CONTROL,
                    targetPosition=self.targets[name],
                    force=spec.effort,
                    maxVelocity=spec.velocity * 4,
                    positionGain=self.config.position_gain,
                    velocityGain=1.0,
                    physicsClientId=self.client,
                )
            p.stepSimulation(physicsClientId=self.client)

    def point_head_at(self, target_world: Sequence[float]) -> None:
        """Turn the head (pan, tilt within limits) so the camera's optical axis passes through a point."""
        target = np.asarray(target_world, dtype=float)
        q = self.joint_positions()
        pan_spec, tilt_spec = JOINTS_BY_NAME["head_pan_joint"], JOINTS_BY_NAME["head_tilt_joint"]
        for _ in range(8):  # fixed-point iteration: the camera sits off the pan and tilt axes
            T = forward_kinematics(CAMERA_LINK, q)
            T_pan = forward_kinematics("head_pan_link", {**q, "head_pan_joint": 0.0})
            d_cam = np.linalg.inv(T_pan)[:3, :3] @ T[:3, 2]  # optical axis in the pan frame
            d_want = np.linalg.inv(T_pan) @ np.append(target, 1.0)
            d_want = d_want[:3] - (np.linalg.inv(T_pan) @ T[:, 3])[:3]
            pan_err = np.arctan2(d_want[1], d_want[0]) - np.arctan2(d_cam[1], d_cam[0])
            tilt_err = np.arctan2(d_want[2], np.hypot(*d_want[:2])) - np.arctan2(d_cam[2], np.hypot(*d_cam[:2]))
            q["head_pan_joint"] = float(np.clip(q["head_pan_joint"] + pan_err, pan_spec.lower, pan_spec.upper))
            q["head_tilt_joint"] = float(np.clip(q["head_tilt_joint"] + tilt_err, tilt_spec.lower, tilt_spec.upper))
        self.reset_joints({"head_pan_joint": q["head_pan_joint"], "head_tilt_joint": q["head_tilt_joint"]})

    def check_opening(self, opening_m: float) -> None:
        """Raise InputError unless the fingertips can be ``opening_m`` apart (0 .. 0.135 m)."""
        if not 0.0 <= opening_m <= MAX_OPENING_M:
            raise InputError(
                f"gripper opening {opening_m:.4f} m is outside 0 .. {MAX_OPENING_M} m (the HSR fingertips' range); "
                "ask for a grasp across a narrower part of the object"
            )

    def set_gripper_opening(self, opening_m: float) -> None:
        """Teleport the fingers to ``opening_m`` between the fingertips and hold them there.

        Raises:
            InputError: opening outside 0 .. 0.135 m.
        """
        self.check_opening(opening_m)
        self._grip_torque = None
        self.reset_joints({"hand_motor_joint": opening_to_motor(opening_m)})

    def open_gripper(self, opening_m: float) -> None:
        """Drive the fingers (physically, when stepped) to ``opening_m``."""
        self.check_opening(opening_m)
        self._grip_torque = None
        self.command({"hand_motor_joint": opening_to_motor(opening_m)})

    def close_gripper(self, torque_nm: float | None = None) -> None:
        """Drive the fingers closed with a bounded torque, so they squeeze what lies between them."""
        self._grip_torque = float(self.config.grip_torque_nm if torque_nm is None else torque_nm)
        self.command({"hand_motor_joint": opening_to_motor(self.config.closed_target_m)})

    def gripper_opening(self) -> float:
        """Current distance between the fingertips along the palm y axis (m)."""
        T_palm = self.T_world_link("hand_palm_link")
        left = self.T_world_link("hand_l_finger_tip_frame")[:, 3]
        right = self.T_world_link("hand_r_finger_tip_frame")[:, 3]
        return float((np.linalg.inv(T_palm) @ (right - left))[1])

    def finger_contacts(self, body_id: int) -> dict[str, bool]:
        """Whether each finger ("l", "r") touches ``body_id`` now (after the last step)."""
        import pybullet as p

        touching = {"l": False, "r": False}
        for c in p.getContactPoints(self.body_id, body_id, physicsClientId=self.client):
            for side, links in self.finger_links.items():
                if c[3] in links:
                    touching[side] = True
        return touching
