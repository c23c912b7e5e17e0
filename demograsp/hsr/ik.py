"""Whole-body inverse kinematics of the HSR for a ``hand_palm_link`` target (pure model).

Like the HSR's own whole-body planner, the base (``odom_x``, ``odom_y``, ``odom_t``) and
the five arm joints are solved together: eight joints for a six-dimensional pose, so the
two spare degrees of freedom are spent on a preferred posture. Two solvers (``IKConfig.method``):

- ``least_squares`` (the robot's planner in the simulator): bounded nonlinear least squares
  (:func:`scipy.optimize.least_squares`, trust region reflective, so joint limits hold
  exactly) over the forward kinematics of :mod:`demograsp.hsr.kinematics` with its analytic
  Jacobian, restarted from several arm postures.
- ``closed_form`` (the grasper's reachability ranking): the HSR's chain solves exactly. Its
  rotations are base yaw (z), arm flex (y), arm roll (z), wrist flex (y), wrist roll (z) and
  its translations base x, base y and arm lift (world x, y, z), so for every base heading and
  arm flex (the two spare degrees of freedom, sampled on a grid) the palm's orientation fixes
  roll, wrist flex and wrist roll as z-y-z Euler angles (two branches) and its position then
  fixes base x, y and lift linearly. Every sample within the joint limits and with the base
  clear of the footprints is an exact solution; the cheapest few (travel, distance from the
  seed postures), spread apart, go to the collision callback. A few milliseconds per target,
  where the least squares takes tens to hundreds.

Obstacles enter twice: as x-y footprint boxes the base must keep out of (a smooth penalty
inside the solve), and through a ``collisions(q)`` callback that says what the whole robot
would touch at a solution. The simulator answers it with PyBullet (``sim.robot.collisions``);
the grasper with its own scene model. No simulator is imported here.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import Field

from demograsp.config import Section
from demograsp.geometry import pose_error, skew
from demograsp.hsr.kinematics import (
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
    "IKConfig",
    "IKResult",
    "Footprint",
    "base_penetration",
    "base_path_blocked",
    "whole_body_ik",
    "closed_form_solutions",
    "palm_pose_jacobian",
    "palm_pose",
    "posture_distance",
    "ARM_SEEDS",
]

# x-y box (xmin, xmax, ymin, ymax) the base circle must stay out of, in the world frame.
Footprint = tuple[float, float, float, float]

# Arm postures the solver starts from (arm_flex, arm_roll, wrist_flex, wrist_roll): reaching
# down, forwards and from above, as the HSR does for table-top grasps.
ARM_SEEDS = (
    (-1.57, 0.0, -1.57, 0.0),
    (-2.0, 0.0, -1.1, 0.0),
    (-1.2, 0.0, -0.37, 0.0),
    (-2.2, 0.0, 0.63, 0.0),
    (-0.6, 0.0, -0.97, 0.0),
    (-1.57, 0.0, -1.57, 1.57),
    (-1.0, 1.57, -1.0, 0.0),
    (-1.57, -1.57, -0.5, 1.57),
)


class IKConfig(Section):
    """Tuning of the whole-body IK (a section of each process's typed config).

    Attributes:
        position_tolerance_m, angle_tolerance_rad: accepted remaining error of a solution.
        rotation_weight: metres per unit of rotation-matrix difference (about 1 rad ~ 0.2 m).
        posture_weight: pull of the arm towards its start posture (spends the spare DoF).
        base_pull_weight: weak pull towards where the base is now: drive as little as needed.
        base_clearance_m: kept between the base cylinder and any obstacle footprint. More
            than Bullet's contact breaking threshold (0.02 m): closer than that the base and
            the table get a zero-force contact whose solver row starves the finger motors.
        base_penalty_weight: weight of the footprint penetration penalty.
        hopeless_after, hopeless_m: stop restarting after this many tries when every
            solution so far missed by more than this.
        max_restarts: starting postures tried (each seed with and without facing the target).
        max_evaluations: residual evaluations per least-squares solve.
        method: ``least_squares`` or ``closed_form`` (see the module's docstring).
        closed_form_fallback: when the least squares finds no solution, the closed form is
            asked too (its samples cover postures no seed leads to).
        yaw_step_deg, flex_step_rad: the closed form's grid over base heading and arm flex.
        distinct_rad: closed-form solutions handed to ``collisions`` differ from each other
            by at least this much in some joint (heading, flex, roll or a wrist joint);
            ``max_restarts`` of them at most.
    """

    position_tolerance_m: float = 0.002
    angle_tolerance_rad: float = 0.01
    rotation_weight: float = 0.15
    posture_weight: float = 0.02
    base_pull_weight: float = 0.05
    base_clearance_m: float = 0.025
    base_penalty_weight: float = 10.0
    hopeless_after: int = 4
    hopeless_m: float = 0.05
    max_restarts: int = 2 * len(ARM_SEEDS)
    max_evaluations: int = 100
    method: Literal["least_squares", "closed_form"] = "least_squares"
    closed_form_fallback: bool = True
    yaw_step_deg: float = Field(10.0, gt=0, le=90)
    flex_step_rad: float = Field(0.1, gt=0, le=1)
    distinct_rad: float = Field(0.3, ge=0)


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
        path_clear: whether the base reaches its pose by a straight drive from ``base_xy``
            clear of every footprint (False: only by going round an obstacle, e.g. to the far
            side of the table; see ``prefer_clear_path`` of :func:`whole_body_ik`).
    """

    success: bool
    reason: str
    q: dict[str, float] = field(default_factory=dict)
    position_error_m: float = float("inf")
    angle_error_rad: float = float("inf")
    detail: str = ""
    restarts: int = 0
    path_clear: bool = True


_PALM_CHAIN = chain_to(PALM_LINK)
_N = len(WHOLE_BODY_JOINTS)
_LOWER = np.array([JOINTS_BY_NAME[n].lower for n in WHOLE_BODY_JOINTS])
_UPPER = np.array([JOINTS_BY_NAME[n].upper for n in WHOLE_BODY_JOINTS])


# The palm chain, unpacked once: per moving joint, the fixed transform before it (its own
# origin with those of the fixed joints before it folded in), its kind, axis, [axis]x and
# [axis]x^2, and its index in ``WHOLE_BODY_JOINTS``; then the fixed transform after the last.
def _unpack_chain():
    moving, pending = [], np.eye(4)
    for joint in _PALM_CHAIN:
        pending = pending @ joint_origin(joint)
        if joint.kind == "fixed":
            continue
        axis = np.asarray(joint.axis, dtype=float)
        K = skew(axis) if joint.kind == "revolute" else None
        moving.append((pending, joint.kind, axis, K, None if K is None else K @ K, WHOLE_BODY_JOINTS.index(joint.name)))
        pending = np.eye(4)
    return moving, pending


_CHAIN, _CHAIN_END = _unpack_chain()
_I3 = np.eye(3)


def _walk(x: np.ndarray, keep: bool):
    """Forward kinematics along the palm chain; with ``keep`` the world axis and origin of each moving joint.

    (Hot: the IK calls it tens of thousands of times per frame, so each joint's motion is
    applied to the running transform in place instead of as a 4x4 product.)
    """
    T = np.eye(4)
    frames = []
    for origin, kind, axis, K, K2, index in _CHAIN:
        T = T @ origin  # the joint frame, before its own motion
        R = T[:3, :3]
        if keep:
            frames.append((R @ axis, T[:3, 3].copy(), kind))
        value = float(x[index])
        if kind == "prismatic":
            T[:3, 3] += R @ (axis * value)
        else:  # Rodrigues, with the axis' cross-product matrices computed once
            T[:3, :3] = R @ (_I3 + np.sin(value) * K + (1.0 - np.cos(value)) * K2)
    return T @ _CHAIN_END, frames


def _palm_pose_x(x: np.ndarray) -> np.ndarray:
    """T_world_palm (4x4) for a whole-body joint vector (order ``WHOLE_BODY_JOINTS``)."""
    return _walk(x, keep=False)[0]


def palm_pose_jacobian(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Palm pose and its derivatives for a whole-body joint vector (order ``WHOLE_BODY_JOINTS``).

    Returns:
        T_world_palm (4x4), dp (3 x 8: d position / d q) and dR (3 x 3 x 8: d rotation / d q).
    """
    T, frames = _walk(x, keep=True)
    p, R = T[:3, 3], T[:3, :3]
    dp = np.zeros((3, _N))
    dR = np.zeros((3, 3, _N))
    for i, (a, o, kind) in enumerate(frames):
        if kind == "prismatic":
            dp[:, i] = a
        else:
            r = p - o  # a x r, written out (np.cross is slow on 3-vectors)
            dp[:, i] = (a[1] * r[2] - a[2] * r[1], a[2] * r[0] - a[0] * r[2], a[0] * r[1] - a[1] * r[0])
            dR[:, :, i] = skew(a) @ R
    return T, dp, dR


def base_penetration(x: float, y: float, boxes: Sequence[Footprint], clearance_m: float) -> np.ndarray:
    """Per box: how far the base circle (plus clearance) reaches into it (0 when clear).

    Scalar arithmetic: the least squares calls it on every residual; :func:`_base_penetrations`
    is the same for many positions at once.
    """
    out = np.zeros(len(boxes))
    r = BASE_RADIUS_M + clearance_m
    for k, (x0, x1, y0, y1) in enumerate(boxes):
        dx = max(x0 - x, 0.0, x - x1)
        dy = max(y0 - y, 0.0, y - y1)
        if dx > 0 or dy > 0:
            out[k] = max(0.0, r - np.hypot(dx, dy))
        else:  # centre inside: distance to leave through the nearest side
            out[k] = r + min(x - x0, x1 - x, y - y0, y1 - y)
    return out


def _base_penetrations(xy: np.ndarray, boxes: Sequence[Footprint], clearance_m: float) -> np.ndarray:
    """(P, len(boxes)): :func:`base_penetration` of each base position of ``xy`` (P, 2)."""
    out = np.zeros((len(xy), len(boxes)))
    r = BASE_RADIUS_M + clearance_m
    x, y = xy[:, 0], xy[:, 1]
    for k, (x0, x1, y0, y1) in enumerate(boxes):
        dx = np.maximum(np.maximum(x0 - x, 0.0), x - x1)
        dy = np.maximum(np.maximum(y0 - y, 0.0), y - y1)
        outside = (dx > 0) | (dy > 0)
        # centre inside: the distance to leave through the nearest side
        inside = r + np.minimum(np.minimum(x - x0, x1 - x), np.minimum(y - y0, y1 - y))
        out[:, k] = np.where(outside, np.maximum(0.0, r - np.hypot(dx, dy)), inside)
    return out


def base_path_blocked(
    start_xy, goal_xy, boxes: Sequence[Footprint], clearance_m: float, step_m: float = 0.02, slack_m: float = 0.005
) -> bool:
    """Whether driving the base in a straight line from ``start_xy`` to ``goal_xy`` runs through a footprint.

    Penetration at the two ends themselves (within ``slack_m`` of the deeper of them) is not
    counted: the solve's penalty is smooth and leaves a trace.
    """
    if not boxes:
        return False
    start, goal = np.asarray(start_xy, dtype=float)[:2], np.asarray(goal_xy, dtype=float)[:2]
    ends = _base_penetrations(np.stack([start, goal]), boxes, clearance_m).max()
    steps = int(np.ceil(np.linalg.norm(goal - start) / step_m))
    if steps < 2:
        return False
    path = start + (goal - start) * (np.arange(1, steps) / steps)[:, None]
    return bool((_base_penetrations(path, boxes, clearance_m).max(axis=1) > ends + slack_m).any())


def _solve(x0, T_target, x_pref, boxes, posture_weight, base_xy, config: IKConfig):
    """Bounded least squares from ``x0``; ``posture_weight`` 0 drops the posture and base pulls (polish)."""
    from scipy.optimize import least_squares

    p_t, R_t = T_target[:3, 3], T_target[:3, :3]
    arm = slice(3, _N)
    c = config
    pull = posture_weight / c.posture_weight * c.base_pull_weight

    def penetration(x):
        return c.base_penalty_weight * base_penetration(x[0], x[1], boxes, c.base_clearance_m)

    def residual(x):
        T = _palm_pose_x(x)
        parts = [T[:3, 3] - p_t, c.rotation_weight * (T[:3, :3] - R_t).ravel()]
        parts.append(posture_weight * (x[arm] - x_pref[arm]))
        parts.append(pull * (x[:2] - base_xy))
        parts.append(penetration(x))
        return np.concatenate(parts)

    def jacobian(x):
        _, dp, dR = palm_pose_jacobian(x)
        rows = [dp, c.rotation_weight * dR.reshape(9, _N)]
        posture = np.zeros((_N - 3, _N))
        posture[:, arm] = posture_weight * np.eye(_N - 3)
        rows.append(posture)
        pulls = np.zeros((2, _N))
        pulls[:, :2] = pull * np.eye(2)
        rows.append(pulls)
        pen = np.zeros((len(boxes), _N))
        h = 1e-6
        for axis in (0, 1):  # the penalty is piecewise smooth: finite differences are enough
            xp = x.copy()
            xp[axis] += h
            pen[:, axis] = (penetration(xp) - penetration(x)) / h
        rows.append(pen)
        return np.vstack(rows)

    x0 = np.clip(x0, _LOWER + 1e-9, _UPPER - 1e-9)
    sol = least_squares(
        residual,
        x0,
        jac=jacobian,
        bounds=(_LOWER, _UPPER),
        method="trf",
        xtol=1e-10,
        ftol=1e-10,
        max_nfev=c.max_evaluations,
    )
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
    # The wrist roll (of 24 across its range) that best matches the target orientation from
    # this heading. The palm is A @ Rz(roll) @ B, so every roll's rotation error comes from one
    # trace: the angle falls as trace(R_target^T R) = trace(M Rz(roll)) rises, M = B R_t^T A.
    rolls = np.linspace(_LOWER[7], _UPPER[7], 24)
    A, B = _split_at_wrist_roll(x)
    M = B[:3, :3] @ T_target[:3, :3].T @ A[:3, :3]
    trace = (M[0, 0] + M[1, 1]) * np.cos(rolls) + (M[0, 1] - M[1, 0]) * np.sin(rolls) + M[2, 2]
    x[7] = rolls[int(np.argmax(trace))]
    return x


_WRIST_ROLL = next(i for i, j in enumerate(_PALM_CHAIN) if j.name == "wrist_roll_joint")


def _split_at_wrist_roll(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) with T_world_palm = A @ Rz(wrist_roll) @ B for the other joints of ``x``."""
    q = dict(zip(WHOLE_BODY_JOINTS, x))
    A = np.eye(4)
    for joint in _PALM_CHAIN[:_WRIST_ROLL]:
        A = A @ joint_origin(joint)
        if joint.kind != "fixed":
            A = A @ joint_motion(joint, q[joint.name])
    A = A @ joint_origin(_PALM_CHAIN[_WRIST_ROLL])
    B = np.eye(4)
    for joint in _PALM_CHAIN[_WRIST_ROLL + 1 :]:
        B = B @ joint_origin(joint)  # fixed joints after the wrist roll
    return A, B


def posture_distance(T_world_palm: np.ndarray, base_xy=(0.0, 0.0)) -> float:
    """How far (rad) a palm orientation is from the nearest seed posture with the base facing it.

    Lets a caller pick, of two symmetric grasps, the one the arm reaches without winding
    the wrist to its limits.
    """
    T = np.asarray(T_world_palm, dtype=float)
    towards = T[:2, 3] - np.asarray(base_xy, dtype=float)
    facing = float(np.arctan2(towards[1], towards[0]))
    best = np.inf
    for seed in ARM_SEEDS:
        x = np.array([0.0, 0.0, facing, 0.3, *seed])
        x[7] = 0.0
        best = min(best, pose_error(palm_pose_jacobian(x)[0], T)[1])
    return float(best)


# The closed form ----------------------------------------------------------------------------


def _closed_form_chain():
    """The chain's constants the closed form needs, checked against its assumptions.

    Returns (a0, a1, a2, B): the arm flex joint's origin from the base at lift 0, the arm roll
    joint's from the flex joint, the palm's from the wrist roll joint (in its frame) and the
    palm's rotation there. Raises when the model is not the HSR's z / y-z-y-z / z layout.
    """
    kinds = [(kind, tuple(np.round(axis, 6))) for _, kind, axis, _, _, _ in _CHAIN]
    layout = [
        ("prismatic", (1.0, 0.0, 0.0)),
        ("prismatic", (0.0, 1.0, 0.0)),
        ("revolute", (0.0, 0.0, 1.0)),
        ("prismatic", (0.0, 0.0, 1.0)),
        ("revolute", (0.0, -1.0, 0.0)),
        ("revolute", (0.0, 0.0, 1.0)),
        ("revolute", (0.0, -1.0, 0.0)),
        ("revolute", (0.0, 0.0, 1.0)),
    ]
    origins = [origin for origin, *_ in _CHAIN]
    plain = all(np.allclose(o[:3, :3], _I3) for o in origins)
    if kinds != layout or not plain or np.abs(origins[6][:3, 3]).max() + np.abs(origins[7][:3, 3]).max() > 1e-9:
        raise RuntimeError("the palm chain is not the HSR's layout the closed-form IK assumes")
    if np.abs(np.concatenate([o[:3, 3] for o in origins[:3]])).max() > 1e-9:
        raise RuntimeError("the palm chain's base joints have offsets the closed-form IK does not model")
    a0 = origins[3][:3, 3] + origins[4][:3, 3]
    return a0, origins[5][:3, 3].copy(), _CHAIN_END[:3, 3].copy(), _CHAIN_END[:3, :3].copy()


_CF_A0, _CF_A1, _CF_A2, _CF_B = _closed_form_chain()
_TWO_PI = 2.0 * np.pi


def _rot_y(angle: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations about y by ``angle``."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros(np.shape(angle) + (3, 3))
    R[..., 0, 0], R[..., 0, 2], R[..., 1, 1], R[..., 2, 0], R[..., 2, 2] = c, s, 1.0, -s, c
    return R


def _rot_z(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros(np.shape(angle) + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def _into_limits(angle: np.ndarray, index: int) -> tuple[np.ndarray, np.ndarray]:
    """``angle`` moved by whole turns to the joint's range: (angle, whether it fits)."""
    lo, hi = _LOWER[index], _UPPER[index]
    wrapped = lo + np.mod(angle - lo, _TWO_PI)
    return wrapped, wrapped <= hi


def closed_form_solutions(
    T_world_palm_target: np.ndarray,
    *,
    base_xy=(0.0, 0.0),
    footprints: Sequence[Footprint] = (),
    config: IKConfig = IKConfig(),
) -> np.ndarray:
    """Every grid sample of the exact whole-body solutions for a palm pose, cheapest first.

    The grid runs over the two spare degrees of freedom, base heading (``yaw_step_deg``)
    and arm flex (``flex_step_rad``); each sample gives two wrist branches. Kept: those
    within every joint limit whose base circle (plus ``base_clearance_m``) stays out of
    ``footprints``. Cost: base travel from ``base_xy`` plus 0.4 times the arm's distance (rad)
    from the nearest seed posture (the least squares' weights, 0.05 and 0.02).

    Returns:
        (K, 8) joint vectors (order ``WHOLE_BODY_JOINTS``), cheapest first; K may be 0.
    """
    T = np.asarray(T_world_palm_target, dtype=float)
    c = config
    yaws = np.radians(np.arange(-180.0, 180.0, c.yaw_step_deg))
    flexes = np.arange(_UPPER[4], _LOWER[4] - 1e-9, -c.flex_step_rad)
    # N = Rz(roll) Ry(-wflex) Rz(wroll) = Ry(flex) Rz(-yaw) R B^T (the flex axis is -y).
    G = np.matmul(_rot_z(-yaws), T[:3, :3] @ _CF_B.T)
    N = np.matmul(_rot_y(flexes)[:, None], G[None]).reshape(-1, 3, 3)
    yaw = np.tile(yaws, len(flexes))
    flex = np.repeat(flexes, len(yaws))
    b = np.arccos(np.clip(N[:, 2, 2], -1.0, 1.0))
    regular = np.sin(b) > 1e-9
    roll = np.where(regular, np.arctan2(N[:, 1, 2], N[:, 0, 2]), 0.0)
    # With roll known, Rz(wroll) = Ry(b)^T Rz(roll)^T N (also where the wrist is straight): its
    # first column, written out.
    cr, sr, cb, sb = np.cos(roll), np.sin(roll), np.cos(b), np.sin(b)
    wroll = np.arctan2(cr * N[:, 1, 0] - sr * N[:, 0, 0], cb * (cr * N[:, 0, 0] + sr * N[:, 1, 0]) - sb * N[:, 2, 0])
    # Two branches: (roll, b, wroll) and (roll + pi, -b, wroll + pi); wrist flex is -b.
    roll = np.concatenate([roll, roll + np.pi])
    wflex = np.concatenate([-b, b])
    wroll = np.concatenate([wroll, wroll + np.pi])
    yaw, flex, N = np.tile(yaw, 2), np.tile(flex, 2), np.concatenate([N, N])
    roll, ok_roll = _into_limits(roll, 5)
    wroll, ok_wroll = _into_limits(wroll, 7)
    ok = ok_roll & ok_wroll & (wflex >= _LOWER[6]) & (wflex <= _UPPER[6])
    # Position: p = (x, y, lift) + Rz(yaw) (a0 + Ry(-flex) (a1 + N a2)).
    arm = _CF_A1 + N @ _CF_A2
    cf, sf, cy, sy = np.cos(flex), np.sin(flex), np.cos(yaw), np.sin(yaw)
    local = (  # a0 + Ry(-flex) arm
        _CF_A0[0] + cf * arm[:, 0] - sf * arm[:, 2],
        _CF_A0[1] + arm[:, 1],
        _CF_A0[2] + sf * arm[:, 0] + cf * arm[:, 2],
    )
    x = T[0, 3] - (cy * local[0] - sy * local[1])  # minus Rz(yaw) local
    y = T[1, 3] - (sy * local[0] + cy * local[1])
    lift = T[2, 3] - local[2]
    ok &= (lift >= _LOWER[3]) & (lift <= _UPPER[3])
    xs = np.stack([x, y, yaw, lift, flex, roll, wflex, wroll], axis=1)[ok]
    if len(xs) == 0:
        return xs
    r = BASE_RADIUS_M + c.base_clearance_m
    for x0, x1, y0, y1 in footprints:
        dx = np.maximum(np.maximum(x0 - xs[:, 0], xs[:, 0] - x1), 0.0)
        dy = np.maximum(np.maximum(y0 - xs[:, 1], xs[:, 1] - y1), 0.0)
        xs = xs[np.hypot(dx, dy) >= r]
    base = np.asarray(base_xy, dtype=float)[:2]
    travel = np.linalg.norm(xs[:, :2] - base, axis=1)
    posture = np.linalg.norm(xs[:, None, 4:] - np.asarray(ARM_SEEDS)[None], axis=2).min(axis=1)
    return xs[np.argsort(travel + 0.4 * posture, kind="stable")]


def _closed_form_ik(T_target, base_xy, boxes, collisions, config: IKConfig, prefer_clear_path: bool) -> IKResult:
    """:func:`whole_body_ik` by the closed form: the cheapest distinct samples through ``collisions``."""
    xs = closed_form_solutions(T_target, base_xy=base_xy, footprints=boxes, config=config)
    if len(xs) == 0:
        return IKResult(
            False,
            "unreachable",
            detail=f"no joint configuration within limits reaches the palm pose at "
            f"{np.round(T_target[:3, 3], 3).tolist()} with the base clear of the obstacles",
        )
    tried, collided, round_about = [], None, None
    for x in xs:
        if len(tried) >= config.max_restarts:
            break
        if tried and np.abs(np.asarray(tried)[:, 2:] - x[2:]).max(axis=1).min() < config.distinct_rad:
            continue  # too like a sample already checked
        tried.append(x)
        straight = not base_path_blocked(base_xy, x[:2], boxes, config.base_clearance_m)
        if not straight and prefer_clear_path and round_about is not None:
            continue  # at best another solution reached round the table: the first is kept
        dpos, dang = pose_error(_palm_pose_x(x), T_target)
        q = dict(zip(WHOLE_BODY_JOINTS, (float(v) for v in x)))
        hits = collisions(q) if collisions is not None else []
        if hits:
            if collided is None:
                collided = IKResult(False, "in_collision", q, dpos, dang, "collides: " + "; ".join(hits))
            continue
        if straight:
            return IKResult(True, "ok", q, dpos, dang, "", len(tried))
        if not prefer_clear_path:
            return IKResult(True, "ok", q, dpos, dang, "reached round an obstacle", len(tried), False)
        if round_about is None:
            round_about = IKResult(True, "ok", q, dpos, dang, "reached round an obstacle", len(tried), False)
    out = round_about or collided
    if out is None:  # max_restarts 0: nothing was checked
        return IKResult(False, "unreachable", detail="no solution was checked (max_restarts is 0)")
    out.restarts = len(tried)
    return out


def whole_body_ik(
    T_world_palm_target: np.ndarray,
    *,
    base_xy=(0.0, 0.0),
    footprints: Sequence[Footprint] = (),
    collisions: Callable[[dict[str, float]], list[str]] | None = None,
    config: IKConfig = IKConfig(),
    prefer_clear_path: bool = False,
) -> IKResult:
    """Base and arm joints that put ``hand_palm_link`` at a target pose, clear of obstacles.

    Args:
        T_world_palm_target: 4x4 target pose of hand_palm_link in the world.
        base_xy: where the base is now (the solver drives it as little as it can).
        footprints: x-y boxes of obstacles the base must stay out of.
        collisions: ``q -> ["what touches what", ...]`` for a candidate solution (empty when
            clear); None accepts every solution within tolerance.
        config: tolerances and weights.
        prefer_clear_path: a solution whose base the robot reaches only by going round a
            footprint (:func:`base_path_blocked`: the seeds put the base on the far side of a
            table for a palm facing back at the robot) is kept only when no restart finds
            one reached by a straight drive. Either way such a solution has ``path_clear``
            False (the simulator moves through free space as a navigation would: it accepts
            them; the grasper ranks them after the others).

    Returns:
        An :class:`IKResult`; failures carry reason "unreachable" or "in_collision" and a detail line.
    """
    T_target = np.asarray(T_world_palm_target, dtype=float)
    boxes = list(footprints)
    base_xy = np.asarray(base_xy, dtype=float)
    if config.method == "closed_form":
        return _closed_form_ik(T_target, base_xy, boxes, collisions, config, prefer_clear_path)
    result = _least_squares_ik(T_target, base_xy, boxes, collisions, config, prefer_clear_path)
    if result.success or not config.closed_form_fallback:
        return result
    rescue = _closed_form_ik(T_target, base_xy, boxes, collisions, config, prefer_clear_path)
    if not rescue.success:
        return result
    rescue.restarts += result.restarts
    rescue.detail = "; ".join(d for d in (rescue.detail, "by the closed form (the least squares found none)") if d)
    return rescue


def _least_squares_ik(T_target, base_xy, boxes, collisions, config: IKConfig, prefer_clear_path: bool) -> IKResult:
    """:func:`whole_body_ik` by least squares, restarted from the seed postures."""
    towards = T_target[:2, 3] - base_xy
    facing = float(np.arctan2(towards[1], towards[0]))  # heading straight at the target
    seeds = [_seed(s, T_target) for s in ARM_SEEDS] + [_seed(s, T_target, facing) for s in ARM_SEEDS]

    def start_cost(x):
        _, dang = pose_error(palm_pose_jacobian(x)[0], T_target)
        travel = float(np.linalg.norm(x[:2] - base_xy))
        return dang + travel + 2.0 * float(base_penetration(x[0], x[1], boxes, config.base_clearance_m).sum())

    seeds.sort(key=start_cost)
    best: IKResult | None = None
    collided: IKResult | None = None
    round_about: IKResult | None = None  # reached only round a footprint (prefer_clear_path)
    tried = 0
    for x0 in seeds[: config.max_restarts]:
        tried += 1
        x = _solve(x0, T_target, x0, boxes, config.posture_weight, base_xy, config)
        x = _solve(x, T_target, x, boxes, 0.0, base_xy, config)  # polish: drop the posture pull, keep the limits
        dpos, dang = pose_error(palm_pose_jacobian(x)[0], T_target)
        q = dict(zip(WHOLE_BODY_JOINTS, (float(v) for v in x)))
        within = dpos <= config.position_tolerance_m and dang <= config.angle_tolerance_rad
        if not within:
            if best is None or dpos + 0.2 * dang < best.position_error_m + 0.2 * best.angle_error_rad:
                best = IKResult(False, "unreachable", q, dpos, dang)
            if collided is None and tried >= config.hopeless_after and best.position_error_m > config.hopeless_m:
                break  # far out of reach from every posture so far: more restarts will not help
            continue
        hits = collisions(q) if collisions is not None else []
        if hits:
            if collided is None:
                collided = IKResult(False, "in_collision", q, dpos, dang, "collides: " + "; ".join(hits), tried)
            continue
        if not base_path_blocked(base_xy, x[:2], boxes, config.base_clearance_m):
            return IKResult(True, "ok", q, dpos, dang, "", tried)
        if not prefer_clear_path:
            return IKResult(True, "ok", q, dpos, dang, "reached round an obstacle", tried, False)
        if round_about is None:
            round_about = IKResult(True, "ok", q, dpos, dang, "reached round an obstacle", tried, False)
    if round_about is not None:
        round_about.restarts = tried
        return round_about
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


def palm_pose(q: Mapping[str, float]) -> np.ndarray:
    """T_world_palm for whole-body joint positions (the model's forward kinematics)."""
    return forward_kinematics(PALM_LINK, dict(q))
