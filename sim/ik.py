"""Whole-body inverse kinematics of the HSR for a ``hand_palm_link`` target.

Like the HSR's own whole-body planner, the base (``odom_x``, ``odom_y``, ``odom_t``) and
the five arm joints are solved together: eight joints for a six-dimensional pose, so the
two spare degrees of freedom are spent on a preferred posture. The solver is bounded
nonlinear least squares (:func:`scipy.optimize.least_squares`, trust region reflective,
so joint limits hold exactly) over the forward kinematics of :mod:`sim.kinematics` with
its analytic Jacobian, restarted from several arm postures. A solution is then checked in
PyBullet for collisions of the whole robot with the given obstacles and with itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from sim.kinematics import (
    BASE_HEIGHT_M,
    BASE_RADIUS_M,
    JOINTS_BY_NAME,
    PALM_LINK,
    WHOLE_BODY_JOINTS,
    chain_to,
    forward_kinematics,
    joint_motion,
    joint_origin,
)

__all__ = [
    "IKResult", "solve_whole_body_ik", "palm_pose_jacobian", "palm_pose", "robot_collisions", "posture_distance",
    "current_whole_body",
]

POSITION_TOLERANCE_M = 0.002
ANGLE_TOLERANCE_RAD = 0.01
_ROTATION_WEIGHT = 0.15  # metres per unit of rotation-matrix difference (about 1 rad ~ 0.2 m)
_POSTURE_WEIGHT = 0.02
_BASE_PULL_WEIGHT = 0.05  # weak pull towards where the base is now: drive as little as needed
# Kept between the base cylinder and any obstacle's footprint. More than Bullet's contact
# breaking threshold (0.02 m): closer than that, the base and the table get a (zero-force)
# contact point, and that contact row in the robot's solver starves the finger motors of
# torque, so a grasp closes on the object with next to no force.
_BASE_CLEARANCE_M = 0.025
_BASE_PENALTY_WEIGHT = 10.0
_HOPELESS_AFTER = 4
_HOPELESS_M = 0.05
# Arm postures the solver starts from (arm_flex, arm_roll, wrist_flex, wrist_roll): reaching
# down, forwards and from above, as the HSR does for table-top grasps.
_ARM_SEEDS = (
    (-1.57, 0.0, -1.57, 0.0),
    (-2.0, 0.0, -1.1, 0.0),
    (-1.2, 0.0, -0.37, 0.0),
    (-2.2, 0.0, 0.63, 0.0),
    (-0.6, 0.0, -0.97, 0.0),
    (-1.57, 0.0, -1.57, 1.57),
    (-1.0, 1.57, -1.0, 0.0),
    (-1.57, -1.57, -0.5, 1.57),
)
# Links checked against the robot's own base and torso (the arm can fold onto them).
_SELF_CHECK_LINKS = (
    "arm_roll_link", "wrist_flex_link", "wrist_ft_sensor_mount_link", "wrist_roll_link", "hand_palm_link",
    "hand_l_proximal_link", "hand_l_distal_link", "hand_r_proximal_link", "hand_r_distal_link",
)
_SELF_CHECK_AGAINST = ("base_link", "torso_lift_link", "head_tilt_link")


@dataclass
class IKResult:
    """Outcome of one whole-body IK request.

    Attributes:
        success: a collision-free solution within tolerance was found.
        reason: "ok", "unreachable" (no solution within tolerance and limits) or "in_collision"
            (solutions exist but every one collides).
        q: the solution (base + arm joints); the best one found even when not successful.
        position_error_m, angle_error_rad: remaining error of ``q``.
        detail: human-readable explanation (what collided, how far off).
        restarts: how many starting postures were tried.
    """

    success: bool
    reason: str
    q: dict[str, float] = field(default_factory=dict)
    position_error_m: float = float("inf")
    angle_error_rad: float = float("inf")
    detail: str = ""
    restarts: int = 0


_PALM_CHAIN = chain_to(PALM_LINK)
_N = len(WHOLE_BODY_JOINTS)
_LOWER = np.array([JOINTS_BY_NAME[n].lower for n in WHOLE_BODY_JOINTS])
_UPPER = np.array([JOINTS_BY_NAME[n].upper for n in WHOLE_BODY_JOINTS])


def palm_pose_jacobian(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Palm pose and its derivatives for a whole-body joint vector (order ``WHOLE_BODY_JOINTS``).

    Returns:
        T_world_palm (4x4), dp (3 x 8: d position / d q) and dR (3 x 3 x 8: d rotation / d q).
    """
    q = dict(zip(WHOLE_BODY_JOINTS, x))
    T = np.eye(4)
    axes, origins, kinds = [], [], []
    for joint in _PALM_CHAIN:
        T = T @ joint_origin(joint)  # the joint frame, before its own motion
        if joint.kind != "fixed":
            axes.append(T[:3, :3] @ np.asarray(joint.axis, dtype=float))
            origins.append(T[:3, 3].copy())
            kinds.append(joint.kind)
            T = T @ joint_motion(joint, q[joint.name])
    p, R = T[:3, 3], T[:3, :3]
    dp = np.zeros((3, _N))
    dR = np.zeros((3, 3, _N))
    for i, (a, o, kind) in enumerate(zip(axes, origins, kinds)):
        if kind == "prismatic":
            dp[:, i] = a
        else:
            dp[:, i] = np.cross(a, p - o)
            K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            dR[:, :, i] = K @ R
    return T, dp, dR


def _pose_error(T: np.ndarray, T_target: np.ndarray) -> tuple[float, float]:
    dpos = float(np.linalg.norm(T[:3, 3] - T_target[:3, 3]))
    cos = (np.trace(T_target[:3, :3].T @ T[:3, :3]) - 1.0) / 2.0
    return dpos, float(np.arccos(np.clip(cos, -1.0, 1.0)))


def _footprints(client: int, obstacles: Sequence[int]) -> list[tuple[float, float, float, float]]:
    """x-y boxes of the obstacles that reach below the top of the base (the base must stay out)."""
    import pybullet as p

    boxes = []
    for body in obstacles:
        lo, hi = p.getAABB(body, physicsClientId=client)
        if lo[2] < BASE_HEIGHT_M:
            boxes.append((lo[0], hi[0], lo[1], hi[1]))
    return boxes


def _base_penetration(x: float, y: float, boxes) -> np.ndarray:
    """Per box: how far the base circle (plus clearance) reaches into it (0 when clear)."""
    out = np.zeros(len(boxes))
    r = BASE_RADIUS_M + _BASE_CLEARANCE_M
    for k, (x0, x1, y0, y1) in enumerate(boxes):
        dx = max(x0 - x, 0.0, x - x1)
        dy = max(y0 - y, 0.0, y - y1)
        if dx > 0 or dy > 0:
            out[k] = max(0.0, r - np.hypot(dx, dy))
        else:  # centre inside: distance to leave through the nearest side
            out[k] = r + min(x - x0, x1 - x, y - y0, y1 - y)
    return out


def _solve(x0, T_target, x_pref, boxes, posture_weight, base_xy, max_nfev=100):
    """Bounded least squares from ``x0``; ``posture_weight`` 0 drops the posture and base pulls (polish)."""
    from scipy.optimize import least_squares

    p_t, R_t = T_target[:3, 3], T_target[:3, :3]
    arm = slice(3, _N)

    def residual(x):
        T, _, _ = palm_pose_jacobian(x)
        parts = [T[:3, 3] - p_t, _ROTATION_WEIGHT * (T[:3, :3] - R_t).ravel()]
        parts.append(posture_weight * (x[arm] - x_pref[arm]))
        parts.append(posture_weight / _POSTURE_WEIGHT * _BASE_PULL_WEIGHT * (x[:2] - base_xy))
        parts.append(_BASE_PENALTY_WEIGHT * _base_penetration(x[0], x[1], boxes))
        return np.concatenate(parts)

    def jacobian(x):
        _, dp, dR = palm_pose_jacobian(x)
        rows = [dp, _ROTATION_WEIGHT * dR.reshape(9, _N)]
        posture = np.zeros((_N - 3, _N))
        posture[:, arm] = posture_weight * np.eye(_N - 3)
        rows.append(posture)
        pull = np.zeros((2, _N))
        pull[:, :2] = posture_weight / _POSTURE_WEIGHT * _BASE_PULL_WEIGHT * np.eye(2)
        rows.append(pull)
        pen = np.zeros((len(boxes), _N))
        h = 1e-6
        for axis in (0, 1):  # the penalty is piecewise smooth: finite differences are enough
            xp = x.copy()
            xp[axis] += h
            pen[:, axis] = _BASE_PENALTY_WEIGHT * (_base_penetration(xp[0], xp[1], boxes) - _base_penetration(x[0], x[1], boxes)) / h
        rows.append(pen)
        return np.vstack(rows)

    x0 = np.clip(x0, _LOWER + 1e-9, _UPPER - 1e-9)
    sol = least_squares(residual, x0, jac=jacobian, bounds=(_LOWER, _UPPER), method="trf", xtol=1e-10, ftol=1e-10, max_nfev=max_nfev)
    return sol.x


def _seed(arm_seed, T_target, yaw: float | None = None) -> np.ndarray:
    """A start vector: the arm in a seed posture, the base placed so the palm lands on the target.

    The heading is ``yaw`` when given, else the one that best aligns the seed's palm with the target.
    """
    flex, roll, wflex, wroll = arm_seed
    lift = 0.3
    x = np.array([0.0, 0.0, 0.0, lift, flex, roll, wflex, wroll])
    T_base_palm, _, _ = palm_pose_jacobian(x)
    M = T_base_palm[:3, :3] @ T_target[:3, :3].T
    if yaw is None:
        yaw = float(np.arctan2(M[0, 1] - M[1, 0], M[0, 0] + M[1, 1]))  # best heading about world z
    c, s = np.cos(yaw), np.sin(yaw)
    palm_xy = np.array([[c, -s], [s, c]]) @ T_base_palm[:2, 3]
    x[0:2] = T_target[:2, 3] - palm_xy
    x[2] = yaw
    x[3] = np.clip(lift + T_target[2, 3] - T_base_palm[2, 3], _LOWER[3], _UPPER[3])
    # The wrist roll that best matches the target orientation from this heading.
    rolls = np.linspace(_LOWER[7], _UPPER[7], 24)
    errors = []
    for roll in rolls:
        x[7] = roll
        errors.append(_pose_error(palm_pose_jacobian(x)[0], T_target)[1])
    x[7] = rolls[int(np.argmin(errors))]
    return x


def posture_distance(T_world_palm: np.ndarray, base_xy=(0.0, 0.0)) -> float:
    """How far (rad) a palm orientation is from the nearest seed posture with the base facing it.

    Lets a caller pick, of two symmetric grasps, the one the arm reaches without winding
    the wrist to its limits.
    """
    T = np.asarray(T_world_palm, dtype=float)
    towards = T[:2, 3] - np.asarray(base_xy, dtype=float)
    facing = float(np.arctan2(towards[1], towards[0]))
    best = np.inf
    for seed in _ARM_SEEDS:
        x = np.array([0.0, 0.0, facing, 0.3, *seed])
        x[7] = 0.0
        best = min(best, _pose_error(palm_pose_jacobian(x)[0], T)[1])
    return float(best)


def robot_collisions(
    robot, q: Mapping[str, float], obstacles: Sequence[int] = (), clearance_m: float = 0.0
) -> list[str]:
    """What the robot would touch at configuration ``q`` (other joints as they are now).

    The robot is put at ``q`` only for the check and restored afterwards, so a running
    simulation is not disturbed.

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
            for c in p.getClosestPoints(body, obstacle, clearance_m, physicsClientId=client):
                if c[8] < clearance_m:
                    found.append(f"{names.get(c[3], c[3])} with body {obstacle}")
        for a in _SELF_CHECK_LINKS:
            for b in _SELF_CHECK_AGAINST:
                pts = p.getClosestPoints(body, body, 0.0, robot.link_index[a], robot.link_index[b], physicsClientId=client)
                if any(c[8] < 0.0 for c in pts):
                    found.append(f"{a} with {b}")
    finally:
        for name, (pos, vel) in saved.items():
            p.resetJointState(body, robot.joint_index[name], pos, vel, physicsClientId=client)
    return sorted(set(found))


def solve_whole_body_ik(
    robot,
    T_world_palm_target: np.ndarray,
    obstacles: Sequence[int] = (),
    *,
    extra_joints: Mapping[str, float] | None = None,
    clearance_m: float = 0.0,
    position_tolerance_m: float = POSITION_TOLERANCE_M,
    angle_tolerance_rad: float = ANGLE_TOLERANCE_RAD,
    max_restarts: int = 2 * len(_ARM_SEEDS),
) -> IKResult:
    """Base and arm joints that put ``hand_palm_link`` at a target pose, clear of obstacles.

    Args:
        robot: the :class:`sim.hsr.HSR` (its world is used for collision checks).
        T_world_palm_target: 4x4 target pose of hand_palm_link in the world.
        obstacles: body ids the robot must not touch (table, other objects).
        extra_joints: joints set for the collision check only (e.g. the gripper opening).
        clearance_m: minimum distance to obstacles.
        position_tolerance_m, angle_tolerance_rad: accepted remaining error.
        max_restarts: number of starting postures tried.

    Returns:
        An :class:`IKResult`; failures carry reason "unreachable" or "in_collision" and a detail line.
    """
    T_target = np.asarray(T_world_palm_target, dtype=float)
    boxes = _footprints(robot.client, obstacles)
    base_now = current_whole_body(robot)
    base_xy = np.array([base_now["odom_x"], base_now["odom_y"]])
    towards = T_target[:2, 3] - base_xy
    facing = float(np.arctan2(towards[1], towards[0]))  # heading straight at the target
    seeds = [_seed(s, T_target) for s in _ARM_SEEDS] + [_seed(s, T_target, facing) for s in _ARM_SEEDS]

    def start_cost(x):
        dpos, dang = _pose_error(palm_pose_jacobian(x)[0], T_target)
        travel = float(np.linalg.norm(x[:2] - base_xy))
        return dang + travel + 2.0 * float(_base_penetration(x[0], x[1], boxes).sum())

    seeds.sort(key=start_cost)
    best: IKResult | None = None
    collided: IKResult | None = None
    tried = 0
    for x0 in seeds[:max_restarts]:
        tried += 1
        x = _solve(x0, T_target, x0, boxes, _POSTURE_WEIGHT, base_xy)
        x = _solve(x, T_target, x, boxes, 0.0, base_xy)  # polish: drop the posture pull, keep the limits
        dpos, dang = _pose_error(palm_pose_jacobian(x)[0], T_target)
        q = dict(zip(WHOLE_BODY_JOINTS, (float(v) for v in x)))
        within = dpos <= position_tolerance_m and dang <= angle_tolerance_rad
        if not within:
            if best is None or dpos + 0.2 * dang < best.position_error_m + 0.2 * best.angle_error_rad:
                best = IKResult(False, "unreachable", q, dpos, dang)
            if collided is None and tried >= _HOPELESS_AFTER and best.position_error_m > _HOPELESS_M:
                break  # far out of reach from every posture so far: more restarts will not help
            continue
        hits = robot_collisions(robot, {**q, **(extra_joints or {})}, obstacles, clearance_m)
        if not hits:
            return IKResult(True, "ok", q, dpos, dang, "", tried)
        if collided is None:
            collided = IKResult(False, "in_collision", q, dpos, dang, "collides: " + "; ".join(hits), tried)
    if collided is not None:
        collided.restarts = tried
        return collided
    best = best or IKResult(False, "unreachable")
    best.restarts = tried
    best.detail = (
        f"no joint configuration within limits reaches the palm pose at {np.round(T_target[:3, 3], 3).tolist()} "
        f"(closest: {best.position_error_m * 1000:.1f} mm, {np.degrees(best.angle_error_rad):.1f} deg off)"
    )
    return best


def current_whole_body(robot) -> dict[str, float]:
    """The robot's current base and arm joint positions."""
    q = robot.joint_positions()
    return {n: q[n] for n in WHOLE_BODY_JOINTS}


def palm_pose(q: Mapping[str, float]) -> np.ndarray:
    """T_world_palm for whole-body joint positions (the model's forward kinematics)."""
    return forward_kinematics(PALM_LINK, dict(q))
