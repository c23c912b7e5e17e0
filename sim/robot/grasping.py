"""Executing a grasp with the simulated HSR, judged by the physics alone.

For each candidate in order: plan it (one planning attempt: whole-body IK for the grasp
pose, then collision checks of the pre-grasp pose, of the straight approach and of the
lift against the neighbouring objects; the fingertip pads alone may touch the table, so
thin objects can be pinched along its top), and
execute the first one that plans. Execution: teleport to the pre-grasp pose (free space,
0.1 m back along the palm's approach axis, fingers open), then physically approach,
close, lift and hold still for 3 s of simulated time. The approach and the lift are
straight lines made by the base (horizontal part) and the arm lift (vertical part) with
the rest of the arm fixed, so the palm keeps its orientation, as the HSR does.

Success is read from the physics: the object is off the table (its lowest point above the
top plus a margin, no contact with the table), touched by both fingers, after the hold.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from demograsp.hsr.gripper import opening_to_motor
from demograsp.hsr.ik import IKConfig, IKResult
from demograsp.hsr.kinematics import JOINTS_BY_NAME
from sim.config import GraspingConfig
from sim.robot.collisions import robot_collisions, solve_whole_body_ik

__all__ = ["GraspCandidate", "GraspPlan", "GraspExecution", "plan_grasp", "execute_grasp", "FINGERTIP_LINKS"]

# The finger links carrying the pads: the only robot links allowed to touch the table.
FINGERTIP_LINKS = ("hand_l_distal_link", "hand_r_distal_link")


@dataclass
class GraspCandidate:
    """A grasp to try: the hand_palm_link pose in the world and the opening to approach with."""

    T_world_palm: np.ndarray
    opening_m: float
    label: str = ""
    width_m: float | None = None  # the object's width at the pinch, when the source knows it


@dataclass
class GraspPlan:
    """A planned grasp: whole-body joint positions at the grasp and at the pre-grasp."""

    candidate: GraspCandidate
    q_grasp: dict[str, float]
    q_pre: dict[str, float]
    lift_m: float


@dataclass
class GraspExecution:
    """Outcome of :func:`execute_grasp`.

    Attributes:
        success: the object was lifted and held for ``GraspingConfig.hold_s`` seconds.
        reason: "success", "unreachable", "in_collision", "missed" or "slipped".
        planning_attempts: candidates sent to the planner (one IK planning call each).
        timings_s: wall-clock seconds for "planning" and "execution", and simulated "sim_time".
        candidate_index: which candidate was executed (None when none planned).
        label: that candidate's label.
        detail: a human-readable explanation of the outcome.
        attempt_reasons: why each planned-and-rejected candidate failed, in order.
    """

    success: bool
    reason: str
    planning_attempts: int
    timings_s: dict[str, float] = field(default_factory=dict)
    candidate_index: int | None = None
    label: str = ""
    detail: str = ""
    attempt_reasons: list[str] = field(default_factory=list)


def _shifted(q: dict[str, float], offset_world: np.ndarray) -> dict[str, float] | None:
    """Whole-body joints that move the palm by ``offset_world`` keeping its orientation, or None.

    The horizontal part goes to the base, the vertical part to the arm lift.
    """
    out = dict(q)
    out["odom_x"] += float(offset_world[0])
    out["odom_y"] += float(offset_world[1])
    out["arm_lift_joint"] += float(offset_world[2])
    spec = JOINTS_BY_NAME["arm_lift_joint"]
    if not spec.lower <= out["arm_lift_joint"] <= spec.upper:
        return None
    return out


def plan_grasp(
    scene,
    robot,
    target_name: str,
    candidate: GraspCandidate,
    config: GraspingConfig = GraspingConfig(),
    ik: IKConfig = IKConfig(),
) -> GraspPlan | IKResult:
    """One planning attempt: IK for the grasp, then the pre-grasp and the approach path checks.

    Returns:
        A :class:`GraspPlan`, or the failed :class:`IKResult` (reason "unreachable" or "in_collision").

    Raises:
        InputError: the candidate's opening is outside the gripper's range.
    """
    robot.check_opening(candidate.opening_m)
    target = scene.object_named(target_name).body_id
    others = scene.obstacle_ids(exclude=target_name)
    fingers = {"hand_motor_joint": opening_to_motor(candidate.opening_m)}
    T = np.asarray(candidate.T_world_palm, dtype=float)
    c = config
    # The pads may close along the table top (flat objects); palm, wrist and arm stay clear.
    touch = {scene.table_id: (FINGERTIP_LINKS, c.fingertip_table_touch_m)} if c.fingertip_table_touch_m > 0 else {}
    approach = T[:3, 2]

    def pre_grasp(q) -> list[str]:  # a posture whose pre-grasp collides is no solution: look on
        q_pre = _shifted(q, -c.pre_grasp_distance_m * approach)
        if q_pre is None:
            return ["the pre-grasp pose needs the arm lift beyond its limits"]
        hits = robot_collisions(robot, {**q_pre, **fingers}, others + [target], c.clearance_m, touch)
        return ["pre-grasp pose collides: " + "; ".join(hits)] if hits else []

    ik = solve_whole_body_ik(
        robot, T, others, extra_joints=fingers, clearance_m=c.clearance_m, config=ik, touch_ok=touch, also=pre_grasp
    )
    if not ik.success:
        return ik
    q_pre = _shifted(ik.q, -c.pre_grasp_distance_m * approach)
    if q_pre is None:
        return IKResult(False, "unreachable", ik.q, detail="the pre-grasp pose needs the arm lift beyond its limits")
    hits = robot_collisions(robot, {**q_pre, **fingers}, others + [target], c.clearance_m, touch)
    if hits:
        return IKResult(False, "in_collision", q_pre, detail="pre-grasp pose collides: " + "; ".join(hits))
    steps = int(np.ceil(c.pre_grasp_distance_m / c.path_step_m))
    for k in range(1, steps):
        q_k = _shifted(ik.q, -c.pre_grasp_distance_m * (1 - k / steps) * approach)
        hits = robot_collisions(robot, {**q_k, **fingers}, others, c.clearance_m, touch)
        if hits:
            return IKResult(False, "in_collision", q_k, detail="approach path collides: " + "; ".join(hits))
    lift = min(c.lift_m, JOINTS_BY_NAME["arm_lift_joint"].upper - ik.q["arm_lift_joint"])
    if lift < c.min_lift_m:
        return IKResult(False, "unreachable", ik.q, detail=f"the arm lift can rise only {lift:.3f} m from the grasp")
    # The lift path, against the neighbouring objects (the table is left behind by lifting).
    neighbours = [b for b in others if b != scene.table_id]
    steps = int(np.ceil(lift / c.path_step_m))
    for k in range(1, steps + 1) if neighbours else ():
        q_k = _shifted(ik.q, np.array([0.0, 0.0, lift * k / steps]))
        hits = robot_collisions(robot, {**q_k, **fingers}, neighbours, c.clearance_m)
        if hits:
            return IKResult(False, "in_collision", q_k, detail="lift path collides: " + "; ".join(hits))
    return GraspPlan(candidate, ik.q, q_pre, lift)


def _steps(scene, seconds: float) -> int:
    """Physics steps in ``seconds`` of simulated time (the world's own step, not an assumed one)."""
    return max(1, int(round(seconds / scene.time_step_s)))


def _step(scene, robot, seconds: float) -> int:
    n = _steps(scene, seconds)
    robot.step(n)
    return n


def _move_linear(scene, robot, q_from: dict[str, float], q_to: dict[str, float], seconds: float) -> int:
    """Drive the base and arm lift along a straight line of targets over ``seconds``."""
    n = _steps(scene, seconds)
    keys = ("odom_x", "odom_y", "arm_lift_joint")
    for i in range(1, n + 1):
        s = i / n
        robot.command({k: (1 - s) * q_from[k] + s * q_to[k] for k in keys})
        robot.step()
    return n


def _held(scene, robot, target_name: str, vertices: np.ndarray, clear_margin_m: float) -> tuple[bool, str]:
    """Whether the object is off the table and pinched by both fingers now; else why not.

    ``vertices`` are the object's collision-mesh vertices in its own frame (PyBullet's
    bounding boxes include collision margins, too loose to tell "just above the table").
    """
    import pybullet as p

    top_z = scene.table.top_z_m
    body = scene.object_named(target_name).body_id
    T = scene.pose(target_name)
    lowest = float((vertices @ T[:3, :3].T)[:, 2].min() + T[2, 3])
    touching = robot.finger_contacts(body)
    on_table = bool(p.getContactPoints(body, scene.table_id, physicsClientId=scene.client))
    if on_table or lowest < top_z + clear_margin_m:
        return False, f"object not off the table (lowest point {lowest - top_z:+.3f} m above the top)"
    if not (touching["l"] and touching["r"]):
        return False, f"object not between both fingers (left {touching['l']}, right {touching['r']})"
    return True, ""


def _T_palm_object(scene, robot, target_name: str) -> np.ndarray:
    return np.linalg.inv(robot.T_world_link("hand_palm_link")) @ scene.pose(target_name)


def execute_grasp(
    scene,
    robot,
    target_name: str,
    candidates: Sequence[GraspCandidate],
    config: GraspingConfig = GraspingConfig(),
    ik: IKConfig = IKConfig(),
    between_attempts: Callable[[], None] | None = None,
    budget_s: float | None = None,
    on_closed: Callable[[], None] | None = None,
) -> GraspExecution:
    """Plan the candidates in order and execute the first that plans; success by physics only.

    Args:
        scene: a :class:`sim.world.scene.Scene` with the target object.
        robot: the :class:`sim.robot.hsr.HSR` in the same world.
        target_name: the object to grasp.
        candidates: grasps in order of preference.
        config: planning and execution settings.
        budget_s: wall-clock seconds for planning (default ``config.max_planning_s``); when
            spent the remaining candidates are not tried. ``math.inf``: no limit (evaluation
            trials, whose outcome must not depend on how busy the machine is).
        on_closed: called once the fingers have closed (evaluation takes its picture there).
        ik: the whole-body IK's settings.
        between_attempts: called after each planning attempt (the sim service publishes
            camera frames there, so a long command does not stall the frames).

    Returns:
        A :class:`GraspExecution`; when nothing plans, its reason is that of the last attempt.

    Raises:
        NotFoundError: no object of that name in the scene.
        InputError: a candidate asks for an opening the gripper cannot make.
    """
    from sim.world.objects import object_mesh

    c = config
    budget = c.max_planning_s if budget_s is None else budget_s
    placed = scene.object_named(target_name)
    vertices = np.asarray(object_mesh(placed.spec, collision=True).vertices)
    t0 = time.perf_counter()
    attempts, reasons, plan = 0, [], None
    last, out_of_time = None, False
    for index, candidate in enumerate(candidates):
        if time.perf_counter() - t0 > budget:
            out_of_time = True
            break
        attempts += 1
        outcome = plan_grasp(scene, robot, target_name, candidate, c, ik)
        if between_attempts is not None:
            between_attempts()
        if isinstance(outcome, GraspPlan):
            plan = outcome
            break
        last = outcome
        reasons.append(f"{candidate.label or index}: {outcome.reason} ({outcome.detail})")
    t_plan = time.perf_counter() - t0
    if plan is None:
        reason = last.reason if last is not None else "unreachable"
        detail = "no candidates given" if last is None else f"no candidate could be planned; last: {last.detail}"
        if out_of_time:
            detail = (
                f"planning budget of {budget:.0f} s spent after {attempts} of {len(candidates)} "
                f"candidates; last: {last.detail if last is not None else '-'}"
            )
        return GraspExecution(
            False, reason, attempts, {"planning": t_plan, "execution": 0.0, "sim_time": 0.0}, None, "", detail, reasons
        )

    t1 = time.perf_counter()
    fingers = {"hand_motor_joint": opening_to_motor(plan.candidate.opening_m)}
    robot.reset_joints({**plan.q_pre, **fingers})  # free-space move: teleport
    steps = _step(scene, robot, c.settle_s)
    steps += _move_linear(scene, robot, plan.q_pre, plan.q_grasp, c.pre_grasp_distance_m / c.approach_speed_m_s)
    steps += _step(scene, robot, c.settle_s)
    robot.close_gripper()
    steps += _step(scene, robot, c.close_s)
    if on_closed is not None:
        on_closed()
    q_up = dict(plan.q_grasp, arm_lift_joint=plan.q_grasp["arm_lift_joint"] + plan.lift_m)
    steps += _move_linear(scene, robot, plan.q_grasp, q_up, plan.lift_m / c.lift_speed_m_s)
    steps += _step(scene, robot, c.settle_s)

    ok, why = _held(scene, robot, target_name, vertices, c.clear_margin_m)
    reason, detail = ("success", "lifted and held") if ok else ("missed", why)
    if ok:
        T_start = _T_palm_object(scene, robot, target_name)
        steps += _step(scene, robot, c.hold_s)
        ok, why = _held(scene, robot, target_name, vertices, c.clear_margin_m)
        slip = float(np.linalg.norm((_T_palm_object(scene, robot, target_name) - T_start)[:3, 3]))
        if ok and slip > c.max_slip_m:
            ok, why = False, f"object slid {slip:.3f} m in the hand while held"
        reason, detail = ("success", f"held {c.hold_s:.0f} s (slid {slip * 1000:.1f} mm)") if ok else ("slipped", why)
    timings = {"planning": t_plan, "execution": time.perf_counter() - t1, "sim_time": steps * scene.time_step_s}
    return GraspExecution(ok, reason, attempts, timings, attempts - 1, plan.candidate.label, detail, reasons)
