"""The whole-body IK's base: whether it gets to a solution by a straight drive or only round the table."""

from __future__ import annotations

import numpy as np

from demograsp.hsr.ik import base_path_blocked, palm_pose, whole_body_ik

TABLE = (0.6, 1.1, -0.5, 0.5)  # x0, x1, y0, y1 (m), as the grasper sees a table's visible part


def test_a_drive_through_a_table_is_blocked_and_one_beside_it_is_not():
    assert base_path_blocked((0.0, 0.0), (1.45, 0.0), [TABLE], 0.025)
    assert not base_path_blocked((0.0, 0.0), (0.3, 0.0), [TABLE], 0.025)  # short of it
    assert not base_path_blocked((0.0, -0.9), (1.45, -0.9), [TABLE], 0.025)  # past its side
    assert not base_path_blocked((0.0, 0.0), (1.45, 0.0), [], 0.025)


def test_base_penetration_of_many_positions_is_that_of_each():
    """The path check takes every position along the drive at once; each is the scalar form's value."""
    from demograsp.hsr.ik import _base_penetrations, base_penetration

    boxes = [TABLE, (-1.0, -0.7, 0.2, 0.9)]
    xy = np.random.default_rng(0).uniform(-1.5, 1.6, (2000, 2))
    many = _base_penetrations(xy, boxes, 0.05)
    assert np.array_equal(many, [base_penetration(x, y, boxes, 0.05) for x, y in xy])
    assert (many > 0).any() and (many == 0).any()  # inside, near and far positions all drawn


def _facing_back() -> np.ndarray:
    """A palm over the table whose approach points back at the robot (and a little sideways)."""
    z = np.array([-0.84, 0.54, 0.08])
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = [0.92, 0.19, 0.56]
    return T


def test_a_palm_facing_back_at_the_robot_is_reached_from_the_far_side_and_says_so():
    """The seeds put the base where such a palm comes from: beyond the table. The simulator
    accepts that (it moves through free space as a navigation would); the result says the base
    gets there only round the table, and asked to prefer a straight drive the IK looks on."""
    result = whole_body_ik(_facing_back(), footprints=[TABLE])
    assert result.success and result.q["odom_x"] > TABLE[1]
    assert not result.path_clear and "round an obstacle" in result.detail
    preferred = whole_body_ik(_facing_back(), footprints=[TABLE], prefer_clear_path=True)
    assert preferred.success
    if preferred.path_clear:  # a straight-drive solution was found: from the robot's side
        assert preferred.q["odom_x"] < TABLE[0]
    else:  # none: every restart was tried first
        assert preferred.restarts > result.restarts


def test_a_pose_reached_from_the_robots_side_has_a_clear_path():
    q = {"odom_x": 0.2, "odom_y": 0.1, "odom_t": 0.1, "arm_lift_joint": 0.2, "arm_flex_joint": -1.2}
    q |= {"arm_roll_joint": 0.0, "wrist_flex_joint": -0.37, "wrist_roll_joint": 0.0}
    for prefer in (False, True):
        result = whole_body_ik(palm_pose(q), footprints=[TABLE], prefer_clear_path=prefer)
        assert result.success and result.path_clear, result.detail


def test_the_ik_forward_kinematics_and_its_jacobian_agree_with_the_robot_model():
    """The IK's own fast walk down the palm chain gives the model's palm pose, and its
    derivatives match finite differences of it."""
    from demograsp.hsr.ik import palm_pose_jacobian
    from demograsp.hsr.kinematics import JOINTS_BY_NAME, WHOLE_BODY_JOINTS

    rng = np.random.default_rng(7)
    for _ in range(20):
        x = np.array(
            [rng.uniform(-1, 1) for _ in WHOLE_BODY_JOINTS[:3]]
            + [rng.uniform(JOINTS_BY_NAME[n].lower, JOINTS_BY_NAME[n].upper) for n in WHOLE_BODY_JOINTS[3:]]
        )
        T, dp, dR = palm_pose_jacobian(x)
        assert np.allclose(T, palm_pose(dict(zip(WHOLE_BODY_JOINTS, x))), atol=1e-12)
        for i in range(len(x)):
            step = np.zeros(len(x))
            step[i] = 1e-6
            ahead, back = (palm_pose(dict(zip(WHOLE_BODY_JOINTS, x + s))) for s in (step, -step))
            assert np.allclose(dp[:, i], (ahead[:3, 3] - back[:3, 3]) / 2e-6, atol=1e-6)
            assert np.allclose(dR[:, :, i], (ahead[:3, :3] - back[:3, :3]) / 2e-6, atol=1e-6)


def _random_whole_body(rng) -> np.ndarray:
    from demograsp.hsr.kinematics import JOINTS_BY_NAME, WHOLE_BODY_JOINTS

    x = np.array([rng.uniform(JOINTS_BY_NAME[n].lower, JOINTS_BY_NAME[n].upper) for n in WHOLE_BODY_JOINTS])
    x[:3] = rng.uniform(-1.0, 1.0, 2).tolist() + [rng.uniform(-3.0, 3.0)]
    return x


def test_every_closed_form_solution_puts_the_palm_exactly_on_its_target_within_the_joint_limits():
    """Targets the robot model itself reaches (forward kinematics of random joint vectors):
    the closed form finds solutions for each, and every one, through the model's own forward
    kinematics, lands on the target with every joint within its limits."""
    from demograsp.hsr.ik import closed_form_solutions
    from demograsp.hsr.kinematics import JOINTS_BY_NAME, WHOLE_BODY_JOINTS, forward_kinematics

    lower = np.array([JOINTS_BY_NAME[n].lower for n in WHOLE_BODY_JOINTS])
    upper = np.array([JOINTS_BY_NAME[n].upper for n in WHOLE_BODY_JOINTS])
    rng = np.random.default_rng(3)
    for _ in range(20):
        target = palm_pose(dict(zip(WHOLE_BODY_JOINTS, _random_whole_body(rng))))
        xs = closed_form_solutions(target)
        assert len(xs) > 0
        arm = xs[:, 3:]
        assert np.all(arm >= lower[3:] - 1e-9) and np.all(arm <= upper[3:] + 1e-9)
        for x in xs[:: max(1, len(xs) // 15)]:
            T = forward_kinematics("hand_palm_link", dict(zip(WHOLE_BODY_JOINTS, x)))
            assert np.abs(T - target).max() < 1e-9


def test_the_closed_form_keeps_the_base_out_of_a_footprint_and_finds_nothing_out_of_reach():
    from demograsp.hsr.ik import IKConfig, closed_form_solutions
    from demograsp.hsr.kinematics import BASE_RADIUS_M

    config = IKConfig(method="closed_form")
    q = {"odom_x": 0.2, "odom_y": 0.1, "odom_t": 0.1, "arm_lift_joint": 0.2, "arm_flex_joint": -1.2}
    q |= {"arm_roll_joint": 0.0, "wrist_flex_joint": -0.37, "wrist_roll_joint": 0.0}
    target = palm_pose(q)
    xs = closed_form_solutions(target, footprints=[TABLE], config=config)
    assert len(xs) > 0
    x0, x1, y0, y1 = TABLE
    dx = np.maximum(np.maximum(x0 - xs[:, 0], xs[:, 0] - x1), 0.0)
    dy = np.maximum(np.maximum(y0 - xs[:, 1], xs[:, 1] - y1), 0.0)
    assert np.hypot(dx, dy).min() >= BASE_RADIUS_M + config.base_clearance_m - 1e-9
    high = target.copy()
    high[2, 3] = 2.5  # above the arm's reach at full lift
    assert len(closed_form_solutions(high, config=config)) == 0
    result = whole_body_ik(high, config=config)
    assert not result.success and result.reason == "unreachable" and "no joint configuration" in result.detail


def _refuse_turned_left(q) -> list[str]:
    return ["turned left"] if q["odom_t"] > 0 else []


def _refusing_all(calls: list):
    def collisions(q) -> list[str]:
        calls.append(q)
        return ["everything"]

    return collisions


def test_the_closed_form_reaches_what_the_least_squares_reaches_and_asks_the_collision_callback():
    """Table-top palm poses the robot's least-squares solver reaches are reached by the closed
    form too; a callback that refuses every posture with the base turned left is obeyed, one that
    refuses all makes the answer in_collision, tried with at most max_restarts distinct postures."""
    from demograsp.hsr.ik import IKConfig

    closed = IKConfig(method="closed_form")
    rng = np.random.default_rng(11)
    reached = 0
    for _ in range(12):
        q = {"odom_x": rng.uniform(-0.1, 0.3), "odom_y": rng.uniform(-0.3, 0.3), "odom_t": rng.uniform(-0.5, 0.5)}
        q |= {"arm_lift_joint": rng.uniform(0.05, 0.5), "arm_flex_joint": rng.uniform(-2.2, -0.6)}
        q |= {"arm_roll_joint": rng.uniform(-0.5, 0.5), "wrist_flex_joint": rng.uniform(-1.5, 0.5)}
        q |= {"wrist_roll_joint": rng.uniform(-1.5, 1.5)}
        target = palm_pose(q)
        if not whole_body_ik(target, footprints=[TABLE]).success:
            continue
        reached += 1
        result = whole_body_ik(target, footprints=[TABLE], config=closed)
        assert result.success and result.position_error_m < 1e-9 and result.angle_error_rad < 1e-6
        right = whole_body_ik(target, footprints=[TABLE], config=closed, collisions=_refuse_turned_left)
        assert not right.success or right.q["odom_t"] <= 0
        calls: list = []
        refused = whole_body_ik(target, config=closed, collisions=_refusing_all(calls))
        assert refused.reason == "in_collision" and refused.restarts == len(calls) <= closed.max_restarts
    assert reached >= 6
