"""Whole-body IK: reaches poses over the table, keeps joint limits, says when it cannot."""

from __future__ import annotations

import numpy as np
import pytest

from demograsp.hsr.kinematics import JOINTS_BY_NAME, WHOLE_BODY_JOINTS


@pytest.fixture(scope="module")
def world():
    import pybullet as p

    from sim.robot.hsr import HSR
    from sim.world.scene import add_table, create_world

    client = create_world()
    table = add_table(client)
    robot = HSR.load(client)
    yield client, robot, table
    p.disconnect(client)


def _reachable_poses(robot, table, count: int, rng) -> list[np.ndarray]:
    """Palm poses over the table made by a random collision-free configuration (so one exists)."""
    from demograsp.hsr.ik import palm_pose
    from sim.config import TableConfig
    from sim.robot.collisions import robot_collisions

    TABLE_TOP_Z, TABLE_X, TABLE_Y = TableConfig().top_z_m, TableConfig().x_m, TableConfig().y_m

    poses = []
    while len(poses) < count:
        q = {n: float(rng.uniform(JOINTS_BY_NAME[n].lower, JOINTS_BY_NAME[n].upper)) for n in WHOLE_BODY_JOINTS[3:]}
        q.update(
            odom_x=float(rng.uniform(0.0, 0.45)),
            odom_y=float(rng.uniform(-0.5, 0.5)),
            odom_t=float(rng.uniform(-0.8, 0.8)),
        )
        T = palm_pose(q)
        x, y, z = T[:3, 3]
        over_table = TABLE_X[0] + 0.05 < x < TABLE_X[1] and TABLE_Y[0] < y < TABLE_Y[1] and TABLE_TOP_Z + 0.1 < z < 1.0
        if over_table and not robot_collisions(robot, q, [table], 0.01):
            poses.append(T)
    return poses


def test_reaches_random_poses_over_the_table(world):
    from demograsp.hsr.ik import palm_pose
    from sim.robot.collisions import robot_collisions, solve_whole_body_ik

    _, robot, table = world
    rng = np.random.default_rng(7)
    for T in _reachable_poses(robot, table, 20, rng):
        result = solve_whole_body_ik(robot, T, [table])
        assert result.success, result.detail
        reached = palm_pose(result.q)
        assert np.linalg.norm(reached[:3, 3] - T[:3, 3]) < 0.005
        cos = (np.trace(T[:3, :3].T @ reached[:3, :3]) - 1) / 2
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))) < 3.0
        for name, value in result.q.items():
            spec = JOINTS_BY_NAME[name]
            assert spec.lower - 1e-9 <= value <= spec.upper + 1e-9, name
        assert not robot_collisions(robot, result.q, [table])


def test_too_high_is_unreachable_with_a_reason(world):
    from sim.robot.collisions import solve_whole_body_ik

    _, robot, table = world
    T = np.eye(4)
    T[:3, 3] = [0.9, 0.0, 1.9]  # far above what arm lift + arm can reach
    result = solve_whole_body_ik(robot, T, [table])
    assert not result.success
    assert result.reason == "unreachable"
    assert "reaches the palm pose" in result.detail and "mm" in result.detail


def test_pose_inside_the_table_is_in_collision(world):
    from sim.robot.collisions import solve_whole_body_ik

    _, robot, table = world
    T = np.diag([1.0, -1.0, -1.0, 1.0])  # palm facing down
    T[:3, 3] = [0.8, 0.0, 0.46]  # fingers would reach into the table top
    result = solve_whole_body_ik(robot, T, [table])
    assert not result.success
    assert result.reason == "in_collision"
    assert f"body {table}" in result.detail


def test_collision_check_leaves_the_robot_where_it_was(world):
    from sim.robot.collisions import robot_collisions

    _, robot, table = world
    before = robot.joint_positions()
    robot_collisions(robot, {"odom_x": 1.0, "arm_flex_joint": -1.0}, [table])
    assert robot.joint_positions() == pytest.approx(before)


def test_base_keeps_clear_of_the_table_beyond_contact_distance(world):
    """Reaching far over the table, the base stops > 2 cm short of it: closer, PyBullet makes
    a zero-force base-table contact that starves the finger motors (missed grasps)."""
    import pybullet as p

    from sim.config import TableConfig
    from sim.robot.collisions import solve_whole_body_ik

    TABLE_TOP_Z = TableConfig().top_z_m

    client, robot, table = world
    base = robot.link_index["base_link"]
    saved = robot.joint_positions()
    gaps = []
    for x in (0.93, 0.94, 0.95):  # as far as a top-down palm reaches: the base presses forward
        for y in (-0.25, 0.1, 0.3):
            T = np.eye(4)
            T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # palm z (approach) straight down
            T[:3, 3] = [x, y, TABLE_TOP_Z + 0.1]
            result = solve_whole_body_ik(robot, T, [table])
            if not result.success:
                continue
            robot.reset_joints(result.q)
            gaps.append(
                min(
                    c[8] for c in p.getClosestPoints(robot.body_id, table, 0.2, linkIndexA=base, physicsClientId=client)
                )
            )
            robot.reset_joints({k: saved[k] for k in result.q})
    assert len(gaps) >= 3
    assert min(gaps) > 0.02, gaps


def test_a_solution_a_further_check_refuses_is_passed_over_for_another(world):
    """The planner's pre-grasp check rides in the solve: a posture it refuses makes the solver
    look on (other restarts, then the closed form), and a check refusing all says so."""
    from sim.robot.collisions import solve_whole_body_ik

    client, robot, table = world
    rng = np.random.default_rng(5)
    T = _reachable_poses(robot, table, 1, rng)[0]
    free = solve_whole_body_ik(robot, T, [table], clearance_m=0.01)
    assert free.success
    side = np.sign(free.q["wrist_roll_joint"]) or 1.0

    def refuse_that_side(q):
        return ["that wrist side"] if np.sign(q["wrist_roll_joint"]) == side else []

    other = solve_whole_body_ik(robot, T, [table], clearance_m=0.01, also=refuse_that_side)
    assert other.success and np.sign(other.q["wrist_roll_joint"]) != side
    none = solve_whole_body_ik(robot, T, [table], clearance_m=0.01, also=lambda q: ["never"])
    assert not none.success and none.reason == "in_collision" and "never" in none.detail
