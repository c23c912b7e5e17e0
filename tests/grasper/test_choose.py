"""Grasp choice: fingers centred on the shape, the pre-grasp posture checked, the arm kept off the table."""

from __future__ import annotations

import numpy as np
import pytest

from demograsp.hsr.gripper import MAX_OPENING_M, fingertip_depth
from demograsp.hsr.kinematics import JOINTS_BY_NAME
from grasper.choose import GraspChooser, _centred
from grasper.config import ChooseConfig
from grasper.scene import SupportPlane


def _slab(y0: float, y1: float, depth: float) -> np.ndarray:
    """Points filling a slab between y0 and y1 (palm frame = base frame here) around the pinch depth."""
    g = np.stack(
        np.meshgrid(np.linspace(-0.03, 0.03, 7), np.linspace(y0, y1, 21), np.linspace(depth - 0.02, depth + 0.02, 9)),
        -1,
    )
    return g.reshape(-1, 3)


def test_fingers_are_centred_on_the_section_between_them():
    config = ChooseConfig()
    opening = 0.08
    depth = fingertip_depth(opening)
    # a 4 cm section sitting 1.5 cm off the middle of the fingers, as a person's pinch often does
    T, new_opening = _centred(np.eye(4), opening, _slab(-0.005, 0.035, depth), config)
    assert np.allclose(T[:3, :3], np.eye(3))
    assert T[1, 3] == pytest.approx(0.015, abs=1e-9) and T[0, 3] == T[2, 3] == 0.0  # slid along the closing axis only
    assert new_opening == opening  # the section fits the recorded opening
    # a section wider than the recorded opening widens it; one wider than the gripper refuses the grasp
    _, wider = _centred(np.eye(4), opening, _slab(-0.05, 0.05, depth), config)
    assert wider == pytest.approx(0.1 + config.centre_margin_m)
    assert _centred(np.eye(4), opening, _slab(-0.08, 0.08, depth), config)[1] is None
    assert 0.16 > MAX_OPENING_M


def test_a_pregrasp_that_pushes_the_base_into_the_table_is_refused():
    chooser = GraspChooser(ChooseConfig())
    plane = SupportPlane(np.array([0.0, 0.0, 1.0]), -0.45, (0.5, 1.1, -0.5, 0.5), 1000)
    clear = chooser.config.ik.base_clearance_m
    x = 0.5 - 0.215 - clear - 0.01  # the base just clear of the table's edge at the grasp
    q = {"odom_x": x, "odom_y": 0.0, "odom_t": 0.0, "arm_lift_joint": 0.2}
    forward, backward = np.eye(4), np.eye(4)  # the approach (palm z) along +x, away from the robot, and along -x
    forward[:3, :3] = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]
    backward[:3, :3] = [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]
    nothing = lambda q: []  # noqa: E731 (only the base and the lift are under test)
    assert chooser._pregrasp_clear(q, forward, plane, nothing)  # the pre-grasp backs the base away
    assert not chooser._pregrasp_clear(q, backward, plane, nothing)  # it would drive the base into the table
    # an approach straight down needs the lift 0.1 m higher at the pre-grasp
    down = np.array([[1.0, 0, 0, 0], [0, -1.0, 0, 0], [0, 0, -1.0, 0], [0, 0, 0, 1.0]])
    top = JOINTS_BY_NAME["arm_lift_joint"].upper
    assert chooser._pregrasp_clear(dict(q, arm_lift_joint=top - 0.11), down, plane, nothing)
    assert not chooser._pregrasp_clear(dict(q, arm_lift_joint=top - 0.05), down, plane, nothing)


@pytest.fixture(scope="module")
def robot_and_table():
    import pybullet as p

    from sim.robot.hsr import HSR
    from sim.world.scene import add_table, create_world

    client = create_world()
    table = add_table(client)
    robot = HSR.load(client)
    yield robot, table
    p.disconnect(client)


def test_the_arm_check_agrees_with_the_simulated_robots_body(robot_and_table):
    """Postures that put the arm's links into the table are caught from the robot's own geometry model."""
    from sim.config import TableConfig
    from sim.robot.collisions import robot_collisions

    robot, table = robot_and_table
    t = TableConfig()
    plane = SupportPlane(np.array([0.0, 0.0, 1.0]), -t.top_z_m, (*t.x_m, *t.y_m), 1000)
    config = ChooseConfig()
    check = GraspChooser(config)._arm_collisions(plane, None)
    arm = ("arm_flex_link", "arm_roll_link", "wrist_flex_link", "wrist_ft_sensor_mount_link", "wrist_roll_link")
    rng = np.random.default_rng(3)
    hits = misses = 0
    for _ in range(300):
        q = {n: float(rng.uniform(JOINTS_BY_NAME[n].lower, JOINTS_BY_NAME[n].upper)) for n in JOINTS_BY_NAME}
        q.update(odom_x=float(rng.uniform(0.1, 0.3)), odom_y=float(rng.uniform(-0.3, 0.3)), odom_t=0.0)
        q = {n: q[n] for n in ("odom_x", "odom_y", "odom_t", *arm_joints())}
        deep = [h for h in robot_collisions(robot, q, [table], 0.0) if h.split(" with")[0] in arm]
        clear = not robot_collisions(robot, q, [table], config.arm_clearance_m + 0.02)
        found = check(q)
        if deep:
            hits += 1
            assert found, f"PyBullet: {deep}; the grasper saw nothing at {q}"
        elif clear:
            misses += 1
            assert not found, f"clear by 3 cm in PyBullet, but the grasper saw {found} at {q}"
    assert hits > 10 and misses > 10  # both kinds of posture were drawn


def arm_joints() -> tuple[str, ...]:
    return ("arm_lift_joint", "arm_flex_joint", "arm_roll_joint", "wrist_flex_joint", "wrist_roll_joint")
