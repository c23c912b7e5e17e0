"""The articulated hand (with forearm) as a PyBullet body, posed kinematically by the demonstrator.

The model itself (dimensions, joints, keypoints, URDF text and forward kinematics) is
:mod:`demograsp.hand`, shared with the teacher that fits it. Here it is loaded into a
PyBullet world so it can be rendered and checked for contacts; its link frames are the
URDF's, so PyBullet's forward kinematics and :func:`demograsp.hand.forward_kinematics`
agree (a test checks it).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from demograsp.geometry import pose_matrix, quaternion_xyzw
from demograsp.hand import ADULT_HAND, SKIN_RGBA, HandGeometry, hand_urdf, keypoint_links

__all__ = ["HandBody"]


class HandBody:
    """A hand body loaded with a fixed base, posed kinematically (no motors, no gravity).

    Use :meth:`load`; then :meth:`set_pose` moves the whole hand+forearm and
    :meth:`reset_joints` sets joint angles instantly.
    """

    def __init__(self, client: int, body_id: int, geometry: HandGeometry):
        import pybullet as p

        self.client = client
        self.body_id = body_id
        self.geometry = geometry
        self._joint_index: dict[str, int] = {}
        self._link_index: dict[str, int] = {"palm": -1}
        self._limits: dict[str, tuple[float, float]] = {}
        for j in range(p.getNumJoints(body_id, physicsClientId=client)):
            info = p.getJointInfo(body_id, j, physicsClientId=client)
            name, kind, link = info[1].decode(), info[2], info[12].decode()
            self._link_index[link] = j
            if kind == p.JOINT_REVOLUTE:
                self._joint_index[name] = j
                self._limits[name] = (float(info[8]), float(info[9]))
        self._keypoint_link_ids = [self._link_index[name] for name in keypoint_links()]

    @classmethod
    def load(
        cls,
        client: int,
        geometry: HandGeometry = ADULT_HAND,
        T_world_hand: np.ndarray | None = None,
        rgba=SKIN_RGBA,
        forearm_rgba=None,
    ) -> HandBody:
        """Generate the URDF, load it with a fixed base and return the hand.

        ``rgba`` is the skin colour; ``forearm_rgba`` a sleeve's (None: bare skin).
        """
        import pybullet as p

        with tempfile.TemporaryDirectory(prefix="demograsp_hand_") as tmp:
            path = Path(tmp) / "hand.urdf"
            path.write_text(hand_urdf(geometry, rgba, forearm_rgba))
            body = p.loadURDF(str(path), useFixedBase=True, physicsClientId=client)
        hand = cls(client, body, geometry)
        hand.set_pose(np.eye(4) if T_world_hand is None else T_world_hand)
        return hand

    @property
    def joint_names(self) -> list[str]:
        """Revolute joints in body order."""
        return list(self._joint_index)

    @property
    def joint_limits(self) -> dict[str, tuple[float, float]]:
        return dict(self._limits)

    def link_index(self, name: str) -> int:
        """PyBullet link index of a link name (palm = -1)."""
        return self._link_index[name]

    def finger_links(self, finger: str) -> list[int]:
        """Link indices of a finger's three segments, proximal first."""
        return [self._link_index[f"{finger}_{seg}"] for seg in ("proximal", "middle", "distal")]

    def set_pose(self, T_world_hand: np.ndarray) -> None:
        """Place the hand frame (wrist) at ``T_world_hand``."""
        import pybullet as p

        T = np.asarray(T_world_hand, dtype=float)
        quat = quaternion_xyzw(T)
        p.resetBasePositionAndOrientation(self.body_id, T[:3, 3].tolist(), quat.tolist(), physicsClientId=self.client)

    def T_world_hand(self) -> np.ndarray:
        import pybullet as p

        pos, quat = p.getBasePositionAndOrientation(self.body_id, physicsClientId=self.client)
        return pose_matrix(pos, quat)

    def reset_joints(self, q: dict[str, float]) -> None:
        """Set joint angles (radians), clipped to the joint limits; unnamed joints keep theirs."""
        import pybullet as p

        for name, value in q.items():
            lower, upper = self._limits[name]
            p.resetJointState(
                self.body_id, self._joint_index[name], float(np.clip(value, lower, upper)), physicsClientId=self.client
            )

    def joint_positions(self) -> dict[str, float]:
        import pybullet as p

        return {
            name: float(p.getJointState(self.body_id, j, physicsClientId=self.client)[0])
            for name, j in self._joint_index.items()
        }

    def T_world_link(self, name: str) -> np.ndarray:
        """World pose of a link frame (forward kinematics)."""
        import pybullet as p

        index = self._link_index[name]
        if index < 0:
            return self.T_world_hand()
        state = p.getLinkState(self.body_id, index, computeForwardKinematics=True, physicsClientId=self.client)
        return pose_matrix(state[4], state[5])

    def keypoints_world(self) -> np.ndarray:
        """The 21 keypoints (KEYPOINT_NAMES order) in the world frame, shape (21, 3)."""
        import pybullet as p

        points = np.empty((len(self._keypoint_link_ids), 3))
        for k, index in enumerate(self._keypoint_link_ids):
            if index < 0:
                points[k] = p.getBasePositionAndOrientation(self.body_id, physicsClientId=self.client)[0]
            else:
                points[k] = p.getLinkState(
                    self.body_id, index, computeForwardKinematics=True, physicsClientId=self.client
                )[4]
        return points
