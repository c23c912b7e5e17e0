"""The HSR's whole-body IK in the simulated world: the pure solver plus PyBullet collision checks.

:func:`demograsp.hsr.ik.whole_body_ik` solves the joints from the robot's own kinematic
model; this module gives it the world's obstacle footprints and checks every solution in
PyBullet for collisions of the whole robot with the obstacles and with itself.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from demograsp.hsr.ik import IKConfig, IKResult, whole_body_ik
from demograsp.hsr.kinematics import BASE_HEIGHT_M, WHOLE_BODY_JOINTS

__all__ = ["solve_whole_body_ik", "robot_collisions", "current_whole_body", "obstacle_footprints"]

# Links checked against the robot's own base and torso (the arm can fold onto them).
_SELF_CHECK_LINKS = (
    "arm_roll_link",
    "wrist_flex_link",
    "wrist_ft_sensor_mount_link",
    "wrist_roll_link",
    "hand_palm_link",
    "hand_l_proximal_link",
    "hand_l_distal_link",
    "hand_r_proximal_link",
    "hand_r_distal_link",
)
_SELF_CHECK_AGAINST = ("base_link", "torso_lift_link", "head_tilt_link")


def obstacle_footprints(client: int, obstacles: Sequence[int]) -> list[tuple[float, float, float, float]]:
    """x-y boxes of the obstacles that reach below the top of the base (the base must stay out)."""
    import pybullet as p

    boxes = []
    for body in obstacles:
        lo, hi = p.getAABB(body, physicsClientId=client)
        if lo[2] < BASE_HEIGHT_M:
            boxes.append((lo[0], hi[0], lo[1], hi[1]))
    return boxes


def robot_collisions(
    robot,
    q: Mapping[str, float],
    obstacles: Sequence[int] = (),
    clearance_m: float = 0.0,
    touch_ok: Mapping[int, tuple[tuple[str, ...], float]] | None = None,
) -> list[str]:
    """What the robot would touch at configuration ``q`` (other joints as they are now).

    The robot is put at ``q`` only for the check and restored afterwards, so a running
    simulation is not disturbed. ``touch_ok`` maps an obstacle to links that may touch it
    and how deep (m): e.g. the fingertip pads closing along the table top.

    Returns:
        One line per collision ("arm_flex_link with body 2", "hand_palm_link with base_link"), empty if clear.
    """
    import pybullet as p

    client, body = robot.client, robot.body_id
    q = robot.coupled(q)
    saved = {n: p.getJointState(body, robot.joint_index[n], physicsClientId=client)[:2] for n in q}
    for name, value in q.items():
        p.resetJointState(body, robot.joint_index[name], float(value), physicsClientId=client)
    names = {i: n for n, i in robot.link_index.items()}
    found = []
    try:
        for obstacle in obstacles:
            links, depth = (touch_ok or {}).get(obstacle, ((), 0.0))
            allowed = {robot.link_index[name] for name in links}
            for c in p.getClosestPoints(body, obstacle, clearance_m, physicsClientId=client):
                if c[8] < clearance_m and not (c[3] in allowed and c[8] >= -depth):
                    found.append(f"{names.get(c[3], c[3])} with body {obstacle}")
        for a in _SELF_CHECK_LINKS:
            for b in _SELF_CHECK_AGAINST:
                pts = p.getClosestPoints(
                    body, body, 0.0, robot.link_index[a], robot.link_index[b], physicsClientId=client
                )
                if any(c[8] < 0.0 for c in pts):
                    found.append(f"{a} with {b}")
    finally:
        for name, (pos, vel) in saved.items():
            p.resetJointState(body, robot.joint_index[name], pos, vel, physicsClientId=client)
    return sorted(set(found))


def current_whole_body(robot) -> dict[str, float]:
    """The robot's current base and arm joint positions."""
    q = robot.joint_positions()
    return {n: q[n] for n in WHOLE_BODY_JOINTS}


def solve_whole_body_ik(
    robot,
    T_world_palm_target: np.ndarray,
    obstacles: Sequence[int] = (),
    *,
    extra_joints: Mapping[str, float] | None = None,
    clearance_m: float = 0.0,
    config: IKConfig = IKConfig(),
    touch_ok: Mapping[int, tuple[tuple[str, ...], float]] | None = None,
    also: Callable[[dict[str, float]], list[str]] | None = None,
) -> IKResult:
    """Base and arm joints that put ``hand_palm_link`` at a target pose, clear of obstacles in the world.

    Args:
        robot: the :class:`sim.robot.hsr.HSR` (its world is used for collision checks).
        T_world_palm_target: 4x4 target pose of hand_palm_link in the world.
        obstacles: body ids the robot must not touch (table, other objects).
        extra_joints: joints set for the collision check only (e.g. the gripper opening).
        clearance_m: minimum distance to obstacles.
        config: the solver's tolerances and weights.
        touch_ok: links allowed to touch an obstacle, and how deep (see :func:`robot_collisions`).
        also: a further check of a collision-free solution (``q -> ["what is wrong", ...]``, e.g. its
            pre-grasp posture); a solution it refuses is refused like a colliding one.
    """
    base = current_whole_body(robot)

    def collisions(q: dict[str, float]) -> list[str]:
        hits = robot_collisions(robot, {**q, **(extra_joints or {})}, obstacles, clearance_m, touch_ok)
        return hits or (also(q) if also is not None else [])

    return whole_body_ik(
        T_world_palm_target,
        base_xy=(base["odom_x"], base["odom_y"]),
        footprints=obstacle_footprints(robot.client, obstacles),
        collisions=collisions,
        config=config,
    )
